//! The `guidance` process: the outer loop. At every activation it takes the
//! navigation state of that instant and the detector outputs published before
//! it, runs [`Guidance`], and publishes the references. It also measures the
//! rate separation of Section 5.3 (inner-loop activations per new
//! measurement) and holds when it falls below `monitor.min_rate_ratio`.
//! It runs in the runtime's node harness ([`netinspect_runtime::node`]).

use crate::{step_references, Guidance, GuidanceError, GuidanceEvent, MeasurementInput, NavInput};
use netinspect_config::{Config, MissionKind};
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::ports::{Latest, Pub, Sub};
use netinspect_runtime::time::ns;
use netinspect_runtime::{
    run_node, Activation, Flow, LoopMonitor, LoopSpec, NodeError, Periodic, PeriodicNode,
    RunContext, RuntimeError,
};
use netinspect_track::{NavPose, PingMeasurement, Tracker};
use shared_types::time::ns_to_s;
use shared_types::*;
use std::collections::VecDeque;

/// Errors of the guidance process: the runtime's or the guidance law's.
pub type GuidanceProcessError = NodeError<GuidanceError>;

netinspect_runtime::node_error_from!(GuidanceError);

/// Measured rate separation: inner-loop activations per second over new
/// measurements per second, over a sliding window.
pub struct RateSeparation {
    window_ns: u64,
    inner: VecDeque<u64>,
    outer: VecDeque<u64>,
}

impl RateSeparation {
    /// A window of `window_s` seconds.
    pub fn new(window_s: f64) -> Self {
        Self {
            window_ns: ns(window_s),
            inner: VecDeque::new(),
            outer: VecDeque::new(),
        }
    }
    fn trim(q: &mut VecDeque<u64>, now: u64, w: u64) {
        while q.front().is_some_and(|t| now.saturating_sub(*t) > w) {
            q.pop_front();
        }
    }
    /// Records inner-loop activations and new measurements seen at `now`.
    pub fn record(&mut self, now_ns: u64, inner: usize, outer: usize) {
        for _ in 0..inner {
            self.inner.push_back(now_ns);
        }
        for _ in 0..outer {
            self.outer.push_back(now_ns);
        }
        Self::trim(&mut self.inner, now_ns, self.window_ns);
        Self::trim(&mut self.outer, now_ns, self.window_ns);
    }
    /// The ratio, or None while there are no measurements in the window.
    pub fn ratio(&self) -> Option<f64> {
        if self.outer.is_empty() {
            None
        } else {
            Some(self.inner.len() as f64 / self.outer.len() as f64)
        }
    }
}

/// The guidance node: its ports, the outer loop and the rate-separation
/// monitor.
pub struct GuidanceNode {
    cfg: Config,
    period_s: f64,
    nav: Latest<NavState>,
    meas: Latest<NetMeasurement>,
    force: Latest<ForceCommand>,
    /// The operator's commands (issue 34), taken in at the next step.
    cmds: Latest<OperatorCommand>,
    new_cmds: Vec<OperatorCommand>,
    refs_pub: Pub<References>,
    ev_pub: Pub<MissionEvent>,
    g: Guidance,
    steps: bool,
    /// Rate separation over 5 sonar periods.
    rates: RateSeparation,
    rate_hold: bool,
    stale_ns: u64,
    ratio: f64,
    /// Run-clock time of the first activation (realtime clocks do not start at 0).
    start_ns: Option<u64>,
    /// Measurements and force commands that became visible since the last
    /// due activation.
    new_meas: Vec<NetMeasurement>,
    new_force: usize,
    /// The cage track (`track.enabled`), and the `frame_seq` of the last
    /// measurement it took in.
    track: Option<Tracker>,
    track_frame_seq: u64,
    /// The phase of the remembered posts (the map's until the sonar sees
    /// the lattice).
    posts: crate::PostLattice,
    /// The remembered posts are closer than `guidance.post_clearance_m`.
    too_close: bool,
}

