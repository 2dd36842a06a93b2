//! netinspect-bridge: the vehicle bridge (issue 32). In the plant's place,
//! as the run clock's node, it flies an ArduSub vehicle over MAVLink:
//!
//! - **autopilot → stack**: NavState from ATTITUDE and LOCAL_POSITION_NED
//!   (ArduSub's EKF; with a DVL it has a position and velocity), at the rates
//!   asked with MAV_CMD_SET_MESSAGE_INTERVAL. Without LOCAL_POSITION_NED
//!   there is no velocity source: the surge and sway loops cannot run on
//!   attitude alone, so the bridge says so and never engages.
//! - **stack → autopilot**: control's ForceCommand as MANUAL_CONTROL through
//!   ArduSub's own mixing in MANUAL mode, inverted with the pilot gain in
//!   effect ([`netinspect_ardusub::inverse`]). Why not RC passthrough
//!   (SERVOn_FUNCTION = RCINn + RC_CHANNELS_OVERRIDE): it rewires the
//!   vehicle so that the pilot's own joystick drives raw thrusters, and a
//!   takeover then needs the parameters restored; with MANUAL_CONTROL the
//!   pilot's input, a mode change or a disarm takes the vehicle back at
//!   once, and ArduSub's failsafes stay in force. The cost is ArduSub's
//!   quantisation (1 µs of RC, 1 µs of PWM) and the pilot gain's limit on
//!   the reachable force.
//! - **safety**: a companion heartbeat; the bridge never arms (the pilot
//!   does); the pilot's takeover wins (a MANUAL_CONTROL from another
//!   component of the GCS system, a mode change, a disarm: the bridge stops
//!   sending and waits to be re-engaged); a lost link (no telemetry for
//!   `autopilot.link_timeout_s`) → neutral input, no NavState (control holds),
//!   and ArduSub's own pilot-input failsafe behind it.
//!
//! [`Engagement`] and [`Telemetry`] are plain state, unit-tested without a
//! link; [`node::BridgeNode`] wires them to the link and the stack.

pub mod node;
pub mod vehicle;

use netinspect_mavlink::dialect::{ATTITUDE_DATA, LOCAL_POSITION_NED_DATA};
use shared_types::angle::wrap_2pi;
use shared_types::NavState;

/// The newest attitude and position estimate the autopilot sent.
#[derive(Debug, Clone, Default)]
pub struct Telemetry {
    /// ATTITUDE and the run time it arrived, ns.
    pub attitude: Option<(ATTITUDE_DATA, u64)>,
    /// LOCAL_POSITION_NED and the run time it arrived, ns.
    pub position: Option<(LOCAL_POSITION_NED_DATA, u64)>,
    /// Messages refused as absurd (non-finite, a depth jump).
    pub rejected: u64,
}

/// Largest believable change of depth between two position messages, m
/// per s (a BlueROV2 Heavy tops out near 1.5 m/s vertically).
const MAX_DEPTH_RATE_MPS: f64 = 5.0;

impl Telemetry {
    /// Takes an ATTITUDE unless it is absurd (NaN, |angle| > 2π).
    pub fn attitude(&mut self, a: ATTITUDE_DATA, now_ns: u64) {
        let ok = [
            a.roll,
            a.pitch,
            a.yaw,
            a.rollspeed,
            a.pitchspeed,
            a.yawspeed,
        ]
        .iter()
        .all(|v| v.is_finite() && v.abs() < 100.0)
            && a.yaw.abs() <= 7.0;
        if ok {
            self.attitude = Some((a, now_ns));
        } else {
            self.rejected += 1;
        }
    }

    /// Takes a LOCAL_POSITION_NED unless it is absurd (non-finite, or the
    /// depth jumped faster than the vehicle can move).
    pub fn position(&mut self, p: LOCAL_POSITION_NED_DATA, now_ns: u64) {
        let finite = [p.x, p.y, p.z, p.vx, p.vy, p.vz]
            .iter()
            .all(|v| v.is_finite() && v.abs() < 1e5);
        let jump = self.position.as_ref().is_some_and(|(q, _)| {
            let dt_s = (f64::from(p.time_boot_ms) - f64::from(q.time_boot_ms)) / 1e3;
            let dz = f64::from(p.z - q.z).abs();
            dz > 0.5 + MAX_DEPTH_RATE_MPS * dt_s.max(0.0)
        });
        if finite && !jump {
            self.position = Some((p, now_ns));
        } else {
            self.rejected += 1;
        }
    }

