//! The `detector` process: woken by the frame event, it reads each frame in
//! place in shared memory (zero-copy), runs the detection pipeline and
//! publishes a `NetMeasurement`.
//!
//! Lockstep timing: a frame stamped at ping time t is processed as soon as it
//! arrives (in parallel with the rest of the stack), but its measurement is
//! published at the first tick ≥ t + `time.detector_latency_s`, the modelled
//! processing delay of Section 6.1.3. Any frame due at tick T was published
//! before plant sent T, so the result never depends on OS scheduling.
//!
//! Initial condition: the first detection uses the known cage centre and the
//! pose carried by the frame (Eq. 4.16-4.18); afterwards the previous
//! estimate, carried forward through the vehicle's motion between the two
//! pings (from the poses in the frames, i.e. the navigation solution) — the
//! thesis used the previous estimate as is.
//!
//! It runs in the runtime's node harness as an event-driven node
//! ([`netinspect_runtime::node::EventNode`]).

use crate::{prior_from_pose, DetectError, Detection, Detector};
use netinspect_config::Config;
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::ports::{Pub, Sub};
use netinspect_runtime::time::ns;
use netinspect_runtime::{
    run_node, Activation, EventNode, LoopMonitor, LoopSpec, Mode, NodeError, Reactive, RunContext,
};
use shared_types::*;
use std::collections::VecDeque;

/// Errors of the detector process: the runtime's or the detector's set-up.
pub type DetectorProcessError = NodeError<DetectError>;

netinspect_runtime::node_error_from!(DetectError);

/// Carries the detector's estimate from one ping to the next, and confirms
/// a new track before it is published (`detector.confirm_pings`).
pub struct PriorTracker {
    cage_center_ned: [f64; 2],
    mount_body: [f64; 3],
    m_per_px: f64,
    /// Last valid centre in {U} (NED) as seen through the navigation solution.
    last_world: Option<[f64; 2]>,
    confirm_pings: u32,
    confirm_gate_m: f64,
    confirm_strong_returns: f64,
    acquire_min_returns: f64,
    reacquire_after_invalid: u32,
    /// Valid pings in a row agreeing in NED.
    streak: u32,
    /// Invalid pings in a row.
    misses: u32,
    /// The track is confirmed (published valid).
    confirmed: bool,
    /// The configured cage position is a prior (false: no map, the first
    /// prior is the first valid estimate).
    map: bool,
}

impl PriorTracker {
    /// A tracker that starts from the known cage position.
    pub fn new(cfg: &Config) -> Self {
        Self {
            cage_center_ned: cfg.scene.cage_center_ned_m,
            mount_body: cfg.sonar.mount_position_body_m,
            m_per_px: cfg.sonar.range_max_m / CANVAS_HEIGHT_PX as f64,
            last_world: None,
            confirm_pings: cfg.detector.confirm_pings,
            confirm_gate_m: cfg.detector.confirm_gate_m,
            confirm_strong_returns: cfg.detector.confirm_strong_returns,
            acquire_min_returns: cfg.detector.acquire_min_returns,
            reacquire_after_invalid: cfg.detector.reacquire_after_invalid,
            streak: 0,
            misses: 0,
            confirmed: false,
            map: true,
        }
    }

    /// A tracker with no map: no prior until the detector has found the
    /// cage in the image (`detector.acquisition = "search"`).
    pub fn without_map(cfg: &Config) -> Self {
        Self {
            map: false,
            ..Self::new(cfg)
        }
    }

    /// Vehicle x, y and yaw from a frame's sonar pose.
    fn vehicle_pose(&self, f: &SonarFrame) -> Option<([f64; 2], f64)> {
        if f.pose_valid != 1 || f.pose_ned.iter().any(|x| !x.is_finite()) {
            return None;
        }
        let yaw = f.pose_yaw_rad();
        let (s, c) = yaw.sin_cos();
        let [mx, my, _] = self.mount_body;
        let [px, py, _] = f.pose_position_ned_m();
        Some(([px - (c * mx - s * my), py - (s * mx + c * my)], yaw))
    }

    /// The prior (px) for this frame, or None to let the detector use its own.
    pub fn prior_px(&self, f: &SonarFrame) -> Option<[f64; 2]> {
        let (xy, yaw) = self.vehicle_pose(f)?;
        let target = self
            .last_world
            .or(self.map.then_some(self.cage_center_ned))?;
        Some(prior_from_pose(
            target,
            xy,
            yaw,
            self.mount_body,
            self.m_per_px,
        ))
    }

