//! Stage 4, what follows from the circle: the cage's centre in {M}, the
//! distance to the net (Eq. 4.24, the nearest blob the model explains, or
//! the model's own), γ and its correction (Eq. 6.12–6.13) and the bearing α
//! (Eq. 5.26); the calibration of f(γ) ([`fit_distance_correction`]).

use crate::blobs::Blob;
use crate::canvas::px_to_m;
use crate::{DetectError, Detection, Detector};

/// Least-squares quadratic f(γ) = c0 + c1 γ + c2 γ² through `(γ, error)`
/// samples (Fig. 6.3b), for the correction of Eq. 6.13.
pub fn fit_distance_correction(samples: &[(f64, f64)]) -> Result<[f64; 3], DetectError> {
    let rows: Vec<(Vec<f64>, f64)> = samples
        .iter()
        .map(|&(g, e)| (vec![1.0, g, g * g], e))
        .collect();
    let x = least_squares(
        &rows,
        3,
        "gamma samples do not determine a quadratic (fewer than 3 distinct values)",
    )?;
    Ok([x[0], x[1], x[2]])
}

/// f(γ) and the range term together (`distance_correction` and
/// `distance_correction_per_m`): error = c0 + c1 γ + c2 γ² + k (d − 2.5)
/// through `(γ, measured distance d m, error)` samples taken at several
/// distances (Table 4.3's rows). f fitted at 2.5 m alone confounds the
/// range with γ: the nearest post is off the axis at 2.5 m and on it at
/// 10 m.
pub fn fit_distance_correction_with_range(
    samples: &[(f64, f64, f64)],
) -> Result<([f64; 3], f64), DetectError> {
    let rows: Vec<(Vec<f64>, f64)> = samples
        .iter()
        .map(|&(g, d, e)| (vec![1.0, g, g * g, d - 2.5], e))
        .collect();
    let x = least_squares(
        &rows,
        4,
        "samples do not determine f(gamma) and the range term (too few distinct gammas or distances)",
    )?;
    Ok(([x[0], x[1], x[2]], x[3]))
}

/// Least squares of `(design row, value)` rows of `cols` unknowns, the rows
/// with a non-finite entry left out; `degenerate` names what is missing
/// when the rows do not determine the solution.
fn least_squares(
    rows: &[(Vec<f64>, f64)],
    cols: usize,
    degenerate: &str,
) -> Result<Vec<f64>, DetectError> {
    let good: Vec<&(Vec<f64>, f64)> = rows
        .iter()
        .filter(|(a, b)| a.len() == cols && b.is_finite() && a.iter().all(|x| x.is_finite()))
        .collect();
    if good.len() < cols.max(1) {
        return Err(DetectError::Degenerate(format!(
            "{} finite samples, need at least {cols}",
            good.len()
        )));
    }
    let a = nalgebra::DMatrix::from_fn(good.len(), cols, |i, j| good[i].0[j]);
    let b = nalgebra::DVector::from_iterator(good.len(), good.iter().map(|s| s.1));
    let svd = a.svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    if smax.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) || smin <= smax * 1e-10 {
        return Err(DetectError::Degenerate(degenerate.into()));
    }
    let x = svd
        .solve(&b, smax * 1e-12)
        .map_err(|e| DetectError::Degenerate(e.to_string()))?;
    Ok(x.iter().copied().collect())
}

impl Detector {
    /// Eq. 4.24 with (x_sonar, y_sonar) (the print repeats y_sonar): the
    /// sonar's distance to the blob (its nearest pixel, or its centroid
    /// with `distance_to_centroid`), px.
    pub(crate) fn blob_range_px(&self, blob: &Blob, sonar: [f64; 2]) -> f64 {
        if self.cfg.distance_to_centroid {
            blob.centroid_dist(sonar)
        } else {
            blob.nearest_dist_px
        }
    }

