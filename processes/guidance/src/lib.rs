//! netinspect-guidance: the outer loop of Sections 5.2–5.4 and 6.1.3–6.1.5 as
//! a plain state machine (phases of Section 1.2), plus the step-reference
//! schedule of Section 6.2.1.
//!
//! Per step (10 Hz) [`Guidance::step`] takes the navigation data and, when the
//! detector produced one since the last step, the NEW measurement; it returns
//! the references for the inner loops and the mission events.
//!
//! Departures from the print (also commented at the code):
//! - Eq. 5.29 writes ė_d = u; a forward surge CLOSES the distance, ė_d = −u,
//!   so Eq. 5.30 with that sign would drive the vehicle away. Implemented:
//!   u_d = K_P e_d + K_I ∫e_d (equivalently Eq. 5.30 with e_d = d_desired − d).
//! - Eq. 6.4 writes r_n = −P/v_n, which is a time, not a rate. Implemented:
//!   r_n = −v_n / (r_m + d_desired), the yaw rate of a vehicle circling at
//!   radius R = r_m + d_desired while facing the centre with sway v_n (derived
//!   at [`nominal_yaw_rate`]).
//! - Eq. 6.6 uses the yaw at reception; here ψ_ref0 = ψ_ping + α with the yaw
//!   at ping time when the measurement carries it (α was measured then), and
//!   the correction's Δt then spans from the ping to the end of the smoothing
//!   interval (now − ping + T). Without a ping yaw, ψ_ref0 = ψ_now + α and
//!   Δt = T, as the thesis.
//! - Eq. 5.33 writes x inside W; the argument is e_t.
//! - Eq. 6.7 is implemented as "ψ_d moves linearly from its value at the new
//!   measurement to the new ψ_ref over one sonar period T", the short way
//!   round (wrap), then stays until the next measurement.
//!
//! Beyond the thesis (config switches, default on; all off = the thesis):
//! the approach profile [`approach_profile`] in phase approach
//! (`approach_speed_max_mps`), a ramp on the growth of |u_d|
//! (`surge_accel_limit_mps2`), the sway ramp (`sway_accel_limit_mps2`) and
//! e_d propagated between measurements with ė_d = −u (`distance_prediction`).

pub mod process;

use netinspect_config::GuidanceConfig;
/// Sway generation mode (`guidance.sway_mode`).
pub use netinspect_config::SwayMode;
use shared_types::angle::{wrap_2pi, wrap_pi};
use shared_types::{Phase, RefInput};
use std::f64::consts::{PI, TAU};

/// Errors of guidance.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GuidanceError {
    /// A parameter is out of range.
    #[error("invalid guidance parameter: {0}")]
    InvalidParameter(String),
}

/// Navigation data used by the outer loop.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavInput {
    /// Yaw ψ, rad (any branch).
    pub yaw_rad: f64,
    /// Depth z, m.
    pub z_m: f64,
    /// Surge u, m/s (NaN when unknown or stale: e_d is then held between
    /// measurements).
    pub u_mps: f64,
    /// Sway v, m/s (NaN when unknown or stale; counts as 0).
    pub v_mps: f64,
}

/// One detector output, passed to [`Guidance::step`] once, when new.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MeasurementInput {
    /// Ping time on the run's clock, s.
    pub stamp_s: f64,
    /// The estimate may be used.
    pub valid: bool,
    /// Bearing α to the centre, rad, positive to starboard (Eq. 5.26).
    pub alpha_rad: f64,
    /// Distance to the net, m (the corrected distance d' of Eq. 6.13).
    pub distance_m: f64,
    /// Vehicle yaw at ping time, rad; NaN when unknown.
    pub ping_yaw_rad: f64,
}

/// u̇_d of the approach profile over one step `prev_mps` → `cur_mps`,
/// `dt_s` long, m/s² (what control feeds forward as m_u·u̇_d, beyond
/// Eq. 5.10). Only while both references are in phase approach
/// (`in_approach`: the thesis's PI of the other phases gets none). A growth
/// of |u_d| faster than `up_mps2` (`guidance.surge_accel_limit_mps2`, whose
/// ramp bounds it; 0 = the reference steps) is a step, not an acceleration:
/// none. A decrease is clamped to `down_mps2` (the profile brakes at
/// a·u/u_d, above its a while the vehicle lags; a correction at a new
/// measurement can be faster).
pub fn surge_accel(
    prev_mps: f64,
    cur_mps: f64,
    dt_s: f64,
    in_approach: bool,
    up_mps2: f64,
    down_mps2: f64,
) -> f64 {
    if !in_approach || dt_s.is_nan() || dt_s <= 0.0 {
        return 0.0;
    }
    let a = (cur_mps - prev_mps) / dt_s;
    if !a.is_finite() {
        return 0.0;
    }
    if cur_mps.abs() > prev_mps.abs() {
        if up_mps2 > 0.0 && a.abs() <= up_mps2 * (1.0 + 1e-6) {
            a
        } else {
            0.0
        }
    } else {
        a.clamp(-down_mps2.abs(), down_mps2.abs())
    }
}

/// v̇_d of the sway ramp over one step `prev_mps` → `cur_mps`, m/s²: the
/// growth of |v_d|, bounded by `limit_mps2`; 0 for a decrease (laps,
/// holds) or when there is no ramp (`limit_mps2 = 0`: the reference steps).
pub fn sway_accel(prev_mps: f64, cur_mps: f64, dt_s: f64, limit_mps2: f64) -> f64 {
    if dt_s.is_nan() || dt_s <= 0.0 || cur_mps.abs() <= prev_mps.abs() {
        return 0.0;
    }
    let a = (cur_mps - prev_mps) / dt_s;
    if a.is_finite() {
        a.clamp(-limit_mps2, limit_mps2)
    } else {
        0.0
    }
}

/// The nearest remembered post and what keeping clear of it does to the
/// body velocity references (issue 16 item 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance {
    /// Distance from the vehicle centre to the nearest post's surface, m.
    pub clearance_m: f64,
    /// The surge and sway references after the filter, m/s.
    pub surge_mps: f64,
    /// See `surge_mps`.
    pub sway_mps: f64,
}

/// Measured phases a [`PostLattice`] averages over at most (the weight of
/// a new one is at least 1 / this).
pub const POST_PHASE_WINDOW: u32 = 20;

/// The posts remembered one by one (issue 16 item 6): the bearing from
/// north, about the cage's centre, of one post, modulo the posts' spacing
/// 2π / n, tracked from the lattice the detector sees
/// (`NetMeasurement::post_phase_rad` plus the ping's yaw); the map's
/// layout (post 0 north, phase 0) until the first. A phase modulo the
/// spacing is an angle on the full circle once multiplied by n: the
/// estimate is the circular mean of n·phase, a running mean over the first
/// [`POST_PHASE_WINDOW`] and then exponentially forgetting.
#[derive(Debug, Clone, PartialEq)]
pub struct PostLattice {
    n: f64,
    mean: [f64; 2],
    seen: u32,
}

impl PostLattice {
    /// The map's layout of `post_count` posts (at least one).
    pub fn new(post_count: u32) -> Self {
        Self {
            n: f64::from(post_count.max(1)),
            mean: [1.0, 0.0],
            seen: 0,
        }
    }

    /// Takes in a measured phase, NED, rad (any multiple of the spacing
    /// added or not); a non-finite one is ignored.
    pub fn update(&mut self, phase_ned_rad: f64) {
        if !phase_ned_rad.is_finite() {
            return;
        }
        self.seen = self.seen.saturating_add(1);
        let w = 1.0 / f64::from(self.seen.min(POST_PHASE_WINDOW));
        let (s, c) = (self.n * phase_ned_rad).sin_cos();
        self.mean = [
            (1.0 - w) * self.mean[0] + w * c,
            (1.0 - w) * self.mean[1] + w * s,
        ];
    }

    /// The bearing from north of one post, rad, in [0, 2π / n): 0 (the
    /// map's) until a phase is measured, or while the measured ones cancel.
    pub fn phase_rad(&self) -> f64 {
        if self.mean[0].hypot(self.mean[1]) < 1e-9 {
            return 0.0;
        }
        let spacing = std::f64::consts::TAU / self.n;
        (self.mean[1].atan2(self.mean[0]) / self.n).rem_euclid(spacing)
    }

    /// Phases taken in so far.
    pub fn seen(&self) -> u32 {
        self.seen
    }
}

/// The nearest of `posts_ned_m` (radius `post_radius_m`) to `vehicle_ned_m`:
/// the clearance to its surface, m, and the post; None without posts.
pub fn nearest_post(
    vehicle_ned_m: [f64; 2],
    posts_ned_m: &[[f64; 2]],
    post_radius_m: f64,
) -> Option<(f64, [f64; 2])> {
    posts_ned_m
        .iter()
        .map(|p| {
            (
                (p[0] - vehicle_ned_m[0]).hypot(p[1] - vehicle_ned_m[1]) - post_radius_m,
                *p,
            )
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
}

/// Keeps `required_m` of clearance from every post (Section 7.1's collision
/// risk near the net when no post is seen): posts at `posts_ned_m` (the
/// remembered ones, placed around the tracked centre), of radius
/// `post_radius_m`, around the cage centre `centre_ned_m`, the vehicle
/// centre at `vehicle_ned_m` with yaw `yaw_rad` and body references
/// (`surge_mps`, `sway_mps`). None while the nearest post is at least
/// `required_m` away (references untouched). Closer, the part of the
/// references toward that post is removed and a back-off added,
/// `gain_per_s` × the violation, at most `max_mps`, outward from the cage
/// centre (away from the post itself would, between two posts, lead
/// through the gap into the net).
#[allow(clippy::too_many_arguments)]
pub fn keep_clear_of_posts(
    vehicle_ned_m: [f64; 2],
    yaw_rad: f64,
    surge_mps: f64,
    sway_mps: f64,
    centre_ned_m: [f64; 2],
    posts_ned_m: &[[f64; 2]],
    post_radius_m: f64,
    required_m: f64,
    gain_per_s: f64,
    max_mps: f64,
) -> Option<Clearance> {
    let (clearance_m, post) = nearest_post(vehicle_ned_m, posts_ned_m, post_radius_m)?;
    let dist = (post[0] - vehicle_ned_m[0]).hypot(post[1] - vehicle_ned_m[1]);
    if clearance_m.is_nan() || clearance_m >= required_m || dist <= 1e-9 || !yaw_rad.is_finite() {
        return None;
    }
    // Unit vector toward the post, in the body frame.
    let (s, c) = yaw_rad.sin_cos();
    let (n, e) = (
        (post[0] - vehicle_ned_m[0]) / dist,
        (post[1] - vehicle_ned_m[1]) / dist,
    );
    let (ax, ay) = (c * n + s * e, -s * n + c * e);
    let toward = surge_mps * ax + sway_mps * ay;
    let (mut u, mut v) = (surge_mps, sway_mps);
    if toward > 0.0 {
        u -= toward * ax;
        v -= toward * ay;
    }
    // Outward from the centre, in the body frame.
    let (on, oe) = (
        vehicle_ned_m[0] - centre_ned_m[0],
        vehicle_ned_m[1] - centre_ned_m[1],
    );
    let r = on.hypot(oe);
    let (bx, by) = if r > 1e-9 {
        ((c * on + s * oe) / r, (-s * on + c * oe) / r)
    } else {
        (-ax, -ay)
    };
    let back = (gain_per_s * (required_m - clearance_m)).min(max_mps);
    u += back * bx;
    v += back * by;
    Some(Clearance {
        clearance_m,
        surge_mps: u,
        sway_mps: v,
    })
}

/// Why guidance holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HoldReason {
    /// No valid measurement for `stale_measurement_periods` sonar periods.
    StaleMeasurements,
    /// Put in hold by an external monitor (e.g. rate separation violated).
    External(String),
}

/// Mission events, reported at the step they happen.
#[derive(Debug, Clone, PartialEq)]
pub enum GuidanceEvent {
    /// The mission phase changed (Hold is reported with the hold events).
    PhaseChanged {
        /// Previous phase.
        from: Phase,
        /// New phase.
        to: Phase,
    },
    /// A lap was completed.
    LapCompleted {
        /// Laps completed so far.
        laps: u32,
        /// Depth reference of the lap, m.
        depth_m: f64,
    },
    /// Hold entered.
    HoldEntered(HoldReason),
    /// Hold left.
    HoldExited(HoldReason),
    /// The lost-track recovery took a step.
    Recovery(RecoveryStep),
    /// A return to start took a leg.
    Return(ReturnLeg),
}

/// The legs of a return to start (issue 34), in their order. The start is
/// where the cage was first acquired, in the cage's own terms: the
/// vehicle's bearing from the centre (the ping's yaw + α + π) and its
/// distance to the net, both from the sonar and the compass, so no position
/// fix is needed. The way back never crosses the cage: around it at the
/// inspection distance, then out along the line from the centre.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReturnLeg {
    /// Around the cage at the inspection distance, the short way, facing
    /// the centre, to the start's bearing (`guidance.return_bearing_tol_deg`).
    Arc = 0,
    /// Along the line from the centre (facing it, no sway) to the start's
    /// distance from the net.
    Radial = 1,
    /// To the depth guidance started at, keeping that distance.
    Climb = 2,
    /// At the start: phase done, held there.
    Arrived = 3,
}

