//! netinspect-plant: BlueROV2 Heavy dynamics of Section 3.4 (3-DOF horizontal
//! plus decoupled heave), constant irrotational current, thruster allocation
//! and saturation, navigation output and ground truth. Pure library: the
//! iceoryx2 wiring lives elsewhere.
//!
//! # State and the current (Eq. 3.14, 6.15)
//!
//! The integrated state is `[x, y, z, ψ, u_r, v_r, w, r]`: NED position,
//! continuous yaw, the body components of the velocity RELATIVE TO THE WATER
//! and the heave and yaw rates. The over-ground body velocity is
//! `u = u_r + u_c`, `v = v_r + v_c` with the current's body components
//! `u_c = V_N cos ψ + V_E sin ψ`, `v_c = −V_N sin ψ + V_E cos ψ` (Eq. 6.15).
//!
//! Why integrating ν_r with Eq. 3.14 is right although ν_c rotates with the
//! body: for a constant irrotational current, `ν̇_c = −S(ω) ν_c`
//! (`u̇_c = r v_c`, `v̇_c = −r u_c`), and with the rigid-body Coriolis matrix
//! written independently of the linear velocity (Fossen 2011, Property 8.1)
//! `M_RB ν̇ + C_RB(ν) ν = M_RB ν̇_r + C_RB(ν_r) ν_r`. The whole left-hand side
//! of Eq. 3.11 is therefore a function of ν_r alone, which is exactly Eq. 3.14;
//! its "u̇_r" is the time derivative of the body components of the relative
//! velocity. The over-ground acceleration, if wanted, is
//! `u̇ = u̇_r + r v_c`, `v̇ = v̇_r − r u_c`. Kinematics (Eq. 3.12) use the
//! over-ground u, v, so `ẋ = u_r cos ψ − v_r sin ψ + V_N` etc.
//!
//! # Departures from the print (each commented at the code too)
//! - Eq. 3.13/3.14 write ü, v̈; the physics is u̇, v̇ (first derivatives).
//! - Eq. 3.18 writes d_u in every line; the sway, yaw lines use d_v, d_r.
//! - Eq. 3.15 writes m_w = m − Z_w; the added mass is Z_ẇ: m_w = m − Z_ẇ.
//!
//! # Thrusters (Eq. 3.16–3.17)
//! Order and geometry (moment arms from `thrusters.*_arm_m`, all at the CG
//! height, z arm 0, so horizontal thrusters give no roll/pitch moment):
//!
//! | i | place | position (x, y) | positive force along |
//! |---|-------|-----------------|----------------------|
//! | 0 | horizontal front-right | (+x_h, +y_h) | (cos45°, −sin45°, 0) |
//! | 1 | horizontal front-left  | (+x_h, −y_h) | (cos45°, +sin45°, 0) |
//! | 2 | horizontal rear-right  | (−x_h, +y_h) | (cos45°, +sin45°, 0) |
//! | 3 | horizontal rear-left   | (−x_h, −y_h) | (cos45°, −sin45°, 0) |
//! | 4 | vertical front-right   | (+x_v, +y_v) | (0, 0, +1) (down)   |
//! | 5 | vertical front-left    | (+x_v, −y_v) | (0, 0, +1)           |
//! | 6 | vertical rear-right    | (−x_v, +y_v) | (0, 0, +1)           |
//! | 7 | vertical rear-left     | (−x_v, −y_v) | (0, 0, +1)           |
//!
//! A positive thruster force is the "forward" blade direction, limited to
//! `max_forward_n`; a negative one to `−max_reverse_n`. Allocation is
//! `f = T⁺ [τ_u, τ_v, τ_w, 0, 0, τ_r]ᵀ` (roll and pitch moments demanded
//! zero), then per-thruster saturation, then `τ_achieved = T f_sat`.

pub mod process;
pub mod sitl;

use nalgebra::{DMatrix, DVector};
use netinspect_config::{EnvironmentConfig, NavConfig, ThrusterConfig, VehicleConfig};
use rand::Rng;
use shared_types::angle::wrap_2pi;
use shared_types::{GroundTruth, NavState, N_THRUSTERS};
use std::f64::consts::{FRAC_1_SQRT_2, PI};

/// Errors of the plant.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlantError {
    /// A command component was NaN or infinite; the last valid command is kept.
    #[error("non-finite force command component {index} ({value}); last valid command kept")]
    NonFiniteCommand {
        /// Index in [τ_u, τ_v, τ_w, τ_r].
        index: usize,
        /// The value rejected.
        value: f64,
    },
    /// The integration step is not a positive finite number.
    #[error("invalid integration step {0} s")]
    InvalidStep(f64),
    /// A parameter makes the model meaningless (non-positive mass, …).
    #[error("invalid plant parameter: {0}")]
    InvalidParameter(String),
    /// The configuration matrix could not be pseudo-inverted.
    #[error("thruster allocation: {0}")]
    Allocation(String),
}

/// Over-ground vehicle state (what a perfect navigation filter would give).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleState {
    /// North, m.
    pub x_m: f64,
    /// East, m.
    pub y_m: f64,
    /// Down (depth), m.
    pub z_m: f64,
    /// Yaw, rad, continuous (not wrapped).
    pub yaw_rad: f64,
    /// Surge over ground, m/s.
    pub u_mps: f64,
    /// Sway over ground, m/s (positive to starboard).
    pub v_mps: f64,
    /// Heave, m/s (positive down).
    pub w_mps: f64,
    /// Yaw rate, rad/s.
    pub r_radps: f64,
}

