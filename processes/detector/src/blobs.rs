//! 8-connected blobs of a binary image, as horizontal runs.

use crate::GrayCanvas;

/// A horizontal run of white pixels `x0..x1` (exclusive) on row `y`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Run {
    /// Row.
    pub y: u32,
    /// First column.
    pub x0: u32,
    /// One past the last column.
    pub x1: u32,
}

/// One 8-connected component.
#[derive(Debug, Clone, PartialEq)]
pub struct Blob {
    /// Pixels.
    pub area: u32,
    /// Mean (x, y) of the pixels, px.
    pub centroid: [f64; 2],
    /// The blob's pixel nearest to the reference point given to
    /// [`label_blobs`] (the sonar, (w/2, h)), px.
    pub nearest_px: [f64; 2],
    /// Distance of `nearest_px` to the reference point, px.
    pub nearest_dist_px: f64,
    /// The pixels, as runs in raster order.
    pub runs: Vec<Run>,
    /// How far the peak of the blob's return lies along the sonar's line
    /// of sight from the mean range of its pixels, px (negative: nearer;
    /// [`crate::profile::blob_peak_shift_px`]); None until the detector
    /// measures it (`detector.post_leading_edge`) and for a blob that is
    /// not a post's.
    pub lead_px: Option<f64>,
    /// The range of the peak of the front of the blob's return, px from
    /// the sonar ([`crate::profile::blob_front_peak_px`]): the distance of
    /// Eq. 4.24 from the leading edge; None until the detector measures it
    /// (`detector.post_leading_edge`) or where it cannot.
    pub front_peak_px: Option<f64>,
    /// [`Self::elongation`] of the blob's brighter half
    /// ([`Self::measure_core`]); None until measured.
    pub core_elongation: Option<f64>,
}

impl Blob {
    /// Iterates over the pixels (x, y) in raster order.
    pub fn pixels(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.runs
            .iter()
            .flat_map(|r| (r.x0..r.x1).map(move |x| [f64::from(x), f64::from(r.y)]))
    }

    /// Whether any of the blob's pixels q lies within `rho` of `p`
    /// (`(q - p).hypot() <= rho`, the same answer as testing every pixel):
    /// a run whose nearest pixel is clearly farther (its squared distance
    /// over rho², with a margin far above the rounding of either) is
    /// passed over without a `hypot` per pixel (issue 35).
    pub fn any_pixel_within(&self, p: [f64; 2], rho: f64) -> bool {
        let far2 = rho * rho * (1.0 + 1e-9);
        self.runs.iter().any(|r| {
            let dy = f64::from(r.y) - p[1];
            let dx = p[0].clamp(f64::from(r.x0), f64::from(r.x1 - 1)) - p[0];
            if dx * dx + dy * dy > far2 {
                return false;
            }
            (r.x0..r.x1).any(|x| (f64::from(x) - p[0]).hypot(dy) <= rho)
        })
    }

    /// Distance from the centroid to `p`, px.
    pub fn centroid_dist(&self, p: [f64; 2]) -> f64 {
        (self.centroid[0] - p[0]).hypot(self.centroid[1] - p[1])
    }

    /// Elongation: the ratio of the pixels' spread along their major and
    /// minor axes (square root of the covariance's eigenvalues; a pixel's
    /// own 1/12 px² counts, so a line one pixel thick is finite). 1 for a
    /// disk; a fish's streak across the beams is 3–6, a post's return
    /// 1.2–2.4 in the simulator's frames. The brighter half's where it was
    /// measured ([`Self::measure_core`]), else all the pixels'.
    pub fn elongation(&self) -> f64 {
        self.core_elongation
            .unwrap_or_else(|| elongation_about(self.pixels(), self.centroid))
    }

