//! Replay producer: the sonar frames of a netinspect recording
//! (`recording.mcap`), in their original order, published on the run's clock.
//!
//! A recorded frame is two messages with the same stamp: `/sonar/frame_meta`
//! (`netinspect.SonarFrameMeta`: geometry, pose, beam table) and
//! `/sonar/frame` (`foxglove.RawImage`, mono8, rows = bins, columns = beams).
//! Both are lossless (f64 and f32 values print in JSON as their shortest
//! round-trip form; the image is base64), so a replayed frame equals the
//! recorded one bit for bit and the detector's measurements are reproduced
//! exactly.
//!
//! Time mapping: the first frame is published at the first ping instant of
//! the run; every later frame keeps its original spacing,
//! `stamp = original stamp + (first ping instant − first original stamp)`,
//! and is published at the first activation at or after that stamp.
//!
//! Sonar logs replay the same way ([`LogReplay`], [`crate::logs`]: the
//! Oculus viewer's `.oculus` logs and ARIS `.aris` recordings; the file is
//! told apart by its first bytes, not its name): each ping at its logged
//! instant (the spacing rounded to the microsecond), through the same
//! conversion as the live driver. A log holds no pose: the frame is stamped with
//! navigation's pose at the ping instant, as the live driver stamps it.
//! When several pings are due at one activation (a log made at a faster
//! ping rate than `time.sonar_period_s`) the newest is published and the
//! others are counted as skipped, as the live driver drops the pings queued
//! before its fire.

use shared_types::{SonarFrame, FRAME_DATA_LEN, MAX_BEAMS, MAX_BINS};
use std::path::{Path, PathBuf};

/// Errors of the replay producer; each names the file and what was wrong.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file cannot be read.
    #[error("replay {path}: cannot read: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not an MCAP file, or a damaged one.
    #[error("replay {path}: not a readable MCAP file: {reason}")]
    Mcap {
        /// File.
        path: PathBuf,
        /// Cause.
        reason: String,
    },
    /// A frame message does not have the expected content.
    #[error("replay {path}: frame at {stamp_ns} ns: {reason}")]
    BadFrame {
        /// File.
        path: PathBuf,
        /// Stamp of the frame.
        stamp_ns: u64,
        /// What was wrong.
        reason: String,
    },
    /// No frames at all.
    #[error("replay {path}: no sonar frames (topics /sonar/frame_meta + /sonar/frame)")]
    Empty {
        /// File.
        path: PathBuf,
    },
    /// A sonar log that cannot be read before its first ping.
    #[error("replay: {0}")]
    Log(#[from] crate::logs::LogError),
    /// A sonar log without a ping.
    #[error("replay {path}: the {format} holds no ping")]
    NoPings {
        /// File.
        path: PathBuf,
        /// Its format's name.
        format: &'static str,
    },
    /// A file that is neither.
    #[error(
        "replay {path}: neither a netinspect recording (MCAP) nor a sonar log (an Oculus \
         viewer .oculus log, an ARIS .aris recording); its first bytes are {head:02x?}"
    )]
    Unknown {
        /// File.
        path: PathBuf,
        /// Its first bytes.
        head: Vec<u8>,
    },
}

/// What a replayed file is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplayKind {
    /// A netinspect recording (MCAP).
    Recording,
    /// A sonar log.
    Log(crate::logs::LogFormat),
}

