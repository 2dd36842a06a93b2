//! Sonar images of any size and layout (a PNG exported by another sonar's
//! software, a frame of a dataset) converted into a [`SonarFrame`]: the
//! importer for frames this project did not make. Two layouts:
//!
//! * [`PolarImage`]: columns are beams spread evenly over the field of view
//!   (the first column at −FOV/2, the last at +FOV/2, as the simulator's
//!   beam table), rows are range samples, row `i` at
//!   `range_start_m + i · (range_end_m − range_start_m) / rows`;
//! * [`FanImage`]: a Cartesian display of the fan (this project's canvas,
//!   or any sonar viewer's): the sonar at the apex pixel, a fixed scale in
//!   metres per pixel, forward up (or down) the image.
//!
//! Images larger than a frame are reduced as the adapters reduce range
//! samples ([`ConvertOptions::bin_decimation`]): each output beam or bin is
//! the MAXIMUM of the columns or rows it covers, which keeps thin bright
//! echoes such as net twine.

use shared_types::{SonarFrame, MAX_BEAMS, MAX_BINS};

use crate::polar::{check_len, fill, Length, Polar};
use crate::{AdapterError, ConvertOptions, FrameMeta};

/// Producer name of frames converted from a polar image.
pub const POLAR_IMAGE_PRODUCER: &str = "polar_image";
/// Producer name of frames converted from a fan image.
pub const FAN_IMAGE_PRODUCER: &str = "fan_image";

/// A polar sonar image, grey, row-major (`grey[row · width + column]`).
#[derive(Debug, Clone, Copy)]
pub struct PolarImage<'a> {
    /// Columns (beams).
    pub width: usize,
    /// Rows (range samples).
    pub height: usize,
    /// Grey levels, `width · height` bytes.
    pub grey: &'a [u8],
    /// Horizontal field of view between the first and the last beam, rad.
    pub fov_rad: f64,
    /// Range of the nearest row, m.
    pub range_start_m: f64,
    /// Far edge of the farthest row, m.
    pub range_end_m: f64,
    /// The first row is the farthest (the image shows range growing upward).
    pub far_row_first: bool,
    /// The first column is the starboard beam (the image is mirrored).
    pub starboard_column_first: bool,
}

/// A Cartesian (fan) sonar image, grey, row-major.
#[derive(Debug, Clone, Copy)]
pub struct FanImage<'a> {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Grey levels, `width · height` bytes.
    pub grey: &'a [u8],
    /// The sonar's position on the image, pixels (x right, y down; this
    /// project's canvas: (256, 598)).
    pub apex_px: [f64; 2],
    /// Scale, metres per pixel across (x) and down (y) the image: a display
    /// whose pixels are not square has two.
    pub m_per_px: [f64; 2],
    /// Horizontal field of view, rad.
    pub fov_rad: f64,
    /// Maximum range shown, m.
    pub range_max_m: f64,
    /// Range grows down the image (the apex at the top).
    pub range_down: bool,
    /// Starboard is to the left of the image (mirrored).
    pub starboard_left: bool,
}

/// What every image is checked for: `width · height` grey bytes, and a
/// field of view in (0, 180) deg.
fn check_image(width: usize, height: usize, grey: &[u8], fov_rad: f64) -> Result<(), AdapterError> {
    check_len(
        Length::Data(format!("width {width} × height {height} × 1 byte")),
        grey.len(),
        width.saturating_mul(height),
    )?;
    if fov_rad.is_finite() && fov_rad > 0.0 && fov_rad < std::f64::consts::PI {
        return Ok(());
    }
    Err(AdapterError::BadOption {
        name: "fov",
        value: format!("{} deg", fov_rad.to_degrees()),
        reason: "the field of view must be in (0, 180) deg",
    })
}

/// Azimuths of `n` beams spread evenly over `fov_rad`, edge to edge (the
/// simulator's table: the same f64 expression, so a frame written by
/// `render --polar` comes back with its own beam table).
fn even_azimuths(n: usize, fov_rad: f64) -> Vec<f64> {
    (0..n)
        .map(|j| -fov_rad / 2.0 + fov_rad * j as f64 / (n - 1).max(1) as f64)
        .collect()
}

/// The factor that brings `n` within `max` by taking every `k` together.
fn reduction(n: usize, max: usize) -> usize {
    n.div_ceil(max).max(1)
}

/// [`fill`] with `bin_decimation` raised until the samples fit [`MAX_BINS`].
fn fill_within_frame<F: Fn(usize, usize) -> u8>(
    p: &Polar<'_, F>,
    meta: &FrameMeta,
    opts: &ConvertOptions,
    out: &mut SonarFrame,
) -> Result<(), AdapterError> {
    let opts = ConvertOptions {
        bin_decimation: opts.bin_decimation.max(reduction(p.n_samples, MAX_BINS)),
        ..*opts
    };
    fill(p, meta, &opts, out)
}

