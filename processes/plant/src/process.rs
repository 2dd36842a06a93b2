//! The `plant` process: owns the simulation clock. In lockstep it publishes
//! ground truth and navigation for instant t, then the tick of t, waits until
//! every participant answered, applies the force command control published at
//! t and integrates to the next barrier. In realtime it does the same on the
//! wall clock without waiting.

use crate::{NavDrift, Plant, PlantError};
use netinspect_config::{Config, SonarProducer};
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::clock::ns;
use netinspect_runtime::ports::{Latest, Pub, Sub};
use netinspect_runtime::{mono_ns, shutdown, LoopSpec, Mode, RunContext, RuntimeError};
use rand::SeedableRng;
use shared_types::time::ns_to_s;
use shared_types::*;
use std::collections::BTreeSet;
use std::time::Duration;

/// Errors of the plant process.
#[derive(Debug, thiserror::Error)]
pub enum PlantProcessError {
    /// Runtime / IPC failure.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// Model failure.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// A lockstep participant did not answer.
    #[error("lockstep: {0}")]
    Barrier(String),
    /// Bad arguments.
    #[error("{0}")]
    Args(String),
}

struct Barrier {
    acks: Sub<TickAck>,
    events: Sub<MissionEvent>,
    expected: BTreeSet<u32>,
    /// Participants that announced themselves during the run (a restarted
    /// process): they join at the next tick.
    joining: BTreeSet<u32>,
    timeout: Duration,
}

impl Barrier {
    /// Waits for an answer to `seq` from every participant; returns whether
    /// any asked to stop.
    fn wait(&mut self, seq: u64) -> Result<bool, PlantProcessError> {
        let mut got = BTreeSet::new();
        let mut stop = false;
        let start = mono_ns();
        loop {
            while let Some(e) = self.events.take()? {
                if e.code == event_code::PARTICIPANT_LEFT && self.expected.remove(&e.process) {
                    tracing::warn!(
                        "plant: {} left the lockstep barrier",
                        ProcessId::from_u32(e.process)
                            .map(|p| p.name())
                            .unwrap_or("?")
                    );
                }
            }
            while let Some(a) = self.acks.take()? {
                if a.tick_seq == TICK_ACK_READY && !self.expected.contains(&a.process) {
                    // Not (or no longer) a participant: joins at the next tick.
                    self.joining.insert(a.process);
                } else if a.tick_seq == seq {
                    got.insert(a.process);
                    stop |= a.flags & ack_flags::STOP_REQUEST != 0;
                }
            }
            if self.expected.is_subset(&got) {
                return Ok(stop);
            }
            if shutdown::requested() {
                return Err(RuntimeError::Shutdown.into());
            }
            let waited = Duration::from_nanos(mono_ns() - start);
            if waited > self.timeout {
                let missing: Vec<&str> = self
                    .expected
                    .difference(&got)
                    .filter_map(|p| ProcessId::from_u32(*p).map(|p| p.name()))
                    .collect();
                let what = if seq == TICK_ACK_READY {
                    "start".to_string()
                } else {
                    format!("tick {seq}")
                };
                return Err(PlantProcessError::Barrier(format!(
                    "{} did not answer {what} within {:.1} s",
                    missing.join(", "),
                    waited.as_secs_f64()
                )));
            }
            self.acks.wait(Duration::from_millis(100))?;
        }
    }
}

