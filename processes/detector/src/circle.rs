//! Stage 2, the post circle tracked from an initial condition: the thesis's
//! fit (Sections 4.4.1–4.4.3): nearest blob, initial condition, pole
//! detection (Fig. 4.9), the fit of a circle of known radius with the
//! inner-point filter or the M-estimator (fit.rs, Eq. 4.9–4.20, Fig. 4.8),
//! the centre adjustment (Eq. 4.21–4.23) and plausibility.

use netinspect_config::FitEstimator;
use shared_types::invalid_reason;

use crate::blobs::Blob;
use crate::fit::{fit_tukey, fit_with_inner_filter, FilteredFit};
use crate::{evidence, Detection, Detector, Dump, GrayCanvas};

/// The pole of Section 4.4.3: the blob taken for it and the blobs excluded
/// from the fit as poles.
struct Poles {
    /// Index of the pole blob (the nearest blob without one).
    index: usize,
    /// The pole was detected (a blob behind it within `d_max_px`).
    detected: bool,
    /// Per blob: excluded as a pole.
    is_pole: Vec<bool>,
}

/// The blob nearest to the sonar by centroid (Section 4.4.3 criterion 1,
/// Eq. 4.24), with its index.
fn nearest_blob(blobs: &[Blob], sonar: [f64; 2]) -> Option<(usize, &Blob)> {
    blobs.iter().enumerate().min_by(|a, b| {
        a.1.centroid_dist(sonar)
            .total_cmp(&b.1.centroid_dist(sonar))
    })
}

impl Detector {
    /// The tracked circle from `given`: the fit, its evidence and, with
    /// `count` (the search acquisition is configured), its posts on the
    /// lattice, which must meet the tracking minimum.
    pub(crate) fn track(
        &self,
        canvas: &GrayCanvas,
        blobs: &[Blob],
        sonar: [f64; 2],
        given: Option<[f64; 2]>,
        count: bool,
        dump: Option<&mut Dump>,
    ) -> Detection {
        let mut det = self.fit_stage(blobs, sonar, given, dump);
        if det.valid {
            self.check_evidence(canvas, &mut det);
        }
        if count && det.valid {
            let min = self.cfg.acquire_min_returns;
            self.count_posts(
                canvas,
                blobs,
                sonar,
                min,
                self.local_ok && given.is_some(),
                &mut det,
            );
            if det.returns < self.cfg.track_min_returns || self.too_few_of_visible(&det) {
                det.valid = false;
                det.reason = invalid_reason::NO_SUPPORT;
            }
        }
        // The fit or its evidence failed (the thresholded image gave too
        // little of the circle, or a fit off the posts): the given circle
        // refitted to the posts the threshold missed (with the posts'
        // count, as the search acquisition counts them; never in the
        // thesis's own acquisition).
        if let (true, false, Some(g)) = (count, det.valid, given) {
            if let Some(d) = self.fit_to_local_returns(canvas, blobs, sonar, g, &det) {
                return d;
            }
        }
        det
    }

    /// The thesis's fit (Sections 4.4.1–4.4.3) from the initial condition
    /// `given` (a prior or the previous estimate; None = behind the nearest
    /// blob), gated around it.
    pub(crate) fn fit_stage(
        &self,
        blobs: &[Blob],
        sonar: [f64; 2],
        given: Option<[f64; 2]>,
        mut dump: Option<&mut Dump>,
    ) -> Detection {
        let cfg = &self.cfg;
        let mut det = Detection::invalid(invalid_reason::NO_BLOBS);
        det.n_blobs = blobs.len() as u32;
        if let Some(d) = dump.as_deref_mut() {
            d.blobs = blobs.iter().map(|b| (b.centroid, b.area)).collect();
        }
        let Some(nearest) = nearest_blob(blobs, sonar) else {
            return det;
        };
        self.set_distance(&mut det, nearest.1, sonar);
        det.thesis_distance_m = self.blob_range_px(nearest.1, sonar) * self.m_per_px;

        let init = self.initial_condition(nearest.1.centroid, sonar, given);
        if let Some(d) = dump.as_deref_mut() {
            d.prior_px = init;
        }

        let poles = self.find_poles(blobs, sonar, given, nearest);
        let w_c = blobs[poles.index].centroid;
        det.pole_detected = poles.detected;
        det.n_poles = poles.is_pole.iter().filter(|p| **p).count() as u32;
        if let Some(d) = dump.as_deref_mut() {
            d.poles = std::iter::once(w_c)
                .filter(|_| poles.detected)
                .chain(
                    blobs
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| poles.is_pole[*i] && *i != poles.index)
                        .map(|(_, b)| b.centroid),
                )
                .collect();
        }

