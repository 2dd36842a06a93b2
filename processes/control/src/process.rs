//! The `control` process: the inner loops at 10 Hz. At every activation it
//! takes the navigation state of that instant and the references guidance
//! published before it, runs [`InnerLoops`], and publishes the force command.
//! References older than `control.references_timeout_s` put it in safe hold.
//! It runs in the runtime's node harness ([`netinspect_runtime::node`]).

use crate::{ControlError, HoldTransition, InnerLoops, NavInput, RefInput};
use netinspect_config::Config;
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::ports::{Latest, Pub, Sub};
use netinspect_runtime::time::ns;
use netinspect_runtime::{
    run_node, Activation, Flow, LoopMonitor, LoopSpec, NodeError, Periodic, PeriodicNode,
    RunContext,
};
use shared_types::time::ns_to_s;
use shared_types::*;

/// Errors of the control process: the runtime's or the control law's.
pub type ControlProcessError = NodeError<ControlError>;

netinspect_runtime::node_error_from!(ControlError);

/// The control node: its ports, the inner loops and the state kept between
/// activations.
pub struct ControlNode {
    cfg: Config,
    period_s: f64,
    nav: Latest<NavState>,
    refs: Latest<References>,
    force_pub: Pub<ForceCommand>,
    ev_pub: Pub<MissionEvent>,
    loops: InnerLoops,
    timeout_ns: u64,
    hold_reported: bool,
    /// Run-clock time of the first activation (realtime clocks do not start at 0).
    start_ns: Option<u64>,
    current_ned_mps: [f64; 2],
    last_nav_stamp_ns: Option<u64>,
}

/// The loop of the control process.
pub fn spec(cfg: &Config) -> LoopSpec {
    LoopSpec::periodic(ProcessId::Control, cfg.time.control_period_s, cfg)
}

impl ControlNode {
    /// Opens the node's ports on `ctx`.
    pub fn new(ctx: &RunContext, cfg: &Config) -> Result<Self, ControlProcessError> {
        let period_s = cfg.time.control_period_s;
        let mut loops = InnerLoops::new(&cfg.control, &cfg.vehicle, period_s)?;
        loops.set_planar_force_limit(
            4.0 * std::f64::consts::FRAC_1_SQRT_2
                * cfg.thrusters.max_forward_n.min(cfg.thrusters.max_reverse_n),
        );
        Ok(Self {
            cfg: cfg.clone(),
            period_s,
            nav: Latest::new_plant_state(Sub::<NavState>::open(ctx, topic::NAV_STATE)?),
            refs: Latest::new(Sub::<References>::open(ctx, topic::REFERENCES)?),
            force_pub: Pub::<ForceCommand>::open(ctx, topic::FORCE_COMMAND, ProcessId::Control)?,
            ev_pub: Pub::<MissionEvent>::open(ctx, topic::EVENTS, ProcessId::Control)?,
            loops,
            timeout_ns: ns(cfg.control.references_timeout_s),
            hold_reported: false,
            start_ns: None,
            current_ned_mps: [0.0; 2],
            last_nav_stamp_ns: None,
        })
    }

    /// The current estimate of the observer (NED, m/s).
    pub fn current_ned_mps(&self) -> [f64; 2] {
        self.current_ned_mps
    }
}

impl PeriodicNode for ControlNode {
    type Error = ControlProcessError;

