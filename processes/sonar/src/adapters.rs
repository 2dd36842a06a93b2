//! Real sonar adapters: the beam tables and intensity layouts of common
//! forward-looking sonars, converted into a [`SonarFrame`] the detector
//! consumes (`processes/sonar/ADAPTERS.md` explains every conversion on paper).
//!
//! Three inputs, each a plain struct that an I/O driver fills from the
//! device's own packets (no device I/O here):
//!
//! * [`ArisPing`]: Sound Metrics ARIS (48/64/96/128 beams, beam 0 at the
//!   RIGHT edge, beam angles from the lens's `BeamWidths_*.h` table, positive
//!   to port), sample-major `data[sample * beams + beam]`;
//! * [`OculusPing`]: Blueprint Subsea Oculus M-series `SimplePingResult`
//!   (v2): bearing table in 1/100°, positive to starboard, row `i` at range
//!   `(i + 0.5) · range_resolution`, range-major image with an optional
//!   4-byte gain at the start of every row, 8- or 16-bit samples;
//! * [`ProjectedSonarImage`]: the ROS message
//!   `marine_acoustic_msgs/ProjectedSonarImage` (beam direction vectors,
//!   per-sample ranges, `SonarImageData` sample-major).
//!
//! Every adapter writes beams in ascending azimuth, port to starboard (the
//! order of the simulator; the detector's scan conversion sorts the beams
//! itself and accepts any order and non-uniform spacing, but requires
//! distinct azimuths with |az| < 90°, at least 2 beams, 1..=598 bins,
//! `range_start_m >= 0` and `range_step_m > 0`, all of which the adapters
//! check). On error the output frame is left unchanged.

use shared_types::{Header, ProcessId, SonarFrame, MAX_BEAMS, MAX_BINS};

/// Producer name of frames converted from an ARIS ping.
pub const ARIS_PRODUCER: &str = "aris";
/// Producer name of frames converted from an Oculus ping.
pub const OCULUS_PRODUCER: &str = "oculus";
/// Producer name of frames converted from a `ProjectedSonarImage` message.
pub const PROJECTED_SONAR_IMAGE_PRODUCER: &str = "projected_sonar_image";

/// Beam counts of the ARIS ping modes (ARIS File SDK, `understanding-aris-data.md`).
pub const ARIS_BEAM_COUNTS: [usize; 4] = [48, 64, 96, 128];

/// Errors of the adapters; each names what was wrong with the input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AdapterError {
    /// More beams than a [`SonarFrame`] carries.
    #[error("beam table has {beams} beams, at most {max} allowed")]
    TooManyBeams {
        /// Beams in the input.
        beams: usize,
        /// [`MAX_BEAMS`].
        max: usize,
    },
    /// Fewer than 2 beams (the detector needs two to span a fan).
    #[error("beam table has {beams} beams, at least 2 required")]
    TooFewBeams {
        /// Beams in the input.
        beams: usize,
    },
    /// A beam count the device does not produce.
    #[error("{sonar}: {beams} beams is not a beam count of this sonar (one of {supported:?})")]
    UnsupportedBeamCount {
        /// Device family.
        sonar: &'static str,
        /// Beams in the input.
        beams: usize,
        /// Beam counts the device produces.
        supported: &'static [usize],
    },
    /// A per-beam table whose length differs from the beam count.
    #[error("{table} has {found} entries, expected {expected} (one per beam)")]
    BeamTableLength {
        /// Which table.
        table: &'static str,
        /// Entries in the table.
        found: usize,
        /// Beam count.
        expected: usize,
    },
    /// The intensity buffer does not have the size its header announces.
    #[error("intensity buffer has {found} bytes, expected {layout} = {expected}")]
    DataLength {
        /// Bytes in the buffer.
        found: usize,
        /// Bytes the header announces.
        expected: usize,
        /// How `expected` is made up, e.g. "beams × samples × 1 byte".
        layout: String,
    },
    /// A beam angle is NaN or infinite.
    #[error("beam {beam}: angle {value} is not finite")]
    NonFiniteAngle {
        /// Beam index in the input's own order.
        beam: usize,
        /// The offending value (in the input's unit).
        value: f64,
    },
    /// A beam azimuth outside the forward half-plane.
    #[error("beam {beam}: azimuth {azimuth_deg:.3} deg is outside (-90, 90) deg")]
    AzimuthOutOfRange {
        /// Beam index in the input's own order.
        beam: usize,
        /// Azimuth, degrees, positive to starboard.
        azimuth_deg: f64,
    },
    /// Beam azimuths that are not strictly monotonic in the input's order.
    #[error(
        "beam angles are not strictly monotonic: beam {beam} at {azimuth_deg:.4} deg after beam {prev_beam} at {prev_azimuth_deg:.4} deg (the table runs {direction})"
    )]
    NonMonotonicAngles {
        /// Beam index in the input's own order.
        beam: usize,
        /// Its azimuth, degrees, positive to starboard.
        azimuth_deg: f64,
        /// The beam before it.
        prev_beam: usize,
        /// Azimuth of the beam before, degrees.
        prev_azimuth_deg: f64,
        /// "ascending" or "descending", from the first two beams.
        direction: &'static str,
    },
    /// A `ProjectedSonarImage` beam direction with no component in the fan plane.
    #[error("beam {beam}: direction ({x}, {y}, {z}) is not finite or has no component in the fan (Y-Z) plane")]
    BadBeamDirection {
        /// Beam index.
        beam: usize,
        /// x component.
        x: f64,
        /// y component.
        y: f64,
        /// z component.
        z: f64,
    },
    /// A range resolution (or window length) that is zero, negative or not finite.
    #[error("{name} = {value} m: range resolution must be finite and > 0")]
    BadRangeResolution {
        /// Field name.
        name: &'static str,
        /// Value, m.
        value: f64,
    },
    /// A first range that is negative or not finite.
    #[error("{name} = {value} m: range start must be finite and >= 0")]
    BadRangeStart {
        /// Field name.
        name: &'static str,
        /// Value, m.
        value: f64,
    },
    /// Too few range samples.
    #[error("{found} range samples, at least {min} required")]
    TooFewBins {
        /// Samples in the input.
        found: usize,
        /// Samples needed.
        min: usize,
    },
    /// More range bins than a [`SonarFrame`] carries.
    #[error(
        "{bins} range bins ({samples} samples kept after the max_range_m crop, bin_decimation {decimation}), at most {max} fit a SonarFrame: set ConvertOptions::max_range_m or bin_decimation"
    )]
    TooManyBins {
        /// Output bins.
        bins: usize,
        /// Input samples kept after the range crop.
        samples: usize,
        /// Decimation factor.
        decimation: usize,
        /// [`MAX_BINS`].
        max: usize,
    },
    /// Nothing left after the range crop and decimation.
    #[error("no range bin left: {samples} samples kept after the max_range_m crop, bin_decimation {decimation}")]
    NoBinsLeft {
        /// Input samples kept after the range crop.
        samples: usize,
        /// Decimation factor.
        decimation: usize,
    },
    /// A per-sample range table that is not uniformly spaced.
    #[error(
        "ranges are not uniform: ranges[{index}] - ranges[{prev}] = {step_m} m, expected {expected_m} m (tolerance {tolerance_m:.3e} m)"
    )]
    NonUniformRanges {
        /// Index of the sample.
        index: usize,
        /// Index of the sample before.
        prev: usize,
        /// The step found, m.
        step_m: f64,
        /// The mean step, m.
        expected_m: f64,
        /// Allowed deviation, m.
        tolerance_m: f64,
    },
    /// A range value that is not finite.
    #[error("ranges[{index}] = {value} is not finite")]
    NonFiniteRange {
        /// Index.
        index: usize,
        /// Value.
        value: f64,
    },
    /// The image beam count differs from the number of beam directions.
    #[error("image.beam_count = {beam_count} but there are {directions} beam_directions")]
    BeamCountMismatch {
        /// `image.beam_count`.
        beam_count: u64,
        /// `beam_directions.len()`.
        directions: usize,
    },
    /// A `SonarImageData` dtype the adapter does not convert.
    #[error("image dtype {dtype} ({name}) is not supported (uint8, uint16, uint32, float32 are)")]
    UnsupportedDtype {
        /// `SonarImageData::dtype`.
        dtype: u32,
        /// Its name.
        name: &'static str,
    },
    /// Live ARIS data that has not been reordered yet.
    #[error(
        "ARIS frame is not reordered (FrameHeader.ReorderedSamples = 0): reorder the samples with the ARIS Integration SDK's Reordering code first"
    )]
    ArisNotReordered,
    /// A conversion option out of its domain.
    #[error("option {name} = {value}: {reason}")]
    BadOption {
        /// Option name.
        name: &'static str,
        /// Its value, as text.
        value: String,
        /// What is required.
        reason: &'static str,
    },
    /// A metadata value that is NaN, infinite or negative.
    #[error("metadata {name} = {value} must be finite (and >= 0 for physical quantities)")]
    BadMeta {
        /// Field name.
        name: &'static str,
        /// Value.
        value: f64,
    },
}

