//! `OculusMessageHeader`, the 16-byte header in front of every Oculus message.
//!
//! Source: `apl-ocean-engineering/liboculus`, `thirdparty/Oculus/Oculus.h`
//! (Blueprint Subsea's Oculus Viewer header, `#pragma pack(push, 1)`), struct
//! `OculusMessageHeader`; the same layout in
//! `ENSTABretagneRobotics/oculus_driver`, `include/oculus_driver/Oculus.h`.
//!
//! | offset | type | field |
//! |---:|---|---|
//! | 0 | u16 | `oculusId` (fixed 0x4f53) |
//! | 2 | u16 | `srcDeviceId` |
//! | 4 | u16 | `dstDeviceId` |
//! | 6 | u16 | `msgId` |
//! | 8 | u16 | `msgVersion` |
//! | 10 | u32 | `payloadSize` (header not included) |
//! | 14 | u16 | `spare2` |

use crate::wire::{put_u16, put_u32, Reader};
use crate::{OculusError, OCULUS_ID};

/// `OculusMessageHeader` (liboculus `thirdparty/Oculus/Oculus.h`), 16 bytes,
/// packed, little-endian.
///
/// `spare2` is called `partNumber` in one newer copy of `Oculus.h` seen in
/// the search index (repository not identified); both liboculus and
/// oculus_driver name it `spare2`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct MessageHeader {
    pub oculus_id: u16,
    pub src_device_id: u16,
    pub dst_device_id: u16,
    pub msg_id: u16,
    pub msg_version: u16,
    pub payload_size: u32,
    pub spare2: u16,
}

impl MessageHeader {
    /// `sizeof(OculusMessageHeader)`.
    pub const SIZE: usize = 16;

    /// A header with `oculus_id` = [`OCULUS_ID`] and `spare2` = 0.
    pub fn new(src: u16, dst: u16, msg_id: u16, msg_version: u16, payload_size: u32) -> Self {
        Self {
            oculus_id: OCULUS_ID,
            src_device_id: src,
            dst_device_id: dst,
            msg_id,
            msg_version,
            payload_size,
            spare2: 0,
        }
    }

    /// Reads the first 16 bytes of `buf`; the `oculus_id` must be 0x4f53.
    pub fn parse(buf: &[u8]) -> Result<Self, OculusError> {
        let h = Self::parse_any_id(buf)?;
        if h.oculus_id != OCULUS_ID {
            return Err(OculusError::BadOculusId { found: h.oculus_id });
        }
        Ok(h)
    }

    /// Like [`parse`](Self::parse) without the `oculus_id` check.
    pub fn parse_any_id(buf: &[u8]) -> Result<Self, OculusError> {
        let mut r = Reader::new(buf, "message header");
        Ok(Self {
            oculus_id: r.u16()?,
            src_device_id: r.u16()?,
            dst_device_id: r.u16()?,
            msg_id: r.u16()?,
            msg_version: r.u16()?,
            payload_size: r.u32()?,
            spare2: r.u16()?,
        })
    }

    /// Appends the 16 header bytes.
    pub fn write_to(&self, out: &mut Vec<u8>) {
        put_u16(out, self.oculus_id);
        put_u16(out, self.src_device_id);
        put_u16(out, self.dst_device_id);
        put_u16(out, self.msg_id);
        put_u16(out, self.msg_version);
        put_u32(out, self.payload_size);
        put_u16(out, self.spare2);
    }

    /// The 16 header bytes.
    pub fn to_bytes(&self) -> [u8; Self::SIZE] {
        let mut v = Vec::with_capacity(Self::SIZE);
        self.write_to(&mut v);
        let mut a = [0u8; Self::SIZE];
        a.copy_from_slice(&v);
        a
    }

    /// Header plus payload, in bytes (`16 + payload_size`).
    pub fn message_len(&self) -> u64 {
        Self::SIZE as u64 + u64::from(self.payload_size)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_offsets() {
        let h = MessageHeader {
            oculus_id: OCULUS_ID,
            src_device_id: 0x0102,
            dst_device_id: 0x0304,
            msg_id: 0x0023,
            msg_version: 2,
            payload_size: 0x0a0b0c0d,
            spare2: 0xbeef,
        };
        let b = h.to_bytes();
        assert_eq!(b.len(), 16);
        assert_eq!(&b[0..2], &[0x53, 0x4f]);
        assert_eq!(&b[2..4], &[0x02, 0x01]);
        assert_eq!(&b[4..6], &[0x04, 0x03]);
        assert_eq!(&b[6..8], &[0x23, 0x00]);
        assert_eq!(&b[8..10], &[0x02, 0x00]);
        assert_eq!(&b[10..14], &[0x0d, 0x0c, 0x0b, 0x0a]);
        assert_eq!(&b[14..16], &[0xef, 0xbe]);
        assert_eq!(MessageHeader::parse(&b).unwrap(), h);
    }

    #[test]
    fn bad_id_and_truncated() {
        let mut b = MessageHeader::new(1, 2, 3, 4, 5).to_bytes();
        b[0] = 0;
        assert!(matches!(
            MessageHeader::parse(&b),
            Err(OculusError::BadOculusId { found: 0x4f00 })
        ));
        assert!(matches!(
            MessageHeader::parse(&b[..15]),
            Err(OculusError::Truncated {
                needed: 16,
                found: 15,
                ..
            })
        ));
    }
}
