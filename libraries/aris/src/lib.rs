//! Sound Metrics ARIS recordings (`.aris`), read and written from the
//! public ARIS File SDK (SoundMetrics/aris-file-sdk): `docs/
//! understanding-aris-data.md`, `type-definitions/C/FileHeader.h` and
//! `FrameHeader.h` (offsets from their `enum Aris*HeaderOffsets`),
//! `common-code/FrameFuncs.c` (ping mode → beams) and the lenses'
//! `beam-width-metrics/BeamWidths_*.h` ([`beams`]).
//!
//! Layout (little-endian, packed):
//!
//! | offset | size | what |
//! |---:|---:|---|
//! | 0 | 1024 | file header (`Version` = [`SIGNATURE`] at 0, `FrameCount` at 4, `SN` at 44) |
//! | 1024 + i·(1024 + B·S) | 1024 | frame header of frame i |
//! | … + 1024 | B·S | its samples, one byte each (0–255 ↔ 0–80 dB), `data[sample · B + beam]`, sample 0 nearest, beam 0 the right-most |
//!
//! B (beams) comes from the frame header's `PingMode`, S from its
//! `SamplesPerBeam`; "readers should calculate the number of frames from
//! file size" (`FileHeader.h`), so `FrameCount` is not trusted. Range of
//! sample i: `SampleStartDelay·1e-6·SoundSpeed/2 + i·SamplePeriod·1e-6·SoundSpeed/2`
//! (`understanding-aris-data.md`, "Constructing Images From Samples").
//! Only the frame-header fields a reader needs for the geometry, the time
//! and the device are decoded ([`FrameHeader`]); the writer leaves the
//! others zero. The byte order is not stated in the SDK: the structs are
//! `#pragma pack(1)` and read in place on x86, i.e. little-endian.

pub mod beams;

use std::io::{Read, Write};

/// `ARIS_FILE_SIGNATURE` = `ARIS_FRAME_SIGNATURE` ("DDF" and format 5).
pub const SIGNATURE: u32 = 0x0546_4444;
/// `sizeof(ArisFileHeader)`.
pub const FILE_HEADER_LEN: usize = 1024;
/// `sizeof(ArisFrameHeader)`.
pub const FRAME_HEADER_LEN: usize = 1024;
/// Cap on `SamplesPerBeam` (the devices make 200–4000,
/// `commonSampleCountRange` of the integration SDK).
pub const MAX_SAMPLES_PER_BEAM: u32 = 16_384;

/// Errors of the reader and writer; each names what was wrong.
#[derive(Debug, thiserror::Error)]
pub enum ArisError {
    /// Reading or writing failed.
    #[error("I/O: {0}")]
    Io(#[from] std::io::Error),
    /// A header without the ARIS signature.
    #[error("{what}: signature {found:#010x}, expected {SIGNATURE:#010x} (\"DDF\" format 5)")]
    Signature {
        /// File or frame header.
        what: &'static str,
        /// What it held.
        found: u32,
    },
    /// The file ends inside a header or a frame's samples.
    #[error("{what}: the file ends after {found} of its {needed} bytes")]
    Truncated {
        /// What was cut.
        what: &'static str,
        /// Bytes it needs.
        needed: usize,
        /// Bytes there were.
        found: usize,
    },
    /// A `PingMode` that gives no beam count.
    #[error("frame {frame}: PingMode {mode} is not an ARIS ping mode (1-12)")]
    PingMode {
        /// Frame index in the file (from 0).
        frame: u64,
        /// Its `PingMode`.
        mode: u32,
    },
    /// `SamplesPerBeam` out of range.
    #[error("frame {frame}: SamplesPerBeam {samples} outside 1..={MAX_SAMPLES_PER_BEAM}")]
    Samples {
        /// Frame index in the file.
        frame: u64,
        /// Its `SamplesPerBeam`.
        samples: u32,
    },
    /// The beam count or sample count changes inside the file (the SDK:
    /// "Beam count and sample count do not vary within a file").
    #[error(
        "frame {frame}: {beams} beams x {samples} samples, the file's first frame has \
         {first_beams} x {first_samples}"
    )]
    SizeChanged {
        /// Frame index in the file.
        frame: u64,
        /// This frame's beams.
        beams: usize,
        /// This frame's samples per beam.
        samples: u32,
        /// The first frame's beams.
        first_beams: usize,
        /// The first frame's samples per beam.
        first_samples: u32,
    },
    /// The writer got samples that do not fill the frame.
    #[error("frame has {found} sample bytes, its header says {beams} beams x {samples}")]
    DataLength {
        /// Bytes given.
        found: usize,
        /// Beams of the header's ping mode.
        beams: usize,
        /// Its `SamplesPerBeam`.
        samples: u32,
    },
}

