//! netinspect-track: the cage track between the detector and guidance
//! (issue 16 item 5; the EKF that the thesis's Section 7.1 proposes).
//!
//! The state is the cage centre c in NED (north, east), m, with its 2 × 2
//! covariance P. The cage does not move, so the motion model is the
//! identity plus a random walk (`track.process_noise_m_per_sqrt_s`) that
//! stands for navigation drift and the net's motion. The vehicle's motion
//! between pings enters through the navigation solution at read-out: the
//! distance, the bearing and their rates at any instant are functions of c
//! and the vehicle's pose and velocity of that instant, and their
//! covariance is P carried through those functions' Jacobian.
//!
//! Each valid measurement gives z = (α, d'), the thesis's two outputs:
//! - α, the bearing of the fitted centre from the sonar (Eq. 5.26; from
//!   ᴹc = `NetMeasurement.center_m`): h_α(c) = atan2(Δ_E, Δ_N) − ψ with
//!   Δ = c − p_s, p_s and ψ the sonar pose at the ping;
//! - d', the corrected distance from the vehicle centre to the post circle
//!   (Eq. 6.11–6.13): h_d(c) = |c − p_v| − r_m, with p_v the vehicle centre
//!   at the ping (the sonar's mount behind it).
//!
//! The fitted centre's range is not used: the distance measures the same
//! direction far better (Table 4.3's centre errors are 0.1–0.2 m, the
//! corrected distance's a few cm), so the centre's radial bias never
//! reaches d. The update is the EKF's, with H the Jacobian of (h_α, h_d)
//! and R = diag((σ_c/|Δ|)², σ_d²), in Joseph form. A measurement whose
//! innovation y has yᵀS⁻¹y > `track.gate_chi2` (χ², 2 dof) is rejected (Mahalanobis
//! gating); `track.reset_after_rejects` rejections in a row of fits more
//! than `track.restart_offset_m` from the track restart it from the last one
//! (a cage elsewhere: a wrong first acquisition), and a track without an
//! accepted measurement for `track.lost_after_s` is dropped.

use nalgebra::{Matrix2, Vector2};
use netinspect_config::TrackConfig;
use shared_types::angle::wrap_pi;
use shared_types::frames::Mount;

/// Errors of the track.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TrackError {
    /// A parameter is out of range.
    #[error("invalid track parameter: {0}")]
    InvalidParameter(String),
}

/// One valid detector measurement, as the track takes it in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PingMeasurement {
    /// Ping time on the run's clock, s.
    pub stamp_s: f64,
    /// Sonar position at the ping, NED (north, east), m.
    pub sonar_ned_m: [f64; 2],
    /// Vehicle (and sonar) yaw at the ping, rad.
    pub yaw_rad: f64,
    /// Fitted centre in {M}: x forward, y starboard, m.
    pub centre_sonar_m: [f64; 2],
    /// Corrected distance from the vehicle centre to the post circle, m.
    pub distance_m: f64,
}

/// The vehicle's navigation at a read-out instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavPose {
    /// Vehicle centre, NED (north, east), m.
    pub ned_m: [f64; 2],
    /// Yaw ψ, rad.
    pub yaw_rad: f64,
    /// Body velocity (surge u, sway v), m/s (NaN counts as 0).
    pub body_velocity_mps: [f64; 2],
    /// Yaw rate r, rad/s (NaN counts as 0).
    pub yaw_rate_radps: f64,
}

/// What a measurement did to the track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// There was no track: it starts from this measurement.
    Started,
    /// Inside the gate: taken in. The squared Mahalanobis distance.
    Accepted(f64),
    /// Outside the gate: not taken in.
    Rejected(f64),
    /// The `reset_after_rejects`-th rejection in a row: the track restarts
    /// from it.
    Restarted(f64),
}

impl Outcome {
    /// True when the measurement is now part of the track (guidance may use it).
    pub fn taken(&self) -> bool {
        !matches!(self, Outcome::Rejected(_))
    }
}