/// Coefficients of Eq. 3.13–3.15 derived from Table 3.2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    /// m_u = m − X_u̇, kg.
    pub m_u: f64,
    /// m_v = m − Y_v̇, kg.
    pub m_v: f64,
    /// m_w = m − Z_ẇ, kg (print: "m − Z_w", a slip).
    pub m_w: f64,
    /// m_r = I_z − N_ṙ, kg m².
    pub m_r: f64,
    /// m_uv = m_u − m_v, kg.
    pub m_uv: f64,
    /// −X_u, kg/s.
    pub du_lin: f64,
    /// −X_|u|u, kg/m.
    pub du_quad: f64,
    /// −Y_v, kg/s.
    pub dv_lin: f64,
    /// −Y_|v|v, kg/m.
    pub dv_quad: f64,
    /// −Z_w, kg/s.
    pub dw_lin: f64,
    /// −Z_|w|w, kg/m.
    pub dw_quad: f64,
    /// −N_r, kg m²/s.
    pub dr_lin: f64,
    /// −N_|r|r, kg m².
    pub dr_quad: f64,
}

impl Coefficients {
    /// From Table 3.2 values.
    pub fn from_config(v: &VehicleConfig) -> Self {
        let m_u = v.mass_kg - v.x_udot_kg;
        let m_v = v.mass_kg - v.y_vdot_kg;
        Coefficients {
            m_u,
            m_v,
            // Eq. 3.15 prints m_w = m − Z_w; the added-mass term is Z_ẇ.
            m_w: v.mass_kg - v.z_wdot_kg,
            m_r: v.inertia_z_kgm2 - v.n_rdot_kgm2,
            m_uv: m_u - m_v,
            du_lin: -v.x_u_kgps,
            du_quad: -v.x_uu_kgpm,
            dv_lin: -v.y_v_kgps,
            dv_quad: -v.y_vv_kgpm,
            dw_lin: -v.z_w_kgps,
            dw_quad: -v.z_ww_kgpm,
            dr_lin: -v.n_r_kgmps,
            dr_quad: -v.n_rr_kgm,
        }
    }
    /// d_u = −X_u − X_|u|u |u| (Eq. 3.13; with u_r under current, Eq. 3.14).
    pub fn d_u(&self, u: f64) -> f64 {
        self.du_lin + self.du_quad * u.abs()
    }
    /// d_v = −Y_v − Y_|v|v |v|.
    pub fn d_v(&self, v: f64) -> f64 {
        self.dv_lin + self.dv_quad * v.abs()
    }
    /// d_w = −Z_w − Z_|w|w |w| (Eq. 3.15).
    pub fn d_w(&self, w: f64) -> f64 {
        self.dw_lin + self.dw_quad * w.abs()
    }
    /// d_r = −N_r − N_|r|r |r|.
    pub fn d_r(&self, r: f64) -> f64 {
        self.dr_lin + self.dr_quad * r.abs()
    }
}

/// Result of one allocation (Eq. 3.17 plus saturation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Allocation {
    /// Unsaturated thruster forces f = T⁺τ, N.
    pub force_unsat_n: [f64; N_THRUSTERS],
    /// Saturated thruster forces, N.
    pub force_n: [f64; N_THRUSTERS],
    /// RPM-equivalent, sign(f)·max_rpm·sqrt(|f|/f_max).
    pub rpm: [f64; N_THRUSTERS],
    /// Bit i set when thruster i saturated.
    pub saturated_mask: u32,
    /// Achieved [τ_u, τ_v, τ_w, τ_r] = rows (X, Y, Z, N) of T f_sat.
    pub tau_achieved: [f64; 4],
    /// Achieved roll and pitch moments (zero unless saturation unbalances), N m.
    pub roll_pitch_moment_nm: [f64; 2],
}

/// Thruster configuration matrix and its pseudo-inverse.
#[derive(Debug, Clone)]
pub struct ThrusterAllocator {
    t: DMatrix<f64>,
    t_pinv: DMatrix<f64>,
    max_forward_n: f64,
    max_reverse_n: f64,
    max_rpm: f64,
}