/// The track's view of a valid measurement with a ping pose.
fn ping_measurement(m: &NetMeasurement) -> Option<PingMeasurement> {
    (m.valid == 1 && m.ping_pose_valid == 1).then(|| {
        let [x, y, _] = m.ping_position_ned_m();
        PingMeasurement {
            stamp_s: ns_to_s(m.header.stamp_ns),
            sonar_ned_m: [x, y],
            yaw_rad: m.ping_yaw_rad(),
            centre_sonar_m: m.center_m,
            distance_m: m.distance_corrected_m,
        }
    })
}

/// The loop of the guidance process.
pub fn spec(cfg: &Config) -> LoopSpec {
    LoopSpec::periodic(ProcessId::Guidance, cfg.time.guidance_period_s, cfg)
}

impl GuidanceNode {
    /// Opens the node's ports on `ctx`.
    pub fn new(ctx: &RunContext, cfg: &Config) -> Result<Self, GuidanceProcessError> {
        let tracked = cfg.track.enabled && !cfg.detector.model.fits_wall(cfg.scene.post_count);
        // The desired distance is already clear of the posts
        // (`Config::min_desired_distance_m`, resolved by the config).
        let g = Guidance::new(
            &cfg.guidance,
            cfg.scene.post_radius_m(),
            cfg.time.sonar_period_s,
        )?;
        Ok(Self {
            cfg: cfg.clone(),
            period_s: cfg.time.guidance_period_s,
            nav: Latest::new_plant_state(Sub::<NavState>::open(ctx, topic::NAV_STATE)?),
            meas: Latest::new(Sub::<NetMeasurement>::open(ctx, topic::NET_MEASUREMENT)?),
            force: Latest::new(Sub::<ForceCommand>::open(ctx, topic::FORCE_COMMAND)?),
            cmds: Latest::new(Sub::<OperatorCommand>::open(ctx, topic::OPERATOR_COMMAND)?),
            new_cmds: Vec::new(),
            refs_pub: Pub::<References>::open(ctx, topic::REFERENCES, ProcessId::Guidance)?,
            ev_pub: Pub::<MissionEvent>::open(ctx, topic::EVENTS, ProcessId::Guidance)?,
            g,
            steps: cfg.mission.kind == MissionKind::Steps,
            rates: RateSeparation::new(5.0 * cfg.time.sonar_period_s),
            rate_hold: false,
            stale_ns: ns(cfg.guidance.stale_measurement_periods * cfg.time.sonar_period_s),
            ratio: 0.0,
            start_ns: None,
            new_meas: Vec::new(),
            new_force: 0,
            // The track models the post circle; the net-wall model (a pen
            // without posts) has no centre to track.
            track: if tracked {
                Some(
                    Tracker::new(&cfg.track, cfg.scene.post_radius_m(), cfg.sonar.mount())
                        .map_err(|e| GuidanceError::InvalidParameter(e.to_string()))?,
                )
            } else {
                None
            },
            track_frame_seq: 0,
            posts: crate::PostLattice::new(cfg.scene.post_count),
            too_close: false,
        })
    }

    /// What guidance is given for measurement `m`: with a track, a valid
    /// measurement the gate takes in becomes the track's posterior distance
    /// and bearing at its ping, one the gate rejects becomes invalid;
    /// without a track (or without a ping pose) the measurement as it is.
    fn measurement_input(&mut self, m: &NetMeasurement) -> MeasurementInput {
        let ping_yaw_rad = if m.ping_pose_valid == 1 {
            m.ping_yaw_rad()
        } else {
            f64::NAN
        };
        let mut mi = MeasurementInput {
            stamp_s: ns_to_s(m.header.stamp_ns),
            valid: m.valid == 1,
            alpha_rad: m.alpha_rad,
            distance_m: m.distance_corrected_m,
            ping_yaw_rad,
        };
        let (Some(tr), Some(pm)) = (self.track.as_mut(), ping_measurement(m)) else {
            return mi;
        };
        let outcome = tr.update(&pm);
        if !outcome.taken() {
            tracing::debug!(
                "track: measurement of frame {} rejected ({outcome:?})",
                m.frame_seq
            );
            mi.valid = false;
            return mi;
        }
        self.track_frame_seq = m.frame_seq;
        // The posts' lattice in NED: {M}'s phase plus the ping's yaw.
        self.posts.update(m.post_phase_rad + pm.yaw_rad);
        if let Some(e) = tr.estimate_at_ping(&pm) {
            mi.alpha_rad = e.alpha_rad;
            mi.distance_m = e.distance_m;
        }
        mi
    }