    /// Measures [`Self::core_elongation`] on `canvas` (the frame's raw grey
    /// canvas, before the bilateral filter): the elongation of the pixels whose 3 × 3
    /// mean grey is at least the blob's median. A bright post's return is
    /// spread across the beams by the beam's side lobes, dimmer than its
    /// main lobe (the arcs about bright returns): its brighter half is the
    /// main lobe's, compact; a fish's streak is as bright along its length,
    /// and its brighter half as long. Ranks, not levels: the same under any
    /// monotone display law.
    pub fn measure_core(&mut self, canvas: &GrayCanvas) {
        let Some(y0) = self.runs.iter().map(|r| r.y).min() else {
            self.core_elongation = None;
            return;
        };
        let y1 = self.runs.iter().map(|r| r.y).max().unwrap_or(y0);
        let x0 = self.runs.iter().map(|r| r.x0).min().unwrap_or(0);
        let x1 = self.runs.iter().map(|r| r.x1).max().unwrap_or(x0);
        // The blob's own pixels on its bounding box, one cell of margin
        // all round (the 3 x 3 mean is over the blob's pixels only: the
        // water around would darken its edge and thin the brighter half).
        // A cell holds its grey and, from bit 12 up, whether it is the
        // blob's: a 3 x 3 sum of cells is the sum of the blob's greys there
        // (at most 9 x 255 < 4096) and how many they are, in integers, so
        // the mean is the same f64 as summing them one by one.
        let (bw, bh) = ((x1 - x0) as usize + 2, (y1 - y0) as usize + 3);
        let mut cells = vec![0u16; bw * bh];
        for r in &self.runs {
            let row = (r.y - y0) as usize + 1;
            for x in r.x0..r.x1 {
                let g = u16::from(canvas.get(x as usize, r.y as usize));
                cells[row * bw + (x - x0) as usize + 1] = g | INSIDE;
            }
        }
        let mut means = Vec::with_capacity(self.area as usize);
        for r in &self.runs {
            let row = (r.y - y0) as usize + 1;
            for x in r.x0..r.x1 {
                let at = row * bw + (x - x0) as usize + 1;
                let mut t = 0u32;
                for k in [at - bw, at, at + bw] {
                    t += u32::from(cells[k - 1]) + u32::from(cells[k]) + u32::from(cells[k + 1]);
                }
                let (sum, n) = (t & (u32::from(INSIDE) - 1), t >> INSIDE.trailing_zeros());
                means.push(f64::from(sum) / f64::from(n.max(1)));
            }
        }
        if means.len() < 4 {
            self.core_elongation = None;
            return;
        }
        // The median by selection: the same element a full sort puts there.
        let mut ranked = means.clone();
        let mid = (ranked.len() - 1) / 2;
        let median = *ranked.select_nth_unstable_by(mid, f64::total_cmp).1;
        let core = self
            .pixels()
            .zip(&means)
            .filter(|(_, g)| **g >= median)
            .map(|(p, _)| p);
        let core: Vec<[f64; 2]> = core.collect();
        let n = core.len() as f64;
        let mean = [
            core.iter().map(|p| p[0]).sum::<f64>() / n,
            core.iter().map(|p| p[1]).sum::<f64>() / n,
        ];
        self.core_elongation = Some(elongation_about(core.into_iter(), mean));
    }
}

/// The first non-zero byte of `row` at or after `x` (`row.len()` if none),
/// eight bytes at a time over the empty stretches.
fn next_set(row: &[u8], mut x: usize) -> usize {
    while let Some(word) = row.get(x..x + 8) {
        let Ok(bytes) = <[u8; 8]>::try_from(word) else {
            break;
        };
        let w = u64::from_le_bytes(bytes);
        if w != 0 {
            return x + (w.trailing_zeros() / 8) as usize;
        }
        x += 8;
    }
    while x < row.len() && row[x] == 0 {
        x += 1;
    }
    x
}

/// Bit 12 of a [`Blob::measure_core`] cell: the pixel is the blob's.
const INSIDE: u16 = 1 << 12;

