//! Stage 3, the circle's evidence (issue 16, evidence.rs): its support and
//! contrast in the image, and the posts it explains on the configured
//! lattice (with the slide along the line of sight, `lattice_search_m`),
//! the share of the visible sites, and the lattice's phase.

use crate::acquire::FULL_WEIGHT_AREA_PX;
use crate::blobs::Blob;
use crate::{evidence, Detection, Detector, GrayCanvas};
use shared_types::invalid_reason;

/// The posts the threshold missed a circle must have, above its background,
/// before it is refitted to them ([`Detector::fit_to_local_returns`]).
/// ASSUMPTION: 2 (with the near post, three points of the lattice).
pub const LOCAL_FIT_MIN_SITES: u32 = 2;

/// One turn of the given circle in [`Detector::fit_to_local_returns`].
struct Turn {
    /// Local returns over the circle's background.
    net: u32,
    /// The turned circle's centre, px.
    center: [f64; 2],
    /// Blob posts on its lattice.
    blob_posts: u32,
    /// Its local returns' peaks, px.
    peaks: Vec<[f64; 2]>,
}

/// How far [`Detector::fit_to_local_returns`] turns the given circle about
/// its near post either way, rad. ASSUMPTION: 0.08 (the centre moves 0.5 m
/// on a 6.4 m circle: a track lost to the side by the fit that turned
/// about the near post, Table 4.3's 2.5 m rows with patchy
/// reverberation).
pub const LOCAL_FIT_TURN_RAD: f64 = 0.08;

impl Detector {
    /// The post lattice of the configured cage: the post circle, the
    /// evidence band, the posts' spacing within the band's angle, compact
    /// blobs only.
    pub(crate) fn lattice(&self) -> evidence::Lattice {
        let band_px = self.cfg.evidence_band_m / self.m_per_px;
        evidence::Lattice {
            r_px: self.r_px,
            band_px,
            spacing_rad: self.post_step_rad,
            tol_rad: band_px / self.r_px,
            max_elongation: self.cfg.post_max_elongation,
            beam: (self.cfg.beam_width_deg > 0.0).then(|| {
                let (w, h) = crate::canvas::canvas_dims();
                evidence::Beam {
                    sonar_px: [w / 2.0, h],
                    width_rad: self.cfg.beam_width_deg.to_radians(),
                }
            }),
        }
    }

    /// The phase of the post lattice on the circle centred at `center`
    /// (px) in {M}: the angle about the centre, from x (forward) towards y
    /// (starboard), of one post, in [0, 2π / `post_count`); NaN without
    /// posts or with fewer than two on the lattice. The fitted circle is
    /// the posts' faces, the axes' circle moved along the line of sight:
    /// the posts' angles about either centre are the same.
    pub(crate) fn post_phase_m(&self, blobs: &[Blob], center: [f64; 2]) -> f64 {
        if self.post_step_rad <= 0.0 {
            return f64::NAN;
        }
        evidence::lattice_phase(blobs, center, &self.lattice())
            // Canvas angle a (x right = starboard, y down = aft) → {M}: a + π/2.
            .map_or(f64::NAN, |(a, _)| {
                (a + std::f64::consts::FRAC_PI_2).rem_euclid(self.post_step_rad)
            })
    }

    /// The circle explains fewer than `min_visible_share` of the posts its
    /// lattice puts in the fan.
    pub(crate) fn too_few_of_visible(&self, det: &Detection) -> bool {
        self.cfg.min_visible_share > 0.0
            && det.sites_visible > 0
            && det.returns < self.cfg.min_visible_share * f64::from(det.sites_visible)
    }

    /// Separate returns the circle centred at `center` explains: posts on
    /// the configured spacing (evidence::lattice_returns); without posts,
    /// blobs on the circle (evidence::blobs_on_circle).
    /// With the grey canvas, also the lattice's sites in the fan (see
    /// [`evidence::visible_sites`]; 0 without posts or canvas).
    pub fn lattice_on(
        &self,
        canvas: Option<&GrayCanvas>,
        blobs: &[Blob],
        center: [f64; 2],
    ) -> (f64, u32) {
        let band_px = self.cfg.evidence_band_m / self.m_per_px;
        if self.post_step_rad > 0.0 {
            let (n, phase) = evidence::lattice_returns(blobs, center, &self.lattice());
            let visible = canvas.map_or(0, |g| {
                evidence::visible_sites(g, center, self.r_px, self.post_step_rad, phase)
            });
            (f64::from(n), visible)
        } else {
            (
                evidence::blobs_on_circle(blobs, center, self.r_px, band_px, FULL_WEIGHT_AREA_PX),
                0,
            )
        }
    }