    fn step(&mut self, act: &Activation, monitor: &mut LoopMonitor) -> Result<Flow, Self::Error> {
        let period_s = self.period_s;
        let now = act.now_ns;
        let since_start_ns = now.saturating_sub(*self.start_ns.get_or_insert(now));
        // The current observer compares consecutive navigation samples one
        // control period apart; anything else (no new sample, a gap after a
        // stall or a dropped topic) restarts it instead.
        let mut nav_step_ok = false;
        if let Some(n) = self.nav.update(now)?.last() {
            let stamp = n.header.stamp_ns;
            nav_step_ok = self.last_nav_stamp_ns.is_some_and(|s: u64| {
                let gap = ns_to_s(stamp.saturating_sub(s));
                gap > 0.5 * period_s && gap < 1.5 * period_s
            });
            self.last_nav_stamp_ns = Some(stamp);
        }
        // The rates a reference carries belong to the step it arrived at;
        // a reference held (none new) has none.
        let new_ref = !self.refs.update(now)?.is_empty();
        let r = self.refs.get().copied();
        let age_ns = r
            .map(|r| now.saturating_sub(r.header.stamp_ns))
            .unwrap_or(u64::MAX);
        // Before guidance's first references can have arrived (start-up),
        // missing references are expected, not a failure.
        let startup = r.is_none() && since_start_ns < self.timeout_ns;
        if !startup {
            monitor.input_age(now, "references", age_ns.min(u64::MAX / 2), self.timeout_ns)?;
        }
        let Some(n) = self.nav.get().copied() else {
            return Ok(Flow::Continue);
        };
        let [u_mps, v_mps, w_mps] = n.body_velocity_mps;
        let input = NavInput {
            yaw_rad: n.yaw_rad(),
            r_radps: n.yaw_rate_radps(),
            u_mps,
            v_mps,
            w_mps,
            z_m: n.depth_m,
            gap_before: !nav_step_ok,
        };
        let rate = |x: f64| if new_ref { x } else { 0.0 };
        let ref_in = r.map(|r| RefInput {
            surge_mps: r.surge_mps,
            sway_mps: r.sway_mps,
            yaw_rad: r.yaw_rad,
            depth_m: r.depth_m,
            yaw_rate_radps: rate(r.yaw_rate_radps),
            surge_accel_mps2: rate(r.surge_accel_mps2),
            sway_accel_mps2: rate(r.sway_accel_mps2),
        });
        let age_s = if r.is_some() {
            ns_to_s(age_ns)
        } else {
            f64::INFINITY
        };
        let out = self.loops.step(&input, ref_in.as_ref(), age_s, period_s)?;
        self.force_pub.publish_with(now, now, |f| {
            f.tau_surge_n = out.tau[0];
            f.tau_sway_n = out.tau[1];
            f.tau_heave_n = out.tau[2];
            f.tau_yaw_nm = out.tau[3];
            f.references_age_ns = age_ns.min(u64::MAX / 2);
            f.saturated_mask = out.saturated_mask;
            f.safe_hold = u32::from(out.safe_hold);
        })?;
        let report = match out.transition {
            Some(HoldTransition::Entered) if startup => None,
            Some(HoldTransition::Entered) => {
                self.hold_reported = true;
                out.transition
            }
            Some(HoldTransition::Exited) if self.hold_reported => {
                self.hold_reported = false;
                out.transition
            }
            _ => None,
        };
        if let Some(tr) = report {
            let (code, text) = match tr {
                HoldTransition::Entered => (
                    event_code::FAILSAFE_ENTER,
                    "control: references stale, holding depth and heading",
                ),
                HoldTransition::Exited => {
                    (event_code::FAILSAFE_EXIT, "control: references fresh again")
                }
            };
            tracing::info!("{text} at {:.1} s", ns_to_s(now));
            self.ev_pub.publish_with(now, now, |e| {
                e.code = code;
                e.process = ProcessId::Control as u32;
                e.value = ns_to_s(age_ns.min(u64::MAX / 2));
                e.text = fixed_str(text);
            })?;
        }
        self.current_ned_mps = out.current_ned_mps;
        monitor.state = if out.safe_hold {
            health_state::DEGRADED
        } else {
            health_state::OK
        };
        Ok(Flow::Continue)
    }

    fn finish(&mut self, _monitor: &mut LoopMonitor) -> Result<(), Self::Error> {
        if self.cfg.control.current_observer.enabled {
            tracing::info!(
                "control: current estimate at exit V_N {:.3} m/s, V_E {:.3} m/s",
                self.current_ned_mps[0],
                self.current_ned_mps[1]
            );
        }
        Ok(())
    }
}

/// Runs the control process until the mission ends or a signal arrives.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), ControlProcessError> {
    run_node::<Periodic<_>>(args, cfg, &spec(cfg), |ctx| ControlNode::new(ctx, cfg))
}

