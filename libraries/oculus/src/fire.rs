//! The Simple Fire messages (`msgId` 0x15) a client sends to start pinging.
//!
//! Sources: `apl-ocean-engineering/liboculus`, `thirdparty/Oculus/Oculus.h`
//! (structs `OculusSimpleFireMessage`, `OculusSimpleFireMessage2`, enum
//! `PingRateType`; packed), `include/liboculus/Constants.h` (`FlagBits`,
//! `OculusFreqMode`), `lib/SonarConfiguration.cpp` (v1 sent with
//! `msgVersion` 0); the same layouts in `ENSTABretagneRobotics/oculus_driver`,
//! `include/oculus_driver/Oculus.h` (flag bits 0-6 commented there).
//!
//! `OculusSimpleFireMessage` (v1), 53 bytes with the header:
//!
//! | offset | type | field |
//! |---:|---|---|
//! | 0 | header | `head` |
//! | 16 | u8 | `masterMode` (1 = low frequency, 2 = high frequency) |
//! | 17 | u8 | `pingRate` ([`ping_rate`]) |
//! | 18 | u8 | `networkSpeed` (Mbit/s, 0 or 0xff = link speed) |
//! | 19 | u8 | `gammaCorrection` (255 = gamma 1.0, 127 = 0.5) |
//! | 20 | u8 | `flags` ([`flags`]) |
//! | 21 | f64 | `range` (m or %, see [`flags::RANGE_AS_METERS`]) |
//! | 29 | f64 | `gainPercent` |
//! | 37 | f64 | `speedOfSound` (m/s, 0 = computed from salinity) |
//! | 45 | f64 | `salinity` (ppt, 0 = fresh water) |
//!
//! `OculusSimpleFireMessage2` (v2, `msgVersion` 2), 89 bytes: the same 53,
//! then `extFlags` u32 at 53 and `reserved` u32[8] at 57..89.

use crate::wire::{put_f64, put_u32, put_u8, Reader};
use crate::{msg_id, MessageHeader, OculusError};

/// Bits of the fire message's `flags` byte.
///
/// Source: liboculus `include/liboculus/Constants.h` (`struct FlagBits`) and
/// the comments on `flags` in `thirdparty/Oculus/Oculus.h`; oculus_driver's
/// `Oculus.h` comments bits 0-6 the same way. Bits 5 and 7 are undocumented.
pub mod flags {
    /// Bit 0: 0 = `range` is a percentage, 1 = `range` is in metres.
    pub const RANGE_AS_METERS: u8 = 0x01;
    /// Bit 1: 0 = 8-bit samples, 1 = 16-bit samples.
    pub const DATA_16BIT: u8 = 0x02;
    /// Bit 2: 1 = the sonar sends a gain in front of each image row.
    pub const SEND_GAIN: u8 = 0x04;
    /// Bit 3: 0 = full return message, 1 = simple return message
    /// (`messageSimplePingResult`).
    pub const SIMPLE_RETURN: u8 = 0x08;
    /// Bit 4: "gain assistance" (meaning not documented; liboculus marks it
    /// with a question mark).
    pub const GAIN_ASSISTANCE: u8 = 0x10;
    /// Bit 6: 512 beams instead of 256 ("email from Blueprint", liboculus).
    pub const BEAMS_512: u8 = 0x40;
}

/// `PingRateType` values (liboculus `thirdparty/Oculus/Oculus.h`).
pub mod ping_rate {
    /// 10 Hz maximum.
    pub const NORMAL: u8 = 0x00;
    /// 15 Hz maximum.
    pub const HIGH: u8 = 0x01;
    /// 40 Hz maximum.
    pub const HIGHEST: u8 = 0x02;
    /// 5 Hz maximum.
    pub const LOW: u8 = 0x03;
    /// 2 Hz maximum.
    pub const LOWEST: u8 = 0x04;
    /// Pinging disabled.
    pub const STANDBY: u8 = 0x05;
}

/// `masterMode` values (comments in `Oculus.h`; liboculus `OculusFreqMode`).
/// Mode 0 ("flexi mode") needs the full fire message, not available to
/// third parties.
pub mod master_mode {
    /// Low frequency: wide aperture, navigation.
    pub const LOW_FREQUENCY: u8 = 1;
    /// High frequency: narrow aperture, target identification.
    pub const HIGH_FREQUENCY: u8 = 2;
}

/// Payload bytes (after the header) of `OculusSimpleFireMessage`.
const V1_PAYLOAD: usize = 37;
/// Payload bytes (after the header) of `OculusSimpleFireMessage2`.
const V2_PAYLOAD: usize = 73;

