//! The `sonar` process: the simulated FLS producer. At every ping instant it
//! renders the scene from the ground-truth pose of that instant directly into
//! a loaned shared-memory `SonarFrame` and publishes it (zero-copy). The
//! frame carries the pose the vehicle's navigation gives for that instant
//! (`NavState`), as a real sonar's driver stamps its frames: with
//! navigation drift the image is the truth's and the pose is not. Without
//! a navigation state yet, the truth's pose stands in.
//!
//! With `sonar.producer = "replay:FILE"` it publishes the frames of a
//! recording instead (see [`crate::replay`]); nothing else in the stack
//! changes. It runs in the runtime's node harness
//! ([`netinspect_runtime::node`]).
//!
//! Sensor faults (`[faults].sensor`, `sensor_random_share`; see
//! [`sensor_faults`]) are applied to the rendered frame before it is sent,
//! and reported as `fault` events.

// The module lives in its own file beside this one; it is declared here so
// that the simulator's `lib.rs` stays as it is.

use crate::sensor_faults::{self, SensorFaultPlan};
use crate::{PingContext, Simulator, SonarError, SonarPose};
use netinspect_config::Config;
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::ports::{Latest, Pub, Sub};
use netinspect_runtime::time::ns;
use netinspect_runtime::{
    run_node, Activation, Flow, LoopMonitor, LoopSpec, Mode, Periodic, PeriodicNode, RunContext,
    RuntimeError,
};
use shared_types::*;

