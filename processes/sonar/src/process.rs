//! The `sonar` process: the simulated FLS producer. At every ping instant it
//! renders the scene from the ground-truth pose of that instant directly into
//! a loaned shared-memory `SonarFrame` and publishes it (zero-copy).
//!
//! With `sonar.producer = "replay:FILE"` it publishes the frames of a
//! recording instead (see [`crate::replay`]); nothing else in the stack
//! changes.

use crate::{Simulator, SonarError, SonarPose};
use netinspect_config::Config;
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::clock::ns;
use netinspect_runtime::clock::Driver;
use netinspect_runtime::monitor::LoopMonitor;
use netinspect_runtime::ports::{Latest, Pub, Sub};
use netinspect_runtime::{Mode, RunContext, RuntimeError};
use shared_types::*;
use std::time::Duration;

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
}

/// Runs the sonar process until the mission ends or a signal arrives.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), SonarProcessError> {
    let ctx = RunContext::new(&args.run, "sonar", args.mode)?.with_faults(&cfg.faults);
    let lockstep = args.mode == Mode::Lockstep;
    let period_ns = ns(cfg.time.sonar_period_s);
    let mut gt = Latest::new_plant_state(Sub::<GroundTruth>::open(&ctx, topic::GROUND_TRUTH)?);
    let mut frames = Pub::<SonarFrame>::open(&ctx, topic::SONAR_FRAME, ProcessId::Sonar)?;
    let mut ev_pub = Pub::<MissionEvent>::open(&ctx, topic::EVENTS, ProcessId::Sonar)?;
    let mut monitor = LoopMonitor::new(
        &ctx,
        ProcessId::Sonar,
        "sonar",
        period_ns,
        ns(cfg.time.sonar_period_s * cfg.monitor.deadline_fraction),
        ns(cfg.monitor.health_period_s),
    )?;
    let mut sim = Simulator::new(&cfg.scene, &cfg.sonar)?;
    let mut replay = match crate::replay::replay_path(&cfg.sonar.producer) {
        Some(p) => {
            let r = crate::replay::Replay::open(p)?;
            tracing::info!("sonar: replaying the frames of {}", p.display());
            Some(r)
        }
        None => None,
    };
    let mut driver = if lockstep {
        Driver::lockstep(
            &ctx,
            ProcessId::Sonar,
            Duration::from_secs_f64(cfg.supervision.tick_timeout_s),
        )?
    } else {
        Driver::realtime(cfg.time.sonar_period_s, 0)
    };
    driver.ready()?;
    let mut ping_seq = 0u64;
    let mut last_error: Option<String> = None;
    loop {
        let act = match driver.wait_next() {
            Ok(a) => a,
            Err(RuntimeError::Shutdown) => break,
            Err(e) => return Err(e.into()),
        };
        if act.stop {
            driver.done()?;
            break;
        }
        let now = act.now_ns;
        gt.update(now, lockstep)?;
        let due = !lockstep || now.is_multiple_of(period_ns);
        if !due {
            driver.done()?;
            continue;
        }
        monitor.begin(&act, !lockstep)?;
        if let Some(r) = replay.as_mut() {
            if let Some(rec) = r.due(now)? {
                let stamp = rec.header.stamp_ns;
                frames.publish_frame_in_place(stamp, now, |f| {
                    // One copy from the decoded recording into shared memory.
                    // SAFETY: both point to valid, aligned, non-overlapping
                    // SonarFrames (one on the heap, one loaned).
                    unsafe { core::ptr::copy_nonoverlapping(&*rec as *const SonarFrame, f, 1) };
                    Ok::<(), SonarError>(())
                })??;
                if r.finished() {
                    tracing::info!("sonar: replay finished after {} frames", r.published());
                }
            }
        } else if let Some(g) = gt.get().copied() {
            let pose = SonarPose {
                position_ned_m: g.position_ned_m,
                yaw_rad: g.roll_pitch_yaw_rad[2],
            };
            let seed = cfg.mission.seed;
            let seq = ping_seq;
            let r = frames.publish_frame_in_place(now, now, |f| {
                sim.render(&pose, seed, seq, f).map(|_| ())
            })?;
            match r {
                Ok(_) => {
                    ping_seq += 1;
                    last_error = None;
                }
                Err(e) => {
                    // A pose the simulator cannot render (above the surface,
                    // inside the cage): no frame, reported once per episode.
                    let text = format!("sonar: no frame: {e}");
                    if last_error.as_deref() != Some(text.as_str()) {
                        tracing::warn!("{text}");
                        ev_pub.publish_with(now, now, |x| {
                            x.code = event_code::FAILSAFE_ENTER;
                            x.process = ProcessId::Sonar as u32;
                            x.text = fixed_str(&text);
                        })?;
                        last_error = Some(text);
                    }
                }
            }
        }
        monitor.end(now)?;
        driver.done()?;
    }
    Ok(())
}
