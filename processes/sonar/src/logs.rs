//! Sonar log files, one ping at a time, whatever the vendor: the Oculus
//! viewer's `.oculus` logs (`netinspect-oculus`) and Sound Metrics' `.aris`
//! recordings (`netinspect-aris`). The format is read from the file's first
//! bytes, not its name. Each ping converts to a `SonarFrame` through the
//! same adapters as the live driver (`netinspect-sonar-adapters`); the
//! replay producer, `detect` and `convert` all read logs through here.

use netinspect_sonar_adapters::{aris_to_frame, ArisPing, ConvertOptions, FrameMeta};
use shared_types::{SonarFrame, MAX_BINS};
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

/// A sonar log's format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogFormat {
    /// Blueprint Subsea's Oculus viewer log (`RmLogHeader` 0x11223344).
    Oculus,
    /// Sound Metrics ARIS recording (`DDF` format 5, 0x05464444).
    Aris,
}

impl LogFormat {
    /// The format of a file that starts with `head`, if it is a sonar log.
    pub fn of_head(head: &[u8]) -> Option<Self> {
        if head.starts_with(&netinspect_oculus::log::LOG_FILE_MAGIC.to_le_bytes()) {
            Some(LogFormat::Oculus)
        } else if head.starts_with(&netinspect_aris::SIGNATURE.to_le_bytes()) {
            Some(LogFormat::Aris)
        } else {
            None
        }
    }

    /// Its name, for messages.
    pub fn name(self) -> &'static str {
        match self {
            LogFormat::Oculus => "Oculus log",
            LogFormat::Aris => "ARIS recording",
        }
    }
}

/// The first `n` bytes of a file (fewer if it is shorter).
pub fn head_of(path: &Path, n: u64) -> std::io::Result<Vec<u8>> {
    let mut head = Vec::new();
    std::fs::File::open(path)?.take(n).read_to_end(&mut head)?;
    Ok(head)
}

/// Errors of a sonar log; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file cannot be opened.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not a sonar log of a known format.
    #[error(
        "{path}: not a sonar log (an Oculus viewer .oculus log or an ARIS .aris recording); \
         its first bytes are {head:02x?}"
    )]
    Unknown {
        /// File.
        path: PathBuf,
        /// Its first bytes.
        head: Vec<u8>,
    },
    /// The file's records cannot be read.
    #[error("{path}: {format} after {pings} pings: {reason}")]
    Damaged {
        /// File.
        path: PathBuf,
        /// Its format's name.
        format: &'static str,
        /// Pings read before the damage.
        pings: u64,
        /// What was wrong.
        reason: String,
    },
}

enum Inner {
    Oculus(netinspect_oculus::LogReader<BufReader<std::fs::File>>),
    Aris(netinspect_aris::Reader<BufReader<std::fs::File>>),
}

/// What a logged ping holds.
#[derive(Debug, Clone)]
pub enum PingBody {
    /// An Oculus Simple Ping Result message.
    Oculus {
        /// Its header.
        header: netinspect_oculus::MessageHeader,
        /// Its payload.
        payload: Vec<u8>,
    },
    /// An ARIS frame.
    Aris(Box<netinspect_aris::Frame>),
}

/// One ping of a log.
#[derive(Debug, Clone)]
pub struct LoggedPing {
    /// When it was logged, s since the Unix epoch (Oculus: the record's
    /// time; ARIS: `FrameTime`).
    pub time_s: f64,
    /// Its id (Oculus: the ping id; ARIS: the frame's index in the file).
    pub id: u64,
    /// The ping.
    pub body: PingBody,
}

impl LoggedPing {
    /// Converts the ping into `out` with `meta`'s stamp and pose (the
    /// device's sound speed and frequency over `meta`'s); on error the
    /// reason, and `out` is left as it was.
    pub fn to_frame(&self, meta: &FrameMeta, out: &mut SonarFrame) -> Result<(), String> {
        match &self.body {
            PingBody::Oculus { header, payload } => {
                crate::oculus::ping_to_frame(header, payload, meta, out)
                    .map(|_| ())
                    .map_err(|(_, why)| why)
            }
            PingBody::Aris(f) => aris_frame_to_frame(f, meta, out),
        }
    }
}