    /// Run time of the older of the two estimates, ns (None until both came).
    pub fn oldest_ns(&self) -> Option<u64> {
        Some(self.attitude.as_ref()?.1.min(self.position.as_ref()?.1))
    }

    /// The stack's NavState from the two estimates: NED position, yaw in
    /// [0, 2π), the NED velocity turned into the body (u, v), the yaw rate.
    pub fn nav_state(&self) -> Option<NavState> {
        let (a, _) = self.attitude.as_ref()?;
        let (p, _) = self.position.as_ref()?;
        let yaw = f64::from(a.yaw);
        let (s, c) = yaw.sin_cos();
        let (vx, vy) = (f64::from(p.vx), f64::from(p.vy));
        Some(NavState {
            position_ned_m: [f64::from(p.x), f64::from(p.y), f64::from(p.z)],
            roll_pitch_yaw_rad: [f64::from(a.roll), f64::from(a.pitch), wrap_2pi(yaw)],
            body_velocity_mps: [vx * c + vy * s, -vx * s + vy * c, f64::from(p.vz)],
            body_rate_radps: [
                f64::from(a.rollspeed),
                f64::from(a.pitchspeed),
                f64::from(a.yawspeed),
            ],
            depth_m: f64::from(p.z),
            ..NavState::default()
        })
    }
}

/// Where the bridge stands with the autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Not yet engaged: waiting for the pilot to arm in the engage mode.
    Waiting,
    /// The stack flies the vehicle.
    Engaged,
    /// The pilot took over; the stack waits to be re-engaged.
    Yielded,
    /// No telemetry: neutral input, no NavState.
    LinkLost,
    /// The flight ended (leak, battery, navigation filter, keep-out): the
    /// abort action asked of ArduSub, no more input, never re-engaged.
    Aborted,
}

impl State {
    /// The value of the `vehicle` event.
    pub fn code(self) -> f64 {
        match self {
            State::Waiting => 0.0,
            State::Engaged => 1.0,
            State::Yielded => 2.0,
            State::LinkLost => 3.0,
            State::Aborted => 4.0,
        }
    }
}

/// The engagement rules, one input at a time (a pure state machine).
///
/// - Engages when the vehicle is armed in the engage mode, the link is up
///   and no other source has sent MANUAL_CONTROL for
///   [`Engagement::FOREIGN_QUIET_NS`].
/// - Yields on a disarm, a mode change or another source's MANUAL_CONTROL.
///   After a disarm it re-engages when the pilot arms again in the engage
///   mode; after a takeover by input or mode, when the pilot selects the
///   engage mode again (a deliberate hand-back).
/// - Link lost: from any state; when telemetry returns it goes back to
///   Waiting (never straight to Engaged: the pilot's state is re-read first).
#[derive(Debug, Clone)]
pub struct Engagement {
    /// Current state.
    pub state: State,
    engage_mode: u32,
    armed: bool,
    mode: Option<u32>,
    /// Re-engaging needs a fresh selection of the engage mode.
    needs_reselect: bool,
    foreign_at_ns: Option<u64>,
}

impl Engagement {
    /// How long another source must be quiet before the stack engages, ns.
    pub const FOREIGN_QUIET_NS: u64 = 2_000_000_000;

    /// Waiting, for `engage_mode`.
    pub fn new(engage_mode: u32) -> Self {
        Self {
            state: State::Waiting,
            engage_mode,
            armed: false,
            mode: None,
            needs_reselect: false,
            foreign_at_ns: None,
        }
    }

