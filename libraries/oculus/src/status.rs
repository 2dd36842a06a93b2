//! `OculusStatusMsg`, broadcast by the sonar over UDP (port 52102).
//!
//! Sources: `apl-ocean-engineering/liboculus`, `thirdparty/Oculus/Oculus.h`
//! (structs `OculusStatusMsg`, `OculusVersionInfo`, enums
//! `OculusDeviceType`, `OculusPartNumberType`, `OculusMasterStatusType`,
//! `OculusPauseReasonType`; packed), `lib/StatusRx.cpp` (datagram must be
//! exactly `sizeof(OculusStatusMsg)`; status bits: master status `& 0x07`,
//! pause reason `(& 0x38) >> 3`, high temperature bit 14, over-temperature
//! shutdown bit 15, transmit error bit 16), `lib/SonarStatus.cpp` (IP
//! addresses: `address_v4(ntohl(ipAddr))`, i.e. the four bytes on the wire
//! are the address in network order, first octet first);
//! `ENSTABretagneRobotics/oculus_driver`, `include/oculus_driver/Oculus.h`
//! (same layout).
//!
//! | offset | type | field |
//! |---:|---|---|
//! | 0 | header | `hdr` |
//! | 16 | u32 | `deviceId` |
//! | 20 | u16 | `deviceType` |
//! | 22 | u16 | `partNumber` |
//! | 24 | u32 | `status` |
//! | 28 | u32 × 6 | `versionInfo` (fw0, date0, fw1, date1, fw2, date2) |
//! | 52 | u32 | `ipAddr` |
//! | 56 | u32 | `ipMask` |
//! | 60 | u32 | `connectedIpAddr` |
//! | 64 | u8 × 6 | `macAddr0..5` |
//! | 70 | f64 × 8 | `temperature0..7` |
//! | 134 | f64 | `pressure` |
//!
//! 142 bytes. The header's `msgId` for a status message is not stated in
//! the sources (liboculus does not check it), so it is kept as received.

use std::net::Ipv4Addr;

use crate::wire::{put_f64, put_u16, put_u32, Reader};
use crate::{MessageHeader, OculusError};

/// `OculusDeviceType`.
pub mod device_type {
    pub const UNDEFINED: u16 = 0;
    pub const IMAGING_SONAR: u16 = 1;
}

/// `OculusPartNumberType`, the values the two copies of `Oculus.h` agree on
/// (liboculus @0c4ae54 and oculus_driver) plus the M3000d from liboculus.
pub mod part_number {
    pub const UNDEFINED: u16 = 0;
    pub const M370S: u16 = 1041;
    pub const M750D: u16 = 1032;
    pub const M1200D: u16 = 1042;
    pub const M3000D: u16 = 2203;
}

/// `OculusMasterStatusType`, the low 3 bits of `status`.
pub mod master_status {
    pub const SSBL_BOOT: u8 = 0;
    pub const SSBL_RUN: u8 = 1;
    pub const MAIN_BOOT: u8 = 2;
    pub const MAIN_RUN: u8 = 3;
}

/// `OculusPauseReasonType`, bits 3..5 of `status`.
pub mod pause_reason {
    pub const MAG_SWITCH: u8 = 0;
    pub const BOOT_FROM_MAIN: u8 = 1;
    pub const FLASH_ERROR: u8 = 2;
    pub const JTAG_LOAD: u8 = 3;
}

/// `OculusVersionInfo` (24 bytes). Firmware versions are major (8 bits),
/// minor (8 bits), build (16 bits); the date encoding is not documented.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct VersionInfo {
    /// arm0 firmware.
    pub firmware_version0: u32,
    pub firmware_date0: u32,
    /// arm1 firmware.
    pub firmware_version1: u32,
    pub firmware_date1: u32,
    /// Bitfile.
    pub firmware_version2: u32,
    pub firmware_date2: u32,
}

