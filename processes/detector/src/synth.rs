//! Deterministic synthetic canvases for tests and benchmarks (no simulator
//! dependency): clean disks at the post positions, and a speckled scene
//! resembling Fig. 4.4/4.7 (Rayleigh speckle in the 60° fan, posts, net arc,
//! a surface reverberation line).

use crate::GrayCanvas;

/// SplitMix64: a small, fast, deterministic generator.
#[derive(Debug, Clone)]
pub struct SplitMix(u64);

impl SplitMix {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in (0, 1].
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }
    /// Rayleigh with unit mean.
    pub fn rayleigh_unit_mean(&mut self) -> f64 {
        // Mean of Rayleigh(σ) is σ·sqrt(π/2).
        (-2.0 * self.uniform().ln()).sqrt() / (std::f64::consts::PI / 2.0).sqrt()
    }
}

/// Post positions (px) of `n` posts on a circle of radius `r_px` around
/// `center_px`, starting at angle `phase_rad` from the canvas +x axis.
pub fn post_positions(center_px: [f64; 2], r_px: f64, n: usize, phase_rad: f64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|i| {
            let a = phase_rad + i as f64 * std::f64::consts::TAU / n as f64;
            [center_px[0] + r_px * a.cos(), center_px[1] + r_px * a.sin()]
        })
        .collect()
}

/// Draws a filled disk.
pub fn draw_disk(c: &mut GrayCanvas, center: [f64; 2], radius: f64, value: u8) {
    let (w, h) = (c.width() as i64, c.height() as i64);
    let x0 = ((center[0] - radius).floor() as i64).max(0);
    let x1 = ((center[0] + radius).ceil() as i64).min(w - 1);
    let y0 = ((center[1] - radius).floor() as i64).max(0);
    let y1 = ((center[1] + radius).ceil() as i64).min(h - 1);
    for y in y0..=y1 {
        for x in x0..=x1 {
            if (x as f64 - center[0]).hypot(y as f64 - center[1]) <= radius {
                c.set(x as usize, y as usize, value);
            }
        }
    }
}

/// A black 512 × 598 canvas with a disk of `disk_r` px at each post
/// position that falls on the canvas.
pub fn ring_of_disks(
    center_px: [f64; 2],
    r_px: f64,
    n: usize,
    disk_r: f64,
    value: u8,
) -> GrayCanvas {
    let mut c = GrayCanvas::thesis();
    for p in post_positions(center_px, r_px, n, 0.1) {
        draw_disk(&mut c, p, disk_r, value);
    }
    c
}

/// Whether canvas pixel (x, y) lies in the 60°, 598 px fan of the thesis.
pub fn in_fan(x: f64, y: f64, w: f64, h: f64) -> bool {
    let (mx, my) = (h - y, x - w / 2.0);
    mx > 0.0 && my.atan2(mx).abs() <= 30f64.to_radians() && mx.hypot(my) <= h
}

/// A speckled scene: Rayleigh background of mean `bg_mean` in the fan, net
/// ring (radius `r_px − 10`, 3 px thick, mean 110), posts (radius 5 px,
/// mean 210), and a surface line (row 150, mean 70), all multiplicative
/// Rayleigh speckle, clipped to 255.
pub fn speckled_scene(seed: u64, center_px: [f64; 2], r_px: f64, bg_mean: f64) -> GrayCanvas {
    let mut rng = SplitMix::new(seed);
    let mut c = GrayCanvas::thesis();
    let (w, h) = (c.width() as f64, c.height() as f64);
    let posts = post_positions(center_px, r_px, 20, 0.1);
    for y in 0..c.height() {
        for x in 0..c.width() {
            let (xf, yf) = (x as f64, y as f64);
            if !in_fan(xf, yf, w, h) {
                continue;
            }
            let mut mean = bg_mean;
            let d = (xf - center_px[0]).hypot(yf - center_px[1]);
            if (d - (r_px - 10.0)).abs() <= 1.5 {
                mean = 110.0;
            }
            if posts.iter().any(|p| (xf - p[0]).hypot(yf - p[1]) <= 5.0) {
                mean = 210.0;
            }
            if (y as i64 - 150).abs() <= 1 {
                mean = mean.max(70.0);
            }
            let v = mean * rng.rayleigh_unit_mean();
            c.set(x, y, v.round().clamp(0.0, 255.0) as u8);
        }
    }
    c
}