#[cfg(test)]
mod tests {
    //! The control node's per-tick logic on the in-memory bus, through the
    //! harness and the lockstep driver (no shared memory).
    use super::*;
    use netinspect_runtime::testing::{TestClock, MS};
    use netinspect_runtime::MemBus;

    struct World {
        clock: TestClock,
        nav: Pub<NavState>,
        refs: Pub<References>,
        force: Sub<ForceCommand>,
        events: Sub<MissionEvent>,
        node: Periodic<ControlNode>,
    }

    fn world() -> World {
        let cfg = Config::default_config().unwrap();
        let clock = TestClock::new(&MemBus::new()).unwrap();
        World {
            nav: clock.publisher(topic::NAV_STATE, ProcessId::Plant).unwrap(),
            refs: clock
                .publisher(topic::REFERENCES, ProcessId::Guidance)
                .unwrap(),
            force: clock.subscriber(topic::FORCE_COMMAND).unwrap(),
            events: clock.subscriber(topic::EVENTS).unwrap(),
            node: clock
                .periodic(&spec(&cfg), |c| ControlNode::new(c, &cfg))
                .unwrap(),
            clock,
        }
    }

    impl World {
        /// Plant's part of a barrier: navigation at t, the tick, control's turn.
        fn tick(&mut self, t: u64) -> ForceCommand {
            self.nav.publish_with(t, t, |n| n.depth_m = 2.0).unwrap();
            self.clock.run_tick_continue(&mut self.node, t).unwrap();
            let f = self
                .force
                .take()
                .unwrap()
                .expect("a force command every tick");
            assert!(self.force.take().unwrap().is_none());
            f
        }
        fn guidance_publishes(&mut self, t: u64, surge_mps: f64) {
            self.refs
                .publish_with(t, t, |r| {
                    r.surge_mps = surge_mps;
                    r.depth_m = 2.0;
                    r.phase = Phase::Encircle as u32;
                })
                .unwrap();
        }
        fn event_codes(&mut self) -> Vec<u32> {
            let mut v = Vec::new();
            while let Some(e) = self.events.take().unwrap() {
                v.push(e.code);
            }
            v
        }
    }

    #[test]
    fn references_become_visible_at_the_next_tick() {
        let mut w = world();
        let f0 = w.tick(0);
        assert_eq!(f0.safe_hold, 1, "no references yet: hold");
        // Guidance's references of tick 0 are published during tick 0 ...
        w.guidance_publishes(0, 0.3);
        assert_eq!(
            w.tick(0).safe_hold,
            1,
            "... not visible at that same instant"
        );
        let f1 = w.tick(100 * MS);
        assert_eq!(f1.safe_hold, 0);
        assert!(
            f1.tau_surge_n > 0.0,
            "surge towards 0.3 m/s: {}",
            f1.tau_surge_n
        );
        assert_eq!(f1.references_age_ns, 100 * MS);
        // Start-up hold is expected, not reported.
        assert!(w.event_codes().is_empty());
    }

    #[test]
    fn stale_references_enter_and_leave_safe_hold_once() {
        let mut w = world();
        w.guidance_publishes(0, 0.2);
        w.tick(0);
        assert_eq!(w.tick(100 * MS).safe_hold, 0);
        // Guidance falls silent: 0.5 s later the references are stale.
        let mut t = 100 * MS;
        let mut held_at = None;
        while held_at.is_none() {
            t += 100 * MS;
            if w.tick(t).safe_hold == 1 {
                held_at = Some(t);
            }
        }
        assert_eq!(held_at, Some(600 * MS));
        assert_eq!(w.event_codes(), vec![event_code::FAILSAFE_ENTER]);
        assert_eq!(w.tick(t + 100 * MS).safe_hold, 1);
        assert!(w.event_codes().is_empty(), "reported once per episode");
        w.guidance_publishes(t + 100 * MS, 0.2);
        assert_eq!(w.tick(t + 200 * MS).safe_hold, 0);
        assert_eq!(w.event_codes(), vec![event_code::FAILSAFE_EXIT]);
    }
}