        let gate_px =
            (cfg.fit_gate_m > 0.0 && given.is_some()).then_some(cfg.fit_gate_m / self.m_per_px);
        let points = self.fit_points(blobs, &poles.is_pole, sonar, init, gate_px);
        det.n_points = points.len() as u32;
        if points.len() < cfg.min_points.max(3) as usize {
            det.reason = invalid_reason::TOO_FEW_POINTS;
            return det;
        }
        let FilteredFit {
            fit,
            points,
            rounds,
        } = self.fit_points_robustly(points, init, gate_px);
        det.n_points = points.len() as u32;
        det.lm_iterations = fit.iterations;
        det.filter_rounds = rounds;
        det.mse_px2 = fit.mse;
        if let Some(d) = dump.as_deref_mut() {
            d.points = points;
        }
        if !fit.converged {
            det.reason = invalid_reason::FIT_FAILED;
            return det;
        }
        let mut center = fit.center;
        if poles.detected && self.pole_on_model(w_c, center) {
            if let Some(d) = dump {
                d.center_before_adjust_px = Some(center);
            }
            center = self.adjusted_to_pole(center, w_c);
        }

        self.place_center(&mut det, blobs, sonar, center);
        if self.implausible(&det, center, given) {
            det.reason = invalid_reason::IMPLAUSIBLE;
            return det;
        }
        det.valid = true;
        det.reason = invalid_reason::NONE;
        det
    }

    /// Initial condition (Section 4.4.1): explicit, else previous (both in
    /// `given`), else straight behind the nearest blob's centroid `w_c` at
    /// r_px.
    fn initial_condition(
        &self,
        w_c: [f64; 2],
        sonar: [f64; 2],
        given: Option<[f64; 2]>,
    ) -> [f64; 2] {
        given.unwrap_or_else(|| {
            let (dx, dy) = (w_c[0] - sonar[0], w_c[1] - sonar[1]);
            let n = dx.hypot(dy).max(1e-9);
            [w_c[0] + dx / n * self.r_px, w_c[1] + dy / n * self.r_px]
        })
    }

    /// Pole detection (Section 4.4.3, Fig. 4.9) from the nearest blob
    /// `(ni, nearest)`.
    /// IMPROVEMENT (`pole_gate_m`): with an initial condition the pole
    /// is the nearest blob on the prior circle, not a fish in front of it.
    fn find_poles(
        &self,
        blobs: &[Blob],
        sonar: [f64; 2],
        given: Option<[f64; 2]>,
        (ni, nearest): (usize, &Blob),
    ) -> Poles {
        let cfg = &self.cfg;
        let pole = match given.filter(|_| cfg.pole_gate_m > 0.0) {
            None => Some((ni, nearest)),
            Some(p) => {
                let gate = cfg.pole_gate_m / self.m_per_px;
                blobs
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| (b.centroid_dist(p) - self.r_px).abs() <= gate)
                    .min_by(|a, b| {
                        a.1.centroid_dist(sonar)
                            .total_cmp(&b.1.centroid_dist(sonar))
                    })
            }
        };
        let mut is_pole = vec![false; blobs.len()];
        let mut detected = false;
        let (ni, nearest) = pole.unwrap_or((ni, nearest));
        let w_c = nearest.centroid;
        let pole_range_m = self.blob_range_px(nearest, sonar) * self.m_per_px;
        if pole.is_some() && pole_range_m < cfg.d_critical_m && nearest.area > cfg.a_min_px {
            let d_w = nearest.centroid_dist(sonar);
            let behind = blobs.iter().enumerate().any(|(i, b)| {
                i != ni && b.centroid_dist(w_c) < cfg.d_max_px && b.centroid_dist(sonar) > d_w
            });
            if behind {
                detected = true;
                is_pole[ni] = true;
                for (i, b) in blobs.iter().enumerate() {
                    if i != ni
                        && (b.centroid_dist(w_c) - self.d_pole_px).abs() <= cfg.d_pole_tolerance_px
                    {
                        is_pole[i] = true;
                    }
                }
            }
        }
        Poles {
            index: ni,
            detected,
            is_pole,
        }
    }

    /// Points: every white pixel of the non-pole blobs (Fig. 4.6).
    /// IMPROVEMENT (`fit_gate_m`, not in the thesis): with a known initial
    /// condition only the pixels within the gate (`gate_px`) around the
    /// prior circle at `init` are used. Above max_fit_points they are
    /// subsampled with a stride.
    fn fit_points(
        &self,
        blobs: &[Blob],
        is_pole: &[bool],
        sonar: [f64; 2],
        init: [f64; 2],
        gate_px: Option<f64>,
    ) -> Vec<[f64; 2]> {
        let gate = gate_px.map(|g| evidence::Band::new(self.r_px, g));
        let in_gate = |q: &[f64; 2]| gate.is_none_or(|g| g.holds(q[0] - init[0], q[1] - init[1]));
        // IMPROVEMENT (`post_leading_edge`, issue 36 item 2): the pixels
        // of the posts' blobs in the gate moved along the line of sight by
        // the median of their leads, so the cloud is centred on the peaks
        // of the posts' returns, not on the middles of their thresholded
        // blobs (a tail's). One pulse per ping: moved each by its own
        // (speckle's), the fitted circle turned from ping to ping.
        let fitted = |(b, p): &(&Blob, &bool)| !**p && b.pixels().any(|q| in_gate(&q));
        let mut leads: Vec<f64> = blobs
            .iter()
            .zip(is_pole)
            .filter(fitted)
            .filter_map(|(b, _)| b.lead_px)
            .filter(|l| l.is_finite())
            .collect();
        leads.sort_by(f64::total_cmp);
        let lead = match leads.len() {
            0 => 0.0,
            n if n % 2 == 1 => leads[n / 2],
            n => 0.5 * (leads[n / 2 - 1] + leads[n / 2]),
        };
        let candidates: Vec<[f64; 2]> = blobs
            .iter()
            .zip(is_pole)
            .filter(|(_, p)| !**p)
            .flat_map(|(b, _)| {
                let moved = lead != 0.0 && b.lead_px.is_some();
                b.pixels().map(move |q| {
                    if moved {
                        self.along_sight(q, sonar, lead)
                    } else {
                        q
                    }
                })
            })
            .filter(|q| in_gate(q))
            .collect();
        let stride = candidates
            .len()
            .div_ceil(self.cfg.max_fit_points.max(1) as usize)
            .max(1);
        candidates.into_iter().step_by(stride).collect()
    }

    /// Fit + inner-point filter (Eq. 4.11–4.20, Fig. 4.8), or the
    /// M-estimator (`fit_estimator`, fit.rs `fit_tukey`), which starts
    /// at the gate's scale (without a gate: at that of
    /// `model_band_m`, the widest band a return of the model lies in).
    fn fit_points_robustly(
        &self,
        points: Vec<[f64; 2]>,
        init: [f64; 2],
        gate_px: Option<f64>,
    ) -> FilteredFit {
        let cfg = &self.cfg;
        // IMPROVEMENT (`inner_filter_min_keep`): the filter keeps at least this
        // share of the points.
        let min_keep = (cfg.min_points as usize)
            .max((cfg.inner_filter_min_keep * points.len() as f64).ceil() as usize);
        match cfg.fit_estimator {
            FitEstimator::InnerFilter => fit_with_inner_filter(
                points,
                self.r_px,
                init,
                cfg.mse_threshold_px2,
                cfg.max_filter_rounds,
                min_keep,
            ),
            FitEstimator::Tukey => fit_tukey(
                &points,
                self.r_px,
                init,
                gate_px.unwrap_or(cfg.model_band_m / self.m_per_px),
                cfg.tukey_c_m / self.m_per_px,
                cfg.max_filter_rounds,
                cfg.min_points as usize,
            ),
        }
    }

    /// IMPROVEMENT (`pole_adjust_max_m`): only a pole (centroid `w_c`) the
    /// fitted circle about `c` nearly passes through moves it; a nearest
    /// blob far off the circle (a fish in front of the net taken for a
    /// pole) does not.
    fn pole_on_model(&self, w_c: [f64; 2], c: [f64; 2]) -> bool {
        self.cfg.pole_adjust_max_m <= 0.0
            || ((w_c[0] - c[0]).hypot(w_c[1] - c[1]) - self.r_px).abs() * self.m_per_px
                <= self.cfg.pole_adjust_max_m
    }

    /// Centre adjustment (Eq. 4.21–4.23). The print's
    /// h = arctan((a' − x_W)/(b' − y_W)) with a = a' + l cos h,
    /// b = b' + l sin h swaps the axes and loses the quadrant; the intended
    /// geometry (Fig. 4.11) is a translation by l along the line from the
    /// fitted centre β' towards the pole centroid W, which puts W on the
    /// circle: β = β' + l (W − β')/|W − β'|.
    fn adjusted_to_pole(&self, center: [f64; 2], w_c: [f64; 2]) -> [f64; 2] {
        let (dx, dy) = (w_c[0] - center[0], w_c[1] - center[1]);
        let dist = dx.hypot(dy);
        if dist > 1e-9 {
            let l = dist - self.r_px;
            [center[0] + l * dx / dist, center[1] + l * dy / dist]
        } else {
            center
        }
    }

    /// Plausibility: finite, in front of the sonar, no jump from the prior.
    fn implausible(&self, det: &Detection, center: [f64; 2], given: Option<[f64; 2]>) -> bool {
        let jump_m = given
            .map(|p| (center[0] - p[0]).hypot(center[1] - p[1]) * self.m_per_px)
            .unwrap_or(0.0);
        !center.iter().all(|v| v.is_finite())
            || det.center_m[0] <= 0.0
            || jump_m > self.cfg.max_center_jump_m
    }
}
