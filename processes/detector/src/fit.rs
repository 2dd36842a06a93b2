//! Circle fit with a known radius (Eq. 4.9–4.15, 4.20) by Levenberg–Marquardt
//! (`levenberg-marquardt`, a MINPACK port like scipy's `least_squares(method='lm')`),
//! and the inner-point filter of Fig. 4.8.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{storage::Owned, Dyn, Matrix, OMatrix, OVector, Vector2, U2};

/// Result of one fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CircleFit {
    /// Centre (a, b), px.
    pub center: [f64; 2],
    /// MSE of Eq. 4.20, px².
    pub mse: f64,
    /// Residual evaluations of LM (the crate's iteration count).
    pub iterations: u32,
    /// LM reported a successful termination and the centre is finite.
    pub converged: bool,
    /// Points used.
    pub n_points: usize,
}

struct Problem<'a> {
    points: &'a [[f64; 2]],
    /// √wᵢ of each point (empty: all 1).
    sqrt_w: &'a [f64],
    r: f64,
    p: Vector2<f64>,
}

impl Problem<'_> {
    fn sqrt_w(&self, i: usize) -> f64 {
        self.sqrt_w.get(i).copied().unwrap_or(1.0)
    }
}

impl LeastSquaresProblem<f64, Dyn, U2> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U2>;
    type ParameterStorage = Owned<f64, U2>;

    fn set_params(&mut self, p: &Vector2<f64>) {
        self.p.copy_from(p);
    }

    fn params(&self) -> Vector2<f64> {
        self.p
    }

    fn residuals(&self) -> Option<OVector<f64, Dyn>> {
        let (a, b) = (self.p[0], self.p[1]);
        Some(OVector::<f64, Dyn>::from_iterator(
            self.points.len(),
            self.points
                .iter()
                .enumerate()
                .map(|(i, q)| self.sqrt_w(i) * (self.r - (q[0] - a).hypot(q[1] - b))),
        ))
    }

    fn jacobian(&self) -> Option<Matrix<f64, Dyn, U2, Self::JacobianStorage>> {
        let (a, b) = (self.p[0], self.p[1]);
        let mut j = OMatrix::<f64, Dyn, U2>::zeros(self.points.len());
        for (i, q) in self.points.iter().enumerate() {
            let f = (q[0] - a).hypot(q[1] - b);
            if f > 1e-12 {
                // d(r - f)/da = (x - a)/f, d(r - f)/db = (y - b)/f.
                let s = self.sqrt_w(i);
                j[(i, 0)] = s * (q[0] - a) / f;
                j[(i, 1)] = s * (q[1] - b) / f;
            }
        }
        Some(j)
    }
}

/// Eq. 4.20 at `center`.
pub fn mse(points: &[[f64; 2]], r: f64, center: [f64; 2]) -> f64 {
    if points.is_empty() {
        return f64::INFINITY;
    }
    points
        .iter()
        .map(|q| {
            let e = r - (q[0] - center[0]).hypot(q[1] - center[1]);
            e * e
        })
        .sum::<f64>()
        / points.len() as f64
}

/// Fits a circle of radius `r` to `points` from the initial centre `init`.
pub fn fit_circle(points: &[[f64; 2]], r: f64, init: [f64; 2]) -> CircleFit {
    fit_weighted(points, &[], r, init)
}

/// [`fit_circle`] minimising Σ wᵢ eᵢ² (`sqrt_w` = √wᵢ, empty = all 1); the
/// reported MSE is Eq. 4.20's, unweighted, over `points`.
fn fit_weighted(points: &[[f64; 2]], sqrt_w: &[f64], r: f64, init: [f64; 2]) -> CircleFit {
    let failed = CircleFit {
        center: init,
        mse: f64::INFINITY,
        iterations: 0,
        converged: false,
        n_points: points.len(),
    };
    if points.len() < 2 || !r.is_finite() || !init.iter().all(|v| v.is_finite()) {
        return failed;
    }
    let problem = Problem {
        points,
        sqrt_w,
        r,
        p: Vector2::new(init[0], init[1]),
    };
    let (problem, report) = LevenbergMarquardt::new().minimize(problem);
    let c = [problem.p[0], problem.p[1]];
    let finite = c.iter().all(|v| v.is_finite());
    CircleFit {
        center: if finite { c } else { init },
        mse: if finite {
            mse(points, r, c)
        } else {
            f64::INFINITY
        },
        iterations: report.number_of_evaluations.min(u32::MAX as usize) as u32,
        converged: finite && report.termination.was_successful(),
        n_points: points.len(),
    }
}

