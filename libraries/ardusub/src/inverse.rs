//! The force → pilot input inverse of ArduSub's MANUAL-mode chain, and the
//! chain itself (pilot input → RC → mixer → PWM → T200 → body force).
//!
//! Horizontal (forward, lateral, yaw → surge, sway, yaw moment) and
//! vertical (throttle → heave) are independent in the vectored-6DOF table,
//! so the inverse solves them apart: heave by bisection on the throttle
//! (each vertical motor's force is monotonic in it), the horizontal three
//! by damped Gauss–Newton (Levenberg–Marquardt) on the continuous chain,
//! started from its linearisation; then each input is rounded to the
//! MANUAL_CONTROL value whose RC channel is the nearest integer µs.

// Small fixed-size linear algebra reads best with indices.
#![allow(clippy::needless_range_loop)]

use crate::mix::{self, MOTORS};
use crate::params::Params;
use crate::pilot::{self, RcChannels};
use crate::t200::Curve;
use crate::{DofInput, PilotInput};

/// ArduSub's MANUAL-mode chain for one vehicle.
#[derive(Debug, Clone)]
pub struct Model {
    /// The pilot gain in effect (0…1).
    pub gain: f64,
    /// `JS_THR_GAIN`.
    pub throttle_gain: f64,
    /// `ACRO_YAW_P`.
    pub acro_yaw_p: f64,
    /// `MOT_n_DIRECTION`.
    pub directions: [f64; MOTORS],
    /// The thrusters' curve.
    pub curve: Curve,
    /// Per motor, the wrench of one newton along its table direction.
    pub wrenches: [[f64; 4]; MOTORS],
}

impl Model {
    /// The chain for an autopilot's parameters, at the pilot gain `gain`.
    pub fn new(p: &Params, gain: f64, curve: Curve, horizontal_arm_m: [f64; 2]) -> Self {
        Self {
            gain,
            throttle_gain: p.js_thr_gain,
            acro_yaw_p: p.acro_yaw_p,
            directions: p.mot_direction,
            curve,
            wrenches: mix::unit_wrenches(horizontal_arm_m),
        }
    }

    /// The eight motors' PWM for a pilot input (integer µs as ArduSub
    /// computes them).
    pub fn motor_pwm(&self, p: PilotInput) -> [i32; MOTORS] {
        let rc = pilot::rc_from_pilot(p, self.gain, self.throttle_gain);
        let d = pilot::dof_from_rc(rc, self.acro_yaw_p);
        mix::thrusts(d, &self.directions).map(mix::thrust_to_pwm)
    }

    /// Each motor's force along its table direction, N, at these PWMs.
    pub fn motor_forces_n(&self, pwm: &[i32; MOTORS]) -> [f64; MOTORS] {
        let mut f = [0.0; MOTORS];
        for i in 0..MOTORS {
            // A reversed motor (direction −1) is mounted the other way:
            // its own forward pushes against the table's direction.
            f[i] = self.directions[i] * self.curve.force_n(f64::from(pwm[i]));
        }
        f
    }

    /// [surge, sway, heave, yaw] the thrusters produce, N and N·m.
    pub fn wrench_of_forces(&self, f: &[f64; MOTORS]) -> [f64; 4] {
        let mut tau = [0.0; 4];
        for i in 0..MOTORS {
            for (k, t) in tau.iter_mut().enumerate() {
                *t += f[i] * self.wrenches[i][k];
            }
        }
        tau
    }

    /// The force a pilot input produces (the whole chain, quantised).
    pub fn force(&self, p: PilotInput) -> [f64; 4] {
        self.wrench_of_forces(&self.motor_forces_n(&self.motor_pwm(p)))
    }

    /// The chain without the µs quantisation, from MANUAL mode's inputs.
    fn force_continuous(&self, d: DofInput) -> [f64; 4] {
        let t = mix::thrusts(d, &self.directions);
        let mut f = [0.0; MOTORS];
        for i in 0..MOTORS {
            f[i] = self.directions[i] * self.curve.force_n(1500.0 + 400.0 * t[i]);
        }
        self.wrench_of_forces(&f)
    }

    /// Largest magnitude of forward/lateral input the gain allows.
    fn rpy_limit(&self) -> f64 {
        self.gain.clamp(0.0, 1.0)
    }

