//! netinspect-oculus: the network protocol of the Blueprint Subsea Oculus
//! M-series multibeam sonars (M750d, M1200d, …), written from public sources.
//!
//! Sources (all layouts are `#pragma pack(push, 1)`, little-endian):
//! - `apl-ocean-engineering/liboculus`, `thirdparty/Oculus/Oculus.h` (commit
//!   0c4ae54; Blueprint Subsea's Oculus Viewer header, GPL): every struct and
//!   enum here; `include/liboculus/Constants.h` (ports 52100 / 52102, flag
//!   bits); `include/liboculus/SimplePingResult.h`, `lib/DataRx.cpp`,
//!   `lib/StatusRx.cpp`, `lib/SonarStatus.cpp`, `lib/SonarConfiguration.cpp`.
//! - `ENSTABretagneRobotics/oculus_driver`, `include/oculus_driver/Oculus.h`,
//!   `include/oculus_driver/OculusMessage.h`, `include/oculus_driver/Recorder.h`,
//!   `src/Recorder.cpp` (a second copy of the layouts; ping v1/v2 dispatch;
//!   `.oculus` files).
//!
//! Modules:
//! - [`header`]: [`MessageHeader`], in front of every message.
//! - [`fire`]: [`SimpleFire`] (v1) / [`SimpleFire2`] (v2), the client's
//!   "start pinging with these settings".
//! - [`ping`]: [`SimplePingResult`] v1 and v2, with bearings and image.
//! - [`status`]: [`StatusMessage`], the UDP status broadcast.
//! - [`reassembler`]: [`Reassembler`], messages out of the TCP stream.
//! - [`log`]: [`LogReader`] / [`LogWriter`] for ViewPoint `.oculus` files.
//!
//! Message ids (`OculusMessageType`) and struct sizes (header included):
//!
//! | msg_id | name | struct | bytes |
//! |---:|---|---|---:|
//! | — | header | `OculusMessageHeader` | 16 |
//! | 0x15 | `messageSimpleFire` v1 | `OculusSimpleFireMessage` | 53 |
//! | 0x15 | `messageSimpleFire` v2 (`msgVersion` 2) | `OculusSimpleFireMessage2` | 89 |
//! | 0x22 | `messagePingResult` | (full return, layout undocumented) | — |
//! | 0x23 | `messageSimplePingResult` v1 | `OculusSimplePingResult` + i16 × nBeams + image | 122 + … |
//! | 0x23 | `messageSimplePingResult` v2 (`msgVersion` 2) | `OculusSimplePingResult2` + i16 × nBeams + image | 202 + … |
//! | 0x55 | `messageUserConfig` | `OculusUserConfigMessage` (ipAddr, ipMask, dhcpEnable u32) | 28 |
//! | 0x80 | `messageLogs` | text after the header (liboculus `DataRx.cpp`) | — |
//! | 0xff | `messageDummy` | header only | 16 |
//! | (UDP) | status broadcast | `OculusStatusMsg` | 142 |
//!
//! `.oculus` files: `RmLogHeader` 48 bytes, `RmLogItem` 40 bytes (natural
//! alignment, not packed), see [`log`].

pub mod error;
pub mod fire;
pub mod header;
pub mod log;
pub mod ping;
pub mod reassembler;
pub mod status;
mod wire;

pub use error::OculusError;
pub use fire::{FireMessage, SimpleFire, SimpleFire2};
pub use header::MessageHeader;
pub use log::{LogFileHeader, LogItemHeader, LogReader, LogRecord, LogWriter, LoggedMessage};
pub use ping::{DataSize, PingVersion, SimplePingResult, MAX_BEAMS};
pub use reassembler::{Reassembler, ReassemblerStats, DEFAULT_MAX_PAYLOAD};
pub use status::{StatusMessage, VersionInfo};

/// `OCULUS_CHECK_ID`, the first field of every header (bytes 0x53 0x4f).
pub const OCULUS_ID: u16 = 0x4f53;
/// TCP port of the data connection (liboculus `Constants.h` `DataPort`).
pub const DATA_TCP_PORT: u16 = 52100;
/// UDP port of the status broadcast (liboculus `Constants.h`
/// `StatusBroadcastPort`).
pub const STATUS_UDP_PORT: u16 = 52102;

/// `OculusMessageType` (liboculus `thirdparty/Oculus/Oculus.h`).
pub mod msg_id {
    /// `messageSimpleFire`.
    pub const SIMPLE_FIRE: u16 = 0x15;
    /// `messagePingResult` (full return message).
    pub const PING_RESULT: u16 = 0x22;
    /// `messageSimplePingResult`.
    pub const SIMPLE_PING_RESULT: u16 = 0x23;
    /// `messageUserConfig`.
    pub const USER_CONFIG: u16 = 0x55;
    /// `messageLogs`.
    pub const LOGS: u16 = 0x80;
    /// `messageDummy`.
    pub const DUMMY: u16 = 0xff;
    /// Every id above.
    pub const ALL: [u16; 6] = [
        SIMPLE_FIRE,
        PING_RESULT,
        SIMPLE_PING_RESULT,
        USER_CONFIG,
        LOGS,
        DUMMY,
    ];
}