impl ReplayKind {
    /// The kind of `path`, from its first bytes (the MCAP magic `\x89MCAP`,
    /// a sonar log's, [`crate::logs::LogFormat::of_head`]), whatever its
    /// name; only those bytes are read.
    pub fn of(path: &Path) -> Result<Self, ReplayError> {
        let head = crate::logs::head_of(path, 8).map_err(|source| ReplayError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        if head.starts_with(b"\x89MCAP") {
            return Ok(ReplayKind::Recording);
        }
        crate::logs::LogFormat::of_head(&head)
            .map(ReplayKind::Log)
            .ok_or_else(|| ReplayError::Unknown {
                path: path.to_path_buf(),
                head,
            })
    }
}

/// A replayed file: a netinspect recording or a sonar log.
pub enum ReplaySource {
    /// `recording.mcap`: frames with their recorded pose.
    Recording(Box<Replay>),
    /// `.oculus`, `.aris`: the sonar's own pings.
    Log(Box<LogReplay>),
}

impl ReplaySource {
    /// Opens `path`, told apart by its first bytes ([`ReplayKind::of`]).
    pub fn open(path: &Path) -> Result<Self, ReplayError> {
        match ReplayKind::of(path)? {
            ReplayKind::Log(_) => LogReplay::open(path).map(|r| ReplaySource::Log(Box::new(r))),
            ReplayKind::Recording => {
                Replay::open(path).map(|r| ReplaySource::Recording(Box::new(r)))
            }
        }
    }

    /// Items handed out so far.
    pub fn published(&self) -> u64 {
        match self {
            ReplaySource::Recording(r) => r.published(),
            ReplaySource::Log(r) => r.published(),
        }
    }

    /// True when everything was handed out.
    pub fn finished(&self) -> bool {
        match self {
            ReplaySource::Recording(r) => r.finished(),
            ReplaySource::Log(r) => r.finished(),
        }
    }
}

/// The pings of a sonar log (`.oculus`, `.aris`), at their logged
/// instants.
pub struct LogReplay {
    log: crate::logs::SonarLog,
    /// Logged time of the first ping, s since the epoch.
    first_s: Option<f64>,
    /// Run clock of the first ping, ns.
    origin_ns: Option<u64>,
    /// Next ping, read ahead.
    next: Option<crate::logs::LoggedPing>,
    /// Stamp of the last ping handed out (stamps never go back).
    last_stamp_ns: u64,
    published: u64,
    skipped: u64,
    /// Why the log ended early (a damaged tail), once.
    end_error: Option<String>,
}

/// A ping of a log due now, with its run-clock stamp.
pub struct DuePing {
    /// Its logged instant on the run clock, ns.
    pub stamp_ns: u64,
    /// The ping.
    pub ping: crate::logs::LoggedPing,
}

impl LogReplay {
    /// Opens a log and reads its first ping (so a file without one fails
    /// at start-up).
    pub fn open(path: &Path) -> Result<Self, ReplayError> {
        let log = crate::logs::SonarLog::open(path)?;
        let mut r = Self {
            log,
            first_s: None,
            origin_ns: None,
            next: None,
            last_stamp_ns: 0,
            published: 0,
            skipped: 0,
            end_error: None,
        };
        match r.log.next_ping() {
            Some(Ok(p)) => r.next = Some(p),
            Some(Err(e)) => return Err(e.into()),
            None => {
                return Err(ReplayError::NoPings {
                    path: path.to_path_buf(),
                    format: r.log.format().name(),
                })
            }
        }
        Ok(r)
    }

    /// The log's format.
    pub fn format(&self) -> crate::logs::LogFormat {
        self.log.format()
    }

    /// Pings handed out so far.
    pub fn published(&self) -> u64 {
        self.published
    }

    /// Pings that were due with a newer one at the same activation.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// True when every ping was handed out (or the log ended early).
    pub fn finished(&self) -> bool {
        self.next.is_none()
    }

    /// Why the log ended before its end of file (a damaged or truncated
    /// record), if it did: taken once, for the log.
    pub fn take_end_error(&mut self) -> Option<String> {
        self.end_error.take()
    }

    /// Run-clock stamp of a logged time: the first ping at the run's
    /// first activation, the rest at their logged spacing, rounded to the
    /// microsecond (the Oculus viewer stamps in milliseconds, ARIS in
    /// microseconds; f64 seconds since the epoch hold about 0.2 µs).
    fn stamp_of(&mut self, time_s: f64, now_ns: u64) -> u64 {
        // A ping without a time (not finite) is due with the last one.
        if !time_s.is_finite() {
            return self
                .last_stamp_ns
                .max(*self.origin_ns.get_or_insert(now_ns));
        }
        let first = *self.first_s.get_or_insert(time_s);
        let origin = *self.origin_ns.get_or_insert(now_ns);
        let rel_us = ((time_s - first) * 1e6).round();
        let rel_ns = if rel_us.is_finite() && rel_us > 0.0 {
            (rel_us as u64).saturating_mul(1000)
        } else {
            0
        };
        origin.saturating_add(rel_ns).max(self.last_stamp_ns)
    }