/// An ARIS frame into `out`: its lens's beam table, the SDK's range
/// formulas, range samples beyond [`MAX_BINS`] folded by their maximum
/// (`ConvertOptions::bin_decimation`, the smallest factor that fits);
/// samples in the device's order (`ReorderedSamples` 0, as live frames
/// come) reordered first.
pub fn aris_frame_to_frame(
    f: &netinspect_aris::Frame,
    meta: &FrameMeta,
    out: &mut SonarFrame,
) -> Result<(), String> {
    let h = &f.header;
    let centres = h.beam_centres_deg().ok_or_else(|| {
        format!(
            "no beam table for {} with {} beams{} (the ARIS File SDK has none)",
            netinspect_aris::beams::system_name(h.system_type),
            f.beams,
            if h.large_lens != 0 {
                " and the telephoto lens"
            } else {
                ""
            }
        )
    })?;
    let spb = h.samples_per_beam as usize;
    // Live device data (`ReorderedSamples` 0) into the recordings' order.
    let reordered;
    let samples = if h.reordered == 0 {
        reordered = netinspect_aris::reorder_samples(h.ping_mode, spb, &f.samples)
            .ok_or_else(|| format!("ping mode {}: samples cannot be reordered", h.ping_mode))?;
        &reordered
    } else {
        &f.samples
    };
    let ping = ArisPing {
        beam_count: f.beams,
        samples_per_beam: spb,
        beam_centres_deg: centres,
        window_start_m: h.window_start_m(),
        window_length_m: h.sample_length_m() * spb as f64,
        reordered: true,
        samples,
    };
    let opts = ConvertOptions {
        bin_decimation: spb.div_ceil(MAX_BINS).max(1),
        ..Default::default()
    };
    let meta = FrameMeta {
        sound_speed_mps: f64::from(h.sound_speed_mps),
        frequency_hz: h.frequency_hz(),
        ..*meta
    };
    aris_to_frame(&ping, &meta, &opts, out).map_err(|e| e.to_string())
}

/// A sonar log, read one ping at a time.
pub struct SonarLog {
    path: PathBuf,
    format: LogFormat,
    inner: Inner,
    pings: u64,
}

impl SonarLog {
    /// Opens `path` and reads its file header.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        let io = |source| LogError::Io {
            path: path.to_path_buf(),
            source,
        };
        let head = head_of(path, 8).map_err(io)?;
        let format = LogFormat::of_head(&head).ok_or_else(|| LogError::Unknown {
            path: path.to_path_buf(),
            head,
        })?;
        let file = BufReader::new(std::fs::File::open(path).map_err(io)?);
        let damaged = |reason: String| LogError::Damaged {
            path: path.to_path_buf(),
            format: format.name(),
            pings: 0,
            reason,
        };
        let inner = match format {
            LogFormat::Oculus => Inner::Oculus(
                netinspect_oculus::LogReader::new(file).map_err(|e| damaged(e.to_string()))?,
            ),
            LogFormat::Aris => {
                Inner::Aris(netinspect_aris::Reader::new(file).map_err(|e| damaged(e.to_string()))?)
            }
        };
        Ok(Self {
            path: path.to_path_buf(),
            format,
            inner,
            pings: 0,
        })
    }

    /// Its format.
    pub fn format(&self) -> LogFormat {
        self.format
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Pings read so far.
    pub fn pings(&self) -> u64 {
        self.pings
    }

    /// The next ping (an Oculus log's other messages skipped); `None` at
    /// the end of the file; a damaged record is the last item.
    pub fn next_ping(&mut self) -> Option<Result<LoggedPing, LogError>> {
        let r = match &mut self.inner {
            Inner::Oculus(r) => loop {
                match r.next_message()? {
                    Ok(m) if m.header.msg_id == netinspect_oculus::msg_id::SIMPLE_PING_RESULT => {
                        let id = netinspect_oculus::SimplePingResult::parse(&m.header, &m.payload)
                            .map_or(0, |p| u64::from(p.ping_id));
                        break Ok(LoggedPing {
                            time_s: m.time_s,
                            id,
                            body: PingBody::Oculus {
                                header: m.header,
                                payload: m.payload,
                            },
                        });
                    }
                    Ok(_) => {}
                    Err(e) => break Err(e.to_string()),
                }
            },
            Inner::Aris(r) => match r.next_frame()? {
                Ok(f) => Ok(LoggedPing {
                    time_s: f.header.frame_time_us as f64 * 1e-6,
                    id: f.index,
                    body: PingBody::Aris(Box::new(f)),
                }),
                Err(e) => Err(e.to_string()),
            },
        };
        Some(match r {
            Ok(p) => {
                self.pings += 1;
                Ok(p)
            }
            Err(reason) => Err(LogError::Damaged {
                path: self.path.clone(),
                format: self.format.name(),
                pings: self.pings,
                reason,
            }),
        })
    }
}

impl Iterator for SonarLog {
    type Item = Result<LoggedPing, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_ping()
    }
}