impl ReturnLeg {
    /// The leg's name in events.
    pub fn name(self) -> &'static str {
        match self {
            ReturnLeg::Arc => "around the cage to the start's bearing",
            ReturnLeg::Radial => "out to the start's distance",
            ReturnLeg::Climb => "to the start's depth",
            ReturnLeg::Arrived => "at the start",
        }
    }
}

/// Where the cage was first acquired (the start of a return to start).
#[derive(Debug, Clone, Copy, PartialEq)]
struct StartPoint {
    /// The vehicle's bearing from the centre, NED, rad, [0, 2π).
    bearing_rad: f64,
    /// Its distance to the net (d' of Eq. 6.13), m.
    distance_m: f64,
}

/// A return to start in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Return {
    leg: ReturnLeg,
    /// The arc's sway, m/s (its sign turns the vehicle toward the start).
    sway_mps: f64,
    /// The arc's angle when it began, rad (signed).
    arc_rad: f64,
}

/// The steps of the lost-track recovery (issue 36 item 3), in their order;
/// each is bounded, so a hold always ends: by a valid measurement, or by
/// the plan going on after [`RecoveryStep::GiveUp`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecoveryStep {
    /// Following the net the track predicts (while encircling): sway on,
    /// e_d propagated from the vehicle's motion, ψ_d turning at the
    /// nominal rate, for `recovery_coast_m`.
    Coast = 0,
    /// A yaw sweep of ±`recovery_sweep_deg` about the heading.
    Sweep = 1,
    /// Backing away from the net by `recovery_backoff_m` (a wider view).
    BackOff = 2,
    /// Back along the path coasted.
    Retrace = 3,
    /// Nothing found: the plan goes on (the next depth, or done; a return
    /// to start ends where it is, done).
    GiveUp = 4,
}

impl RecoveryStep {
    /// The step's name in events.
    pub fn name(self) -> &'static str {
        match self {
            RecoveryStep::Coast => "coast along the predicted net",
            RecoveryStep::Sweep => "yaw sweep",
            RecoveryStep::BackOff => "back off from the net",
            RecoveryStep::Retrace => "back along the path",
            RecoveryStep::GiveUp => "give up: the plan goes on",
        }
    }
}

/// A recovery in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Recovery {
    step: RecoveryStep,
    /// When the step started, s.
    since_t: f64,
    /// Travel in the step so far, m.
    moved_m: f64,
    /// Sway travel of the coast (retraced), m.
    coasted_m: f64,
    /// ψ_d at the step's start, and now, rad.
    yaw0: f64,
    yaw: f64,
}

/// Output of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct GuidanceOutput {
    /// References.
    pub refs: RefInput,
    /// ψ_ref of the last measurement (Eq. 5.25 + 6.6), rad, [0, 2π).
    pub yaw_ref_rad: f64,
    /// e_d = d − d_desired of the last valid measurement, m (0 before one),
    /// propagated to now with ė_d = −u when `distance_prediction` is on.
    pub distance_error_m: f64,
    /// Current phase (Hold while holding).
    pub phase: Phase,
    /// Completed laps.
    pub laps: u32,
    /// Signed heading change accumulated since encircling started at this depth, rad.
    pub heading_travelled_rad: f64,
    /// ψ̃ = ψ − ψ_d wrapped (Eq. 6.8), degrees.
    pub yaw_error_deg: f64,
    /// e_t of Eq. 5.32.
    pub bump_e_t: f64,
    /// Events of this step.
    pub events: Vec<GuidanceEvent>,
}

/// Bump function W of Eq. 5.33 (print writes x for e_t):
/// W = exp(1 − 1/(1 − e_t²)) for e_t ∈ [0, 1), else 0.
pub fn bump(e_t: f64) -> f64 {
    if (0.0..1.0).contains(&e_t) {
        (1.0 - 1.0 / (1.0 - e_t * e_t)).exp()
    } else {
        0.0
    }
}

/// Nominal yaw rate of the encircling (replaces Eq. 6.4).
///
/// NED, vehicle at bearing θ from the centre C on a circle of radius R,
/// facing the centre: ψ = θ + π. Its starboard axis in {U} is
/// (−sin ψ, cos ψ) = (sin θ, −cos θ). Sway v (positive to starboard) moves it
/// with velocity v (sin θ, −cos θ); on the circle ṗ = R θ̇ (−sin θ, cos θ),
/// so R θ̇ = −v and ψ̇ = θ̇ = −v / R.
pub fn nominal_yaw_rate(sway_mps: f64, radius_m: f64) -> f64 {
    -sway_mps / radius_m
}

/// Duration of the [`step_references`] schedule, s.
pub const STEPS_DURATION_S: f64 = 125.0;

/// Step-response schedule of Section 6.2.1 (Figs. 6.4–6.5): surge
/// 0 → 0.2 → 0.4 → 0 m/s, then sway 0 → 0.2 → 0.4 → 0 m/s, then yaw
/// 0 → 30° → 90° → 0, while depth goes 2 → 3 → 2.5 m.
pub fn step_references(t_s: f64) -> RefInput {
    let pick = |table: &[(f64, f64)]| {
        table
            .iter()
            .rev()
            .find(|(t0, _)| t_s >= *t0)
            .map_or(table[0].1, |(_, v)| *v)
    };
    RefInput {
        surge_mps: pick(&[(0.0, 0.0), (5.0, 0.2), (20.0, 0.4), (35.0, 0.0)]),
        sway_mps: pick(&[(0.0, 0.0), (45.0, 0.2), (60.0, 0.4), (75.0, 0.0)]),
        yaw_rad: wrap_2pi(
            pick(&[(0.0, 0.0), (80.0, 30.0), (95.0, 90.0), (110.0, 0.0)]).to_radians(),
        ),
        depth_m: pick(&[(0.0, 2.0), (10.0, 3.0), (60.0, 2.5)]),
        // Steps: no rate to feed forward.
        ..RefInput::default()
    }
}

/// Approach profile (beyond the thesis): the square-root controller of
/// ArduPilot's `AC_PosControl`. Linear, u = k e, for |e| ≤ a/k²; beyond,
/// u = sign(e)·√(2a(|e| − a/(2k²))), the speed from which braking at `a`
/// (m/s²) ends where the linear part takes over. Continuous, with a
/// continuous slope at the join; e in m, k in 1/s, result in m/s.
pub fn approach_profile(e_m: f64, k_per_s: f64, a_mps2: f64) -> f64 {
    let lin_m = a_mps2 / (k_per_s * k_per_s);
    let mag = e_m.abs();
    let u = if mag <= lin_m {
        k_per_s * mag
    } else {
        (2.0 * a_mps2 * (mag - 0.5 * lin_m)).sqrt()
    };
    u.copysign(e_m)
}

/// Limits the growth of a reference's magnitude to `step` per call, while
/// any decrease toward 0 is immediate: the result lies in
/// [min(last, 0) − step, max(last, 0) + step], so a reversal first drops to
/// 0 and then grows at the limit. `step` ≤ 0 disables the limit.
pub fn ramp_growth(last: f64, target: f64, step: f64) -> f64 {
    if step > 0.0 {
        target.clamp(last.min(0.0) - step, last.max(0.0) + step)
    } else {
        target
    }
}

/// The outer loop.
#[derive(Debug, Clone)]
pub struct Guidance {
    cfg: GuidanceConfig,
    ka: f64,
    radius_m: f64,
    sonar_period_s: f64,
    // mission
    phase: Phase,
    depth_idx: usize,
    laps: u32,
    counting: bool,
    heading_acc: f64,
    // time and yaw
    last_t: Option<f64>,
    last_yaw: f64,
    psi_d: f64,
    psi_ref: f64,
    slope: f64,
    smooth_left_s: f64,
    frozen_yaw: f64,
    // measurements
    e_d: f64,
    alpha: f64,
    last_stamp: f64,
    last_valid_t: Option<f64>,
    dist_integral: f64,
    last_sway: f64,
    last_surge: f64,
    /// The phase published at the previous step (Hold while holding).
    last_phase_out: Phase,
    // hold
    stale: bool,
    /// When the stale hold started, s.
    stale_since_t: f64,
    /// The lost-track recovery, once the stale hold lasted `recovery_after_s`.
    recovery: Option<Recovery>,
    forced: Option<String>,
    /// An operator's pause (issue 34): held until [`Guidance::resume`].
    paused: bool,
    /// An operator's abort, for good: `Some(surface)`.
    aborted: Option<bool>,
    /// A surfacing abort reached the surface (within `depth_tol_m` of 0 m).
    surfaced: bool,
    /// Where the cage was first acquired (issue 34, return to start).
    start: Option<StartPoint>,
    /// The depth at the first step, m (NaN until known).
    start_depth_m: f64,
    /// A return to start in progress.
    returning: Option<Return>,
    /// The stand-off e_d is taken against, m: `desired_distance_m`, or the
    /// start's from a return's radial leg on.
    target_distance_m: f64,
    /// A depth that replaces the plan's (a return's last legs), m.
    depth_override_m: Option<f64>,
    pending: Vec<GuidanceEvent>,
}

/// What the operator's pause is called in the hold events.
const OPERATOR_PAUSE: &str = "operator pause";