/// `OculusStatusMsg` (liboculus `thirdparty/Oculus/Oculus.h`), 142 bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatusMessage {
    pub header: MessageHeader,
    pub device_id: u32,
    /// [`device_type`].
    pub device_type: u16,
    /// [`part_number`].
    pub part_number: u16,
    /// Status bits, see the accessors.
    pub status: u32,
    pub version_info: VersionInfo,
    pub ip_addr: Ipv4Addr,
    pub ip_mask: Ipv4Addr,
    /// The client the sonar is connected to.
    pub connected_ip_addr: Ipv4Addr,
    pub mac_addr: [u8; 6],
    /// `temperature0..7`; units and sensor assignment not documented.
    pub temperatures: [f64; 8],
    /// Unit not documented.
    pub pressure: f64,
}

impl Default for StatusMessage {
    fn default() -> Self {
        Self {
            header: MessageHeader::default(),
            device_id: 0,
            device_type: 0,
            part_number: 0,
            status: 0,
            version_info: VersionInfo::default(),
            ip_addr: Ipv4Addr::UNSPECIFIED,
            ip_mask: Ipv4Addr::UNSPECIFIED,
            connected_ip_addr: Ipv4Addr::UNSPECIFIED,
            mac_addr: [0; 6],
            temperatures: [0.0; 8],
            pressure: 0.0,
        }
    }
}

fn ip(r: &mut Reader<'_>) -> Result<Ipv4Addr, OculusError> {
    Ok(Ipv4Addr::from(r.bytes::<4>()?))
}

impl StatusMessage {
    /// `sizeof(OculusStatusMsg)`.
    pub const SIZE: usize = 142;

    /// Parses a status datagram (header included). Bytes past 142 are
    /// ignored; the header's `oculus_id` must be 0x4f53.
    pub fn parse(buf: &[u8]) -> Result<Self, OculusError> {
        if buf.len() < Self::SIZE {
            return Err(OculusError::Truncated {
                what: "OculusStatusMsg",
                needed: Self::SIZE,
                found: buf.len(),
            });
        }
        let header = MessageHeader::parse(buf)?;
        let mut r = Reader::new(buf, "OculusStatusMsg");
        r.skip(MessageHeader::SIZE)?;
        // The fields in wire order (a struct expression evaluates its fields
        // in the order written).
        Ok(Self {
            header,
            device_id: r.u32()?,
            device_type: r.u16()?,
            part_number: r.u16()?,
            status: r.u32()?,
            version_info: VersionInfo {
                firmware_version0: r.u32()?,
                firmware_date0: r.u32()?,
                firmware_version1: r.u32()?,
                firmware_date1: r.u32()?,
                firmware_version2: r.u32()?,
                firmware_date2: r.u32()?,
            },
            ip_addr: ip(&mut r)?,
            ip_mask: ip(&mut r)?,
            connected_ip_addr: ip(&mut r)?,
            mac_addr: r.bytes()?,
            temperatures: r.array(Reader::f64)?,
            pressure: r.f64()?,
        })
    }