/// The track read out at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Distance from the vehicle centre to the post circle, m.
    pub distance_m: f64,
    /// Bearing of the centre from the sonar, rad, positive to starboard
    /// (Eq. 5.26's α).
    pub alpha_rad: f64,
    /// ḋ, m/s.
    pub distance_rate_mps: f64,
    /// α̇, rad/s.
    pub alpha_rate_radps: f64,
    /// Covariance of (d, α): var d (m²), cov (m·rad), var α (rad²).
    pub cov_d_alpha: [f64; 3],
    /// The centre, NED, m.
    pub centre_ned_m: [f64; 2],
    /// Time since the last accepted measurement's ping, s.
    pub age_s: f64,
}

/// The cage track.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackConfig,
    post_radius_m: f64,
    mount: Mount,
    /// State: centre NED, and its covariance, at `t_s`.
    x: Vector2<f64>,
    p: Matrix2<f64>,
    t_s: f64,
    active: bool,
    last_taken_s: f64,
    rejects_in_row: u32,
    rejected_total: u32,
}

fn rot(yaw: f64) -> Matrix2<f64> {
    let (s, c) = yaw.sin_cos();
    Matrix2::new(c, -s, s, c)
}

fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        0.0
    }
}

impl Tracker {
    /// A track of a cage whose posts stand on a circle of `post_radius_m`
    /// (r_m), seen by a sonar on the vehicle at `mount`.
    pub fn new(cfg: &TrackConfig, post_radius_m: f64, mount: Mount) -> Result<Self, TrackError> {
        let bad = |s: String| Err(TrackError::InvalidParameter(s));
        if !(post_radius_m.is_finite() && post_radius_m > 0.0) {
            return bad(format!("post radius {post_radius_m}"));
        }
        if !mount.position_body_m.iter().all(|x| x.is_finite()) {
            return bad(format!("sonar mount {:?}", mount.position_body_m));
        }
        for (key, v) in [
            ("centre_sigma_m", cfg.centre_sigma_m),
            ("distance_sigma_m", cfg.distance_sigma_m),
            ("gate_chi2", cfg.gate_chi2),
            ("lost_after_s", cfg.lost_after_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{key} = {v}"));
            }
        }
        let q = cfg.process_noise_m_per_sqrt_s;
        if !(q.is_finite() && q >= 0.0) {
            return bad(format!("process_noise_m_per_sqrt_s = {q}"));
        }
        Ok(Self {
            cfg: cfg.clone(),
            post_radius_m,
            mount,
            x: Vector2::zeros(),
            p: Matrix2::identity(),
            t_s: 0.0,
            active: false,
            last_taken_s: f64::NEG_INFINITY,
            rejects_in_row: 0,
            rejected_total: 0,
        })
    }

    /// True while there is a track that had an accepted measurement within
    /// `lost_after_s` of `t_s`.
    pub fn is_tracking(&self, t_s: f64) -> bool {
        self.active && t_s - self.last_taken_s <= self.cfg.lost_after_s
    }

    /// Measurements rejected so far.
    pub fn rejected_total(&self) -> u32 {
        self.rejected_total
    }

    /// The centre (NED, m) and its covariance (var N, cov, var E; m²) at the
    /// last measurement, while there is a track.
    pub fn centre(&self) -> Option<([f64; 2], [f64; 3])> {
        self.active.then(|| {
            (
                [self.x[0], self.x[1]],
                [self.p[(0, 0)], self.p[(0, 1)], self.p[(1, 1)]],
            )
        })
    }

    /// The vehicle centre, NED, from the sonar's position and the yaw.
    fn vehicle_from_sonar(&self, sonar: [f64; 2], yaw: f64) -> Vector2<f64> {
        Vector2::from(self.mount.vehicle_ned(sonar, yaw))
    }

    fn sonar_from_vehicle(&self, vehicle: [f64; 2], yaw: f64) -> Vector2<f64> {
        Vector2::from(self.mount.sonar_ned(vehicle, yaw))
    }

    /// P grown by the random walk over `dt_s`.
    fn grown(&self, dt_s: f64) -> Matrix2<f64> {
        let q = self.cfg.process_noise_m_per_sqrt_s;
        self.p + Matrix2::identity() * (q * q * dt_s.max(0.0))
    }

