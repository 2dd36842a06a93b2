//! The Blue Robotics T200's force against its ESC's PWM.
//!
//! Blue Robotics, "T200 Public Performance Data 10–20 V" (September 2019),
//! 16 V, bollard thrust, Basic ESC: zero from 1472 to 1528 µs, 51.44 N
//! (5.245 kgf) at 1900 µs, −39.91 N (−4.069 kgf) at 1100 µs, roughly
//! quadratic between (1700 µs gives ~35 % of full forward). [`TABLE_16V`]
//! holds the points; between them the curve is linear. It is scaled to the
//! config's `thrusters.max_forward_n` / `max_reverse_n`, so the simulator,
//! the bridge's inverse and the plant share one set of limits. ArduSub does
//! not linearise this curve (no thrust expo in Sub's 6DOF mixer).

/// (|PWM − 1500| µs, forward N, reverse N magnitude) at 16 V.
pub const TABLE_16V: [(f64, f64, f64); 13] = [
    (0.0, 0.0, 0.0),
    (28.0, 0.0, 0.0),
    (32.0, 0.40, 0.36),
    (40.0, 0.76, 0.67),
    (80.0, 3.91, 3.16),
    (120.0, 8.01, 6.36),
    (160.0, 12.54, 10.01),
    (200.0, 17.88, 14.10),
    (240.0, 23.84, 19.04),
    (280.0, 30.47, 24.06),
    (320.0, 37.45, 29.36),
    (360.0, 45.59, 35.85),
    (400.0, 51.44, 39.91),
];

/// One thruster's force curve: the 16 V table scaled to these limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Curve {
    /// Force at 1900 µs, N.
    pub max_forward_n: f64,
    /// Force magnitude at 1100 µs, N.
    pub max_reverse_n: f64,
}

impl Curve {
    /// The T200 at the config's limits.
    pub fn t200(max_forward_n: f64, max_reverse_n: f64) -> Self {
        Self {
            max_forward_n,
            max_reverse_n,
        }
    }

    fn share(d_us: f64, forward: bool) -> f64 {
        let col = |p: &(f64, f64, f64)| if forward { p.1 } else { p.2 };
        let full = col(&TABLE_16V[TABLE_16V.len() - 1]);
        for w in TABLE_16V.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            if d_us <= b.0 {
                let t = ((d_us - a.0) / (b.0 - a.0)).clamp(0.0, 1.0);
                return (col(a) + t * (col(b) - col(a))) / full;
            }
        }
        1.0
    }

    /// Force, N (positive = the thruster's forward direction), at `pwm_us`.
    pub fn force_n(&self, pwm_us: f64) -> f64 {
        let d = pwm_us.clamp(1100.0, 1900.0) - 1500.0;
        if d >= 0.0 {
            self.max_forward_n * Self::share(d, true)
        } else {
            -self.max_reverse_n * Self::share(-d, false)
        }
    }

    /// The PWM, µs (continuous), that gives `force_n`: clamped to the
    /// curve's range; 1500 for zero; the dead band's edge for the least.
    pub fn pwm_us(&self, force_n: f64) -> f64 {
        if force_n == 0.0 || !force_n.is_finite() {
            return 1500.0;
        }
        let forward = force_n > 0.0;
        let fmax = if forward {
            self.max_forward_n
        } else {
            self.max_reverse_n
        };
        let want = (force_n.abs() / fmax).clamp(0.0, 1.0);
        let col = |p: &(f64, f64, f64)| if forward { p.1 } else { p.2 };
        let full = col(&TABLE_16V[TABLE_16V.len() - 1]);
        let mut d = 400.0;
        for w in TABLE_16V.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            let (fa, fb) = (col(a) / full, col(b) / full);
            if want <= fb && fb > fa {
                d = a.0 + (want - fa).max(0.0) / (fb - fa) * (b.0 - a.0);
                break;
            }
        }
        if forward {
            1500.0 + d
        } else {
            1500.0 - d
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_curve_has_its_dead_band_limits_and_an_inverse() {
        let c = Curve::t200(51.44, 39.91);
        assert_eq!(c.force_n(1500.0), 0.0);
        assert_eq!(c.force_n(1528.0), 0.0);
        assert_eq!(c.force_n(1472.0), 0.0);
        assert!((c.force_n(1900.0) - 51.44).abs() < 1e-9);
        assert!((c.force_n(1100.0) + 39.91).abs() < 1e-9);
        assert!((c.force_n(1700.0) - 17.88).abs() < 1e-9);
        for f in [-39.0, -10.0, -0.5, 0.5, 3.0, 25.0, 51.0] {
            assert!((c.force_n(c.pwm_us(f)) - f).abs() < 1e-9, "{f}");
        }
        let mut last = f64::NEG_INFINITY;
        for p in 1100..=1900 {
            let f = c.force_n(f64::from(p));
            assert!(f >= last);
            last = f;
        }
    }
}