/// Errors of the sonar process.
#[derive(Debug, thiserror::Error)]
pub enum SonarProcessError {
    /// Runtime / IPC failure.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// Simulator set-up failure.
    #[error(transparent)]
    Sonar(#[from] SonarError),
    /// Replay file failure.
    #[error(transparent)]
    Replay(#[from] crate::replay::ReplayError),
    /// The Oculus producer's set-up (its address).
    #[error(transparent)]
    Oculus(#[from] crate::oculus::OculusLinkError),
}

/// The sonar node: the simulator (or a replayed recording) and its ports.
pub struct SonarNode {
    period_ns: u64,
    seed: u64,
    gt: Latest<GroundTruth>,
    nav: Latest<NavState>,
    frames: Pub<SonarFrame>,
    ev_pub: Pub<MissionEvent>,
    sim: Simulator,
    replay: Option<crate::replay::ReplaySource>,
    oculus: Option<crate::oculus::OculusLink>,
    vertical_fov_rad: f64,
    ping_seq: u64,
    /// The simulator rendered a ping: the next one's speckle is drawn in
    /// the background once this activation is answered (issue 35: off
    /// the ping's path in both modes; drawn in the foreground at the tick
    /// after the ping, it slowed the detection it ran beside, and in
    /// realtime it came just before the next render).
    speckle_due: bool,
    last_error: Option<String>,
    faults: SensorFaultPlan,
    /// Run-clock origin of the fault times (realtime: `faults.origin_mono_ns`).
    fault_origin_ns: u64,
}

/// The loop of the sonar process.
pub fn spec(cfg: &Config) -> LoopSpec {
    LoopSpec::periodic(ProcessId::Sonar, cfg.time.sonar_period_s, cfg)
}

impl SonarNode {
    /// Opens the node's ports on `ctx` (and the replayed recording, if any).
    /// `run_dir`: where the run's outputs go (the Oculus log).
    pub fn new(
        ctx: &RunContext,
        cfg: &Config,
        run_dir: Option<&std::path::Path>,
    ) -> Result<Self, SonarProcessError> {
        let gt = Latest::new_plant_state(Sub::<GroundTruth>::open(ctx, topic::GROUND_TRUTH)?);
        let nav = Latest::new_plant_state(Sub::<NavState>::open(ctx, topic::NAV_STATE)?);
        let frames = Pub::<SonarFrame>::open(ctx, topic::SONAR_FRAME, ProcessId::Sonar)?;
        let ev_pub = Pub::<MissionEvent>::open(ctx, topic::EVENTS, ProcessId::Sonar)?;
        let sim = Simulator::new(cfg)?;
        let replay = match cfg.sonar.producer.replay_path() {
            Some(p) => {
                let r = crate::replay::ReplaySource::open(p)?;
                let what = match &r {
                    crate::replay::ReplaySource::Recording(_) => "the frames of the recording",
                    crate::replay::ReplaySource::Log(l) => match l.format() {
                        crate::logs::LogFormat::Oculus => "the pings of the Oculus log",
                        crate::logs::LogFormat::Aris => "the frames of the ARIS recording",
                    },
                };
                tracing::info!("sonar: replaying {what} {}", p.display());
                Some(r)
            }
            None => None,
        };
        let oculus = match cfg.sonar.producer.oculus_target() {
            Some(t) => {
                let mut l = crate::oculus::OculusLink::new(t, cfg)?;
                if let (true, Some(dir)) = (cfg.sonar.oculus_log, run_dir) {
                    let path = dir.join(crate::oculus::LOG_FILE_NAME);
                    let lockstep = ctx.mode == Mode::Lockstep;
                    l = l.with_log(crate::oculus::LinkLog::create(&path, lockstep)?);
                }
                tracing::info!("sonar: frames from {}", l.describe());
                Some(l)
            }
            None => None,
        };
        let origin_ns = if ctx.mode == Mode::Realtime {
            cfg.faults.origin_mono_ns
        } else {
            0
        };
        Ok(Self {
            period_ns: ns(cfg.time.sonar_period_s),
            seed: cfg.mission.seed,
            gt,
            nav,
            frames,
            ev_pub,
            sim,
            replay,
            oculus,
            vertical_fov_rad: cfg.sonar.vertical_fov_deg.to_radians(),
            ping_seq: 0,
            speckle_due: false,
            last_error: None,
            faults: SensorFaultPlan::new(cfg, origin_ns),
            fault_origin_ns: origin_ns,
        })
    }

    /// Frames rendered so far.
    pub fn pings(&self) -> u64 {
        self.ping_seq
    }
}

impl PeriodicNode for SonarNode {
    type Error = SonarProcessError;

    fn observe(&mut self, act: &Activation) -> Result<(), Self::Error> {
        self.gt.update(act.now_ns)?;
        self.nav.update(act.now_ns)?;
        Ok(())
    }

    fn after_answer(&mut self, _act: &Activation) -> Result<(), Self::Error> {
        if std::mem::take(&mut self.speckle_due) {
            self.sim.draw_speckle_ahead(self.seed, self.ping_seq);
        }
        Ok(())
    }

    fn step(&mut self, act: &Activation, _monitor: &mut LoopMonitor) -> Result<Flow, Self::Error> {
        let now = act.now_ns;
        if let Some(r) = self.replay.as_mut() {
            match r {
                crate::replay::ReplaySource::Recording(r) => {
                    if let Some(rec) = r.due(now)? {
                        let stamp = rec.header.stamp_ns;
                        self.frames.publish_frame_in_place(stamp, now, |f| {
                            // One copy from the decoded recording into shared
                            // memory.
                            // SAFETY: both point to valid, aligned,
                            // non-overlapping SonarFrames (one on the heap,
                            // one loaned).
                            unsafe {
                                core::ptr::copy_nonoverlapping(&*rec as *const SonarFrame, f, 1)
                            };
                            Ok::<(), SonarError>(())
                        })??;
                        if r.finished() {
                            tracing::info!("sonar: replay finished after {} frames", r.published());
                        }
                    }
                }
                crate::replay::ReplaySource::Log(_) => self.log_ping(now)?,
            }
            return Ok(Flow::Continue);
        }
        if self.oculus.is_some() {
            return self.oculus_ping(now);
        }
        let Some(g) = self.gt.get().copied() else {
            return Ok(Flow::Continue);
        };
        let pose = SonarPose {
            position_ned_m: g.position_ned_m,
            yaw_rad: g.yaw_rad(),
        };
        let ctx = PingContext {
            time_s: shared_types::time::ns_to_s(now),
            velocity_rel_water_body_mps: g.body_velocity_rel_water_mps,
            structure: true,
        };
        // The pose stamped on the frame: navigation's at (or just before)
        // the ping; the truth's while there is none.
        let stamped = match self.nav.get() {
            Some(n) if now.saturating_sub(n.header.stamp_ns) <= self.period_ns => SonarPose {
                position_ned_m: n.position_ned_m,
                yaw_rad: n.yaw_rad(),
            },
            _ => pose,
        };
        let (seed, seq) = (self.seed, self.ping_seq);
        let sim = &mut self.sim;
        let fault = self.faults.fault_at(now, seq);
        let params = self.faults.params();
        let dropped = self.frames.dropped();
        let r = self.frames.publish_frame_in_place(now, now, |f| {
            sim.render_at(&pose, &ctx, seed, seq, f)?;
            f.set_pose(sim.sonar_position_ned(&stamped), stamped.yaw_rad);
            if let Some((kind, _)) = fault {
                sensor_faults::apply(kind, f, params, seed, seq);
            }
            Ok::<(), SonarError>(())
        })?;
        match r {
            Ok(_) => {
                if !self.faults.is_off() {
                    // A frame a `drop` fault swallowed was not faulted.
                    let sent = self.frames.dropped() == dropped;
                    self.report_faults(now, seq, if sent { fault } else { None })?;
                }
                self.ping_seq += 1;
                self.speckle_due = true;
                self.last_error = None;
            }
            // A pose the simulator cannot render (above the surface, inside
            // the cage): no frame, reported once per episode.
            Err(e) => self.no_frame(now, &e)?,
        }
        Ok(Flow::Continue)
    }
}

impl SonarNode {
    /// One ping of the Oculus: fire, the first ping after it into the
    /// loaned frame, stamped at this ping instant with navigation's pose
    /// (the truth's while there is none). A link that fails gives no frame
    /// and one named event per episode; the next ping reconnects.
    fn oculus_ping(&mut self, now: u64) -> Result<Flow, SonarProcessError> {
        let meta = self.ping_meta(now, now);
        let Some(link) = self.oculus.as_mut() else {
            return Ok(Flow::Continue);
        };
        let r = self
            .frames
            .publish_frame_in_place(now, now, |f| link.ping_into(&meta, f).map(|_| ()))?;
        match r {
            Ok(_) => {
                if self.last_error.take().is_some() {
                    tracing::info!("sonar: the Oculus at {} answers again", link.addr());
                }
                self.ping_seq += 1;
            }
            Err(e) => self.no_frame(now, &e)?,
        }
        Ok(Flow::Continue)
    }

    /// The metadata of a device's ping (live or logged) stamped at
    /// `stamp_ns`: navigation's pose at the ping instant `now` (the truth's
    /// while there is none), moved to the sonar's mount.
    fn ping_meta(&self, now: u64, stamp_ns: u64) -> netinspect_sonar_adapters::FrameMeta {
        let stamped = match (self.nav.get(), self.gt.get()) {
            (Some(n), _) if now.saturating_sub(n.header.stamp_ns) <= self.period_ns => {
                Some((n.position_ned_m, n.yaw_rad()))
            }
            (_, Some(g)) => Some((g.position_ned_m, g.yaw_rad())),
            _ => None,
        };
        let pose_ned = stamped.map(|(p, yaw)| {
            let s = self.sim.sonar_position_ned(&SonarPose {
                position_ned_m: p,
                yaw_rad: yaw,
            });
            [s[0], s[1], s[2], 0.0, 0.0, yaw]
        });
        netinspect_sonar_adapters::FrameMeta {
            seq: self.ping_seq,
            stamp_ns,
            vertical_fov_rad: self.vertical_fov_rad,
            pose_ned,
            ..Default::default()
        }
    }

    /// `replay:FILE.oculus|.aris`: the newest logged ping due now, through
    /// the live driver's conversion, stamped at its logged instant with
    /// navigation's pose; a ping that cannot become a frame gives no frame
    /// and an event, as live.
    fn log_ping(&mut self, now: u64) -> Result<(), SonarProcessError> {
        let Some(crate::replay::ReplaySource::Log(r)) = self.replay.as_mut() else {
            return Ok(());
        };
        let ping = r.due(now);
        if let Some(why) = r.take_end_error() {
            tracing::warn!("sonar: replay: {why}");
        }
        let (finished, published, skipped) = (r.finished(), r.published(), r.skipped());
        let Some(due) = ping else {
            return Ok(());
        };
        let meta = self.ping_meta(now, due.stamp_ns);
        let id = due.ping.id;
        let r = self
            .frames
            .publish_frame_in_place(due.stamp_ns, now, |f| due.ping.to_frame(&meta, f))?;
        match r {
            Ok(_) => {
                self.ping_seq += 1;
                self.last_error = None;
            }
            Err(why) => self.no_frame(now, &format!("logged ping {id}: {why}"))?,
        }
        if finished {
            tracing::info!(
                "sonar: replay finished after {published} pings ({skipped} skipped: \
                 due with a newer one at the same ping instant)"
            );
        }
        Ok(())
    }

    /// No frame at this ping: a `failsafe_enter` event naming why, once per
    /// episode (a new reason is a new episode).
    fn no_frame(&mut self, now: u64, e: &dyn std::fmt::Display) -> Result<(), SonarProcessError> {
        let text = format!("sonar: no frame: {e}");
        if self.last_error.as_deref() != Some(text.as_str()) {
            tracing::warn!("{text}");
            self.ev_pub.publish_with(now, now, |x| {
                x.code = event_code::FAILSAFE_ENTER;
                x.process = ProcessId::Sonar as u32;
                x.text = fixed_str(&text);
            })?;
            self.last_error = Some(text);
        }
        Ok(())
    }

    /// `fault` events: the first frame of a sensor-fault window, its end,
    /// and every frame the random share hit.
    fn report_faults(
        &mut self,
        now: u64,
        seq: u64,
        applied: Option<(
            netinspect_config::SensorFaultKind,
            sensor_faults::FaultCause,
        )>,
    ) -> Result<(), SonarProcessError> {
        let r = self.faults.commit(now, applied);
        let mut texts: Vec<String> = r
            .ended
            .iter()
            .map(|i| self.faults.describe_end(*i))
            .collect();
        if let Some((kind, cause)) = r.applied {
            let new_window =
                matches!(cause, sensor_faults::FaultCause::Window(i) if r.started.contains(&i));
            if new_window || cause == sensor_faults::FaultCause::Random {
                texts.push(self.faults.describe(kind, cause, seq));
            }
        }
        for text in texts {
            let t_s = shared_types::time::ns_to_s(now.saturating_sub(self.fault_origin_ns));
            tracing::warn!("sonar: {text} at {t_s:.1} s");
            self.ev_pub.publish_with(now, now, |x| {
                x.code = event_code::FAULT;
                x.process = ProcessId::Sonar as u32;
                x.value = seq as f64;
                x.text = fixed_str(&text);
            })?;
        }
        Ok(())
    }
}

/// Runs the sonar process until the mission ends or a signal arrives.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), SonarProcessError> {
    run_node::<Periodic<_>>(args, cfg, &spec(cfg), |ctx| {
        SonarNode::new(ctx, cfg, args.config.parent())
    })
}

#[cfg(test)]
mod tests {
    //! The sonar node's per-tick logic on the in-memory bus, through the
    //! harness and the lockstep driver (no shared memory).
    use super::*;
    use netinspect_runtime::testing::{TestClock, MS};
    use netinspect_runtime::{Harness, MemBus};

    type Ports = (
        MemBus,
        TestClock,
        Pub<GroundTruth>,
        Sub<SonarFrame>,
        Sub<MissionEvent>,
    );

    /// The bus, plant's clock, the ground truth it publishes and the
    /// subscribers to what the sonar publishes.
    fn ports() -> Ports {
        let bus = MemBus::new();
        let clock = TestClock::new(&bus).unwrap();
        let gt =
            Pub::<GroundTruth>::open(&clock.ctx, topic::GROUND_TRUTH, ProcessId::Plant).unwrap();
        let frames = Sub::<SonarFrame>::open(&clock.ctx, topic::SONAR_FRAME).unwrap();
        let events = Sub::<MissionEvent>::open(&clock.ctx, topic::EVENTS).unwrap();
        (bus, clock, gt, frames, events)
    }

    /// The sonar node on the bus, in lockstep.
    fn node(bus: &MemBus, cfg: &Config) -> Periodic<SonarNode> {
        let ctx = RunContext::in_memory(bus, "t", Mode::Lockstep);
        Periodic::new(&ctx, &spec(cfg), SonarNode::new(&ctx, cfg, None).unwrap()).unwrap()
    }

    #[test]
    fn one_frame_per_ping_rendered_from_the_pose_of_that_instant() {
        let cfg = Config::for_scenario("T1", &[]).unwrap();
        let (bus, mut clock, mut gt, frames, events) = ports();
        let mut node = node(&bus, &cfg);
        let mut stamps = Vec::new();
        for k in 0..17u64 {
            let t = k * 100 * MS;
            // Plant: 15 m north of the origin, moving north at 0.1 m/s; at
            // t = 1.6 s it has surfaced (z < 0), where no frame can be made.
            let z = if k < 16 { 2.0 } else { -0.5 };
            gt.publish_with(t, t, |g| {
                g.position_ned_m = [15.0 + 0.01 * k as f64, 0.0, z];
            })
            .unwrap();
            clock.run_tick_continue(&mut node, t).unwrap();
            while let Some(f) = frames.receive().unwrap() {
                let f = f.payload();
                stamps.push(f.header.stamp_ns);
                assert_eq!(f.header.publish_ns, t);
                assert_eq!(f.pose_valid, 1);
                assert!((f.pose_position_ned_m()[0] - (15.0 + 0.01 * k as f64)).abs() < 0.5);
                assert!(f.n_beams >= 2 && f.n_bins >= 2);
                let bytes = (f.n_beams * f.n_bins) as usize;
                assert!(f.data[..bytes].iter().any(|&b| b > 0), "an image");
            }
        }
        assert_eq!(
            stamps,
            vec![0, 800 * MS],
            "a ping every 0.8 s, none at 1.6 s"
        );
        assert_eq!(node.node().pings(), 2);
        let e = events
            .take()
            .unwrap()
            .expect("the surfaced pose is reported");
        assert_eq!(e.code, event_code::FAILSAFE_ENTER);
        assert!(
            str_of(&e.text).starts_with("sonar: no frame"),
            "{}",
            str_of(&e.text)
        );
        let ticks: Vec<u64> = clock
            .tick_answers()
            .unwrap()
            .iter()
            .filter_map(|a| a.tick_seq)
            .collect();
        assert_eq!(ticks, (0..17).collect::<Vec<u64>>(), "every tick answered");
    }

    #[test]
    fn sensor_fault_window_blanks_its_frames_and_is_reported() {
        let cfg = crate::sensor_faults::tests::t1_with_blank_window(0.8, 0.8);
        let (bus, mut clock, mut gt, frames, events) = ports();
        let mut node = node(&bus, &cfg);
        let mut lit = Vec::new();
        let mut texts = Vec::new();
        for k in 0..25u64 {
            let t = k * 100 * MS;
            gt.publish_with(t, t, |g| g.position_ned_m = [15.0, 0.0, 2.0])
                .unwrap();
            clock.run_tick(&mut node, t).unwrap();
            while let Some(f) = frames.receive().unwrap() {
                let f = f.payload();
                let bytes = (f.n_beams * f.n_bins) as usize;
                lit.push((f.header.stamp_ns, f.data[..bytes].iter().any(|&b| b > 0)));
                assert_eq!(f.pose_valid, 1, "the pose is kept");
            }
            while let Some(e) = events.take().unwrap() {
                assert_eq!(e.code, event_code::FAULT);
                assert_eq!(e.process, ProcessId::Sonar as u32);
                texts.push((e.header.stamp_ns, str_of(&e.text).to_string()));
            }
        }
        assert_eq!(
            lit,
            vec![
                (0, true),
                (800 * MS, false),
                (1600 * MS, true),
                (2400 * MS, true)
            ],
            "only the 0.8 s ping is in [0.8, 1.6)"
        );
        assert_eq!(
            texts,
            vec![
                (800 * MS, "fault: blank frames 0.8 s + 0.8 s".to_string()),
                (
                    1600 * MS,
                    "fault end: blank frames 0.8 s + 0.8 s".to_string()
                ),
            ]
        );
    }

    /// `scene.map_error_ned_m` moves the cage the simulator renders (the
    /// truth), not the map: a frame from a pose shifted with the cage is the
    /// frame of the exact map, to rounding.
    #[test]
    fn map_error_moves_the_rendered_cage() {
        let exact = Config::for_scenario("T1", &[]).unwrap();
        let err = [1.0, -0.5];
        let moved =
            Config::for_scenario("T1", &["scene.map_error_ned_m=[1.0, -0.5]".into()]).unwrap();
        assert_eq!(moved.scene.cage_center_ned_m, exact.scene.cage_center_ned_m);
        let st = netinspect_world::Structure::from_config(&moved);
        assert_eq!(st.center, [31.0, -0.5]);
        let render = |cfg: &Config, p: [f64; 3]| {
            let mut sim = Simulator::new(cfg).unwrap();
            let mut f = SonarFrame::new_boxed();
            let pose = SonarPose {
                position_ned_m: p,
                yaw_rad: 0.0,
            };
            sim.render(&pose, 1, 0, &mut f).unwrap();
            f
        };
        let p = [20.0, 0.0, 2.0];
        let a = render(&exact, p);
        let b = render(&moved, [p[0] + err[0], p[1] + err[1], p[2]]);
        let c = render(&moved, p);
        let n = (a.n_beams * a.n_bins) as usize;
        let mad = |x: &SonarFrame, y: &SonarFrame| {
            x.data[..n]
                .iter()
                .zip(&y.data[..n])
                .map(|(u, v)| (i32::from(*u) - i32::from(*v)).abs() as f64)
                .sum::<f64>()
                / n as f64
        };
        assert!(mad(&a, &b) < 0.05, "shifted with the cage: {}", mad(&a, &b));
        assert!(mad(&a, &c) > 1.0, "not shifted: {}", mad(&a, &c));
    }
}
