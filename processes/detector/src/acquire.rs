//! Acquisition without a prior (issue 16 item 4; the thesis's Section 7.1
//! names an inaccurate initial guess as what compromises its fit): a Hough
//! search for the centre of a circle of the known radius r_px (Eq. 4.10) over
//! the blobs of the whole image, in the whole plane the circle can be seen
//! from (the centre may lie far beyond the canvas).
//!
//! Each blob votes once per accumulator cell (a circle through many blobs
//! beats one long blob or many pixels of one fish), with a weight that grows
//! with its area up to [`FULL_WEIGHT_AREA_PX`] (speckle barely votes). A pixel
//! votes on the whole circle around it: the posts of the cage's far side,
//! seen through the net, lie on the circle as well as the near ones (with the
//! centre nearer the sonar than they are). The candidates
//! are the accumulator's highest peaks, at least [`SEPARATION_CELLS`] apart;
//! the detector refines each with its gated fit and keeps the one the image
//! supports best (`Detector::acquire`, stage 2 of the search acquisition).

use crate::blobs::Blob;
use crate::{Detection, Detector, Dump, GrayCanvas};
use shared_types::{invalid_reason, CANVAS_HEIGHT_PX, CANVAS_WIDTH_PX};

/// Pixels of one blob that vote, at most (evenly strided).
pub const SAMPLES_PER_BLOB: usize = 48;
/// A blob of at least this many pixels votes (and counts as a return) with
/// weight 1, a smaller one with area / this: speckle barely counts.
pub const FULL_WEIGHT_AREA_PX: f64 = 16.0;
/// Least distance between two candidates, in cells (1 m at 0.15 m).
pub const SEPARATION_CELLS: f64 = 7.0;

/// Parameters of [`circle_candidates`]; the canvas is the thesis's with the
/// sonar at (w/2, h).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoughParams {
    /// Circle radius, px.
    pub r_px: f64,
    /// Accumulator cell, px.
    pub cell_px: f64,
    /// Candidates returned, at most.
    pub max_candidates: usize,
}

/// One peak of the accumulator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Centre, px (canvas coordinates, may be off the canvas).
    pub center_px: [f64; 2],
    /// Summed blob weights on the circle (3 × 3 cells).
    pub votes: f64,
}

