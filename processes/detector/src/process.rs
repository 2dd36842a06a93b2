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
//! Initial condition: [`PriorTracker`] (prior.rs): the known cage centre
//! seen from the frame's pose for the first detection, afterwards the
//! previous estimate carried through the vehicle's motion.
//!
//! It runs in the runtime's node harness as an event-driven node
//! ([`netinspect_runtime::node::EventNode`]).

use crate::{DetectError, Detector, PriorTracker};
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
        d.to_measurement(f)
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
}
