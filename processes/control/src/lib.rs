//! netinspect-control: the inner loops of Section 5.1 at 10 Hz as plain
//! structs — yaw PID (Eq. 5.5), surge PI + feed-forward (Eq. 5.10, see the
//! departure below), sway PI + feed-forward (Eq. 5.16), depth PID (Eq. 5.23),
//! output saturation with back-calculation anti-windup (Eq. 6.1–6.2) and a
//! safe hold on stale references.
//!
//! Error convention of the thesis: x̃ = x − x_d and the laws carry −K_P x̃,
//! −K_I ∫x̃. Back-calculation (Eq. 6.2) then integrates `x̃ + K_a e_p` with
//! `e_p = a_r − a` (requested minus saturated output): when the output is
//! saturated high (e_p > 0) the integral grows, so −K_I ∫ pulls a_r back
//! down; in steady saturation `x̃ + K_a e_p = 0`, which bounds the integral.
//!
//! Departures from the print:
//! - Eq. 5.10 as printed scales the PI part by m_u:
//!   τ_u = m_u(−K_P ũ − K_I∫ũ) + d_u u − m_v v r. With K_P = 40 (Table 6.2) the closed loop u̇ = −40 ũ
//!   sampled at 10 Hz has the pole 1 − 40·0.1 = −3: unstable. The gains of
//!   Table 6.2 only make sense without m_u, the same form as the sway law
//!   Eq. 5.16, so τ_u = (−K_P ũ − K_I∫ũ) + d_u u − m_v v r is implemented
//!   (closed loop u̇ = −(K_P/m_u) ũ …, time constant ≈ 1 s).
//! - Eq. 5.14 writes 1/m_u for the sway axis; the sway mass m_v is used.
//!
//! Beyond the thesis: [`CurrentObserver`] estimates a constant NED current
//! and the surge/sway feed-forward then uses the velocity relative to the
//! water (Eq. 3.14), so the PI parts of Table 6.2 no longer fight the
//! damping mismatch that a current causes (T8, T9).
//! - The yaw error is in DEGREES (FAROL, Section 6.1.5), wrapped to
//!   [−180, 180] by Eq. 6.8; the derivative term uses ψ̇ = r in deg/s.

pub mod process;

use netinspect_config::{ControlConfig, CurrentObserverConfig, PidConfig, VehicleConfig};
use shared_types::angle::wrap_deg_180;
pub use shared_types::RefInput;

/// Errors of the inner loops.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ControlError {
    /// A navigation input is NaN or infinite.
    #[error("non-finite navigation input {0}")]
    NonFiniteNav(&'static str),
    /// The step is not a positive finite number.
    #[error("invalid control step {0} s")]
    InvalidStep(f64),
    /// A parameter is out of range.
    #[error("invalid control parameter: {0}")]
    InvalidParameter(String),
}

/// Navigation data used by the inner loops (NED, body velocities over ground).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavInput {
    /// Yaw ψ, rad (any branch; FAROL gives [0, 2π)).
    pub yaw_rad: f64,
    /// Yaw rate r = ψ̇ (roll, pitch 0, Eq. 3.12), rad/s.
    pub r_radps: f64,
    /// Surge u, m/s.
    pub u_mps: f64,
    /// Sway v, m/s.
    pub v_mps: f64,
    /// Heave w = ż, m/s.
    pub w_mps: f64,
    /// Depth z, m.
    pub z_m: f64,
    /// The previous step's sample is not one period before this one (first
    /// sample, no new sample, a gap after a stall or a dropped topic): the
    /// current observer restarts its prediction instead of correcting the
    /// estimate with a wrong innovation.
    pub gap_before: bool,
}

/// Safe-hold transitions, reported once at the step they happen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoldTransition {
    /// References missing, stale or non-finite: holding depth and heading.
    Entered,
    /// Fresh references again.
    Exited,
}

/// Saturation bits of [`ControlOutput::saturated_mask`] (as `ForceCommand`).
pub mod sat {
    /// Surge saturated.
    pub const SURGE: u32 = 1;
    /// Sway saturated.
    pub const SWAY: u32 = 2;
    /// Heave saturated.
    pub const HEAVE: u32 = 4;
    /// Yaw saturated.
    pub const YAW: u32 = 8;
}

/// Output of one inner-loop step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlOutput {
    /// [τ_u N, τ_v N, τ_w N, τ_r N m].
    pub tau: [f64; 4],
    /// Bits of [`sat`].
    pub saturated_mask: u32,
    /// True while in safe hold.
    pub safe_hold: bool,
    /// Set at the step safe hold is entered or left.
    pub transition: Option<HoldTransition>,
    /// References actually tracked (the hold references while holding).
    pub refs_used: RefInput,
    /// Yaw error ψ̃ of Eq. 6.8, degrees.
    pub yaw_error_deg: f64,
    /// Current estimate [V_N, V_E], m/s (zero when the observer is off).
    pub current_ned_mps: [f64; 2],
}

