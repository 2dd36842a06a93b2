//! Little-endian cursor over a byte slice (reads never panic) and writers.

use crate::OculusError;

/// A bounds-checked little-endian reader; every read past the end is an
/// [`OculusError::Truncated`] naming `what`.
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(buf: &'a [u8], what: &'static str) -> Self {
        Self { buf, pos: 0, what }
    }

    pub(crate) fn bytes<const N: usize>(&mut self) -> Result<[u8; N], OculusError> {
        let end = self.pos.checked_add(N).ok_or(OculusError::Truncated {
            what: self.what,
            needed: usize::MAX,
            found: self.buf.len(),
        })?;
        let s = self.buf.get(self.pos..end).ok_or(OculusError::Truncated {
            what: self.what,
            needed: end,
            found: self.buf.len(),
        })?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        self.pos = end;
        Ok(a)
    }

    pub(crate) fn skip(&mut self, n: usize) -> Result<(), OculusError> {
        let end = self.pos.saturating_add(n);
        if end > self.buf.len() {
            return Err(OculusError::Truncated {
                what: self.what,
                needed: end,
                found: self.buf.len(),
            });
        }
        self.pos = end;
        Ok(())
    }

    pub(crate) fn u8(&mut self) -> Result<u8, OculusError> {
        Ok(self.bytes::<1>()?[0])
    }
    pub(crate) fn u16(&mut self) -> Result<u16, OculusError> {
        Ok(u16::from_le_bytes(self.bytes()?))
    }
    pub(crate) fn i16(&mut self) -> Result<i16, OculusError> {
        Ok(i16::from_le_bytes(self.bytes()?))
    }
    pub(crate) fn u32(&mut self) -> Result<u32, OculusError> {
        Ok(u32::from_le_bytes(self.bytes()?))
    }
    pub(crate) fn i64(&mut self) -> Result<i64, OculusError> {
        Ok(i64::from_le_bytes(self.bytes()?))
    }
    pub(crate) fn f64(&mut self) -> Result<f64, OculusError> {
        Ok(f64::from_le_bytes(self.bytes()?))
    }

    /// `N` values, each read by `read` (e.g. `r.array(Reader::u32)`).
    pub(crate) fn array<T: Copy + Default, const N: usize>(
        &mut self,
        mut read: impl FnMut(&mut Self) -> Result<T, OculusError>,
    ) -> Result<[T; N], OculusError> {
        let mut a = [T::default(); N];
        for v in &mut a {
            *v = read(self)?;
        }
        Ok(a)
    }
}

pub(crate) fn put_u8(out: &mut Vec<u8>, v: u8) {
    out.push(v);
}
pub(crate) fn put_u16(out: &mut Vec<u8>, v: u16) {
    out.extend_from_slice(&v.to_le_bytes());
}
pub(crate) fn put_i16(out: &mut Vec<u8>, v: i16) {
    out.extend_from_slice(&v.to_le_bytes());
}
pub(crate) fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}
pub(crate) fn put_i64(out: &mut Vec<u8>, v: i64) {
    out.extend_from_slice(&v.to_le_bytes());
}
pub(crate) fn put_f64(out: &mut Vec<u8>, v: f64) {
    out.extend_from_slice(&v.to_le_bytes());
}

/// `usize` to `u32`, saturating (lengths above 4 GiB cannot be expressed on
/// the wire; encoders document this).
pub(crate) fn sat_u32(v: usize) -> u32 {
    u32::try_from(v).unwrap_or(u32::MAX)
}