/// The highest peaks of the known-radius Hough accumulator over `blobs`,
/// best first. Empty without blobs or with bad parameters.
pub fn circle_candidates(blobs: &[Blob], p: &HoughParams) -> Vec<Candidate> {
    let r = p.r_px;
    if blobs.is_empty()
        || !(r.is_finite() && r > 0.0 && p.cell_px.is_finite() && p.cell_px > 0.0)
        || p.max_candidates == 0
    {
        return Vec::new();
    }
    // Centres from (−r, −r) to (w + r, h + r).
    let origin = [-r, -r];
    let (w, h) = (CANVAS_WIDTH_PX as f64, CANVAS_HEIGHT_PX as f64);
    let nx = ((w + 2.0 * r) / p.cell_px).ceil() as usize + 1;
    let ny = ((h + 2.0 * r) / p.cell_px).ceil() as usize + 1;
    let mut acc = vec![0f32; nx * ny];
    let mut stamp = vec![u32::MAX; nx * ny];
    // Angular step: at most 0.7 cell along the vote circle.
    let dth = 0.7 * p.cell_px / r;
    let steps = (std::f64::consts::TAU / dth).ceil() as usize;
    // The vote circle's offsets, in cells.
    let ring: Vec<(f64, f64)> = (0..steps)
        .map(|k| {
            let (s, c) = (k as f64 * dth).sin_cos();
            (r * c / p.cell_px, r * s / p.cell_px)
        })
        .collect();
    for (bi, b) in blobs.iter().enumerate() {
        let weight = (f64::from(b.area) / FULL_WEIGHT_AREA_PX).min(1.0) as f32;
        let stride = (b.area as usize).div_ceil(SAMPLES_PER_BLOB).max(1);
        for q in b.pixels().step_by(stride) {
            let (qx, qy) = (
                (q[0] - origin[0]) / p.cell_px,
                (q[1] - origin[1]) / p.cell_px,
            );
            for &(ox, oy) in &ring {
                let (cx, cy) = (qx + ox, qy + oy);
                if cx < 0.0 || cy < 0.0 {
                    continue;
                }
                let (ix, iy) = (cx as usize, cy as usize);
                if ix >= nx || iy >= ny {
                    continue;
                }
                let i = iy * nx + ix;
                if stamp[i] != bi as u32 {
                    stamp[i] = bi as u32;
                    acc[i] += weight;
                }
            }
        }
    }
    // 3 × 3 sums: a circle's votes split over neighbouring cells.
    let mut sum = vec![0f32; nx * ny];
    for iy in 1..ny.saturating_sub(1) {
        for ix in 1..nx.saturating_sub(1) {
            let mut s = 0.0;
            for jy in iy - 1..=iy + 1 {
                s += acc[jy * nx + ix - 1] + acc[jy * nx + ix] + acc[jy * nx + ix + 1];
            }
            sum[iy * nx + ix] = s;
        }
    }
    let sep_cells = SEPARATION_CELLS as isize;
    let mut out = Vec::with_capacity(p.max_candidates);
    while out.len() < p.max_candidates {
        let Some((best, &v)) = sum.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)) else {
            break;
        };
        if v <= 0.0 {
            break;
        }
        let (bx, by) = ((best % nx) as isize, (best / nx) as isize);
        // The centre: weighted mean of the 3 × 3 raw votes.
        let (mut wx, mut wy, mut ws) = (0.0, 0.0, 0.0);
        for jy in (by - 1).max(0)..=(by + 1).min(ny as isize - 1) {
            for jx in (bx - 1).max(0)..=(bx + 1).min(nx as isize - 1) {
                let a = f64::from(acc[jy as usize * nx + jx as usize]);
                wx += a * jx as f64;
                wy += a * jy as f64;
                ws += a;
            }
        }
        let (fx, fy) = if ws > 0.0 {
            (wx / ws, wy / ws)
        } else {
            (bx as f64, by as f64)
        };
        out.push(Candidate {
            center_px: [
                origin[0] + (fx + 0.5) * p.cell_px,
                origin[1] + (fy + 0.5) * p.cell_px,
            ],
            votes: f64::from(v),
        });
        for jy in (by - sep_cells).max(0)..=(by + sep_cells).min(ny as isize - 1) {
            for jx in (bx - sep_cells).max(0)..=(bx + sep_cells).min(nx as isize - 1) {
                if (jx - bx).pow(2) + (jy - by).pow(2) <= sep_cells * sep_cells {
                    sum[jy as usize * nx + jx as usize] = 0.0;
                }
            }
        }
    }
    out
}