    /// Keeps `guidance.post_clearance_m` from every post remembered around
    /// the tracked centre (while there has been a track, lost or not): the
    /// references toward the nearest post are filtered ([`crate::keep_clear_of_posts`]);
    /// an episode is reported as a `failsafe_enter`/`failsafe_exit` pair.
    fn keep_clear_of_posts(
        &mut self,
        now: u64,
        t_s: f64,
        nav: &NavPose,
        refs: &mut RefInput,
    ) -> Result<(), RuntimeError> {
        let g = &self.cfg.guidance;
        let centre = self.track.as_ref().and_then(|t| t.centre());
        let (Some((c, _)), true) = (centre, g.post_clearance_m > 0.0) else {
            return Ok(());
        };
        let sc = &self.cfg.scene;
        let posts = sc.post_positions_at_phase_ned_m(c, self.posts.phase_rad());
        let kept = crate::keep_clear_of_posts(
            nav.ned_m,
            nav.yaw_rad,
            refs.surge_mps,
            refs.sway_mps,
            c,
            &posts,
            sc.post_diameter_m / 2.0,
            g.post_clearance_m,
            g.clearance_gain_per_s,
            g.clearance_speed_max_mps,
        );
        if let Some(k) = kept {
            refs.surge_mps = k.surge_mps;
            refs.sway_mps = k.sway_mps;
            refs.surge_accel_mps2 = 0.0;
            refs.sway_accel_mps2 = 0.0;
        }
        // An episode ends 0.25 m beyond the bound (no event chatter while
        // passing post after post at the bound).
        let clear_again = || {
            crate::nearest_post(nav.ned_m, &posts, sc.post_diameter_m / 2.0)
                .is_none_or(|(c, _)| c >= g.post_clearance_m + 0.25)
        };
        let episode = if self.too_close {
            !clear_again()
        } else {
            kept.is_some()
        };
        if episode != self.too_close {
            self.too_close = episode;
            let (code, text) = match kept {
                Some(k) => (
                    event_code::FAILSAFE_ENTER,
                    format!(
                        "guidance: keeping clear of a post ({:.2} m < {:.2} m)",
                        k.clearance_m, g.post_clearance_m
                    ),
                ),
                None => (
                    event_code::FAILSAFE_EXIT,
                    "guidance: clear of the posts".to_string(),
                ),
            };
            tracing::info!("{text} at {t_s:.1} s");
            self.ev_pub.publish_with(now, now, |x| {
                x.code = code;
                x.process = ProcessId::Guidance as u32;
                x.text = fixed_str(&text);
            })?;
        }
        Ok(())
    }

    /// Writes the track's read-out at `t_s` for the vehicle at `nav` into `x`.
    fn write_track(&self, t_s: f64, nav: &NavPose, x: &mut References) {
        let Some(tr) = &self.track else {
            x.track_state = track_state::OFF;
            x.track_post_phase_rad = f64::NAN;
            return;
        };
        x.track_rejected = tr.rejected_total();
        x.track_frame_seq = self.track_frame_seq;
        x.track_post_phase_rad = self.posts.phase_rad();
        match tr.estimate(t_s, nav) {
            Some(e) => {
                x.track_state = track_state::TRACKING;
                x.track_distance_m = e.distance_m;
                x.track_alpha_rad = e.alpha_rad;
                x.track_distance_rate_mps = e.distance_rate_mps;
                x.track_alpha_rate_radps = e.alpha_rate_radps;
                x.track_cov_d_alpha = e.cov_d_alpha;
                x.track_centre_ned_m = e.centre_ned_m;
            }
            None => {
                x.track_state = track_state::NONE;
                x.track_distance_m = f64::NAN;
                x.track_alpha_rad = f64::NAN;
                x.track_distance_rate_mps = f64::NAN;
                x.track_alpha_rate_radps = f64::NAN;
                x.track_cov_d_alpha = [f64::NAN; 3];
                x.track_centre_ned_m = [f64::NAN; 2];
            }
        }
    }

