//! Reading and building `sensor_msgs/PointCloud2` by field name, without copying.
//!
//! A cloud is `height` rows of `width` points, `row_step` bytes per row, `point_step`
//! bytes per point; each named field sits at its `offset` with its `datatype`, in the
//! cloud's byte order. [`CloudView`] checks that layout once, then reads any field of
//! any point as `f64`, straight from the message bytes.

use crate::msg::{Header, PointCloud2, PointField};

/// Why a cloud's layout cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CloudError {
    #[error("PointCloud2 layout: {0}")]
    Layout(String),
    #[error("PointCloud2 has no field `{0}`")]
    MissingField(String),
}

/// Where one field lives in a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldAccess {
    offset: usize,
    datatype: u8,
}

/// A checked, borrowed view of a cloud's points.
#[derive(Debug, Clone, Copy)]
pub struct CloudView<'a> {
    data: &'a [u8],
    fields: &'a [PointField],
    width: usize,
    height: usize,
    point_step: usize,
    row_step: usize,
    big_endian: bool,
}

impl PointCloud2 {
    /// Checks the layout (steps, sizes, field extents) and returns a view.
    pub fn view(&self) -> Result<CloudView<'_>, CloudError> {
        let bad = |s: String| Err(CloudError::Layout(s));
        let (w, h) = (self.width as usize, self.height as usize);
        let (ps, rs) = (self.point_step as usize, self.row_step as usize);
        if w > 0 && h > 0 {
            if ps == 0 || w.checked_mul(ps).is_none_or(|row| row > rs) {
                return bad(format!("width {w} × point_step {ps} exceeds row_step {rs}"));
            }
            if h.checked_mul(rs)
                .is_none_or(|total| total > self.data.len())
            {
                return bad(format!(
                    "height {h} × row_step {rs} exceeds the {} data bytes",
                    self.data.len()
                ));
            }
        }
        let mut extents = Vec::with_capacity(self.fields.len());
        for f in &self.fields {
            let Some(size) = PointField::datatype_size(f.datatype) else {
                return bad(format!(
                    "field `{}` has unknown datatype {}",
                    f.name, f.datatype
                ));
            };
            let end = f.offset as usize + size * (f.count.max(1) as usize);
            if end > ps {
                return bad(format!(
                    "field `{}` ends at byte {end}, beyond point_step {ps}",
                    f.name
                ));
            }
            extents.push((f.offset as usize, end, f.name.as_str()));
        }
        // Two fields over part of each other's bytes (a driver's wrong datatype, say
        // FLOAT64 for a FLOAT32 y) read garbage; two over exactly the same bytes are an
        // alias and read the same value.
        extents.sort_unstable();
        for pair in extents.windows(2) {
            let ((first, end, a), (start, last, b)) = (pair[0], pair[1]);
            if start < end && (first, end) != (start, last) {
                return bad(format!(
                    "fields `{a}` and `{b}` overlap (`{a}` ends at byte {end}, `{b}` starts at {start})"
                ));
            }
        }
        Ok(CloudView {
            data: &self.data,
            fields: &self.fields,
            width: w,
            height: h,
            point_step: ps,
            row_step: rs,
            big_endian: self.is_bigendian,
        })
    }
}

impl<'a> CloudView<'a> {
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Access to a field by name.
    pub fn field(&self, name: &str) -> Result<FieldAccess, CloudError> {
        self.fields
            .iter()
            .find(|f| f.name == name)
            .map(|f| FieldAccess {
                offset: f.offset as usize,
                datatype: f.datatype,
            })
            .ok_or_else(|| CloudError::MissingField(name.to_owned()))
    }

    /// Whether the cloud has a field of that name.
    pub fn has_field(&self, name: &str) -> bool {
        self.fields.iter().any(|f| f.name == name)
    }

