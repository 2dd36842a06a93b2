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
}
