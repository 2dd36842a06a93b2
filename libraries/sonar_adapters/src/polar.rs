//! The core every adapter ends in: a polar ping in its native order,
//! validated and written into a [`SonarFrame`].

use shared_types::{Header, ProcessId, SonarFrame, MAX_BEAMS, MAX_BINS};

use crate::{AdapterError, ConvertOptions, FrameMeta};

/// A polar ping in its native order, azimuths already positive to starboard.
pub(crate) struct Polar<'a, F: Fn(usize, usize) -> u8> {
    pub(crate) producer: &'static str,
    /// Azimuth of each native beam, rad, positive to starboard.
    pub(crate) azimuth_rad: &'a [f64],
    pub(crate) n_samples: usize,
    /// Range of native sample `i` = `range0_m + i · step_m`.
    pub(crate) range0_m: f64,
    pub(crate) step_m: f64,
    /// Intensity of (native sample, native beam).
    pub(crate) read: F,
}

pub(crate) fn check_beam_count(nb: usize) -> Result<(), AdapterError> {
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

/// What a length check is about: a per-beam table, or the sample buffer
/// (with its layout for the message).
pub(crate) enum Length {
    Table(&'static str),
    Data(String),
}

/// `Ok` when the length of `of` is the one expected, else its named error.
pub(crate) fn check_len(of: Length, found: usize, expected: usize) -> Result<(), AdapterError> {
    if found == expected {
        return Ok(());
    }
    Err(match of {
        Length::Table(table) => AdapterError::BeamTableLength {
            table,
            found,
            expected,
        },
        Length::Data(layout) => AdapterError::DataLength {
            found,
            expected,
            layout,
        },
    })
}

pub(crate) fn check_step(name: &'static str, value: f64) -> Result<(), AdapterError> {
    if !(value.is_finite() && value > 0.0) {
        return Err(AdapterError::BadRangeResolution { name, value });
    }
    Ok(())
}

pub(crate) fn check_start(name: &'static str, value: f64) -> Result<(), AdapterError> {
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
pub(crate) fn fill<F: Fn(usize, usize) -> u8>(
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