    /// The outer loop's state (tests).
    pub fn guidance(&self) -> &Guidance {
        &self.g
    }

    /// Applies an operator's command (issue 34) and answers it with an
    /// `operator` event: `value` = its id, the text `accepted: …` or
    /// `refused: …` (the refusal's reason).
    fn operator_command(
        &mut self,
        now: u64,
        t_s: f64,
        c: &OperatorCommand,
    ) -> Result<(), RuntimeError> {
        let kind = operator_command::name(c.kind);
        let r = match c.kind {
            operator_command::PAUSE => self.g.pause(),
            operator_command::RESUME => self.g.resume(),
            operator_command::ABORT => self.g.abort(self.cfg.guidance.operator_abort == "surface"),
            operator_command::RETURN => self.g.return_to_start(),
            operator_command::SET_DEPTHS => {
                let n = (c.n_depths as usize).min(c.depths_m.len());
                self.g.set_depths(&c.depths_m[..n])
            }
            k => Err(format!("unknown command {k}")),
        };
        let text = match &r {
            Ok(what) => format!("accepted: {kind}: {what}"),
            Err(why) => format!("refused: {kind}: {why}"),
        };
        tracing::info!(
            "operator command {} from {}: {text} at {t_s:.1} s",
            c.id,
            str_of(&c.from)
        );
        self.ev_pub.publish_with(now, now, |x| {
            x.code = event_code::OPERATOR;
            x.value = c.id as f64;
            x.process = ProcessId::Guidance as u32;
            x.text = fixed_str(&text);
        })?;
        Ok(())
    }

    fn publish_events(
        &mut self,
        now: u64,
        t_s: f64,
        events: &[GuidanceEvent],
    ) -> Result<(), RuntimeError> {
        for e in events {
            let (code, value, text) = match e {
                GuidanceEvent::PhaseChanged { from, to } => (
                    event_code::PHASE,
                    f64::from(*to as u32),
                    format!("guidance: {} -> {}", from.name(), to.name()),
                ),
                GuidanceEvent::LapCompleted { laps, depth_m } => (
                    event_code::LAP,
                    f64::from(*laps),
                    format!("guidance: lap {laps} done at {depth_m:.1} m"),
                ),
                GuidanceEvent::HoldEntered(r) => (
                    event_code::FAILSAFE_ENTER,
                    0.0,
                    format!("guidance: hold ({r:?})"),
                ),
                GuidanceEvent::HoldExited(r) => (
                    event_code::FAILSAFE_EXIT,
                    0.0,
                    format!("guidance: hold released ({r:?})"),
                ),
                GuidanceEvent::Recovery(step) => (
                    event_code::RECOVERY,
                    f64::from(*step as u32),
                    format!("guidance: lost-track recovery: {}", step.name()),
                ),
                GuidanceEvent::Return(leg) => (
                    event_code::RETURN,
                    f64::from(*leg as u32),
                    format!("guidance: return: {}", leg.name()),
                ),
            };
            tracing::info!("{text} at {t_s:.1} s");
            self.ev_pub.publish_with(now, now, |x| {
                x.code = code;
                x.value = value;
                x.process = ProcessId::Guidance as u32;
                x.text = fixed_str(&text);
            })?;
        }
        Ok(())
    }
}

impl PeriodicNode for GuidanceNode {
    type Error = GuidanceProcessError;

