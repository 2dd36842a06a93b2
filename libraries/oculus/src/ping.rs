//! The Simple Ping Result (`msgId` 0x23) the sonar sends for every ping.
//!
//! Sources: `apl-ocean-engineering/liboculus`, `thirdparty/Oculus/Oculus.h`
//! (structs `OculusSimplePingResult`, `OculusSimplePingResult2`, enum
//! `DataSizeType`; packed), `include/liboculus/SimplePingResult.h` (bearing
//! table right after the struct, image at `imageOffset` from the start of the
//! buffer that holds the header, 4-byte gain in front of each row when the
//! fire flags' send-gain bit is set, `imageSize` check);
//! `ENSTABretagneRobotics/oculus_driver`, `include/oculus_driver/Oculus.h`
//! (same layouts) and `include/oculus_driver/OculusMessage.h` (`msgVersion`
//! 2 = v2, anything else v1; row step = 4 + nBeams × sample when gains are
//! present; v2 gains detected from `imageSize` because the flag test "is
//! broken").
//!
//! The ping struct starts with the echoed fire message, whose first member
//! is the message header itself: the payload (after the 16 header bytes)
//! starts with the fire message's `masterMode`.
//!
//! `OculusSimplePingResult` (v1), 122 bytes with the header:
//!
//! | offset | type | field |
//! |---:|---|---|
//! | 0 | fire v1 | `fireMessage` (53 bytes, header included) |
//! | 53 | u32 | `pingId` |
//! | 57 | u32 | `status` |
//! | 61 | f64 | `frequency` (Hz) |
//! | 69 | f64 | `temperature` (°C) |
//! | 77 | f64 | `pressure` (bar) |
//! | 85 | f64 | `speedOfSoundUsed` (m/s) |
//! | 93 | u32 | `pingStartTime` (unit not documented) |
//! | 97 | u8 | `dataSize` ([`DataSize`]) |
//! | 98 | f64 | `rangeResolution` (m per range line) |
//! | 106 | u16 | `nRanges` |
//! | 108 | u16 | `nBeams` |
//! | 110 | u32 | `imageOffset` (from the start of the message) |
//! | 114 | u32 | `imageSize` |
//! | 118 | u32 | `messageSize` (whole message) |
//! | 122 | i16 × nBeams | bearings, 0.01° |
//!
//! `OculusSimplePingResult2` (v2), 202 bytes with the header:
//!
//! | offset | type | field |
//! |---:|---|---|
//! | 0 | fire v2 | `fireMessage` (89 bytes, header included) |
//! | 89 | u32 | `pingId` |
//! | 93 | u32 | `status` |
//! | 97 | f64 | `frequency` (Hz) |
//! | 105 | f64 | `temperature` (°C) |
//! | 113 | f64 | `pressure` (bar) |
//! | 121 | f64 | `heading` (°) |
//! | 129 | f64 | `pitch` (°) |
//! | 137 | f64 | `roll` (°) |
//! | 145 | f64 | `speedOfSoundUsed` (m/s) |
//! | 153 | f64 | `pingStartTime` (s since sonar power-up) |
//! | 161 | u8 | `dataSize` |
//! | 162 | f64 | `rangeResolution` (m) |
//! | 170 | u16 | `nRanges` |
//! | 172 | u16 | `nBeams` |
//! | 174 | u32 × 4 | `spare0..spare3` |
//! | 190 | u32 | `imageOffset` |
//! | 194 | u32 | `imageSize` |
//! | 198 | u32 | `messageSize` |
//! | 202 | i16 × nBeams | bearings, 0.01° |
//!
//! The image is `nRanges` rows of `nBeams` samples (range-major); with a row
//! gain each row is `4 + nBeams × sample` bytes, the gain first.

use crate::fire::{FireMessage, SimpleFire, SimpleFire2};
use crate::wire::{put_f64, put_i16, put_u16, put_u32, put_u8, sat_u32, Reader};
use crate::{msg_id, MessageHeader, OculusError};

/// A sanity cap on `nBeams` (the M-series forms 256 or 512 beams).
pub const MAX_BEAMS: u16 = 1024;

