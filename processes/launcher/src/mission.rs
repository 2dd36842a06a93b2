//! The run loop: spawns the five process binaries as separate OS processes,
//! takes part in the lockstep barrier as the recorder, supervises the
//! children, stops everything cleanly on Ctrl-C and removes the run's shared
//! memory at the end.

use crate::faults::{add_topic_faults, inject_faults, Fault};
use crate::metrics::Metrics;
use crate::record::Recorder;
use crate::supervise::{
    await_rejoin, named_binary, process_binary, spawn, spawn_binary, supervise, terminate, Spawner,
    Supervised,
};
use anyhow::{anyhow, bail, Context, Result};
use netinspect_config::{Config, SonarProducer, VehicleKind};
use netinspect_runtime::ports::{Pub, Sub};
use netinspect_runtime::Driver;
use netinspect_runtime::{run, shutdown, Mode, RunContext, RuntimeError};
use shared_types::time::ns_to_s;
use shared_types::{
    event_code, fixed_str, topic, MissionEvent, OperatorCommand, ProcessId, TickAck,
};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A run whose files were all touched longer ago than this, and none of
/// whose nodes is alive, is a dead stack's: the next launcher removes it
/// (younger files may be a run still setting up its nodes).
const DEAD_RUN_GRACE: Duration = Duration::from_secs(5);

/// Writes the report of a finished run folder (`netinspect-tools`'
/// `report::write_report`); the launcher calls it after the recording is
/// complete, also when the mission failed. Its failure is logged, never the
/// mission's.
pub type ReportWriter = fn(&Path) -> Result<PathBuf>;

/// Options of one mission run.
#[derive(Debug, Clone)]
pub struct MissionOptions {
    /// Scenario name or file.
    pub scenario: String,
    /// Run name (service isolation); default `<scenario>-<pid>`.
    pub run: Option<String>,
    /// Output folder; default `runs/<run>`.
    pub out: Option<PathBuf>,
    /// Seed override.
    pub seed: Option<u64>,
    /// `key=value` overrides.
    pub set: Vec<String>,
    /// Wall-clock mode.
    pub realtime: bool,
    /// Progress output on stderr.
    pub progress: bool,
    /// Processes to start (default: all five).
    pub processes: Vec<ProcessId>,
    /// Faults to inject.
    pub faults: Vec<Fault>,
    /// Writes `report.md` and the plots into the run folder at the end.
    pub report: Option<ReportWriter>,
}

/// What a finished mission reports.
#[derive(Debug, Clone)]
pub struct MissionOutcome {
    /// Run name.
    pub run: String,
    /// Output folder.
    pub out: PathBuf,
    /// PIDs of the children, by process.
    pub pids: Vec<(ProcessId, u32)>,
    /// Simulated time reached, s.
    pub sim_time_s: f64,
    /// Wall time, s.
    pub wall_time_s: f64,
    /// True when the mission ended because of Ctrl-C.
    pub interrupted: bool,
    /// What the run measured (also written to metrics.json).
    pub metrics: Metrics,
}

/// Resolves the configuration of a mission (defaults + scenario + overrides).
pub fn resolve_config(opts: &MissionOptions) -> Result<Config> {
    let mut set = opts.set.clone();
    if let Some(seed) = opts.seed {
        set.push(format!("mission.seed={seed}"));
    }
    if opts.processes.len() < ProcessId::STACK.len() && !opts.processes.contains(&ProcessId::Sonar)
    {
        set.push(format!("sonar.producer=\"{}\"", SonarProducer::External));
    }
    Ok(Config::for_scenario(&opts.scenario, &set)?)
}