impl ArisError {
    /// A short name of the kind of error (for counts).
    pub fn kind(&self) -> &'static str {
        match self {
            ArisError::Io(_) => "io",
            ArisError::Signature { .. } => "signature",
            ArisError::Truncated { .. } => "truncated",
            ArisError::PingMode { .. } => "ping_mode",
            ArisError::Samples { .. } => "samples_per_beam",
            ArisError::SizeChanged { .. } => "size_changed",
            ArisError::DataLength { .. } => "data_length",
        }
    }
}

/// Beams of a ping mode (`FrameFuncs.c` `get_beams_from_pingmode`): 1–2 →
/// 48, 3–5 → 96, 6–8 → 64, 9–12 → 128.
pub fn beams_of_ping_mode(mode: u32) -> Option<usize> {
    match mode {
        1 | 2 => Some(48),
        3..=5 => Some(96),
        6..=8 => Some(64),
        9..=12 => Some(128),
        _ => None,
    }
}

/// The channel of each of a ping's 16 beams as the device sends them
/// (ARIS integration SDK, `common/code/Reordering/Reorder.cpp`, `chRvMap`).
const CHANNEL_BEAM: [usize; 16] = [10, 2, 14, 6, 8, 0, 12, 4, 11, 3, 15, 7, 9, 1, 13, 5];

/// Live device data (`ReorderedSamples` 0) into the recordings' order,
/// `out[sample · beams + beam]` (the integration SDK's `Reorder`): the
/// device sends `beams / 16` pings a frame; ping `p` brings, sample by
/// sample, 16 bytes whose byte `c` is beam `p + CHANNEL_BEAM[c] · pings`.
/// `None` for an unknown ping mode or data of another length.
pub fn reorder_samples(ping_mode: u32, samples_per_beam: usize, raw: &[u8]) -> Option<Vec<u8>> {
    let beams = beams_of_ping_mode(ping_mode)?;
    if raw.len() != beams.checked_mul(samples_per_beam)? {
        return None;
    }
    let pings = beams / 16;
    let mut out = vec![0u8; raw.len()];
    for (k, run) in raw.chunks_exact(16).enumerate() {
        let (p, s) = (k / samples_per_beam, k % samples_per_beam);
        for (c, &v) in run.iter().enumerate() {
            out[s * beams + p + CHANNEL_BEAM[c] * pings] = v;
        }
    }
    Some(out)
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut w = [0u8; 4];
    w.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(w)
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(w)
}

fn f32_at(b: &[u8], at: usize) -> f32 {
    f32::from_bits(u32_at(b, at))
}