#[cfg(test)]
mod tests {
    use super::*;

    /// xorshift64*, so the test needs no `rand`.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }
        fn bytes(&mut self, n: usize) -> Vec<u8> {
            (0..n).map(|_| self.next() as u8).collect()
        }
    }

    /// Counts of the rejections by kind, over every `exercise`.
    type Counts = std::collections::BTreeMap<&'static str, usize>;

    fn count<T>(c: &mut Counts, r: Result<T, OculusError>) {
        if let Err(e) = r {
            *c.entry(e.kind()).or_default() += 1;
        }
    }

    /// Every parser on `buf`; the ping parser's and the log reader's
    /// rejections counted into `c`.
    fn exercise_counted(buf: &[u8], c: &mut Counts) {
        exercise(buf);
        match MessageHeader::parse(buf) {
            Ok(h) => count(c, SimplePingResult::parse(&h, buf.get(16..).unwrap_or(&[]))),
            Err(e) => count::<()>(c, Err(e)),
        }
        match LogReader::new(buf) {
            Ok(mut l) => {
                while let Some(m) = l.next_message() {
                    count(c, m);
                }
            }
            Err(e) => count::<()>(c, Err(e)),
        }
    }

    fn exercise(buf: &[u8]) {
        let _ = MessageHeader::parse(buf);
        let _ = StatusMessage::parse(buf);
        for id in msg_id::ALL {
            for v in 0..4 {
                let h = MessageHeader::new(0, 0, id, v, buf.len() as u32);
                let _ = SimplePingResult::parse(&h, buf);
                let _ = FireMessage::decode(&h, buf);
                let _ = SimpleFire::decode(&h, buf);
                let _ = SimpleFire2::decode(&h, buf);
            }
        }
        if let Ok(h) = MessageHeader::parse_any_id(buf) {
            if let Ok(p) = SimplePingResult::parse(&h, buf.get(16..).unwrap_or(&[])) {
                for r in 0..p.n_ranges.saturating_add(1) {
                    let _ = p.row_gain(r);
                    let _ = p.sample(r, 0);
                }
            }
        }
        let mut r = Reassembler::with_max_payload(4096);
        r.push(buf);
        while r.next_message().is_some() {}
        if let Ok(mut l) = LogReader::new(buf) {
            while l.next_message().is_some() {}
        }
    }

    #[test]
    fn sizes() {
        assert_eq!(MessageHeader::SIZE, 16);
        assert_eq!(SimpleFire::SIZE, 53);
        assert_eq!(SimpleFire2::SIZE, 89);
        assert_eq!(SimplePingResult::V1_SIZE, 122);
        assert_eq!(SimplePingResult::V2_SIZE, 202);
        assert_eq!(StatusMessage::SIZE, 142);
        assert_eq!(LogFileHeader::SIZE, 48);
        assert_eq!(LogItemHeader::SIZE, 40);
    }

    #[test]
    fn random_and_truncated_buffers_never_panic() {
        let mut counts = Counts::new();
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        for _ in 0..3000 {
            let n = (rng.next() % 400) as usize;
            let mut b = rng.bytes(n);
            // Often make it look like a message or a log file.
            match rng.next() % 4 {
                0 if b.len() >= 2 => b[..2].copy_from_slice(&OCULUS_ID.to_le_bytes()),
                1 if b.len() >= 4 => b[..4].copy_from_slice(&log::LOG_FILE_MAGIC.to_le_bytes()),
                _ => {}
            }
            exercise_counted(&b, &mut counts);
        }
        // Valid messages, every truncation and single-byte corruption.
        let image: Vec<u8> = (0..3 * (4 * 2 + 4)).map(|i| i as u8).collect();
        let ping = SimplePingResult {
            fire: FireMessage::V2(SimpleFire2 {
                flags: fire::flags::SEND_GAIN,
                ..Default::default()
            }),
            data_size: DataSize::Bits16,
            n_ranges: 3,
            n_beams: 4,
            bearings_centideg: vec![1, 2, 3, 4],
            image: &image,
            ..Default::default()
        };
        let msgs = [
            ping.encode_v2(1, 2),
            ping.encode_v1(1, 2),
            SimpleFire2::default().encode(1, 2),
            StatusMessage::default().encode(),
        ];
        for m in &msgs {
            for cut in 0..=m.len() {
                exercise_counted(&m[..cut], &mut counts);
            }
            for i in 0..m.len() {
                let mut c = m.clone();
                c[i] ^= 0xff;
                exercise_counted(&c, &mut counts);
            }
        }
        eprintln!("Oculus parsers' rejections by kind: {counts:?}");
        for kind in [
            "truncated",
            "bad_oculus_id",
            "wrong_message_id",
            "bad_log_magic",
        ] {
            assert!(
                counts.get(kind).copied().unwrap_or(0) > 0,
                "{kind}: {counts:?}"
            );
        }
        let h = MessageHeader::parse(&msgs[0]).unwrap();
        let p = SimplePingResult::parse(&h, &msgs[0][16..]).unwrap();
        assert!(p.has_row_gain);
    }
}
