//! CDR (OMG XCDR1, "plain CDR") as ROS 2 serialises messages: a 4-byte encapsulation
//! header (`00 01 00 00` little-endian, `00 00 00 00` big-endian), then fields aligned
//! to their own size (at most 8) relative to the byte after the header.
//!
//! Hand-written rather than serde-based so that byte arrays (point clouds, images)
//! are borrowed, not copied, and so that every length is checked against the bytes
//! that remain before anything is allocated: a corrupt length field is an error, not a
//! 4 GB allocation.

use crate::error::CdrError;

/// Reads one CDR-encoded message.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
    big_endian: bool,
}

macro_rules! read_prim {
    ($name:ident, $t:ty, $n:expr) => {
        pub fn $name(&mut self) -> Result<$t, CdrError> {
            self.align($n)?;
            let bytes: [u8; $n] = self.take($n)?.try_into().map_err(|_| self.eof($n))?;
            Ok(if self.big_endian {
                <$t>::from_be_bytes(bytes)
            } else {
                <$t>::from_le_bytes(bytes)
            })
        }
    };
}

impl<'a> CdrReader<'a> {
    /// Starts reading a serialized message (header included).
    pub fn new(data: &'a [u8]) -> Result<Self, CdrError> {
        if data.len() < 4 {
            return Err(CdrError::Truncated {
                offset: 0,
                needed: 4,
                available: data.len(),
            });
        }
        let big_endian = match (data[0], data[1]) {
            (0, 0) => true,
            (0, 1) => false,
            (a, b) => return Err(CdrError::Encapsulation([a, b])),
        };
        Ok(Self {
            buf: &data[4..],
            pos: 0,
            big_endian,
        })
    }

    pub fn is_big_endian(&self) -> bool {
        self.big_endian
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn eof(&self, needed: usize) -> CdrError {
        CdrError::Truncated {
            offset: self.pos + 4,
            needed,
            available: self.remaining(),
        }
    }

    fn align(&mut self, n: usize) -> Result<(), CdrError> {
        let pad = (n - self.pos % n) % n;
        if pad > self.remaining() {
            return Err(self.eof(pad));
        }
        self.pos += pad;
        Ok(())
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], CdrError> {
        if n > self.remaining() {
            return Err(self.eof(n));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1)?[0])
    }

    pub fn i8(&mut self) -> Result<i8, CdrError> {
        Ok(self.u8()? as i8)
    }

    pub fn bool(&mut self) -> Result<bool, CdrError> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(CdrError::Invalid(format!(
                "bool byte {v} at offset {}",
                self.pos + 3
            ))),
        }
    }

    read_prim!(u16, u16, 2);
    read_prim!(i16, i16, 2);
    read_prim!(u32, u32, 4);
    read_prim!(i32, i32, 4);
    read_prim!(u64, u64, 8);
    read_prim!(i64, i64, 8);
    read_prim!(f32, f32, 4);
    read_prim!(f64, f64, 8);

    /// A sequence length, refused when even `min_elem_size`-byte elements could not fit
    /// in what remains.
    pub fn seq_len(&mut self, min_elem_size: usize) -> Result<usize, CdrError> {
        let n = self.u32()? as usize;
        if n.saturating_mul(min_elem_size.max(1)) > self.remaining() {
            return Err(CdrError::Invalid(format!(
                "sequence of {n} elements at offset {} does not fit in the {} bytes left",
                self.pos + 4,
                self.remaining()
            )));
        }
        Ok(n)
    }

    pub fn string(&mut self) -> Result<String, CdrError> {
        let n = self.seq_len(1)?;
        if n == 0 {
            return Ok(String::new()); // some writers omit the terminator of empty strings
        }
        let bytes = self.take(n)?;
        let (text, nul) = bytes.split_at(n - 1);
        if nul != [0] {
            return Err(CdrError::Invalid(format!(
                "string at offset {} lacks its NUL terminator",
                self.pos + 4 - n
            )));
        }
        String::from_utf8(text.to_vec())
            .map_err(|_| CdrError::Invalid("string is not UTF-8".into()))
    }

    /// A `uint8[]` / `int8[]` payload, borrowed.
    pub fn bytes(&mut self) -> Result<&'a [u8], CdrError> {
        let n = self.seq_len(1)?;
        self.take(n)
    }

    pub fn f64_array<const N: usize>(&mut self) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    /// A sequence read element by element.
    pub fn seq<T>(
        &mut self,
        min_elem_size: usize,
        mut read: impl FnMut(&mut Self) -> Result<T, CdrError>,
    ) -> Result<Vec<T>, CdrError> {
        let n = self.seq_len(min_elem_size)?;
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            out.push(read(self)?);
        }
        Ok(out)
    }
}

/// Writes one CDR message, little-endian, header included.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

macro_rules! write_prim {
    ($name:ident, $t:ty, $n:expr) => {
        pub fn $name(&mut self, v: $t) {
            self.align($n);
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
    };
}

impl CdrWriter {
    pub fn new() -> Self {
        Self {
            buf: vec![0, 1, 0, 0],
        }
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    pub fn i8(&mut self, v: i8) {
        self.buf.push(v as u8);
    }

    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    write_prim!(u16, u16, 2);
    write_prim!(i16, i16, 2);
    write_prim!(u32, u32, 4);
    write_prim!(i32, i32, 4);
    write_prim!(u64, u64, 8);
    write_prim!(i64, i64, 8);
    write_prim!(f32, f32, 4);
    write_prim!(f64, f64, 8);

    pub fn seq_len(&mut self, n: usize) {
        self.u32(n as u32);
    }

    pub fn string(&mut self, s: &str) {
        self.seq_len(s.len() + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    pub fn bytes(&mut self, b: &[u8]) {
        self.seq_len(b.len());
        self.buf.extend_from_slice(b);
    }

    pub fn f64_array(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }

    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}
