//! Blueprint Subsea Oculus M-series `SimplePingResult` (v2).

use shared_types::SonarFrame;

use crate::polar::{check_beam_count, check_len, check_step, fill, Length, Polar};
use crate::{AdapterError, ConvertOptions, FrameMeta, OCULUS_PRODUCER};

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
    pub(crate) fn bytes(self) -> usize {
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
    check_len(
        Length::Table("bearings_centideg"),
        ping.bearings_centideg.len(),
        nb,
    )?;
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
    check_len(
        Length::Data(layout),
        ping.image.len(),
        nr.saturating_mul(stride),
    )?;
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