impl Guidance {
    /// `post_radius_m` is r_m (half the post circle diameter, Table 4.1);
    /// `sonar_period_s` the nominal interval between measurements T. The
    /// distance PI's back-calculation gain is
    /// `guidance.distance_anti_windup_ka` (0 → 10 /s).
    pub fn new(
        cfg: &GuidanceConfig,
        post_radius_m: f64,
        sonar_period_s: f64,
    ) -> Result<Self, GuidanceError> {
        let bad = |s: String| Err(GuidanceError::InvalidParameter(s));
        if cfg.depths_m.is_empty() || !cfg.depths_m.iter().all(|d| d.is_finite()) {
            return bad(format!("depths_m = {:?}", cfg.depths_m));
        }
        if !(post_radius_m.is_finite() && post_radius_m > 0.0) {
            return bad(format!("post radius {post_radius_m}"));
        }
        if !(sonar_period_s.is_finite() && sonar_period_s > 0.0) {
            return bad(format!("sonar period {sonar_period_s}"));
        }
        if !(cfg.desired_distance_m.is_finite() && cfg.desired_distance_m >= 0.0) {
            return bad(format!("desired_distance_m = {}", cfg.desired_distance_m));
        }
        let u_max = cfg.approach_speed_max_mps;
        if !(u_max.is_finite() && u_max >= 0.0) {
            return bad(format!("approach_speed_max_mps = {u_max}"));
        }
        if u_max > 0.0 {
            for (key, x, lo) in [
                ("approach_gain_per_s", cfg.approach_gain_per_s, 0.01),
                ("approach_brake_mps2", cfg.approach_brake_mps2, 0.001),
            ] {
                if !(x.is_finite() && x >= lo) {
                    return bad(format!("{key} = {x} (at least {lo})"));
                }
            }
        }
        for (key, x) in [
            ("surge_accel_limit_mps2", cfg.surge_accel_limit_mps2),
            ("sway_accel_limit_mps2", cfg.sway_accel_limit_mps2),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return bad(format!("{key} = {x}"));
            }
        }
        let ka = if cfg.distance_anti_windup_ka > 0.0 {
            cfg.distance_anti_windup_ka
        } else {
            10.0
        };
        Ok(Guidance {
            cfg: cfg.clone(),
            ka,
            radius_m: post_radius_m,
            sonar_period_s,
            phase: Phase::Detect,
            depth_idx: 0,
            laps: 0,
            counting: false,
            heading_acc: 0.0,
            last_t: None,
            last_yaw: 0.0,
            psi_d: 0.0,
            psi_ref: 0.0,
            slope: 0.0,
            smooth_left_s: 0.0,
            frozen_yaw: 0.0,
            e_d: 0.0,
            alpha: 0.0,
            last_stamp: f64::NEG_INFINITY,
            last_valid_t: None,
            dist_integral: 0.0,
            last_sway: 0.0,
            last_surge: 0.0,
            last_phase_out: Phase::Detect,
            stale: false,
            stale_since_t: 0.0,
            recovery: None,
            forced: None,
            paused: false,
            aborted: None,
            surfaced: false,
            start: None,
            start_depth_m: f64::NAN,
            returning: None,
            target_distance_m: cfg.desired_distance_m,
            depth_override_m: None,
            pending: vec![],
        })
    }

    /// Mission phase ignoring hold.
    pub fn mission_phase(&self) -> Phase {
        self.phase
    }

    /// True while holding (stale measurements, external, or the operator's pause).
    pub fn in_hold(&self) -> bool {
        self.stale || self.forced.is_some() || self.paused
    }

    /// The operator's pause (issue 34): guidance holds where it is (as in
    /// any hold: sway and surge stopped, heading and depth kept) until
    /// [`Guidance::resume`]. Refused after an abort or while paused.
    pub fn pause(&mut self) -> Result<String, String> {
        if self.aborted.is_some() {
            return Err("the inspection was aborted".into());
        }
        if self.paused {
            return Err("already paused".into());
        }
        self.freeze_here();
        self.paused = true;
        self.pending
            .push(GuidanceEvent::HoldEntered(HoldReason::External(
                OPERATOR_PAUSE.into(),
            )));
        Ok("holding".into())
    }

    /// Leaves the operator's pause. Refused unless paused, and without a
    /// valid track: no valid measurement yet, or none for the stale bound
    /// (guidance would turn toward a centre it no longer sees).
    pub fn resume(&mut self) -> Result<String, String> {
        if self.aborted.is_some() {
            return Err("the inspection was aborted".into());
        }
        if !self.paused {
            return Err("not paused".into());
        }
        if !self.track_fresh() {
            return Err("no valid track (no recent valid measurement)".into());
        }
        self.paused = false;
        self.pending
            .push(GuidanceEvent::HoldExited(HoldReason::External(
                OPERATOR_PAUSE.into(),
            )));
        if !self.in_hold() {
            self.psi_d = self.frozen_yaw;
        }
        Ok(format!("{} resumed", self.phase.name()))
    }

    /// The operator's abort, for good: phase done, surge and sway stopped,
    /// heading kept, the depth kept (`surface` = false) or 0 m.
    pub fn abort(&mut self, surface: bool) -> Result<String, String> {
        if self.aborted.is_some() {
            return Err("already aborted".into());
        }
        self.freeze_here();
        self.aborted = Some(surface);
        // Surfacing, the phase published is hold until the surface, then
        // done (an event each).
        let to = if surface { Phase::Hold } else { Phase::Done };
        if self.phase != to {
            self.pending.push(GuidanceEvent::PhaseChanged {
                from: self.phase,
                to,
            });
        }
        self.phase = Phase::Done;
        Ok(if surface {
            "surfacing"
        } else {
            "holding for good"
        }
        .into())
    }

    /// Replaces the depth plan from the current lap on (the laps done keep
    /// theirs). Refused after an abort, and for an empty plan or a depth
    /// outside 0.2–100 m (`guidance.depths_m`'s range).
    pub fn set_depths(&mut self, depths_m: &[f64]) -> Result<String, String> {
        if self.aborted.is_some() {
            return Err("the inspection was aborted".into());
        }
        if depths_m.is_empty() {
            return Err("an empty depth plan".into());
        }
        if let Some(d) = depths_m
            .iter()
            .find(|d| !(d.is_finite() && (0.2..=100.0).contains(*d)))
        {
            return Err(format!("depth {d} m outside 0.2–100 m"));
        }
        let keep = self.depth_idx.min(self.cfg.depths_m.len());
        self.cfg.depths_m.truncate(keep);
        self.cfg.depths_m.extend_from_slice(depths_m);
        Ok(format!(
            "depths from lap {} on: {depths_m:?} m",
            self.laps + 1
        ))
    }

    /// A valid track: a valid measurement within the stale bound
    /// (`stale_measurement_periods` sonar periods) of the last step, and no
    /// stale hold. (The stale hold alone does not say it: it is not kept
    /// in phase done, after the plan or a recovery that gave up.)
    fn track_fresh(&self) -> bool {
        let bound_s = self.cfg.stale_measurement_periods * self.sonar_period_s;
        match (self.last_valid_t, self.last_t) {
            (Some(tv), Some(t)) => !self.stale && t - tv <= bound_s,
            (Some(_), None) => !self.stale,
            (None, _) => false,
        }
    }

    /// The operator's return to start (issue 34): back to where the cage
    /// was first acquired (see [`ReturnLeg`]), then done, held there. It
    /// leaves an operator's pause. Refused after an abort, while returning,
    /// before the cage was acquired and without a valid track (as resume).
    pub fn return_to_start(&mut self) -> Result<String, String> {
        if self.aborted.is_some() {
            return Err("the inspection was aborted".into());
        }
        match self.returning {
            Some(r) if r.leg == ReturnLeg::Arrived => return Err("already at the start".into()),
            Some(_) if self.phase == Phase::Done => {
                return Err("the return lost the cage and ended".into());
            }
            Some(_) => return Err("already returning".into()),
            None => {}
        }
        let Some(start) = self.start else {
            return Err("no start (the cage was never acquired)".into());
        };
        if !self.track_fresh() {
            return Err("no valid track (no recent valid measurement)".into());
        }
        if self.paused {
            self.paused = false;
            self.pending
                .push(GuidanceEvent::HoldExited(HoldReason::External(
                    OPERATOR_PAUSE.into(),
                )));
            if !self.in_hold() {
                self.psi_d = self.frozen_yaw;
            }
        }
        let mut ev = std::mem::take(&mut self.pending);
        let arc = self.begin_return(&mut ev);
        self.pending = ev;
        Ok(format!(
            "{:.0} deg around, then {:.1} m from the net",
            arc.to_degrees().abs(),
            start.distance_m
        ))
    }

    /// Starts a return to start: phase return, its arc leg; returns the
    /// arc's signed angle, rad. The arc is the short way round; its sway
    /// has the sign whose yaw rate ([`nominal_yaw_rate`]) turns ψ, and
    /// with it the bearing from the centre θ = ψ − π, toward the start's.
    fn begin_return(&mut self, ev: &mut Vec<GuidanceEvent>) -> f64 {
        let Some(start) = self.start else {
            return 0.0;
        };
        let arc = wrap_pi(start.bearing_rad - (self.psi_d - PI));
        let v = self.cfg.nominal_sway_mps.abs();
        let rate = nominal_yaw_rate(v, self.radius_m + self.target_distance_m);
        let sway_mps = if rate * arc >= 0.0 { v } else { -v };
        self.counting = false;
        self.heading_acc = 0.0;
        self.set_phase(Phase::Return, ev);
        ev.push(GuidanceEvent::Return(ReturnLeg::Arc));
        self.returning = Some(Return {
            leg: ReturnLeg::Arc,
            sway_mps,
            arc_rad: arc,
        });
        arc
    }

    /// The legs of a return to start (phase return, not holding).
    fn run_return(
        &mut self,
        nav: &NavInput,
        dt: f64,
        yaw_err_deg: f64,
        refs: &mut RefInput,
        ev: &mut Vec<GuidanceEvent>,
    ) {
        let (Some(mut r), Some(start)) = (self.returning, self.start) else {
            return;
        };
        let next = match r.leg {
            ReturnLeg::Arc => {
                refs.surge_mps = self.distance_pi(dt);
                refs.sway_mps = r.sway_mps;
                let left = wrap_pi(start.bearing_rad - (self.psi_d - PI));
                // Passed: the start's bearing is now behind the way the
                // sway turns the vehicle (θ̇ has the sign of ψ̇).
                let turning =
                    nominal_yaw_rate(r.sway_mps, self.radius_m + self.target_distance_m).signum();
                let passed = left * turning < 0.0 && left.abs() < 0.5 * PI;
                let there = left.abs() < self.cfg.return_bearing_tol_deg.to_radians();
                (there || passed || r.sway_mps == 0.0).then_some(ReturnLeg::Radial)
            }
            ReturnLeg::Radial => {
                refs.surge_mps = self.approach_surge(dt);
                let there = self.e_d.abs() < self.cfg.condition_distance_tol_m
                    && yaw_err_deg.abs() < self.cfg.condition_yaw_tol_deg;
                there.then_some(ReturnLeg::Climb)
            }
            ReturnLeg::Climb => {
                refs.surge_mps = self.distance_pi(dt);
                let there = self
                    .depth_override_m
                    .is_none_or(|z| (nav.z_m - z).abs() < self.cfg.depth_tol_m);
                there.then_some(ReturnLeg::Arrived)
            }
            ReturnLeg::Arrived => None,
        };
        let Some(leg) = next else {
            return;
        };
        ev.push(GuidanceEvent::Return(leg));
        r.leg = leg;
        self.returning = Some(r);
        match leg {
            ReturnLeg::Radial => {
                // e_d = d − target (Eq. 5.27 against the start's distance).
                refs.sway_mps = 0.0;
                self.e_d += self.target_distance_m - start.distance_m;
                self.target_distance_m = start.distance_m;
            }
            ReturnLeg::Climb => {
                if self.start_depth_m.is_finite() {
                    self.depth_override_m = Some(self.start_depth_m);
                    refs.depth_m = self.start_depth_m;
                }
            }
            ReturnLeg::Arrived => {
                self.frozen_yaw = self.psi_d;
                self.set_phase(Phase::Done, ev);
            }
            ReturnLeg::Arc => {}
        }
    }

    /// The heading an operator's hold keeps: the reference now, or the
    /// recovery's heading if one was sweeping (it ends: no turn back to
    /// the heading from before it).
    fn freeze_here(&mut self) {
        if let Some(r) = self.recovery.take() {
            self.frozen_yaw = r.yaw;
        } else if !self.in_hold() {
            self.frozen_yaw = self.psi_d;
        }
    }

    /// True once the operator aborted.
    pub fn aborted(&self) -> bool {
        self.aborted.is_some()
    }

    /// Puts guidance in hold until [`Guidance::release_hold`] (reported at the next step).
    pub fn force_hold(&mut self, reason: &str) {
        if self.forced.is_none() {
            if !self.in_hold() {
                self.frozen_yaw = self.psi_d;
            }
            self.forced = Some(reason.to_string());
            self.pending
                .push(GuidanceEvent::HoldEntered(HoldReason::External(
                    reason.to_string(),
                )));
        }
    }

    /// Releases an external hold (a stale-measurement hold stays until data returns).
    pub fn release_hold(&mut self) {
        if let Some(r) = self.forced.take() {
            self.pending
                .push(GuidanceEvent::HoldExited(HoldReason::External(r)));
            if !self.stale {
                self.psi_d = self.frozen_yaw;
            }
        }
    }

    fn set_phase(&mut self, to: Phase, ev: &mut Vec<GuidanceEvent>) {
        if self.phase != to {
            ev.push(GuidanceEvent::PhaseChanged {
                from: self.phase,
                to,
            });
            self.phase = to;
        }
    }

    /// One step at time `t_s` (run clock). `m` only when new since the last call
    /// (repeats with an old stamp are ignored).
    pub fn step(
        &mut self,
        t_s: f64,
        nav: &NavInput,
        m: Option<&MeasurementInput>,
    ) -> GuidanceOutput {
        let mut ev = std::mem::take(&mut self.pending);
        let dt = self.advance_clock(t_s, nav);
        if self.start_depth_m.is_nan() && nav.z_m.is_finite() {
            self.start_depth_m = nav.z_m;
        }
        let yaw_now = if nav.yaw_rad.is_finite() {
            nav.yaw_rad
        } else {
            self.last_yaw
        };
        self.predict_distance_error(nav, dt);
        self.track_heading(yaw_now);
        if let Some(mi) = m {
            self.take_measurement(t_s, nav, yaw_now, mi, &mut ev);
        }
        self.hold_on_stale_measurements(t_s, &mut ev);
        let yaw_rate_radps = self.smooth_yaw_reference(dt);

        let yaw_err_deg = wrap_pi(yaw_now - self.psi_d).to_degrees();
        let e_t = self.bump_argument(yaw_err_deg);
        let plan_depth_m = self.cfg.depths_m[self.depth_idx.min(self.cfg.depths_m.len() - 1)];
        let depth_ref = self.depth_override_m.unwrap_or(plan_depth_m);
        let mut refs = RefInput {
            surge_mps: 0.0,
            sway_mps: 0.0,
            yaw_rad: self.psi_d,
            depth_m: depth_ref,
            yaw_rate_radps,
            surge_accel_mps2: 0.0,
            sway_accel_mps2: 0.0,
        };
        if let Some(surface) = self.aborted {
            refs.yaw_rad = self.frozen_yaw;
            refs.yaw_rate_radps = 0.0;
            if surface {
                refs.depth_m = 0.0;
                if !self.surfaced && nav.z_m.is_finite() && nav.z_m < self.cfg.depth_tol_m {
                    self.surfaced = true;
                    ev.push(GuidanceEvent::PhaseChanged {
                        from: Phase::Hold,
                        to: Phase::Done,
                    });
                }
            }
        } else if self.in_hold() {
            refs.yaw_rad = self.frozen_yaw;
            refs.yaw_rate_radps = 0.0;
            if self.stale && self.forced.is_none() && !self.paused {
                self.recover(t_s, nav, dt, &mut refs, &mut ev);
            }
        } else {
            self.run_phases(nav, dt, yaw_err_deg, e_t, &mut refs, &mut ev);
            self.count_laps(depth_ref, &mut refs, &mut ev);
            if self.phase == Phase::Done {
                refs.yaw_rad = self.frozen_yaw;
                refs.yaw_rate_radps = 0.0;
                refs.surge_mps = 0.0;
                refs.sway_mps = 0.0;
            }
        }
        let phase_out = self.published_phase();
        self.ramp_sway(dt, &mut refs);
        self.ramp_surge(dt, phase_out, &mut refs);
        self.last_phase_out = phase_out;

        GuidanceOutput {
            refs,
            yaw_ref_rad: self.psi_ref,
            distance_error_m: self.e_d,
            phase: phase_out,
            laps: self.laps,
            heading_travelled_rad: self.heading_acc,
            yaw_error_deg: yaw_err_deg,
            bump_e_t: e_t,
            events: ev,
        }
    }

    /// Records `t_s` as the time of this step and returns Δt since the
    /// previous one (never negative). The first step returns 0 and holds the
    /// current heading: ψ_d = ψ_ref = ψ.
    fn advance_clock(&mut self, t_s: f64, nav: &NavInput) -> f64 {
        let dt = match self.last_t {
            None => {
                if nav.yaw_rad.is_finite() {
                    self.psi_d = wrap_2pi(nav.yaw_rad);
                    self.psi_ref = self.psi_d;
                    self.last_yaw = nav.yaw_rad;
                }
                0.0
            }
            Some(t0) => (t_s - t0).max(0.0),
        };
        self.last_t = Some(t_s);
        dt
    }

    /// ė_d = −u (Eq. 5.29 with the sign as implemented), generalised to the
    /// velocity along the line of sight to the centre at bearing α: the
    /// closing speed u cos α + v sin α, m/s (an unknown v counts as 0); 0
    /// without `distance_prediction` or without a surge velocity.
    fn closing_speed_mps(&self, nav: &NavInput, alpha: f64) -> f64 {
        let v = if nav.v_mps.is_finite() {
            nav.v_mps
        } else {
            0.0
        };
        if self.cfg.distance_prediction && nav.u_mps.is_finite() {
            nav.u_mps * alpha.cos() + v * alpha.sin()
        } else {
            0.0
        }
    }

    /// Propagates e_d over `dt` with the closing speed, only between the
    /// measurements of an active mission (not in a stale hold, whose horizon
    /// would be unbounded).
    fn predict_distance_error(&mut self, nav: &NavInput, dt: f64) {
        // (In a recovery the vehicle moves on purpose: e_d follows it.)
        let predicting = self.last_valid_t.is_some()
            && (!self.stale || self.recovery.is_some())
            && !matches!(self.phase, Phase::Detect | Phase::Done);
        if predicting {
            self.e_d -= self.closing_speed_mps(nav, self.alpha) * dt;
        }
    }

    /// Adds the heading turned since the last step to the lap counter's
    /// total while it counts, the short way round.
    fn track_heading(&mut self, yaw_now: f64) {
        if self.counting {
            self.heading_acc += wrap_pi(yaw_now - self.last_yaw);
        }
        self.last_yaw = yaw_now;
    }

    /// A new measurement: if usable (valid, finite, newer than the last),
    /// e_d (Eq. 5.27) and ψ_ref (Eq. 5.25, 6.3–6.6) from it, the smoothing of
    /// ψ_d toward ψ_ref started (Eq. 6.7), a stale-measurement hold left and
    /// phase detect left for align.
    fn take_measurement(
        &mut self,
        t_s: f64,
        nav: &NavInput,
        yaw_now: f64,
        mi: &MeasurementInput,
        ev: &mut Vec<GuidanceEvent>,
    ) {
        let usable = mi.valid
            && mi.stamp_s.is_finite()
            && mi.alpha_rad.is_finite()
            && mi.distance_m.is_finite()
            && mi.stamp_s > self.last_stamp;
        if !usable {
            return;
        }
        self.last_stamp = mi.stamp_s;
        self.last_valid_t = Some(t_s);
        // A recovery ends where it turned the vehicle: the smoothing toward
        // the new ψ_ref starts from there.
        if let Some(r) = self.recovery.take() {
            self.frozen_yaw = r.yaw;
        }
        self.alpha = mi.alpha_rad;
        if self.start.is_none() {
            // ψ = θ + π facing the centre (see [`nominal_yaw_rate`]).
            let yaw = if mi.ping_yaw_rad.is_finite() {
                mi.ping_yaw_rad
            } else {
                yaw_now
            };
            self.start = Some(StartPoint {
                bearing_rad: wrap_2pi(yaw + mi.alpha_rad - PI),
                distance_m: mi.distance_m,
            });
        }
        // Eq. 5.27 at the ping, propagated to now.
        self.e_d = mi.distance_m
            - self.target_distance_m
            - self.closing_speed_mps(nav, mi.alpha_rad) * (t_s - mi.stamp_s).max(0.0);
        self.psi_ref = self.yaw_reference(t_s, yaw_now, mi);
        self.start_yaw_smoothing();
        if self.stale {
            self.stale = false;
            ev.push(GuidanceEvent::HoldExited(HoldReason::StaleMeasurements));
            if self.forced.is_none() {
                self.psi_d = self.frozen_yaw;
            }
        }
        if self.phase == Phase::Detect {
            self.set_phase(Phase::Align, ev);
        }
    }

    /// ψ_ref of a measurement, in [0, 2π): Eq. 5.25 with the yaw at ping
    /// time when known, plus the correction of Eq. 6.3–6.6 while swaying
    /// (its Δt from the ping to the end of the smoothing interval).
    fn yaw_reference(&self, t_s: f64, yaw_now: f64, mi: &MeasurementInput) -> f64 {
        let t_meas = self.sonar_period_s;
        let (psi_base, dt_corr) = if mi.ping_yaw_rad.is_finite() {
            (mi.ping_yaw_rad, (t_s - mi.stamp_s).max(0.0) + t_meas)
        } else {
            (yaw_now, t_meas)
        };
        let psi_ref0 = psi_base + mi.alpha_rad;
        let psi_c = if self.cfg.yaw_correction && self.last_sway != 0.0 {
            nominal_yaw_rate(self.last_sway, self.radius_m + self.target_distance_m) * dt_corr
        } else {
            0.0
        };
        wrap_2pi(psi_ref0 + psi_c)
    }

    /// Eq. 6.7: ψ_d moves linearly to the new ψ_ref over one sonar period,
    /// the short way, from ψ_d (or the frozen yaw while holding); without
    /// `yaw_smoothing` ψ_d steps to ψ_ref (unless holding).
    fn start_yaw_smoothing(&mut self) {
        let t_meas = self.sonar_period_s;
        if self.cfg.yaw_smoothing {
            let base = if self.in_hold() {
                self.frozen_yaw
            } else {
                self.psi_d
            };
            self.slope = wrap_pi(self.psi_ref - base) / t_meas;
            self.smooth_left_s = t_meas;
        } else {
            self.slope = 0.0;
            self.smooth_left_s = 0.0;
            if !self.in_hold() {
                self.psi_d = self.psi_ref;
            }
        }
    }

    /// The lost-track recovery (issue 36 item 3), once the stale hold has
    /// lasted `recovery_after_s`: its steps in order, each bounded and
    /// reported, the references of the current one in `refs`.
    fn recover(
        &mut self,
        t_s: f64,
        nav: &NavInput,
        dt: f64,
        refs: &mut RefInput,
        ev: &mut Vec<GuidanceEvent>,
    ) {
        let after_s = self.cfg.recovery_after_s;
        if after_s <= 0.0 || t_s - self.stale_since_t < after_s {
            return;
        }
        let cfg = self.cfg.clone();
        let circling = matches!(self.phase, Phase::Encircle | Phase::ChangeDepth);
        let mut r = match self.recovery {
            Some(r) => r,
            None => {
                let step = if circling && cfg.recovery_coast_m > 0.0 {
                    RecoveryStep::Coast
                } else {
                    RecoveryStep::Sweep
                };
                ev.push(GuidanceEvent::Recovery(step));
                Recovery {
                    step,
                    since_t: t_s,
                    moved_m: 0.0,
                    coasted_m: 0.0,
                    yaw0: self.frozen_yaw,
                    yaw: self.frozen_yaw,
                }
            }
        };
        let speed = |x: f64, reference: f64| {
            if x.is_finite() {
                x.abs()
            } else {
                reference.abs()
            }
        };
        let radius = self.radius_m + cfg.desired_distance_m;
        let next = match r.step {
            RecoveryStep::Coast | RecoveryStep::Retrace => {
                let coast = r.step == RecoveryStep::Coast;
                let v = if coast {
                    cfg.nominal_sway_mps
                } else {
                    -cfg.nominal_sway_mps
                };
                let rate = nominal_yaw_rate(v, radius);
                r.yaw = wrap_2pi(r.yaw + rate * dt);
                refs.sway_mps = v;
                refs.yaw_rate_radps = rate;
                // Coasting the distance PI holds the predicted stand-off;
                // retracing keeps the one backed off to.
                if coast {
                    refs.surge_mps = self.distance_pi(dt);
                }
                r.moved_m += speed(nav.v_mps, v) * dt;
                match (coast, r.moved_m >= cfg.recovery_coast_m) {
                    (true, true) => {
                        r.coasted_m = r.moved_m;
                        Some(RecoveryStep::Sweep)
                    }
                    (false, true) => Some(RecoveryStep::GiveUp),
                    _ => None,
                }
            }
            RecoveryStep::Sweep => {
                let (a, period) = (cfg.recovery_sweep_deg.to_radians(), cfg.recovery_sweep_s);
                let tau = t_s - r.since_t;
                let w = TAU / period;
                r.yaw = wrap_2pi(r.yaw0 + a * (w * tau).sin());
                refs.yaw_rate_radps = a * w * (w * tau).cos();
                (tau >= period).then_some(RecoveryStep::BackOff)
            }
            RecoveryStep::BackOff => {
                let u = -cfg.recovery_backoff_mps;
                refs.surge_mps = u;
                r.yaw = r.yaw0;
                r.moved_m += speed(nav.u_mps, u) * dt;
                (r.moved_m >= cfg.recovery_backoff_m).then_some(if r.coasted_m > 0.0 {
                    RecoveryStep::Retrace
                } else {
                    RecoveryStep::GiveUp
                })
            }
            RecoveryStep::GiveUp => None,
        };
        refs.yaw_rad = r.yaw;
        if let Some(step) = next {
            ev.push(GuidanceEvent::Recovery(step));
            r = Recovery {
                step,
                since_t: t_s,
                moved_m: 0.0,
                yaw0: r.yaw,
                ..r
            };
        }
        if r.step == RecoveryStep::GiveUp {
            self.give_up(t_s, r.yaw, refs, ev);
        } else {
            self.recovery = Some(r);
        }
    }

    /// The recovery found nothing: the plan goes on from where the vehicle
    /// is, at the next depth (still holding until a measurement, with a new
    /// recovery after `recovery_after_s`), or, after the last, done.
    fn give_up(&mut self, t_s: f64, yaw: f64, refs: &mut RefInput, ev: &mut Vec<GuidanceEvent>) {
        self.recovery = None;
        self.frozen_yaw = yaw;
        self.psi_d = yaw;
        self.counting = false;
        self.heading_acc = 0.0;
        refs.surge_mps = 0.0;
        refs.sway_mps = 0.0;
        refs.yaw_rate_radps = 0.0;
        if self.phase != Phase::Return && self.depth_idx + 1 < self.cfg.depths_m.len() {
            self.depth_idx += 1;
            refs.depth_m = self.cfg.depths_m[self.depth_idx];
            self.stale_since_t = t_s;
            self.set_phase(Phase::ChangeDepth, ev);
        } else {
            // (A return that lost the cage ends where it is.)
            self.stale = false;
            ev.push(GuidanceEvent::HoldExited(HoldReason::StaleMeasurements));
            self.set_phase(Phase::Done, ev);
        }
    }

    /// Enters the stale-measurement hold when an active mission had no valid
    /// measurement for `stale_measurement_periods` sonar periods, freezing
    /// ψ_d (unless already holding).
    fn hold_on_stale_measurements(&mut self, t_s: f64, ev: &mut Vec<GuidanceEvent>) {
        if let Some(tv) = self.last_valid_t {
            let active = !matches!(self.phase, Phase::Detect | Phase::Done);
            if active
                && !self.stale
                && t_s - tv > self.cfg.stale_measurement_periods * self.sonar_period_s
            {
                if !self.in_hold() {
                    self.frozen_yaw = self.psi_d;
                }
                self.stale = true;
                self.stale_since_t = t_s;
                ev.push(GuidanceEvent::HoldEntered(HoldReason::StaleMeasurements));
            }
        }
    }

    /// Moves ψ_d along the smoothing slope for what is left of the smoothing
    /// interval (not while holding); returns ψ̇_d over this step, rad/s (0
    /// when ψ_d did not move).
    fn smooth_yaw_reference(&mut self, dt: f64) -> f64 {
        let mut yaw_rate_radps = 0.0;
        if !self.in_hold() && self.smooth_left_s > 0.0 {
            let h = dt.min(self.smooth_left_s);
            self.psi_d = wrap_2pi(self.psi_d + self.slope * h);
            self.smooth_left_s -= h;
            if dt > 0.0 {
                yaw_rate_radps = self.slope * h / dt;
            }
        }
        yaw_rate_radps
    }

    /// e_t of Eq. 5.32 from e_d and ψ − ψ_d in degrees.
    fn bump_argument(&self, yaw_err_deg: f64) -> f64 {
        self.cfg.bump_c_d * self.e_d * self.e_d + self.cfg.bump_c_psi * yaw_err_deg * yaw_err_deg
    }

    /// The phase machine (not holding): the surge and sway references of
    /// the phase and its transitions: align → approach when |α| is small,
    /// approach → encircle at the desired condition, change depth →
    /// encircle at the new depth (`refs.depth_m`, the lap counter
    /// restarted).
    fn run_phases(
        &mut self,
        nav: &NavInput,
        dt: f64,
        yaw_err_deg: f64,
        e_t: f64,
        refs: &mut RefInput,
        ev: &mut Vec<GuidanceEvent>,
    ) {
        let condition = self.e_d.abs() < self.cfg.condition_distance_tol_m
            && yaw_err_deg.abs() < self.cfg.condition_yaw_tol_deg;
        let bump_sway = self.cfg.nominal_sway_mps * bump(e_t); // Eq. 5.34
        match self.phase {
            Phase::Detect | Phase::Done | Phase::Hold | Phase::Steps => {}
            Phase::Return => self.run_return(nav, dt, yaw_err_deg, refs, ev),
            Phase::Align => {
                if self.alpha.abs() < self.cfg.align_tol_deg.to_radians() {
                    self.set_phase(Phase::Approach, ev);
                    refs.surge_mps = self.approach_surge(dt);
                }
            }
            Phase::Approach => {
                refs.surge_mps = self.approach_surge(dt);
                if self.cfg.sway_mode == SwayMode::Bump {
                    refs.sway_mps = bump_sway;
                }
                if condition {
                    self.set_phase(Phase::Encircle, ev);
                    if self.cfg.sway_mode == SwayMode::OnCondition {
                        refs.sway_mps = self.cfg.nominal_sway_mps;
                    }
                }
            }
            Phase::Encircle => {
                refs.surge_mps = self.distance_pi(dt);
                refs.sway_mps = match self.cfg.sway_mode {
                    SwayMode::OnCondition => self.cfg.nominal_sway_mps,
                    SwayMode::Bump => bump_sway,
                };
            }
            Phase::ChangeDepth => {
                refs.surge_mps = self.distance_pi(dt);
                if (nav.z_m - refs.depth_m).abs() < self.cfg.depth_tol_m {
                    self.set_phase(Phase::Encircle, ev);
                    self.heading_acc = 0.0;
                    self.counting = true;
                }
            }
        }
    }

    /// Lap counting: counts the heading from the first sway (or encircling)
    /// on; a full turn completes a lap, stops the sway and goes to the next
    /// depth (change depth) or, after the last, to done with ψ_d frozen.
    fn count_laps(&mut self, depth_ref: f64, refs: &mut RefInput, ev: &mut Vec<GuidanceEvent>) {
        if matches!(self.phase, Phase::Approach | Phase::Encircle)
            && (refs.sway_mps != 0.0 || self.phase == Phase::Encircle)
        {
            self.counting = true;
        }
        if self.counting && self.heading_acc.abs() >= TAU {
            self.laps += 1;
            ev.push(GuidanceEvent::LapCompleted {
                laps: self.laps,
                depth_m: depth_ref,
            });
            self.counting = false;
            self.heading_acc = 0.0;
            refs.sway_mps = 0.0;
            if self.depth_idx + 1 < self.cfg.depths_m.len() {
                self.depth_idx += 1;
                refs.depth_m = self.cfg.depths_m[self.depth_idx];
                self.set_phase(Phase::ChangeDepth, ev);
            } else if self.cfg.on_plan_done == "return" && self.start.is_some() {
                self.begin_return(ev);
            } else {
                self.frozen_yaw = self.psi_d;
                refs.surge_mps = 0.0;
                self.set_phase(Phase::Done, ev);
            }
        }
    }

    /// The phase this step publishes: Hold while holding, and while an
    /// abort rises to the surface (done once there: a `mission` ends at
    /// the surface, not at the depth of the abort).
    fn published_phase(&self) -> Phase {
        if let Some(surface) = self.aborted {
            if surface && !self.surfaced {
                Phase::Hold
            } else {
                Phase::Done
            }
        } else if self.in_hold() {
            Phase::Hold
        } else {
            self.phase
        }
    }

    /// The ramp on the growth of |v_d| (`guidance.sway_accel_limit_mps2`)
    /// and the v̇_d it gives.
    fn ramp_sway(&mut self, dt: f64, refs: &mut RefInput) {
        let limit_mps2 = self.cfg.sway_accel_limit_mps2;
        refs.sway_mps = ramp_growth(self.last_sway, refs.sway_mps, limit_mps2 * dt);
        refs.sway_accel_mps2 = sway_accel(self.last_sway, refs.sway_mps, dt, limit_mps2);
        self.last_sway = refs.sway_mps;
    }

    /// The ramp on the growth of |u_d| (`guidance.surge_accel_limit_mps2`)
    /// and the u̇_d it gives, fed forward only while this step and the last
    /// were published in phase approach (or in a return's leg out: the
    /// same profile).
    fn ramp_surge(&mut self, dt: f64, phase_out: Phase, refs: &mut RefInput) {
        let up_mps2 = self.cfg.surge_accel_limit_mps2;
        let down_mps2 = 2.0 * self.cfg.approach_brake_mps2;
        // (The approach profile's phases: approach, and a return's leg out.)
        let radial = self
            .returning
            .is_some_and(|r| r.leg == ReturnLeg::Radial && self.phase == Phase::Return);
        let profiled = |p: Phase| p == Phase::Approach || (radial && p == Phase::Return);
        let in_approach = profiled(self.last_phase_out) && profiled(phase_out);
        let prev = self.last_surge;
        refs.surge_mps = ramp_growth(prev, refs.surge_mps, up_mps2 * dt);
        refs.surge_accel_mps2 =
            surge_accel(prev, refs.surge_mps, dt, in_approach, up_mps2, down_mps2);
        self.last_surge = refs.surge_mps;
    }

    /// Surge reference in phase approach: the approach profile
    /// ([`approach_profile`]) when `approach_speed_max_mps` > 0, else the
    /// thesis's distance PI.
    fn approach_surge(&mut self, dt: f64) -> f64 {
        let u_max = self.cfg.approach_speed_max_mps;
        if u_max > 0.0 {
            approach_profile(
                self.e_d,
                self.cfg.approach_gain_per_s,
                self.cfg.approach_brake_mps2,
            )
            .clamp(-u_max, u_max)
        } else {
            self.distance_pi(dt)
        }
    }

    /// Distance PI (Eq. 5.27–5.31, sign fixed: forward surge closes the
    /// distance), saturated at ±surge_ref_max with back-calculation. With
    /// u_r = K_P e_d + K_I I, saturated high (e_p = u_r − u > 0) I must shrink:
    /// İ = e_d − K_a e_p.
    fn distance_pi(&mut self, dt: f64) -> f64 {
        let lim = self.cfg.surge_ref_max_mps;
        let u_r = self.cfg.distance_kp * self.e_d + self.cfg.distance_ki * self.dist_integral;
        let u = u_r.clamp(-lim, lim);
        self.dist_integral += (self.e_d - self.ka * (u_r - u)) * dt;
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use netinspect_config::Config;

    #[test]
    fn the_post_lattice_is_the_map_s_until_seen_then_the_circular_mean_of_the_seen() {
        let spacing = 18f64.to_radians();
        let mut l = PostLattice::new(20);
        assert_eq!((l.phase_rad(), l.seen()), (0.0, 0));
        l.update(f64::NAN);
        assert_eq!(l.seen(), 0);
        // Phases around 17.5° ≡ −0.5° and 0.5° (the wrap at the spacing),
        // some given one or more spacings on: the mean is 0, not 9°.
        for (i, p) in [17.5f64, 0.5, 35.5, 18.5, -0.5, 360.5].iter().enumerate() {
            l.update(p.to_radians() + if i % 2 == 0 { 0.0 } else { spacing * 3.0 });
        }
        let d = l.phase_rad().to_degrees();
        assert!(d.min(18.0 - d) < 0.05, "{d}");
        // A lattice turned by 9°: after the window the old phase is
        // forgotten.
        for _ in 0..(4 * POST_PHASE_WINDOW) {
            l.update(9f64.to_radians());
        }
        assert!((l.phase_rad().to_degrees() - 9.0).abs() < 0.1);
        assert!(l.phase_rad() < spacing);
    }

    #[test]
    fn surge_acceleration_only_for_ramps_and_braking_in_approach() {
        // ramp within the limit: fed forward
        assert!((surge_accel(0.30, 0.35, 0.1, true, 0.5, 0.2) - 0.5).abs() < 1e-12);
        // braking: fed forward, clamped to the decrease limit
        assert!((surge_accel(0.50, 0.49, 0.1, true, 0.5, 0.2) + 0.1).abs() < 1e-12);
        assert_eq!(surge_accel(0.50, 0.30, 0.1, true, 0.5, 0.2), -0.2);
        // a step up (faster than the ramp, or no ramp configured): none
        assert_eq!(surge_accel(0.0, 0.3, 0.1, true, 0.5, 0.2), 0.0);
        assert_eq!(surge_accel(0.0, 0.03, 0.1, true, 0.0, 0.2), 0.0);
        // outside phase approach (hold, encircle, a phase change): none
        assert_eq!(surge_accel(0.30, 0.35, 0.1, false, 0.5, 0.2), 0.0);
        // no usable interval
        assert_eq!(surge_accel(0.30, 0.35, 0.0, true, 0.5, 0.2), 0.0);
        assert_eq!(surge_accel(0.30, f64::NAN, 0.1, true, 0.5, 0.2), 0.0);
    }

    #[test]
    fn sway_acceleration_is_the_ramp_growth_only() {
        assert!((sway_accel(0.10, 0.11, 0.1, 0.1) - 0.1).abs() < 1e-12);
        assert!((sway_accel(-0.10, -0.11, 0.1, 0.1) + 0.1).abs() < 1e-12);
        // a step (no ramp configured, or faster than it) is clamped to the limit
        assert_eq!(sway_accel(0.0, 0.2, 0.1, 0.0), 0.0);
        assert!((sway_accel(0.0, 0.2, 0.1, 0.1) - 0.1).abs() < 1e-12);
        // a decrease (lap end, hold) is not fed forward
        assert_eq!(sway_accel(0.2, 0.0, 0.1, 0.1), 0.0);
        assert_eq!(sway_accel(0.2, 0.2, 0.1, 0.1), 0.0);
        assert_eq!(sway_accel(0.0, 0.1, 0.0, 0.1), 0.0);
    }

    fn cfgs() -> GuidanceConfig {
        Config::default_config().unwrap().guidance
    }

    /// Kinematic world: ideal inner loops (first-order yaw and depth), a cage
    /// at (30, 0) with post radius 6.4 m, measurements every 0.8 s delivered
    /// 0.2 s after the ping with the ping-time yaw.
    struct World {
        x: f64,
        y: f64,
        z: f64,
        psi: f64,
        u: f64,
        v: f64,
        c: [f64; 2],
        r_m: f64,
        pending: Vec<(f64, MeasurementInput)>,
        blackout: Option<(f64, f64)>,
        /// Smallest true distance to the post circle after a step, m.
        d_min_m: f64,
        /// A straight net instead of the circle (issue 17): its unit normal
        /// (pointing away from the vehicle's side) and offset, n·p = c on
        /// the net.
        line: Option<([f64; 2], f64)>,
        /// After each step: x, y, distance to the net, heading to the net's
        /// normal (rad).
        log: Vec<[f64; 4]>,
    }

    impl World {
        fn new(psi_deg: f64) -> Self {
            World {
                x: 15.0,
                y: 0.0,
                z: 2.0,
                psi: psi_deg.to_radians(),
                u: 0.0,
                v: 0.0,
                c: [30.0, 0.0],
                r_m: 6.4,
                pending: vec![],
                blackout: None,
                d_min_m: f64::INFINITY,
                line: None,
                log: vec![],
            }
        }
        fn distance_m(&self) -> f64 {
            if let Some((n, c)) = self.line {
                return c - (n[0] * self.x + n[1] * self.y);
            }
            ((self.c[0] - self.x).powi(2) + (self.c[1] - self.y).powi(2)).sqrt() - self.r_m
        }
        /// NED bearing of the net's normal (of the centre, for the circle).
        fn normal_bearing(&self) -> f64 {
            match self.line {
                Some((n, _)) => n[1].atan2(n[0]),
                None => (self.c[1] - self.y).atan2(self.c[0] - self.x),
            }
        }
        fn measure(&self, t: f64) -> MeasurementInput {
            let bearing = self.normal_bearing();
            let d = self.distance_m();
            MeasurementInput {
                stamp_s: t,
                valid: true,
                alpha_rad: wrap_pi(bearing - self.psi),
                distance_m: d,
                ping_yaw_rad: wrap_2pi(self.psi),
            }
        }
        fn advance(&mut self, r: &RefInput, dt: f64) {
            let n = 10;
            let h = dt / n as f64;
            self.u = r.surge_mps;
            self.v = r.sway_mps;
            for _ in 0..n {
                self.psi += h * 1.5 * wrap_pi(r.yaw_rad - self.psi);
                let (s, c) = self.psi.sin_cos();
                self.x += h * (r.surge_mps * c - r.sway_mps * s);
                self.y += h * (r.surge_mps * s + r.sway_mps * c);
                self.z += h * (0.8 * (r.depth_m - self.z)).clamp(-0.3, 0.3);
            }
            self.d_min_m = self.d_min_m.min(self.distance_m());
            let psi_err = wrap_pi(self.psi - self.normal_bearing());
            self.log.push([self.x, self.y, self.distance_m(), psi_err]);
        }
    }

    fn run(g: &mut Guidance, w: &mut World, t_end: f64) -> Vec<(f64, GuidanceOutput)> {
        run_span(g, w, 0.0, t_end)
    }

    /// [`run`] from `t0_s` on (steps of 0.1 s, a measurement every 8th).
    fn run_span(
        g: &mut Guidance,
        w: &mut World,
        t0_s: f64,
        t_end: f64,
    ) -> Vec<(f64, GuidanceOutput)> {
        let mut out = vec![];
        let n = (t_end / 0.1).round() as usize;
        for k in (t0_s / 0.1).round() as usize..n {
            let t = k as f64 * 0.1;
            if k % 8 == 0 && !w.blackout.is_some_and(|(a, b)| t >= a && t < b) {
                let m = w.measure(t);
                w.pending.push((t + 0.2, m));
            }
            let due: Option<MeasurementInput> = w
                .pending
                .iter()
                .position(|(td, _)| *td <= t + 1e-9)
                .map(|i| w.pending.remove(i).1);
            let nav = NavInput {
                yaw_rad: wrap_2pi(w.psi),
                z_m: w.z,
                u_mps: w.u,
                v_mps: w.v,
            };
            let o = g.step(t, &nav, due.as_ref());
            w.advance(&o.refs, 0.1);
            out.push((t, o));
        }
        out
    }

    fn phases(tr: &[(f64, GuidanceOutput)]) -> Vec<Phase> {
        let mut v: Vec<Phase> = vec![];
        for (_, o) in tr {
            if v.last() != Some(&o.phase) {
                v.push(o.phase);
            }
        }
        v
    }

    #[test]
    fn a_post_too_close_removes_the_motion_toward_it_and_backs_off() {
        // Vehicle at the origin facing north, the cage centre 7.4 m ahead; a
        // post 1.0 m ahead (radius 0.15 m: clearance 0.85 m), another far.
        let centre = [7.4, 0.0];
        let posts = [[1.0, 0.0], [10.0, 10.0]];
        let keep = |pos: [f64; 2], yaw: f64, u: f64, v: f64, c: [f64; 2], p: &[[f64; 2]], req| {
            keep_clear_of_posts(pos, yaw, u, v, c, p, 0.15, req, 0.5, 0.3)
        };
        let c = keep([0.0, 0.0], 0.0, 0.3, 0.2, centre, &posts, 1.5).expect("too close");
        assert!((c.clearance_m - 0.85).abs() < 1e-12);
        // Forward (toward the post) removed, back-off 0.5 × 0.65 = 0.325 → 0.3.
        assert!((c.surge_mps + 0.3).abs() < 1e-12, "{c:?}");
        assert!((c.sway_mps - 0.2).abs() < 1e-12, "{c:?}");
        // Moving away already: kept, plus the back-off.
        let c = keep([0.0, 0.0], 0.0, -0.1, 0.0, centre, &posts, 1.0).unwrap();
        assert!((c.surge_mps - (-0.1 - 0.5 * 0.15)).abs() < 1e-12, "{c:?}");
        // Between two posts 2 m apart on the circle, 1 m outside it: the
        // back-off is outward (south), not along the circle into a gap.
        let between = [[0.0, 1.0], [0.0, -1.0]];
        let c = keep([-1.0, 0.0], 0.0, 0.0, 0.0, [6.4, 0.0], &between, 1.5).unwrap();
        assert!(c.surge_mps < 0.0 && c.sway_mps.abs() < 1e-9, "{c:?}");
        // The post ahead of a vehicle facing west (yaw −90°), the centre
        // beyond it: surge (toward it) is negative, sway kept.
        let west = -std::f64::consts::FRAC_PI_2;
        let c = keep([0.0, 0.0], west, 0.0, 0.2, [0.0, -7.4], &[[0.0, -1.0]], 1.5).unwrap();
        assert!(
            c.surge_mps < 0.0 && (c.sway_mps - 0.2).abs() < 1e-9,
            "{c:?}"
        );
        // Far enough: untouched.
        assert!(keep([0.0, 0.0], 0.0, 0.3, 0.0, centre, &posts, 0.8).is_none());
        assert!(keep([0.0, 0.0], 0.0, 0.3, 0.0, centre, &[], 1.5).is_none());
    }

    #[test]
    fn bump_function_values() {
        assert_eq!(bump(0.0), 1.0);
        assert!((bump(0.5) - (1.0f64 - 1.0 / 0.75).exp()).abs() < 1e-12);
        assert_eq!(bump(1.0), 0.0);
        assert_eq!(bump(3.0), 0.0);
        assert!(bump(0.999) < 1e-100);
    }

    #[test]
    fn nominal_yaw_rate_sign() {
        // Sway to starboard while facing the centre: from (15,0) facing north
        // to the centre at (30,0) the vehicle moves east; its bearing from the
        // centre θ = π grows... the yaw decreases: ψ̇ = −v/R.
        let r = nominal_yaw_rate(0.2, 8.9);
        assert!((r + 0.2 / 8.9).abs() < 1e-12);
        // Geometric check: one small step east from (21.1, 0) at R = 8.9.
        let (cx, rr) = (30.0, 8.9);
        let (x0, y0) = (cx - rr, 0.0f64);
        let (x1, y1) = (x0, y0 + 0.2 * 0.1);
        let psi0 = (0.0 - y0).atan2(cx - x0);
        let psi1 = (0.0 - y1).atan2(cx - x1);
        assert!(((psi1 - psi0) / 0.1 - r).abs() < 1e-4);
    }

    #[test]
    fn align_before_approach_then_encircle_on_condition() {
        let gc = cfgs();
        let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
        let mut w = World::new(50.0); // facing 50° away from the cage
        let tr = run(&mut g, &mut w, 120.0);
        let ph = phases(&tr);
        assert_eq!(
            &ph[..4],
            &[
                Phase::Detect,
                Phase::Align,
                Phase::Approach,
                Phase::Encircle
            ],
            "{ph:?}"
        );
        for (_, o) in &tr {
            match o.phase {
                Phase::Detect | Phase::Align => {
                    assert_eq!(o.refs.surge_mps, 0.0);
                    assert_eq!(o.refs.sway_mps, 0.0);
                }
                Phase::Approach => {
                    assert_eq!(o.refs.sway_mps, 0.0, "no sway before the condition");
                    assert!(o.refs.surge_mps.abs() <= gc.approach_speed_max_mps + 1e-12);
                }
                Phase::Encircle => assert!(o.refs.sway_mps > 0.0 && o.refs.sway_mps <= 0.2),
                _ => {}
            }
        }
        // The sway reference ramps to v_n at sway_accel_limit_mps2, then stays.
        let sway: Vec<(f64, f64)> = tr
            .iter()
            .filter(|(_, o)| o.phase == Phase::Encircle)
            .map(|(t, o)| (*t, o.refs.sway_mps))
            .collect();
        let t0 = sway[0].0;
        for w in sway.windows(2) {
            let rate = (w[1].1 - w[0].1) / (w[1].0 - w[0].0);
            assert!(
                rate >= 0.0 && rate <= gc.sway_accel_limit_mps2 + 1e-9,
                "{rate}"
            );
        }
        let ramp_s = 0.2 / gc.sway_accel_limit_mps2;
        for (t, s) in &sway {
            if *t > t0 + ramp_s + 0.15 {
                assert_eq!(*s, 0.2, "at {t}");
            }
        }
        // cruise of the approach profile at the start, then the distance converges
        assert!(tr
            .iter()
            .any(|(_, o)| (o.refs.surge_mps - gc.approach_speed_max_mps).abs() < 1e-12));
        let first_approach = tr.iter().find(|(_, o)| o.phase == Phase::Approach).unwrap();
        assert!(first_approach.1.yaw_error_deg.abs() < 10.0);
        let last = &tr.last().unwrap().1;
        assert!(
            last.distance_error_m.abs() < 0.15,
            "{}",
            last.distance_error_m
        );
        // facing the centre while circling (yaw correction + smoothing)
        let bearing = (w.c[1] - w.y).atan2(w.c[0] - w.x);
        assert!(wrap_pi(bearing - w.psi).abs() < 5f64.to_radians());
    }

    #[test]
    fn approach_profile_joins_smoothly_and_brakes_to_the_join() {
        let (k, a) = (0.3, 0.1);
        let lin = a / (k * k);
        for side in [-1.0, 1.0] {
            let e = side * lin;
            let below = approach_profile(e * (1.0 - 1e-9), k, a);
            let above = approach_profile(e * (1.0 + 1e-9), k, a);
            assert!((below - k * e).abs() < 1e-8 && (above - k * e).abs() < 1e-8);
            // slope k on both sides of the join
            let h = 1e-6;
            let s_in =
                (approach_profile(e, k, a) - approach_profile(e - side * h, k, a)) / (side * h);
            let s_out =
                (approach_profile(e + side * h, k, a) - approach_profile(e, k, a)) / (side * h);
            assert!(
                (s_in - k).abs() < 1e-4 && (s_out - k).abs() < 1e-4,
                "{s_in} {s_out}"
            );
        }
        // From the profile's speed at e, braking at a reaches the join's speed
        // k·lin exactly at the join: (u² − (k lin)²)/(2a) = e − lin.
        for e in [1.2, 2.0, 6.1, 20.0] {
            let u = approach_profile(e, k, a);
            let brake_m = (u * u - (k * lin).powi(2)) / (2.0 * a);
            assert!((brake_m - (e - lin)).abs() < 1e-9, "{e}: {brake_m}");
            assert_eq!(approach_profile(-e, k, a), -u);
        }
        assert_eq!(approach_profile(0.0, k, a), 0.0);
    }

    /// Runs 60 s from the start (approach, then encircling); returns the
    /// trace and the smallest true distance error seen (negative = overshoot).
    fn approach(gc: &GuidanceConfig) -> (Vec<(f64, GuidanceOutput)>, f64) {
        let mut g = Guidance::new(gc, 6.4, 0.8).unwrap();
        let mut w = World::new(0.0);
        let tr = run(&mut g, &mut w, 60.0);
        (tr, w.d_min_m - gc.desired_distance_m)
    }

    #[test]
    fn approach_profile_ramps_cruises_and_brakes_without_overshoot() {
        let gc = cfgs();
        assert!(gc.approach_speed_max_mps > gc.surge_ref_max_mps);
        let (tr, e_min) = approach(&gc);
        let surge: Vec<(f64, f64)> = tr.iter().map(|(t, o)| (*t, o.refs.surge_mps)).collect();
        for w in surge.windows(2) {
            let rate = (w[1].1 - w[0].1) / (w[1].0 - w[0].0);
            assert!(
                rate <= gc.surge_accel_limit_mps2 + 1e-9,
                "ramp {rate} at {}",
                w[1].0
            );
        }
        let top = surge.iter().map(|x| x.1).fold(0.0, f64::max);
        assert!((top - gc.approach_speed_max_mps).abs() < 1e-12, "{top}");
        assert!(e_min > -0.05, "overshoot {e_min} m");
        let t_enc = |tr: &[(f64, GuidanceOutput)]| {
            tr.iter()
                .find(|(_, o)| o.phase == Phase::Encircle)
                .map(|x| x.0)
        };
        // The thesis's approach (PI capped at 0.3 m/s, steps, held e_d).
        let mut thesis = gc.clone();
        thesis.approach_speed_max_mps = 0.0;
        thesis.surge_accel_limit_mps2 = 0.0;
        thesis.distance_prediction = false;
        let (tr_t, e_min_t) = approach(&thesis);
        let top_t = tr_t.iter().map(|x| x.1.refs.surge_mps).fold(0.0, f64::max);
        assert_eq!(top_t, thesis.surge_ref_max_mps);
        assert!(e_min_t > -0.05, "thesis overshoot {e_min_t} m");
        let (a, b) = (t_enc(&tr).unwrap(), t_enc(&tr_t).unwrap());
        assert!(a < b - 5.0, "profile encircles at {a} s, thesis at {b} s");
    }

    #[test]
    fn distance_error_is_propagated_between_measurements() {
        let mut gc = cfgs();
        let m = MeasurementInput {
            stamp_s: 0.0,
            valid: true,
            alpha_rad: 0.0,
            distance_m: 6.0,
            ping_yaw_rad: 0.0,
        };
        for predict in [true, false] {
            gc.distance_prediction = predict;
            let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
            let nav = |u| NavInput {
                yaw_rad: 0.0,
                z_m: 2.0,
                u_mps: u,
                v_mps: 0.0,
            };
            // received 0.2 s after the ping, moving at 0.5 m/s
            g.step(0.0, &nav(0.5), None);
            let o = g.step(0.2, &nav(0.5), Some(&m));
            let e0 = 6.0 - gc.desired_distance_m;
            let want = if predict { e0 - 0.1 } else { e0 };
            assert!((o.distance_error_m - want).abs() < 1e-12, "{predict}");
            let o = g.step(0.3, &nav(0.5), None);
            let want = if predict { e0 - 0.15 } else { e0 };
            assert!((o.distance_error_m - want).abs() < 1e-12, "{predict}");
            // unknown surge: held
            let o = g.step(0.4, &nav(f64::NAN), None);
            assert!((o.distance_error_m - want).abs() < 1e-12, "{predict}");
            // no propagation once the measurements are stale (hold after
            // 1.5 periods = 1.2 s without one): e_d stays where the hold found it
            let mut at_hold = None;
            for k in 5..30 {
                let o = g.step(f64::from(k) * 0.1, &nav(0.5), None);
                if o.phase == Phase::Hold {
                    let e = *at_hold.get_or_insert(o.distance_error_m);
                    assert_eq!(o.distance_error_m, e, "{predict}: moved in hold");
                }
            }
            assert!(at_hold.is_some(), "{predict}: never held");
        }
        // Off the axis the closing speed is the velocity along the line of
        // sight: u cos α + v sin α.
        gc.distance_prediction = true;
        let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
        let nav = NavInput {
            yaw_rad: 0.0,
            z_m: 2.0,
            u_mps: 0.3,
            v_mps: 0.4,
        };
        let alpha = 0.5f64;
        g.step(0.0, &nav, None);
        let o = g.step(
            0.1,
            &nav,
            Some(&MeasurementInput {
                alpha_rad: alpha,
                ..m
            }),
        );
        let e0 = 6.0 - gc.desired_distance_m;
        let closing = 0.3 * alpha.cos() + 0.4 * alpha.sin();
        assert!((o.distance_error_m - (e0 - closing * 0.1)).abs() < 1e-12);
    }

    #[test]
    fn ramp_growth_limits_growth_and_reversals_only() {
        let s = 0.05;
        assert_eq!(ramp_growth(0.0, 0.7, s), 0.05);
        assert_eq!(ramp_growth(0.3, 0.7, s), 0.35);
        // decreases toward 0 are immediate
        assert_eq!(ramp_growth(0.7, 0.2, s), 0.2);
        assert_eq!(ramp_growth(0.7, 0.0, s), 0.0);
        assert_eq!(ramp_growth(-0.7, -0.1, s), -0.1);
        // a reversal drops to 0 at once and then grows at the limit
        assert_eq!(ramp_growth(0.3, -0.3, s), -0.05);
        assert_eq!(ramp_growth(-0.3, 0.2, s), 0.05);
        // no limit
        assert_eq!(ramp_growth(0.0, 0.7, 0.0), 0.7);
    }

    #[test]
    fn bump_mode_ramps_sway() {
        let mut gc = cfgs();
        gc.sway_mode = SwayMode::Bump;
        gc.nominal_sway_mps = 0.5;
        gc.desired_distance_m = 5.0;
        gc.sway_accel_limit_mps2 = 0.0; // Eq. 5.34 exactly
        let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
        let mut w = World::new(0.0);
        let tr = run(&mut g, &mut w, 60.0);
        // sway starts during Approach, smaller than v_n, and grows
        let in_approach: Vec<f64> = tr
            .iter()
            .filter(|(_, o)| o.phase == Phase::Approach)
            .map(|(_, o)| o.refs.sway_mps)
            .collect();
        assert!(
            in_approach.iter().any(|s| *s > 0.0 && *s < 0.5),
            "{in_approach:?}"
        );
        for (_, o) in &tr {
            let expect = 0.5 * bump(o.bump_e_t);
            if matches!(o.phase, Phase::Approach | Phase::Encircle) {
                assert!((o.refs.sway_mps - expect).abs() < 1e-12);
            }
            assert!(o.refs.sway_mps >= 0.0 && o.refs.sway_mps <= 0.5);
        }
        // no sway while |e_d| ≥ 1 m (e_t ≥ 1)
        for (_, o) in &tr {
            if o.distance_error_m.abs() >= 1.0 {
                assert_eq!(o.refs.sway_mps, 0.0);
            }
        }
        assert!(tr.last().unwrap().1.refs.sway_mps > 0.45);
    }

    #[test]
    fn t7_depth_schedule_and_laps() {
        let mut gc = cfgs();
        gc.nominal_sway_mps = 0.5;
        gc.depths_m = vec![1.5, 2.5, 4.0];
        let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
        let mut w = World::new(0.0);
        w.z = 1.5;
        let tr = run(&mut g, &mut w, 600.0);
        let ph = phases(&tr);
        assert_eq!(
            ph,
            vec![
                Phase::Detect, // already facing the centre: Align lasts 0 steps
                Phase::Approach,
                Phase::Encircle,
                Phase::ChangeDepth,
                Phase::Encircle,
                Phase::ChangeDepth,
                Phase::Encircle,
                Phase::Done
            ]
        );
        let laps: Vec<(u32, f64)> = tr
            .iter()
            .flat_map(|(_, o)| o.events.iter())
            .filter_map(|e| match e {
                GuidanceEvent::LapCompleted { laps, depth_m } => Some((*laps, *depth_m)),
                _ => None,
            })
            .collect();
        assert_eq!(laps, vec![(1, 1.5), (2, 2.5), (3, 4.0)]);
        for (_, o) in &tr {
            if o.phase == Phase::ChangeDepth {
                assert_eq!(o.refs.sway_mps, 0.0);
            }
            if o.phase == Phase::Done {
                assert_eq!(o.refs.sway_mps, 0.0);
                assert_eq!(o.refs.surge_mps, 0.0);
                assert_eq!(o.refs.depth_m, 4.0);
            }
        }
        // one lap ≈ 2π(r_m + d)/v_n = 112 s of encircling per depth
        let enc = tr
            .iter()
            .filter(|(_, o)| o.phase == Phase::Encircle)
            .count() as f64
            * 0.1;
        assert!((enc - 3.0 * 112.0).abs() < 25.0, "{enc}");
        assert!((w.z - 4.0).abs() < 0.1);
    }

    #[test]
    fn the_operator_pauses_resumes_only_with_a_track_and_aborts_for_good() {
        let mut g = Guidance::new(&cfgs(), 6.4, 0.8).unwrap();
        // No valid measurement yet: a pause is taken, a resume is not.
        assert!(g.pause().is_ok());
        assert!(g.in_hold());
        assert!(g.pause().unwrap_err().contains("already"));
        assert!(g.resume().unwrap_err().contains("no valid track"));
        assert!(g.set_depths(&[]).is_err());
        assert!(g.set_depths(&[2.0, 0.1]).unwrap_err().contains("0.1"));
        assert!(g.set_depths(&[2.0, 3.5]).is_ok());
        g.last_valid_t = Some(1.0);
        assert!(g.resume().is_ok());
        assert!(!g.in_hold());
        assert!(g.resume().unwrap_err().contains("not paused"));
        // The abort: done for good, nothing more taken.
        assert!(g.abort(true).is_ok());
        assert!(g.aborted());
        assert!(g.abort(false).is_err());
        assert!(g.pause().is_err() && g.resume().is_err() && g.set_depths(&[2.0]).is_err());
        // Surfacing: the depth reference is 0, surge and sway stopped.
        let nav = NavInput {
            yaw_rad: 0.0,
            z_m: 2.0,
            u_mps: 0.0,
            v_mps: 0.0,
        };
        let out = g.step(2.0, &nav, None);
        assert_eq!(out.refs.depth_m, 0.0);
        // Holding on the way up; done at the surface.
        assert_eq!(out.phase, Phase::Hold);
        assert_eq!((out.refs.surge_mps, out.refs.sway_mps), (0.0, 0.0));
        let up = NavInput { z_m: 0.05, ..nav };
        assert_eq!(g.step(2.1, &up, None).phase, Phase::Done);
        assert_eq!(g.step(2.2, &nav, None).phase, Phase::Done, "for good");
    }

    /// The events of guidance's return legs in a trace, in order.
    fn return_legs(tr: &[(f64, GuidanceOutput)]) -> Vec<ReturnLeg> {
        tr.iter()
            .flat_map(|(_, o)| o.events.iter())
            .filter_map(|e| match e {
                GuidanceEvent::Return(l) => Some(*l),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_operator_s_return_goes_around_the_short_way_then_out_and_up_to_the_start() {
        let mut gc = cfgs();
        gc.depths_m = vec![3.0];
        let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
        // Nothing acquired yet: no start to go back to.
        assert!(g.return_to_start().unwrap_err().contains("never acquired"));
        let mut w = World::new(0.0);
        let (x0, y0, z0) = (w.x, w.y, w.z);
        let before = run(&mut g, &mut w, 200.0);
        assert_eq!(before.last().unwrap().1.phase, Phase::Encircle);
        // Past half a lap: the short way back is the other way round.
        let theta = |w: &World| (w.y - w.c[1]).atan2(w.x - w.c[0]);
        let (theta0, theta_cmd) = (PI, theta(&w));
        let arc_left = wrap_pi(theta0 - theta_cmd);
        assert!(arc_left.abs() > 20f64.to_radians(), "{arc_left}");
        assert!(g.pause().is_ok());
        let said = g.return_to_start().unwrap();
        assert!(said.contains("around"), "{said}");
        assert!(g.return_to_start().unwrap_err().contains("already"));
        assert!(!g.in_hold(), "the return leaves the pause");
        w.d_min_m = f64::INFINITY;
        let mut swept = 0.0;
        let mut last = theta(&w);
        let mut tr = vec![];
        let mut t = 200.0;
        while t < 900.0 && g.mission_phase() != Phase::Done {
            let part = run_span(&mut g, &mut w, t, t + 1.0);
            t += 1.0;
            swept += wrap_pi(theta(&w) - last);
            last = theta(&w);
            tr.extend(part);
        }
        assert_eq!(g.mission_phase(), Phase::Done, "not back by {t} s");
        assert_eq!(
            return_legs(&tr),
            vec![
                ReturnLeg::Arc,
                ReturnLeg::Radial,
                ReturnLeg::Climb,
                ReturnLeg::Arrived
            ]
        );
        // The short way, never closer to the net than the inspection.
        assert!(swept * arc_left > 0.0 && swept.abs() < arc_left.abs() + 0.1);
        assert!(w.d_min_m > gc.desired_distance_m - 0.3, "{}", w.d_min_m);
        let miss_m = ((w.x - x0).powi(2) + (w.y - y0).powi(2)).sqrt();
        eprintln!(
            "return: {:.1} deg to go, {:.1} deg swept, back at {t:.0} s, {miss_m:.3} m \
             from the start, {:.2} m deep, {:.2} m from the net at the closest",
            arc_left.to_degrees(),
            swept.to_degrees(),
            w.z,
            w.d_min_m
        );
        assert!(miss_m < 0.4, "{miss_m} m from the start ({}, {})", w.x, w.y);
        assert!((w.z - z0).abs() < 0.15, "{} m", w.z);
        // Done there: held, and the depth stays the start's.
        let after = run_span(&mut g, &mut w, t, t + 20.0);
        let o = &after.last().unwrap().1;
        assert_eq!((o.phase, o.refs.depth_m), (Phase::Done, z0));
        assert_eq!((o.refs.surge_mps, o.refs.sway_mps), (0.0, 0.0));
        assert!(g.return_to_start().unwrap_err().contains("at the start"));
    }

    /// The world's inspection up to `t_cmd_s`, the operator's return then,
    /// run to done: (the arc from the vehicle's bearing about the centre
    /// to the start's at the command, the arc it swept, its inspection's
    /// arc up to the command, its miss from the start in m), arcs in rad.
    fn returned_from(t_cmd_s: f64) -> (f64, f64, f64, f64) {
        let mut g = Guidance::new(&cfgs(), 6.4, 0.8).unwrap();
        let mut w = World::new(0.0);
        let theta = |w: &World| (w.y - w.c[1]).atan2(w.x - w.c[0]);
        let mut inspected = 0.0;
        let mut last = theta(&w);
        let mut t = 0.0;
        while t < t_cmd_s {
            run_span(&mut g, &mut w, t, t + 1.0);
            t += 1.0;
            inspected += wrap_pi(theta(&w) - last);
            last = theta(&w);
        }
        let arc_left = wrap_pi(PI - theta(&w));
        g.return_to_start().unwrap();
        let mut swept = 0.0;
        while t < t_cmd_s + 600.0 && g.mission_phase() != Phase::Done {
            run_span(&mut g, &mut w, t, t + 1.0);
            t += 1.0;
            swept += wrap_pi(theta(&w) - last);
            last = theta(&w);
        }
        assert_eq!(g.mission_phase(), Phase::Done, "not back by {t} s");
        let miss_m = ((w.x - 15.0).powi(2) + w.y.powi(2)).sqrt();
        (arc_left, swept, inspected, miss_m)
    }

    #[test]
    fn the_return_turns_the_short_way_on_either_side_of_half_a_lap() {
        // A lap is about 280 s: at 100 s the short way is back the way it
        // came, at 200 s on round the way it went.
        let (early, late) = (returned_from(100.0), returned_from(200.0));
        for (arc, swept, inspected, miss_m) in [early, late] {
            assert!(arc.abs() > 30f64.to_radians(), "{arc}");
            assert!(
                swept * arc > 0.0 && swept.abs() < arc.abs() + 0.1,
                "swept {swept} for {arc}"
            );
            assert!(inspected.abs() > 0.5, "{inspected}");
            assert!(miss_m < 0.4, "{miss_m} m from the start");
        }
        assert!(early.1 * early.2 < 0.0, "early: back the way it came");
        assert!(late.1 * late.2 > 0.0, "late: on the way it went");
    }

    #[test]
    fn the_plan_may_end_with_a_return_and_a_lost_cage_ends_it_where_it_is() {
        let mut gc = cfgs();
        gc.on_plan_done = "return".into();
        let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
        let mut w = World::new(0.0);
        let tr = run(&mut g, &mut w, 500.0);
        let ph = phases(&tr);
        assert_eq!(
            &ph[ph.len() - 3..],
            &[Phase::Encircle, Phase::Return, Phase::Done],
            "{ph:?}"
        );
        assert_eq!(tr.last().unwrap().1.laps, 1);
        let miss_m = ((w.x - 15.0).powi(2) + w.y.powi(2)).sqrt();
        assert!(miss_m < 0.4, "{miss_m} m from the start");
        // A return that loses the cage: the hold, the recovery, then done
        // where it is (not the next depth).
        let mut gc = cfgs();
        gc.depths_m = vec![2.0, 3.0];
        let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
        let mut w = World::new(0.0);
        run(&mut g, &mut w, 150.0);
        assert!(g.return_to_start().is_ok());
        w.blackout = Some((151.0, 1e9));
        let tr = run_span(&mut g, &mut w, 150.0, 400.0);
        assert_eq!(g.mission_phase(), Phase::Done);
        assert!(!tr.iter().any(|(_, o)| o.phase == Phase::ChangeDepth));
        assert!(g.return_to_start().unwrap_err().contains("lost the cage"));
        // After the plan (phase done, no stale hold kept there), a return
        // needs a track as fresh as anywhere.
        let mut g = Guidance::new(&cfgs(), 6.4, 0.8).unwrap();
        let mut w = World::new(0.0);
        run(&mut g, &mut w, 400.0);
        assert_eq!(g.mission_phase(), Phase::Done);
        w.blackout = Some((400.0, 1e9));
        run_span(&mut g, &mut w, 400.0, 410.0);
        assert!(g.return_to_start().unwrap_err().contains("no valid track"));
    }

    #[test]
    fn stale_measurements_hold_and_recover() {
        // The plain hold (no recovery within its 10 s).
        let gc = GuidanceConfig {
            recovery_after_s: 0.0,
            ..cfgs()
        };
        let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
        let mut w = World::new(0.0);
        w.blackout = Some((100.0, 110.0));
        let tr = run(&mut g, &mut w, 130.0);
        let ev: Vec<(f64, GuidanceEvent)> = tr
            .iter()
            .flat_map(|(t, o)| o.events.iter().map(|e| (*t, e.clone())))
            .filter(|(_, e)| {
                matches!(
                    e,
                    GuidanceEvent::HoldEntered(_) | GuidanceEvent::HoldExited(_)
                )
            })
            .collect();
        assert_eq!(ev.len(), 2, "{ev:?}");
        assert_eq!(
            ev[0].1,
            GuidanceEvent::HoldEntered(HoldReason::StaleMeasurements)
        );
        assert_eq!(
            ev[1].1,
            GuidanceEvent::HoldExited(HoldReason::StaleMeasurements)
        );
        // last ping 99.2 s: hold once it is stale_measurement_periods × 0.8 s old
        let due = 99.2 + gc.stale_measurement_periods * 0.8;
        assert!(
            ev[0].0 > due - 0.05 && ev[0].0 < due + 0.35,
            "{} vs {due}",
            ev[0].0
        );
        assert!((ev[1].0 - 110.6).abs() < 0.15, "{}", ev[1].0);
        let held: Vec<&GuidanceOutput> = tr
            .iter()
            .filter(|(t, _)| *t > ev[0].0 && *t < ev[1].0)
            .map(|(_, o)| o)
            .collect();
        let y0 = held[0].refs.yaw_rad;
        for o in &held {
            assert_eq!(o.phase, Phase::Hold);
            assert_eq!(o.refs.sway_mps, 0.0);
            assert_eq!(o.refs.surge_mps, 0.0);
            assert_eq!(o.refs.yaw_rad, y0);
        }
        let after = &tr.iter().find(|(t, _)| *t > ev[1].0 + 0.05).unwrap().1;
        assert_eq!(after.phase, Phase::Encircle);
        // sway ramps up again from 0 after the hold
        assert!(after.refs.sway_mps > 0.0 && after.refs.sway_mps < 0.2);
        let later = &tr.iter().find(|(t, _)| *t > ev[1].0 + 2.5).unwrap().1;
        assert_eq!(later.refs.sway_mps, 0.2);
    }

    /// Issue 36 item 3: the net never comes back (a blackout to the end),
    /// and the hold still ends: coast along the predicted circle, sweep,
    /// back off, retrace, give up; the next depth gets its own recovery,
    /// and the mission is done, all within a bounded time.
    #[test]
    fn a_hold_without_data_recovers_step_by_step_and_the_plan_goes_on() {
        let gc = GuidanceConfig {
            depths_m: vec![2.0, 4.0],
            ..cfgs()
        };
        let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
        let mut w = World::new(0.0);
        w.blackout = Some((100.0, f64::INFINITY));
        let tr = run(&mut g, &mut w, 400.0);
        let steps: Vec<(f64, RecoveryStep)> = tr
            .iter()
            .flat_map(|(t, o)| o.events.iter().map(move |e| (*t, e.clone())))
            .filter_map(|(t, e)| match e {
                GuidanceEvent::Recovery(s) => Some((t, s)),
                _ => None,
            })
            .collect();
        use RecoveryStep::*;
        let names: Vec<RecoveryStep> = steps.iter().map(|s| s.1).collect();
        // (The second depth's recovery, in change depth, coasts too.)
        assert_eq!(
            names,
            vec![Coast, Sweep, BackOff, Retrace, GiveUp, Coast, Sweep, BackOff, Retrace, GiveUp],
            "{steps:?}"
        );
        // The first step waits recovery_after_s into the hold.
        let hold_t = 99.2 + gc.stale_measurement_periods * 0.8;
        assert!(
            (steps[0].0 - hold_t - gc.recovery_after_s).abs() < 0.35,
            "{steps:?}"
        );
        // Coasting sways along the circle the whole time.
        let coast: Vec<&GuidanceOutput> = tr
            .iter()
            .filter(|(t, _)| *t > steps[0].0 + 3.0 && *t < steps[1].0)
            .map(|(_, o)| o)
            .collect();
        assert!(!coast.is_empty());
        for o in &coast {
            assert_eq!(o.phase, Phase::Hold);
            assert!((o.refs.sway_mps - gc.nominal_sway_mps).abs() < 1e-9);
            assert!(o.refs.yaw_rate_radps < 0.0);
        }
        // The sweep turns the heading ±recovery_sweep_deg.
        let yaws: Vec<f64> = tr
            .iter()
            .filter(|(t, _)| *t > steps[1].0 && *t < steps[2].0)
            .map(|(_, o)| {
                wrap_pi(
                    o.refs.yaw_rad
                        - tr.iter()
                            .find(|(t, _)| *t >= steps[1].0)
                            .unwrap()
                            .1
                            .refs
                            .yaw_rad,
                )
            })
            .collect();
        let span = yaws.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - yaws.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(
            (span.to_degrees() - 2.0 * gc.recovery_sweep_deg).abs() < 2.0,
            "{span}"
        );
        // Backing off: negative surge.
        let back = &tr.iter().find(|(t, _)| *t > steps[2].0 + 3.0).unwrap().1;
        assert!(back.refs.surge_mps < 0.0);
        // The plan went on: the second depth, then done.
        let last = &tr.last().unwrap().1;
        assert_eq!(last.phase, Phase::Done);
        assert_eq!(last.refs.depth_m, 4.0);
        let done_t = tr.iter().find(|(_, o)| o.phase == Phase::Done).unwrap().0;
        assert!(done_t < 300.0, "{done_t}");
        // Never closer to the net than the stand-off minus half a metre.
        assert!(w.d_min_m > gc.desired_distance_m - 0.5, "{}", w.d_min_m);
    }

    #[test]
    fn external_hold() {
        let gc = cfgs();
        let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
        let mut w = World::new(0.0);
        run(&mut g, &mut w, 60.0);
        g.force_hold("rate ratio 3.1 < 5");
        let nav = NavInput {
            yaw_rad: w.psi,
            z_m: w.z,
            u_mps: w.u,
            v_mps: w.v,
        };
        let o = g.step(60.0, &nav, None);
        assert_eq!(o.phase, Phase::Hold);
        assert_eq!(
            o.events,
            vec![GuidanceEvent::HoldEntered(HoldReason::External(
                "rate ratio 3.1 < 5".into()
            ))]
        );
        assert_eq!(o.refs.sway_mps, 0.0);
        g.release_hold();
        let o = g.step(60.1, &nav, None);
        assert_ne!(o.phase, Phase::Hold);
        assert_eq!(o.events.len(), 1);
    }

    #[test]
    fn yaw_desired_wraps_across_zero() {
        let gc = cfgs();
        let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
        let yaw0 = 350f64.to_radians();
        let nav = NavInput {
            yaw_rad: yaw0,
            z_m: 2.0,
            u_mps: f64::NAN,
            v_mps: f64::NAN,
        };
        let o = g.step(0.0, &nav, None);
        assert!((o.refs.yaw_rad - yaw0).abs() < 1e-12);
        let m = MeasurementInput {
            stamp_s: 0.0,
            valid: true,
            alpha_rad: 20f64.to_radians(),
            distance_m: 8.0,
            ping_yaw_rad: yaw0,
        };
        let mut seen = vec![];
        for k in 1..=12 {
            let o = g.step(0.1 * k as f64, &nav, if k == 1 { Some(&m) } else { None });
            assert!((0.0..TAU).contains(&o.refs.yaw_rad));
            seen.push(o.refs.yaw_rad.to_degrees());
        }
        // passes 350 → 360/0 → 10 the short way, linearly over 0.8 s
        assert!(
            seen.iter().all(|d| *d >= 349.9 || *d <= 10.0 + 1e-9),
            "{seen:?}"
        );
        assert!(
            (seen[3] - 0.0).abs() < 1e-6 || (seen[3] - 360.0).abs() < 1e-6,
            "{seen:?}"
        );
        assert!((seen.last().unwrap() - 10.0).abs() < 1e-9);
        assert!((o_ref(&mut g) - 10.0).abs() < 1e-9);
    }

    fn o_ref(g: &mut Guidance) -> f64 {
        g.psi_ref.to_degrees()
    }

    #[test]
    fn lap_counting_from_heading() {
        let gc = cfgs();
        let mut g = Guidance::new(&gc, 6.4, 0.8).unwrap();
        // Force Encircle directly: feed measurements at the desired condition.
        let mut t = 0.0;
        let mut yaw: f64 = 0.0;
        let mut laps_at = vec![];
        for k in 0..4000 {
            let m = MeasurementInput {
                stamp_s: t,
                valid: true,
                alpha_rad: 0.0,
                distance_m: 2.5,
                ping_yaw_rad: f64::NAN,
            };
            let nav = NavInput {
                yaw_rad: wrap_2pi(yaw),
                z_m: 2.0,
                u_mps: 0.0,
                v_mps: 0.0,
            };
            let o = g.step(t, &nav, if k % 8 == 0 { Some(&m) } else { None });
            if o.events
                .iter()
                .any(|e| matches!(e, GuidanceEvent::LapCompleted { .. }))
            {
                laps_at.push(o.laps);
            }
            if o.phase == Phase::Encircle {
                yaw -= 0.01; // turning at −0.1 rad/s
            }
            t += 0.1;
        }
        assert_eq!(laps_at, vec![1]);
        assert_eq!(g.mission_phase(), Phase::Done);
    }

    #[test]
    fn step_schedule() {
        assert_eq!(step_references(0.0).surge_mps, 0.0);
        assert_eq!(step_references(10.0).surge_mps, 0.2);
        assert_eq!(step_references(25.0).surge_mps, 0.4);
        assert_eq!(step_references(50.0).sway_mps, 0.2);
        assert!((step_references(100.0).yaw_rad - 90f64.to_radians()).abs() < 1e-12);
        assert_eq!(step_references(30.0).depth_m, 3.0);
        assert_eq!(step_references(STEPS_DURATION_S).depth_m, 2.5);
    }

    #[test]
    fn bad_config_rejected() {
        let mut gc = cfgs();
        gc.depths_m.clear();
        assert!(Guidance::new(&gc, 6.4, 0.8).is_err());
    }

    /// Issue 17: net following in the kinematic world, with the
    /// measurement the detector's wall model gives (the distance along the
    /// net's normal and the normal's bearing): from 10 m off the net the
    /// vehicle approaches, then holds 1.5 m while moving along it at
    /// v_n, facing it, on a straight net and on a 50 m pen's.
    #[test]
    fn following_a_straight_and_a_curved_net() {
        for straight in [true, false] {
            let mut gc = cfgs();
            gc.desired_distance_m = 1.5;
            let (radius_m, t_end) = if straight {
                (1e6, 300.0)
            } else {
                (25.0, 900.0)
            };
            let mut g = Guidance::new(&gc, radius_m, 0.8).unwrap();
            let mut w = World::new(20.0);
            if straight {
                // The net: the line x = 25 (normal north).
                w.line = Some(([1.0, 0.0], 25.0));
            } else {
                w.c = [50.0, 0.0];
                w.r_m = 25.0;
            }
            let tr = run(&mut g, &mut w, t_end);
            let what = if straight { "straight" } else { "curved" };
            let enc: Vec<usize> = (0..tr.len())
                .filter(|k| tr[*k].1.phase == Phase::Encircle)
                .collect();
            assert!(!enc.is_empty(), "{what}: never followed: {:?}", phases(&tr));
            assert!(
                tr[enc[0]].0 < 60.0,
                "{what}: approach took {} s",
                tr[enc[0]].0
            );
            assert!(w.d_min_m > 1.0, "{what}: {} m from the net", w.d_min_m);
            // Distance and heading in the last four fifths of the run.
            let tail = &w.log[w.log.len() / 5..];
            let n = tail.len() as f64;
            let se: f64 = tail.iter().map(|l| (l[2] - 1.5).powi(2)).sum();
            let sh: f64 = tail.iter().map(|l| l[3].to_degrees().powi(2)).sum();
            let (start, end) = (tail[0], tail[tail.len() - 1]);
            let (d_rms, h_rms) = ((se / n).sqrt(), (sh / n).sqrt());
            assert!(d_rms < 0.05, "{what}: distance error RMS {d_rms} m");
            assert!(h_rms < 2.0, "{what}: heading to the normal RMS {h_rms}°");
            let moved = (end[0] - start[0]).hypot(end[1] - start[1]);
            if straight {
                // 0.2 m/s along the net for 240 s.
                assert!(
                    (moved - 48.0).abs() < 3.0,
                    "{what}: moved {moved} m along it"
                );
            } else {
                assert!(tr.iter().any(|(_, o)| o.laps >= 1), "{what}: no lap");
            }
        }
    }
}