    /// Takes in one valid measurement (stamps in increasing order; an older
    /// one is taken as of the track's time). Non-finite inputs are rejected
    /// without counting toward a restart.
    pub fn update(&mut self, m: &PingMeasurement) -> Outcome {
        let finite = m.stamp_s.is_finite()
            && m.yaw_rad.is_finite()
            && m.distance_m.is_finite()
            && m.sonar_ned_m
                .iter()
                .chain(&m.centre_sonar_m)
                .all(|x| x.is_finite());
        if !finite {
            self.rejected_total += 1;
            return Outcome::Rejected(f64::INFINITY);
        }
        let z_c = Vector2::from(m.sonar_ned_m) + rot(m.yaw_rad) * Vector2::from(m.centre_sonar_m);
        let p_v = self.vehicle_from_sonar(m.sonar_ned_m, m.yaw_rad);
        if !self.is_tracking(m.stamp_s) {
            self.start(m, z_c, p_v);
            return Outcome::Started;
        }
        let p = self.grown(m.stamp_s - self.t_s);
        let p_s = Vector2::from(m.sonar_ned_m);
        let (h, hm) = self.observe(self.x, p_s, p_v, m.yaw_rad);
        let alpha = m.centre_sonar_m[1].atan2(m.centre_sonar_m[0]);
        let mut y = Vector2::new(alpha, m.distance_m) - h;
        y[0] = wrap_pi(y[0]);
        let r = self.noise((z_c - p_s).norm());
        let s = hm * p * hm.transpose() + r;
        let Some(s_inv) = s.try_inverse() else {
            self.rejected_total += 1;
            return Outcome::Rejected(f64::INFINITY);
        };
        let d2 = (y.transpose() * s_inv * y)[(0, 0)];
        if d2.is_nan() || d2 > self.cfg.gate_chi2 {
            self.rejected_total += 1;
            // Only a fit far from the track counts toward a restart: a
            // biased run of fits near it (fish, the net band) is rejected
            // until it ends or the track is lost.
            if (z_c - self.x).norm() > self.cfg.restart_offset_m {
                self.rejects_in_row += 1;
            } else {
                self.rejects_in_row = 0;
            }
            if self.rejects_in_row >= self.cfg.reset_after_rejects {
                self.start(m, z_c, p_v);
                return Outcome::Restarted(d2);
            }
            return Outcome::Rejected(d2);
        }
        let k = p * hm.transpose() * s_inv;
        let ikh = Matrix2::identity() - k * hm;
        self.x += k * y;
        self.p = ikh * p * ikh.transpose() + k * r * k.transpose();
        self.t_s = self.t_s.max(m.stamp_s);
        self.last_taken_s = self.t_s;
        self.rejects_in_row = 0;
        Outcome::Accepted(d2)
    }

    /// R of (α, d) for a centre `range_m` from the sonar: the fitted
    /// centre's sideways σ_c as a bearing, and σ_d.
    fn noise(&self, range_m: f64) -> Matrix2<f64> {
        let sa = self.cfg.centre_sigma_m / range_m.max(self.cfg.centre_sigma_m);
        let sd = self.cfg.distance_sigma_m;
        Matrix2::from_diagonal(&Vector2::new(sa * sa, sd * sd))
    }

    /// h(x) = (α, d) and its Jacobian for the sonar at `p_s` with yaw `yaw`
    /// and the vehicle centre at `p_v`.
    fn observe(
        &self,
        x: Vector2<f64>,
        p_s: Vector2<f64>,
        p_v: Vector2<f64>,
        yaw: f64,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        let dv = x - p_v;
        let rho = dv.norm().max(1e-6);
        let ds = x - p_s;
        let rho_s2 = ds.norm_squared().max(1e-12);
        (
            Vector2::new(wrap_pi(ds[1].atan2(ds[0]) - yaw), rho - self.post_radius_m),
            Matrix2::new(-ds[1] / rho_s2, ds[0] / rho_s2, dv[0] / rho, dv[1] / rho),
        )
    }

