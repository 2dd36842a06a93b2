//! A CFAR along range (issue 16 item 3: "CFAR along range as sonar
//! detectors do"; ARCHITECTURE.md §12).
//!
//! A real sonar's water is rarely as grey at 2 m as at 14 m: the receiver's
//! time-varied gain over- or under-compensates spreading and absorption,
//! near-range reverberation and the vehicle's own noise lift the near
//! ranges, a noise floor that the TVG amplifies lifts the far ones. One ξ
//! for the whole fan then admits the speckle of the brightest water and
//! loses the returns in the darkest.
//!
//! The water's *level* is read along range and its *tail* over the whole
//! fan. The fan is cut into `rings` annuli of equal width about the sonar;
//! each ring's level is the grey at its water's `CFAR_QUANTILES[0]` point
//! (10 %), which the returns barely move even where the net band of a
//! close pass fills half of a ring (a fit of each ring's own tail does not
//! survive that: its 75 % point is the net). The level is interpolated
//! linearly between the rings' middles (and beyond the first and last
//! along the end segments); no ring's level stands more than
//! [`LEVEL_BULGE_GREY`] above the line through its neighbours' (returns
//! only lift a level),
//! every pixel's grey is moved by its range's level against the brightest
//! ring's, and the one Weibull fit of [`crate::bilateral::weibull_fit`] is
//! made on the flattened fan, held at least
//! `detector.threshold_floor_above_median_grey` over the flattened water's
//! median ([`crate::bilateral::cfar_fit`]); ξ at each range is that ξ moved
//! back by the level.
//! ASSUMPTION: the range dependence moves every grey of a range by the
//! same amount, as a gain does on a log-compressed (dB) image, which is
//! what a sonar's 8-bit display is; on a linear-amplitude image it is
//! approximate. A ring of under [`MIN_RING_PX`] pixels, with no water or
//! with black water (its level under 1 grey) takes its nearest ring's
//! level; with no ring's level, or no fit, ξ is the whole fan's.

use crate::bilateral::{cfar_fit, water_low_quantile};
use crate::GrayCanvas;

/// Range levels of the per-pixel threshold map over the sonar's range.
pub const RANGE_LEVELS: usize = 128;

/// The most rings (`detector.threshold_range_rings`).
pub const MAX_RINGS: usize = 32;

/// A ring of fewer pixels has no level of its own (its quantile would be
/// too coarse).
pub const MIN_RING_PX: usize = 1000;

/// How far a ring's level may stand above the line through its
/// neighbours' levels, grey.
pub const LEVEL_BULGE_GREY: f64 = 3.0;

/// The per-range thresholds of one canvas geometry.
#[derive(Debug, Clone)]
pub struct RangeCfar {
    rings: usize,
    /// Each canvas pixel's range level (range / range_px · RANGE_LEVELS,
    /// the canvas's corners beyond the range in the last level).
    level: Vec<u8>,
    /// The canvas as runs of one range level along its rows: (first
    /// pixel, end, level).
    runs: Vec<(usize, usize, u8)>,
    /// Canvas pixels of each range level.
    level_px: Vec<usize>,
    /// Fan pixels of each range level, when the fan is known.
    level_fan_px: Option<Vec<usize>>,
    /// Each range level's grey histogram of the last frame.
    hists: Box<[[u32; 256]; RANGE_LEVELS]>,
    /// A second set the odd pixels of each run are counted into, added to
    /// `hists` after (two chains of increments: a run of one grey level
    /// made each count wait for the last; issue 35).
    hists_odd: Box<[[u32; 256]; RANGE_LEVELS]>,
    /// Each ring's water level (grey) of the last frame; NaN: none.
    ring_level: Vec<f64>,
    /// ξ per pixel of the last frame.
    map: Vec<u8>,
}