    /// The newest ping due at run time `now_ns` (older ones due at the
    /// same time are skipped and counted).
    pub fn due(&mut self, now_ns: u64) -> Option<DuePing> {
        let mut out = None;
        while let Some(t) = self.next.as_ref().map(|p| p.time_s) {
            let stamp = self.stamp_of(t, now_ns);
            if stamp > now_ns {
                break;
            }
            let Some(ping) = self.next.take() else {
                break;
            };
            if out.is_some() {
                self.skipped += 1;
            } else {
                self.published += 1;
            }
            self.last_stamp_ns = stamp;
            out = Some(DuePing {
                stamp_ns: stamp,
                ping,
            });
            match self.log.next_ping() {
                Some(Ok(p)) => self.next = Some(p),
                Some(Err(e)) => {
                    self.end_error = Some(format!("the log ends early: {e}"));
                }
                None => {}
            }
        }
        out
    }
}

/// Topic of the frame metadata in a recording.
pub const META_TOPIC: &str = "/sonar/frame_meta";
/// Topic of the frame image in a recording.
pub const IMAGE_TOPIC: &str = "/sonar/frame";

/// The frames of one recording, decoded one at a time.
pub struct Replay {
    path: PathBuf,
    stream: mcap::MessageStream<'static>,
    /// Metadata waiting for its image.
    meta: Option<(u64, serde_json::Value)>,
    /// Offset original stamp → run clock, fixed at the first frame.
    offset_ns: Option<i128>,
    /// Next frame, decoded ahead so its due time is known.
    next: Option<(u64, Box<SonarFrame>)>,
    published: u64,
    done: bool,
}

impl Replay {
    /// Opens a recording and decodes its first frame (so a bad file fails at
    /// start-up, not in the middle of a mission).
    ///
    /// The file's bytes stay in memory for the life of the process (the
    /// MCAP stream borrows them); that is the compressed recording, about
    /// 0.3 MB per frame.
    pub fn open(path: &Path) -> Result<Replay, ReplayError> {
        let bytes = std::fs::read(path).map_err(|source| ReplayError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        let stream = mcap::MessageStream::new(bytes).map_err(|e| ReplayError::Mcap {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        let mut r = Replay {
            path: path.to_path_buf(),
            stream,
            meta: None,
            offset_ns: None,
            next: None,
            published: 0,
            done: false,
        };
        r.advance()?;
        if r.next.is_none() {
            return Err(ReplayError::Empty {
                path: path.to_path_buf(),
            });
        }
        Ok(r)
    }

    /// Frames handed out so far.
    pub fn published(&self) -> u64 {
        self.published
    }

    /// True when every frame of the recording was handed out.
    pub fn finished(&self) -> bool {
        self.next.is_none()
    }

    /// The next frame if it is due at run time `now_ns`: the frame, with its
    /// stamp mapped onto the run clock in `header.stamp_ns`.
    pub fn due(&mut self, now_ns: u64) -> Result<Option<Box<SonarFrame>>, ReplayError> {
        let Some((orig, _)) = self.next.as_ref() else {
            return Ok(None);
        };
        let orig = *orig;
        let offset = *self.offset_ns.get_or_insert(now_ns as i128 - orig as i128);
        let stamp = (orig as i128 + offset).max(0) as u64;
        if stamp > now_ns {
            return Ok(None);
        }
        let Some((_, mut frame)) = self.next.take() else {
            return Ok(None);
        };
        frame.header.stamp_ns = stamp;
        self.published += 1;
        self.advance()?;
        Ok(Some(frame))
    }

    fn bad(&self, stamp_ns: u64, reason: impl Into<String>) -> ReplayError {
        ReplayError::BadFrame {
            path: self.path.clone(),
            stamp_ns,
            reason: reason.into(),
        }
    }

    /// Decodes the next complete frame into `self.next`.
    fn advance(&mut self) -> Result<(), ReplayError> {
        while !self.done {
            let Some(m) = self.stream.next() else {
                self.done = true;
                break;
            };
            let m = m.map_err(|e| ReplayError::Mcap {
                path: self.path.clone(),
                reason: e.to_string(),
            })?;
            let topic = m.channel.topic.as_str();
            if topic != META_TOPIC && topic != IMAGE_TOPIC {
                continue;
            }
            let v: serde_json::Value = serde_json::from_slice(&m.data)
                .map_err(|e| self.bad(m.log_time, format!("{topic}: not JSON: {e}")))?;
            if topic == META_TOPIC {
                let stamp = v["header"]["stamp_ns"]
                    .as_u64()
                    .ok_or_else(|| self.bad(m.log_time, "frame_meta without header.stamp_ns"))?;
                self.meta = Some((stamp, v));
                continue;
            }
            let stamp = shared_types::time::from_sec_nsec(
                v["timestamp"]["sec"].as_u64().unwrap_or(0),
                v["timestamp"]["nsec"].as_u64().unwrap_or(0),
            )
            .ok_or_else(|| self.bad(m.log_time, "image timestamp out of range"))?;
            let Some((meta_stamp, meta)) = self.meta.take() else {
                return Err(self.bad(stamp, "image without frame_meta before it"));
            };
            if meta_stamp != stamp {
                return Err(self.bad(
                    stamp,
                    format!("image stamp differs from its frame_meta ({meta_stamp} ns)"),
                ));
            }
            let frame = self.decode(stamp, &meta, &v)?;
            self.next = Some((stamp, frame));
            return Ok(());
        }
        Ok(())
    }

    fn decode(
        &self,
        stamp: u64,
        meta: &serde_json::Value,
        img: &serde_json::Value,
    ) -> Result<Box<SonarFrame>, ReplayError> {
        use base64::Engine as _;
        let num = |k: &str| {
            meta[k]
                .as_f64()
                .ok_or_else(|| self.bad(stamp, format!("frame_meta.{k} missing or not a number")))
        };
        let n_beams = meta["n_beams"].as_u64().unwrap_or(u64::MAX) as usize;
        let n_bins = meta["n_bins"].as_u64().unwrap_or(u64::MAX) as usize;
        if n_beams == 0 || n_beams > MAX_BEAMS || n_bins == 0 || n_bins > MAX_BINS {
            return Err(self.bad(
                stamp,
                format!("{n_beams} beams x {n_bins} bins outside 1..={MAX_BEAMS} x 1..={MAX_BINS}"),
            ));
        }
        if img["width"].as_u64() != Some(n_beams as u64)
            || img["height"].as_u64() != Some(n_bins as u64)
            || img["encoding"].as_str() != Some("mono8")
        {
            return Err(self.bad(
                stamp,
                format!("image is not mono8 {n_beams}x{n_bins} as its frame_meta says"),
            ));
        }
        let data = base64::engine::general_purpose::STANDARD
            .decode(img["data"].as_str().unwrap_or(""))
            .map_err(|e| self.bad(stamp, format!("image data: {e}")))?;
        if data.len() != n_beams * n_bins || data.len() > FRAME_DATA_LEN {
            return Err(self.bad(
                stamp,
                format!(
                    "image has {} bytes, expected {n_beams} x {n_bins} = {}",
                    data.len(),
                    n_beams * n_bins
                ),
            ));
        }
        let az = meta["beam_azimuth_rad"]
            .as_array()
            .filter(|a| a.len() == n_beams)
            .ok_or_else(|| self.bad(stamp, format!("beam_azimuth_rad is not {n_beams} numbers")))?;
        let pose = meta["pose_ned"]
            .as_array()
            .filter(|a| a.len() == 6)
            .ok_or_else(|| self.bad(stamp, "pose_ned is not 6 numbers"))?;
        let mut f = SonarFrame::new_boxed();
        f.header.seq = meta["header"]["seq"].as_u64().unwrap_or(0);
        f.header.stamp_ns = stamp;
        f.set_producer_name(meta["producer"].as_str().unwrap_or("replay"));
        f.n_beams = n_beams as u32;
        f.n_bins = n_bins as u32;
        f.range_start_m = num("range_start_m")?;
        f.range_step_m = num("range_step_m")?;
        f.sound_speed_mps = num("sound_speed_mps")?;
        f.frequency_hz = num("frequency_hz")?;
        f.vertical_fov_rad = num("vertical_fov_rad")?;
        for (dst, v) in f.pose_ned.iter_mut().zip(pose) {
            *dst = v.as_f64().unwrap_or(f64::NAN);
        }
        f.pose_valid = u32::from(meta["pose_valid"].as_bool().unwrap_or(false));
        for (dst, v) in f.beam_azimuth_rad.iter_mut().zip(az) {
            *dst = v
                .as_f64()
                .ok_or_else(|| self.bad(stamp, "beam_azimuth_rad holds a non-number"))?
                as f32;
        }
        f.data[..data.len()].copy_from_slice(&data);
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_and_non_mcap_files_are_named_errors() {
        let e = Replay::open(Path::new("/nonexistent/recording.mcap"))
            .err()
            .unwrap();
        assert!(e.to_string().contains("/nonexistent/recording.mcap"), "{e}");
        let p = std::env::temp_dir().join(format!("ni_replay_bad_{}.mcap", std::process::id()));
        std::fs::write(&p, b"not an mcap file").unwrap();
        let e = Replay::open(&p).err().unwrap();
        assert!(matches!(e, ReplayError::Mcap { .. }), "{e}");
        let _ = std::fs::remove_file(&p);
    }

    /// A log of messages `(time_s, msg_id)` with 4-byte payloads.
    fn oculus_log(name: &str, msgs: &[(f64, u16)], tail: &[u8]) -> PathBuf {
        use netinspect_oculus::{LogWriter, MessageHeader};
        let p = std::env::temp_dir().join(format!("ni_{name}_{}.oculus", std::process::id()));
        let mut w = LogWriter::new(Vec::new(), 1.7e9).unwrap();
        for (k, (t, id)) in msgs.iter().enumerate() {
            let mut m = MessageHeader::new(0, 0, *id, 2, 4).to_bytes().to_vec();
            m.extend_from_slice(&(k as u32).to_le_bytes());
            w.write_message(*t, &m).unwrap();
        }
        let mut bytes = w.into_inner().unwrap();
        bytes.extend_from_slice(tail);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    /// The pings of a log at their logged spacing from the first
    /// activation (other messages skipped); two due at one activation: the
    /// newer is handed out and the older counted; a truncated last record
    /// ends the log with its reason; the file kind is read from its bytes.
    #[test]
    fn an_oculus_log_replays_its_pings_at_their_logged_spacing() {
        let ping = netinspect_oculus::msg_id::SIMPLE_PING_RESULT;
        let t0 = 1.7e9 + 12.345;
        let p = oculus_log(
            "replay_log",
            &[
                (t0, ping),
                (t0 + 0.1, 0x55),
                (t0 + 0.8, ping),
                (t0 + 1.5, ping),
                (t0 + 1.6, ping),
            ],
            &[0xdd, 0xcc, 0xbb, 0xaa, 40, 0],
        );
        let ReplaySource::Log(mut r) = ReplaySource::open(&p).unwrap() else {
            panic!("not read as an Oculus log");
        };
        let s = 1_000_000_000u64;
        let payload = |d: &DuePing| match &d.ping.body {
            crate::logs::PingBody::Oculus { payload, .. } => payload.clone(),
            other => panic!("{other:?}"),
        };
        let first = r.due(10 * s).unwrap();
        assert_eq!(first.stamp_ns, 10 * s);
        assert_eq!(payload(&first), 0u32.to_le_bytes());
        assert!(r.due(10 * s + 700_000_000).is_none());
        let second = r.due(10 * s + 800_000_000).unwrap();
        assert_eq!(second.stamp_ns, 10 * s + 800_000_000);
        assert_eq!(payload(&second), 2u32.to_le_bytes());
        // 1.5 and 1.6 s are both due at 1.6 s: the newer one.
        let third = r.due(10 * s + 1_600_000_000).unwrap();
        assert_eq!(third.stamp_ns, 10 * s + 1_600_000_000);
        assert_eq!(payload(&third), 4u32.to_le_bytes());
        assert_eq!((r.published(), r.skipped()), (3, 1));
        assert!(r.finished());
        let why = r.take_end_error().unwrap();
        assert!(why.contains("Oculus log after 4 pings"), "{why}");
        let _ = std::fs::remove_file(&p);
    }

    /// A log without pings, one cut inside its file header, and a file of
    /// neither kind: named errors.
    #[test]
    fn oculus_logs_without_pings_and_unknown_files_are_named_errors() {
        let p = oculus_log("replay_noping", &[(1.7e9, 0x55)], &[]);
        let e = ReplaySource::open(&p).err().unwrap();
        assert!(matches!(e, ReplayError::NoPings { .. }), "{e}");
        assert!(e.to_string().contains("Oculus log holds no ping"), "{e}");
        let cut = std::fs::read(&p).unwrap()[..20].to_vec();
        std::fs::write(&p, cut).unwrap();
        let e = ReplaySource::open(&p).err().unwrap();
        assert!(matches!(e, ReplayError::Log(_)), "{e}");
        std::fs::write(&p, b"GIF89a...").unwrap();
        let e = ReplaySource::open(&p).err().unwrap();
        assert!(matches!(e, ReplayError::Unknown { .. }), "{e}");
        assert!(
            e.to_string().contains("neither a netinspect recording"),
            "{e}"
        );
        let _ = std::fs::remove_file(&p);
    }

    /// An ARIS recording replays its frames at their `FrameTime` spacing
    /// (microseconds), each converting to a frame through the lens table.
    #[test]
    fn an_aris_recording_replays_its_frames_at_their_frame_times() {
        let p = std::env::temp_dir().join(format!("ni_replay_{}.aris", std::process::id()));
        let mut w = netinspect_aris::Writer::new(std::fs::File::create(&p).unwrap(), 5).unwrap();
        for k in 0..3u32 {
            let h = netinspect_aris::FrameHeader {
                frame_index: k,
                frame_time_us: 1_700_000_000_000_000 + u64::from(k) * 400_000,
                ping_mode: 1,
                sample_period_us: 40,
                sound_speed_mps: 1500.0,
                samples_per_beam: 300,
                sample_start_delay_us: 1000,
                system_type: netinspect_aris::beams::system::ARIS_1200,
                frequency_hi_low: 1,
                reordered: 1,
                ..Default::default()
            };
            w.write_frame(&h, &vec![k as u8; 48 * 300]).unwrap();
        }
        w.into_inner().unwrap();
        let ReplaySource::Log(mut r) = ReplaySource::open(&p).unwrap() else {
            panic!("not read as a log");
        };
        assert_eq!(r.format(), crate::logs::LogFormat::Aris);
        let ms = 1_000_000u64;
        assert!(r.due(0).is_some());
        assert!(r.due(300 * ms).is_none());
        let d = r.due(400 * ms).unwrap();
        assert_eq!((d.stamp_ns, d.ping.id), (400 * ms, 1));
        let mut f = SonarFrame::new_boxed();
        d.ping.to_frame(&Default::default(), &mut f).unwrap();
        assert_eq!((f.n_beams, f.n_bins), (48, 300));
        assert!((f.range_start_m - 0.75).abs() < 1e-9, "{}", f.range_start_m);
        assert!((f.range_step_m - 0.03).abs() < 1e-9, "{}", f.range_step_m);
        assert_eq!(f.frequency_hz, 1.2e6);
        assert!(r.due(800 * ms).is_some() && r.finished());
        let _ = std::fs::remove_file(&p);
    }
}