/// One loop: a_r = s·(−K_P e − K_I ∫ − K_D ė) + ff, saturated (Eq. 6.1),
/// back-calculation on the integral (Eq. 6.2).
#[derive(Debug, Clone, PartialEq)]
pub struct PidAxis {
    kp: f64,
    ki: f64,
    kd: f64,
    limit: f64,
    ka: f64,
    integral: f64,
}

impl PidAxis {
    /// From a config and the back-calculation gain K_a.
    pub fn new(p: &PidConfig, ka: f64) -> Self {
        PidAxis {
            kp: p.kp,
            ki: p.ki,
            kd: p.kd,
            limit: p.output_limit,
            ka,
            integral: 0.0,
        }
    }

    /// The integral ∫(e + K_a e_p) so far.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Resets the integral.
    pub fn reset(&mut self) {
        self.integral = 0.0;
    }

    /// One step: returns (saturated output a, saturated?).
    pub fn update(&mut self, e: f64, e_rate: f64, scale: f64, ff: f64, dt: f64) -> (f64, bool) {
        let a_r = scale * (-self.kp * e - self.ki * self.integral - self.kd * e_rate) + ff;
        let a = a_r.clamp(-self.limit, self.limit); // Eq. 6.1
        let e_p = a_r - a;
        self.integral += (e + self.ka * e_p) * dt; // Eq. 6.2
        (a, e_p != 0.0)
    }
}

/// Observer of a constant, irrotational current V_c (NED), from the surge
/// and sway dynamics of Eq. 3.14 with ν_r = ν − ν_c and the body components
/// of Eq. 6.15 (u_c = V_N cos ψ + V_E sin ψ, v_c = −V_N sin ψ + V_E cos ψ).
///
/// It predicts the over-ground body velocity one step ahead,
/// ν̂⁺ = ν + δt·(ν̇_r(ν − ν̂_c, τ) + (r v̂_c, −r û_c)) + δt·L·ε, with the
/// innovation ε = ν − ν̂, and integrates ε rotated to NED into the estimate:
/// V̂_c⁺ = V̂_c + δt·k·R(ψ)ε. Because V_c is constant in NED while the
/// vehicle turns round the cage, the sway channel (strongly damped at
/// inspection speed) observes every direction of V_c in one lap. The error
/// dynamics linearise to s² + L s + k·d′/m, with d′/m ≈ 1/s at 0.5 m/s.
/// Updates pause while surge or sway is saturated (the applied force is then
/// not the commanded one).
#[derive(Debug, Clone, PartialEq)]
pub struct CurrentObserver {
    l_per_s: f64,
    k_per_s: f64,
    max_mps: f64,
    predicted: Option<[f64; 2]>,
    current_ned_mps: [f64; 2],
}

impl CurrentObserver {
    /// From its config.
    pub fn new(c: &CurrentObserverConfig) -> Self {
        CurrentObserver {
            l_per_s: c.velocity_gain_per_s,
            k_per_s: c.current_gain_per_s,
            max_mps: c.max_current_mps,
            predicted: None,
            current_ned_mps: [0.0, 0.0],
        }
    }

    /// The estimate [V_N, V_E], m/s.
    pub fn current_ned_mps(&self) -> [f64; 2] {
        self.current_ned_mps
    }

    /// Body components (u_c, v_c) of the estimate at yaw ψ (Eq. 6.15).
    pub fn current_body_mps(&self, yaw_rad: f64) -> [f64; 2] {
        let [vn, ve] = self.current_ned_mps;
        let (s, c) = yaw_rad.sin_cos();
        [vn * c + ve * s, -vn * s + ve * c]
    }

    /// Correction with the measured velocity: moves the estimate by the
    /// innovation of the last prediction. Returns the innovation [u, v].
    fn correct(&mut self, nav: &NavInput, dt_s: f64, frozen: bool) -> [f64; 2] {
        let Some([pu, pv]) = self.predicted else {
            return [0.0, 0.0];
        };
        let eps = [nav.u_mps - pu, nav.v_mps - pv];
        if !frozen {
            let (s, c) = nav.yaw_rad.sin_cos();
            // R(ψ)ε: body innovation in NED.
            let en = eps[0] * c - eps[1] * s;
            let ee = eps[0] * s + eps[1] * c;
            let mut vn = self.current_ned_mps[0] + dt_s * self.k_per_s * en;
            let mut ve = self.current_ned_mps[1] + dt_s * self.k_per_s * ee;
            let mag = vn.hypot(ve);
            if mag > self.max_mps && mag > 0.0 {
                vn *= self.max_mps / mag;
                ve *= self.max_mps / mag;
            }
            self.current_ned_mps = [vn, ve];
        }
        eps
    }