fn put_u32(b: &mut [u8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

fn put_u64(b: &mut [u8], at: usize, v: u64) {
    b[at..at + 8].copy_from_slice(&v.to_le_bytes());
}

fn put_f32(b: &mut [u8], at: usize, v: f32) {
    put_u32(b, at, v.to_bits());
}

/// The file header's fields a reader uses.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FileHeader {
    /// `Version` (offset 0): [`SIGNATURE`].
    pub version: u32,
    /// `FrameCount` (4): as the writer set it (not trusted).
    pub frame_count: u32,
    /// `SN` (44): the sonar's serial number.
    pub serial: u32,
}

impl FileHeader {
    /// Decodes the 1024-byte file header.
    pub fn parse(b: &[u8; FILE_HEADER_LEN]) -> Result<Self, ArisError> {
        let h = Self {
            version: u32_at(b, 0),
            frame_count: u32_at(b, 4),
            serial: u32_at(b, 44),
        };
        if h.version != SIGNATURE {
            return Err(ArisError::Signature {
                what: "file header",
                found: h.version,
            });
        }
        Ok(h)
    }
}

/// The frame header's fields a reader needs (offsets of
/// `ArisFrameHeaderOffsets`, `FrameHeader.h`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameHeader {
    /// `FrameIndex` (0).
    pub frame_index: u32,
    /// `FrameTime` (4): PC time when recorded, µs since 1970.
    pub frame_time_us: u64,
    /// `Version` (12): [`SIGNATURE`].
    pub version: u32,
    /// `sonarTimeStamp` (20): the sonar's clock, µs since 1970.
    pub sonar_time_us: u64,
    /// `WindowStart` (52), m (older writers; the geometry is computed from
    /// the delays instead, as the SDK says).
    pub window_start_m: f32,
    /// `WindowLength` (56), m.
    pub window_length_m: f32,
    /// `ReceiverGain` (68), dB (0–24).
    pub receiver_gain_db: u32,
    /// `Depth` (128), from the vehicle integration (units not given).
    pub depth: f32,
    /// `Pitch` (136).
    pub pitch: f32,
    /// `Roll` (144).
    pub roll: f32,
    /// `Heading` (152).
    pub heading: f32,
    /// `WaterTemp` (224).
    pub water_temp: f32,
    /// `PingMode` (436): 1–12, the beam count ([`beams_of_ping_mode`]).
    pub ping_mode: u32,
    /// `FrequencyHiLow` (440): 1 = high, 0 = low.
    pub frequency_hi_low: u32,
    /// `SamplePeriod` (452), µs.
    pub sample_period_us: u32,
    /// `SoundSpeed` (464), m/s.
    pub sound_speed_mps: f32,
    /// `SamplesPerBeam` (468).
    pub samples_per_beam: u32,
    /// `SampleStartDelay` (476), µs.
    pub sample_start_delay_us: u32,
    /// `LargeLens` (480): 1 = telephoto lens.
    pub large_lens: u32,
    /// `TheSystemType` (484): 0 ARIS 1800, 1 ARIS 3000, 2 ARIS 1200.
    pub system_type: u32,
    /// `SonarSerialNumber` (488).
    pub serial: u32,
    /// `ReorderedSamples` (516): non-zero in every `.aris` recording.
    pub reordered: u32,
    /// `Salinity` (520): 0 fresh, 15 brackish, 35 salt.
    pub salinity: u32,
}

impl FrameHeader {
    /// Decodes a 1024-byte frame header (the signature is checked by the
    /// reader, which knows the frame's index).
    pub fn parse(b: &[u8; FRAME_HEADER_LEN]) -> Self {
        Self {
            frame_index: u32_at(b, 0),
            frame_time_us: u64_at(b, 4),
            version: u32_at(b, 12),
            sonar_time_us: u64_at(b, 20),
            window_start_m: f32_at(b, 52),
            window_length_m: f32_at(b, 56),
            receiver_gain_db: u32_at(b, 68),
            depth: f32_at(b, 128),
            pitch: f32_at(b, 136),
            roll: f32_at(b, 144),
            heading: f32_at(b, 152),
            water_temp: f32_at(b, 224),
            ping_mode: u32_at(b, 436),
            frequency_hi_low: u32_at(b, 440),
            sample_period_us: u32_at(b, 452),
            sound_speed_mps: f32_at(b, 464),
            samples_per_beam: u32_at(b, 468),
            sample_start_delay_us: u32_at(b, 476),
            large_lens: u32_at(b, 480),
            system_type: u32_at(b, 484),
            serial: u32_at(b, 488),
            reordered: u32_at(b, 516),
            salinity: u32_at(b, 520),
        }
    }