    /// Remembers a valid estimate, and confirms a new track: a detection
    /// of a track not yet confirmed is turned `tentative` (invalid) until
    /// `confirm_pings` valid pings in a row (an invalid ping breaks the
    /// streak) agree within `confirm_gate_m` in NED (at least two where the
    /// circle explains fewer than `confirm_strong_returns` posts, each of
    /// them `acquire_min_returns`). A confirmed track stays confirmed until
    /// `reacquire_after_invalid` invalid pings in a row.
    pub fn update(&mut self, f: &SonarFrame, d: &mut Detection) {
        if !d.valid {
            self.misses = self.misses.saturating_add(1);
            // Confirming pings are in a row: a ping with nothing breaks
            // the streak (a fish school that holds still for a few pings
            // is found on some of them only).
            if !self.confirmed {
                self.streak = 0;
            }
            if self.misses >= self.reacquire_after_invalid {
                self.confirmed = false;
                self.streak = 0;
            }
            return;
        }
        self.misses = 0;
        let Some(([x, y], yaw)) = self.vehicle_pose(f) else {
            return;
        };
        let (s, c) = yaw.sin_cos();
        // {M} → {B} → {U}.
        let bx = d.center_m[0] + self.mount_body[0];
        let by = d.center_m[1] + self.mount_body[1];
        let w = [x + c * bx - s * by, y + s * bx + c * by];
        if !self.confirmed {
            let agrees = self.streak > 0
                && self
                    .last_world
                    .is_some_and(|p| (p[0] - w[0]).hypot(p[1] - w[1]) <= self.confirm_gate_m);
            // A confirming ping meets the acquisition's standard itself
            // (`acquire_min_returns`): the prior a tentative circle hands
            // the next ping needs only `track_min_returns`, which a school
            // that holds still meets again.
            let counts = self.confirm_strong_returns <= 0.0
                || d.returns <= 0.0
                || d.returns >= self.acquire_min_returns;
            self.streak = match (counts, agrees) {
                (false, _) => 0,
                (true, true) => self.streak + 1,
                (true, false) => 1,
            };
            // A circle that explains few posts (a school of fish lines up
            // with four sites of the lattice by chance in heavy clutter)
            // must hold still in NED for a second ping; one that explains
            // many is published at once. Detections without a post count
            // (returns 0: the thesis's acquisition, the net wall) follow
            // `confirm_pings` alone.
            let weak = d.returns > 0.0 && d.returns < self.confirm_strong_returns;
            let need = if weak {
                self.confirm_pings.max(2)
            } else {
                self.confirm_pings
            };
            self.confirmed = self.streak >= need;
        }
        self.last_world = Some(w);
        if !self.confirmed {
            d.valid = false;
            d.reason = invalid_reason::TENTATIVE;
        }
    }
}

struct Pending {
    due_ns: u64,
    msg: NetMeasurement,
}

/// The detector node: the pipeline, the prior tracker and the measurements
/// waiting for their modelled latency (lockstep).
pub struct DetectorNode {
    frames: Sub<SonarFrame>,
    meas_pub: Pub<NetMeasurement>,
    det: Detector,
    tracker: PriorTracker,
    /// Lockstep: the modelled processing delay (`time.detector_latency_s`)
    /// a measurement waits before it is published; realtime: None (the
    /// delay is the real one, published at once).
    modelled_latency_ns: Option<u64>,
    pending: VecDeque<Pending>,
    frames_seen: u64,
    next_wait_note_ns: u64,
    frame_service: String,
}

/// The loop of the detector process: one activation per frame, bounded by
/// the modelled latency (at least one control period).
pub fn spec(cfg: &Config) -> LoopSpec {
    LoopSpec {
        deadline_s: cfg.time.detector_latency_s.max(cfg.time.control_period_s),
        ..LoopSpec::periodic(ProcessId::Detector, cfg.time.sonar_period_s, cfg)
    }
}

impl DetectorNode {
    /// Opens the node's ports on `ctx`.
    pub fn new(ctx: &RunContext, cfg: &Config) -> Result<Self, DetectorProcessError> {
        Ok(Self {
            frames: Sub::<SonarFrame>::open(ctx, topic::SONAR_FRAME)?,
            meas_pub: Pub::<NetMeasurement>::open(
                ctx,
                topic::NET_MEASUREMENT,
                ProcessId::Detector,
            )?,
            det: Detector::new(&cfg.detector, &cfg.scene, &cfg.sonar)?,
            tracker: PriorTracker::new(cfg),
            modelled_latency_ns: (ctx.mode == Mode::Lockstep)
                .then(|| ns(cfg.time.detector_latency_s)),
            pending: VecDeque::new(),
            frames_seen: 0,
            next_wait_note_ns: 2_000_000_000,
            frame_service: ctx.service_name(topic::SONAR_FRAME),
        })
    }