/// Runs the plant process until the mission ends or a signal arrives.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), PlantProcessError> {
    let ctx = RunContext::new(&args.run, "plant", args.mode)?.with_faults(&cfg.faults);
    let lockstep = args.mode == Mode::Lockstep;
    let mut tick_pub = Pub::<Tick>::open(&ctx, topic::TICK, ProcessId::Plant)?;
    let mut gt_pub = Pub::<GroundTruth>::open(&ctx, topic::GROUND_TRUTH, ProcessId::Plant)?;
    let mut nav_pub = Pub::<NavState>::open(&ctx, topic::NAV_STATE, ProcessId::Plant)?;
    let mut ev_pub = Pub::<MissionEvent>::open(&ctx, topic::EVENTS, ProcessId::Plant)?;
    let mut force = Latest::new_plant_state(Sub::<ForceCommand>::open(&ctx, topic::FORCE_COMMAND)?);
    let mut expected = BTreeSet::new();
    for p in &args.participants {
        let id = ProcessId::from_name(p)
            .ok_or_else(|| PlantProcessError::Args(format!("unknown participant `{p}`")))?;
        expected.insert(id as u32);
    }
    let mut barrier = Barrier {
        acks: Sub::<TickAck>::open(&ctx, topic::TICK_ACK)?,
        events: Sub::<MissionEvent>::open(&ctx, topic::EVENTS)?,
        expected,
        joining: BTreeSet::new(),
        timeout: Duration::from_secs_f64(cfg.supervision.tick_timeout_s),
    };
    let t = &cfg.time;
    let barrier_ns = ns(t.control_period_s);
    let mut monitor =
        LoopSpec::periodic(ProcessId::Plant, t.control_period_s, cfg).monitor(&ctx)?;
    let mut plant = Plant::new(&cfg.vehicle, &cfg.thrusters, &cfg.environment)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.mission.seed ^ 0x6e61_7673_7461_7465);
    let mut drift = NavDrift::new(&cfg.nav, cfg.mission.seed);
    let substeps = ((t.control_period_s / t.plant_step_s).round() as u64).max(1);
    let dt = t.control_period_s / substeps as f64;
    let nav_every = ns(t.nav_period_s).max(1);
    let max_ns = if cfg.mission.endless {
        u64::MAX
    } else {
        ns(cfg.mission.max_duration_s)
    };
    let force_timeout_ns = ns(cfg.thrusters.command_timeout_s);

    if lockstep {
        match barrier.wait(TICK_ACK_READY) {
            Err(PlantProcessError::Runtime(RuntimeError::Shutdown)) => return Ok(()),
            other => {
                other?;
            }
        }
    }
    tracing::info!(
        "plant: {} mode, {substeps} RK4 steps of {:.4} s per {:.3} s barrier, participants {:?}",
        if lockstep { "lockstep" } else { "realtime" },
        dt,
        t.control_period_s,
        args.participants
    );
    let origin = mono_ns();
    // Run clock: simulated time in lockstep; CLOCK_MONOTONIC in realtime
    // (the same timeline in every process).
    let base = if lockstep { 0 } else { origin };
    let mut now = 0u64;
    let mut seq = 0u64;
    let mut stop_requested = false;
    let mut last_rejected = 0u32;
    // `--sonar external` in lockstep: while no outside producer takes part in
    // the barrier, simulated time runs no faster than the wall clock, so a
    // producer started by hand finds the stack holding, not finished; once it
    // joins, the run is full speed and deterministic again.
    let pace_external = lockstep && cfg.sonar.producer == SonarProducer::External;
    let mut pace_anchor: Option<(u64, u64)> = None;
    loop {
        if shutdown::requested() {
            break;
        }
        if pace_external && !barrier.expected.contains(&(ProcessId::Sonar as u32)) {
            let (wall0, sim0) = *pace_anchor.get_or_insert((mono_ns(), now));
            let target = wall0 + (now - sim0);
            while mono_ns() < target && !shutdown::requested() {
                std::thread::sleep(Duration::from_nanos(
                    target.saturating_sub(mono_ns()).min(20_000_000),
                ));
            }
        } else {
            pace_anchor = None;
        }
        // A participant that announced itself (a restarted process, an
        // external producer) is waited for from the next tick on.
        for p in std::mem::take(&mut barrier.joining) {
            tracing::info!(
                "plant: {} joins the lockstep barrier",
                ProcessId::from_u32(p).map(|p| p.name()).unwrap_or("?")
            );
            barrier.expected.insert(p);
        }
        let act_start = mono_ns();
        gt_pub.publish(plant.ground_truth(), base + now, base + now)?;
        if now.is_multiple_of(nav_every) {
            let mut nav = plant.nav_state(&cfg.nav, &mut rng);
            // Drift (off by default: no draw, NavState untouched).
            drift.apply(&mut nav);
            nav_pub.publish(nav, base + now, base + now)?;
            drift.advance(t.nav_period_s);
        }
        let stop = stop_requested || now >= max_ns;
        let flags = if stop { tick_flags::STOP } else { 0 }
            | if lockstep { 0 } else { tick_flags::REALTIME };
        let mask = barrier
            .expected
            .iter()
            .filter(|p| **p < 32)
            .fold(0u32, |m, p| m | (1 << p));
        tick_pub.publish_with(base + now, base + now, |k| {
            k.tick_seq = seq;
            k.sim_time_ns = now;
            k.flags = flags;
            k.participants = mask;
        })?;
        let act = netinspect_runtime::clock::Activation {
            now_ns: now,
            seq,
            lateness_ns: if lockstep {
                0
            } else {
                act_start.saturating_sub(origin + now)
            },
            stop,
        };
        if lockstep {
            match barrier.wait(seq) {
                Ok(s) => stop_requested |= s,
                Err(PlantProcessError::Runtime(RuntimeError::Shutdown)) => break,
                Err(e) => return Err(e),
            }
        }
        // Plant's own work (command, integration) is what its deadline
        // bounds; waiting for the barrier is not.
        monitor.begin(&act, !lockstep)?;
        if stop {
            monitor.end(now)?;
            break;
        }
        force.update(base + now, lockstep)?;
        if let Some(f) = force.get() {
            let age = (base + now).saturating_sub(f.header.stamp_ns);
            // A missing controller must not leave the thrusters running on
            // its last command (as a thruster watchdog does on the vehicle).
            let tau = if age > force_timeout_ns {
                [0.0; 4]
            } else {
                [f.tau_surge_n, f.tau_sway_n, f.tau_heave_n, f.tau_yaw_nm]
            };
            if let Err(e) = plant.set_command(tau) {
                tracing::warn!("plant: force command rejected: {e}");
            }
        }
        if plant.rejected_commands() != last_rejected {
            last_rejected = plant.rejected_commands();
            ev_pub.publish_with(now, now, |e| {
                e.code = event_code::REJECTED_COMMAND;
                e.process = ProcessId::Plant as u32;
                e.value = f64::from(last_rejected);
                e.text = fixed_str("non-finite force command rejected; holding the last valid one");
            })?;
        }
        for k in 0..substeps {
            plant.step(dt)?;
            let t_sub = now + ns((k + 1) as f64 * dt);
            if k + 1 < substeps {
                gt_pub.publish(plant.ground_truth(), base + t_sub, base + t_sub)?;
            }
        }
        monitor.end(now)?;
        now += barrier_ns;
        seq += 1;
        if !lockstep {
            // Realtime: the next barrier instant on the wall clock.
            let due = origin + now;
            loop {
                let m = mono_ns();
                if m >= due || shutdown::requested() {
                    break;
                }
                std::thread::sleep(Duration::from_nanos((due - m).min(50_000_000)));
            }
        }
    }
    let s = monitor.stats();
    tracing::info!(
        "plant: done at {:.1} s simulated, {} barriers, exec p99 {:.3} ms",
        ns_to_s(now),
        seq,
        s.exec_p99_ns as f64 / 1e6
    );
    monitor.publish_health(now)?;
    Ok(())
}