/// The elongation of a set of pixels about their mean `m`
/// ([`Blob::elongation`]); 1 for none.
fn elongation_about(pixels: impl Iterator<Item = [f64; 2]>, m: [f64; 2]) -> f64 {
    let [mx, my] = m;
    let (mut sxx, mut syy, mut sxy, mut n) = (0.0, 0.0, 0.0, 0.0);
    for [x, y] in pixels {
        let (dx, dy) = (x - mx, y - my);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
        n += 1.0;
    }
    if n < 1.0 {
        return 1.0;
    }
    let (a, b, c) = (sxx / n + 1.0 / 12.0, syy / n + 1.0 / 12.0, sxy / n);
    let mean = 0.5 * (a + b);
    let d = (0.25 * (a - b) * (a - b) + c * c).sqrt();
    ((mean + d) / (mean - d).max(1e-9)).sqrt()
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

/// Labels the 8-connected components of the non-zero pixels of `binary`;
/// components smaller than `min_area` pixels are dropped. `reference` is the
/// point to which each blob's nearest pixel is found (the sonar). Blobs come
/// in raster order of their first pixel.
pub fn label_blobs(binary: &GrayCanvas, min_area: u32, reference: [f64; 2]) -> Vec<Blob> {
    let (w, h) = (binary.width(), binary.height());
    let data = binary.data();
    let mut runs: Vec<Run> = Vec::new();
    let mut parent: Vec<u32> = Vec::new();
    let mut prev_row: std::ops::Range<usize> = 0..0;
    for y in 0..h {
        let row = &data[y * w..(y + 1) * w];
        let start = runs.len();
        // The previous row's runs, in order of x: those ending before a
        // run cannot touch it or any run after it on this row.
        let mut p0 = prev_row.start;
        let mut x = next_set(row, 0);
        while x < w {
            let x0 = x;
            while x < w && row[x] != 0 {
                x += 1;
            }
            runs.push(Run {
                y: y as u32,
                x0: x0 as u32,
                x1: x as u32,
            });
            let id = (runs.len() - 1) as u32;
            parent.push(id);
            // 8-connectivity: a previous-row run (a0..a1) touches x0..x iff
            // a0 <= x && x0 <= a1. The roots are each component's least run
            // whatever order the unions come in.
            while p0 < prev_row.end && (runs[p0].x1 as usize) < x0 {
                p0 += 1;
            }
            let mut p = p0;
            while p < prev_row.end && runs[p].x0 as usize <= x {
                let a = find(&mut parent, p as u32);
                let b = find(&mut parent, id);
                if a != b {
                    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                    parent[hi as usize] = lo;
                }
                p += 1;
            }
            x = next_set(row, x);
        }
        prev_row = start..runs.len();
    }
    // Gather runs per root.
    let mut index_of_root: Vec<u32> = vec![u32::MAX; runs.len()];
    let mut blobs: Vec<(Blob, f64, f64)> = Vec::new();
    for (i, &r) in runs.iter().enumerate() {
        let root = find(&mut parent, i as u32) as usize;
        let bi = if index_of_root[root] == u32::MAX {
            index_of_root[root] = blobs.len() as u32;
            blobs.push((
                Blob {
                    area: 0,
                    centroid: [0.0; 2],
                    nearest_px: [0.0; 2],
                    nearest_dist_px: f64::INFINITY,
                    runs: Vec::new(),
                    lead_px: None,
                    front_peak_px: None,
                    core_elongation: None,
                },
                0.0,
                0.0,
            ));
            blobs.len() - 1
        } else {
            index_of_root[root] as usize
        };
        let (b, sx, sy) = &mut blobs[bi];
        let n = f64::from(r.x1 - r.x0);
        b.area += r.x1 - r.x0;
        // Sum of x over x0..x1-1.
        *sx += n * (f64::from(r.x0) + f64::from(r.x1 - 1)) / 2.0;
        *sy += n * f64::from(r.y);
        let nx = reference[0]
            .clamp(f64::from(r.x0), f64::from(r.x1 - 1))
            .round();
        let d = (nx - reference[0]).hypot(f64::from(r.y) - reference[1]);
        if d < b.nearest_dist_px {
            b.nearest_dist_px = d;
            b.nearest_px = [nx, f64::from(r.y)];
        }
        b.runs.push(r);
    }
    blobs
        .into_iter()
        .filter(|(b, _, _)| b.area >= min_area.max(1))
        .map(|(mut b, sx, sy)| {
            let a = f64::from(b.area);
            b.centroid = [sx / a, sy / a];
            b
        })
        .collect()
}