impl ThrusterAllocator {
    /// Builds T (6 × 8, Eq. 3.16–3.17) and T⁺.
    pub fn new(c: &ThrusterConfig) -> Result<Self, PlantError> {
        for (name, v) in [
            ("max_forward_n", c.max_forward_n),
            ("max_reverse_n", c.max_reverse_n),
            ("max_rpm", c.max_rpm),
            ("horizontal_arm_m[0]", c.horizontal_arm_m[0]),
            ("horizontal_arm_m[1]", c.horizontal_arm_m[1]),
            ("vertical_arm_m[0]", c.vertical_arm_m[0]),
            ("vertical_arm_m[1]", c.vertical_arm_m[1]),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(PlantError::InvalidParameter(format!(
                    "thrusters.{name} = {v}"
                )));
            }
        }
        let [xh, yh] = c.horizontal_arm_m;
        let [xv, yv] = c.vertical_arm_m;
        let k = FRAC_1_SQRT_2;
        // (position, direction) per thruster, table in the crate docs.
        let geo: [([f64; 3], [f64; 3]); N_THRUSTERS] = [
            ([xh, yh, 0.0], [k, -k, 0.0]),
            ([xh, -yh, 0.0], [k, k, 0.0]),
            ([-xh, yh, 0.0], [k, k, 0.0]),
            ([-xh, -yh, 0.0], [k, -k, 0.0]),
            ([xv, yv, 0.0], [0.0, 0.0, 1.0]),
            ([xv, -yv, 0.0], [0.0, 0.0, 1.0]),
            ([-xv, yv, 0.0], [0.0, 0.0, 1.0]),
            ([-xv, -yv, 0.0], [0.0, 0.0, 1.0]),
        ];
        let mut t = DMatrix::<f64>::zeros(6, N_THRUSTERS);
        for (i, (l, f)) in geo.iter().enumerate() {
            // Eq. 3.16: τ_i = [f; l × f] per unit force.
            t[(0, i)] = f[0];
            t[(1, i)] = f[1];
            t[(2, i)] = f[2];
            t[(3, i)] = f[2] * l[1] - f[1] * l[2];
            t[(4, i)] = f[0] * l[2] - f[2] * l[0];
            t[(5, i)] = f[1] * l[0] - f[0] * l[1];
        }
        let t_pinv = t
            .clone()
            .pseudo_inverse(1e-12)
            .map_err(|e| PlantError::Allocation(e.to_string()))?;
        Ok(ThrusterAllocator {
            t,
            t_pinv,
            max_forward_n: c.max_forward_n,
            max_reverse_n: c.max_reverse_n,
            max_rpm: c.max_rpm,
        })
    }

    /// The configuration matrix T (rows X, Y, Z, K, M, N).
    pub fn matrix(&self) -> &DMatrix<f64> {
        &self.t
    }

    /// Allocates [τ_u, τ_v, τ_w, τ_r] demanding zero roll and pitch moments.
    pub fn allocate(&self, tau: [f64; 4]) -> Allocation {
        let tau6 = DVector::from_column_slice(&[tau[0], tau[1], tau[2], 0.0, 0.0, tau[3]]);
        let f = &self.t_pinv * tau6;
        let mut forces = [0.0; N_THRUSTERS];
        for (i, fi) in forces.iter_mut().enumerate() {
            *fi = f[i];
        }
        self.of_forces(forces)
    }

    /// The thrusters driven at forces `f` (N, each saturated at its
    /// limits): what they achieve. The ArduSub-like simulator drives them
    /// so, from its mixer's PWM through the T200 curve.
    pub fn of_forces(&self, f: [f64; N_THRUSTERS]) -> Allocation {
        let mut a = Allocation::default();
        for (i, &fi) in f.iter().enumerate() {
            a.force_unsat_n[i] = fi;
            let fs = fi.clamp(-self.max_reverse_n, self.max_forward_n);
            if fs != fi {
                a.saturated_mask |= 1 << i;
            }
            a.force_n[i] = fs;
            let fmax = if fs >= 0.0 {
                self.max_forward_n
            } else {
                self.max_reverse_n
            };
            a.rpm[i] = fs.signum() * self.max_rpm * (fs.abs() / fmax).sqrt();
            if fs == 0.0 {
                a.rpm[i] = 0.0;
            }
        }
        let fsat = DVector::from_column_slice(&a.force_n);
        let ach = &self.t * fsat;
        a.tau_achieved = [ach[0], ach[1], ach[2], ach[5]];
        a.roll_pitch_moment_nm = [ach[3], ach[4]];
        a
    }
}

/// Integrated state `[x, y, z, ψ, u_r, v_r, w, r]`.
type State = [f64; 8];

/// The simulated vehicle.
#[derive(Debug, Clone)]
pub struct Plant {
    c: Coefficients,
    alloc: ThrusterAllocator,
    current_ned_mps: [f64; 2],
    s: State,
    tau_commanded: [f64; 4],
    last: Allocation,
    rejected: u32,
    time_s: f64,
}

impl Plant {
    /// A vehicle at rest over ground at the configured initial pose.
    pub fn new(
        vehicle: &VehicleConfig,
        thrusters: &ThrusterConfig,
        environment: &EnvironmentConfig,
    ) -> Result<Self, PlantError> {
        let c = Coefficients::from_config(vehicle);
        for (name, m) in [
            ("m_u", c.m_u),
            ("m_v", c.m_v),
            ("m_w", c.m_w),
            ("m_r", c.m_r),
        ] {
            if !(m.is_finite() && m > 0.0) {
                return Err(PlantError::InvalidParameter(format!("{name} = {m}")));
            }
        }
        let cur = environment.current_ned_mps;
        let p = environment.initial_position_ned_m;
        if !cur.iter().chain(p.iter()).all(|v| v.is_finite())
            || !environment.initial_yaw_deg.is_finite()
        {
            return Err(PlantError::InvalidParameter(
                "non-finite environment value".into(),
            ));
        }
        let alloc = ThrusterAllocator::new(thrusters)?;
        let mut plant = Plant {
            c,
            alloc,
            current_ned_mps: cur,
            s: [0.0; 8],
            tau_commanded: [0.0; 4],
            last: Allocation::default(),
            rejected: 0,
            time_s: 0.0,
        };
        plant.last = plant.alloc.allocate([0.0; 4]);
        plant.set_state(&VehicleState {
            x_m: p[0],
            y_m: p[1],
            z_m: p[2],
            yaw_rad: environment.initial_yaw_deg.to_radians(),
            ..VehicleState::default()
        });
        Ok(plant)
    }