    /// A new track from `m`: the centre measured, then its distance taken in.
    fn start(&mut self, m: &PingMeasurement, z_c: Vector2<f64>, p_v: Vector2<f64>) {
        let sc = self.cfg.centre_sigma_m * self.cfg.centre_sigma_m;
        let sd = self.cfg.distance_sigma_m * self.cfg.distance_sigma_m;
        let mut x = z_c;
        let mut p = Matrix2::identity() * sc;
        let delta = x - p_v;
        let rho = delta.norm();
        if rho > 1e-6 {
            let hd = (delta / rho).transpose();
            let s = (hd * p * hd.transpose())[(0, 0)] + sd;
            let k = p * hd.transpose() / s;
            x += k * (m.distance_m - (rho - self.post_radius_m));
            let ikh = Matrix2::identity() - k * hd;
            p = ikh * p * ikh.transpose() + k * k.transpose() * sd;
        }
        self.x = x;
        self.p = p;
        self.t_s = m.stamp_s;
        self.last_taken_s = m.stamp_s;
        self.active = true;
        self.rejects_in_row = 0;
    }

    /// The track read out at `t_s` for a vehicle at `nav`, or None without a
    /// track (never started, or lost).
    pub fn estimate(&self, t_s: f64, nav: &NavPose) -> Option<Estimate> {
        if !self.is_tracking(t_s) || !nav.yaw_rad.is_finite() {
            return None;
        }
        if !nav.ned_m.iter().all(|x| x.is_finite()) {
            return None;
        }
        let p = self.grown(t_s - self.t_s);
        let p_v = Vector2::from(nav.ned_m);
        let p_s = self.sonar_from_vehicle(nav.ned_m, nav.yaw_rad);
        let r_yaw = rot(nav.yaw_rad);
        let v_ned = r_yaw
            * Vector2::new(
                finite_or_zero(nav.body_velocity_mps[0]),
                finite_or_zero(nav.body_velocity_mps[1]),
            );
        let yaw_rate = finite_or_zero(nav.yaw_rate_radps);
        // The sonar's velocity: the vehicle's plus r × (the mount, in NED).
        let lever = Vector2::from(self.mount.offset_ned_m(nav.yaw_rad));
        let v_s = v_ned + Vector2::new(-lever[1], lever[0]) * yaw_rate;

        let dv = self.x - p_v;
        let rho = dv.norm().max(1e-6);
        let ds = self.x - p_s;
        let rho_s2 = ds.norm_squared().max(1e-12);
        // d = |c − p_v| − r_m; ḋ = −(c − p_v)ᵀ ṗ_v / |c − p_v|.
        let distance_m = rho - self.post_radius_m;
        let distance_rate_mps = -dv.dot(&v_ned) / rho;
        // α = atan2(Δ_E, Δ_N) − ψ from the sonar; α̇ = β̇ − r with
        // β̇ = (Δ_N Δ̇_E − Δ_E Δ̇_N)/|Δ|², Δ̇ = −ṗ_s.
        let alpha_rad = wrap_pi(ds[1].atan2(ds[0]) - nav.yaw_rad);
        let beta_rate = (ds[0] * -v_s[1] - ds[1] * -v_s[0]) / rho_s2;
        let alpha_rate_radps = beta_rate - yaw_rate;
        let jd = (dv / rho).transpose();
        let ja = Vector2::new(-ds[1], ds[0]).transpose() / rho_s2;
        let var_d = (jd * p * jd.transpose())[(0, 0)];
        let cov = (jd * p * ja.transpose())[(0, 0)];
        let var_a = (ja * p * ja.transpose())[(0, 0)];
        Some(Estimate {
            distance_m,
            alpha_rad,
            distance_rate_mps,
            alpha_rate_radps,
            cov_d_alpha: [var_d, cov, var_a],
            centre_ned_m: [self.x[0], self.x[1]],
            age_s: (t_s - self.last_taken_s).max(0.0),
        })
    }

    /// The track read out at a measurement's ping (its pose; no velocity):
    /// what guidance takes instead of the raw measurement.
    pub fn estimate_at_ping(&self, m: &PingMeasurement) -> Option<Estimate> {
        let p_v = self.vehicle_from_sonar(m.sonar_ned_m, m.yaw_rad);
        self.estimate(
            m.stamp_s,
            &NavPose {
                ned_m: [p_v[0], p_v[1]],
                yaw_rad: m.yaw_rad,
                body_velocity_mps: [0.0, 0.0],
                yaw_rate_radps: 0.0,
            },
        )
    }
}

#[cfg(test)]
mod tests;