/// Per-ping metadata that is not part of the beam/intensity tables.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameMeta {
    /// `header.seq` (the publisher overwrites it with its own count when it
    /// publishes through `netinspect-runtime`).
    pub seq: u64,
    /// `header.stamp_ns`: ping (transmit) time on the run clock, ns.
    pub stamp_ns: u64,
    /// Speed of sound the device used, m/s (0 = unknown).
    pub sound_speed_mps: f64,
    /// Operating frequency, Hz (0 = unknown).
    pub frequency_hz: f64,
    /// Vertical aperture, rad (0 = unknown).
    pub vertical_fov_rad: f64,
    /// Sonar pose at ping time when known: x, y, z (NED, m), roll, pitch, yaw
    /// (rad); `None` → `pose_valid = 0`.
    pub pose_ned: Option<[f64; 6]>,
}

/// How the native range samples become at most [`MAX_BINS`] frame bins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvertOptions {
    /// Drop the samples whose range is beyond this, m (`None`: keep all).
    pub max_range_m: Option<f64>,
    /// Output bin `j` is the MAXIMUM of input samples `j·k .. j·k + k − 1`
    /// (k = `bin_decimation` ≥ 1; the max keeps thin bright echoes such as
    /// net twine). Its range is the centre of those samples; a trailing
    /// partial group is dropped.
    pub bin_decimation: usize,
}

impl Default for ConvertOptions {
    fn default() -> Self {
        Self {
            max_range_m: None,
            bin_decimation: 1,
        }
    }
}

// ------------------------------------------------------------------------ ARIS

/// One ARIS frame as its driver holds it (after reading the `ArisFrameHeader`
/// and the sample data that follows it).
#[derive(Debug, Clone, Copy)]
pub struct ArisPing<'a> {
    /// Beams, derived from `PingMode` (48, 64, 96 or 128).
    pub beam_count: usize,
    /// `FrameHeader.SamplesPerBeam`.
    pub samples_per_beam: usize,
    /// Centre angle of each beam, DEGREES, in ARIS data order (beam 0 = the
    /// RIGHT-most beam) and ARIS sign (positive to PORT, i.e. beam 0 has the
    /// most negative angle): the `center` column of the lens's
    /// `BeamWidths_<lens>_<beams>.h` table of the ARIS File SDK.
    pub beam_centres_deg: &'a [f64],
    /// Range of sample 0: `FrameHeader.WindowStart`, or
    /// `SampleStartDelay · 1e-6 · SoundSpeed / 2`, m.
    pub window_start_m: f64,
    /// `FrameHeader.WindowLength`, or
    /// `SamplePeriod · SamplesPerBeam · 1e-6 · SoundSpeed / 2`, m.
    pub window_length_m: f64,
    /// `FrameHeader.ReorderedSamples != 0` (always true for `.aris` files;
    /// false for frames received live until they are reordered).
    pub reordered: bool,
    /// Samples, sample-major: `samples[sample * beam_count + beam]`.
    pub samples: &'a [u8],
}

/// Converts an ARIS frame: beams reversed (ARIS beam `b` → frame beam
/// `beam_count − 1 − b`, since the ARIS table runs starboard → port in
/// starboard-positive azimuth), azimuth = −centre angle (to radians),
/// range of sample `i` = `window_start + i · window_length / samples_per_beam`
/// (the ARIS File SDK's `SampleRange[idx]`).
pub fn aris_to_frame(
    ping: &ArisPing<'_>,
    meta: &FrameMeta,
    opts: &ConvertOptions,
    out: &mut SonarFrame,
) -> Result<(), AdapterError> {
    let nb = ping.beam_count;
    check_beam_count(nb)?;
    if !ARIS_BEAM_COUNTS.contains(&nb) {
        return Err(AdapterError::UnsupportedBeamCount {
            sonar: "ARIS",
            beams: nb,
            supported: &ARIS_BEAM_COUNTS,
        });
    }
    check_table_len("beam_centres_deg", ping.beam_centres_deg.len(), nb)?;
    if !ping.reordered {
        return Err(AdapterError::ArisNotReordered);
    }
    let ns = ping.samples_per_beam;
    if ns == 0 {
        return Err(AdapterError::TooFewBins { found: 0, min: 1 });
    }
    check_data_len(
        ping.samples.len(),
        ns.saturating_mul(nb),
        format!("samples_per_beam {ns} × beam_count {nb} × 1 byte"),
    )?;
    check_start("window_start_m", ping.window_start_m)?;
    check_step("window_length_m", ping.window_length_m)?;
    let mut az = Vec::with_capacity(nb);
    for (beam, &deg) in ping.beam_centres_deg.iter().enumerate() {
        if !deg.is_finite() {
            return Err(AdapterError::NonFiniteAngle { beam, value: deg });
        }
        az.push(-deg.to_radians());
    }
    let samples = ping.samples;
    let polar = Polar {
        producer: ARIS_PRODUCER,
        azimuth_rad: &az,
        n_samples: ns,
        range0_m: ping.window_start_m,
        step_m: ping.window_length_m / ns as f64,
        read: |s: usize, b: usize| samples.get(s * nb + b).copied().unwrap_or(0),
    };
    fill(&polar, meta, opts, out)
}

// ---------------------------------------------------------------------- Oculus

/// Sample size of an Oculus image (`OculusSimplePingResult2::dataSize`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OculusSampleSize {
    /// `dataSize8Bit`: one byte per sample, copied as is.
    U8,
    /// `dataSize16Bit`: little-endian u16 per sample, scaled to 8 bits by
    /// `v >> 8` (the high byte, as `sonar_image_proc` does).
    U16,
}

impl OculusSampleSize {
    fn bytes(self) -> usize {
        match self {
            OculusSampleSize::U8 => 1,
            OculusSampleSize::U16 => 2,
        }
    }
}

/// One Oculus `SimplePingResult` (v2) as its driver holds it.
#[derive(Debug, Clone, Copy)]
pub struct OculusPing<'a> {
    /// `nBeams`.
    pub n_beams: usize,
    /// `nRanges`.
    pub n_ranges: usize,
    /// The bearing table that follows the ping struct: one i16 per beam,
    /// hundredths of a degree, positive to starboard.
    pub bearings_centideg: &'a [i16],
    /// `rangeResolution`, m: row `i` is at range `(i + 0.5) · range_resolution_m`.
    pub range_resolution_m: f64,
    /// `dataSize`.
    pub sample_size: OculusSampleSize,
    /// The fire message had the "send gain" flag: every image row starts with
    /// a 4-byte gain (skipped here).
    pub has_gain: bool,
    /// The image: `imageSize` bytes from `imageOffset`, range-major
    /// (`n_ranges` rows of [gain] + `n_beams` samples).
    pub image: &'a [u8],
}