    /// The 142-byte datagram: `self.header` with `oculus_id` 0x4f53 and
    /// `payload_size` 126.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(Self::SIZE);
        MessageHeader {
            oculus_id: crate::OCULUS_ID,
            payload_size: (Self::SIZE - MessageHeader::SIZE) as u32,
            ..self.header
        }
        .write_to(&mut out);
        put_u32(&mut out, self.device_id);
        put_u16(&mut out, self.device_type);
        put_u16(&mut out, self.part_number);
        put_u32(&mut out, self.status);
        let v = &self.version_info;
        for x in [
            v.firmware_version0,
            v.firmware_date0,
            v.firmware_version1,
            v.firmware_date1,
            v.firmware_version2,
            v.firmware_date2,
        ] {
            put_u32(&mut out, x);
        }
        out.extend_from_slice(&self.ip_addr.octets());
        out.extend_from_slice(&self.ip_mask.octets());
        out.extend_from_slice(&self.connected_ip_addr.octets());
        out.extend_from_slice(&self.mac_addr);
        for t in self.temperatures {
            put_f64(&mut out, t);
        }
        put_f64(&mut out, self.pressure);
        out
    }

    /// [`master_status`] (`status & 0x07`).
    pub fn master_status(&self) -> u8 {
        (self.status & 0x07) as u8
    }

    /// [`pause_reason`] (`(status & 0x38) >> 3`); meaningful when the master
    /// status is an SSBL state.
    pub fn pause_reason(&self) -> u8 {
        ((self.status & 0x38) >> 3) as u8
    }

    /// Bit 14: high temperature warning.
    pub fn high_temperature(&self) -> bool {
        self.status & (1 << 14) != 0
    }

    /// Bit 15: over-temperature shutdown, pings stopped.
    pub fn over_temperature_shutdown(&self) -> bool {
        self.status & (1 << 15) != 0
    }

    /// Bit 16: transmit circuit failure.
    pub fn transmit_error(&self) -> bool {
        self.status & (1 << 16) != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_and_round_trip() {
        let s = StatusMessage {
            header: MessageHeader::new(0x1234, 0xffff, 0, 0, 0),
            device_id: 0x1234,
            device_type: device_type::IMAGING_SONAR,
            part_number: part_number::M1200D,
            status: 3 | (1 << 14),
            version_info: VersionInfo {
                firmware_version0: 0x0102_0003,
                firmware_date0: 11,
                firmware_version1: 12,
                firmware_date1: 13,
                firmware_version2: 14,
                firmware_date2: 15,
            },
            ip_addr: Ipv4Addr::new(192, 168, 2, 3),
            ip_mask: Ipv4Addr::new(255, 255, 255, 0),
            connected_ip_addr: Ipv4Addr::new(192, 168, 2, 1),
            mac_addr: [0, 1, 2, 3, 4, 5],
            temperatures: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0],
            pressure: 1.013,
        };
        let b = s.encode();
        assert_eq!(b.len(), 142);
        assert_eq!(u32::from_le_bytes(b[10..14].try_into().unwrap()), 126);
        assert_eq!(u32::from_le_bytes(b[16..20].try_into().unwrap()), 0x1234);
        assert_eq!(u16::from_le_bytes(b[20..22].try_into().unwrap()), 1);
        assert_eq!(u16::from_le_bytes(b[22..24].try_into().unwrap()), 1042);
        assert_eq!(
            u32::from_le_bytes(b[28..32].try_into().unwrap()),
            0x0102_0003
        );
        assert_eq!(u32::from_le_bytes(b[48..52].try_into().unwrap()), 15);
        assert_eq!(&b[52..56], &[192, 168, 2, 3]);
        assert_eq!(&b[56..60], &[255, 255, 255, 0]);
        assert_eq!(&b[60..64], &[192, 168, 2, 1]);
        assert_eq!(&b[64..70], &[0, 1, 2, 3, 4, 5]);
        assert_eq!(f64::from_le_bytes(b[70..78].try_into().unwrap()), 1.0);
        assert_eq!(f64::from_le_bytes(b[126..134].try_into().unwrap()), 8.0);
        assert_eq!(f64::from_le_bytes(b[134..142].try_into().unwrap()), 1.013);
        let mut expect = s;
        expect.header.payload_size = 126;
        let p = StatusMessage::parse(&b).unwrap();
        assert_eq!(p, expect);
        assert_eq!(p.master_status(), master_status::MAIN_RUN);
        assert!(p.high_temperature());
        assert!(!p.over_temperature_shutdown());
        assert!(!p.transmit_error());
        assert!(matches!(
            StatusMessage::parse(&b[..141]),
            Err(OculusError::Truncated {
                needed: 142,
                found: 141,
                ..
            })
        ));
    }
}
