//! The ROS message `marine_acoustic_msgs/ProjectedSonarImage`.

use shared_types::SonarFrame;

use crate::polar::{check_beam_count, check_len, check_start, check_step, fill, Length, Polar};
use crate::{AdapterError, ConvertOptions, FrameMeta, PROJECTED_SONAR_IMAGE_PRODUCER};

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
    let layout = format!(
        "ranges {nr} × beam_count {nb} × {elem} bytes ({})",
        sonar_image_dtype::name(dtype)
    );
    check_len(
        Length::Data(layout),
        msg.data.len(),
        nr.saturating_mul(nb).saturating_mul(elem),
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