/// Converts an Oculus ping: beams sorted ascending by bearing (the bearing
/// table is normally ascending already, port → starboard), azimuth =
/// bearing / 100 degrees, range of row `i` = `(i + 0.5) · range_resolution`.
pub fn oculus_to_frame(
    ping: &OculusPing<'_>,
    meta: &FrameMeta,
    opts: &ConvertOptions,
    out: &mut SonarFrame,
) -> Result<(), AdapterError> {
    let nb = ping.n_beams;
    check_beam_count(nb)?;
    check_table_len("bearings_centideg", ping.bearings_centideg.len(), nb)?;
    let nr = ping.n_ranges;
    if nr == 0 {
        return Err(AdapterError::TooFewBins { found: 0, min: 1 });
    }
    let bytes = ping.sample_size.bytes();
    let gain = if ping.has_gain { 4 } else { 0 };
    let stride = gain + nb * bytes;
    let layout = if ping.has_gain {
        format!("n_ranges {nr} × (4-byte gain + n_beams {nb} × {bytes} bytes)")
    } else {
        format!("n_ranges {nr} × n_beams {nb} × {bytes} bytes")
    };
    check_data_len(ping.image.len(), nr.saturating_mul(stride), layout)?;
    check_step("range_resolution_m", ping.range_resolution_m)?;
    let az: Vec<f64> = ping
        .bearings_centideg
        .iter()
        .map(|&c| (f64::from(c) / 100.0).to_radians())
        .collect();
    let image = ping.image;
    let sample_size = ping.sample_size;
    let polar = Polar {
        producer: OCULUS_PRODUCER,
        azimuth_rad: &az,
        n_samples: nr,
        range0_m: 0.5 * ping.range_resolution_m,
        step_m: ping.range_resolution_m,
        read: |s: usize, b: usize| {
            let off = s * stride + gain + b * bytes;
            match sample_size {
                OculusSampleSize::U8 => image.get(off).copied().unwrap_or(0),
                // Little-endian: the high byte is the second one.
                OculusSampleSize::U16 => image.get(off + 1).copied().unwrap_or(0),
            }
        },
    };
    fill(&polar, meta, opts, out)
}

// ------------------------------------------------------- ProjectedSonarImage

/// `SonarImageData` dtype constants (`marine_acoustic_msgs/SonarImageData`).
pub mod sonar_image_dtype {
    /// uint8.
    pub const UINT8: u32 = 0;
    /// int8.
    pub const INT8: u32 = 1;
    /// uint16.
    pub const UINT16: u32 = 2;
    /// int16.
    pub const INT16: u32 = 3;
    /// uint32.
    pub const UINT32: u32 = 4;
    /// int32.
    pub const INT32: u32 = 5;
    /// uint64.
    pub const UINT64: u32 = 6;
    /// int64.
    pub const INT64: u32 = 7;
    /// float32.
    pub const FLOAT32: u32 = 8;
    /// float64.
    pub const FLOAT64: u32 = 9;

    /// Name of a dtype value.
    pub fn name(dtype: u32) -> &'static str {
        match dtype {
            UINT8 => "uint8",
            INT8 => "int8",
            UINT16 => "uint16",
            INT16 => "int16",
            UINT32 => "uint32",
            INT32 => "int32",
            UINT64 => "uint64",
            INT64 => "int64",
            FLOAT32 => "float32",
            FLOAT64 => "float64",
            _ => "unknown",
        }
    }
}

/// How a `ProjectedSonarImage` beam direction (x, y, z) maps to an azimuth
/// positive to starboard. The message puts Z forward (in the fan) and X up,
/// azimuth being the rotation about X; producers disagree on the sign.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BeamDirectionConvention {
    /// The UW-APL drivers and viewer: `oculus_sonar_driver` writes the
    /// device bearing `b` as `(0, −sin b, cos b)` and `sonar_image_proc`
    /// reads `b = atan2(−y, z)` and draws positive `b` on the right of the
    /// image. Azimuth (starboard) = `atan2(−y, z)`. Use this for bags from
    /// those drivers (Oculus, and other sonars published the same way).
    AplDrivers,
    /// Literal axes: Z forward, X up, right-handed, hence +Y = starboard.
    /// Azimuth (starboard) = `atan2(y, z)`.
    RightHandedAxes,
}

/// The fields of one `marine_acoustic_msgs/ProjectedSonarImage` the
/// conversion needs (`ping_info.frequency`, `ping_info.sound_speed` and the
/// vertical beamwidth `ping_info.tx_beamwidths[0]` go into [`FrameMeta`]).
#[derive(Debug, Clone, Copy)]
pub struct ProjectedSonarImage<'a> {
    /// `beam_directions`: (x, y, z) per beam.
    pub beam_directions: &'a [[f64; 3]],
    /// `ranges`: centre of each range bin, m (must be uniformly spaced).
    pub ranges: &'a [f32],
    /// `image.is_bigendian`.
    pub is_bigendian: bool,
    /// `image.dtype` ([`sonar_image_dtype`]).
    pub dtype: u32,
    /// `image.beam_count`.
    pub beam_count: u32,
    /// `image.data`, sample-major: element `(range * beam_count + beam)`.
    pub data: &'a [u8],
    /// Sign convention of `beam_directions`.
    pub convention: BeamDirectionConvention,
}

/// Relative tolerance on the spacing of `ProjectedSonarImage::ranges`.
pub const RANGE_UNIFORMITY_TOLERANCE: f64 = 1e-3;

/// Converts a `ProjectedSonarImage`: azimuth from the beam direction per
/// `convention`, beams sorted ascending, ranges must be uniform to
/// [`RANGE_UNIFORMITY_TOLERANCE`] (relative to the mean step, plus 4 f32 ulps
/// of the farthest range), bin `b` at `ranges[0] + b · step` with the mean
/// step; uint16 → `v >> 8`, uint32 → `v >> 24`, float32 → `round(255 ·
/// clamp(v, 0, 1))` (NaN → 0).
pub fn projected_sonar_image_to_frame(
    msg: &ProjectedSonarImage<'_>,
    meta: &FrameMeta,
    opts: &ConvertOptions,
    out: &mut SonarFrame,
) -> Result<(), AdapterError> {
    let nb = msg.beam_directions.len();
    check_beam_count(nb)?;
    if u64::from(msg.beam_count) != nb as u64 {
        return Err(AdapterError::BeamCountMismatch {
            beam_count: u64::from(msg.beam_count),
            directions: nb,
        });
    }
    let dtype = msg.dtype;
    let elem = match dtype {
        sonar_image_dtype::UINT8 => 1,
        sonar_image_dtype::UINT16 => 2,
        sonar_image_dtype::UINT32 | sonar_image_dtype::FLOAT32 => 4,
        _ => {
            return Err(AdapterError::UnsupportedDtype {
                dtype,
                name: sonar_image_dtype::name(dtype),
            })
        }
    };
    let nr = msg.ranges.len();
    if nr < 2 {
        return Err(AdapterError::TooFewBins { found: nr, min: 2 });
    }
    check_data_len(
        msg.data.len(),
        nr.saturating_mul(nb).saturating_mul(elem),
        format!(
            "ranges {nr} × beam_count {nb} × {elem} bytes ({})",
            sonar_image_dtype::name(dtype)
        ),
    )?;
    let (range0, step) = uniform_ranges(msg.ranges)?;
    let mut az = Vec::with_capacity(nb);
    for (beam, d) in msg.beam_directions.iter().enumerate() {
        let [x, y, z] = *d;
        let in_plane = y.hypot(z);
        if !(x.is_finite() && y.is_finite() && z.is_finite()) || in_plane <= 1e-9 {
            return Err(AdapterError::BadBeamDirection { beam, x, y, z });
        }
        az.push(match msg.convention {
            BeamDirectionConvention::AplDrivers => (-y).atan2(z),
            BeamDirectionConvention::RightHandedAxes => y.atan2(z),
        });
    }
    let data = msg.data;
    let big = msg.is_bigendian;
    let word = |off: usize, n: usize| -> Option<[u8; 4]> {
        let s = data.get(off..off + n)?;
        let mut w = [0u8; 4];
        w[..n].copy_from_slice(s);
        if big {
            w[..n].reverse();
        }
        Some(w) // little-endian, low bytes first
    };
    let polar = Polar {
        producer: PROJECTED_SONAR_IMAGE_PRODUCER,
        azimuth_rad: &az,
        n_samples: nr,
        range0_m: range0,
        step_m: step,
        read: |s: usize, b: usize| {
            let off = (s * nb + b) * elem;
            match dtype {
                sonar_image_dtype::UINT8 => data.get(off).copied().unwrap_or(0),
                sonar_image_dtype::UINT16 => word(off, 2).map_or(0, |w| w[1]),
                sonar_image_dtype::UINT32 => word(off, 4).map_or(0, |w| w[3]),
                _ => word(off, 4).map_or(0, |w| {
                    let v = f32::from_le_bytes(w);
                    // NaN → 0 (saturating cast), ±inf clamp to 0 / 255.
                    (v.clamp(0.0, 1.0) * 255.0).round() as u8
                }),
            }
        },
    };
    fill(&polar, meta, opts, out)
}