/// `DataSizeType` (liboculus `thirdparty/Oculus/Oculus.h`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum DataSize {
    #[default]
    Bits8 = 0,
    Bits16 = 1,
    Bits24 = 2,
    Bits32 = 3,
}

impl DataSize {
    /// The enum for a wire value.
    pub fn from_u8(v: u8) -> Result<Self, OculusError> {
        match v {
            0 => Ok(Self::Bits8),
            1 => Ok(Self::Bits16),
            2 => Ok(Self::Bits24),
            3 => Ok(Self::Bits32),
            _ => Err(OculusError::InvalidField {
                field: "data_size",
                found: u64::from(v),
                expected: "0 (8 bit), 1 (16 bit), 2 (24 bit) or 3 (32 bit)",
            }),
        }
    }

    /// Bytes per sample.
    pub fn bytes(self) -> u8 {
        match self {
            Self::Bits8 => 1,
            Self::Bits16 => 2,
            Self::Bits24 => 3,
            Self::Bits32 => 4,
        }
    }
}

/// Which struct the message carried.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum PingVersion {
    /// `OculusSimplePingResult` (`msgVersion` 0 or 1).
    V1,
    /// `OculusSimplePingResult2` (`msgVersion` 2).
    #[default]
    V2,
}

impl PingVersion {
    /// `sizeof` the ping struct, header included (122 or 202).
    pub fn struct_size(self) -> usize {
        match self {
            PingVersion::V1 => SimplePingResult::V1_SIZE,
            PingVersion::V2 => SimplePingResult::V2_SIZE,
        }
    }
}

/// A parsed Simple Ping Result of either version, borrowing the image from
/// the payload. Built by hand (e.g. `..Default::default()`) it is also the
/// input of [`encode_v2`](Self::encode_v2) / [`encode_v1`](Self::encode_v1).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SimplePingResult<'a> {
    /// The message header (for a parsed message, the one passed to `parse`).
    pub header: MessageHeader,
    pub version: PingVersion,
    /// The fire message the sonar echoes (its configuration for this ping).
    pub fire: FireMessage,
    /// An incrementing number.
    pub ping_id: u32,
    pub status: u32,
    pub frequency_hz: f64,
    pub temperature_c: f64,
    pub pressure_bar: f64,
    /// v2 only.
    pub heading_deg: Option<f64>,
    /// v2 only.
    pub pitch_deg: Option<f64>,
    /// v2 only.
    pub roll_deg: Option<f64>,
    /// The speed of sound actually used (may differ from the fire message's).
    pub speed_of_sound_used_mps: f64,
    /// v2: seconds since sonar power-up (microsecond resolution).
    pub ping_start_time_s: Option<f64>,
    /// v1: the raw `uint32_t pingStartTime` (unit not documented).
    pub ping_start_time_raw_v1: Option<u32>,
    pub data_size: DataSize,
    /// Metres per range line.
    pub range_resolution_m: f64,
    pub n_ranges: u16,
    pub n_beams: u16,
    /// v2 `spare0..spare3` (zeros for v1).
    pub spare: [u32; 4],
    /// As on the wire: from the start of the message (the header).
    pub image_offset: u32,
    pub image_size: u32,
    /// As on the wire (not checked: the sources never rely on it).
    pub message_size: u32,
    /// Bearing of each beam, hundredths of a degree.
    pub bearings_centideg: Vec<i16>,
    /// `image_size` bytes from `image_offset`.
    pub image: &'a [u8],
    /// Whether each image row starts with a 4-byte gain (decided from
    /// `image_size`, see the module doc).
    pub has_row_gain: bool,
}

impl<'a> SimplePingResult<'a> {
    /// `sizeof(OculusSimplePingResult)`, header included.
    pub const V1_SIZE: usize = 122;
    /// `sizeof(OculusSimplePingResult2)`, header included.
    pub const V2_SIZE: usize = 202;