    /// Validity from the image's evidence (evidence.rs): a sparse
    /// thresholded fan, and a fitted circle supported by returns in its band
    /// that stand out from the water outside it.
    pub(crate) fn check_evidence(&self, canvas: &GrayCanvas, det: &mut Detection) {
        let cfg = &self.cfg;
        let fail = |det: &mut Detection, reason| {
            det.valid = false;
            det.reason = reason;
        };
        let band = cfg.evidence_band_m / self.m_per_px;
        let s = evidence::circle_support(
            canvas,
            &self.binary,
            det.center_px,
            self.r_px,
            band,
            0.1 / self.m_per_px,
            0.3 / self.m_per_px,
        );
        det.support_deg = s.span_deg();
        det.contrast_grey = s.contrast();
        if cfg.min_support_deg > 0.0 && det.support_deg < cfg.min_support_deg {
            return fail(det, invalid_reason::NO_SUPPORT);
        }
        if cfg.min_contrast_grey > 0.0 && det.contrast_grey < cfg.min_contrast_grey {
            fail(det, invalid_reason::LOW_CONTRAST);
        }
    }

    /// Counts the posts the valid circle `det` explains (`returns`,
    /// `sites_visible`: [`Self::lattice_on`]). IMPROVEMENT
    /// (`lattice_search_m`): the circle first slides along the sonar's line
    /// of sight, up to that far in steps of `evidence_band_m` / 3, to the
    /// centre whose lattice explains the most posts (the middle of the run
    /// of such slides nearest to none) if that centre explains more than
    /// the fitted one and at least `slide_min` posts (infinite: no slide);
    /// a circle fitted to a net that hangs inside the posts, or is pushed
    /// in by the current, sits beyond the near posts and misses the far
    /// ones. With `local` (a circle that is evidence of its own: the track,
    /// or the map's prior), the sites the threshold missed count too where
    /// the water around them shows a post (`local_return_z`); a search
    /// peak's circle is counted from the blobs alone, so a faint fish at a
    /// site of a circle through fish never founds a track.
    pub(crate) fn count_posts(
        &self,
        canvas: &GrayCanvas,
        blobs: &[Blob],
        sonar: [f64; 2],
        slide_min: f64,
        local: bool,
        det: &mut Detection,
    ) {
        let (returns, visible) = self.lattice_on(Some(canvas), blobs, det.center_px);
        (det.returns, det.sites_visible) = (returns, visible);
        if let Some((q, counted)) =
            self.best_slide(canvas, blobs, sonar, slide_min, det.center_px, returns)
        {
            self.place_center(det, blobs, sonar, q);
            (det.returns, det.sites_visible) = counted;
        }
        // The lattice's sites the threshold missed, by the water around
        // each (evidence::local_returns): counted after the slide, which
        // compares blobs with blobs.
        if local && self.post_step_rad > 0.0 && self.cfg.local_return_z > 0.0 {
            let l = self.lattice();
            let (n, phase) = evidence::lattice_returns(blobs, det.center_px, &l);
            if n > 0 {
                det.returns += f64::from(evidence::local_returns(
                    canvas,
                    blobs,
                    det.center_px,
                    &l,
                    phase,
                    self.cfg.local_return_z,
                ));
            }
        }
    }