/// `OculusSimpleFireMessage` (v1) without its header
/// (liboculus `thirdparty/Oculus/Oculus.h`), 53 bytes on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimpleFire {
    pub master_mode: u8,
    pub ping_rate: u8,
    pub network_speed: u8,
    pub gamma_correction: u8,
    pub flags: u8,
    /// Range demand: metres when `flags & RANGE_AS_METERS`, else percent.
    pub range_m: f64,
    pub gain_percent: f64,
    /// 0 = the sonar computes it from the salinity.
    pub speed_of_sound_mps: f64,
    pub salinity_ppt: f64,
}

/// `OculusSimpleFireMessage2` (v2) without its header
/// (liboculus `thirdparty/Oculus/Oculus.h`), 89 bytes on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimpleFire2 {
    pub master_mode: u8,
    pub ping_rate: u8,
    pub network_speed: u8,
    pub gamma_correction: u8,
    pub flags: u8,
    /// Range demand: metres when `flags & RANGE_AS_METERS`, else percent
    /// (the v2 field is named `rangePercent` in the source).
    pub range_m: f64,
    pub gain_percent: f64,
    /// 0 = the sonar computes it from the salinity.
    pub speed_of_sound_mps: f64,
    pub salinity_ppt: f64,
    /// Extended flags; no bits are documented in the sources.
    pub ext_flags: u32,
    /// `reserved[8]` in liboculus; one newer `Oculus.h` copy (repository not
    /// identified) splits it as `reserved0[2]`, `beaconLocatorFrequency`,
    /// `reserved1[5]`, i.e. `reserved[2]` would be the beacon locator frequency.
    pub reserved: [u32; 8],
}

fn read_common(r: &mut Reader<'_>) -> Result<SimpleFire, OculusError> {
    Ok(SimpleFire {
        master_mode: r.u8()?,
        ping_rate: r.u8()?,
        network_speed: r.u8()?,
        gamma_correction: r.u8()?,
        flags: r.u8()?,
        range_m: r.f64()?,
        gain_percent: r.f64()?,
        speed_of_sound_mps: r.f64()?,
        salinity_ppt: r.f64()?,
    })
}

fn write_common(f: &SimpleFire, out: &mut Vec<u8>) {
    put_u8(out, f.master_mode);
    put_u8(out, f.ping_rate);
    put_u8(out, f.network_speed);
    put_u8(out, f.gamma_correction);
    put_u8(out, f.flags);
    put_f64(out, f.range_m);
    put_f64(out, f.gain_percent);
    put_f64(out, f.speed_of_sound_mps);
    put_f64(out, f.salinity_ppt);
}

fn check_id(header: &MessageHeader, what: &'static str) -> Result<(), OculusError> {
    if header.msg_id != msg_id::SIMPLE_FIRE {
        return Err(OculusError::WrongMessageId {
            what,
            found: header.msg_id,
            expected: msg_id::SIMPLE_FIRE,
        });
    }
    Ok(())
}

/// `range_is_metres` and `encode` of either version (`payload`: the bytes
/// after the header).
macro_rules! shared_methods {
    ($fire:ident, $payload:ident) => {
        impl $fire {
            /// Whether `range_m` is in metres (else percent).
            pub fn range_is_metres(&self) -> bool {
                self.flags & flags::RANGE_AS_METERS != 0
            }

            /// Header (`msgId` 0x15, [`MSG_VERSION`](Self::MSG_VERSION),
            /// `payloadSize` [`SIZE`](Self::SIZE) − 16) and payload.
            pub fn encode(&self, src: u16, dst: u16) -> Vec<u8> {
                let mut out = Vec::with_capacity(MessageHeader::SIZE + $payload);
                let size = $payload as u32;
                MessageHeader::new(src, dst, msg_id::SIMPLE_FIRE, Self::MSG_VERSION, size)
                    .write_to(&mut out);
                self.write_payload(&mut out);
                out
            }
        }
    };
}

shared_methods!(SimpleFire, V1_PAYLOAD);
shared_methods!(SimpleFire2, V2_PAYLOAD);

impl SimpleFire {
    /// `sizeof(OculusSimpleFireMessage)`, header included.
    pub const SIZE: usize = MessageHeader::SIZE + V1_PAYLOAD;
    /// `msgVersion` written by [`encode`](Self::encode) (liboculus
    /// `SonarConfiguration.cpp` sends v1 with 0).
    pub const MSG_VERSION: u16 = 0;