    /// The autopilot's heartbeat: returns the new state and why, when it changed.
    pub fn heartbeat(&mut self, armed: bool, mode: u32, now_ns: u64) -> Option<(State, String)> {
        let was_armed = self.armed;
        let old_mode = self.mode;
        self.armed = armed;
        self.mode = Some(mode);
        if matches!(self.state, State::LinkLost | State::Aborted) {
            return None;
        }
        if self.state == State::Engaged {
            if !armed {
                self.needs_reselect = false;
                return self.to(State::Yielded, "the vehicle was disarmed".into());
            }
            if mode != self.engage_mode {
                self.needs_reselect = true;
                return self.to(
                    State::Yielded,
                    format!(
                        "the pilot changed the mode to {}",
                        netinspect_ardusub::mode::name(mode)
                    ),
                );
            }
            return None;
        }
        let armed_now = armed && !was_armed;
        let reselected =
            old_mode.is_some_and(|m| m != self.engage_mode) && mode == self.engage_mode;
        if self.state == State::Yielded {
            let handed_back = if self.needs_reselect {
                reselected
            } else {
                armed_now || reselected
            };
            if !handed_back {
                return None;
            }
        }
        let r = self.try_engage(now_ns);
        if r.is_some() {
            self.needs_reselect = false;
        }
        r
    }

    fn try_engage(&mut self, now_ns: u64) -> Option<(State, String)> {
        let quiet = self
            .foreign_at_ns
            .is_none_or(|t| now_ns >= t + Self::FOREIGN_QUIET_NS);
        if self.armed && self.mode == Some(self.engage_mode) && quiet {
            return self.to(
                State::Engaged,
                format!(
                    "armed in {}: the stack flies",
                    netinspect_ardusub::mode::name(self.engage_mode)
                ),
            );
        }
        None
    }

    /// Another source's MANUAL_CONTROL (the pilot's joystick).
    pub fn foreign_input(&mut self, now_ns: u64) -> Option<(State, String)> {
        self.foreign_at_ns = Some(now_ns);
        if self.state == State::Aborted {
            return None;
        }
        if self.state == State::Engaged {
            self.needs_reselect = true;
            return self.to(
                State::Yielded,
                "MANUAL_CONTROL from another source: the pilot has the vehicle".into(),
            );
        }
        None
    }

    /// The link's state: `up` false when telemetry stopped.
    pub fn link(&mut self, up: bool, now_ns: u64) -> Option<(State, String)> {
        match (self.state, up) {
            (State::Aborted, _) => None,
            (State::LinkLost, true) => {
                self.needs_reselect = false;
                let r = self.to(State::Waiting, "telemetry is back".into());
                // Engage again only on the pilot's state as now read.
                self.armed = false;
                r
            }
            (State::LinkLost, false) => None,
            (_, false) => self.to(
                State::LinkLost,
                format!(
                    "no telemetry at {:.2} s: neutral input, hold",
                    now_ns as f64 / 1e9
                ),
            ),
            (_, true) => None,
        }
    }

    /// The flight must end: from any state, for good.
    pub fn abort(&mut self, why: String) -> Option<(State, String)> {
        self.to(State::Aborted, why)
    }

    fn to(&mut self, s: State, why: String) -> Option<(State, String)> {
        if self.state == s {
            return None;
        }
        self.state = s;
        Some((s, why))
    }
}

/// When the stack's flight must end (each check a plain function of what
/// the autopilot said, `None` while all is well).
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Below this battery voltage, V (0 = off).
    pub min_battery_v: f64,
    /// Below this battery share, % (0 = off).
    pub min_battery_pct: f64,
    /// The map's cage centre (NED) and the radius of its circle of posts, m.
    pub cage_center_ned_m: [f64; 2],
    /// See `cage_center_ned_m`.
    pub post_circle_radius_m: f64,
    /// Closer than this to the circle of posts, m (0 = off).
    pub keep_out_m: f64,
}

impl Limits {
    /// A STATUSTEXT that ends the flight: ArduSub's "Leak Detected".
    pub fn statustext(&self, text: &str) -> Option<String> {
        text.to_ascii_lowercase()
            .contains("leak")
            .then(|| format!("the autopilot reports a leak (\"{text}\")"))
    }