    /// Parses a `msgId` 0x23 message. `payload` is what follows the header;
    /// only its first `header.payload_size` bytes are used.
    pub fn parse(header: &MessageHeader, payload: &'a [u8]) -> Result<Self, OculusError> {
        if header.msg_id != msg_id::SIMPLE_PING_RESULT {
            return Err(OculusError::WrongMessageId {
                what: "simple ping result",
                found: header.msg_id,
                expected: msg_id::SIMPLE_PING_RESULT,
            });
        }
        let version = match header.msg_version {
            0 | 1 => PingVersion::V1,
            2 => PingVersion::V2,
            v => {
                return Err(OculusError::UnknownVersion {
                    what: "simple ping result",
                    found: v,
                    expected: "0 or 1 (OculusSimplePingResult) or 2 (OculusSimplePingResult2)",
                })
            }
        };
        let ps = usize::try_from(header.payload_size).unwrap_or(usize::MAX);
        let payload = payload.get(..ps).ok_or(OculusError::Truncated {
            what: "simple ping result payload (header payload_size)",
            needed: ps,
            found: payload.len(),
        })?;
        let fixed = version.struct_size() - MessageHeader::SIZE;
        if payload.len() < fixed {
            return Err(OculusError::Truncated {
                what: match version {
                    PingVersion::V1 => "OculusSimplePingResult",
                    PingVersion::V2 => "OculusSimplePingResult2",
                },
                needed: fixed,
                found: payload.len(),
            });
        }
        let mut r = Reader::new(payload, "simple ping result");
        let mut p = SimplePingResult {
            header: *header,
            version,
            ..Default::default()
        };
        match version {
            PingVersion::V1 => {
                p.fire = FireMessage::V1(SimpleFire::read_payload(&mut r)?);
                p.ping_id = r.u32()?;
                p.status = r.u32()?;
                p.frequency_hz = r.f64()?;
                p.temperature_c = r.f64()?;
                p.pressure_bar = r.f64()?;
                p.speed_of_sound_used_mps = r.f64()?;
                p.ping_start_time_raw_v1 = Some(r.u32()?);
            }
            PingVersion::V2 => {
                p.fire = FireMessage::V2(SimpleFire2::read_payload(&mut r)?);
                p.ping_id = r.u32()?;
                p.status = r.u32()?;
                p.frequency_hz = r.f64()?;
                p.temperature_c = r.f64()?;
                p.pressure_bar = r.f64()?;
                p.heading_deg = Some(r.f64()?);
                p.pitch_deg = Some(r.f64()?);
                p.roll_deg = Some(r.f64()?);
                p.speed_of_sound_used_mps = r.f64()?;
                p.ping_start_time_s = Some(r.f64()?);
            }
        }
        p.data_size = DataSize::from_u8(r.u8()?)?;
        p.range_resolution_m = r.f64()?;
        p.n_ranges = r.u16()?;
        p.n_beams = r.u16()?;
        if version == PingVersion::V2 {
            p.spare = r.array(Reader::u32)?;
        }
        p.image_offset = r.u32()?;
        p.image_size = r.u32()?;
        p.message_size = r.u32()?;

        if p.n_beams == 0 || p.n_beams > MAX_BEAMS {
            return Err(OculusError::InvalidField {
                field: "n_beams",
                found: u64::from(p.n_beams),
                expected: "1..=1024",
            });
        }
        let bearings_end = fixed + 2 * usize::from(p.n_beams);
        if payload.len() < bearings_end {
            return Err(OculusError::Truncated {
                what: "bearing table (n_beams × i16 after the ping struct)",
                needed: bearings_end,
                found: payload.len(),
            });
        }
        let mut br = Reader::new(&payload[fixed..bearings_end], "bearing table");
        p.bearings_centideg = (0..p.n_beams).map(|_| br.i16()).collect::<Result<_, _>>()?;

        let min_offset = MessageHeader::SIZE + bearings_end;
        let offset = usize::try_from(p.image_offset).unwrap_or(usize::MAX);
        if offset < min_offset {
            return Err(OculusError::ImageOverlapsBearings {
                offset: p.image_offset,
                min: min_offset,
            });
        }
        let start = offset - MessageHeader::SIZE;
        let end = start.checked_add(usize::try_from(p.image_size).unwrap_or(usize::MAX));
        p.image = end
            .and_then(|end| payload.get(start..end))
            .ok_or(OculusError::ImagePastEnd {
                offset: p.image_offset,
                size: p.image_size,
                message_len: MessageHeader::SIZE + payload.len(),
            })?;

        let bps = u64::from(p.data_size.bytes());
        let nr = u64::from(p.n_ranges);
        let nb = u64::from(p.n_beams);
        let without_gain = nr * nb * bps;
        let with_gain = nr * (nb * bps + 4);
        let size = u64::from(p.image_size);
        p.has_row_gain = if nr == 0 && size == 0 {
            p.fire.send_gain()
        } else if size == with_gain {
            true
        } else if size == without_gain {
            false
        } else {
            return Err(OculusError::ImageSizeMismatch {
                found: p.image_size,
                without_gain,
                with_gain,
                n_ranges: p.n_ranges,
                n_beams: p.n_beams,
                bytes_per_sample: p.data_size.bytes(),
            });
        };
        Ok(p)
    }