    /// Eq. 4.24 (to `blob`), 6.12 and 6.13 into `det`.
    pub(crate) fn set_distance(&self, det: &mut Detection, blob: &Blob, sonar: [f64; 2]) {
        let cfg = &self.cfg;
        let w_c = blob.centroid;
        det.nearest_blob_px = w_c;
        // IMPROVEMENT (`post_leading_edge`, issue 36 item 2): the range of
        // the peak of the blob's front, not its nearest pixel above ξ
        // (which a brighter display moves towards the sonar, a tail or a
        // long pulse away from it); the nearest pixel where the front has
        // no profile. f(γ) is calibrated for this range.
        let range_px = match blob.front_peak_px {
            Some(r) if !cfg.distance_to_centroid => r,
            _ => self.blob_range_px(blob, sonar),
        };
        det.distance_m = range_px * self.m_per_px;
        // Eq. 6.12.
        det.gamma_rad = (sonar[0] - w_c[0]).atan2(sonar[1] - w_c[1]);
        let [c0, c1, c2] = cfg.distance_correction;
        let g = det.gamma_rad;
        // Eq. 6.13, plus a range-proportional term (improvement: the
        // measurement bias grows with range; both fitted together over
        // Table 4.3's rows, `fit_distance_correction_with_range`); 0 = the
        // thesis's f(γ) alone.
        let k = cfg.distance_correction_per_m;
        det.distance_corrected_m =
            det.distance_m - (c0 + c1 * g + c2 * g * g + k * (det.distance_m - 2.5));
    }

    /// `p` moved by `l_px` along the sonar's line of sight through it
    /// (positive: away from the sonar).
    pub(crate) fn along_sight(&self, p: [f64; 2], sonar: [f64; 2], l_px: f64) -> [f64; 2] {
        let (dx, dy) = (p[0] - sonar[0], p[1] - sonar[1]);
        let n = dx.hypot(dy);
        if n < 1e-9 {
            return p;
        }
        [p[0] + l_px * dx / n, p[1] + l_px * dy / n]
    }

    /// Puts the circle's centre at `center` (px) and derives what follows
    /// from it: the cage's centre in metres, the distance and α (Eq. 5.26).
    /// IMPROVEMENT: the sonar's echo of a post comes from its face towards
    /// the sonar, one post radius (`scene.post_diameter_m` / 2) in front of
    /// its axis, near and far posts alike (they all lie within the fan's
    /// ±30° of the line of sight), so the circle fitted to the returns is
    /// the axes' circle moved that far towards the sonar; the cage's centre
    /// is the fitted one moved back. Measured (Table 4.3's poses, typical
    /// clutter): the fitted centre lies 0.11–0.16 m short along the line
    /// of sight, 0.00 m across; the moved one 0.02–0.10 m from the truth.
    /// Along the line of sight α does not change.
    pub(crate) fn place_center(
        &self,
        det: &mut Detection,
        blobs: &[Blob],
        sonar: [f64; 2],
        center: [f64; 2],
    ) {
        det.center_px = center;
        det.center_m = px_to_m(self.along_sight(center, sonar, self.face_px), self.m_per_px);
        // IMPROVEMENT (`model_band_m`, issue 16 item 2): the distance is to
        // the nearest blob the fitted circle explains (its nearest pixel
        // within the band of the circle), not to the nearest blob of any
        // kind; `thesis_distance_m` keeps Eq. 4.24 as printed.
        if self.cfg.model_band_m > 0.0 {
            let band = self.cfg.model_band_m / self.m_per_px;
            let on_model = |b: &&Blob| {
                ((b.nearest_px[0] - center[0]).hypot(b.nearest_px[1] - center[1]) - self.r_px).abs()
                    <= band
            };
            if let Some(m) = blobs
                .iter()
                .filter(on_model)
                .min_by(|a, b| a.centroid_dist(sonar).total_cmp(&b.centroid_dist(sonar)))
            {
                self.set_distance(det, m, sonar);
            }
            // The model's own distance: from the vehicle centre to the
            // posts' circle about the cage's centre. A blob whose corrected
            // distance disagrees with it by more than `evidence_band_m` is
            // not the posts (the net hanging inside them, a fish on the
            // band): the model's distance is taken instead.
            let [bx, by] = self.mount.sonar_to_body(det.center_m);
            let model_m = bx.hypot(by) - self.r_px * self.m_per_px;
            if !(det.distance_corrected_m - model_m)
                .abs()
                .le(&self.cfg.evidence_band_m)
            {
                det.distance_corrected_m = model_m;
            }
        }
        // Eq. 5.26.
        det.alpha_rad = (-(sonar[0] - center[0])).atan2(sonar[1] - center[1]);
    }
}
