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

use crate::{prior_from_pose, DetectError, Detection, Detector};
use netinspect_config::Config;
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::clock::ns;
use netinspect_runtime::clock::{Activation, Driver};
use netinspect_runtime::monitor::LoopMonitor;
use netinspect_runtime::ports::{Pub, Sub};
use netinspect_runtime::{mono_ns, shutdown, Mode, RunContext, RuntimeError};
use shared_types::*;
use std::collections::VecDeque;
use std::time::Duration;

/// Errors of the detector process.
#[derive(Debug, thiserror::Error)]
pub enum DetectorProcessError {
    /// Runtime / IPC failure.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// Detector set-up failure.
    #[error(transparent)]
    Detect(#[from] DetectError),
}

/// Carries the detector's estimate from one ping to the next.
pub struct PriorTracker {
    cage_center_ned: [f64; 2],
    mount_body: [f64; 3],
    m_per_px: f64,
    /// Last valid centre in {U} (NED) as seen through the navigation solution.
    last_world: Option<[f64; 2]>,
}

impl PriorTracker {
    /// A tracker that starts from the known cage position.
    pub fn new(cfg: &Config) -> Self {
        Self {
            cage_center_ned: cfg.scene.cage_center_ned_m,
            mount_body: cfg.sonar.mount_position_body_m,
            m_per_px: cfg.sonar.range_max_m / CANVAS_HEIGHT_PX as f64,
            last_world: None,
        }
    }

    /// Vehicle x, y and yaw from a frame's sonar pose.
    fn vehicle_pose(&self, f: &SonarFrame) -> Option<([f64; 2], f64)> {
        if f.pose_valid != 1 || f.pose_ned.iter().any(|x| !x.is_finite()) {
            return None;
        }
        let yaw = f.pose_ned[5];
        let (s, c) = yaw.sin_cos();
        let [mx, my, _] = self.mount_body;
        Some((
            [
                f.pose_ned[0] - (c * mx - s * my),
                f.pose_ned[1] - (s * mx + c * my),
            ],
            yaw,
        ))
    }

    /// The prior (px) for this frame, or None to let the detector use its own.
    pub fn prior_px(&self, f: &SonarFrame) -> Option<[f64; 2]> {
        let (xy, yaw) = self.vehicle_pose(f)?;
        let target = self.last_world.unwrap_or(self.cage_center_ned);
        Some(prior_from_pose(
            target,
            xy,
            yaw,
            self.mount_body,
            self.m_per_px,
        ))
    }

    /// Remembers a valid estimate.
    pub fn update(&mut self, f: &SonarFrame, d: &Detection) {
        if !d.valid {
            return;
        }
        if let Some(([x, y], yaw)) = self.vehicle_pose(f) {
            let (s, c) = yaw.sin_cos();
            // {M} → {B} → {U}.
            let bx = d.center_m[0] + self.mount_body[0];
            let by = d.center_m[1] + self.mount_body[1];
            self.last_world = Some([x + c * bx - s * by, y + s * bx + c * by]);
        }
    }
}

struct Pending {
    due_ns: u64,
    msg: NetMeasurement,
}

/// Runs the detector process until the mission ends or a signal arrives.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), DetectorProcessError> {
    let ctx = RunContext::new(&args.run, "detector", args.mode)?.with_faults(&cfg.faults);
    let lockstep = args.mode == Mode::Lockstep;
    let frames = Sub::<SonarFrame>::open(&ctx, topic::SONAR_FRAME)?;
    let mut meas_pub =
        Pub::<NetMeasurement>::open(&ctx, topic::NET_MEASUREMENT, ProcessId::Detector)?;
    let sonar_period_ns = ns(cfg.time.sonar_period_s);
    let mut monitor = LoopMonitor::new(
        &ctx,
        ProcessId::Detector,
        "detector",
        sonar_period_ns,
        ns(cfg.time.detector_latency_s.max(cfg.time.control_period_s)),
        ns(cfg.monitor.health_period_s),
    )?;
    let mut det = Detector::new(&cfg.detector, &cfg.scene, cfg.sonar.range_max_m)?;
    let mut tracker = PriorTracker::new(cfg);
    let latency_ns = ns(cfg.time.detector_latency_s);
    let mut driver = if lockstep {
        Some(Driver::lockstep(
            &ctx,
            ProcessId::Detector,
            Duration::from_secs_f64(cfg.supervision.tick_timeout_s),
        )?)
    } else {
        None
    };
    if let Some(d) = driver.as_mut() {
        d.ready()?;
    }
    let waitset = iceoryx2::prelude::WaitSetBuilder::new()
        .signal_handling_mode(iceoryx2::prelude::SignalHandlingMode::Disabled)
        .create::<iceoryx2::prelude::ipc::Service>()
        .map_err(netinspect_runtime::ipc_err("waitset"))?;
    let _g_frames = waitset
        .attach_notification(frames.listener())
        .map_err(netinspect_runtime::ipc_err("attach frames"))?;
    let tick_listener = if lockstep {
        Some(netinspect_runtime::ports::listener(&ctx, topic::TICK)?)
    } else {
        None
    };
    let _g_ticks = match tick_listener.as_ref() {
        Some(l) => Some(
            waitset
                .attach_notification(l)
                .map_err(netinspect_runtime::ipc_err("attach ticks"))?,
        ),
        None => None,
    };
    let mut pending: VecDeque<Pending> = VecDeque::new();
    let tick_timeout = Duration::from_secs_f64(cfg.supervision.tick_timeout_s);
    let mut last_activity = mono_ns();
    let mut frames_seen = 0u64;
    let mut next_wait_note_ns = 2_000_000_000u64;