    /// IMPROVEMENT (issue 36 item 1): the circle of `given` (the track's,
    /// or the map's prior; the posts' faces) refitted to the posts the
    /// threshold missed, where the thresholded image alone gave too little
    /// to fit or to support, or a fit off the posts (`det`): with only the
    /// near post above ξ the fit turns about that post and misses the far
    /// ones, and its support spans a post's width. The given circle turned
    /// about its nearest blob post by up to [`LOCAL_FIT_TURN_RAD`] either
    /// way; at each turn the lattice's phase from the blob posts on it and
    /// the sites that stand out of their water
    /// ([`evidence::local_return_peaks`], two bands about each site); the
    /// turn with the most over the circle's background between the sites
    /// (at least [`LOCAL_FIT_MIN_SITES`]), then the fit of the known radius
    /// (Eq. 4.9–4.20) to the blob posts' gated pixels and each local peak
    /// as many times as the mean blob post has pixels; the result must
    /// stay within the fit's gate of that turn, keep the evidence's
    /// contrast (`min_contrast_grey`; the support gate is the one this
    /// answers) and explain `acquire_min_returns` posts, blobs and local
    /// returns together, and the visible share. None otherwise.
    pub(crate) fn fit_to_local_returns(
        &self,
        canvas: &GrayCanvas,
        blobs: &[Blob],
        sonar: [f64; 2],
        given: [f64; 2],
        det: &Detection,
    ) -> Option<Detection> {
        let cfg = &self.cfg;
        if self.post_step_rad <= 0.0 || cfg.local_return_z <= 0.0 || !self.local_ok {
            return None;
        }
        let l = self.lattice();
        // The peaks up to two bands from each site: the given circle may be
        // off by the fit's gate, and its lattice turned about the near post
        // by as much again at the far side (the water's annulus and the
        // return's disc widen with it).
        let wide = evidence::Lattice {
            band_px: 2.0 * l.band_px,
            tol_rad: 2.0 * l.tol_rad,
            ..l
        };
        let z = cfg.local_return_z;
        // The given circle turned about its nearest blob post, in steps
        // that move its far side by less than the peaks' reach (a track
        // lost to the side keeps its near post; the fit that lost it turned
        // about that post): the turn whose far sites show the most posts
        // over the background, the least turn among equals. No compact blob
        // on the given circle: no post to turn about, and no phase.
        let band = evidence::Band::new(self.r_px, l.band_px);
        let compact = |b: &&Blob| l.max_elongation <= 0.0 || b.elongation() <= l.max_elongation;
        let pivot = blobs
            .iter()
            .filter(compact)
            .filter(|b| {
                b.pixels()
                    .any(|q| band.holds(q[0] - given[0], q[1] - given[1]))
            })
            .min_by(|a, b| a.centroid_dist(sonar).total_cmp(&b.centroid_dist(sonar)))?
            .centroid;
        let step = wide.band_px / (2.0 * self.r_px);
        let turns = (LOCAL_FIT_TURN_RAD / step).ceil().clamp(0.0, 64.0) as i32;
        let mut best: Option<Turn> = None;
        for k in (0..=2 * turns).map(|k| if k % 2 == 0 { k / 2 } else { -(k + 1) / 2 }) {
            let (sn, cs) = (f64::from(k) * step).sin_cos();
            let (gx, gy) = (given[0] - pivot[0], given[1] - pivot[1]);
            let cand = [pivot[0] + cs * gx - sn * gy, pivot[1] + sn * gx + cs * gy];
            let (m, phase) = evidence::lattice_returns(blobs, cand, &l);
            if m == 0 {
                continue;
            }
            let (peaks, background) =
                evidence::local_return_peaks(canvas, blobs, cand, &wide, phase, z, wide.band_px);
            let net = (peaks.len() as u32).saturating_sub(background);
            if best.as_ref().is_none_or(|b| net > b.net) {
                best = Some(Turn {
                    net,
                    center: cand,
                    blob_posts: m,
                    peaks,
                });
            }
        }
        let Turn {
            net,
            center: start,
            blob_posts: n,
            peaks,
        } = best?;
        if net < LOCAL_FIT_MIN_SITES {
            return None;
        }
        let given = start;
        // The blob posts' pixels in the lattice's band (compact blobs, as
        // the lattice counts them).
        let mut points: Vec<[f64; 2]> = blobs
            .iter()
            .filter(compact)
            .flat_map(|b| b.pixels())
            .filter(|q| band.holds(q[0] - given[0], q[1] - given[1]))
            .collect();
        let weight = (points.len() / n as usize).max(1);
        for p in &peaks {
            points.extend(std::iter::repeat_n(*p, weight));
        }
        let fit = crate::fit::fit_circle(&points, self.r_px, given);
        let moved_m = (fit.center[0] - given[0]).hypot(fit.center[1] - given[1]) * self.m_per_px;
        let gate_m = cfg.fit_gate_m.max(cfg.evidence_band_m);
        if !fit.converged || moved_m.is_nan() || moved_m > gate_m {
            return None;
        }
        let mut out = *det;
        self.place_center(&mut out, blobs, sonar, fit.center);
        let (returns, visible) = self.lattice_on(Some(canvas), blobs, fit.center);
        let (m, phase) = evidence::lattice_returns(blobs, fit.center, &l);
        if m == 0 {
            return None;
        }
        // The lattice's phase from the blob posts and the peaks together
        // (one blob post alone places the far sites by its centroid).
        let phase =
            evidence::lattice_phase_with(blobs, &peaks, fit.center, &wide).map_or(phase, |p| p.0);
        out.returns = returns
            + f64::from(evidence::local_returns(
                canvas,
                blobs,
                fit.center,
                &l,
                phase,
                cfg.local_return_z,
            ));
        out.sites_visible = visible;
        out.n_points = points.len() as u32;
        out.mse_px2 = fit.mse;
        out.lm_iterations = fit.iterations;
        (out.pole_detected, out.n_poles, out.filter_rounds) = (false, 0, 0);
        out.local_refit = true;
        // The evidence at the new centre: its support and contrast. The
        // support gate is the one the refit answers (the near post spans a
        // post's width of arc); the contrast gate stands.
        self.check_evidence(canvas, &mut out);
        let contrast = out.contrast_grey;
        if cfg.min_contrast_grey > 0.0 && (contrast.is_nan() || contrast < cfg.min_contrast_grey) {
            return None;
        }
        out.valid = true;
        out.reason = invalid_reason::NONE;
        if out.returns < cfg.acquire_min_returns || self.too_few_of_visible(&out) {
            return None;
        }
        Some(out)
    }