    /// Prediction of the over-ground [u, v] one step ahead under the
    /// force [τ_u, τ_v] (Eq. 3.14 with the current estimate).
    fn predict(&mut self, nav: &NavInput, m: &Masses, tau_uv: [f64; 2], eps: [f64; 2], dt_s: f64) {
        let [uc, vc] = self.current_body_mps(nav.yaw_rad);
        let (ur, vr, r) = (nav.u_mps - uc, nav.v_mps - vc, nav.r_radps);
        let urd = (tau_uv[0] + m.m_v * vr * r - m.d_u(ur) * ur) / m.m_u;
        let vrd = (tau_uv[1] - m.m_u * ur * r - m.d_v(vr) * vr) / m.m_v;
        let ud = urd + r * vc;
        let vd = vrd - r * uc;
        self.predicted = Some([
            nav.u_mps + dt_s * (ud + self.l_per_s * eps[0]),
            nav.v_mps + dt_s * (vd + self.l_per_s * eps[1]),
        ]);
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Masses {
    m_u: f64,
    m_v: f64,
    m_r: f64,
    du_lin: f64,
    du_quad: f64,
    dv_lin: f64,
    dv_quad: f64,
}

impl Masses {
    /// d_u(u) = −X_u − X_|u|u |u| (Eq. 3.13).
    fn d_u(&self, u: f64) -> f64 {
        self.du_lin + self.du_quad * u.abs()
    }
    /// d_v(v) = −Y_v − Y_|v|v |v| (Eq. 3.13).
    fn d_v(&self, v: f64) -> f64 {
        self.dv_lin + self.dv_quad * v.abs()
    }
}

/// The four inner loops.
#[derive(Debug, Clone)]
pub struct InnerLoops {
    surge: PidAxis,
    sway: PidAxis,
    yaw: PidAxis,
    depth: PidAxis,
    m: Masses,
    timeout_s: f64,
    period_s: f64,
    hold: Option<RefInput>,
    started: bool,
    /// `control.{yaw_rate,surge_accel,sway_accel}_feedforward`.
    feedforward: [bool; 3],
    observer: Option<CurrentObserver>,
    last_saturated_uv: bool,
    planar_force_limit_n: f64,
}

impl InnerLoops {
    /// `period_s` is the nominal loop period (10 Hz → 0.1 s); it also gives
    /// K_a = 1/period when `anti_windup_ka` is 0.
    pub fn new(c: &ControlConfig, v: &VehicleConfig, period_s: f64) -> Result<Self, ControlError> {
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(ControlError::InvalidParameter(format!(
                "period_s = {period_s}"
            )));
        }
        if !(c.references_timeout_s.is_finite() && c.references_timeout_s > 0.0) {
            return Err(ControlError::InvalidParameter(format!(
                "references_timeout_s = {}",
                c.references_timeout_s
            )));
        }
        let ka = if c.anti_windup_ka > 0.0 {
            c.anti_windup_ka
        } else {
            1.0 / period_s
        };
        let m = Masses {
            m_u: v.mass_kg - v.x_udot_kg,
            m_v: v.mass_kg - v.y_vdot_kg,
            m_r: v.inertia_z_kgm2 - v.n_rdot_kgm2,
            du_lin: -v.x_u_kgps,
            du_quad: -v.x_uu_kgpm,
            dv_lin: -v.y_v_kgps,
            dv_quad: -v.y_vv_kgpm,
        };
        Ok(InnerLoops {
            surge: PidAxis::new(&c.surge, ka),
            sway: PidAxis::new(&c.sway, ka),
            yaw: PidAxis::new(&c.yaw, ka),
            depth: PidAxis::new(&c.depth, ka),
            m,
            timeout_s: c.references_timeout_s,
            period_s,
            hold: None,
            started: false,
            feedforward: [
                c.yaw_rate_feedforward,
                c.surge_accel_feedforward,
                c.sway_accel_feedforward,
            ],
            observer: c
                .current_observer
                .enabled
                .then(|| CurrentObserver::new(&c.current_observer)),
            last_saturated_uv: false,
            planar_force_limit_n: f64::INFINITY,
        })
    }

    /// The |τ_u| + |τ_v| beyond which the thruster allocation may saturate
    /// (4 cos 45° × the weaker thruster direction for the BlueROV2 Heavy's
    /// vectored layout); above it the current observer pauses, since the
    /// applied force is then not the commanded one.
    pub fn set_planar_force_limit(&mut self, limit_n: f64) {
        if limit_n.is_finite() && limit_n > 0.0 {
            self.planar_force_limit_n = limit_n;
        }
    }

    /// Nominal period, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The loops' integrals [surge, sway, yaw (deg s), depth].
    pub fn integrals(&self) -> [f64; 4] {
        [
            self.surge.integral(),
            self.sway.integral(),
            self.yaw.integral(),
            self.depth.integral(),
        ]
    }

    /// One step. `refs` None, non-finite or older than `references_timeout_s`
    /// → safe hold: surge and sway references 0, depth and heading captured
    /// at entry.
    pub fn step(
        &mut self,
        nav: &NavInput,
        refs: Option<&RefInput>,
        refs_age_s: f64,
        dt_s: f64,
    ) -> Result<ControlOutput, ControlError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(ControlError::InvalidStep(dt_s));
        }
        let state =
            netinspect_config::named_fields!("", nav; yaw_rad, r_radps, u_mps, v_mps, w_mps, z_m);
        for (name, x) in state {
            if !x.is_finite() {
                return Err(ControlError::NonFiniteNav(name));
            }
        }
        let fresh = refs
            .filter(|r| r.is_finite() && refs_age_s.is_finite() && refs_age_s <= self.timeout_s);
        let mut transition = None;
        let target = match fresh {
            Some(r) => {
                if self.hold.take().is_some() {
                    transition = Some(HoldTransition::Exited);
                }
                *r
            }
            None => {
                if self.hold.is_none() {
                    self.hold = Some(RefInput {
                        surge_mps: 0.0,
                        sway_mps: 0.0,
                        yaw_rad: nav.yaw_rad,
                        depth_m: nav.z_m,
                        ..RefInput::default()
                    });
                    // The first step without references is a hold too, and reported.
                    transition = Some(HoldTransition::Entered);
                }
                self.hold.unwrap_or_default()
            }
        };
        self.started = true;
        let m = self.m;
        let mut mask = 0;