    /// The 1024 bytes of this header (the fields above; the rest zero;
    /// `SampleRate` at 420 derived as `1e6 / SamplePeriod`).
    pub fn to_bytes(&self) -> [u8; FRAME_HEADER_LEN] {
        let mut b = [0u8; FRAME_HEADER_LEN];
        put_u32(&mut b, 0, self.frame_index);
        put_u64(&mut b, 4, self.frame_time_us);
        put_u32(&mut b, 12, self.version);
        put_u64(&mut b, 20, self.sonar_time_us);
        put_f32(&mut b, 52, self.window_start_m);
        put_f32(&mut b, 56, self.window_length_m);
        put_u32(&mut b, 68, self.receiver_gain_db);
        put_f32(&mut b, 128, self.depth);
        put_f32(&mut b, 136, self.pitch);
        put_f32(&mut b, 144, self.roll);
        put_f32(&mut b, 152, self.heading);
        put_f32(&mut b, 224, self.water_temp);
        if self.sample_period_us > 0 {
            put_f32(&mut b, 420, 1e6 / self.sample_period_us as f32);
        }
        put_u32(&mut b, 436, self.ping_mode);
        put_u32(&mut b, 440, self.frequency_hi_low);
        put_u32(&mut b, 452, self.sample_period_us);
        put_f32(&mut b, 464, self.sound_speed_mps);
        put_u32(&mut b, 468, self.samples_per_beam);
        put_u32(&mut b, 476, self.sample_start_delay_us);
        put_u32(&mut b, 480, self.large_lens);
        put_u32(&mut b, 484, self.system_type);
        put_u32(&mut b, 488, self.serial);
        put_u32(&mut b, 516, self.reordered);
        put_u32(&mut b, 520, self.salinity);
        b
    }

    /// Beams of its ping mode.
    pub fn beams(&self) -> Option<usize> {
        beams_of_ping_mode(self.ping_mode)
    }

    /// Range of sample 0, m: `SampleStartDelay·1e-6·SoundSpeed/2`.
    pub fn window_start_m(&self) -> f64 {
        f64::from(self.sample_start_delay_us) * 1e-6 * f64::from(self.sound_speed_mps) / 2.0
    }

    /// Range between two samples, m: `SamplePeriod·1e-6·SoundSpeed/2`.
    pub fn sample_length_m(&self) -> f64 {
        f64::from(self.sample_period_us) * 1e-6 * f64::from(self.sound_speed_mps) / 2.0
    }

    /// The lens's beam centres, degrees, beam 0 first ([`beams::centres_deg`]).
    pub fn beam_centres_deg(&self) -> Option<&'static [f64]> {
        beams::centres_deg(self.system_type, self.beams()?, self.large_lens != 0)
    }

    /// The operating frequency, Hz (0 for an unknown system).
    pub fn frequency_hz(&self) -> f64 {
        beams::frequency_hz(self.system_type, self.frequency_hi_low == 1)
    }
}

/// One frame: its header and `beams · SamplesPerBeam` sample bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Its index in the file (from 0; `header.frame_index` is the
    /// writer's).
    pub index: u64,
    /// The frame header.
    pub header: FrameHeader,
    /// Beams (from the ping mode).
    pub beams: usize,
    /// Samples, `samples[sample * beams + beam]`.
    pub samples: Vec<u8>,
}

/// Reads `buf.len()` bytes or up to the end; how many were read.
fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> Result<usize, ArisError> {
    let mut v = Vec::with_capacity(buf.len());
    r.by_ref().take(buf.len() as u64).read_to_end(&mut v)?;
    buf[..v.len()].copy_from_slice(&v);
    Ok(v.len())
}