    fn observe(&mut self, act: &Activation) -> Result<(), Self::Error> {
        let now = act.now_ns;
        self.start_ns.get_or_insert(now);
        self.nav.update(now)?;
        let fresh = self.meas.update(now)?;
        self.new_meas.extend(fresh);
        self.new_force += self.force.update(now)?.len();
        let cmds = self.cmds.update(now)?;
        self.new_cmds.extend(cmds);
        Ok(())
    }

    fn step(&mut self, act: &Activation, monitor: &mut LoopMonitor) -> Result<Flow, Self::Error> {
        let now = act.now_ns;
        let since_start_ns = now.saturating_sub(self.start_ns.unwrap_or(now));
        let new_meas = std::mem::take(&mut self.new_meas);
        let new_force = std::mem::take(&mut self.new_force);
        let sonar_period_s = self.cfg.time.sonar_period_s;
        let min_ratio = self.cfg.monitor.min_rate_ratio;
        self.rates.record(now, new_force, new_meas.len());
        if let Some(r) = self.rates.ratio() {
            self.ratio = r;
            // Only judge once the window is full of inner-loop activations.
            let violated = since_start_ns > ns(5.0 * sonar_period_s) && r < min_ratio;
            if violated && !self.rate_hold {
                monitor.rate_separation_violated(now, r, min_ratio)?;
                self.g.force_hold("rate separation below minimum");
                self.rate_hold = true;
            } else if !violated && self.rate_hold {
                self.g.release_hold();
                self.rate_hold = false;
            }
        }
        monitor.rate_ratio = self.ratio;
        if let Some(m) = self.meas.get() {
            monitor.input_age(
                now,
                "measurement",
                now.saturating_sub(m.header.stamp_ns),
                self.stale_ns,
            )?;
        }
        let Some(n) = self.nav.get().copied() else {
            return Ok(Flow::Continue);
        };
        let t_s = ns_to_s(now);
        // Velocities older than 1.5 guidance periods (a stopped nav stream)
        // are not integrated into e_d.
        let nav_fresh = ns_to_s(now.saturating_sub(n.header.stamp_ns)) <= 1.5 * self.period_s;
        let vel = |x: f64| if nav_fresh { x } else { f64::NAN };
        let [u_mps, v_mps, _] = n.body_velocity_mps;
        let nav_in = NavInput {
            yaw_rad: n.yaw_rad(),
            z_m: n.depth_m,
            u_mps: vel(u_mps),
            v_mps: vel(v_mps),
        };
        if self.steps {
            let r = step_references(t_s);
            self.refs_pub.publish_with(now, now, |x| {
                x.surge_mps = r.surge_mps;
                x.sway_mps = r.sway_mps;
                x.yaw_rad = r.yaw_rad;
                x.depth_m = r.depth_m;
                x.yaw_ref_rad = r.yaw_rad;
                x.phase = if t_s >= crate::STEPS_DURATION_S {
                    Phase::Done
                } else {
                    Phase::Steps
                } as u32;
            })?;
            return Ok(Flow::Continue);
        }
        // Every new measurement goes through the track in order; guidance
        // takes the last (normally the only one).
        let mut m_in = None;
        for m in &new_meas {
            m_in = Some(self.measurement_input(m));
        }
        for c in std::mem::take(&mut self.new_cmds) {
            self.operator_command(now, t_s, &c)?;
        }
        let mut out = self.g.step(t_s, &nav_in, m_in.as_ref());
        let ratio = self.ratio;
        let pose = NavPose {
            ned_m: [n.position_ned_m[0], n.position_ned_m[1]],
            yaw_rad: n.yaw_rad(),
            body_velocity_mps: [vel(u_mps), vel(v_mps)],
            yaw_rate_radps: vel(n.yaw_rate_radps()),
        };
        let mut track = References::default();
        self.write_track(t_s, &pose, &mut track);
        self.keep_clear_of_posts(now, t_s, &pose, &mut out.refs)?;
        self.refs_pub.publish_with(now, now, |x| {
            *x = References {
                header: x.header,
                ..track
            };
            x.surge_mps = out.refs.surge_mps;
            x.sway_mps = out.refs.sway_mps;
            x.yaw_rad = out.refs.yaw_rad;
            x.depth_m = out.refs.depth_m;
            x.yaw_ref_rad = out.yaw_ref_rad;
            x.distance_error_m = out.distance_error_m;
            x.heading_travelled_rad = out.heading_travelled_rad;
            x.phase = out.phase as u32;
            x.laps = out.laps;
            x.rate_ratio = ratio;
            x.yaw_rate_radps = out.refs.yaw_rate_radps;
            x.surge_accel_mps2 = out.refs.surge_accel_mps2;
            x.sway_accel_mps2 = out.refs.sway_accel_mps2;
        })?;
        monitor.state = if self.g.in_hold() {
            health_state::DEGRADED
        } else {
            health_state::OK
        };
        self.publish_events(now, t_s, &out.events)?;
        Ok(Flow::Continue)
    }
}