        // Yaw PID, Eq. 5.5 with the wrap of Eq. 6.8, degrees.
        let yaw_err_deg = wrap_deg_180((nav.yaw_rad - target.yaw_rad).to_degrees());
        // Derivative term: Eq. 5.5 damps ψ̇ itself, which against a ramping
        // ψ_d (encircling, Eq. 6.7) leaves a steady lag of K_D·ψ̇_d/K_P
        // (≈ 2.7° at 0.5 m/s and 2.5 m). With the reference-rate feed-forward
        // (`control.yaw_rate_feedforward`) the term damps ψ̇ − ψ̇_d instead;
        // zero while holding.
        let [ff_yaw, ff_surge, ff_sway] = self.feedforward;
        let rate = |on: bool, x: f64| match fresh {
            Some(_) if on && x.is_finite() => x,
            _ => 0.0,
        };
        let r_ff = rate(ff_yaw, target.yaw_rate_radps);
        let (tau_r, s) = self.yaw.update(
            yaw_err_deg,
            (nav.r_radps - r_ff).to_degrees(),
            m.m_r,
            0.0,
            dt_s,
        );
        if s {
            mask |= sat::YAW;
        }

        // Current estimate (observer off: zero, the thesis's feed-forward).
        let frozen = self.last_saturated_uv;
        let eps = match self.observer.as_mut() {
            Some(o) if !nav.gap_before => o.correct(nav, dt_s, frozen),
            Some(o) => {
                o.predicted = None;
                [0.0, 0.0]
            }
            None => [0.0, 0.0],
        };
        let [uc, vc] = self
            .observer
            .as_ref()
            .map_or([0.0, 0.0], |o| o.current_body_mps(nav.yaw_rad));
        let (ur, vr, r) = (nav.u_mps - uc, nav.v_mps - vc, nav.r_radps);

        // Surge PI + feed-forward, Eq. 5.10 without the m_u factor (crate docs):
        // τ_u = −K_P ũ − K_I∫ũ + d_u u − m_v v r, with u, v relative to the
        // water and the term −m_u r v_c that keeps u̇ = u̇_r + r v_c at 0
        // when a current is estimated (both vanish without one).
        // Beyond Eq. 5.10: m_u u̇_d while u_d ramps or brakes (zero in hold).
        let a_ff_u = rate(ff_surge, target.surge_accel_mps2);
        let ff_u = m.d_u(ur) * ur - m.m_v * vr * r - m.m_u * r * vc + m.m_u * a_ff_u;
        let (tau_u, s) = self
            .surge
            .update(nav.u_mps - target.surge_mps, 0.0, 1.0, ff_u, dt_s);
        if s {
            mask |= sat::SURGE;
        }

        // Sway PI + feed-forward, Eq. 5.16: τ_v = −K_P ṽ − K_I∫ṽ + d_v v,
        // v relative to the water, plus m_v r u_c (v̇ = v̇_r − r u_c) and,
        // beyond Eq. 5.16, m_v v̇_d for a ramping reference (zero in hold).
        let a_ff = rate(ff_sway, target.sway_accel_mps2);
        // With the observer, also the Coriolis term m_u u_r r of Eq. 3.14
        // (Eq. 5.16 omits it; with a current it no longer cancels m_v r u_c).
        let cross_v = if self.observer.is_some() {
            m.m_u * ur * r
        } else {
            0.0
        };
        let ff_v = m.d_v(vr) * vr + cross_v + m.m_v * r * uc + m.m_v * a_ff;
        let (tau_v, s) = self
            .sway
            .update(nav.v_mps - target.sway_mps, 0.0, 1.0, ff_v, dt_s);
        if s {
            mask |= sat::SWAY;
        }
        self.last_saturated_uv = mask & (sat::SURGE | sat::SWAY) != 0
            || tau_u.abs() + tau_v.abs() > self.planar_force_limit_n;
        if let Some(o) = self.observer.as_mut() {
            o.predict(nav, &m, [tau_u, tau_v], eps, dt_s);
        }

        // Depth PID, Eq. 5.23, derivative on the measured ż = w (z_d constant).
        let (tau_w, s) = self
            .depth
            .update(nav.z_m - target.depth_m, nav.w_mps, 1.0, 0.0, dt_s);
        if s {
            mask |= sat::HEAVE;
        }