    /// SYS_STATUS's battery: voltage (V, None when not measured) and
    /// remaining share (%, None when not estimated).
    pub fn battery(&self, volts: Option<f64>, pct: Option<f64>) -> Option<String> {
        if let Some(v) = volts {
            if self.min_battery_v > 0.0 && v > 0.0 && v < self.min_battery_v {
                return Some(format!(
                    "battery at {v:.2} V, below {:.2} V (autopilot.min_battery_v)",
                    self.min_battery_v
                ));
            }
        }
        if let Some(p) = pct {
            if self.min_battery_pct > 0.0 && p < self.min_battery_pct {
                return Some(format!(
                    "battery at {p:.0} %, below {:.0} % (autopilot.min_battery_pct)",
                    self.min_battery_pct
                ));
            }
        }
        None
    }

    /// EKF_STATUS_REPORT's flags: without a horizontal velocity (bit 1)
    /// or relative position (bit 3) estimate the surge and sway loops fly
    /// blind.
    pub fn ekf(&self, flags: u16) -> Option<String> {
        let (vel, pos) = (flags & 2 != 0, flags & 8 != 0);
        (!vel || !pos).then(|| {
            format!(
                "ArduSub's EKF lost its horizontal {} (EKF_STATUS_REPORT flags {flags:#06x})",
                if vel { "position" } else { "velocity" }
            )
        })
    }