impl Detector {
    /// Acquisition (issue 16 item 4, `detector.acquisition = "search"`): the
    /// prior (if any) and the Hough search's peaks (acquire.rs) are each
    /// refined by the gated fit and checked against the evidence; the
    /// hypothesis whose circle explains the most separate returns (blobs
    /// within `evidence_band_m` of it; ties by supported arc) wins. The prior
    /// keeps its result unless another valid hypothesis, more than
    /// `SAME_CIRCLE_M` from it, explains `PRIOR_MARGIN_BLOBS` more returns;
    /// with `keep_at` (a track being checked) a prior whose circle explains
    /// at least that many returns is kept whatever else the image holds (a
    /// neighbouring cage with more posts in view does not take the track).
    pub(crate) fn acquire(
        &self,
        canvas: &GrayCanvas,
        blobs: &[Blob],
        sonar: [f64; 2],
        prior: Option<[f64; 2]>,
        keep_at: Option<f64>,
        dump: Option<&mut Dump>,
    ) -> Detection {
        const SAME_CIRCLE_M: f64 = 0.5;
        const PRIOR_MARGIN_BLOBS: f64 = 1.0;
        const ACQUIRE_REFITS: usize = 4;
        // Measured (`accuracy --table --n 100`, heavy clutter): with no
        // margin a slid search peak raised no-cage false valid to 4/5/2 %
        // in the 2.5 m rows; with 1, 2/0/0 % as without sliding them.
        const SEARCH_SLIDE_MARGIN_RETURNS: f64 = 1.0;
        let params = HoughParams {
            r_px: self.r_px,
            cell_px: self.cfg.acquire_cell_m / self.m_per_px,
            // A track being checked needs fewer: its circle is the first
            // hypothesis, and the check runs on tracked pings.
            max_candidates: if keep_at.is_some() {
                self.cfg.check_candidates
            } else {
                self.cfg.acquire_candidates
            } as usize,
        };
        let hyps: Vec<[f64; 2]> = prior
            .into_iter()
            .chain(
                circle_candidates(blobs, &params)
                    .into_iter()
                    .map(|c| c.center_px),
            )
            .collect();
        // Each hypothesis on its own (side by side on `detector.threads`),
        // taken in order: the same result for any thread count.
        let threads = self.cfg.threads as usize;
        let evaluate = |i: usize, &h0: &[f64; 2]| -> ([f64; 2], Detection, f64) {
            // The gate around a coarse hypothesis cuts off part of the
            // returns; refit from the refined centre until it settles.
            let mut h = h0;
            let mut det = self.fit_stage(blobs, sonar, Some(h), None);
            for _ in 0..ACQUIRE_REFITS {
                if !det.valid {
                    break;
                }
                let moved = (det.center_px[0] - h[0]).hypot(det.center_px[1] - h[1]);
                if moved * self.m_per_px < 0.02 {
                    break;
                }
                // A refit that fails (its gate lost the returns) keeps the
                // last valid fit and the hypothesis it came from.
                let next = self.fit_stage(blobs, sonar, Some(det.center_px), None);
                if !next.valid {
                    break;
                }
                h = det.center_px;
                det = next;
            }
            let mut score = f64::NEG_INFINITY;
            if det.valid {
                self.check_evidence(canvas, &mut det);
            }
            if det.valid {
                // A search peak is free enough already (a circle through
                // fish finds posts): its slide must explain one post more
                // than the prior's.
                let slide_min = if prior.is_some() && i == 0 {
                    self.cfg.acquire_min_returns
                } else {
                    self.cfg.acquire_min_returns + SEARCH_SLIDE_MARGIN_RETURNS
                };
                let local = self.local_ok && prior.is_some() && i == 0;
                self.count_posts(canvas, blobs, sonar, slide_min, local, &mut det);
                score = det.returns + det.support_deg / 360.0;
            }
            // The prior's circle where the threshold left too little of it,
            // or its fit left the posts (posts.rs fit_to_local_returns;
            // counted there): taken where it explains more.
            if let (Some(p), 0) = (prior, i) {
                let weak = !det.valid
                    || score < self.cfg.track_min_returns
                    || self.too_few_of_visible(&det);
                if weak {
                    if let Some(d) = self.fit_to_local_returns(canvas, blobs, sonar, p, &det) {
                        let s = d.returns + d.support_deg / 360.0;
                        if !det.valid || s > score {
                            return (h, d, s);
                        }
                    }
                }
            }
            (h, det, score)
        };
        // A track being checked is kept whatever the other hypotheses find
        // once its own circle explains `keep_at` returns (the one rule of
        // the choice below and of this shortcut).
        let solid = |r: &([f64; 2], Detection, f64)| keep_at.is_some_and(|k| r.2 >= k);
        // So a valid, solid prior's rivals are not fitted (issue 35: most
        // of a check ping's time): the choice below, made over the prior
        // alone, is the one it makes over all of them.
        let results: Vec<([f64; 2], Detection, f64)> = match (prior, keep_at) {
            (Some(_), Some(_)) if !hyps.is_empty() => {
                let mut results = vec![evaluate(0, &hyps[0])];
                if !(results[0].1.valid && solid(&results[0])) {
                    results.extend(crate::par::map_in_order(threads, &hyps[1..], |i, h| {
                        evaluate(i + 1, h)
                    }));
                }
                results
            }
            _ => crate::par::map_in_order(threads, &hyps, evaluate),
        };
        let best = results
            .iter()
            .enumerate()
            .filter(|(_, r)| r.1.valid)
            .max_by(|a, b| a.1 .2.total_cmp(&b.1 .2))
            .map(|(i, _)| i);
        // Without a valid hypothesis: the one that got furthest names why.
        let furthest = |d: &Detection| match d.reason {
            invalid_reason::LOW_CONTRAST | invalid_reason::NO_SUPPORT => 3,
            invalid_reason::IMPLAUSIBLE => 2,
            invalid_reason::FIT_FAILED => 1,
            _ => 0,
        };
        let chosen = match (prior.is_some(), best) {
            (_, None) => results
                .iter()
                .enumerate()
                .max_by_key(|(i, r)| (furthest(&r.1), std::cmp::Reverse(*i)))
                .map_or(0, |(i, _)| i),
            (true, Some(b)) if results[0].1.valid => {
                let (p, q) = (&results[0], &results[b]);
                let apart_m = (p.1.center_px[0] - q.1.center_px[0])
                    .hypot(p.1.center_px[1] - q.1.center_px[1])
                    * self.m_per_px;
                if solid(p) || apart_m <= SAME_CIRCLE_M || q.2 <= p.2 + PRIOR_MARGIN_BLOBS {
                    0
                } else {
                    b
                }
            }
            (_, Some(b)) => b,
        };
        let Some(&(h, det, score)) = results.get(chosen) else {
            let mut det = Detection::invalid(invalid_reason::NO_BLOBS);
            det.n_blobs = blobs.len() as u32;
            return det;
        };
        let mut det = match dump {
            // Again with the dump (the same inputs give the same result); a
            // circle refitted to the posts the threshold missed is not the
            // blob fit of its hypothesis and is kept as it is.
            Some(d) if !det.local_refit => {
                let mut again = self.fit_stage(blobs, sonar, Some(h), Some(d));
                if again.valid {
                    self.check_evidence(canvas, &mut again);
                    // The chosen hypothesis's post count and its slide.
                    self.place_center(&mut again, blobs, sonar, det.center_px);
                    (again.returns, again.sites_visible) = (det.returns, det.sites_visible);
                }
                again
            }
            _ => det,
        };
        det.hypotheses = hyps.len() as u32;
        det.from_search = !(prior.is_some() && chosen == 0);
        det.acquire_score = score.max(0.0);
        // The prior (the map, or the track being checked) is evidence of
        // its own: its circle needs only the tracking minimum.
        let min_returns = if prior.is_some() && chosen == 0 {
            self.cfg.track_min_returns
        } else {
            self.cfg.acquire_min_returns
        };
        if det.valid && (score < min_returns || self.too_few_of_visible(&det)) {
            det.valid = false;
            det.reason = invalid_reason::NO_SUPPORT;
        }
        det
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blobs::label_blobs;
    use crate::GrayCanvas;

    fn params(r_px: f64) -> HoughParams {
        HoughParams {
            r_px,
            cell_px: 6.0,
            max_candidates: 3,
        }
    }

    fn disc(img: &mut GrayCanvas, c: [f64; 2], rad: f64) {
        for y in 0..img.height() {
            for x in 0..img.width() {
                if (x as f64 - c[0]).hypot(y as f64 - c[1]) <= rad {
                    img.set(x, y, 255);
                }
            }
        }
    }

    /// Posts on a circle whose centre is beyond the canvas, among fish off
    /// it: the best candidate is the centre, within a cell.
    #[test]
    fn posts_on_a_circle_beyond_the_canvas_give_its_centre() {
        let r = 255.0;
        let c = [300.0, -60.0];
        let mut img = GrayCanvas::thesis();
        for k in 0..5 {
            let th = (60.0 + 18.0 * k as f64).to_radians();
            disc(&mut img, [c[0] + r * th.cos(), c[1] + r * th.sin()], 6.0);
        }
        // Fish: off the circle, nearer the sonar.
        for f in [[120.0, 420.0], [380.0, 450.0], [250.0, 330.0]] {
            disc(&mut img, f, 7.0);
        }
        let blobs = label_blobs(&img, 4, [256.0, 598.0]);
        let cands = circle_candidates(&blobs, &params(r));
        assert!(!cands.is_empty());
        let best = cands[0].center_px;
        assert!(
            (best[0] - c[0]).hypot(best[1] - c[1]) < 8.0,
            "{cands:?} vs {c:?}"
        );
        assert!(cands[0].votes >= 4.5, "{cands:?}");
    }

    #[test]
    fn nothing_to_vote_gives_no_candidates() {
        assert!(circle_candidates(&[], &params(255.0)).is_empty());
        let img = GrayCanvas::thesis();
        let blobs = label_blobs(&img, 4, [256.0, 598.0]);
        assert!(circle_candidates(&blobs, &params(f64::NAN)).is_empty());
    }
}