        Ok(ControlOutput {
            tau: [tau_u, tau_v, tau_w, tau_r],
            saturated_mask: mask,
            safe_hold: self.hold.is_some(),
            transition,
            refs_used: target,
            yaw_error_deg: yaw_err_deg,
            current_ned_mps: self
                .observer
                .as_ref()
                .map_or([0.0, 0.0], CurrentObserver::current_ned_mps),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use netinspect_config::Config;
    use shared_types::angle::wrap_2pi;

    fn cfg() -> Config {
        Config::default_config().unwrap()
    }

    /// Axis models of Eq. 3.20 integrated finely, controller sampled at 10 Hz
    /// with zero-order hold.
    #[derive(Default, Clone, Copy)]
    struct Axes {
        psi: f64,
        r: f64,
        u: f64,
        v: f64,
        z: f64,
        w: f64,
    }

    fn simulate(
        refs: impl Fn(f64) -> RefInput,
        init: Axes,
        t_end: f64,
        cc: &ControlConfig,
    ) -> Vec<(f64, Axes, ControlOutput)> {
        let c = cfg();
        let v = &c.vehicle;
        let (m_u, m_v, m_r, m_w) = (
            v.mass_kg - v.x_udot_kg,
            v.mass_kg - v.y_vdot_kg,
            v.inertia_z_kgm2 - v.n_rdot_kgm2,
            v.mass_kg - v.z_wdot_kg,
        );
        let mut il = InnerLoops::new(cc, v, 0.1).unwrap();
        let mut s = init;
        let mut out = vec![];
        let h = 0.001;
        let n = (t_end / 0.1).round() as usize;
        for k in 0..n {
            let t = k as f64 * 0.1;
            let nav = NavInput {
                yaw_rad: wrap_2pi(s.psi),
                r_radps: s.r,
                u_mps: s.u,
                v_mps: s.v,
                w_mps: s.w,
                z_m: s.z,
                gap_before: false,
            };
            let r = refs(t);
            let o = il.step(&nav, Some(&r), 0.0, 0.1).unwrap();
            for _ in 0..100 {
                let du = -v.x_u_kgps - v.x_uu_kgpm * s.u.abs();
                let dv = -v.y_v_kgps - v.y_vv_kgpm * s.v.abs();
                let dr = -v.n_r_kgmps - v.n_rr_kgm * s.r.abs();
                let dw = -v.z_w_kgps - v.z_ww_kgpm * s.w.abs();
                // Eq. 3.20 (cross terms dropped as the thesis does)
                s.u += h * (o.tau[0] + m_v * s.v * s.r - du * s.u) / m_u;
                s.v += h * (o.tau[1] - dv * s.v) / m_v;
                s.r += h * (o.tau[3] - dr * s.r) / m_r;
                s.psi += h * s.r;
                s.w += h * (o.tau[2] - dw * s.w) / m_w;
                s.z += h * s.w;
            }
            out.push((t + 0.1, s, o));
        }
        out
    }

    fn refs0() -> RefInput {
        RefInput {
            surge_mps: 0.0,
            sway_mps: 0.0,
            yaw_rad: 0.0,
            depth_m: 2.0,
            ..RefInput::default()
        }
    }

    /// [`refs0`] changed by `edit`.
    fn refs0_with(edit: fn(&mut RefInput)) -> RefInput {
        let mut r = refs0();
        edit(&mut r);
        r
    }

    fn init() -> Axes {
        Axes {
            z: 2.0,
            ..Axes::default()
        }
    }

    /// (overshoot fraction of the step, time to stay within 2 %).
    fn step_metrics(tr: &[(f64, f64)], x0: f64, x1: f64) -> (f64, f64) {
        let step = x1 - x0;
        let over = tr
            .iter()
            .map(|(_, x)| (x - x1) / step)
            .fold(f64::NEG_INFINITY, f64::max)
            .max(0.0);
        let mut settle = 0.0;
        for (t, x) in tr {
            if ((x - x1) / step).abs() > 0.02 {
                settle = *t;
            }
        }
        (over, settle)
    }

    /// The step `from_to` of the axis `x` under the constant references `r`,
    /// from [`init`] for `t_end` s: (overshoot fraction, settle time, final
    /// value), printed as `what`.
    fn step_of(
        r: RefInput,
        t_end: f64,
        x: fn(&Axes) -> f64,
        from_to: (f64, f64),
        what: &str,
    ) -> (f64, f64, f64) {
        let tr = simulate(|_| r, init(), t_end, &cfg().control);
        let xs: Vec<(f64, f64)> = tr.iter().map(|(t, s, _)| (*t, x(s))).collect();
        let (over, settle) = step_metrics(&xs, from_to.0, from_to.1);
        eprintln!(
            "{what}: overshoot {:.2} %, settle(2%) {settle:.1} s",
            over * 100.0
        );
        (over, settle, xs.last().map_or(f64::NAN, |p| p.1))
    }

    #[test]
    fn yaw_step_without_overshoot() {
        let cc = cfg().control;
        for deg in [30.0, 90.0] {
            let tr = simulate(
                |_| RefInput {
                    yaw_rad: f64::to_radians(deg),
                    ..refs0()
                },
                init(),
                30.0,
                &cc,
            );
            let xs: Vec<(f64, f64)> = tr
                .iter()
                .map(|(t, s, _)| (*t, s.psi.to_degrees()))
                .collect();
            let (over, settle) = step_metrics(&xs, 0.0, deg);
            eprintln!(
                "yaw step {deg}°: overshoot {:.3} %, settle(2%) {settle:.1} s",
                over * 100.0
            );
            assert!(over < 0.01, "overshoot {over}");
            assert!(settle < 10.0, "settle {settle}");
        }
    }

    #[test]
    fn yaw_wrap_takes_short_way() {
        let cc = cfg().control;
        // from 350° to 10°: must pass through 0/360, never below 350°
        let tr = simulate(
            |_| RefInput {
                yaw_rad: 10f64.to_radians(),
                ..refs0()
            },
            Axes {
                psi: 350f64.to_radians(),
                ..init()
            },
            20.0,
            &cc,
        );
        assert!(tr.iter().all(|(_, s, _)| s.psi.to_degrees() > 349.9));
        let last = tr.last().unwrap().1.psi.to_degrees();
        assert!((last - 370.0).abs() < 0.5, "{last}");
        // first command turns positive
        assert!(tr[0].2.tau[3] > 0.0);
    }

    #[test]
    fn depth_step_small_overshoot() {
        let r = refs0_with(|r| r.depth_m = 3.0);
        let (over, _, last) = step_of(r, 60.0, |s| s.z, (2.0, 3.0), "depth step 2→3 m");
        assert!(over > 0.0 && over < 0.15, "overshoot {over}");
        assert!((last - 3.0).abs() < 0.02);
    }

    #[test]
    fn surge_and_sway_settle_in_seconds() {
        let r = refs0_with(|r| r.surge_mps = 0.2);
        let (over, settle, _) = step_of(r, 30.0, |s| s.u, (0.0, 0.2), "surge 0→0.2");
        assert!(over < 0.05 && settle < 6.0, "{over} {settle}");
        let r = refs0_with(|r| r.sway_mps = 0.4);
        let (over, settle, _) = step_of(r, 30.0, |s| s.v, (0.0, 0.4), "sway 0→0.4");
        assert!(over < 0.05 && settle < 6.0, "{over} {settle}");
    }

    #[test]
    fn errors_converge_for_positive_gains() {
        // Random-ish positive gains all converge (Eq. 5.6, 5.11, 5.17, 5.24).
        let mut cc = cfg().control;
        for scale in [0.5, 1.0, 2.0] {
            cc.surge.kp = 40.0 * scale;
            cc.sway.kp = 50.0 * scale;
            cc.yaw.kp = 0.16 * scale;
            cc.depth.kp = 20.0 * scale;
            let tr = simulate(
                |_| RefInput {
                    surge_mps: 0.3,
                    sway_mps: -0.2,
                    yaw_rad: 1.0,
                    depth_m: 2.5,
                    ..RefInput::default()
                },
                init(),
                80.0,
                &cc,
            );
            let s = tr.last().unwrap().1;
            assert!((s.u - 0.3).abs() < 0.01, "{scale}: u {}", s.u);
            assert!((s.v + 0.2).abs() < 0.01, "{scale}: v {}", s.v);
            assert!((s.psi - 1.0).abs() < 0.01, "{scale}: psi {}", s.psi);
            assert!((s.z - 2.5).abs() < 0.01, "{scale}: z {}", s.z);
        }
    }

    #[test]
    fn print_surge_law_would_be_unstable() {
        // The m_u-scaled Eq. 5.10: discrete pole 1 − K_P δt = −3.
        let kp: f64 = 40.0;
        assert!((1.0 - kp * 0.1).abs() > 1.0);
        // Ours: 1 − (K_P/m_u) δt inside the unit circle.
        let m_u = 11.5 + 27.08;
        assert!((1.0 - kp / m_u * 0.1).abs() < 1.0);
    }

    #[test]
    fn anti_windup_bounds_the_integrator() {
        let p = PidConfig {
            kp: 1.0,
            ki: 0.5,
            kd: 0.0,
            output_limit: 5.0,
        };
        let mut with = PidAxis::new(&p, 10.0);
        let mut without = PidAxis::new(&p, 0.0);
        for _ in 0..1000 {
            // plant stuck: constant error 20 (x above x_d) saturates low
            with.update(20.0, 0.0, 1.0, 0.0, 0.1);
            without.update(20.0, 0.0, 1.0, 0.0, 0.1);
        }
        assert!(without.integral() > 1900.0);
        // bounded where e + K_a e_p = 0 (a few times e/K_a ki…): small
        assert!(with.integral().abs() < 40.0, "{}", with.integral());
        // and the integral pulls the right way: it opposes the saturation,
        // so the output leaves the limit as soon as the error reverses sign.
        let (a, _) = with.update(-1.0, 0.0, 1.0, 0.0, 0.1);
        let (b, _) = without.update(-1.0, 0.0, 1.0, 0.0, 0.1);
        assert!(a > -5.0 && b == -5.0, "{a} {b}");
    }

    #[test]
    fn anti_windup_reduces_overshoot_after_saturation() {
        let mut cc = cfg().control;
        cc.depth.output_limit = 10.0;
        cc.depth.ki = 2.0;
        let run = |ka: f64| {
            let mut c2 = cc.clone();
            c2.anti_windup_ka = ka;
            let tr = simulate(
                |_| RefInput {
                    depth_m: 8.0,
                    ..refs0()
                },
                init(),
                120.0,
                &c2,
            );
            tr.iter()
                .map(|(_, s, _)| s.z)
                .fold(f64::NEG_INFINITY, f64::max)
                - 8.0
        };
        let with = run(10.0);
        let without = run(1e-12); // "0" means 1/period in config; use ~0
        eprintln!(
            "depth 2→8 m, limit 10 N: overshoot {with:.3} m with K_a, {without:.3} m without"
        );
        assert!(with < without);
    }

    #[test]
    fn safe_hold_on_stale_or_missing_refs() {
        let c = cfg();
        let mut il = InnerLoops::new(&c.control, &c.vehicle, 0.1).unwrap();
        let nav = NavInput {
            yaw_rad: 1.0,
            z_m: 3.0,
            ..NavInput::default()
        };
        let r = RefInput {
            surge_mps: 0.3,
            sway_mps: 0.2,
            yaw_rad: 2.0,
            depth_m: 4.0,
            ..RefInput::default()
        };
        let o = il.step(&nav, Some(&r), 0.1, 0.1).unwrap();
        assert!(!o.safe_hold && o.transition.is_none());
        let o = il.step(&nav, Some(&r), 0.6, 0.1).unwrap();
        assert!(o.safe_hold);
        assert_eq!(o.transition, Some(HoldTransition::Entered));
        assert_eq!(o.refs_used.surge_mps, 0.0);
        assert_eq!(o.refs_used.sway_mps, 0.0);
        assert_eq!(o.refs_used.depth_m, 3.0);
        assert_eq!(o.refs_used.yaw_rad, 1.0);
        // captured at entry: a later nav change does not move the hold point
        let nav2 = NavInput {
            yaw_rad: 1.5,
            z_m: 3.5,
            ..nav
        };
        let o = il.step(&nav2, None, 0.0, 0.1).unwrap();
        assert!(o.safe_hold && o.transition.is_none());
        assert_eq!(o.refs_used.depth_m, 3.0);
        let bad = RefInput {
            surge_mps: f64::NAN,
            ..r
        };
        assert!(il.step(&nav2, Some(&bad), 0.0, 0.1).unwrap().safe_hold);
        let o = il.step(&nav2, Some(&r), 0.0, 0.1).unwrap();
        assert!(!o.safe_hold);
        assert_eq!(o.transition, Some(HoldTransition::Exited));
        assert!(il
            .step(
                &NavInput {
                    z_m: f64::NAN,
                    ..nav
                },
                Some(&r),
                0.0,
                0.1
            )
            .is_err());
    }
}

#[cfg(test)]
mod with_plant {
    //! The inner loops on the full coupled plant (Eq. 3.14 with allocation
    //! and saturation), 100 Hz RK4, control at 10 Hz.
    use super::*;
    use netinspect_config::Config;
    use netinspect_plant::Plant;
    use shared_types::angle::wrap_2pi;

    /// What navigation reports of the plant's state.
    fn nav_of(plant: &Plant) -> NavInput {
        let s = plant.state();
        NavInput {
            yaw_rad: wrap_2pi(s.yaw_rad),
            r_radps: s.r_radps,
            u_mps: s.u_mps,
            v_mps: s.v_mps,
            w_mps: s.w_mps,
            z_m: s.z_m,
            gap_before: false,
        }
    }

    #[test]
    fn steps_on_the_full_plant() {
        let c = Config::default_config().unwrap();
        let mut plant = Plant::new(&c.vehicle, &c.thrusters, &c.environment).unwrap();
        let mut il = InnerLoops::new(&c.control, &c.vehicle, 0.1).unwrap();
        let refs = RefInput {
            surge_mps: 0.2,
            sway_mps: 0.0,
            yaw_rad: 30f64.to_radians(),
            depth_m: 3.0,
            ..RefInput::default()
        };
        let (mut max_yaw, mut max_z, mut max_u) = (f64::MIN, f64::MIN, f64::MIN);
        for _ in 0..600 {
            let nav = nav_of(&plant);
            let o = il.step(&nav, Some(&refs), 0.0, 0.1).unwrap();
            plant.set_command(o.tau).unwrap();
            plant.advance(0.1, 0.01).unwrap();
            let s = plant.state();
            max_yaw = max_yaw.max(s.yaw_rad.to_degrees());
            max_z = max_z.max(s.z_m);
            max_u = max_u.max(s.u_mps);
        }
        let s = plant.state();
        eprintln!(
            "full plant: yaw max {max_yaw:.2}° (ref 30), z max {max_z:.3} (ref 3), u max {max_u:.3} (ref 0.2); final yaw {:.2}°, u {:.3}, v {:.4}, z {:.3}",
            s.yaw_rad.to_degrees(),
            s.u_mps,
            s.v_mps,
            s.z_m
        );
        assert!(max_yaw < 30.3);
        assert!((s.yaw_rad.to_degrees() - 30.0).abs() < 0.3);
        assert!((s.u_mps - 0.2).abs() < 0.01);
        assert!(s.v_mps.abs() < 0.01);
        assert!((s.z_m - 3.0).abs() < 0.02);
        assert!(max_z < 3.15 && max_u < 0.21);
    }

    /// Circling sideways at 0.5 m/s in a (0, 0.1) m/s current on the full
    /// plant, yaw following a ramp as when encircling (T8's speeds). Returns
    /// (sway RMSE after 60 s, current estimate).
    fn circle(current_ned_mps: [f64; 2], observer: bool) -> (f64, [f64; 2]) {
        let mut c = Config::default_config().unwrap();
        c.environment.current_ned_mps = current_ned_mps;
        c.control.current_observer.enabled = observer;
        let mut plant = Plant::new(&c.vehicle, &c.thrusters, &c.environment).unwrap();
        let mut il = InnerLoops::new(&c.control, &c.vehicle, 0.1).unwrap();
        let yaw_rate = 0.5 / 11.4; // 0.5 m/s on an 11.4 m circle
        let (mut se, mut n) = (0.0, 0);
        for k in 0..3000 {
            let t = f64::from(k) * 0.1;
            let s = plant.state();
            let nav = nav_of(&plant);
            if t >= 60.0 {
                se += (nav.v_mps - 0.5).powi(2);
                n += 1;
            }
            let refs = RefInput {
                surge_mps: 0.0,
                sway_mps: 0.5,
                yaw_rad: yaw_rate * t,
                depth_m: s.z_m,
                yaw_rate_radps: yaw_rate,
                ..RefInput::default()
            };
            let o = il.step(&nav, Some(&refs), 0.0, 0.1).unwrap();
            plant.set_command(o.tau).unwrap();
            plant.advance(0.1, 0.01).unwrap();
        }
        let est = il.observer.map_or([0.0; 2], |o| o.current_ned_mps());
        ((se / f64::from(n)).sqrt(), est)
    }

    #[test]
    fn current_observer_finds_the_current_and_cuts_the_sway_error() {
        let (off, _) = circle([0.0, 0.1], false);
        let (on, est) = circle([0.0, 0.1], true);
        eprintln!(
            "sway RMSE in current: observer off {off:.4} m/s, on {on:.4} m/s; estimate {est:?}"
        );
        assert!(
            est[0].abs() < 0.01 && (est[1] - 0.1).abs() < 0.01,
            "estimate {est:?}"
        );
        assert!(
            on < 0.25 * off,
            "sway RMSE with observer {on}, without {off}"
        );
    }

    /// Surge RMSE on the full plant following a trapezoid like guidance's
    /// approach profile: ramp to 0.7 m/s at 0.5 m/s², cruise, brake at
    /// 0.1 m/s² to 0, with or without the m_u·u̇_d feed-forward.
    fn trapezoid_surge_rmse(feed_forward: bool) -> f64 {
        let c = Config::default_config().unwrap();
        let mut plant = Plant::new(&c.vehicle, &c.thrusters, &c.environment).unwrap();
        let mut il = InnerLoops::new(&c.control, &c.vehicle, 0.1).unwrap();
        let u_d = |t: f64| (0.5 * t).clamp(0.0, 0.7).min((0.1 * (20.0 - t)).max(0.0));
        let (mut se, mut n) = (0.0, 0);
        for k in 0..300 {
            let t = f64::from(k) * 0.1;
            let nav = nav_of(&plant);
            se += (nav.u_mps - u_d(t)).powi(2);
            n += 1;
            // u̇_d over the step that ends at t, as guidance publishes it.
            let a = if feed_forward {
                (u_d(t) - u_d(t - 0.1)) / 0.1
            } else {
                0.0
            };
            let refs = RefInput {
                surge_mps: u_d(t),
                sway_mps: 0.0,
                yaw_rad: 0.0,
                depth_m: plant.state().z_m,
                surge_accel_mps2: a,
                ..RefInput::default()
            };
            let o = il.step(&nav, Some(&refs), 0.0, 0.1).unwrap();
            plant.set_command(o.tau).unwrap();
            plant.advance(0.1, 0.01).unwrap();
        }
        (se / f64::from(n)).sqrt()
    }

    #[test]
    fn surge_acceleration_feed_forward_cuts_the_ramp_error() {
        let off = trapezoid_surge_rmse(false);
        let on = trapezoid_surge_rmse(true);
        eprintln!("surge RMSE on the approach trapezoid: ff off {off:.4} m/s, on {on:.4} m/s");
        assert!(on < 0.5 * off, "with feed-forward {on}, without {off}");
    }

    #[test]
    fn current_observer_stays_near_zero_without_current() {
        let (off, _) = circle([0.0, 0.0], false);
        let (on, est) = circle([0.0, 0.0], true);
        eprintln!("sway RMSE without current: observer off {off:.4} m/s, on {on:.4} m/s; estimate {est:?}");
        assert!(est[0].hypot(est[1]) < 0.01, "estimate {est:?}");
        assert!(on <= off + 0.002, "observer on {on}, off {off}");
    }
}
