//! Angle wrapping, one function per interval. Each states its interval and
//! what it is for; they differ at the boundary (which end a half turn maps
//! to) and are kept apart so that every caller gets exactly the arithmetic
//! it had.
//!
//! All are built on `rem_euclid`, whose result can round up to the modulus
//! itself for an argument just below a multiple of it; the intervals below
//! say where that is folded back and where it is not.

use core::f64::consts::{PI, TAU};

/// Wraps radians to [0, 2π): 2π itself (also from rounding) gives 0.
///
/// For headings: NavState's yaw (plant, as FAROL publishes it), guidance's
/// ψ_d and ψ_ref.
#[inline]
pub fn wrap_2pi(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w >= TAU {
        0.0
    } else {
        w
    }
}

/// Wraps radians to [−π, π): a half turn gives −π (rounding can give +π for
/// an argument just below −π modulo 2π).
///
/// For signed differences of headings in guidance: ψ − ψ_d (Eq. 6.8), the
/// short way of the smoothing (Eq. 6.7), the heading travelled per step; and
/// for the yaw-reference error of the metrics, an RMSE, where the sign of a
/// half turn does not matter.
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// Wraps radians to (−π, π]: a half turn gives +π.
///
/// For the angles the report plots in ±180° (ψ and ψ_d of the yaw step
/// response, the yaw-reference error of Eq. 6.10), where a half turn is
/// drawn at +180°.
#[inline]
pub fn wrap_pi_upper(a: f64) -> f64 {
    let mut x = (a + PI).rem_euclid(TAU) - PI;
    if x <= -PI {
        x += TAU;
    }
    x
}

/// Wraps degrees to [−180, 180]: a half turn keeps its sign (+180 for a
/// positive `e`, −180 for a negative one).
///
/// For the yaw error ψ̃ of control's PID (Eq. 6.8, in degrees as FAROL does).
#[inline]
pub fn wrap_deg_180(e: f64) -> f64 {
    let w = (e + 180.0).rem_euclid(360.0) - 180.0;
    if w == -180.0 && e > 0.0 {
        180.0
    } else {
        w
    }
}

/// Wraps degrees to [0, 360]: `rem_euclid` as is, so an argument just below
/// a multiple of 360 can give 360 itself.
///
/// For the headings the report plots on a 0–360° axis.
#[inline]
pub fn wrap_deg_360(d: f64) -> f64 {
    d.rem_euclid(360.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_and_their_boundaries() {
        assert_eq!(wrap_2pi(TAU), 0.0);
        assert_eq!(wrap_2pi(-0.5), TAU - 0.5);
        assert_eq!(wrap_2pi(-1e-300), 0.0); // rem_euclid rounds to 2π
        assert_eq!(wrap_pi(PI), -PI);
        assert_eq!(wrap_pi(-PI), -PI);
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap_pi_upper(PI), PI);
        assert_eq!(wrap_pi_upper(-PI), PI);
        assert!((wrap_pi_upper(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap_deg_180(340.0), -20.0);
        assert_eq!(wrap_deg_180(-350.0), 10.0);
        assert_eq!(wrap_deg_180(180.0), 180.0);
        assert_eq!(wrap_deg_180(-180.0), -180.0);
        assert_eq!(wrap_deg_180(540.0), 180.0);
        assert_eq!(wrap_deg_360(-30.0), 330.0);
        assert_eq!(wrap_deg_360(720.0), 0.0);
    }

    #[test]
    fn the_pi_variants_differ_only_in_the_sign_of_a_half_turn() {
        for i in -2000..=2000 {
            let a = f64::from(i) * 0.01;
            let (lo, hi) = (wrap_pi(a), wrap_pi_upper(a));
            if lo == -PI {
                assert_eq!(hi, PI);
            } else {
                assert_eq!(lo, hi, "{a}");
            }
        }
    }
}