    pub(crate) fn write_payload(&self, out: &mut Vec<u8>) {
        write_common(self, out);
    }

    pub(crate) fn read_payload(r: &mut Reader<'_>) -> Result<Self, OculusError> {
        read_common(r)
    }

    /// Decodes the payload of a `msgId` 0x15 message (any `msgVersion`; the
    /// first 37 payload bytes are read, extra bytes ignored).
    pub fn decode(header: &MessageHeader, payload: &[u8]) -> Result<Self, OculusError> {
        check_id(header, "simple fire v1")?;
        let mut r = Reader::new(payload, "simple fire v1 payload");
        read_common(&mut r)
    }
}

impl SimpleFire2 {
    /// `sizeof(OculusSimpleFireMessage2)`, header included.
    pub const SIZE: usize = MessageHeader::SIZE + V2_PAYLOAD;
    /// `msgVersion` of the v2 message.
    pub const MSG_VERSION: u16 = 2;

    pub(crate) fn write_payload(&self, out: &mut Vec<u8>) {
        write_common(&self.to_v1(), out);
        put_u32(out, self.ext_flags);
        for v in self.reserved {
            put_u32(out, v);
        }
    }

    pub(crate) fn read_payload(r: &mut Reader<'_>) -> Result<Self, OculusError> {
        let c = read_common(r)?;
        Ok(Self {
            ext_flags: r.u32()?,
            reserved: r.array(Reader::u32)?,
            ..c.to_v2()
        })
    }

    /// Decodes the payload of a `msgId` 0x15, `msgVersion` 2 message.
    pub fn decode(header: &MessageHeader, payload: &[u8]) -> Result<Self, OculusError> {
        check_id(header, "simple fire v2")?;
        if header.msg_version != Self::MSG_VERSION {
            return Err(OculusError::UnknownVersion {
                what: "simple fire v2",
                found: header.msg_version,
                expected: "2",
            });
        }
        let mut r = Reader::new(payload, "simple fire v2 payload");
        Self::read_payload(&mut r)
    }
}

/// `SimpleFire::to_v2` and `SimpleFire2::to_v1`, copying the fields both
/// versions have (a field left out of the list does not compile).
macro_rules! conversions {
    ($($field:ident),+ $(,)?) => {
        impl SimpleFire {
            /// The v2 message with the same settings, `ext_flags` and `reserved` 0.
            pub fn to_v2(&self) -> SimpleFire2 {
                SimpleFire2 {
                    $($field: self.$field,)+
                    ext_flags: 0,
                    reserved: [0; 8],
                }
            }
        }

        impl SimpleFire2 {
            /// The v1 fields (drops `ext_flags` and `reserved`).
            pub fn to_v1(&self) -> SimpleFire {
                SimpleFire {
                    $($field: self.$field,)+
                }
            }
        }
    };
}

conversions!(
    master_mode,
    ping_rate,
    network_speed,
    gamma_correction,
    flags,
    range_m,
    gain_percent,
    speed_of_sound_mps,
    salinity_ppt,
);

/// A Simple Fire message of either version.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FireMessage {
    V1(SimpleFire),
    V2(SimpleFire2),
}

impl Default for FireMessage {
    fn default() -> Self {
        FireMessage::V2(SimpleFire2::default())
    }
}

impl FireMessage {
    /// Decodes a `msgId` 0x15 message: `msgVersion` 2 as v2, anything else
    /// as v1 (as oculus_driver's `PingMessage` does for pings).
    pub fn decode(header: &MessageHeader, payload: &[u8]) -> Result<Self, OculusError> {
        if header.msg_version == SimpleFire2::MSG_VERSION {
            SimpleFire2::decode(header, payload).map(FireMessage::V2)
        } else {
            SimpleFire::decode(header, payload).map(FireMessage::V1)
        }
    }

    /// Header and payload of the held version.
    pub fn encode(&self, src: u16, dst: u16) -> Vec<u8> {
        match self {
            FireMessage::V1(f) => f.encode(src, dst),
            FireMessage::V2(f) => f.encode(src, dst),
        }
    }

    /// The fields common to both versions.
    pub fn to_v1(&self) -> SimpleFire {
        match self {
            FireMessage::V1(f) => *f,
            FireMessage::V2(f) => f.to_v1(),
        }
    }

    /// As v2 (a v1 message gets `ext_flags` and `reserved` 0).
    pub fn to_v2(&self) -> SimpleFire2 {
        match self {
            FireMessage::V1(f) => f.to_v2(),
            FireMessage::V2(f) => *f,
        }
    }