    /// Bytes per image row (gain included).
    pub fn row_stride(&self) -> usize {
        usize::from(self.n_beams) * usize::from(self.data_size.bytes())
            + if self.has_row_gain { 4 } else { 0 }
    }

    /// The samples of range line `row` (gain excluded), `None` past the end.
    pub fn row_samples(&self, row: u16) -> Option<&'a [u8]> {
        let stride = self.row_stride();
        let start = usize::from(row) * stride + if self.has_row_gain { 4 } else { 0 };
        let len = usize::from(self.n_beams) * usize::from(self.data_size.bytes());
        if row >= self.n_ranges {
            return None;
        }
        self.image.get(start..start + len)
    }

    /// The raw 4-byte gain in front of row `row` (little-endian u32), when
    /// rows carry one.
    pub fn row_gain_raw(&self, row: u16) -> Option<u32> {
        if !self.has_row_gain || row >= self.n_ranges {
            return None;
        }
        let start = usize::from(row) * self.row_stride();
        let b = self.image.get(start..start + 4)?;
        Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// The row gain read as an `f32`, as liboculus (`GainData<float>`) and
    /// oculus_driver (`float32` gains, samples divided by `sqrt(gain)`) do.
    pub fn row_gain(&self, row: u16) -> Option<f32> {
        self.row_gain_raw(row).map(f32::from_bits)
    }

    /// One sample (little-endian, 1 to 4 bytes) at (`row`, `beam`).
    pub fn sample(&self, row: u16, beam: u16) -> Option<u32> {
        if beam >= self.n_beams {
            return None;
        }
        let row = self.row_samples(row)?;
        let bps = usize::from(self.data_size.bytes());
        let s = row.get(usize::from(beam) * bps..usize::from(beam) * bps + bps)?;
        Some(
            s.iter()
                .rev()
                .fold(0u32, |acc, b| (acc << 8) | u32::from(*b)),
        )
    }

    /// A full `OculusSimplePingResult2` message (`msgVersion` 2): header,
    /// struct, bearing table and image. `n_beams` is written as
    /// `bearings_centideg.len()` (at most 65535), `image_offset`,
    /// `image_size`, `message_size` and `payload_size` are computed; the
    /// fire echo is written as v2 (a v1 echo gets zero `ext_flags`).
    pub fn encode_v2(&self, src: u16, dst: u16) -> Vec<u8> {
        self.encode(PingVersion::V2, src, dst)
    }

    /// A full `OculusSimplePingResult` message (`msgVersion` 1), as
    /// [`encode_v2`](Self::encode_v2); heading/pitch/roll and spares are
    /// dropped, `ping_start_time_raw_v1` (or 0) is written.
    pub fn encode_v1(&self, src: u16, dst: u16) -> Vec<u8> {
        self.encode(PingVersion::V1, src, dst)
    }

    fn encode(&self, version: PingVersion, src: u16, dst: u16) -> Vec<u8> {
        let nb = self.bearings_centideg.len().min(usize::from(u16::MAX));
        let image_offset = version.struct_size() + 2 * nb;
        let message_size = image_offset + self.image.len();
        let mut out = Vec::with_capacity(message_size);
        let msg_version = match version {
            PingVersion::V1 => 1,
            PingVersion::V2 => 2,
        };
        MessageHeader {
            spare2: self.header.spare2,
            ..MessageHeader::new(
                src,
                dst,
                msg_id::SIMPLE_PING_RESULT,
                msg_version,
                sat_u32(message_size - MessageHeader::SIZE),
            )
        }
        .write_to(&mut out);
        match version {
            PingVersion::V1 => self.fire.to_v1().write_payload(&mut out),
            PingVersion::V2 => self.fire.to_v2().write_payload(&mut out),
        }
        put_u32(&mut out, self.ping_id);
        put_u32(&mut out, self.status);
        put_f64(&mut out, self.frequency_hz);
        put_f64(&mut out, self.temperature_c);
        put_f64(&mut out, self.pressure_bar);
        match version {
            PingVersion::V1 => {
                put_f64(&mut out, self.speed_of_sound_used_mps);
                put_u32(&mut out, self.ping_start_time_raw_v1.unwrap_or(0));
            }
            PingVersion::V2 => {
                put_f64(&mut out, self.heading_deg.unwrap_or(0.0));
                put_f64(&mut out, self.pitch_deg.unwrap_or(0.0));
                put_f64(&mut out, self.roll_deg.unwrap_or(0.0));
                put_f64(&mut out, self.speed_of_sound_used_mps);
                put_f64(&mut out, self.ping_start_time_s.unwrap_or(0.0));
            }
        }
        put_u8(&mut out, self.data_size as u8);
        put_f64(&mut out, self.range_resolution_m);
        put_u16(&mut out, self.n_ranges);
        put_u16(&mut out, nb as u16);
        if version == PingVersion::V2 {
            for s in self.spare {
                put_u32(&mut out, s);
            }
        }
        put_u32(&mut out, sat_u32(image_offset));
        put_u32(&mut out, sat_u32(self.image.len()));
        put_u32(&mut out, sat_u32(message_size));
        for b in &self.bearings_centideg[..nb] {
            put_i16(&mut out, *b);
        }
        out.extend_from_slice(self.image);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fire::flags;

    fn bearings(n: u16) -> Vec<i16> {
        (0..n).map(|i| -6500 + i as i16 * 50).collect()
    }

    fn v2_sample<'a>(
        image: &'a [u8],
        n_ranges: u16,
        n_beams: u16,
        gain: bool,
    ) -> SimplePingResult<'a> {
        SimplePingResult {
            version: PingVersion::V2,
            fire: FireMessage::V2(SimpleFire2 {
                master_mode: 2,
                flags: flags::RANGE_AS_METERS
                    | flags::SIMPLE_RETURN
                    | if gain { flags::SEND_GAIN } else { 0 },
                range_m: 10.0,
                gain_percent: 50.0,
                ..Default::default()
            }),
            ping_id: 42,
            status: 7,
            frequency_hz: 1.2e6,
            temperature_c: 11.5,
            pressure_bar: 2.25,
            heading_deg: Some(90.0),
            pitch_deg: Some(-1.5),
            roll_deg: Some(0.5),
            speed_of_sound_used_mps: 1497.0,
            ping_start_time_s: Some(1234.567891),
            data_size: DataSize::Bits8,
            range_resolution_m: 0.01,
            n_ranges,
            n_beams,
            spare: [0, 1, 2, 3],
            bearings_centideg: bearings(n_beams),
            image,
            has_row_gain: gain,
            ..Default::default()
        }
    }

    #[test]
    fn v2_layout_and_round_trip() {
        let (nr, nb) = (5u16, 4u16);
        let image: Vec<u8> = (0..nr as usize * nb as usize).map(|i| i as u8).collect();
        let p = v2_sample(&image, nr, nb, false);
        let b = p.encode_v2(0x10, 0x20);
        assert_eq!(b.len(), 202 + 2 * 4 + 20);
        let h = MessageHeader::parse(&b).unwrap();
        assert_eq!(h.msg_id, 0x23);
        assert_eq!(h.msg_version, 2);
        assert_eq!(h.payload_size as usize, b.len() - 16);
        // Offsets from the source layout.
        assert_eq!(u32::from_le_bytes(b[89..93].try_into().unwrap()), 42); // pingId
        assert_eq!(u32::from_le_bytes(b[93..97].try_into().unwrap()), 7); // status
        assert_eq!(f64::from_le_bytes(b[97..105].try_into().unwrap()), 1.2e6);
        assert_eq!(f64::from_le_bytes(b[121..129].try_into().unwrap()), 90.0); // heading
        assert_eq!(f64::from_le_bytes(b[145..153].try_into().unwrap()), 1497.0);
        assert_eq!(
            f64::from_le_bytes(b[153..161].try_into().unwrap()),
            1234.567891
        );
        assert_eq!(b[161], 0); // dataSize
        assert_eq!(f64::from_le_bytes(b[162..170].try_into().unwrap()), 0.01);
        assert_eq!(u16::from_le_bytes(b[170..172].try_into().unwrap()), 5);
        assert_eq!(u16::from_le_bytes(b[172..174].try_into().unwrap()), 4);
        assert_eq!(u32::from_le_bytes(b[186..190].try_into().unwrap()), 3); // spare3
        assert_eq!(u32::from_le_bytes(b[190..194].try_into().unwrap()), 210); // imageOffset
        assert_eq!(u32::from_le_bytes(b[194..198].try_into().unwrap()), 20); // imageSize
        assert_eq!(u32::from_le_bytes(b[198..202].try_into().unwrap()), 230); // messageSize
        assert_eq!(i16::from_le_bytes(b[202..204].try_into().unwrap()), -6500);
        assert_eq!(&b[210..], &image[..]);

        let q = SimplePingResult::parse(&h, &b[16..]).unwrap();
        let expect = SimplePingResult {
            header: h,
            image_offset: 210,
            image_size: 20,
            message_size: 230,
            ..p.clone()
        };
        assert_eq!(q, expect);
        assert_eq!(q.sample(1, 2), Some(6));
        assert_eq!(q.row_samples(4), Some(&image[16..20]));
        assert_eq!(q.row_samples(5), None);
        assert_eq!(q.row_gain(0), None);
        assert_eq!(q.encode_v2(0x10, 0x20), b);
    }

    #[test]
    fn v2_row_gain_and_16_bit() {
        let (nr, nb) = (3u16, 2u16);
        let mut image = Vec::new();
        for r in 0..nr {
            image.extend_from_slice(&(1.5f32 * f32::from(r + 1)).to_bits().to_le_bytes());
            for bm in 0..nb {
                image.extend_from_slice(&(1000 * r + bm).to_le_bytes());
            }
        }
        let mut p = v2_sample(&image, nr, nb, true);
        p.data_size = DataSize::Bits16;
        let b = p.encode_v2(1, 2);
        let h = MessageHeader::parse(&b).unwrap();
        let q = SimplePingResult::parse(&h, &b[16..]).unwrap();
        assert!(q.has_row_gain);
        assert_eq!(q.row_stride(), 8);
        assert_eq!(q.row_gain(2), Some(4.5));
        assert_eq!(q.sample(2, 1), Some(2001));
        assert_eq!(q.sample(0, 2), None);
    }

    #[test]
    fn v1_layout_and_round_trip() {
        let (nr, nb) = (2u16, 3u16);
        let image = [9u8; 6];
        let mut p = v2_sample(&image, nr, nb, false);
        p.version = PingVersion::V1;
        p.fire = FireMessage::V1(p.fire.to_v1());
        p.heading_deg = None;
        p.pitch_deg = None;
        p.roll_deg = None;
        p.ping_start_time_s = None;
        p.ping_start_time_raw_v1 = Some(99);
        p.spare = [0; 4];
        let b = p.encode_v1(3, 4);
        assert_eq!(b.len(), 122 + 6 + 6);
        assert_eq!(u32::from_le_bytes(b[53..57].try_into().unwrap()), 42); // pingId
        assert_eq!(f64::from_le_bytes(b[85..93].try_into().unwrap()), 1497.0);
        assert_eq!(u32::from_le_bytes(b[93..97].try_into().unwrap()), 99); // pingStartTime
        assert_eq!(b[97], 0); // dataSize
        assert_eq!(u16::from_le_bytes(b[106..108].try_into().unwrap()), 2);
        assert_eq!(u16::from_le_bytes(b[108..110].try_into().unwrap()), 3);
        assert_eq!(u32::from_le_bytes(b[110..114].try_into().unwrap()), 128);
        assert_eq!(u32::from_le_bytes(b[114..118].try_into().unwrap()), 6);
        assert_eq!(u32::from_le_bytes(b[118..122].try_into().unwrap()), 134);
        let h = MessageHeader::parse(&b).unwrap();
        assert_eq!(h.msg_version, 1);
        let q = SimplePingResult::parse(&h, &b[16..]).unwrap();
        assert_eq!(
            q,
            SimplePingResult {
                header: h,
                image_offset: 128,
                image_size: 6,
                message_size: 134,
                ..p.clone()
            }
        );
        // msgVersion 0 is v1 too.
        let h0 = MessageHeader {
            msg_version: 0,
            ..h
        };
        assert_eq!(
            SimplePingResult::parse(&h0, &b[16..]).unwrap().version,
            PingVersion::V1
        );
    }

    fn set_u32(b: &mut [u8], at: usize, v: u32) {
        b[at..at + 4].copy_from_slice(&v.to_le_bytes());
    }

    #[test]
    fn named_errors() {
        let image = [0u8; 8];
        let b = v2_sample(&image, 2, 4, false).encode_v2(0, 0);
        let h = MessageHeader::parse(&b).unwrap();
        let pl = &b[16..];

        let bad = MessageHeader {
            msg_version: 3,
            ..h
        };
        assert!(matches!(
            SimplePingResult::parse(&bad, pl),
            Err(OculusError::UnknownVersion { found: 3, .. })
        ));
        let bad = MessageHeader { msg_id: 0x15, ..h };
        assert!(matches!(
            SimplePingResult::parse(&bad, pl),
            Err(OculusError::WrongMessageId { .. })
        ));
        assert!(matches!(
            SimplePingResult::parse(&h, &pl[..pl.len() - 1]),
            Err(OculusError::Truncated { .. })
        ));
        let short = MessageHeader {
            payload_size: 100,
            ..h
        };
        assert!(matches!(
            SimplePingResult::parse(&short, pl),
            Err(OculusError::Truncated {
                needed: 186,
                found: 100,
                ..
            })
        ));

        let mut m = b.clone();
        m[172..174].copy_from_slice(&0u16.to_le_bytes());
        assert!(matches!(
            SimplePingResult::parse(&h, &m[16..]),
            Err(OculusError::InvalidField {
                field: "n_beams",
                found: 0,
                ..
            })
        ));
        let mut m = b.clone();
        m[172..174].copy_from_slice(&5000u16.to_le_bytes());
        assert!(matches!(
            SimplePingResult::parse(&h, &m[16..]),
            Err(OculusError::InvalidField {
                field: "n_beams",
                found: 5000,
                ..
            })
        ));
        let mut m = b.clone();
        m[161] = 9;
        assert!(matches!(
            SimplePingResult::parse(&h, &m[16..]),
            Err(OculusError::InvalidField {
                field: "data_size",
                found: 9,
                ..
            })
        ));
        let mut m = b.clone();
        set_u32(&mut m, 190, 205);
        assert!(matches!(
            SimplePingResult::parse(&h, &m[16..]),
            Err(OculusError::ImageOverlapsBearings {
                offset: 205,
                min: 210
            })
        ));
        let mut m = b.clone();
        set_u32(&mut m, 194, 9);
        assert!(matches!(
            SimplePingResult::parse(&h, &m[16..]),
            Err(OculusError::ImagePastEnd {
                offset: 210,
                size: 9,
                message_len: 218
            })
        ));
        let mut m = b.clone();
        set_u32(&mut m, 190, u32::MAX);
        assert!(matches!(
            SimplePingResult::parse(&h, &m[16..]),
            Err(OculusError::ImagePastEnd { .. })
        ));
        let mut m = b.clone();
        set_u32(&mut m, 194, 7);
        assert!(matches!(
            SimplePingResult::parse(&h, &m[16..]),
            Err(OculusError::ImageSizeMismatch {
                found: 7,
                without_gain: 8,
                with_gain: 16,
                ..
            })
        ));
    }
}