/// Runs a mission to its end. Config errors fail before any process starts.
pub fn run_mission(opts: &MissionOptions) -> Result<MissionOutcome> {
    let mut cfg = resolve_config(opts)?;
    add_topic_faults(&mut cfg, &opts.faults);
    // The faults from the command line obey the same ranges as the file's.
    netinspect_config::validate(&cfg)?;
    if opts.realtime {
        cfg.faults.origin_mono_ns = netinspect_runtime::mono_ns();
    }
    let run_name = opts
        .run
        .clone()
        .unwrap_or_else(|| format!("{}-{}", cfg.mission.name, std::process::id()));
    run::check_run_name(&run_name)?;
    let out = opts
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&run_name));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let cfg_path = out.join("config.resolved.toml");
    std::fs::write(&cfg_path, cfg.to_toml())
        .with_context(|| format!("writing {}", cfg_path.display()))?;
    let processes: Vec<ProcessId> = if opts.processes.is_empty() {
        ProcessId::STACK.to_vec()
    } else {
        opts.processes.clone()
    };
    for p in &processes {
        process_binary(*p)?;
    }
    let vehicle = cfg.autopilot.vehicle;
    if vehicle != VehicleKind::Plant {
        named_binary("bridge")?;
    }
    if vehicle == VehicleKind::Sitl {
        named_binary("sitl")?;
    }
    if vehicle == VehicleKind::Sitl && cfg.autopilot.sitl_endpoint == "auto" {
        // A free loopback port for the link: the simulator listens
        // (udpin, as a flight controller's endpoint), the bridge sends to it.
        let port = std::net::UdpSocket::bind("127.0.0.1:0")
            .and_then(|s| s.local_addr())
            .context("finding a free UDP port for the sitl link")?
            .port();
        cfg.autopilot.sitl_endpoint = format!("udpin:127.0.0.1:{port}");
        cfg.autopilot.endpoint = format!("udpout:127.0.0.1:{port}");
        std::fs::write(&cfg_path, cfg.to_toml())
            .with_context(|| format!("writing {}", cfg_path.display()))?;
    }
    if cfg.sonar.producer.oculus_target() == Some("emu") {
        // The device emulator on a free loopback port: it listens there
        // (the configured address), the sonar connects to it.
        named_binary("oculus-emu")?;
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|s| s.local_addr())
            .context("finding a free TCP port for the Oculus emulator")?
            .port();
        // The children's config names the port; the launcher's keeps
        // `emu` (it starts the emulator).
        let mut children_cfg = cfg.clone();
        children_cfg.sonar.producer =
            netinspect_config::SonarProducer::Oculus(format!("127.0.0.1:{port}"));
        std::fs::write(&cfg_path, children_cfg.to_toml())
            .with_context(|| format!("writing {}", cfg_path.display()))?;
    }
    if vehicle == VehicleKind::Mavlink && !opts.realtime {
        bail!("--vehicle mavlink:… flies a real vehicle: it needs --realtime");
    }

    let report = run::prepare_run(&run_name)?;
    if report.alive_stack_nodes > 0 {
        bail!(
            "run `{run_name}` is already active ({} live processes); choose another --run name",
            report.alive_stack_nodes
        );
    }
    if report.dead_nodes_cleaned + report.files_removed > 0 {
        tracing::info!(
            "cleaned {} dead nodes and {} stale files of a previous `{run_name}`",
            report.dead_nodes_cleaned,
            report.files_removed
        );
    }
    // Stacks killed outright under other run names (the default name is
    // the scenario and the launcher's pid) leave their files for good
    // unless someone removes them: every run none of whose nodes is alive.
    let dead_runs = run::cleanup_dead_runs(&run_name, DEAD_RUN_GRACE);
    for d in &dead_runs {
        tracing::info!(
            "removed dead run `{}`: {} dead nodes, {} files",
            d.run,
            d.dead_nodes_cleaned,
            d.files_removed
        );
    }
    shutdown::install();
    let mode = if opts.realtime {
        Mode::Realtime
    } else {
        Mode::Lockstep
    };
    // Observers find the stack in the registry (removed when this returns).
    let entry = crate::registry::RunEntry {
        run: run_name.clone(),
        launcher_pid: std::process::id(),
        started_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64()),
        mode: if opts.realtime {
            "realtime"
        } else {
            "lockstep"
        }
        .into(),
        scenario: cfg.mission.name.clone(),
        out: out.display().to_string(),
    };
    let registry_dir = crate::registry::dir();
    let _registration = match crate::registry::Registration::register(&registry_dir, &entry) {
        Ok(r) => Some(r),
        Err(e) => {
            tracing::warn!(
                "run `{run_name}` not registered in {}: {e} (`netinspect latency` needs --run)",
                registry_dir.display()
            );
            None
        }
    };
    let result = run_inner(
        opts, &cfg, &run_name, &out, &cfg_path, &processes, mode, &dead_runs,
    );
    // Whatever happened, leave no shared memory of this run behind (unless
    // an observer, e.g. `netinspect latency`, is still attached).
    run::leave_run(&run_name);
    result
}