    /// Sets the over-ground state (relative velocities follow from the current).
    pub fn set_state(&mut self, st: &VehicleState) {
        let [uc, vc] = self.current_body(st.yaw_rad);
        self.s = [
            st.x_m,
            st.y_m,
            st.z_m,
            st.yaw_rad,
            st.u_mps - uc,
            st.v_mps - vc,
            st.w_mps,
            st.r_radps,
        ];
    }

    /// Model coefficients.
    pub fn coefficients(&self) -> &Coefficients {
        &self.c
    }

    /// The allocator.
    pub fn allocator(&self) -> &ThrusterAllocator {
        &self.alloc
    }

    /// Simulated time integrated so far, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Current body components (u_c, v_c) for a yaw (Eq. 6.15).
    pub fn current_body(&self, yaw_rad: f64) -> [f64; 2] {
        let [vn, ve] = self.current_ned_mps;
        let (s, c) = yaw_rad.sin_cos();
        [vn * c + ve * s, -vn * s + ve * c]
    }

    /// Sets the commanded [τ_u, τ_v, τ_w, τ_r]. A NaN or infinite component
    /// rejects the whole command: the last valid one stays, the rejection is
    /// counted.
    pub fn set_command(&mut self, tau: [f64; 4]) -> Result<(), PlantError> {
        if let Some((index, &value)) = tau.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            self.rejected = self.rejected.saturating_add(1);
            return Err(PlantError::NonFiniteCommand { index, value });
        }
        self.tau_commanded = tau;
        self.last = self.alloc.allocate(tau);
        Ok(())
    }

    /// Drives the thrusters at forces `f` (N, plant thruster order) instead
    /// of allocating a commanded τ: the ArduSub-like simulator's path. A
    /// non-finite force is rejected (the last forces kept).
    pub fn set_thruster_forces(&mut self, f: [f64; N_THRUSTERS]) -> Result<(), PlantError> {
        if let Some((index, &value)) = f.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            self.rejected = self.rejected.saturating_add(1);
            return Err(PlantError::NonFiniteCommand { index, value });
        }
        self.last = self.alloc.of_forces(f);
        self.tau_commanded = self.last.tau_achieved;
        Ok(())
    }

    /// Count of rejected commands.
    pub fn rejected_commands(&self) -> u32 {
        self.rejected
    }

    /// Last allocation (thruster forces, saturation, achieved τ).
    pub fn allocation(&self) -> &Allocation {
        &self.last
    }

    /// Eq. 3.12, 3.14, 3.15 (as Eq. 3.18 with the print's slips fixed).
    fn deriv(&self, s: &State, tau: &[f64; 4]) -> State {
        let [_, _, _, psi, ur, vr, w, r] = *s;
        let c = &self.c;
        let [vn, ve] = self.current_ned_mps;
        let (sp, cp) = psi.sin_cos();
        // Eq. 3.12 with u = u_r + u_c, v = v_r + v_c; R(ψ)ν_c = V_c in {U}.
        let xd = ur * cp - vr * sp + vn;
        let yd = ur * sp + vr * cp + ve;
        // Eq. 3.14 (print: ü_r, v̈_r — first derivatives meant). Eq. 3.18
        // prints d_u in every line; sway uses d_v(v_r), yaw d_r(r).
        let urd = (tau[0] + c.m_v * vr * r - c.d_u(ur) * ur) / c.m_u;
        let vrd = (tau[1] - c.m_u * ur * r - c.d_v(vr) * vr) / c.m_v;
        let rd = (tau[3] + c.m_uv * ur * vr - c.d_r(r) * r) / c.m_r;
        // Eq. 3.15, decoupled heave; no vertical current.
        let wd = (tau[2] - c.d_w(w) * w) / c.m_w;
        [xd, yd, w, r, urd, vrd, wd, rd]
    }

    /// Advances by `dt_s` with one RK4 step, the achieved τ held constant.
    pub fn step(&mut self, dt_s: f64) -> Result<(), PlantError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(PlantError::InvalidStep(dt_s));
        }
        let tau = self.last.tau_achieved;
        let s0 = self.s;
        let add = |a: &State, k: &State, h: f64| -> State {
            let mut o = *a;
            for i in 0..8 {
                o[i] += h * k[i];
            }
            o
        };
        let k1 = self.deriv(&s0, &tau);
        let k2 = self.deriv(&add(&s0, &k1, dt_s / 2.0), &tau);
        let k3 = self.deriv(&add(&s0, &k2, dt_s / 2.0), &tau);
        let k4 = self.deriv(&add(&s0, &k3, dt_s), &tau);
        for i in 0..8 {
            self.s[i] += dt_s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        self.time_s += dt_s;
        Ok(())
    }

    /// Advances by `duration_s` in steps of at most `max_step_s`.
    pub fn advance(&mut self, duration_s: f64, max_step_s: f64) -> Result<(), PlantError> {
        if !(max_step_s.is_finite() && max_step_s > 0.0) {
            return Err(PlantError::InvalidStep(max_step_s));
        }
        if !(duration_s.is_finite() && duration_s >= 0.0) {
            return Err(PlantError::InvalidStep(duration_s));
        }
        let n = (duration_s / max_step_s - 1e-9).ceil().max(0.0) as usize;
        if n > 0 {
            let h = duration_s / n as f64;
            for _ in 0..n {
                self.step(h)?;
            }
        }
        Ok(())
    }

    /// Velocity relative to the water (u_r, v_r, w_r).
    pub fn relative_velocity(&self) -> [f64; 3] {
        [self.s[4], self.s[5], self.s[6]]
    }

    /// Over-ground state.
    pub fn state(&self) -> VehicleState {
        let [x, y, z, psi, ur, vr, w, r] = self.s;
        let [uc, vc] = self.current_body(psi);
        VehicleState {
            x_m: x,
            y_m: y,
            z_m: z,
            yaw_rad: psi,
            u_mps: ur + uc,
            v_mps: vr + vc,
            w_mps: w,
            r_radps: r,
        }
    }

    /// Everything [`GroundTruth`] carries; the header is left default for the
    /// caller to fill.
    pub fn ground_truth(&self) -> GroundTruth {
        let st = self.state();
        GroundTruth {
            position_ned_m: [st.x_m, st.y_m, st.z_m],
            roll_pitch_yaw_rad: [0.0, 0.0, st.yaw_rad],
            body_velocity_mps: [st.u_mps, st.v_mps, st.w_mps],
            body_rate_radps: [0.0, 0.0, st.r_radps],
            body_velocity_rel_water_mps: self.relative_velocity(),
            current_body_mps: self.current_body(st.yaw_rad),
            current_ned_mps: self.current_ned_mps,
            tau_commanded: self.tau_commanded,
            tau_achieved: self.last.tau_achieved,
            thruster_force_n: self.last.force_n,
            thruster_rpm: self.last.rpm,
            thruster_saturated_mask: self.last.saturated_mask,
            rejected_commands: self.rejected,
            ..GroundTruth::default()
        }
    }

    /// Navigation output: yaw wrapped to [0, 2π) as FAROL's [0, 360)°
    /// (Section 6.1.5), optional white noise of `nav` drawn from the caller's
    /// seeded RNG (no draw at all when every σ is 0). Header left default.
    pub fn nav_state<R: Rng + ?Sized>(&self, nav: &NavConfig, rng: &mut R) -> NavState {
        let st = self.state();
        let mut pos = [st.x_m, st.y_m, st.z_m];
        let mut vel = [st.u_mps, st.v_mps, st.w_mps];
        let mut yaw = st.yaw_rad;
        if nav.position_noise_m > 0.0 {
            for p in &mut pos {
                *p += nav.position_noise_m * gaussian(rng);
            }
        }
        if nav.velocity_noise_mps > 0.0 {
            for v in &mut vel {
                *v += nav.velocity_noise_mps * gaussian(rng);
            }
        }
        if nav.yaw_noise_deg > 0.0 {
            yaw += nav.yaw_noise_deg.to_radians() * gaussian(rng);
        }
        NavState {
            position_ned_m: pos,
            roll_pitch_yaw_rad: [0.0, 0.0, wrap_2pi(yaw)],
            body_velocity_mps: vel,
            body_rate_radps: [0.0, 0.0, st.r_radps],
            depth_m: pos[2],
            ..NavState::default()
        }
    }
}