/// First range and mean step of a uniformly spaced range table.
fn uniform_ranges(ranges: &[f32]) -> Result<(f64, f64), AdapterError> {
    for (index, &r) in ranges.iter().enumerate() {
        if !r.is_finite() {
            return Err(AdapterError::NonFiniteRange {
                index,
                value: f64::from(r),
            });
        }
    }
    let n = ranges.len();
    let (first, last) = match (ranges.first(), ranges.last()) {
        (Some(&a), Some(&b)) if n >= 2 => (f64::from(a), f64::from(b)),
        _ => return Err(AdapterError::TooFewBins { found: n, min: 2 }),
    };
    check_start("ranges[0]", first)?;
    let step = (last - first) / (n - 1) as f64;
    check_step("mean step of ranges", step)?;
    let far = first.abs().max(last.abs());
    let tol = RANGE_UNIFORMITY_TOLERANCE * step + 4.0 * f64::from(f32::EPSILON) * far;
    for (i, w) in ranges.windows(2).enumerate() {
        let d = f64::from(w[1]) - f64::from(w[0]);
        if (d - step).abs() > tol {
            return Err(AdapterError::NonUniformRanges {
                index: i + 1,
                prev: i,
                step_m: d,
                expected_m: step,
                tolerance_m: tol,
            });
        }
    }
    Ok((first, step))
}

// ------------------------------------------------------------------------ core

/// A polar ping in its native order, azimuths already positive to starboard.
struct Polar<'a, F: Fn(usize, usize) -> u8> {
    producer: &'static str,
    /// Azimuth of each native beam, rad, positive to starboard.
    azimuth_rad: &'a [f64],
    n_samples: usize,
    /// Range of native sample `i` = `range0_m + i · step_m`.
    range0_m: f64,
    step_m: f64,
    /// Intensity of (native sample, native beam).
    read: F,
}

fn check_beam_count(nb: usize) -> Result<(), AdapterError> {
    if nb > MAX_BEAMS {
        return Err(AdapterError::TooManyBeams {
            beams: nb,
            max: MAX_BEAMS,
        });
    }
    if nb < 2 {
        return Err(AdapterError::TooFewBeams { beams: nb });
    }
    Ok(())
}

fn check_table_len(table: &'static str, found: usize, expected: usize) -> Result<(), AdapterError> {
    if found != expected {
        return Err(AdapterError::BeamTableLength {
            table,
            found,
            expected,
        });
    }
    Ok(())
}

fn check_data_len(found: usize, expected: usize, layout: String) -> Result<(), AdapterError> {
    if found != expected {
        return Err(AdapterError::DataLength {
            found,
            expected,
            layout,
        });
    }
    Ok(())
}

fn check_step(name: &'static str, value: f64) -> Result<(), AdapterError> {
    if !(value.is_finite() && value > 0.0) {
        return Err(AdapterError::BadRangeResolution { name, value });
    }
    Ok(())
}

fn check_start(name: &'static str, value: f64) -> Result<(), AdapterError> {
    if !(value.is_finite() && value >= 0.0) {
        return Err(AdapterError::BadRangeStart { name, value });
    }
    Ok(())
}

fn check_meta(meta: &FrameMeta) -> Result<(), AdapterError> {
    for (name, value) in [
        ("sound_speed_mps", meta.sound_speed_mps),
        ("frequency_hz", meta.frequency_hz),
        ("vertical_fov_rad", meta.vertical_fov_rad),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(AdapterError::BadMeta { name, value });
        }
    }
    if let Some(p) = meta.pose_ned {
        if let Some(&value) = p.iter().find(|v| !v.is_finite()) {
            return Err(AdapterError::BadMeta {
                name: "pose_ned",
                value,
            });
        }
    }
    Ok(())
}

/// Checks the azimuths (finite, |az| < 90° as f32, strictly monotonic as
/// f32); returns true when they descend (the frame then reverses the beams).
fn check_azimuths(az: &[f64]) -> Result<bool, AdapterError> {
    let half_pi = std::f32::consts::FRAC_PI_2;
    for (beam, &a) in az.iter().enumerate() {
        if !a.is_finite() {
            return Err(AdapterError::NonFiniteAngle { beam, value: a });
        }
        if (a as f32).abs() >= half_pi {
            return Err(AdapterError::AzimuthOutOfRange {
                beam,
                azimuth_deg: a.to_degrees(),
            });
        }
    }
    let descending = match az {
        [a0, a1, ..] => (*a1 as f32) < (*a0 as f32),
        _ => false,
    };
    for (i, w) in az.windows(2).enumerate() {
        let (p, q) = (w[0] as f32, w[1] as f32);
        let ok = if descending { q < p } else { q > p };
        if !ok {
            return Err(AdapterError::NonMonotonicAngles {
                beam: i + 1,
                azimuth_deg: w[1].to_degrees(),
                prev_beam: i,
                prev_azimuth_deg: w[0].to_degrees(),
                direction: if descending {
                    "descending"
                } else {
                    "ascending"
                },
            });
        }
    }
    Ok(descending)
}