    /// Frames processed so far.
    pub fn frames_seen(&self) -> u64 {
        self.frames_seen
    }

    /// Measurements computed and not yet due (lockstep).
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// The measurement of one frame, read in place.
    fn measure(&mut self, f: &SonarFrame) -> NetMeasurement {
        let prior = self.tracker.prior_px(f);
        let mut d = self.det.process_frame(f, prior);
        self.tracker.update(f, &mut d);
        let mut m = NetMeasurement::default();
        d.write_to(&mut m);
        m.frame_seq = f.header.seq;
        m.ping_pose_valid = f.pose_valid;
        m.set_ping_pose(f.pose_position_ned_m(), f.pose_yaw_rad());
        m.header.stamp_ns = f.header.stamp_ns;
        m
    }
}

impl EventNode for DetectorNode {
    type Error = DetectorProcessError;

    fn wake_topics(&self) -> Vec<&'static str> {
        vec![topic::SONAR_FRAME]
    }

    /// Processes every queued frame. Each frame is one activation of the
    /// monitor, which times the whole pipeline.
    fn on_input(&mut self, now_ns: u64, monitor: &mut LoopMonitor) -> Result<(), Self::Error> {
        while let Some(sample) = self.frames.receive()? {
            let f = sample.payload();
            monitor.begin(
                &Activation {
                    now_ns,
                    seq: f.header.seq,
                    lateness_ns: 0,
                    stop: false,
                },
                false,
            )?;
            let m = self.measure(f);
            drop(sample);
            if let Some(latency_ns) = self.modelled_latency_ns {
                self.pending.push_back(Pending {
                    due_ns: m.header.stamp_ns + latency_ns,
                    msg: m,
                });
            } else {
                let now = m.header.stamp_ns.max(now_ns);
                self.meas_pub.publish(m, m.header.stamp_ns, now)?;
            }
            monitor.end(now_ns)?;
            self.frames_seen += 1;
        }
        Ok(())
    }

    /// Publishes the measurements due at this tick (their frames were
    /// published before plant sent it).
    fn on_tick(&mut self, act: &Activation, _monitor: &mut LoopMonitor) -> Result<(), Self::Error> {
        while self.pending.front().is_some_and(|p| p.due_ns <= act.now_ns) {
            if let Some(p) = self.pending.pop_front() {
                self.meas_pub
                    .publish(p.msg, p.msg.header.stamp_ns, act.now_ns)?;
            }
        }
        // No producer yet (e.g. `--sonar external`): say so every 10 s.
        if self.frames_seen == 0 && act.now_ns >= self.next_wait_note_ns {
            tracing::info!(
                "detector: waiting for SonarFrame on {} (no producer has published yet)",
                self.frame_service
            );
            self.next_wait_note_ns = act.now_ns + 10_000_000_000;
        }
        Ok(())
    }

    fn finish(&mut self, _monitor: &mut LoopMonitor) -> Result<(), Self::Error> {
        tracing::info!("detector: {} frames processed", self.frames_seen);
        Ok(())
    }
}

/// Runs the detector process until the mission ends or a signal arrives.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), DetectorProcessError> {
    run_node::<Reactive<_>>(args, cfg, &spec(cfg), |ctx| DetectorNode::new(ctx, cfg))
}

#[cfg(test)]
mod tests {
    //! The detector node's logic on the in-memory bus, through the harness
    //! and the lockstep driver (no shared memory), on frames of the
    //! simulator.
    use super::*;
    use netinspect_runtime::testing::{TestClock, MS};
    use netinspect_runtime::{Flow, MemBus, Turn};
    use netinspect_sonar::{Simulator, SonarPose};

    /// The detector node on a bus with a clock, a sonar publisher (with the
    /// config's topic faults) and a measurement subscriber.
    struct World {
        clock: TestClock,
        frames: Pub<SonarFrame>,
        meas: Sub<NetMeasurement>,
        node: Reactive<DetectorNode>,
        sim: Simulator,
    }

    fn world(cfg: &Config) -> World {
        let clock = TestClock::new(&MemBus::new()).unwrap();
        let producer = clock.node_ctx().with_faults(&cfg.faults);
        World {
            frames: Pub::open(&producer, topic::SONAR_FRAME, ProcessId::Sonar).unwrap(),
            meas: clock.subscriber(topic::NET_MEASUREMENT).unwrap(),
            node: clock
                .reactive(&spec(cfg), |c| DetectorNode::new(c, cfg))
                .unwrap(),
            sim: Simulator::new(cfg).unwrap(),
            clock,
        }
    }