/// Converts a polar image. Beams beyond [`MAX_BEAMS`] are taken `kb` columns
/// at a time (the maximum of each group, its azimuth the group's mean, a
/// trailing partial group kept); rows beyond [`MAX_BINS`] through
/// `bin_decimation`, raised as needed. `out` is untouched on error.
pub fn polar_image_to_frame(
    img: &PolarImage<'_>,
    meta: &FrameMeta,
    opts: &ConvertOptions,
    out: &mut SonarFrame,
) -> Result<(), AdapterError> {
    check_image(img.width, img.height, img.grey, img.fov_rad)?;
    if img.height == 0 {
        return Err(AdapterError::TooFewBins { found: 0, min: 1 });
    }
    let span = img.range_end_m - img.range_start_m;
    if !(span.is_finite() && span > 0.0) {
        return Err(AdapterError::BadOption {
            name: "range",
            value: format!("{}..{} m", img.range_start_m, img.range_end_m),
            reason: "the far range must be finite and beyond the near one",
        });
    }
    let kb = reduction(img.width, MAX_BEAMS);
    let nb = img.width.div_ceil(kb);
    let az_col = even_azimuths(img.width, img.fov_rad);
    let az: Vec<f64> = (0..nb)
        .map(|b| {
            let cols = &az_col[b * kb..((b + 1) * kb).min(img.width)];
            cols.iter().sum::<f64>() / cols.len() as f64
        })
        .collect();
    let (w, h) = (img.width, img.height);
    let read = |s: usize, b: usize| {
        let row = if img.far_row_first { h - 1 - s } else { s };
        (b * kb..((b + 1) * kb).min(w))
            .map(|c| {
                let col = if img.starboard_column_first {
                    w - 1 - c
                } else {
                    c
                };
                img.grey[row * w + col]
            })
            .max()
            .unwrap_or(0)
    };
    let p = Polar {
        producer: POLAR_IMAGE_PRODUCER,
        azimuth_rad: &az,
        n_samples: h,
        range0_m: img.range_start_m,
        step_m: span / h as f64,
        read,
    };
    fill_within_frame(&p, meta, opts, out)
}

/// Converts a fan image: the fan is sampled (bilinear, 0 outside the
/// image) on a polar grid of one range sample per pixel from 0 to
/// `range_max_m` and one beam per pixel of arc at the maximum range (at
/// most [`MAX_BEAMS`]); range samples beyond [`MAX_BINS`] through
/// `bin_decimation`, raised as needed. `out` is untouched on error.
pub fn fan_image_to_frame(
    img: &FanImage<'_>,
    meta: &FrameMeta,
    opts: &ConvertOptions,
    out: &mut SonarFrame,
) -> Result<(), AdapterError> {
    check_image(img.width, img.height, img.grey, img.fov_rad)?;
    let bad = |name: &'static str, value: String, reason: &'static str| {
        Err(AdapterError::BadOption {
            name,
            value,
            reason,
        })
    };
    if !img.m_per_px.iter().all(|s| s.is_finite() && *s > 0.0) {
        return bad(
            "m_per_px",
            format!("{:?}", img.m_per_px),
            "each scale (x, y) must be finite and > 0",
        );
    }
    if !(img.range_max_m.is_finite() && img.range_max_m > 0.0) {
        return bad(
            "range_max_m",
            img.range_max_m.to_string(),
            "the maximum range must be finite and > 0",
        );
    }
    if !img.apex_px.iter().all(|v| v.is_finite()) {
        return bad(
            "apex_px",
            format!("{:?}", img.apex_px),
            "the apex must be finite",
        );
    }
    // One range sample and one beam per pixel of the finer axis.
    let [mx, my] = img.m_per_px;
    let fine = mx.min(my);
    let n_samples = (img.range_max_m / fine).round() as usize;
    if n_samples < 2 {
        return Err(AdapterError::TooFewBins {
            found: n_samples,
            min: 2,
        });
    }
    let step = img.range_max_m / n_samples as f64;
    let arc_px = img.fov_rad * img.range_max_m / fine;
    let nb = ((arc_px.round() as usize) + 1).clamp(2, MAX_BEAMS);
    let az = even_azimuths(nb, img.fov_rad);
    let (w, h) = (img.width, img.height);
    let px = |x: usize, y: usize| f64::from(img.grey[y * w + x]);
    let bilinear = |x: f64, y: f64| -> u8 {
        if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64) {
            return 0;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let top = px(x0, y0) * (1.0 - fx) + px(x1, y0) * fx;
        let bottom = px(x0, y1) * (1.0 - fx) + px(x1, y1) * fx;
        (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8
    };
    let trig: Vec<[f64; 2]> = az.iter().map(|a| [a.sin(), a.cos()]).collect();
    let (sx, sy) = (
        if img.starboard_left { -1.0 } else { 1.0 },
        if img.range_down { 1.0 } else { -1.0 },
    );
    let mut polar = vec![0u8; n_samples * nb];
    if w > 0 && h > 0 {
        for (s, row) in polar.chunks_exact_mut(nb).enumerate() {
            let (rx_px, ry_px) = (s as f64 * step / mx, s as f64 * step / my);
            for (cell, [sin, cos]) in row.iter_mut().zip(&trig) {
                *cell = bilinear(
                    img.apex_px[0] + sx * rx_px * sin,
                    img.apex_px[1] + sy * ry_px * cos,
                );
            }
        }
    }
    let p = Polar {
        producer: FAN_IMAGE_PRODUCER,
        azimuth_rad: &az,
        n_samples,
        range0_m: 0.0,
        step_m: step,
        read: |s: usize, b: usize| polar[s * nb + b],
    };
    fill_within_frame(&p, meta, opts, out)
}