/// Navigation drift (issue 15): random-walk biases on the horizontal
/// position (north and east, each σ_p m/√s) and on the yaw (σ_ψ rad/√s) of
/// NavState, as a dead-reckoning filter drifts. The biases start at 0 and
/// are integrated at the nav period: `b += σ √Δt · N(0, 1)`, so after t
/// seconds each has standard deviation σ √t. Its own generator, seeded from
/// the mission seed, keeps the white noise's draws unchanged; with both σ at
/// 0 nothing is drawn and the NavState is untouched.
#[derive(Debug, Clone)]
pub struct NavDrift {
    position_sigma_m_per_sqrt_s: f64,
    yaw_sigma_rad_per_sqrt_s: f64,
    bias_ned_m: [f64; 2],
    yaw_bias_rad: f64,
    rng: rand_chacha::ChaCha8Rng,
    draws: u64,
}

impl NavDrift {
    /// XORed into the mission seed ("navdrift").
    const SEED_TAG: u64 = 0x6e61_7664_7269_6674;

    /// From `[nav]`; `seed` is `mission.seed`.
    pub fn new(nav: &NavConfig, seed: u64) -> Self {
        use rand::SeedableRng;
        Self {
            position_sigma_m_per_sqrt_s: nav.position_drift_m_per_sqrt_s,
            yaw_sigma_rad_per_sqrt_s: nav.yaw_drift_deg_per_sqrt_s.to_radians(),
            bias_ned_m: [0.0; 2],
            yaw_bias_rad: 0.0,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ Self::SEED_TAG),
            draws: 0,
        }
    }

    /// True when either bias drifts.
    pub fn is_on(&self) -> bool {
        self.position_sigma_m_per_sqrt_s > 0.0 || self.yaw_sigma_rad_per_sqrt_s > 0.0
    }

    /// Integrates the biases over `dt_s` seconds (one nav period).
    pub fn advance(&mut self, dt_s: f64) {
        let sq = dt_s.max(0.0).sqrt();
        if self.position_sigma_m_per_sqrt_s > 0.0 {
            for b in &mut self.bias_ned_m {
                *b += self.position_sigma_m_per_sqrt_s * sq * gaussian(&mut self.rng);
                self.draws += 1;
            }
        }
        if self.yaw_sigma_rad_per_sqrt_s > 0.0 {
            self.yaw_bias_rad += self.yaw_sigma_rad_per_sqrt_s * sq * gaussian(&mut self.rng);
            self.draws += 1;
        }
    }

    /// Adds the biases to a NavState (yaw wrapped to [0, 2π) again); does
    /// nothing when off.
    pub fn apply(&self, nav: &mut NavState) {
        if !self.is_on() {
            return;
        }
        nav.position_ned_m[0] += self.bias_ned_m[0];
        nav.position_ned_m[1] += self.bias_ned_m[1];
        nav.roll_pitch_yaw_rad[2] = wrap_2pi(nav.roll_pitch_yaw_rad[2] + self.yaw_bias_rad);
    }

    /// Horizontal position bias now, north and east, m.
    pub fn bias_ned_m(&self) -> [f64; 2] {
        self.bias_ned_m
    }

    /// Yaw bias now, rad.
    pub fn yaw_bias_rad(&self) -> f64 {
        self.yaw_bias_rad
    }

    /// Gaussian samples drawn so far.
    pub fn draws(&self) -> u64 {
        self.draws
    }
}