    impl World {
        /// The frame of T1's start, pinged and published at 0: 15 m north
        /// of the origin facing the cage centre at (30, 0), 8.6 m from the
        /// posts.
        fn ping_at_start(&mut self) {
            let pose = SonarPose {
                position_ned_m: [15.0, 0.0, 2.0],
                yaw_rad: 0.0,
            };
            let sim = &mut self.sim;
            self.frames
                .publish_frame_in_place(0, 0, |f| sim.render(&pose, 1, 0, f).map(|_| ()))
                .unwrap()
                .unwrap();
        }

        /// Ticks 0, 0.1 s, …: the measurements published at each.
        fn ticks(&mut self, n: u64) -> Vec<(u64, NetMeasurement)> {
            let mut got = Vec::new();
            for k in 0..n {
                let t = k * 100 * MS;
                self.clock.tick(t).unwrap();
                assert_eq!(self.node.run_once().unwrap(), Turn::Ran(Flow::Continue));
                while let Some(m) = self.meas.take().unwrap() {
                    got.push((t, m));
                }
            }
            got
        }
    }

    #[test]
    fn measurement_published_at_the_first_tick_after_the_modelled_latency() {
        let mut w = world(&Config::for_scenario("T1", &[]).unwrap());
        w.ping_at_start();
        let got = w.ticks(4);
        assert_eq!(w.node.node().frames_seen(), 1);
        assert_eq!(got.len(), 1);
        let (t, m) = got[0];
        assert_eq!(t, 200 * MS, "time.detector_latency_s = 0.2 after the ping");
        assert_eq!(m.header.stamp_ns, 0);
        assert_eq!(m.header.publish_ns, 200 * MS);
        assert_eq!(m.valid, 1, "reason {}", invalid_reason::name(m.reason));
        assert!(
            (m.distance_m - 8.6).abs() < 0.6,
            "distance {} m",
            m.distance_m
        );
        assert_eq!(m.ping_pose_valid, 1);
        // The pipeline is timed: one activation of the detector's loop.
        let s = w.node.monitor().stats();
        assert_eq!(s.activations, 1);
        assert!(s.exec_max_ns > 0);
        let ticks: Vec<_> = w
            .clock
            .tick_answers()
            .unwrap()
            .iter()
            .filter_map(|a| a.tick_seq)
            .collect();
        assert_eq!(ticks, vec![0, 1, 2, 3], "every tick answered");
    }

    #[test]
    fn a_corrupt_frame_is_an_invalid_measurement_with_its_reason() {
        let mut cfg = Config::for_scenario("T1", &[]).unwrap();
        cfg.faults.corrupt.push(netinspect_config::CorruptFault {
            topic: "frames".into(),
            at_s: 0.0,
        });
        let mut w = world(&cfg);
        w.ping_at_start();
        let got = w.ticks(3);
        assert_eq!(got.len(), 1, "a measurement, not a crash");
        assert_eq!(got[0].1.valid, 0);
        assert_eq!(got[0].1.reason, invalid_reason::BAD_FRAME);
    }

    /// `detector.confirm_pings`: a new track is `tentative` until it holds
    /// still in NED; a confirmed one stays valid until the track is lost.
    #[test]
    fn a_new_track_is_tentative_until_confirmed_in_ned() {
        let mut cfg = Config::default_config().unwrap();
        cfg.detector.confirm_pings = 2;
        cfg.sonar.mount_position_body_m = [0.0; 3];
        let mut t = PriorTracker::new(&cfg);
        let mut f = SonarFrame::new_boxed();
        f.pose_valid = 1;
        let seen = |center_m: [f64; 2]| Detection {
            valid: true,
            center_m,
            ..Detection::default()
        };
        // Facing north from the origin: {M} x is north.
        f.set_pose([0.0, 0.0, 2.0], 0.0);
        let mut d = seen([9.0, 0.0]);
        t.update(&f, &mut d);
        assert!(!d.valid && d.reason == invalid_reason::TENTATIVE);
        // 1 m further north, the centre 1 m nearer: the same place in NED.
        f.set_pose([1.0, 0.0, 2.0], 0.0);
        let mut d = seen([8.0, 0.1]);
        t.update(&f, &mut d);
        assert!(d.valid, "{d:?}");
        // Confirmed: it stays valid where the estimate moves.
        let mut d = seen([6.0, 2.0]);
        t.update(&f, &mut d);
        assert!(d.valid);
        // Lost, then a circle elsewhere each ping: never confirmed.
        for _ in 0..cfg.detector.reacquire_after_invalid {
            t.update(&f, &mut Detection::default());
        }
        for k in 0..4 {
            let mut d = seen([8.0, 3.0 * f64::from(k)]);
            t.update(&f, &mut d);
            assert!(!d.valid && d.reason == invalid_reason::TENTATIVE, "{k}");
        }
    }