    /// The `flags` byte.
    pub fn flags(&self) -> u8 {
        self.to_v1().flags
    }

    /// Whether the fire message asked for a gain in front of each row.
    pub fn send_gain(&self) -> bool {
        self.flags() & flags::SEND_GAIN != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample2() -> SimpleFire2 {
        SimpleFire2 {
            master_mode: master_mode::HIGH_FREQUENCY,
            ping_rate: ping_rate::HIGHEST,
            network_speed: 0xff,
            gamma_correction: 127,
            flags: flags::RANGE_AS_METERS
                | flags::DATA_16BIT
                | flags::SIMPLE_RETURN
                | flags::BEAMS_512,
            range_m: 12.5,
            gain_percent: 60.0,
            speed_of_sound_mps: 1500.0,
            salinity_ppt: 35.0,
            ext_flags: 0x1234_5678,
            reserved: [1, 2, 3, 4, 5, 6, 7, 8],
        }
    }

    #[test]
    fn sizes() {
        assert_eq!(SimpleFire::SIZE, 53);
        assert_eq!(SimpleFire2::SIZE, 89);
        assert_eq!(SimpleFire::default().encode(0, 0).len(), 53);
        assert_eq!(SimpleFire2::default().encode(0, 0).len(), 89);
    }

    #[test]
    fn v2_offsets_and_header() {
        let f = sample2();
        let b = f.encode(7, 7892);
        let h = MessageHeader::parse(&b).unwrap();
        assert_eq!(h.msg_id, 0x15);
        assert_eq!(h.msg_version, 2);
        assert_eq!(h.payload_size, 73);
        assert_eq!(h.src_device_id, 7);
        assert_eq!(h.dst_device_id, 7892);
        assert_eq!(b[16], 2); // masterMode
        assert_eq!(b[17], 2); // pingRate
        assert_eq!(b[18], 0xff); // networkSpeed
        assert_eq!(b[19], 127); // gammaCorrection
        assert_eq!(b[20], 0x4b); // flags
        assert_eq!(f64::from_le_bytes(b[21..29].try_into().unwrap()), 12.5);
        assert_eq!(f64::from_le_bytes(b[29..37].try_into().unwrap()), 60.0);
        assert_eq!(f64::from_le_bytes(b[37..45].try_into().unwrap()), 1500.0);
        assert_eq!(f64::from_le_bytes(b[45..53].try_into().unwrap()), 35.0);
        assert_eq!(
            u32::from_le_bytes(b[53..57].try_into().unwrap()),
            0x1234_5678
        );
        assert_eq!(u32::from_le_bytes(b[57..61].try_into().unwrap()), 1);
        assert_eq!(u32::from_le_bytes(b[85..89].try_into().unwrap()), 8);
        assert_eq!(SimpleFire2::decode(&h, &b[16..]).unwrap(), f);
        assert_eq!(
            FireMessage::decode(&h, &b[16..]).unwrap(),
            FireMessage::V2(f)
        );
    }

    #[test]
    fn v1_round_trip() {
        let f = sample2().to_v1();
        let b = f.encode(1, 2);
        assert_eq!(b.len(), 53);
        let h = MessageHeader::parse(&b).unwrap();
        assert_eq!(h.payload_size, 37);
        assert_eq!(h.msg_version, 0);
        assert_eq!(SimpleFire::decode(&h, &b[16..]).unwrap(), f);
        assert_eq!(
            FireMessage::decode(&h, &b[16..]).unwrap(),
            FireMessage::V1(f)
        );
        assert!(f.range_is_metres());
    }

    #[test]
    fn errors() {
        let b = sample2().encode(0, 0);
        let h = MessageHeader::parse(&b).unwrap();
        assert!(matches!(
            SimpleFire2::decode(&h, &b[16..80]),
            Err(OculusError::Truncated { .. })
        ));
        let wrong = MessageHeader { msg_id: 0x23, ..h };
        assert!(matches!(
            SimpleFire2::decode(&wrong, &b[16..]),
            Err(OculusError::WrongMessageId {
                found: 0x23,
                expected: 0x15,
                ..
            })
        ));
        let v1 = MessageHeader {
            msg_version: 1,
            ..h
        };
        assert!(matches!(
            SimpleFire2::decode(&v1, &b[16..]),
            Err(OculusError::UnknownVersion { found: 1, .. })
        ));
    }
}