    /// The pilot input whose force is nearest `tau` ([surge, sway, heave,
    /// yaw], N and N·m); beyond the thrusters' reach, the reachable force
    /// nearest it (ArduSub scales a saturated mix, keeping its direction).
    pub fn pilot_for(&self, tau: [f64; 4]) -> PilotInput {
        if tau.iter().any(|v| !v.is_finite()) {
            return PilotInput::NEUTRAL;
        }
        let throttle = self.solve_throttle(tau[2]);
        let [forward, lateral, yaw] = self.solve_horizontal([tau[0], tau[1], tau[3]]);
        let yaw_rc = yaw * 4.5 / self.acro_yaw_p;
        let rpy = 0.4 * self.gain;
        let thr = 0.8 * self.gain * self.throttle_gain;
        let thr_base = (1500.0 - 500.0 * thr).trunc();
        // The value whose channel truncates to the nearest µs.
        let stick = |u: f64, scale: f64, base: f64, lo: f64, hi: f64| -> i16 {
            if scale <= 0.0 {
                return 0;
            }
            let target = (1500.0 + 400.0 * u).round();
            let v = ((target - base) / scale).ceil();
            v.clamp(lo, hi) as i16
        };
        let mut p = PilotInput {
            x: stick(forward, rpy, 1500.0, -1000.0, 1000.0),
            y: stick(lateral, rpy, 1500.0, -1000.0, 1000.0),
            z: stick(throttle, thr, thr_base, 0.0, 1000.0),
            r: stick(yaw_rc, rpy, 1500.0, -1000.0, 1000.0),
        };
        // A zero demand is the neutral stick exactly.
        if tau[0] == 0.0 && tau[1] == 0.0 && tau[3] == 0.0 {
            (p.x, p.y, p.r) = (0, 0, 0);
        }
        if tau[2] == 0.0 {
            p.z = 500;
        }
        p
    }

