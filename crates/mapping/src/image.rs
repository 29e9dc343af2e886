//! Camera images as the fusion reads them: raw `sensor_msgs/Image` pixel layouts, or
//! compressed images that an adapter decoded to `rgb8`.

/// The pixel layouts read (the `encoding` strings of `sensor_msgs/Image`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelFormat {
    Rgb8,
    Bgr8,
    Rgba8,
    Bgra8,
    Mono8,
}

impl PixelFormat {
    /// From an `encoding` string; `None` for layouts the fusion does not read.
    pub fn from_encoding(encoding: &str) -> Option<Self> {
        Some(match encoding {
            "rgb8" => PixelFormat::Rgb8,
            "bgr8" => PixelFormat::Bgr8,
            "rgba8" => PixelFormat::Rgba8,
            "bgra8" => PixelFormat::Bgra8,
            "mono8" | "8UC1" => PixelFormat::Mono8,
            _ => return None,
        })
    }

    pub fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Rgb8 | PixelFormat::Bgr8 => 3,
            PixelFormat::Rgba8 | PixelFormat::Bgra8 => 4,
            PixelFormat::Mono8 => 1,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    #[error("image encoding `{0}` is not read (rgb8, bgr8, rgba8, bgra8, mono8)")]
    UnknownEncoding(String),
    #[error("image {width}×{height} {format:?} with step {step} needs {needed} bytes, has {got}")]
    WrongSize {
        width: u32,
        height: u32,
        format: PixelFormat,
        step: usize,
        needed: usize,
        got: usize,
    },
}

/// An owned image, checked once so that every lookup is in bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    width: u32,
    height: u32,
    step: usize,
    format: PixelFormat,
    data: Vec<u8>,
}

impl Image {
    /// `step` is the row length in bytes (`sensor_msgs/Image.step`).
    pub fn new(
        width: u32,
        height: u32,
        encoding: &str,
        step: usize,
        data: Vec<u8>,
    ) -> Result<Self, ImageError> {
        let format = PixelFormat::from_encoding(encoding)
            .ok_or_else(|| ImageError::UnknownEncoding(encoding.into()))?;
        let row = width as usize * format.bytes_per_pixel();
        let needed = if height == 0 {
            0
        } else {
            step.saturating_mul(height as usize - 1).saturating_add(row)
        };
        if width == 0 || height == 0 || step < row || data.len() < needed {
            return Err(ImageError::WrongSize {
                width,
                height,
                format,
                step,
                needed,
                got: data.len(),
            });
        }
        Ok(Image {
            width,
            height,
            step,
            format,
            data,
        })
    }

    /// Packed `rgb8` (e.g. a decoded `CompressedImage`).
    pub fn from_rgb8(width: u32, height: u32, data: Vec<u8>) -> Result<Self, ImageError> {
        Self::new(width, height, "rgb8", width as usize * 3, data)
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn format(&self) -> PixelFormat {
        self.format
    }

    /// The colour of the pixel containing continuous position (u, v), as RGB; grey for
    /// `mono8`. The caller keeps (u, v) inside the image (the camera model does).
    #[inline]
    pub fn rgb_at(&self, u: f64, v: f64) -> [u8; 3] {
        let (i, j) = (
            (u as usize).min(self.width as usize - 1),
            (v as usize).min(self.height as usize - 1),
        );
        let at = j * self.step + i * self.format.bytes_per_pixel();
        let d = &self.data;
        match self.format {
            PixelFormat::Rgb8 | PixelFormat::Rgba8 => [d[at], d[at + 1], d[at + 2]],
            PixelFormat::Bgr8 | PixelFormat::Bgra8 => [d[at + 2], d[at + 1], d[at]],
            PixelFormat::Mono8 => [d[at]; 3],
        }
    }
}