/// Runs the guidance process until the mission ends or a signal arrives.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), GuidanceProcessError> {
    run_node::<Periodic<_>>(args, cfg, &spec(cfg), |ctx| GuidanceNode::new(ctx, cfg))
}

#[cfg(test)]
mod tests {
    //! The guidance node's per-tick logic on the in-memory bus, through the
    //! harness and the lockstep driver (no shared memory).
    use super::*;
    use netinspect_runtime::testing::{TestClock, MS};
    use netinspect_runtime::MemBus;

    struct World {
        clock: TestClock,
        nav: Pub<NavState>,
        meas: Pub<NetMeasurement>,
        force: Pub<ForceCommand>,
        refs: Sub<References>,
        misses: Sub<DeadlineMiss>,
        node: Periodic<GuidanceNode>,
        /// Sonar to centre minus the distance to the net: r_m − the mount.
        centre_beyond_m: f64,
        /// The sonar's pose for a vehicle at the origin facing north.
        ping_pose: [f64; 4],
    }

    fn world(overrides: &[&str]) -> World {
        let set: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        let cfg = Config::for_scenario("T1", &set).unwrap();
        let clock = TestClock::new(&MemBus::new()).unwrap();
        World {
            nav: clock.publisher(topic::NAV_STATE, ProcessId::Plant).unwrap(),
            meas: clock
                .publisher(topic::NET_MEASUREMENT, ProcessId::Detector)
                .unwrap(),
            force: clock
                .publisher(topic::FORCE_COMMAND, ProcessId::Control)
                .unwrap(),
            refs: clock.subscriber(topic::REFERENCES).unwrap(),
            misses: clock.subscriber(topic::DEADLINE_MISS).unwrap(),
            centre_beyond_m: cfg.scene.post_radius_m() - cfg.sonar.mount().forward_m(),
            ping_pose: [cfg.sonar.mount().forward_m(), 0.0, 2.0, 0.0],
            node: clock
                .periodic(&spec(&cfg), |c| GuidanceNode::new(c, &cfg))
                .unwrap(),
            clock,
        }
    }

    impl World {
        /// One barrier at `t`: plant's navigation, control's force command
        /// of the previous tick, the tick, guidance's turn.
        fn tick(&mut self, t: u64) -> References {
            self.nav.publish_with(t, t, |n| n.depth_m = 2.0).unwrap();
            self.clock.run_tick_continue(&mut self.node, t).unwrap();
            self.force.publish_with(t, t, |_| {}).unwrap();
            let r = self.refs.take().unwrap().expect("references every tick");
            assert!(self.refs.take().unwrap().is_none());
            r
        }
        /// A valid detection of the cage straight ahead, `d` m to the net
        /// (its centre r_m beyond, from the sonar at the origin facing
        /// north), from a ping at `ping` published at `t`.
        fn detect(&mut self, ping: u64, t: u64, d: f64) {
            let centre_m = [d + self.centre_beyond_m, 0.0];
            self.meas
                .publish(
                    NetMeasurement {
                        valid: 1,
                        distance_m: d,
                        distance_corrected_m: d,
                        center_m: centre_m,
                        ping_pose_valid: 1,
                        ping_pose: self.ping_pose,
                        ..Default::default()
                    },
                    ping,
                    t,
                )
                .unwrap();
        }
    }