impl RangeCfar {
    /// Rings for a `width` × `height` canvas whose sonar sits at the
    /// middle of the bottom edge (scan.rs: pixel (x, y) is M_x = (h − y),
    /// M_y = (x − w/2) pixels), with the fan's range `range_px` pixels.
    pub fn new(width: usize, height: usize, range_px: f64, rings: usize) -> Self {
        let rings = rings.clamp(1, MAX_RINGS);
        let half_w = width as f64 / 2.0;
        let scale = if range_px.is_finite() && range_px > 0.0 {
            RANGE_LEVELS as f64 / range_px
        } else {
            0.0
        };
        let mut level = Vec::with_capacity(width * height);
        let mut level_px = vec![0usize; RANGE_LEVELS];
        for y in 0..height {
            let mx = (height - y) as f64;
            for x in 0..width {
                let my = x as f64 - half_w;
                let l = (mx.hypot(my) * scale)
                    .floor()
                    .clamp(0.0, (RANGE_LEVELS - 1) as f64) as u8;
                level_px[usize::from(l)] += 1;
                level.push(l);
            }
        }
        let mut runs: Vec<(usize, usize, u8)> = Vec::new();
        for (i, &l) in level.iter().enumerate() {
            match runs.last_mut() {
                Some(run) if run.2 == l && run.1 == i && i % width.max(1) != 0 => run.1 = i + 1,
                _ => runs.push((i, i + 1, l)),
            }
        }
        RangeCfar {
            rings,
            level,
            runs,
            level_px,
            level_fan_px: None,
            hists: Box::new([[0; 256]; RANGE_LEVELS]),
            hists_odd: Box::new([[0; 256]; RANGE_LEVELS]),
            ring_level: vec![f64::NAN; rings],
            map: Vec::new(),
        }
    }

    fn ring_of(&self, level: usize) -> usize {
        level * self.rings / RANGE_LEVELS
    }

    /// Sets the fan's pixels (canvas indices; `None`: unknown, the nonzero
    /// pixels are the water).
    pub fn set_fan(&mut self, fan: Option<impl Iterator<Item = usize>>) {
        self.level_fan_px = fan.map(|pixels| {
            let mut n = vec![0usize; RANGE_LEVELS];
            for i in pixels {
                if let Some(&l) = self.level.get(i) {
                    n[usize::from(l)] += 1;
                }
            }
            n
        });
    }

    /// Counts `canvas` into the range levels' histograms (one pass) and
    /// returns the whole canvas's histogram (their sum).
    pub fn count(&mut self, canvas: &GrayCanvas) -> [u64; 256] {
        for h in self.hists.iter_mut().chain(self.hists_odd.iter_mut()) {
            h.fill(0);
        }
        let data = canvas.data();
        if data.len() == self.level.len() {
            for &(a, b, l) in &self.runs {
                let at = usize::from(l) % RANGE_LEVELS;
                let (h, h_odd) = (&mut self.hists[at], &mut self.hists_odd[at]);
                // Eight at a time where all are 0 (outside the fan, the
                // blank water): one count of eight.
                let words = data[a..b].chunks_exact(8);
                let rest = words.remainder();
                for word in words {
                    if word.iter().all(|&v| v == 0) {
                        h[0] += 8;
                    } else {
                        for p in word.chunks_exact(2) {
                            h[usize::from(p[0])] += 1;
                            h_odd[usize::from(p[1])] += 1;
                        }
                    }
                }
                for &v in rest {
                    h[usize::from(v)] += 1;
                }
            }
            for (h, h_odd) in self.hists.iter_mut().zip(self.hists_odd.iter()) {
                for (c, &o) in h.iter_mut().zip(h_odd.iter()) {
                    *c += o;
                }
            }
        }
        let mut total = [0u64; 256];
        for h in self.hists.iter() {
            for (t, &c) in total.iter_mut().zip(h.iter()) {
                *t += u64::from(c);
            }
        }
        total
    }

    /// The per-pixel ξ at the false-alarm share `pfa` of the water, read
    /// as the module says (call after [`Self::count`]; `whole` is the whole
    /// fan's ξ, [`crate::bilateral::weibull_threshold`] of the histogram `count` returned,
    /// which stands where nothing can be fitted).
    pub fn thresholds(&mut self, whole: u8, pfa: f64, floor_grey: f64) -> &[u8] {
        let by_level = self
            .levels()
            .and_then(|level| self.flattened(&level, pfa, floor_grey));
        self.map.clear();
        self.map.resize(self.level.len(), whole);
        if let Some(xi) = by_level {
            for &(a, b, l) in &self.runs {
                self.map[a..b].fill(xi[usize::from(l) % RANGE_LEVELS]);
            }
        }
        &self.map
    }