    /// The vehicle's horizontal position (NED): inside the keep-out radius
    /// around the map's circle of posts?
    pub fn keep_out(&self, pos_ned_m: [f64; 2]) -> Option<String> {
        if self.keep_out_m <= 0.0 {
            return None;
        }
        let r = (pos_ned_m[0] - self.cage_center_ned_m[0])
            .hypot(pos_ned_m[1] - self.cage_center_ned_m[1]);
        let gap = (r - self.post_circle_radius_m).abs();
        (gap < self.keep_out_m).then(|| {
            format!(
                "{gap:.2} m from the map's circle of posts, inside the keep-out of {:.2} m",
                self.keep_out_m
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use netinspect_ardusub::mode;

    /// The state a heartbeat moves the engagement to (`None`: no change).
    fn beat(e: &mut Engagement, armed: bool, m: u32, now_ns: u64) -> Option<State> {
        e.heartbeat(armed, m, now_ns).map(|(state, _)| state)
    }

    fn limits() -> Limits {
        Limits {
            min_battery_v: 13.2,
            min_battery_pct: 15.0,
            cage_center_ned_m: [20.0, 0.0],
            post_circle_radius_m: 3.0,
            keep_out_m: 1.0,
        }
    }

    #[test]
    fn each_reason_to_end_the_flight_is_named() {
        let l = limits();
        assert!(l.statustext("Leak Detected").unwrap().contains("leak"));
        assert!(l.statustext("Arming motors").is_none());
        assert!(l.battery(Some(16.0), Some(80.0)).is_none());
        assert!(l
            .battery(Some(13.0), Some(80.0))
            .unwrap()
            .contains("13.00 V"));
        assert!(l.battery(None, Some(10.0)).unwrap().contains("10 %"));
        assert!(l.battery(Some(0.0), None).is_none(), "not measured");
        assert!(l.ekf(0x1f).is_none());
        assert!(l.ekf(0x1f & !2).unwrap().contains("velocity"));
        assert!(l.ekf(0x1f & !8).unwrap().contains("position"));
        assert!(l.keep_out([15.0, 0.0]).is_none(), "2 m outside the posts");
        assert!(l.keep_out([16.5, 0.0]).is_some(), "0.5 m outside");
        assert!(l.keep_out([20.0, 2.5]).is_some(), "0.5 m inside");
    }

    #[test]
    fn an_abort_is_for_good() {
        let mut e = Engagement::new(mode::MANUAL);
        e.heartbeat(true, mode::MANUAL, 0);
        assert_eq!(e.abort("leak".into()).unwrap().0, State::Aborted);
        assert_eq!(beat(&mut e, true, mode::MANUAL, 1), None);
        assert!(e.link(false, 2).is_none());
        assert!(e.link(true, 3).is_none());
        assert!(e.foreign_input(4).is_none());
        assert_eq!(e.state, State::Aborted);
    }

    #[test]
    fn engages_when_the_pilot_arms_in_manual_and_yields_to_every_takeover() {
        let mut e = Engagement::new(mode::MANUAL);
        assert_eq!(beat(&mut e, false, mode::MANUAL, 0), None);
        assert_eq!(beat(&mut e, true, mode::MANUAL, 1), Some(State::Engaged));
        // A mode change yields; going back to MANUAL hands the vehicle back.
        assert_eq!(beat(&mut e, true, mode::ALT_HOLD, 2), Some(State::Yielded));
        assert_eq!(beat(&mut e, true, mode::ALT_HOLD, 3), None);
        assert_eq!(beat(&mut e, true, mode::MANUAL, 4), Some(State::Engaged));
        // The pilot's joystick yields at once; MANUAL again after 2 s of quiet.
        assert_eq!(e.foreign_input(5).unwrap().0, State::Yielded);
        assert_eq!(beat(&mut e, true, mode::MANUAL, 6), None, "no reselect yet");
        assert_eq!(beat(&mut e, true, mode::STABILIZE, 7), None);
        assert_eq!(
            beat(&mut e, true, mode::MANUAL, 8),
            None,
            "input too recent"
        );
        // A disarm yields; arming again re-engages.
        let mut e = Engagement::new(mode::MANUAL);
        e.heartbeat(true, mode::MANUAL, 0);
        assert_eq!(beat(&mut e, false, mode::MANUAL, 1), Some(State::Yielded));
        assert_eq!(beat(&mut e, false, mode::MANUAL, 2), None);
        assert_eq!(beat(&mut e, true, mode::MANUAL, 3), Some(State::Engaged));
    }

    #[test]
    fn a_lost_link_holds_and_its_return_waits_for_the_pilots_state() {
        let mut e = Engagement::new(mode::MANUAL);
        e.heartbeat(true, mode::MANUAL, 0);
        assert_eq!(e.link(false, 1).unwrap().0, State::LinkLost);
        assert_eq!(beat(&mut e, true, mode::MANUAL, 2), None);
        assert_eq!(e.link(true, 3).unwrap().0, State::Waiting);
        assert_eq!(beat(&mut e, true, mode::MANUAL, 4), Some(State::Engaged));
    }

    fn att(yaw: f32) -> ATTITUDE_DATA {
        ATTITUDE_DATA {
            time_boot_ms: 0,
            roll: 0.0,
            pitch: 0.0,
            yaw,
            rollspeed: 0.0,
            pitchspeed: 0.0,
            yawspeed: 0.1,
        }
    }

    fn pos(ms: u32, z: f32) -> LOCAL_POSITION_NED_DATA {
        LOCAL_POSITION_NED_DATA {
            time_boot_ms: ms,
            x: 15.0,
            y: -2.0,
            z,
            vx: 0.0,
            vy: 0.5,
            vz: 0.0,
        }
    }

    #[test]
    fn nav_state_turns_the_ned_velocity_into_the_body() {
        let mut t = Telemetry::default();
        assert!(t.nav_state().is_none());
        t.attitude(att(std::f32::consts::FRAC_PI_2), 1);
        t.position(pos(0, 2.0), 1);
        let n = t.nav_state().unwrap();
        // Heading east, moving east: all surge.
        assert!((n.body_velocity_mps[0] - 0.5).abs() < 1e-6, "{n:?}");
        assert!(n.body_velocity_mps[1].abs() < 1e-6);
        assert_eq!(n.depth_m, 2.0);
        assert!((n.yaw_rad() - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        // Negative yaw wraps into [0, 2π).
        t.attitude(att(-0.5), 2);
        assert!(t.nav_state().unwrap().yaw_rad() > 5.0);
    }

    #[test]
    fn absurd_values_are_refused_and_counted() {
        let mut t = Telemetry::default();
        t.attitude(att(f32::NAN), 1);
        assert!(t.attitude.is_none());
        t.position(pos(0, 2.0), 1);
        t.position(pos(100, 9.0), 2); // 7 m in 0.1 s
        assert_eq!(t.position.as_ref().unwrap().0.z, 2.0);
        t.position(pos(200, f32::INFINITY), 3);
        assert_eq!(t.rejected, 3);
        t.position(pos(1000, 3.0), 4);
        assert_eq!(t.position.as_ref().unwrap().0.z, 3.0);
    }
}
