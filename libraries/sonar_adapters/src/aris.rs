//! Sound Metrics ARIS frames.

use shared_types::SonarFrame;

use crate::polar::{check_beam_count, check_len, check_start, check_step, fill, Length, Polar};
use crate::{AdapterError, ConvertOptions, FrameMeta, ARIS_PRODUCER};

/// Beam counts of the ARIS ping modes (ARIS File SDK, `understanding-aris-data.md`).
pub const ARIS_BEAM_COUNTS: [usize; 4] = [48, 64, 96, 128];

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
    check_len(
        Length::Table("beam_centres_deg"),
        ping.beam_centres_deg.len(),
        nb,
    )?;
    if !ping.reordered {
        return Err(AdapterError::ArisNotReordered);
    }
    let ns = ping.samples_per_beam;
    if ns == 0 {
        return Err(AdapterError::TooFewBins { found: 0, min: 1 });
    }
    check_len(
        Length::Data(format!("samples_per_beam {ns} × beam_count {nb} × 1 byte")),
        ping.samples.len(),
        ns.saturating_mul(nb),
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