    #[test]
    fn a_detection_starts_the_approach_at_the_next_tick() {
        let mut w = world(&[]);
        assert_eq!(w.tick(0).phase, Phase::Detect as u32);
        // A measurement published during tick 1 is used from tick 2 on.
        w.detect(0, 100 * MS, 8.0);
        assert_eq!(w.tick(100 * MS).phase, Phase::Detect as u32);
        let mut r = w.tick(200 * MS);
        let mut t = 200 * MS;
        while r.phase == Phase::Align as u32 && t < 5_000 * MS {
            t += 100 * MS;
            r = w.tick(t);
        }
        assert_eq!(r.phase, Phase::Approach as u32);
        assert!(r.surge_mps > 0.0, "closing in: u_d = {}", r.surge_mps);
        assert!(
            (r.distance_error_m - (8.0 - 2.5)).abs() < 0.5,
            "{}",
            r.distance_error_m
        );
        assert_eq!(r.depth_m, 2.0);
    }

    #[test]
    fn references_carry_the_track_and_a_fit_off_the_track_is_not_used() {
        let mut w = world(&[]);
        let r = w.tick(0);
        assert_eq!(r.track_state, track_state::NONE);
        assert!(r.track_distance_m.is_nan());
        let mut t = 0;
        for k in 1..=40u64 {
            if k % 8 == 1 {
                w.detect(t, t + 50 * MS, 8.0);
            }
            t = k * 100 * MS;
            w.tick(t);
        }
        t += 100 * MS;
        let r = w.tick(t);
        assert_eq!(r.track_state, track_state::TRACKING);
        assert!(
            (r.track_distance_m - 8.0).abs() < 0.05,
            "{}",
            r.track_distance_m
        );
        assert!(r.track_alpha_rad.abs() < 1e-6);
        assert!(r.track_cov_d_alpha[0] > 0.0 && r.track_cov_d_alpha[2] > 0.0);
        assert_eq!(r.track_rejected, 0);
        let seq = r.track_frame_seq;
        // A fit 1.5 m nearer (a fish before the net): rejected, not used.
        w.meas
            .publish(
                NetMeasurement {
                    valid: 1,
                    frame_seq: 99,
                    distance_corrected_m: 6.5,
                    center_m: [6.5 + w.centre_beyond_m, 0.0],
                    ping_pose_valid: 1,
                    ping_pose: w.ping_pose,
                    ..Default::default()
                },
                t,
                t + 50 * MS,
            )
            .unwrap();
        w.tick(t + 100 * MS);
        let r = w.tick(t + 200 * MS);
        assert_eq!(r.track_rejected, 1);
        assert_eq!(r.track_frame_seq, seq, "the fish's frame was not taken in");
        assert!((r.track_distance_m - 8.0).abs() < 0.05);
    }

    #[test]
    fn rate_separation_below_the_minimum_holds() {
        // A detector that (wrongly) delivers a measurement at every tick
        // while control answers at every tick: ratio 1 < 5.
        let mut w = world(&[]);
        let mut t = 0;
        let mut held = false;
        for _ in 0..60 {
            w.detect(t, t, 8.0);
            let r = w.tick(t);
            held |= r.phase == Phase::Hold as u32;
            t += 100 * MS;
        }
        assert!(held, "guidance holds on a violated rate separation");
        let m = w.misses.take().unwrap().expect("a DeadlineMiss");
        assert_eq!(m.kind, miss_kind::RATE_SEPARATION);
        assert!((0.9..1.1).contains(&(m.measured_ns as f64 / 1000.0)));
    }
}