/// The frames of a `.aris` file, one at a time. As an iterator it stops
/// after the first error.
pub struct Reader<R: Read> {
    inner: R,
    header: FileHeader,
    next_index: u64,
    first_size: Option<(usize, u32)>,
    done: bool,
}

impl<R: Read> Reader<R> {
    /// Reads and checks the file header.
    pub fn new(mut inner: R) -> Result<Self, ArisError> {
        let mut b = [0u8; FILE_HEADER_LEN];
        let n = read_full(&mut inner, &mut b)?;
        if n < FILE_HEADER_LEN {
            // A short file that does not even start with the signature is
            // no ARIS file; one that does is a cut one.
            if n < 4 || u32_at(&b, 0) != SIGNATURE {
                return Err(ArisError::Signature {
                    what: "file header",
                    found: if n >= 4 { u32_at(&b, 0) } else { 0 },
                });
            }
            return Err(ArisError::Truncated {
                what: "file header",
                needed: FILE_HEADER_LEN,
                found: n,
            });
        }
        Ok(Self {
            header: FileHeader::parse(&b)?,
            inner,
            next_index: 0,
            first_size: None,
            done: false,
        })
    }

    /// The file header.
    pub fn file_header(&self) -> &FileHeader {
        &self.header
    }

    /// The next frame; `None` at a clean end of file (on a frame boundary).
    pub fn next_frame(&mut self) -> Option<Result<Frame, ArisError>> {
        if self.done {
            return None;
        }
        let r = self.read_frame();
        if !matches!(r, Some(Ok(_))) {
            self.done = true;
        }
        r
    }

    fn read_frame(&mut self) -> Option<Result<Frame, ArisError>> {
        let mut b = [0u8; FRAME_HEADER_LEN];
        let n = match read_full(&mut self.inner, &mut b) {
            Ok(n) => n,
            Err(e) => return Some(Err(e)),
        };
        if n == 0 {
            return None;
        }
        Some(self.frame_after(n, &b))
    }

    fn frame_after(&mut self, n: usize, b: &[u8; FRAME_HEADER_LEN]) -> Result<Frame, ArisError> {
        let index = self.next_index;
        if n < FRAME_HEADER_LEN {
            return Err(ArisError::Truncated {
                what: "frame header",
                needed: FRAME_HEADER_LEN,
                found: n,
            });
        }
        let header = FrameHeader::parse(b);
        if header.version != SIGNATURE {
            return Err(ArisError::Signature {
                what: "frame header",
                found: header.version,
            });
        }
        let beams = header.beams().ok_or(ArisError::PingMode {
            frame: index,
            mode: header.ping_mode,
        })?;
        let spb = header.samples_per_beam;
        if spb == 0 || spb > MAX_SAMPLES_PER_BEAM {
            return Err(ArisError::Samples {
                frame: index,
                samples: spb,
            });
        }
        let (first_beams, first_samples) = *self.first_size.get_or_insert((beams, spb));
        if (beams, spb) != (first_beams, first_samples) {
            return Err(ArisError::SizeChanged {
                frame: index,
                beams,
                samples: spb,
                first_beams,
                first_samples,
            });
        }
        let mut samples = vec![0u8; beams * spb as usize];
        let got = read_full(&mut self.inner, &mut samples)?;
        if got < samples.len() {
            return Err(ArisError::Truncated {
                what: "frame samples",
                needed: samples.len(),
                found: got,
            });
        }
        self.next_index += 1;
        Ok(Frame {
            index,
            header,
            beams,
            samples,
        })
    }
}

impl<R: Read> Iterator for Reader<R> {
    type Item = Result<Frame, ArisError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_frame()
    }
}

/// Writes a `.aris` file (for the tests, and to hand simulated pings to
/// ARIS tools).
pub struct Writer<W: Write> {
    inner: W,
    frames: u32,
}