    /// The bytes of point `i` (row-major over the organised grid).
    pub fn point(&self, i: usize) -> &'a [u8] {
        let (row, col) = (i / self.width.max(1), i % self.width.max(1));
        let start = row * self.row_step + col * self.point_step;
        &self.data[start..start + self.point_step]
    }

    /// All points' bytes, in order.
    pub fn points(&self) -> impl Iterator<Item = &'a [u8]> + '_ {
        (0..self.len()).map(move |i| self.point(i))
    }

    /// One value of a field of one point's bytes, converted to f64 (0 if `point` is
    /// too short, which a point of this view never is).
    pub fn value(&self, point: &[u8], field: FieldAccess) -> f64 {
        let o = field.offset;
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let b: [u8; $n] = point
                    .get(o..o + $n)
                    .and_then(|s| s.try_into().ok())
                    .unwrap_or([0; $n]);
                (if self.big_endian {
                    <$t>::from_be_bytes(b)
                } else {
                    <$t>::from_le_bytes(b)
                }) as f64
            }};
        }
        match field.datatype {
            PointField::INT8 => point.get(o).map_or(0.0, |&b| b as i8 as f64),
            PointField::UINT8 => point.get(o).map_or(0.0, |&b| b as f64),
            PointField::INT16 => get!(i16, 2),
            PointField::UINT16 => get!(u16, 2),
            PointField::INT32 => get!(i32, 4),
            PointField::UINT32 => get!(u32, 4),
            PointField::FLOAT32 => get!(f32, 4),
            _ => get!(f64, 8),
        }
    }

    /// The raw 32 bits of a 4-byte field (packed `rgb`/`rgba`, float32 or uint32).
    pub fn bits32(&self, point: &[u8], field: FieldAccess) -> u32 {
        let o = field.offset;
        let b: [u8; 4] = point
            .get(o..o + 4)
            .and_then(|s| s.try_into().ok())
            .unwrap_or([0; 4]);
        if self.big_endian {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        }
    }

    /// `(x, y, z)` of every point whose coordinates are all finite (NaN points, as
    /// LiDARs send for missing returns, are skipped).
    pub fn xyz(&self) -> Result<impl Iterator<Item = [f64; 3]> + '_, CloudError> {
        let (x, y, z) = (self.field("x")?, self.field("y")?, self.field("z")?);
        Ok(self.points().filter_map(move |p| {
            let v = [self.value(p, x), self.value(p, y), self.value(p, z)];
            v.iter().all(|c| c.is_finite()).then_some(v)
        }))
    }

    /// The packed colour of a point as (r, g, b), from an `rgb` or `rgba` field.
    pub fn rgb_field(&self) -> Option<FieldAccess> {
        self.field("rgb").or_else(|_| self.field("rgba")).ok()
    }

    pub fn rgb(&self, point: &[u8], field: FieldAccess) -> [u8; 3] {
        let v = self.bits32(point, field);
        [(v >> 16) as u8, (v >> 8) as u8, v as u8]
    }
}

/// Builds an unorganised little-endian cloud (`height` 1) from named fields and
/// row-major values (`points × fields`).
pub fn build_cloud(
    header: Header,
    fields: &[(&str, u8)],
    values: &[f64],
) -> Result<PointCloud2, CloudError> {
    let mut layout = Vec::with_capacity(fields.len());
    let mut offset = 0u32;
    for &(name, datatype) in fields {
        let size = PointField::datatype_size(datatype).ok_or_else(|| {
            CloudError::Layout(format!("field `{name}` has unknown datatype {datatype}"))
        })?;
        layout.push(PointField {
            name: name.to_owned(),
            offset,
            datatype,
            count: 1,
        });
        offset += size as u32;
    }
    if fields.is_empty() || !values.len().is_multiple_of(fields.len()) {
        return Err(CloudError::Layout(format!(
            "{} values do not make whole points of {} fields",
            values.len(),
            fields.len()
        )));
    }
    let n = values.len() / fields.len();
    let mut data = Vec::with_capacity(n * offset as usize);
    for point in values.chunks_exact(fields.len()) {
        for (&v, &(_, datatype)) in point.iter().zip(fields) {
            match datatype {
                PointField::INT8 => data.push(v as i8 as u8),
                PointField::UINT8 => data.push(v as u8),
                PointField::INT16 => data.extend_from_slice(&(v as i16).to_le_bytes()),
                PointField::UINT16 => data.extend_from_slice(&(v as u16).to_le_bytes()),
                PointField::INT32 => data.extend_from_slice(&(v as i32).to_le_bytes()),
                PointField::UINT32 => data.extend_from_slice(&(v as u32).to_le_bytes()),
                PointField::FLOAT32 => data.extend_from_slice(&(v as f32).to_le_bytes()),
                _ => data.extend_from_slice(&v.to_le_bytes()),
            }
        }
    }
    Ok(PointCloud2 {
        header,
        height: 1,
        width: n as u32,
        fields: layout,
        is_bigendian: false,
        point_step: offset,
        row_step: offset * n as u32,
        data,
        is_dense: values.iter().all(|v| v.is_finite()),
    })
}