/// Validates everything, then writes `out` (header, metadata, beam table,
/// intensities). `out` is untouched on error.
fn fill<F: Fn(usize, usize) -> u8>(
    p: &Polar<'_, F>,
    meta: &FrameMeta,
    opts: &ConvertOptions,
    out: &mut SonarFrame,
) -> Result<(), AdapterError> {
    let nb = p.azimuth_rad.len();
    check_beam_count(nb)?;
    check_meta(meta)?;
    check_start("range start", p.range0_m)?;
    check_step("range step", p.step_m)?;
    let descending = check_azimuths(p.azimuth_rad)?;
    let k = opts.bin_decimation;
    if k == 0 {
        return Err(AdapterError::BadOption {
            name: "bin_decimation",
            value: "0".into(),
            reason: "must be >= 1",
        });
    }
    let mut kept = p.n_samples;
    if let Some(m) = opts.max_range_m {
        if !(m.is_finite() && m > 0.0) {
            return Err(AdapterError::BadOption {
                name: "max_range_m",
                value: m.to_string(),
                reason: "must be finite and > 0",
            });
        }
        // Samples with range <= m (1e-9 bins of slack for rounding).
        let within = if m < p.range0_m {
            0
        } else {
            let f = ((m - p.range0_m) / p.step_m + 1e-9).floor();
            if f >= p.n_samples as f64 {
                p.n_samples
            } else {
                f as usize + 1
            }
        };
        kept = kept.min(within);
    }
    let n_bins = kept / k;
    if n_bins == 0 {
        return Err(AdapterError::NoBinsLeft {
            samples: kept,
            decimation: k,
        });
    }
    if n_bins > MAX_BINS {
        return Err(AdapterError::TooManyBins {
            bins: n_bins,
            samples: kept,
            decimation: k,
            max: MAX_BINS,
        });
    }

    // All checked: write the frame.
    let native = |ob: usize| if descending { nb - 1 - ob } else { ob };
    out.header = Header {
        seq: meta.seq,
        stamp_ns: meta.stamp_ns,
        source: ProcessId::External as u32,
        ..Header::default()
    };
    out.set_producer_name(p.producer);
    out.n_beams = nb as u32;
    out.n_bins = n_bins as u32;
    out.range_start_m = p.range0_m + 0.5 * (k - 1) as f64 * p.step_m;
    out.range_step_m = k as f64 * p.step_m;
    out.sound_speed_mps = meta.sound_speed_mps;
    out.frequency_hz = meta.frequency_hz;
    out.vertical_fov_rad = meta.vertical_fov_rad;
    match meta.pose_ned {
        Some(pose) => {
            out.pose_ned = pose;
            out.pose_valid = 1;
        }
        None => {
            out.pose_ned = [0.0; 6];
            out.pose_valid = 0;
        }
    }
    out._pad = 0;
    for (ob, a) in out.beam_azimuth_rad.iter_mut().enumerate() {
        *a = if ob < nb {
            p.azimuth_rad.get(native(ob)).map_or(0.0, |&v| v as f32)
        } else {
            0.0
        };
    }
    for (j, row) in out.data.chunks_exact_mut(nb).take(n_bins).enumerate() {
        for (ob, cell) in row.iter_mut().enumerate() {
            let b = native(ob);
            *cell = (j * k..(j + 1) * k)
                .map(|s| (p.read)(s, b))
                .max()
                .unwrap_or(0);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEG: f64 = std::f64::consts::PI / 180.0;

    /// The checks of the detector's `validate_frame` (scan.rs), plus the
    /// adapters' promise of ascending azimuths.
    fn assert_detector_accepts(f: &SonarFrame) {
        let nb = f.n_beams as usize;
        let nr = f.n_bins as usize;
        assert!((2..=MAX_BEAMS).contains(&nb), "n_beams {nb}");
        assert!((1..=MAX_BINS).contains(&nr), "n_bins {nr}");
        assert!(f.range_start_m.is_finite() && f.range_start_m >= 0.0);
        assert!(f.range_step_m.is_finite() && f.range_step_m > 0.0);
        let az = &f.beam_azimuth_rad[..nb];
        assert!(az
            .iter()
            .all(|a| a.is_finite() && a.abs() < std::f32::consts::FRAC_PI_2));
        assert!(az.windows(2).all(|w| w[1] > w[0]), "ascending azimuths");
        assert!(f.beam_azimuth_rad[nb..].iter().all(|&a| a == 0.0));
    }

    /// The single non-zero cell of a frame: (bin, beam, value).
    fn only_cell(f: &SonarFrame) -> (usize, usize, u8) {
        let nb = f.n_beams as usize;
        let n = nb * f.n_bins as usize;
        let hits: Vec<(usize, u8)> = f.data[..n]
            .iter()
            .enumerate()
            .filter(|(_, &v)| v != 0)
            .map(|(i, &v)| (i, v))
            .collect();
        assert_eq!(hits.len(), 1, "exactly one non-zero cell: {hits:?}");
        let (i, v) = hits[0];
        (i / nb, i % nb, v)
    }

    fn meta() -> FrameMeta {
        FrameMeta {
            seq: 7,
            stamp_ns: 123_456_789,
            sound_speed_mps: 1500.0,
            frequency_hz: 1.8e6,
            vertical_fov_rad: 14.0 * DEG,
            pose_ned: None,
        }
    }

    // ---- ARIS

    /// A 128-beam ARIS 3000 style table: centres from −14.705° (beam 0, the
    /// right-most beam) to +14.705°, slightly non-uniform like the real one.
    fn aris_table(nb: usize) -> Vec<f64> {
        (0..nb)
            .map(|b| {
                let u = -1.0 + 2.0 * b as f64 / (nb - 1) as f64;
                14.705 * (0.9 * u + 0.1 * u * u * u)
            })
            .collect()
    }

    struct ArisFixture {
        table: Vec<f64>,
        samples: Vec<u8>,
        spb: usize,
    }

    impl ArisFixture {
        fn new(nb: usize, spb: usize) -> Self {
            Self {
                table: aris_table(nb),
                samples: vec![0; nb * spb],
                spb,
            }
        }
        fn ping(&self) -> ArisPing<'_> {
            ArisPing {
                beam_count: self.table.len(),
                samples_per_beam: self.spb,
                beam_centres_deg: &self.table,
                window_start_m: 1.0,
                window_length_m: 10.0,
                reordered: true,
                samples: &self.samples,
            }
        }
    }

    #[test]
    fn aris_point_target_lands_reversed_with_sdk_ranges() {
        let (nb, spb) = (128, 500);
        let mut fx = ArisFixture::new(nb, spb);
        // Target: ARIS beam 20 (right of centre), sample 300.
        let (beam, sample) = (20usize, 300usize);
        fx.samples[sample * nb + beam] = 200;
        let mut f = SonarFrame::new_boxed();
        aris_to_frame(&fx.ping(), &meta(), &ConvertOptions::default(), &mut f).unwrap();
        assert_detector_accepts(&f);
        assert_eq!(f.producer_name(), ARIS_PRODUCER);
        assert_eq!((f.header.seq, f.header.stamp_ns), (7, 123_456_789));
        assert_eq!(f.pose_valid, 0);
        assert_eq!((f.n_beams, f.n_bins), (128, 500));
        let (bin, ob, v) = only_cell(&f);
        assert_eq!((bin, ob, v), (sample, nb - 1 - beam, 200));
        // ARIS beam 20 has a negative ARIS angle (right of centre) → starboard.
        let az = f64::from(f.beam_azimuth_rad[ob]);
        assert!(az > 0.0);
        assert!((az - (-fx.table[beam] * DEG)).abs() < 1e-6);
        // Range of sample i = WindowStart + i · WindowLength / SamplesPerBeam.
        let r = f.range_start_m + bin as f64 * f.range_step_m;
        assert!((r - (1.0 + 300.0 * 10.0 / 500.0)).abs() < 1e-12);
        // Frame beam 0 is the ARIS left-most beam (the port edge).
        assert!((f64::from(f.beam_azimuth_rad[0]) + fx.table[nb - 1] * DEG).abs() < 1e-6);
    }

    #[test]
    fn aris_ordering_reversal_is_a_mirror_of_the_columns() {
        let (nb, spb) = (48, 40);
        let mut fx = ArisFixture::new(nb, spb);
        for (i, v) in fx.samples.iter_mut().enumerate() {
            *v = (i * 37 % 251) as u8;
        }
        let mut f = SonarFrame::new_boxed();
        aris_to_frame(&fx.ping(), &meta(), &ConvertOptions::default(), &mut f).unwrap();
        for s in 0..spb {
            for b in 0..nb {
                assert_eq!(f.data[s * nb + (nb - 1 - b)], fx.samples[s * nb + b]);
            }
        }
    }

    #[test]
    fn aris_crop_and_decimation_fit_long_windows() {
        let (nb, spb) = (96, 2000);
        let mut fx = ArisFixture::new(nb, spb);
        let mut f = SonarFrame::new_boxed();
        let err = aris_to_frame(&fx.ping(), &meta(), &ConvertOptions::default(), &mut f);
        assert!(matches!(
            err,
            Err(AdapterError::TooManyBins {
                bins: 2000,
                max: 598,
                ..
            })
        ));
        // Decimation by 4 (max-pooling): 500 bins; target at sample 1001 → bin 250.
        fx.samples[1001 * nb + 10] = 90;
        fx.samples[1002 * nb + 10] = 150;
        let opts = ConvertOptions {
            max_range_m: None,
            bin_decimation: 4,
        };
        aris_to_frame(&fx.ping(), &meta(), &opts, &mut f).unwrap();
        assert_detector_accepts(&f);
        assert_eq!(f.n_bins, 500);
        let (bin, ob, v) = only_cell(&f);
        assert_eq!((bin, ob, v), (250, nb - 1 - 10, 150));
        let dr = 10.0 / 2000.0;
        assert!((f.range_step_m - 4.0 * dr).abs() < 1e-12);
        // Bin 250 covers samples 1000..=1003, centred at 1001.5.
        let r = f.range_start_m + 250.0 * f.range_step_m;
        assert!((r - (1.0 + 1001.5 * dr)).abs() < 1e-12);
        // Crop at 3.5 m: samples with 1 + i·0.005 <= 3.5 → i <= 500 → 501 kept.
        let opts = ConvertOptions {
            max_range_m: Some(3.5),
            bin_decimation: 1,
        };
        aris_to_frame(&fx.ping(), &meta(), &opts, &mut f).unwrap();
        assert_eq!(f.n_bins, 501);
        let opts = ConvertOptions {
            max_range_m: Some(0.5),
            bin_decimation: 1,
        };
        assert!(matches!(
            aris_to_frame(&fx.ping(), &meta(), &opts, &mut f),
            Err(AdapterError::NoBinsLeft { samples: 0, .. })
        ));
    }

    #[test]
    fn aris_bad_inputs_are_named_errors() {
        let fx = ArisFixture::new(128, 100);
        let mut f = SonarFrame::new_boxed();
        let o = ConvertOptions::default();
        let m = meta();
        let run = |p: &ArisPing<'_>, f: &mut SonarFrame| aris_to_frame(p, &m, &o, f);

        let mut p = fx.ping();
        p.reordered = false;
        assert_eq!(run(&p, &mut f), Err(AdapterError::ArisNotReordered));

        let big = vec![0.0; 600];
        let mut p = fx.ping();
        p.beam_count = 600;
        p.beam_centres_deg = &big;
        let e = run(&p, &mut f).unwrap_err();
        assert_eq!(
            e,
            AdapterError::TooManyBeams {
                beams: 600,
                max: 512
            }
        );
        assert_eq!(
            e.to_string(),
            "beam table has 600 beams, at most 512 allowed"
        );

        let odd = aris_table(130);
        let mut p = fx.ping();
        p.beam_count = 130;
        p.beam_centres_deg = &odd;
        assert!(matches!(
            run(&p, &mut f),
            Err(AdapterError::UnsupportedBeamCount { beams: 130, .. })
        ));

        let mut p = fx.ping();
        p.beam_centres_deg = &fx.table[..127];
        assert!(matches!(
            run(&p, &mut f),
            Err(AdapterError::BeamTableLength {
                found: 127,
                expected: 128,
                ..
            })
        ));

        let mut p = fx.ping();
        p.samples = &fx.samples[..12_799];
        let e = run(&p, &mut f).unwrap_err();
        assert!(matches!(
            e,
            AdapterError::DataLength {
                found: 12_799,
                expected: 12_800,
                ..
            }
        ));
        assert!(
            e.to_string().contains("intensity buffer has 12799 bytes"),
            "{e}"
        );

        let mut nan = fx.table.clone();
        nan[5] = f64::NAN;
        let mut p = fx.ping();
        p.beam_centres_deg = &nan;
        assert!(matches!(
            run(&p, &mut f),
            Err(AdapterError::NonFiniteAngle { beam: 5, .. })
        ));

        let mut dup = fx.table.clone();
        dup[9] = dup[8];
        let mut p = fx.ping();
        p.beam_centres_deg = &dup;
        assert!(matches!(
            run(&p, &mut f),
            Err(AdapterError::NonMonotonicAngles {
                beam: 9,
                prev_beam: 8,
                ..
            })
        ));

        let mut p = fx.ping();
        p.window_length_m = 0.0;
        assert!(matches!(
            run(&p, &mut f),
            Err(AdapterError::BadRangeResolution {
                name: "window_length_m",
                ..
            })
        ));
        let mut p = fx.ping();
        p.window_start_m = -0.1;
        assert!(matches!(
            run(&p, &mut f),
            Err(AdapterError::BadRangeStart { .. })
        ));

        let mut wide = fx.table.clone();
        wide[0] = -95.0;
        let mut p = fx.ping();
        p.beam_centres_deg = &wide;
        assert!(matches!(
            run(&p, &mut f),
            Err(AdapterError::AzimuthOutOfRange { beam: 0, .. })
        ));

        // Errors leave the frame untouched.
        assert_eq!(f.n_beams, 0);
        assert_eq!(f.producer_name(), "");
    }

    // ---- Oculus

    /// An M750d-style 256-beam table over ±65°, ascending (port → starboard).
    fn oculus_bearings(nb: usize) -> Vec<i16> {
        (0..nb)
            .map(|b| (-6500.0 + 13000.0 * b as f64 / (nb - 1) as f64).round() as i16)
            .collect()
    }

    /// Builds an Oculus image with one target; gain bytes (if any) are 0xFF.
    fn oculus_image(
        nb: usize,
        nr: usize,
        size: OculusSampleSize,
        has_gain: bool,
        target: (usize, usize, u16),
    ) -> Vec<u8> {
        let bytes = size.bytes();
        let gain = if has_gain { 4 } else { 0 };
        let stride = gain + nb * bytes;
        let mut img = vec![0u8; nr * stride];
        for row in 0..nr {
            img[row * stride..row * stride + gain].fill(0xFF);
        }
        let (row, beam, v) = target;
        let off = row * stride + gain + beam * bytes;
        match size {
            OculusSampleSize::U8 => img[off] = v as u8,
            OculusSampleSize::U16 => img[off..off + 2].copy_from_slice(&v.to_le_bytes()),
        }
        img
    }

    fn oculus_ping<'a>(
        bearings: &'a [i16],
        nr: usize,
        size: OculusSampleSize,
        has_gain: bool,
        image: &'a [u8],
    ) -> OculusPing<'a> {
        OculusPing {
            n_beams: bearings.len(),
            n_ranges: nr,
            bearings_centideg: bearings,
            range_resolution_m: 0.02,
            sample_size: size,
            has_gain,
            image,
        }
    }

    #[test]
    fn oculus_point_target_with_half_bin_range_offset() {
        let (nb, nr) = (256, 500);
        let bearings = oculus_bearings(nb);
        let (row, beam) = (100usize, 200usize);
        let img = oculus_image(nb, nr, OculusSampleSize::U8, false, (row, beam, 222));
        let ping = oculus_ping(&bearings, nr, OculusSampleSize::U8, false, &img);
        let mut f = SonarFrame::new_boxed();
        let mut m = meta();
        m.pose_ned = Some([1.0, 2.0, 3.0, 0.0, 0.0, 0.5]);
        oculus_to_frame(&ping, &m, &ConvertOptions::default(), &mut f).unwrap();
        assert_detector_accepts(&f);
        assert_eq!(f.producer_name(), OCULUS_PRODUCER);
        assert_eq!(f.pose_valid, 1);
        assert_eq!(f.pose_ned, [1.0, 2.0, 3.0, 0.0, 0.0, 0.5]);
        assert_eq!(only_cell(&f), (row, beam, 222));
        // (i + 0.5) · resolution.
        assert!((f.range_start_m - 0.01).abs() < 1e-15);
        assert!((f.range_step_m - 0.02).abs() < 1e-15);
        let r = f.range_start_m + row as f64 * f.range_step_m;
        assert!((r - 100.5 * 0.02).abs() < 1e-12);
        let az = f64::from(f.beam_azimuth_rad[beam]);
        assert!((az - f64::from(bearings[beam]) / 100.0 * DEG).abs() < 1e-6);
        assert!(az > 0.0, "beam 200 of 256 is to starboard");
    }

    #[test]
    fn oculus_gain_bytes_are_skipped_8_and_16_bit() {
        let (nb, nr) = (256, 64);
        let bearings = oculus_bearings(nb);
        for (size, v, expect) in [
            (OculusSampleSize::U8, 0x7Bu16, 0x7Bu8),
            (OculusSampleSize::U16, 0xABCD, 0xAB),
        ] {
            for has_gain in [false, true] {
                let img = oculus_image(nb, nr, size, has_gain, (40, 3, v));
                let ping = oculus_ping(&bearings, nr, size, has_gain, &img);
                let mut f = SonarFrame::new_boxed();
                oculus_to_frame(&ping, &meta(), &ConvertOptions::default(), &mut f).unwrap();
                // With the gains not skipped, 0xFF bytes would show up.
                assert_eq!(only_cell(&f), (40, 3, expect), "{size:?} gain {has_gain}");
            }
        }
        // A gain-carrying image read as gain-free is a length error.
        let img = oculus_image(nb, nr, OculusSampleSize::U8, true, (0, 0, 1));
        let ping = oculus_ping(&bearings, nr, OculusSampleSize::U8, false, &img);
        let mut f = SonarFrame::new_boxed();
        let e = oculus_to_frame(&ping, &meta(), &ConvertOptions::default(), &mut f).unwrap_err();
        assert_eq!(
            e,
            AdapterError::DataLength {
                found: 64 * 260,
                expected: 64 * 256,
                layout: "n_ranges 64 × n_beams 256 × 1 bytes".into(),
            }
        );
    }

    #[test]
    fn oculus_descending_table_is_sorted_and_bad_inputs_fail() {
        let (nb, nr) = (130, 10);
        let mut bearings = oculus_bearings(nb);
        bearings.reverse();
        let img = oculus_image(nb, nr, OculusSampleSize::U8, false, (5, 0, 9));
        let ping = oculus_ping(&bearings, nr, OculusSampleSize::U8, false, &img);
        let mut f = SonarFrame::new_boxed();
        let o = ConvertOptions::default();
        oculus_to_frame(&ping, &meta(), &o, &mut f).unwrap();
        assert_detector_accepts(&f);
        // Native beam 0 is now the starboard edge → last frame beam.
        assert_eq!(only_cell(&f), (5, nb - 1, 9));

        let mut p = ping;
        p.range_resolution_m = 0.0;
        let e = oculus_to_frame(&p, &meta(), &o, &mut f).unwrap_err();
        assert!(matches!(
            e,
            AdapterError::BadRangeResolution {
                name: "range_resolution_m",
                ..
            }
        ));
        let mut p = ping;
        p.n_beams = 129;
        assert!(matches!(
            oculus_to_frame(&p, &meta(), &o, &mut f),
            Err(AdapterError::BeamTableLength { found: 130, .. })
        ));
        let mut p = ping;
        p.n_ranges = 0;
        assert!(matches!(
            oculus_to_frame(&p, &meta(), &o, &mut f),
            Err(AdapterError::TooFewBins { found: 0, .. })
        ));
        let one = [0i16];
        let mut p = ping;
        p.bearings_centideg = &one;
        p.n_beams = 1;
        assert!(matches!(
            oculus_to_frame(&p, &meta(), &o, &mut f),
            Err(AdapterError::TooFewBeams { beams: 1 })
        ));
        let mut zig = bearings.clone();
        zig.swap(60, 61);
        let mut p = ping;
        p.bearings_centideg = &zig;
        assert!(matches!(
            oculus_to_frame(&p, &meta(), &o, &mut f),
            Err(AdapterError::NonMonotonicAngles { beam: 61, .. })
        ));
        let mut m = meta();
        m.pose_ned = Some([0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]);
        assert!(matches!(
            oculus_to_frame(&ping, &m, &o, &mut f),
            Err(AdapterError::BadMeta {
                name: "pose_ned",
                ..
            })
        ));
        let bad = ConvertOptions {
            max_range_m: None,
            bin_decimation: 0,
        };
        assert!(matches!(
            oculus_to_frame(&ping, &meta(), &bad, &mut f),
            Err(AdapterError::BadOption {
                name: "bin_decimation",
                ..
            })
        ));
    }

    // ---- ProjectedSonarImage

    /// The UW-APL oculus_sonar_driver encoding of a bearing b: (0, −sin b, cos b).
    fn apl_directions(bearings_rad: &[f64]) -> Vec<[f64; 3]> {
        bearings_rad
            .iter()
            .map(|b| [0.0, -b.sin(), b.cos()])
            .collect()
    }

    fn encode(dtype: u32, big: bool, v: f64) -> Vec<u8> {
        match (dtype, big) {
            (sonar_image_dtype::UINT8, _) => vec![v as u8],
            (sonar_image_dtype::UINT16, false) => (v as u16).to_le_bytes().to_vec(),
            (sonar_image_dtype::UINT16, true) => (v as u16).to_be_bytes().to_vec(),
            (sonar_image_dtype::UINT32, false) => (v as u32).to_le_bytes().to_vec(),
            (sonar_image_dtype::UINT32, true) => (v as u32).to_be_bytes().to_vec(),
            (sonar_image_dtype::FLOAT32, false) => (v as f32).to_le_bytes().to_vec(),
            (sonar_image_dtype::FLOAT32, true) => (v as f32).to_be_bytes().to_vec(),
            _ => unreachable!(),
        }
    }

    /// Sample-major image with one target value at (range, beam).
    fn psi_data(
        nb: usize,
        nr: usize,
        dtype: u32,
        big: bool,
        target: (usize, usize, f64),
    ) -> Vec<u8> {
        let zero = encode(dtype, big, 0.0);
        let elem = zero.len();
        let mut d = zero.repeat(nb * nr);
        let (r, b, v) = target;
        let off = (r * nb + b) * elem;
        d[off..off + elem].copy_from_slice(&encode(dtype, big, v));
        d
    }

    fn uniform(nb: usize, half_deg: f64) -> Vec<f64> {
        (0..nb)
            .map(|b| (-half_deg + 2.0 * half_deg * b as f64 / (nb - 1) as f64) * DEG)
            .collect()
    }

    #[test]
    fn projected_point_target_both_conventions() {
        let (nb, nr) = (64, 300);
        let bearings = uniform(nb, 45.0);
        let dirs = apl_directions(&bearings);
        let ranges: Vec<f32> = (0..nr).map(|i| 0.3 + 0.05 * i as f32).collect();
        let data = psi_data(nb, nr, sonar_image_dtype::UINT8, false, (123, 50, 77.0));
        let mut msg = ProjectedSonarImage {
            beam_directions: &dirs,
            ranges: &ranges,
            is_bigendian: false,
            dtype: sonar_image_dtype::UINT8,
            beam_count: nb as u32,
            data: &data,
            convention: BeamDirectionConvention::AplDrivers,
        };
        let mut f = SonarFrame::new_boxed();
        let o = ConvertOptions::default();
        projected_sonar_image_to_frame(&msg, &meta(), &o, &mut f).unwrap();
        assert_detector_accepts(&f);
        assert_eq!(f.producer_name(), PROJECTED_SONAR_IMAGE_PRODUCER);
        assert_eq!(only_cell(&f), (123, 50, 77));
        assert!((f64::from(f.beam_azimuth_rad[50]) - bearings[50]).abs() < 1e-6);
        assert!((f.range_start_m - 0.3).abs() < 1e-6);
        assert!((f.range_step_m - 0.05).abs() < 1e-6);
        let r = f.range_start_m + 123.0 * f.range_step_m;
        assert!((r - f64::from(ranges[123])).abs() < 1e-5);

        // Right-handed reading of the same message: mirrored fan.
        msg.convention = BeamDirectionConvention::RightHandedAxes;
        projected_sonar_image_to_frame(&msg, &meta(), &o, &mut f).unwrap();
        assert_detector_accepts(&f);
        assert_eq!(only_cell(&f), (123, nb - 1 - 50, 77));
        assert!((f64::from(f.beam_azimuth_rad[nb - 1 - 50]) + bearings[50]).abs() < 1e-6);
    }

    #[test]
    fn projected_dtypes_scale_to_8_bit() {
        let (nb, nr) = (16, 20);
        let dirs = apl_directions(&uniform(nb, 20.0));
        let ranges: Vec<f32> = (0..nr).map(|i| 0.1 * (i as f32 + 0.5)).collect();
        let cases = [
            (sonar_image_dtype::UINT16, false, 0xABCD as f64, 0xABu8),
            (sonar_image_dtype::UINT16, true, 0xABCD as f64, 0xAB),
            (sonar_image_dtype::UINT32, false, 0x12345678 as f64, 0x12),
            (sonar_image_dtype::UINT32, true, 0x12345678 as f64, 0x12),
            (sonar_image_dtype::FLOAT32, false, 0.5, 128),
            (sonar_image_dtype::FLOAT32, true, 2.0, 255),
        ];
        for (dtype, big, v, expect) in cases {
            let data = psi_data(nb, nr, dtype, big, (7, 3, v));
            let msg = ProjectedSonarImage {
                beam_directions: &dirs,
                ranges: &ranges,
                is_bigendian: big,
                dtype,
                beam_count: nb as u32,
                data: &data,
                convention: BeamDirectionConvention::AplDrivers,
            };
            let mut f = SonarFrame::new_boxed();
            projected_sonar_image_to_frame(&msg, &meta(), &ConvertOptions::default(), &mut f)
                .unwrap();
            assert_eq!(only_cell(&f), (7, 3, expect), "dtype {dtype} big {big}");
        }
        // NaN and negative float samples are 0.
        let mut data = psi_data(nb, nr, sonar_image_dtype::FLOAT32, false, (1, 1, -3.0));
        data[..4].copy_from_slice(&f32::NAN.to_le_bytes());
        let msg = ProjectedSonarImage {
            beam_directions: &dirs,
            ranges: &ranges,
            is_bigendian: false,
            dtype: sonar_image_dtype::FLOAT32,
            beam_count: nb as u32,
            data: &data,
            convention: BeamDirectionConvention::AplDrivers,
        };
        let mut f = SonarFrame::new_boxed();
        f.data.fill(1);
        projected_sonar_image_to_frame(&msg, &meta(), &ConvertOptions::default(), &mut f).unwrap();
        assert!(f.data[..nb * nr].iter().all(|&v| v == 0));
    }

    #[test]
    fn projected_bad_inputs_are_named_errors() {
        let (nb, nr) = (32, 50);
        let dirs = apl_directions(&uniform(nb, 30.0));
        let ranges: Vec<f32> = (0..nr).map(|i| 0.5 + 0.1 * i as f32).collect();
        let data = psi_data(nb, nr, sonar_image_dtype::UINT8, false, (0, 0, 1.0));
        let msg = ProjectedSonarImage {
            beam_directions: &dirs,
            ranges: &ranges,
            is_bigendian: false,
            dtype: sonar_image_dtype::UINT8,
            beam_count: nb as u32,
            data: &data,
            convention: BeamDirectionConvention::AplDrivers,
        };
        let mut f = SonarFrame::new_boxed();
        let o = ConvertOptions::default();
        let run = |m: &ProjectedSonarImage<'_>, f: &mut SonarFrame| {
            projected_sonar_image_to_frame(m, &meta(), &o, f)
        };

        let mut bent = ranges.clone();
        bent[20] += 0.01;
        let mut m = msg;
        m.ranges = &bent;
        assert!(matches!(
            run(&m, &mut f),
            Err(AdapterError::NonUniformRanges {
                index: 20,
                prev: 19,
                ..
            })
        ));
        // f32 rounding of a long uniform table is not non-uniformity.
        let far: Vec<f32> = (0..nr).map(|i| 99.0 + 0.01 * i as f32).collect();
        let mut m = msg;
        m.ranges = &far;
        run(&m, &mut f).unwrap();

        let mut m = msg;
        m.dtype = sonar_image_dtype::INT16;
        assert_eq!(
            run(&m, &mut f),
            Err(AdapterError::UnsupportedDtype {
                dtype: 3,
                name: "int16"
            })
        );
        let mut m = msg;
        m.beam_count = 31;
        assert!(matches!(
            run(&m, &mut f),
            Err(AdapterError::BeamCountMismatch {
                beam_count: 31,
                directions: 32
            })
        ));
        let mut m = msg;
        m.data = &data[1..];
        assert!(matches!(
            run(&m, &mut f),
            Err(AdapterError::DataLength {
                found: 1599,
                expected: 1600,
                ..
            })
        ));
        let mut zero = dirs.clone();
        zero[4] = [1.0, 0.0, 0.0];
        let mut m = msg;
        m.beam_directions = &zero;
        assert!(matches!(
            run(&m, &mut f),
            Err(AdapterError::BadBeamDirection { beam: 4, .. })
        ));
        let mut back = dirs.clone();
        back[0] = [0.0, 0.1, -1.0];
        let mut m = msg;
        m.beam_directions = &back;
        assert!(matches!(
            run(&m, &mut f),
            Err(AdapterError::AzimuthOutOfRange { beam: 0, .. })
        ));
        let mut neg = ranges.clone();
        for r in &mut neg {
            *r -= 1.0;
        }
        let mut m = msg;
        m.ranges = &neg;
        assert!(matches!(
            run(&m, &mut f),
            Err(AdapterError::BadRangeStart { .. })
        ));
        let mut m = msg;
        m.ranges = &ranges[..1];
        m.data = &data[..nb];
        assert!(matches!(
            run(&m, &mut f),
            Err(AdapterError::TooFewBins { found: 1, min: 2 })
        ));
        let mut inf = ranges.clone();
        inf[3] = f32::INFINITY;
        let mut m = msg;
        m.ranges = &inf;
        assert!(matches!(
            run(&m, &mut f),
            Err(AdapterError::NonFiniteRange { index: 3, .. })
        ));
    }

    #[test]
    fn oculus_via_apl_projected_sonar_image_matches_direct_conversion() {
        // What oculus_sonar_driver publishes for a ping must convert to the
        // same frame as the ping itself.
        let (nb, nr) = (256, 200);
        let bearings = oculus_bearings(nb);
        let mut img = vec![0u8; nr * nb];
        for (i, v) in img.iter_mut().enumerate() {
            *v = (i * 131 % 256) as u8;
        }
        let ping = oculus_ping(&bearings, nr, OculusSampleSize::U8, false, &img);
        let mut direct = SonarFrame::new_boxed();
        let o = ConvertOptions::default();
        oculus_to_frame(&ping, &meta(), &o, &mut direct).unwrap();

        let b_rad: Vec<f64> = bearings
            .iter()
            .map(|&c| (f64::from(c) / 100.0).to_radians())
            .collect();
        let dirs: Vec<[f64; 3]> = apl_directions(&b_rad)
            .iter()
            .map(|d| d.map(|c| f64::from(c as f32))) // geometry_msgs via f32 math
            .collect();
        let ranges: Vec<f32> = (0..nr).map(|i| (i as f32 + 0.5) * 0.02).collect();
        let msg = ProjectedSonarImage {
            beam_directions: &dirs,
            ranges: &ranges,
            is_bigendian: false,
            dtype: sonar_image_dtype::UINT8,
            beam_count: nb as u32,
            data: &img,
            convention: BeamDirectionConvention::AplDrivers,
        };
        let mut via = SonarFrame::new_boxed();
        projected_sonar_image_to_frame(&msg, &meta(), &o, &mut via).unwrap();
        assert_eq!((via.n_beams, via.n_bins), (direct.n_beams, direct.n_bins));
        assert_eq!(via.data[..nb * nr], direct.data[..nb * nr]);
        let pairs = via.beam_azimuth_rad.iter().zip(&direct.beam_azimuth_rad);
        for (b, (v, d)) in pairs.enumerate().take(nb) {
            assert!((v - d).abs() < 1e-6, "beam {b}: {v} vs {d}");
        }
        assert!((via.range_start_m - direct.range_start_m).abs() < 1e-6);
        assert!((via.range_step_m - direct.range_step_m).abs() < 1e-7);
    }
}