impl<W: Write> Writer<W> {
    /// Writes the file header (signature, serial; `FrameCount` 0, as readers
    /// compute it).
    pub fn new(mut inner: W, serial: u32) -> Result<Self, ArisError> {
        let mut b = [0u8; FILE_HEADER_LEN];
        put_u32(&mut b, 0, SIGNATURE);
        put_u32(&mut b, 44, serial);
        inner.write_all(&b)?;
        Ok(Self { inner, frames: 0 })
    }

    /// Writes one frame (`header.version` is set to the signature).
    pub fn write_frame(&mut self, header: &FrameHeader, samples: &[u8]) -> Result<(), ArisError> {
        let beams = header.beams().unwrap_or(0);
        if beams == 0 || samples.len() != beams * header.samples_per_beam as usize {
            return Err(ArisError::DataLength {
                found: samples.len(),
                beams,
                samples: header.samples_per_beam,
            });
        }
        let h = FrameHeader {
            version: SIGNATURE,
            ..*header
        };
        self.inner.write_all(&h.to_bytes())?;
        self.inner.write_all(samples)?;
        self.frames += 1;
        Ok(())
    }

    /// Frames written.
    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// Flushes and returns the writer.
    pub fn into_inner(mut self) -> Result<W, ArisError> {
        self.inner.flush()?;
        Ok(self.inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn header(k: u32) -> FrameHeader {
        FrameHeader {
            frame_index: k,
            frame_time_us: 1_700_000_000_000_000 + u64::from(k) * 125_000,
            ping_mode: 3,
            frequency_hi_low: 1,
            sample_period_us: 17,
            sound_speed_mps: 1480.0,
            samples_per_beam: 40,
            sample_start_delay_us: 1330,
            system_type: beams::system::ARIS_1800,
            reordered: 1,
            salinity: 35,
            ..Default::default()
        }
    }

    fn file(frames: u32) -> Vec<u8> {
        let mut w = Writer::new(Vec::new(), 1234).unwrap();
        for k in 0..frames {
            let samples: Vec<u8> = (0..96 * 40)
                .map(|i| ((i as u32 * 7 + k) % 251) as u8)
                .collect();
            w.write_frame(&header(k), &samples).unwrap();
        }
        w.into_inner().unwrap()
    }

    /// Written frames read back field for field and byte for byte; the
    /// geometry of the SDK's formulas; the lens table of the system.
    #[test]
    fn frames_round_trip_with_their_geometry() {
        let bytes = file(3);
        assert_eq!(bytes.len(), 1024 + 3 * (1024 + 96 * 40));
        let mut r = Reader::new(&bytes[..]).unwrap();
        assert_eq!(r.file_header().serial, 1234);
        let frames: Vec<Frame> = r.by_ref().map(|f| f.unwrap()).collect();
        assert_eq!(frames.len(), 3);
        for (k, f) in frames.iter().enumerate() {
            assert_eq!(f.index, k as u64);
            assert_eq!(
                f.header,
                FrameHeader {
                    version: SIGNATURE,
                    ..header(k as u32)
                }
            );
            assert_eq!(f.samples[5], ((5 * 7 + k) % 251) as u8);
        }
        let h = &frames[0].header;
        assert!((h.window_start_m() - 1330e-6 * 1480.0 / 2.0).abs() < 1e-12);
        assert!((h.sample_length_m() - 17e-6 * 740.0).abs() < 1e-12);
        assert_eq!(h.beam_centres_deg().unwrap().len(), 96);
        assert_eq!(h.frequency_hz(), 1.8e6);
        assert_eq!(beams_of_ping_mode(9), Some(128));
        assert_eq!(beams_of_ping_mode(13), None);
    }

    fn rejections(data: &[u8], counts: &mut BTreeMap<&'static str, usize>) -> usize {
        match Reader::new(data) {
            Err(e) => {
                *counts.entry(e.kind()).or_default() += 1;
                0
            }
            Ok(r) => {
                let mut n = 0;
                for f in r {
                    match f {
                        Ok(_) => n += 1,
                        Err(e) => {
                            *counts.entry(e.kind()).or_default() += 1;
                            break;
                        }
                    }
                }
                n
            }
        }
    }

    /// The reader never panics: 3000 random buffers (some behind a valid
    /// file header), every truncation of a 3-frame file, and a corruption
    /// of every byte of the headers; each rejection is a named error, and
    /// the counts by kind are printed.
    #[test]
    fn arbitrary_and_damaged_files_are_named_errors_never_panics() {
        let mut counts = BTreeMap::new();
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let good = file(3);
        for i in 0..3000 {
            let len = (rnd() % 6000) as usize;
            let mut b: Vec<u8> = (0..len).map(|_| rnd() as u8).collect();
            if i % 2 == 0 && b.len() >= 1024 {
                b[..1024].copy_from_slice(&good[..1024]);
                if b.len() >= 2048 && i % 4 == 0 {
                    b[1024..2048].copy_from_slice(&good[1024..2048]);
                }
            }
            rejections(&b, &mut counts);
        }
        for cut in 0..good.len() {
            let n = rejections(&good[..cut], &mut counts);
            assert!(n <= 3);
        }
        assert_eq!(rejections(&good, &mut counts), 3);
        for at in (0..1024).chain(1024..2048) {
            let mut b = good.clone();
            b[at] ^= 0xff;
            rejections(&b, &mut counts);
        }
        eprintln!("ARIS reader rejections by kind: {counts:?}");
        for kind in ["signature", "truncated", "ping_mode", "samples_per_beam"] {
            assert!(
                counts.get(kind).copied().unwrap_or(0) > 0,
                "{kind}: {counts:?}"
            );
        }
    }

    /// A frame whose size changes, and a writer given the wrong number of
    /// samples: named errors.
    #[test]
    fn size_changes_and_short_frames_are_named() {
        let mut w = Writer::new(Vec::new(), 1).unwrap();
        let e = w.write_frame(&header(0), &[0u8; 10]).unwrap_err();
        assert_eq!(e.kind(), "data_length");
        w.write_frame(&header(0), &vec![0u8; 96 * 40]).unwrap();
        let h = FrameHeader {
            ping_mode: 1,
            ..header(1)
        };
        w.write_frame(&h, &vec![0u8; 48 * 40]).unwrap();
        let bytes = w.into_inner().unwrap();
        let mut r = Reader::new(&bytes[..]).unwrap();
        assert!(r.next_frame().unwrap().is_ok());
        let e = r.next_frame().unwrap().unwrap_err();
        assert!(
            matches!(
                e,
                ArisError::SizeChanged {
                    frame: 1,
                    beams: 48,
                    ..
                }
            ),
            "{e}"
        );
        assert!(r.next_frame().is_none());
    }

    /// The device's order (written here as the SDK's reorder reads it,
    /// from recordings' order) comes back to the recordings' order for
    /// every ping mode; wrong lengths and modes are `None`.
    #[test]
    fn live_device_order_is_reordered() {
        for mode in [1u32, 3, 6, 9] {
            let beams = beams_of_ping_mode(mode).unwrap();
            let spb = 37;
            let ordered: Vec<u8> = (0..beams * spb).map(|i| (i * 31 % 251) as u8).collect();
            let pings = beams / 16;
            let mut raw = Vec::with_capacity(ordered.len());
            for p in 0..pings {
                for s in 0..spb {
                    for c in CHANNEL_BEAM {
                        raw.push(ordered[s * beams + p + c * pings]);
                    }
                }
            }
            assert_eq!(
                reorder_samples(mode, spb, &raw).unwrap(),
                ordered,
                "mode {mode}"
            );
        }
        assert!(reorder_samples(13, 10, &[0; 480]).is_none());
        assert!(reorder_samples(1, 10, &[0; 479]).is_none());
    }
}