/// Standard normal sample (Box–Muller), so no extra distribution crate.
fn gaussian<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use netinspect_config::Config;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::TAU;

    fn cfg() -> Config {
        Config::default_config().unwrap()
    }

    fn plant_with(current: [f64; 2]) -> Plant {
        let c = cfg();
        let mut env = c.environment.clone();
        env.current_ned_mps = current;
        Plant::new(&c.vehicle, &c.thrusters, &env).unwrap()
    }

    /// The plant in the current `current` after `t_s` s without thrust,
    /// from the origin at yaw `yaw_rad`, turning at `r_radps`.
    fn drifted(current: [f64; 2], yaw_rad: f64, r_radps: f64, t_s: f64) -> Plant {
        let mut p = plant_with(current);
        p.set_state(&VehicleState {
            yaw_rad,
            r_radps,
            ..VehicleState::default()
        });
        p.advance(t_s, 0.01).unwrap();
        p
    }

    /// The plant in still water after `t_s` s of the constant command `tau`.
    fn after_command(tau: [f64; 4], t_s: f64) -> Plant {
        let mut p = plant_with([0.0, 0.0]);
        p.set_command(tau).unwrap();
        p.advance(t_s, 0.01).unwrap();
        p
    }

    /// The speed at which the (non-positive) damping `quadratic`·x|x| +
    /// `linear`·x balances `force`.
    fn terminal_speed(quadratic: f64, linear: f64, force: f64) -> f64 {
        let (a, b) = (-quadratic, -linear);
        (-b + (b * b + 4.0 * a * force).sqrt()) / (2.0 * a)
    }

    #[test]
    fn coefficients_of_table_3_2() {
        let p = plant_with([0.0, 0.0]);
        let c = p.coefficients();
        assert!((c.m_u - 38.58).abs() < 1e-9);
        assert!((c.m_v - 37.45).abs() < 1e-9);
        assert!((c.m_w - 41.41).abs() < 1e-9);
        assert!((c.m_r - 1.245).abs() < 1e-9);
    }

    #[test]
    fn terminal_surge_speed_matches_closed_form() {
        let c = cfg();
        for f in [10.0, 20.0, 60.0] {
            let mut p = plant_with([0.0, 0.0]);
            p.set_command([f, 0.0, 0.0, 0.0]).unwrap();
            p.advance(60.0, 0.01).unwrap();
            // F = −X_u u − X_|u|u u²  ⇒  u = (X_u + sqrt(X_u² − 4 X_|u|u F)) / (−2 X_|u|u)
            let (a, b) = (-c.vehicle.x_uu_kgpm, -c.vehicle.x_u_kgps);
            let u_exp = (-b + (b * b + 4.0 * a * f).sqrt()) / (2.0 * a);
            let u = p.state().u_mps;
            assert!(
                (u - u_exp).abs() / u_exp < 0.01,
                "F={f}: u={u} expected {u_exp}"
            );
            let st = p.state();
            assert!(st.v_mps.abs() < 1e-9 && st.r_radps.abs() < 1e-9);
        }
    }

    #[test]
    fn released_vehicle_decays_monotonically() {
        let mut p = plant_with([0.0, 0.0]);
        p.set_state(&VehicleState {
            u_mps: 0.5,
            v_mps: -0.3,
            w_mps: 0.2,
            r_radps: 0.4,
            ..VehicleState::default()
        });
        let mut prev = p.state();
        for _ in 0..3000 {
            p.step(0.01).unwrap();
            let s = p.state();
            assert!(s.w_mps.abs() <= prev.w_mps.abs() + 1e-12);
            // |r| alone need not decrease (the Munk moment m_uv u v feeds it);
            // the coupled surge/sway/yaw kinetic energy does: the cross terms
            // of Eq. 3.13 do no work (m_v uvr − m_u uvr + m_uv uvr = 0).
            let c = p.coefficients();
            let e = |s: &VehicleState| {
                c.m_u * s.u_mps.powi(2) + c.m_v * s.v_mps.powi(2) + c.m_r * s.r_radps.powi(2)
            };
            assert!(e(&s) <= e(&prev) + 1e-12);
            prev = s;
        }
        assert!(prev.u_mps.abs() < 0.05 && prev.v_mps.abs() < 0.05);
    }

    #[test]
    fn pure_current_drifts_at_current_speed() {
        let mut p = drifted([0.0, 0.1], 0.7, 0.0, 200.0);
        let y0 = p.state().y_m;
        let x0 = p.state().x_m;
        p.advance(10.0, 0.01).unwrap();
        let st = p.state();
        assert!(((st.y_m - y0) / 10.0 - 0.1).abs() < 1e-3);
        assert!(((st.x_m - x0) / 10.0).abs() < 1e-3);
        let rel = p.relative_velocity();
        assert!(rel[0].abs() < 1e-3 && rel[1].abs() < 1e-3);
        let gt = p.ground_truth();
        // the yaw may have moved during the transient (Munk moment): Eq. 6.15 at the actual yaw
        let psi = gt.yaw_rad();
        let [uc, vc] = gt.current_body_mps;
        assert!((uc - 0.1 * psi.sin()).abs() < 1e-9 && (vc - 0.1 * psi.cos()).abs() < 1e-9);
        assert!((gt.body_velocity_mps[0] - uc).abs() < 1e-3);
    }

    #[test]
    fn rotating_in_current_keeps_ground_velocity_consistent() {
        // Spin in a current with no thrust: the relative velocity decays, the
        // vehicle drifts with the current whatever its yaw does.
        let mut p = drifted([0.1, 0.0], 0.0, 1.0, 300.0);
        let x0 = p.state().x_m;
        p.advance(10.0, 0.01).unwrap();
        assert!(((p.state().x_m - x0) / 10.0 - 0.1).abs() < 1e-3);
    }

    #[test]
    fn allocation_reproduces_unsaturated_tau() {
        let p = plant_with([0.0, 0.0]);
        let tau = [30.0, -20.0, 15.0, 5.0];
        let a = p.allocator().allocate(tau);
        assert_eq!(a.saturated_mask, 0);
        for (got, want) in a.tau_achieved.iter().zip(tau) {
            assert!((got - want).abs() < 1e-9, "{a:?}");
        }
        assert!(a.roll_pitch_moment_nm.iter().all(|m| m.abs() < 1e-9));
        // pure surge: the four horizontal thrusters share equally
        let a = p.allocator().allocate([40.0, 0.0, 0.0, 0.0]);
        for i in 0..4 {
            assert!((a.force_n[i] - 40.0 / (4.0 * FRAC_1_SQRT_2)).abs() < 1e-9);
        }
        assert!(a.force_n[4..].iter().all(|f| f.abs() < 1e-9));
        assert!(a.rpm[0] > 0.0 && a.rpm[0] < 3500.0);
    }

    #[test]
    fn saturation_is_reported() {
        let mut p = plant_with([0.0, 0.0]);
        p.set_command([500.0, 0.0, -300.0, 0.0]).unwrap();
        let gt = p.ground_truth();
        assert_eq!(gt.thruster_saturated_mask, 0xff);
        let fmax = cfg().thrusters.max_forward_n;
        let rmax = cfg().thrusters.max_reverse_n;
        assert!((gt.tau_achieved[0] - 4.0 * FRAC_1_SQRT_2 * fmax).abs() < 1e-9);
        assert!((gt.tau_achieved[2] + 4.0 * rmax).abs() < 1e-9);
        assert!((gt.thruster_rpm[0] - 3500.0).abs() < 1e-9);
        assert!(gt.thruster_rpm[4] < 0.0);
        assert_eq!(gt.tau_commanded, [500.0, 0.0, -300.0, 0.0]);
    }

    #[test]
    fn nan_command_rejected_last_kept() {
        let mut p = plant_with([0.0, 0.0]);
        p.set_command([10.0, 0.0, 0.0, 1.0]).unwrap();
        let e = p.set_command([f64::NAN, 0.0, 0.0, 0.0]).unwrap_err();
        assert!(matches!(e, PlantError::NonFiniteCommand { index: 0, .. }));
        assert!(p.set_command([0.0, 0.0, f64::INFINITY, 0.0]).is_err());
        assert_eq!(p.rejected_commands(), 2);
        let gt = p.ground_truth();
        assert_eq!(gt.tau_commanded, [10.0, 0.0, 0.0, 1.0]);
        assert_eq!(gt.rejected_commands, 2);
        assert!(p.step(f64::NAN).is_err());
        assert!(p.step(0.0).is_err());
    }

    #[test]
    fn heave_and_yaw_reach_terminal_speeds() {
        let v = cfg().vehicle;
        let heave = after_command([0.0, 0.0, 10.0, 0.0], 60.0).state();
        // Constant yaw moment: r reaches N = d_r r; yaw integrates r.
        let yaw = after_command([0.0, 0.0, 0.0, 2.0], 30.0).state();
        let cases = [
            ("heave", heave.w_mps, v.z_ww_kgpm, v.z_w_kgps, 10.0),
            ("yaw", yaw.r_radps, v.n_rr_kgm, v.n_r_kgmps, 2.0),
        ];
        for (axis, speed, quadratic, linear, force) in cases {
            let exp = terminal_speed(quadratic, linear, force);
            assert!((speed - exp).abs() / exp < 0.01, "{axis}: {speed} vs {exp}");
        }
        let w_exp = terminal_speed(v.z_ww_kgpm, v.z_w_kgps, 10.0);
        assert!(heave.z_m > 2.0 + 0.9 * 50.0 * w_exp);
    }

    #[test]
    fn nav_state_wraps_yaw_and_noise_is_seeded() {
        let c = cfg();
        let mut p = plant_with([0.0, 0.0]);
        p.set_state(&VehicleState {
            yaw_rad: -0.5,
            z_m: 3.0,
            ..VehicleState::default()
        });
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = p.nav_state(&c.nav, &mut rng);
        assert!((n.yaw_rad() - (TAU - 0.5)).abs() < 1e-12);
        assert_eq!(n.depth_m, 3.0);
        let mut noisy = c.nav.clone();
        noisy.position_noise_m = 0.1;
        noisy.yaw_noise_deg = 1.0;
        let a = p.nav_state(&noisy, &mut ChaCha8Rng::seed_from_u64(3));
        let b = p.nav_state(&noisy, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(a, b);
        assert_ne!(a.position_ned_m, [0.0, 0.0, 3.0]);
        assert!((0.0..TAU).contains(&a.yaw_rad()));
    }

    #[test]
    fn nav_drift_off_draws_nothing_and_changes_nothing() {
        let c = cfg();
        let mut d = NavDrift::new(&c.nav, 1);
        assert!(!d.is_on());
        let p = plant_with([0.0, 0.0]);
        let n0 = p.nav_state(&c.nav, &mut ChaCha8Rng::seed_from_u64(1));
        let mut n = n0;
        for _ in 0..100 {
            d.advance(0.1);
            d.apply(&mut n);
        }
        assert_eq!(d.draws(), 0);
        assert_eq!(n, n0);
        assert_eq!(d.bias_ned_m(), [0.0, 0.0]);
    }

    #[test]
    fn nav_drift_grows_as_sigma_sqrt_t_and_is_seeded() {
        let mut nav = cfg().nav;
        nav.position_drift_m_per_sqrt_s = 0.05;
        nav.yaw_drift_deg_per_sqrt_s = 0.2;
        // 400 seeds, 100 s at the 0.1 s nav period each: the spread of the
        // biases at 25 s and 100 s is σ√t within sampling error (~5 % at
        // n = 800 position samples, ~7 % at 400 yaw samples).
        let (mut p25, mut p100, mut y100) = (0.0, 0.0, 0.0);
        let seeds = 400u64;
        for seed in 0..seeds {
            let mut d = NavDrift::new(&nav, seed);
            for k in 1..=1000 {
                d.advance(0.1);
                if k == 250 {
                    p25 += d.bias_ned_m().iter().map(|b| b * b).sum::<f64>();
                }
            }
            p100 += d.bias_ned_m().iter().map(|b| b * b).sum::<f64>();
            y100 += d.yaw_bias_rad().powi(2);
            assert_eq!(d.draws(), 3000);
        }
        let rms25 = (p25 / (2 * seeds) as f64).sqrt();
        let rms100 = (p100 / (2 * seeds) as f64).sqrt();
        let yrms100 = (y100 / seeds as f64).sqrt().to_degrees();
        assert!(
            (rms25 / (0.05 * 25f64.sqrt()) - 1.0).abs() < 0.12,
            "{rms25}"
        );
        assert!((rms100 / (0.05 * 10.0) - 1.0).abs() < 0.12, "{rms100}");
        assert!((yrms100 / (0.2 * 10.0) - 1.0).abs() < 0.15, "{yrms100}");
        // Deterministic for a seed, different across seeds.
        let run = |seed| {
            let mut d = NavDrift::new(&nav, seed);
            (0..50).for_each(|_| d.advance(0.1));
            (d.bias_ned_m(), d.yaw_bias_rad())
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
        // Applied to the navigation output only: horizontal position and yaw.
        let p = plant_with([0.0, 0.0]);
        let mut d = NavDrift::new(&nav, 3);
        (0..100).for_each(|_| d.advance(0.1));
        let truth = p.nav_state(&cfg().nav, &mut ChaCha8Rng::seed_from_u64(1));
        let mut n = truth;
        d.apply(&mut n);
        let b = d.bias_ned_m();
        assert_eq!(n.position_ned_m[0], truth.position_ned_m[0] + b[0]);
        assert_eq!(n.position_ned_m[1], truth.position_ned_m[1] + b[1]);
        assert_eq!(n.position_ned_m[2], truth.position_ned_m[2]);
        assert_eq!(n.depth_m, truth.depth_m);
        assert!((n.yaw_rad() - wrap_2pi(truth.yaw_rad() + d.yaw_bias_rad())).abs() < 1e-15);
        assert_eq!(n.body_velocity_mps, truth.body_velocity_mps);
        assert_eq!(p.ground_truth().position_ned_m, truth.position_ned_m);
    }
}