    /// `detector.confirm_strong_returns`: with `confirm_pings` = 1, a new
    /// track from a circle that explains few posts waits one ping in NED;
    /// one that explains many, or whose posts were not counted, is
    /// published at once.
    #[test]
    fn a_weak_new_track_waits_a_ping_a_strong_one_does_not() {
        let mut cfg = Config::default_config().unwrap();
        cfg.detector.confirm_pings = 1;
        cfg.detector.confirm_strong_returns = 5.0;
        cfg.sonar.mount_position_body_m = [0.0; 3];
        let mut f = SonarFrame::new_boxed();
        f.pose_valid = 1;
        f.set_pose([0.0, 0.0, 2.0], 0.0);
        let seen = |center_m: [f64; 2], returns: f64| Detection {
            valid: true,
            center_m,
            returns,
            ..Detection::default()
        };
        let mut t = PriorTracker::new(&cfg);
        let mut d = seen([9.0, 0.0], 4.0);
        t.update(&f, &mut d);
        assert!(!d.valid && d.reason == invalid_reason::TENTATIVE);
        // A weak circle elsewhere: tentative again, not confirmed.
        let mut d = seen([9.0, 3.0], 4.0);
        t.update(&f, &mut d);
        assert!(!d.valid && d.reason == invalid_reason::TENTATIVE);
        // A ping with nothing between two at the same place: the streak
        // is broken, the second is tentative again.
        t.update(&f, &mut Detection::default());
        let mut d = seen([9.0, 3.1], 4.0);
        t.update(&f, &mut d);
        assert!(!d.valid && d.reason == invalid_reason::TENTATIVE);
        // The same place on the next ping: confirmed.
        let mut d = seen([9.0, 3.2], 4.0);
        t.update(&f, &mut d);
        assert!(d.valid, "{d:?}");
        for (returns, what) in [(5.0, "strong"), (0.0, "not counted")] {
            let mut t = PriorTracker::new(&cfg);
            let mut d = seen([9.0, 0.0], returns);
            t.update(&f, &mut d);
            assert!(d.valid, "{what}: {d:?}");
        }
        // A confirming ping explains acquire_min_returns posts itself: the
        // tentative circle's prior explaining only 3 does not confirm it.
        let mut t = PriorTracker::new(&cfg);
        let min = cfg.detector.acquire_min_returns;
        for (returns, valid) in [(min, false), (min - 1.0, false), (min, false), (min, true)] {
            let mut d = seen([9.0, 0.0], returns);
            t.update(&f, &mut d);
            assert_eq!(d.valid, valid, "{returns}: {d:?}");
        }
        // Off: a weak circle is published at once.
        cfg.detector.confirm_strong_returns = 0.0;
        let mut t = PriorTracker::new(&cfg);
        let mut d = seen([9.0, 0.0], 3.0);
        t.update(&f, &mut d);
        assert!(d.valid);
    }

    #[test]
    fn without_a_map_the_first_prior_is_the_first_estimate() {
        let mut cfg = Config::default_config().unwrap();
        cfg.sonar.mount_position_body_m = [0.0; 3];
        let mut f = SonarFrame::new_boxed();
        f.pose_valid = 1;
        f.set_pose([0.0, 0.0, 2.0], 0.0);
        assert!(PriorTracker::new(&cfg).prior_px(&f).is_some());
        let mut t = PriorTracker::without_map(&cfg);
        assert_eq!(t.prior_px(&f), None);
        t.update(&f, &mut Detection::default());
        assert_eq!(t.prior_px(&f), None);
        let mut d = Detection {
            valid: true,
            center_m: [9.0, 0.0],
            ..Detection::default()
        };
        t.update(&f, &mut d);
        let p = t.prior_px(&f).unwrap();
        let m_per_px = cfg.sonar.range_max_m / CANVAS_HEIGHT_PX as f64;
        let q = crate::detector::px_to_m(p, m_per_px);
        assert!((q[0] - 9.0).abs() < 1e-9 && q[1].abs() < 1e-9, "{q:?}");
    }
}
