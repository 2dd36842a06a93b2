//! Slow reference helpers for tests and examples only: nearest-neighbour scan
//! conversion to the thesis's 512 × 598 canvas (sonar at (w/2, h), one range
//! step per pixel) and an OpenCV-style bilateral filter. The detector crate has
//! the real scan conversion.

use shared_types::SonarFrame;

/// Canvas width, px.
pub const W: usize = 512;
/// Canvas height, px.
pub const H: usize = 598;

/// Polar → Cartesian canvas (row-major, `H` rows of `W`), nearest neighbour;
/// outside the fan = 0.
pub fn to_cartesian(frame: &SonarFrame) -> Vec<u8> {
    let nb = frame.n_beams as usize;
    let nr = frame.n_bins as usize;
    let mut out = vec![0u8; W * H];
    if nb < 2 || nr < 2 {
        return out;
    }
    let b0 = f64::from(frame.beam_azimuth_rad[0]);
    let b1 = f64::from(frame.beam_azimuth_rad[nb - 1]);
    let db = (b1 - b0) / (nb - 1) as f64;
    for v in 0..H {
        for u in 0..W {
            let x = (H - v) as f64; // forward, px (= range steps)
            let y = u as f64 + 0.5 - (W / 2) as f64; // starboard, px
            let r = (x * x + y * y).sqrt();
            let b = y.atan2(x);
            let j = ((b - b0) / db).round();
            let i = r.round();
            if j < 0.0 || j >= nb as f64 || i >= nr as f64 {
                continue;
            }
            out[v * W + u] = frame.data[i as usize * nb + j as usize];
        }
    }
    out
}

/// Sonar {M} coordinates (x fore, y starboard, m) → canvas pixel (u, v).
pub fn metres_to_px(x_m: f64, y_m: f64, step_m: f64) -> (f64, f64) {
    ((W / 2) as f64 + y_m / step_m, H as f64 - x_m / step_m)
}

/// Bilateral filter with OpenCV semantics (diameter `d`, Gaussian colour and
/// space weights, circular window, border replicated).
pub fn bilateral(
    img: &[u8],
    w: usize,
    h: usize,
    d: usize,
    sigma_color: f64,
    sigma_space: f64,
) -> Vec<u8> {
    let rad = (d / 2) as isize;
    let gc = -0.5 / (sigma_color * sigma_color);
    let gs = -0.5 / (sigma_space * sigma_space);
    let color_w: Vec<f64> = (0..256)
        .map(|i| (f64::from(i) * f64::from(i) * gc).exp())
        .collect();
    let mut offs = Vec::new();
    for dy in -rad..=rad {
        for dx in -rad..=rad {
            let r2 = (dx * dx + dy * dy) as f64;
            if r2.sqrt() <= rad as f64 {
                offs.push((dx, dy, (r2 * gs).exp()));
            }
        }
    }
    let mut out = vec![0u8; w * h];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let c = img[y as usize * w + x as usize];
            let (mut sw, mut sv) = (0.0, 0.0);
            for &(dx, dy, ws) in &offs {
                let xx = (x + dx).clamp(0, w as isize - 1) as usize;
                let yy = (y + dy).clamp(0, h as isize - 1) as usize;
                let v = img[yy * w + xx];
                let wt = ws * color_w[usize::from(v.abs_diff(c))];
                sw += wt;
                sv += wt * f64::from(v);
            }
            out[y as usize * w + x as usize] = (sv / sw).round() as u8;
        }
    }
    out
}