    fn solve_throttle(&self, heave_n: f64) -> f64 {
        let lim = (self.gain * self.throttle_gain).clamp(0.0, 1.0);
        let h = |thr: f64| {
            self.force_continuous(DofInput {
                throttle: thr,
                ..Default::default()
            })[2]
        };
        // heave falls as the throttle rises (up is −z).
        let (mut lo, mut hi) = (-lim, lim);
        if heave_n >= h(lo) {
            return lo;
        }
        if heave_n <= h(hi) {
            return hi;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if h(mid) > heave_n {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    fn solve_horizontal(&self, want: [f64; 3]) -> [f64; 3] {
        let lim = self.rpy_limit();
        let ylim = lim * self.acro_yaw_p / 4.5;
        let g = |u: [f64; 3]| {
            let t = self.force_continuous(DofInput {
                forward: u[0],
                lateral: u[1],
                yaw: u[2],
                throttle: 0.0,
            });
            [t[0], t[1], t[3]]
        };
        // Inside the box the gain allows, and scaled back into the mixer's
        // unsaturated set (where ArduSub would scale it anyway: the same
        // force, a smooth map).
        let clamp = |u: [f64; 3]| {
            let u = [
                u[0].clamp(-lim, lim),
                u[1].clamp(-lim, lim),
                u[2].clamp(-ylim, ylim),
            ];
            let yaw_dof = u[2];
            let worst = (0..4)
                .map(|i| {
                    let f = mix::FACTORS[i];
                    (yaw_dof * f[2] + u[0] * f[4] + u[1] * f[5]).abs()
                })
                .fold(1.0f64, f64::max);
            [u[0] / worst, u[1] / worst, u[2] / worst]
        };
        // Start: each motor's force from the least-norm allocation, each
        // inverted through the curve (dead band included), projected on
        // the mixer's inputs (its columns are orthogonal, norm² 4).
        let mut u = clamp(self.initial_guess(want));
        let err = |u: [f64; 3]| {
            let y = g(u);
            [y[0] - want[0], y[1] - want[1], y[2] - want[2]]
        };
        let norm2 = |e: [f64; 3]| e.iter().map(|v| v * v).sum::<f64>();
        let mut e = err(u);
        let mut lambda = 1e-3;
        for _ in 0..40 {
            if norm2(e) < 1e-10 {
                break;
            }
            // Jacobian by central differences.
            let mut jac = [[0.0; 3]; 3];
            for c in 0..3 {
                let h = 1e-5;
                let mut up = u;
                let mut dn = u;
                up[c] += h;
                dn[c] -= h;
                let (a, b) = (g(up), g(dn));
                for r in 0..3 {
                    jac[r][c] = (a[r] - b[r]) / (2.0 * h);
                }
            }
            // (JᵀJ + λ diag) δ = −Jᵀe
            let mut jtj = [[0.0; 3]; 3];
            let mut jte = [0.0; 3];
            for a in 0..3 {
                for b in 0..3 {
                    jtj[a][b] = (0..3).map(|r| jac[r][a] * jac[r][b]).sum();
                }
                jte[a] = -(0..3).map(|r| jac[r][a] * e[r]).sum::<f64>();
            }
            // Inputs held at their limit and pushed beyond it stay there
            // (an active set): the others move.
            let bound = [lim, lim, ylim];
            for c in 0..3 {
                let at_hi = u[c] >= bound[c] - 1e-12 && jte[c] > 0.0;
                let at_lo = u[c] <= -bound[c] + 1e-12 && jte[c] < 0.0;
                if at_hi || at_lo {
                    for k in 0..3 {
                        jtj[c][k] = 0.0;
                        jtj[k][c] = 0.0;
                    }
                    jtj[c][c] = 1.0;
                    jte[c] = 0.0;
                }
            }
            let mut improved = false;
            for _ in 0..8 {
                let mut m = jtj;
                for (k, row) in m.iter_mut().enumerate() {
                    row[k] += lambda * (jtj[k][k] + 1e-9);
                }
                let Some(d) = solve3(&m, jte) else {
                    lambda *= 10.0;
                    continue;
                };
                let cand = clamp([u[0] + d[0], u[1] + d[1], u[2] + d[2]]);
                let ce = err(cand);
                if norm2(ce) < norm2(e) {
                    u = cand;
                    e = ce;
                    lambda = (lambda * 0.3).max(1e-9);
                    improved = true;
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                break;
            }
        }
        u
    }

    fn initial_guess(&self, want: [f64; 3]) -> [f64; 3] {
        // W (3×4): [surge, sway, yaw] per newton of each horizontal motor.
        let w = |r: usize, i: usize| self.wrenches[i][[0, 1, 3][r]];
        let mut wwt = [[0.0; 3]; 3];
        for (a, row) in wwt.iter_mut().enumerate() {
            for (b, v) in row.iter_mut().enumerate() {
                *v = (0..4).map(|i| w(a, i) * w(b, i)).sum();
            }
        }
        let Some(y) = solve3(&wwt, want) else {
            return [0.0; 3];
        };
        let mut mixes = [0.0; 4];
        for (i, m) in mixes.iter_mut().enumerate() {
            let f = (0..3).map(|r| w(r, i) * y[r]).sum::<f64>();
            let dir = self.directions[i];
            let t = (self.curve.pwm_us(f * dir) - 1500.0) / 400.0;
            *m = t * dir;
        }
        let mut u = [0.0; 3];
        for (c, col) in [4usize, 5, 2].into_iter().enumerate() {
            u[c] = (0..4).map(|i| mix::FACTORS[i][col] * mixes[i]).sum::<f64>() / 4.0;
        }
        u
    }
}

/// Solves a 3×3 system by Cramer's rule; None when singular.
fn solve3(m: &[[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |a: &[[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    if !d.is_finite() || d.abs() < 1e-18 {
        return None;
    }
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let mut a = *m;
        for r in 0..3 {
            a[r][c] = b[r];
        }
        *o = det(&a) / d;
    }
    Some(out)
}

/// The RC channels of a pilot input (re-exported for the simulator's log).
pub fn rc(p: PilotInput, gain: f64, throttle_gain: f64) -> RcChannels {
    pilot::rc_from_pilot(p, gain, throttle_gain)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(gain: f64) -> Model {
        Model::new(
            &Params::default(),
            gain,
            Curve::t200(51.5, 40.2),
            [0.156, 0.111],
        )
    }

    /// Force asked vs force produced over the thrusters' range: within 2 %
    /// of each axis's range (issue 32's must-show). The forces asked are
    /// those of a grid of pilot inputs, so each is reachable.
    #[test]
    fn force_asked_is_force_produced_within_two_percent() {
        for gain in [0.5, 1.0] {
            let m = model(gain);
            let full = [
                m.force(PilotInput {
                    x: 1000,
                    ..PilotInput::NEUTRAL
                })[0],
                m.force(PilotInput {
                    y: 1000,
                    ..PilotInput::NEUTRAL
                })[1],
                m.force(PilotInput {
                    z: 0,
                    ..PilotInput::NEUTRAL
                })[2],
                m.force(PilotInput {
                    r: 1000,
                    ..PilotInput::NEUTRAL
                })[3],
            ];
            assert!(full.iter().all(|f| *f > 0.0), "{full:?}");
            let mut worst = 0.0f64;
            let steps = [-1000, -700, -400, -150, -40, 0, 40, 150, 400, 700, 1000];
            for x in steps {
                for y in steps {
                    for r in steps {
                        for z in [0, 200, 480, 500, 530, 800, 1000] {
                            let tau = m.force(PilotInput { x, y, z, r });
                            let got = m.force(m.pilot_for(tau));
                            for k in 0..4 {
                                worst = worst.max((got[k] - tau[k]).abs() / full[k]);
                            }
                        }
                    }
                }
            }
            assert!(
                worst <= 0.02,
                "gain {gain}: worst error {:.3} % of the range",
                worst * 100.0
            );
        }
    }

    #[test]
    fn zero_is_neutral_and_nan_is_neutral() {
        let m = model(0.5);
        assert_eq!(m.pilot_for([0.0; 4]), PilotInput::NEUTRAL);
        assert_eq!(m.pilot_for([f64::NAN, 0.0, 0.0, 0.0]), PilotInput::NEUTRAL);
        assert_eq!(m.force(PilotInput::NEUTRAL), [0.0; 4]);
    }

    #[test]
    fn beyond_reach_the_direction_is_kept() {
        let m = model(0.5);
        let got = m.force(m.pilot_for([500.0, 0.0, 0.0, 0.0]));
        assert!(
            got[0] > 10.0 && got[1].abs() < 0.5 && got[3].abs() < 0.2,
            "{got:?}"
        );
    }
}