/// Outcome of [`fit_with_inner_filter`].
#[derive(Debug, Clone, PartialEq)]
pub struct FilteredFit {
    /// The last successful fit.
    pub fit: CircleFit,
    /// Points of that fit.
    pub points: Vec<[f64; 2]>,
    /// Filter rounds run.
    pub rounds: u32,
}

/// Fig. 4.8: fit; while MSE > ε, drop the points inside the circle
/// (f(tᵢ; β) < r) and refit from the last centre, at most `max_rounds` times.
/// A round that would leave fewer than `min_points` points, removes nothing,
/// or whose refit fails ends the filter with the previous fit.
pub fn fit_with_inner_filter(
    points: Vec<[f64; 2]>,
    r: f64,
    init: [f64; 2],
    eps: f64,
    max_rounds: u32,
    min_points: usize,
) -> FilteredFit {
    let mut fit = fit_circle(&points, r, init);
    let mut pts = points;
    let mut rounds = 0;
    while fit.converged && fit.mse > eps && rounds < max_rounds {
        let c = fit.center;
        let keep: Vec<[f64; 2]> = pts
            .iter()
            .copied()
            .filter(|q| (q[0] - c[0]).hypot(q[1] - c[1]) >= r)
            .collect();
        if keep.len() < min_points.max(3) || keep.len() == pts.len() {
            break;
        }
        let next = fit_circle(&keep, r, c);
        if !next.converged {
            break;
        }
        rounds += 1;
        fit = next;
        pts = keep;
    }
    FilteredFit {
        fit,
        points: pts,
        rounds,
    }
}

/// IMPROVEMENT (issue 16 item 3, `detector.fit_estimator = "tukey"`): an
/// M-estimator in front of LM instead of least squares and the inner-point
/// filter. Iteratively reweighted least squares with Tukey's biweight
/// wᵢ = (1 − (eᵢ/c)²)² for |eᵢ| < c, else 0 (eᵢ = r − |qᵢ − β|, Eq. 4.12's
/// residual): each round fits the weighted problem by LM from the last
/// centre. The scale c starts at `c_start` (the gate: every point counts)
/// and halves each round down to `c_end` (graduated, so a start a gate
/// width off still finds the circle); it stops once c is `c_end` and the
/// centre moved less than 0.01 px, or after `max_rounds`. A fish or the net
/// band beyond c of the circle has no weight at all, wherever it lies
/// (the inner filter drops only the points inside the circle). The result
/// is the last successful fit over the points with weight > 0 (its MSE is
/// Eq. 4.20 over them); `rounds` counts the reweighted fits.
pub fn fit_tukey(
    points: &[[f64; 2]],
    r: f64,
    init: [f64; 2],
    c_start: f64,
    c_end: f64,
    max_rounds: u32,
    min_points: usize,
) -> FilteredFit {
    let mut fit = fit_circle(points, r, init);
    let mut kept = points.to_vec();
    if !(c_start.is_finite() && c_end.is_finite() && c_end > 0.0) {
        return FilteredFit {
            fit,
            points: kept,
            rounds: 0,
        };
    }
    // The first weights are from the initial centre, not from the least
    // squares fit that the outliers have already pulled.
    let mut center = init;
    let mut c = c_start.max(c_end);
    let mut rounds = 0;
    let mut pts: Vec<[f64; 2]> = Vec::with_capacity(points.len());
    let mut sw: Vec<f64> = Vec::with_capacity(points.len());
    while rounds < max_rounds {
        pts.clear();
        sw.clear();
        for q in points {
            let u = (r - (q[0] - center[0]).hypot(q[1] - center[1])) / c;
            if u.abs() < 1.0 {
                pts.push(*q);
                sw.push(1.0 - u * u); // √w = 1 − u².
            }
        }
        if pts.len() < min_points.max(3) {
            break;
        }
        let next = fit_weighted(&pts, &sw, r, center);
        if !next.converged {
            break;
        }
        rounds += 1;
        let moved = (next.center[0] - center[0]).hypot(next.center[1] - center[1]);
        center = next.center;
        fit = next;
        kept.clone_from(&pts);
        if c <= c_end && moved < 0.01 {
            break;
        }
        c = (0.5 * c).max(c_end);
    }
    FilteredFit {
        fit,
        points: kept,
        rounds,
    }
}