    // Processes every queued frame; returns how many.
    let mut process_frames = |pending: &mut VecDeque<Pending>,
                              monitor: &mut LoopMonitor,
                              meas_pub: &mut Pub<NetMeasurement>,
                              now_ns: u64|
     -> Result<usize, DetectorProcessError> {
        let mut n = 0;
        while let Some(sample) = frames.receive()? {
            let f = sample.payload();
            let t0 = mono_ns();
            let prior = tracker.prior_px(f);
            let d = det.process_frame(f, prior);
            tracker.update(f, &d);
            let mut m = NetMeasurement::default();
            d.write_to(&mut m);
            m.frame_seq = f.header.seq;
            m.ping_pose_valid = f.pose_valid;
            m.ping_pose = [f.pose_ned[0], f.pose_ned[1], f.pose_ned[2], f.pose_ned[5]];
            m.header.stamp_ns = f.header.stamp_ns;
            let exec = mono_ns() - t0;
            let act = Activation {
                now_ns,
                seq: f.header.seq,
                lateness_ns: 0,
                stop: false,
            };
            monitor.begin(&act, false)?;
            let _ = exec;
            if lockstep {
                pending.push_back(Pending {
                    due_ns: f.header.stamp_ns + latency_ns,
                    msg: m,
                });
            } else {
                let now = f.header.stamp_ns.max(now_ns);
                meas_pub.publish(m, m.header.stamp_ns, now)?;
            }
            monitor.end(now_ns)?;
            n += 1;
        }
        Ok(n)
    };

    'outer: loop {
        if shutdown::requested() {
            break;
        }
        let _ = waitset.wait_and_process_once_with_timeout(
            |_| iceoryx2::prelude::CallbackProgression::Continue,
            Duration::from_millis(100),
        );
        let _ = frames.clear_notifications();
        let now_rt = mono_ns();
        let now_run = if lockstep { 0 } else { now_rt };
        frames_seen += process_frames(&mut pending, &mut monitor, &mut meas_pub, now_run)? as u64;
        let Some(drv) = driver.as_mut() else {
            continue;
        };
        if let Some(l) = tick_listener.as_ref() {
            let _ = l.try_wait(|_| {});
        }
        let mut got_tick = false;
        while let Some(act) = drv.try_next()? {
            got_tick = true;
            // Frames due at this tick were published before plant sent it.
            frames_seen +=
                process_frames(&mut pending, &mut monitor, &mut meas_pub, act.now_ns)? as u64;
            while pending.front().is_some_and(|p| p.due_ns <= act.now_ns) {
                if let Some(p) = pending.pop_front() {
                    meas_pub.publish(p.msg, p.msg.header.stamp_ns, act.now_ns)?;
                }
            }
            // No producer yet (e.g. `--sonar external`): say so every 10 s.
            if frames_seen == 0 && act.now_ns >= next_wait_note_ns {
                tracing::info!(
                    "detector: waiting for SonarFrame on {} (no producer has published yet)",
                    ctx.service_name(topic::SONAR_FRAME)
                );
                next_wait_note_ns = act.now_ns + 10_000_000_000;
            }
            let stop = act.stop;
            drv.done()?;
            if stop {
                break 'outer;
            }
        }
        if got_tick {
            last_activity = now_rt;
        } else if now_rt.saturating_sub(last_activity) > tick_timeout.as_nanos() as u64 {
            return Err(RuntimeError::ClockTimeout(tick_timeout.as_secs_f64()).into());
        }
    }
    tracing::info!("detector: {frames_seen} frames processed");
    Ok(())
}