/// A frame (the simulator's, or any `SonarFrame`) as an ARIS `system`
/// would have recorded it with `beams` beams (no telephoto lens): each ARIS
/// beam takes the frame beam nearest its lens-table azimuth, each sample
/// the frame bin nearest its range, on a whole-microsecond sample period
/// and start delay at the frame's sound speed (1500 m/s if unknown). For
/// the tests and to hand simulated pings to ARIS tools; `None` where the
/// SDK has no table or the frame has no range.
pub fn frame_to_aris(
    f: &SonarFrame,
    system_type: u32,
    beams: usize,
    frame_index: u32,
    frame_time_us: u64,
) -> Option<(netinspect_aris::FrameHeader, Vec<u8>)> {
    let table = netinspect_aris::beams::centres_deg(system_type, beams, false)?;
    let ping_mode = [1u32, 3, 6, 9]
        .into_iter()
        .find(|m| netinspect_aris::beams_of_ping_mode(*m) == Some(beams))?;
    let nb = f.n_beams as usize;
    let nbins = f.n_bins as usize;
    if nb == 0 || nbins == 0 || f.range_step_m <= 0.0 {
        return None;
    }
    let c = if f.sound_speed_mps > 0.0 {
        f.sound_speed_mps
    } else {
        1500.0
    };
    let us_of = |m: f64| (m * 2.0 / c * 1e6).round().max(0.0) as u32;
    let period_us = us_of(f.range_step_m).max(1);
    let delay_us = us_of(f.range_start_m);
    let h = netinspect_aris::FrameHeader {
        frame_index,
        frame_time_us,
        sonar_time_us: frame_time_us,
        ping_mode,
        frequency_hi_low: 1,
        sample_period_us: period_us,
        sound_speed_mps: c as f32,
        sample_start_delay_us: delay_us,
        system_type,
        reordered: 1,
        salinity: 35,
        ..Default::default()
    };
    let (ws, len) = (h.window_start_m(), h.sample_length_m());
    let far = f.range_start_m + f.range_step_m * (nbins - 1) as f64;
    let spb = (((far - ws) / len).floor() as usize + 1)
        .min(netinspect_aris::MAX_SAMPLES_PER_BEAM as usize);
    let h = netinspect_aris::FrameHeader {
        samples_per_beam: spb as u32,
        ..h
    };
    let az = &f.beam_azimuth_rad[..nb];
    let src: Vec<usize> = table
        .iter()
        .map(|deg| {
            let a = (-deg).to_radians() as f32;
            (0..nb)
                .min_by(|&i, &j| (az[i] - a).abs().total_cmp(&(az[j] - a).abs()))
                .unwrap_or(0)
        })
        .collect();
    let mut samples = vec![0u8; beams * spb];
    for s in 0..spb {
        let r = ws + s as f64 * len;
        let bin = ((r - f.range_start_m) / f.range_step_m).round();
        if !(0.0..nbins as f64).contains(&bin) {
            continue;
        }
        let bin = bin as usize;
        for (b, &j) in src.iter().enumerate() {
            samples[s * beams + b] = f.data[bin * nb + j];
        }
    }
    Some((h, samples))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An ARIS frame as the device sends it (`ReorderedSamples` 0, the
    /// integration SDK's order) converts to the same frame, byte for byte,
    /// as the same ping in a recording's order.
    #[test]
    fn a_live_order_aris_frame_converts_as_the_recorded_one() {
        let header = netinspect_aris::FrameHeader {
            ping_mode: 3,
            sample_period_us: 20,
            sound_speed_mps: 1480.0,
            samples_per_beam: 200,
            sample_start_delay_us: 1200,
            system_type: netinspect_aris::beams::system::ARIS_1800,
            frequency_hi_low: 1,
            reordered: 1,
            ..Default::default()
        };
        let beams = 96;
        let ordered: Vec<u8> = (0..beams * 200).map(|i| (i * 13 % 241) as u8).collect();
        // Into the device's order: ping p, sample s, channel c holds beam
        // p + CHANNEL_BEAM[c] · pings (the inverse of the reorder).
        let map = [10, 2, 14, 6, 8, 0, 12, 4, 11, 3, 15, 7, 9, 1, 13, 5];
        let mut raw = Vec::new();
        for p in 0..6 {
            for s in 0..200 {
                for c in map {
                    raw.push(ordered[s * beams + p + c * 6]);
                }
            }
        }
        let frame = |h: netinspect_aris::FrameHeader, samples: Vec<u8>| netinspect_aris::Frame {
            index: 0,
            header: h,
            beams,
            samples,
        };
        let live = netinspect_aris::FrameHeader {
            reordered: 0,
            ..header
        };
        let (mut a, mut b) = (SonarFrame::new_boxed(), SonarFrame::new_boxed());
        aris_frame_to_frame(&frame(header, ordered), &FrameMeta::default(), &mut a).unwrap();
        aris_frame_to_frame(&frame(live, raw), &FrameMeta::default(), &mut b).unwrap();
        assert_eq!(a.data[..], b.data[..]);
        assert_eq!((a.n_beams, a.n_bins), (96, 200));
    }
}