    /// The slide of [`Self::count_posts`], from the blobs alone: the centre
    /// on the line of sight through `c` (whose lattice explains `returns`
    /// posts) and its lattice's count, if a slide explains more than
    /// `returns` and at least `slide_min` posts.
    fn best_slide(
        &self,
        canvas: &GrayCanvas,
        blobs: &[Blob],
        sonar: [f64; 2],
        slide_min: f64,
        c: [f64; 2],
        returns: f64,
    ) -> Option<([f64; 2], (f64, u32))> {
        let step_m = self.cfg.evidence_band_m / 3.0;
        if !slide_min.is_finite()
            || self.post_step_rad <= 0.0
            || self.cfg.lattice_search_m <= 0.0
            || step_m <= 0.0
        {
            return None;
        }
        let k_max = (self.cfg.lattice_search_m / step_m).floor() as i32;
        let at = |k: f64| self.along_sight(c, sonar, k * step_m / self.m_per_px);
        // Only blobs with a pixel within the band plus the slide of the
        // circle can be on a slid circle's band (the same counts, fewer
        // pixels to visit on each of the 2 k_max + 1 circles).
        let reach_px = (self.cfg.evidence_band_m + self.cfg.lattice_search_m) / self.m_per_px;
        let reach = evidence::Band::new(self.r_px, reach_px);
        let near: Vec<Blob> = blobs
            .iter()
            .filter(|b| b.pixels().any(|q| reach.holds(q[0] - c[0], q[1] - c[1])))
            .cloned()
            .collect();
        // The unslid circle's count is `returns`; a best slide beats it, so
        // its run never contains k = 0.
        let counts: Vec<(i32, f64)> = (-k_max..=k_max)
            .filter(|k| *k != 0)
            .map(|k| (k, self.lattice_on(None, &near, at(f64::from(k))).0))
            .collect();
        let best = counts.iter().map(|c| c.1).fold(returns, f64::max);
        // A slide is a small search: it must meet the search's standard.
        if best <= returns || best < slide_min {
            return None;
        }
        // The middle of the run of best slides nearest to none: the posts'
        // band is as wide as the run, its centre the circle through them.
        let k0 = counts
            .iter()
            .filter(|c| c.1 == best)
            .min_by_key(|c| c.0.abs())
            .map(|c| c.0)?;
        let in_run = |k: i32| counts.iter().any(|c| c.0 == k && c.1 == best);
        let (mut lo, mut hi) = (k0, k0);
        while in_run(lo - 1) {
            lo -= 1;
        }
        while in_run(hi + 1) {
            hi += 1;
        }
        let mut q = at(0.5 * f64::from(lo + hi));
        let mut counted = self.lattice_on(Some(canvas), &near, q);
        if counted.0 < best {
            q = at(f64::from(k0));
            counted = self.lattice_on(Some(canvas), &near, q);
        }
        Some((q, counted))
    }
}