#[allow(clippy::too_many_arguments)]
fn run_inner(
    opts: &MissionOptions,
    cfg: &Config,
    run_name: &str,
    out: &Path,
    cfg_path: &Path,
    processes: &[ProcessId],
    mode: Mode,
    dead_runs: &[run::DeadRun],
) -> Result<MissionOutcome> {
    let wall0 = Instant::now();
    let ctx = RunContext::new(run_name, "launcher", mode)?;
    let mut recorder = Recorder::open(&ctx, cfg, out)?;
    recorder.watch_faults(&opts.faults);
    let mut driver = if opts.realtime {
        // Realtime: the recorder drains at the control rate.
        Driver::realtime(cfg.time.control_period_s, 0)
    } else {
        Driver::lockstep(
            &ctx,
            ProcessId::Launcher,
            Duration::from_secs_f64(cfg.supervision.tick_timeout_s),
        )?
    };
    let mut participants: Vec<&str> = processes
        .iter()
        .filter(|p| **p != ProcessId::Plant)
        .map(|p| p.name())
        .collect();
    participants.push(ProcessId::Launcher.name());
    let participants = participants.join(",");

    // Our ports exist before any child starts, so nothing is missed.
    driver.ready()?;
    let mut children: Vec<Supervised> = Vec::new();
    // Starts a helper binary of the run by name (`clock`: it owns the run
    // clock and gets the participants).
    let start_binary = |name: &str, clock: bool| {
        let bin = named_binary(name)?;
        spawn_binary(
            &bin,
            clock,
            run_name,
            cfg_path,
            opts.realtime,
            &participants,
        )
    };
    // Plant first: its answer subscriber must exist before the participants
    // announce themselves (the ack service also keeps one sample of history).
    if processes.contains(&ProcessId::Plant) {
        let vehicle = cfg.autopilot.vehicle;
        if vehicle == VehicleKind::Sitl {
            // The simulated vehicle first: its endpoint listens before the
            // bridge connects. It stands in the plant's role (its exit ends
            // the mission).
            let child = start_binary("sitl", false)?;
            children.push(Supervised::new(ProcessId::Plant, child).labelled("sitl"));
        }
        let child = if vehicle == VehicleKind::Plant {
            spawn(
                ProcessId::Plant,
                run_name,
                cfg_path,
                opts.realtime,
                &participants,
            )?
        } else {
            start_binary("bridge", true)?
        };
        let label = if vehicle == VehicleKind::Plant {
            "plant"
        } else {
            "bridge"
        };
        children.push(Supervised::new(ProcessId::Plant, child).labelled(label));
    }
    if cfg.sonar.producer.oculus_target() == Some("emu") && processes.contains(&ProcessId::Sonar) {
        // The emulated device before the sonar that connects to it; like a
        // vehicle simulator, its exit ends the mission.
        let child = start_binary("oculus-emu", false)?;
        children.push(Supervised::new(ProcessId::Plant, child).labelled("oculus-emu"));
    }
    for p in processes.iter().filter(|p| **p != ProcessId::Plant) {
        let child = spawn(*p, run_name, cfg_path, opts.realtime, &participants)?;
        children.push(Supervised::new(*p, child));
    }
    let pids: Vec<(ProcessId, u32)> = children.iter().map(|c| (c.process, c.child.id())).collect();
    tracing::info!(
        "run `{run_name}`: {}",
        children
            .iter()
            .map(|c| format!("{}={}", c.label, c.child.id()))
            .collect::<Vec<_>>()
            .join(" ")
    );

    let mut interrupted = false;
    let mut failure: Option<anyhow::Error> = None;
    let mut sim_time_s = 0.0;
    let mut last_progress = Instant::now();
    let mut rt_origin: Option<u64> = None;
    let max_s = cfg.mission.max_duration_s;
    let mut events = Pub::<MissionEvent>::open(&ctx, topic::EVENTS, ProcessId::Launcher)?;
    // The operator's commands from the tether, to guidance (issue 34).
    let mut commands =
        Pub::<OperatorCommand>::open(&ctx, topic::OPERATOR_COMMAND, ProcessId::Launcher)?;
    for d in dead_runs {
        events.publish_with(0, 0, |e| {
            e.code = event_code::STALE_RUN_REMOVED;
            e.process = ProcessId::Launcher as u32;
            e.value = d.files_removed as f64;
            e.text = fixed_str(&format!("removed dead run {}", d.run));
        })?;
    }
    let spawner = Spawner {
        run_name,
        cfg_path,
        realtime: opts.realtime,
        participants: &participants,
        max_restarts: cfg.supervision.max_restarts,
        restart_delay_ns: netinspect_runtime::time::ns(cfg.supervision.restart_delay_s),
    };
    // READY answers of restarted processes (lockstep).
    let acks = Sub::<TickAck>::open_waitable(&ctx, topic::TICK_ACK)?;
    let mut faults = opts.faults.clone();
    let tick_timeout = Duration::from_secs_f64(cfg.supervision.tick_timeout_s);
    let mut now_ns = 0u64;
    // CPU and memory of every process, sampled once a second (wall).
    let mut footprint = crate::footprint::Footprint::new();
    let mut last_footprint = Instant::now();
    'mission: loop {
        // Wait for the next activation while supervising the children: a
        // crashed process is seen at once, reaped, taken out of the lockstep
        // barrier and restarted according to `supervision.max_restarts`.
        let wait_start = Instant::now();
        let act = loop {
            if let Err(e) = supervise(&mut children, &mut events, &ctx, now_ns, &spawner) {
                failure = Some(e);
                break 'mission;
            }
            if shutdown::requested() {
                interrupted = true;
                break 'mission;
            }
            if opts.realtime {
                match driver.wait_next() {
                    Ok(a) => break a,
                    Err(RuntimeError::Shutdown) => {
                        interrupted = true;
                        break 'mission;
                    }
                    Err(e) => {
                        failure = Some(e.into());
                        break 'mission;
                    }
                }
            }
            match driver.try_next() {
                Ok(Some(a)) => break a,
                Ok(None) => {}
                Err(e) => {
                    failure = Some(e.into());
                    break 'mission;
                }
            }
            if wait_start.elapsed() > tick_timeout {
                failure = Some(anyhow!(
                    "no tick from plant for {:.1} s",
                    wait_start.elapsed().as_secs_f64()
                ));
                break 'mission;
            }
            driver.wait_for_tick(Duration::from_millis(20))?;
        };
        now_ns = act.now_ns;
        // Realtime activations carry CLOCK_MONOTONIC; report time since start.
        // (from the same origin as the fault times of the config).
        let origin = *rt_origin.get_or_insert(if opts.realtime {
            cfg.faults.origin_mono_ns.min(act.now_ns)
        } else {
            0
        });
        sim_time_s = ns_to_s(act.now_ns.saturating_sub(origin));
        inject_faults(
            &mut faults,
            sim_time_s,
            &mut children,
            &mut events,
            &ctx,
            act.now_ns,
            &spawner,
            driver
                .is_lockstep()
                .then_some((&acks, act.seq, tick_timeout)),
        )?;
        // Restarts due at this instant, then (lockstep) hold this tick until
        // the restarted processes are back.
        if let Err(e) = supervise(&mut children, &mut events, &ctx, act.now_ns, &spawner) {
            failure = Some(e);
            break 'mission;
        }
        if driver.is_lockstep() {
            while acks.take()?.is_some() && !children.iter().any(|c| c.awaiting_ready) {}
            if let Err(e) = await_rejoin(&mut children, &acks, tick_timeout) {
                failure = Some(e);
                break 'mission;
            }
        }
        recorder.drain(act.now_ns, driver.is_lockstep())?;
        for c in recorder.take_commands() {
            commands.publish_with(act.now_ns, act.now_ns, |x| {
                *x = OperatorCommand {
                    header: x.header,
                    ..c
                }
            })?;
        }
        // Once a second, and at the end (the children still run): their
        // CPU times up to the last tick (`bench sim`'s CPU per ping).
        if act.stop || last_footprint.elapsed() >= Duration::from_secs(1) {
            last_footprint = Instant::now();
            let mut pids: Vec<(&str, u32)> = children
                .iter()
                .map(|c| (c.process.name(), c.child.id()))
                .collect();
            pids.push(("launcher", std::process::id()));
            footprint.sample(&pids);
        }
        let stop_wanted = recorder.mission_done() && !cfg.mission.endless;
        if stop_wanted {
            driver.done_requesting_stop()?;
        } else {
            driver.done()?;
        }
        if opts.progress && last_progress.elapsed() > Duration::from_millis(500) {
            last_progress = Instant::now();
            progress_line(sim_time_s, max_s, wall0.elapsed().as_secs_f64(), &recorder);
        }
        if act.stop {
            break;
        }
        if opts.realtime && ((sim_time_s >= max_s && !cfg.mission.endless) || stop_wanted) {
            break;
        }
    }
    if opts.progress {
        progress_line(sim_time_s, max_s, wall0.elapsed().as_secs_f64(), &recorder);
        eprintln!();
    }
    // Children finish on the STOP tick; give them a moment, then SIGTERM.
    let grace = if interrupted || failure.is_some() || opts.realtime {
        Duration::from_millis(0)
    } else {
        Duration::from_secs(5)
    };
    let start = Instant::now();
    // (The ArduSub-like simulator and the Oculus emulator are outside the
    // barrier: they get no STOP.)
    while start.elapsed() < grace
        && !children
            .iter_mut()
            .filter(|c| c.label != "sitl" && c.label != "oculus-emu")
            .all(|c| matches!(c.child.try_wait(), Ok(Some(_))))
    {
        std::thread::sleep(Duration::from_millis(10));
    }
    terminate(&mut children, Duration::from_secs(5));
    // Last messages published before the children exited.
    let _ = recorder.drain(u64::MAX, false);
    let mut bad_exits = Vec::new();
    for c in children.iter_mut() {
        if let Ok(Some(status)) = c.child.try_wait() {
            if !status.success() && !interrupted {
                bad_exits.push(format!("{} exited with {status}", c.process.name()));
            }
        }
    }
    let wall_time_s = wall0.elapsed().as_secs_f64();
    let metrics = recorder.finish(sim_time_s, wall_time_s, interrupted, footprint.summary())?;
    // The report is a convenience: never fail the mission because of it.
    if let Some(write_report) = opts.report {
        if let Err(e) = write_report(out) {
            tracing::warn!("writing the report of {} failed: {e:#}", out.display());
        }
    }
    drop(driver);
    drop(ctx);
    if let Some(f) = failure {
        return Err(f.context(format!(
            "mission `{}` failed; recording kept in {}",
            cfg.mission.name,
            out.display()
        )));
    }
    if !bad_exits.is_empty() {
        bail!("mission `{}`: {}", cfg.mission.name, bad_exits.join("; "));
    }
    Ok(MissionOutcome {
        run: run_name.to_string(),
        out: out.to_path_buf(),
        pids,
        sim_time_s,
        wall_time_s,
        interrupted,
        metrics,
    })
}

fn progress_line(sim_s: f64, max_s: f64, wall_s: f64, rec: &Recorder) {
    let frac = (sim_s / max_s).clamp(0.0, 1.0);
    let width = 30;
    let filled = (frac * width as f64) as usize;
    let bar: String = "#".repeat(filled) + &" ".repeat(width - filled);
    eprint!(
        "\r[{bar}] {sim_s:7.1}/{max_s:.0} s sim  {wall_s:6.1} s wall  {:5.1}x  {}",
        if wall_s > 0.0 { sim_s / wall_s } else { 0.0 },
        rec.status_line()
    );
}
