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
    r: f64,
    p: Vector2<f64>,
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
                .map(|q| self.r - (q[0] - a).hypot(q[1] - b)),
        ))
    }

    fn jacobian(&self) -> Option<Matrix<f64, Dyn, U2, Self::JacobianStorage>> {
        let (a, b) = (self.p[0], self.p[1]);
        let mut j = OMatrix::<f64, Dyn, U2>::zeros(self.points.len());
        for (i, q) in self.points.iter().enumerate() {
            let f = (q[0] - a).hypot(q[1] - b);
            if f > 1e-12 {
                // d(r - f)/da = (x - a)/f, d(r - f)/db = (y - b)/f.
                j[(i, 0)] = (q[0] - a) / f;
                j[(i, 1)] = (q[1] - b) / f;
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