    /// Each ring's water level, interpolated to every range level; `None`
    /// where no ring has one.
    fn levels(&mut self) -> Option<[f64; RANGE_LEVELS]> {
        for r in 0..self.rings {
            let mut h = [0u64; 256];
            let (mut px, mut fan) = (0usize, 0usize);
            for l in (0..RANGE_LEVELS).filter(|&l| self.ring_of(l) == r) {
                for (d, &c) in h.iter_mut().zip(self.hists[l].iter()) {
                    *d += u64::from(c);
                }
                px += self.level_px[l];
                fan += self.level_fan_px.as_ref().map_or(0, |n| n[l]);
            }
            let fan = self.level_fan_px.as_ref().map(|_| fan);
            self.ring_level[r] = match water_low_quantile(&h, fan) {
                Some(q) if q >= 1.0 && fan.unwrap_or(px) >= MIN_RING_PX => q,
                _ => f64::NAN,
            };
        }
        // Rings without a level take their nearest ring's.
        let known: Vec<usize> = (0..self.rings)
            .filter(|&r| self.ring_level[r].is_finite())
            .collect();
        if known.is_empty() {
            return None;
        }
        let filled: Vec<f64> = (0..self.rings)
            .map(|r| {
                let k = known
                    .iter()
                    .min_by_key(|&&k| k.abs_diff(r))
                    .copied()
                    .unwrap_or(r);
                self.ring_level[k]
            })
            .collect();
        // Returns only lift a ring's level (a net band over half of it
        // lifts its 10 % point to its water's 20 %): no ring stands more
        // than LEVEL_BULGE_GREY above the line through its two neighbours
        // (at the ends, through the next two).
        let n = self.rings;
        let ring_level: Vec<f64> = (0..n)
            .map(|r| {
                let line = match r {
                    _ if n < 3 => f64::INFINITY,
                    0 => 2.0 * filled[1] - filled[2],
                    _ if r == n - 1 => 2.0 * filled[n - 2] - filled[n - 3],
                    _ => 0.5 * (filled[r - 1] + filled[r + 1]),
                };
                filled[r].min(line + LEVEL_BULGE_GREY)
            })
            .collect();
        self.ring_level.copy_from_slice(&ring_level);
        let k = self.rings as f64;
        let mut out = [0.0; RANGE_LEVELS];
        for (l, v) in out.iter_mut().enumerate() {
            // The level's middle in ring units, against the rings' middles;
            // beyond the first and last middles the end segment goes on.
            let t = (l as f64 + 0.5) / RANGE_LEVELS as f64 * k - 0.5;
            *v = if n < 2 {
                ring_level[0]
            } else {
                let r0 = (t.floor().max(0.0) as usize).min(n - 2);
                let f = t - r0 as f64;
                ring_level[r0] * (1.0 - f) + ring_level[r0 + 1] * f
            };
        }
        Some(out)
    }

    /// ξ per range level: the Weibull fit on the fan with every range's
    /// grey moved up by its level's distance below the brightest level.
    fn flattened(
        &self,
        level: &[f64; RANGE_LEVELS],
        pfa: f64,
        floor_grey: f64,
    ) -> Option<[u8; RANGE_LEVELS]> {
        let top = level.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut flat = [0u64; 256];
        for (l, h) in self.hists.iter().enumerate() {
            let up = (top - level[l]).round().max(0.0) as usize;
            // The pixels outside the fan (0) are not water.
            let outside = match &self.level_fan_px {
                Some(n) => self.level_px[l].saturating_sub(n[l]) as u64,
                None => u64::from(h[0]),
            };
            for (g, &c) in h.iter().enumerate() {
                let c = if g == 0 {
                    u64::from(c).saturating_sub(outside)
                } else {
                    u64::from(c)
                };
                flat[(g + up).min(255)] += c;
            }
        }
        let n = usize::try_from(flat.iter().sum::<u64>()).unwrap_or(usize::MAX);
        let fit = cfar_fit(&flat, Some(n), pfa, floor_grey)?;
        if !fit.is_finite() {
            return None;
        }
        let mut xi = [0u8; RANGE_LEVELS];
        for (x, &lv) in xi.iter_mut().zip(level.iter()) {
            *x = (fit - (top - lv)).round().clamp(1.0, 254.0) as u8;
        }
        Some(xi)
    }

    /// Each ring's water level of the last frame as used (nearest ring
    /// first; a ring without one has its nearest ring's, a bulge is cut;
    /// NaN in every ring where none had one).
    pub fn ring_levels(&self) -> &[f64] {
        &self.ring_level
    }

    /// The per-pixel ξ of the last frame.
    pub fn map(&self) -> &[u8] {
        &self.map
    }
}

/// Eq. 4.8 with a per-pixel ξ: 255 where `v ≥ xi[i]`, else 0.
pub fn threshold_map(src: &GrayCanvas, xi: &[u8]) -> GrayCanvas {
    let mut out = src.clone();
    for (v, &t) in out.data_mut().iter_mut().zip(xi) {
        *v = if *v >= t { 255 } else { 0 };
    }
    out
}
