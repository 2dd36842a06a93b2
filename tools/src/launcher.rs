//! The mission launcher: spawns the five process binaries as separate OS
//! processes, takes part in the lockstep barrier as the recorder, reaps the
//! children, supervises them, stops everything cleanly on Ctrl-C and removes
//! the run's shared memory at the end.

use crate::record::Recorder;
use anyhow::{anyhow, bail, Context, Result};
use netinspect_config::{Config, SonarProducer};
use netinspect_runtime::clock::Driver;
use netinspect_runtime::ports::{Pub, Sub};
use netinspect_runtime::{run, shutdown, Mode, RunContext, RuntimeError};
use shared_types::time::ns_to_s;
use shared_types::{event_code, fixed_str, topic, MissionEvent, ProcessId, TickAck};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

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
    /// Metrics object (also written to metrics.json).
    pub metrics: serde_json::Value,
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

/// Path of a process binary: next to the running `netinspect` executable.
pub fn process_binary(p: ProcessId) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the netinspect executable")?;
    let dir = exe
        .parent()
        .ok_or_else(|| anyhow!("executable {} has no parent folder", exe.display()))?;
    // `cargo test` runs from target/<profile>/deps; the binaries are one level up.
    let name = format!("netinspect-{}", p.name());
    for d in [dir.to_path_buf(), dir.join("..")] {
        let c = d.join(&name);
        if c.is_file() {
            return Ok(c);
        }
    }
    bail!(
        "process binary {name} not found next to {} (build with `cargo build --release`)",
        exe.display()
    )
}

struct Supervised {
    process: ProcessId,
    child: Child,
    restarts: u32,
    /// Crashed: restart at this run time (lockstep: simulated, after
    /// `supervision.restart_delay_s`).
    restart_at_ns: Option<u64>,
    /// Restarted: the barrier is held until it announces itself.
    awaiting_ready: bool,
}

impl Supervised {
    fn new(process: ProcessId, child: Child) -> Self {
        Self {
            process,
            child,
            restarts: 0,
            restart_at_ns: None,
            awaiting_ready: false,
        }
    }
}

fn spawn(
    p: ProcessId,
    run: &str,
    cfg_path: &Path,
    realtime: bool,
    participants: &str,
) -> Result<Child> {
    let bin = process_binary(p)?;
    let mut cmd = Command::new(&bin);
    cmd.arg("--run")
        .arg(run)
        .arg("--config")
        .arg(cfg_path)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit());
    if realtime {
        cmd.arg("--realtime");
    }
    if p == ProcessId::Plant {
        cmd.arg("--participants").arg(participants);
    }
    cmd.spawn()
        .with_context(|| format!("starting {}", bin.display()))
}

fn terminate(children: &mut [Supervised], grace: Duration) {
    for c in children.iter_mut() {
        if let Ok(None) = c.child.try_wait() {
            // SAFETY: kill(2) with a pid we spawned and have not reaped yet
            // (try_wait returned None), so the pid cannot have been reused.
            unsafe { libc::kill(c.child.id() as libc::pid_t, libc::SIGTERM) };
        }
    }
    let start = Instant::now();
    loop {
        let all_done = children
            .iter_mut()
            .all(|c| matches!(c.child.try_wait(), Ok(Some(_))));
        if all_done {
            return;
        }
        if start.elapsed() > grace {
            for c in children.iter_mut() {
                if let Ok(None) = c.child.try_wait() {
                    let _ = c.child.kill();
                    let _ = c.child.wait();
                }
            }
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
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
    shutdown::install();
    let mode = if opts.realtime {
        Mode::Realtime
    } else {
        Mode::Lockstep
    };
    let result = run_inner(opts, &cfg, &run_name, &out, &cfg_path, &processes, mode);
    // Whatever happened, leave no shared memory of this run behind (unless
    // an observer, e.g. `netinspect latency`, is still attached).
    if let Ok(r) = run::scan_nodes(&run_name) {
        if r.alive_nodes == 0 {
            run::remove_run_files(&run_name);
        }
    }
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
) -> Result<MissionOutcome> {
    let wall0 = Instant::now();
    let ctx = RunContext::new(run_name, "launcher", mode)?;
    let mut recorder = Recorder::open(&ctx, cfg, out)?;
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
    // Plant first: its answer subscriber must exist before the participants
    // announce themselves (the ack service also keeps one sample of history).
    if processes.contains(&ProcessId::Plant) {
        let child = spawn(
            ProcessId::Plant,
            run_name,
            cfg_path,
            opts.realtime,
            &participants,
        )?;
        children.push(Supervised::new(ProcessId::Plant, child));
    }
    for p in processes.iter().filter(|p| **p != ProcessId::Plant) {
        let child = spawn(*p, run_name, cfg_path, opts.realtime, &participants)?;
        children.push(Supervised::new(*p, child));
    }
    let pids: Vec<(ProcessId, u32)> = children.iter().map(|c| (c.process, c.child.id())).collect();
    tracing::info!(
        "run `{run_name}`: {}",
        pids.iter()
            .map(|(p, pid)| format!("{}={pid}", p.name()))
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
    let spawner = Spawner {
        run_name,
        cfg_path,
        realtime: opts.realtime,
        participants: &participants,
        max_restarts: cfg.supervision.max_restarts,
        restart_delay_ns: netinspect_runtime::clock::ns(cfg.supervision.restart_delay_s),
    };
    // READY answers of restarted processes (lockstep).
    let acks = Sub::<TickAck>::open(&ctx, topic::TICK_ACK)?;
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
        if last_footprint.elapsed() >= Duration::from_secs(1) {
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
    while start.elapsed() < grace
        && !children
            .iter_mut()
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
    let metrics = recorder.finish(
        sim_time_s,
        wall_time_s,
        interrupted,
        vec![("footprint", footprint.summary())],
    )?;
    // The report is a convenience: never fail the mission because of it.
    if let Err(e) = crate::report::write_report(out) {
        tracing::warn!("writing the report of {} failed: {e:#}", out.display());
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

/// What a fault does.
#[derive(Debug, Clone, PartialEq)]
pub enum FaultKind {
    /// `kill:PROCESS@T`: SIGKILL; supervision restarts it.
    Kill,
    /// `stall:PROCESS@T+D`: SIGSTOP for D seconds, then SIGCONT. In lockstep
    /// the stalled process leaves the barrier (the rest of the stack goes
    /// on without it) and rejoins when it resumes.
    Stall {
        /// Seconds stopped.
        duration_s: f64,
    },
    /// `drop:TOPIC@T+D`: the publisher of TOPIC sends nothing for D seconds.
    Drop {
        /// Short topic name.
        topic: String,
        /// Seconds.
        duration_s: f64,
    },
    /// `corrupt:frames@T`: the first frame at or after T is corrupted.
    Corrupt {
        /// Short topic name.
        topic: String,
    },
}

/// A fault to inject (`--fault KIND:TARGET@T[+D]`).
#[derive(Debug, Clone)]
pub struct Fault {
    /// What it does.
    pub kind: FaultKind,
    /// The process (kill, stall); None for topic faults.
    pub process: Option<ProcessId>,
    /// Run-clock time, s.
    pub at_s: f64,
    /// Already injected.
    pub done: bool,
    /// Its end (stall, drop) already handled.
    pub end_done: bool,
    /// The pid a stall stopped (its end continues only that process).
    pub stalled_pid: Option<u32>,
}

impl Fault {
    fn end_s(&self) -> Option<f64> {
        match &self.kind {
            FaultKind::Stall { duration_s } | FaultKind::Drop { duration_s, .. } => {
                Some(self.at_s + duration_s)
            }
            _ => None,
        }
    }

    fn describe(&self) -> String {
        let target = self
            .process
            .map(|p| p.name().to_string())
            .unwrap_or_default();
        match &self.kind {
            FaultKind::Kill => format!("fault: kill {target}"),
            FaultKind::Stall { duration_s } => format!("fault: stall {target} {duration_s} s"),
            FaultKind::Drop { topic, duration_s } => format!("fault: drop {topic} {duration_s} s"),
            FaultKind::Corrupt { topic } => format!("fault: corrupt {topic}"),
        }
    }
}

const FAULT_SYNTAX: &str = "kill:PROCESS@Ts, stall:PROCESS@Ts+Ds, drop:TOPIC@Ts+Ds or corrupt:frames@Ts \
(PROCESS: sonar, detector, guidance, control; TOPIC: frames, measurements, references, forces, nav)";

fn parse_seconds(s: &str, whole: &str) -> Result<f64> {
    let v: f64 = s
        .trim_end_matches('s')
        .parse()
        .map_err(|_| anyhow!("--fault `{whole}`: `{s}` is not a time in seconds"))?;
    if !(v.is_finite() && v >= 0.0) {
        bail!("--fault `{whole}`: time `{s}` must be >= 0");
    }
    Ok(v)
}

/// Parses `kill:detector@120s`, `stall:sonar@60s+5s`, `drop:frames@200s+10s`,
/// `corrupt:frames@300s`.
pub fn parse_fault(s: &str) -> Result<Fault> {
    let (kind, rest) = s
        .split_once(':')
        .ok_or_else(|| anyhow!("--fault `{s}`: expected {FAULT_SYNTAX}"))?;
    let (target, when) = rest
        .split_once('@')
        .ok_or_else(|| anyhow!("--fault `{s}`: missing @TIME; expected {FAULT_SYNTAX}"))?;
    let (at, dur) = match when.split_once('+') {
        Some((a, d)) => (a, Some(d)),
        None => (when, None),
    };
    let at_s = parse_seconds(at, s)?;
    let duration = |d: Option<&str>| -> Result<f64> {
        let d = d.ok_or_else(|| {
            anyhow!("--fault `{s}`: missing +DURATION, e.g. {kind}:{target}@{at}+5s")
        })?;
        let v = parse_seconds(d, s)?;
        if v <= 0.0 {
            bail!("--fault `{s}`: duration must be > 0");
        }
        Ok(v)
    };
    let process = || {
        ProcessId::from_name(target)
            .filter(|p| ProcessId::STACK.contains(p) && *p != ProcessId::Plant)
            .ok_or_else(|| {
                anyhow!(
                    "--fault `{s}`: `{target}` is not one of sonar, detector, guidance, control"
                )
            })
    };
    let topic = || {
        if netinspect_config::FAULT_TOPICS
            .iter()
            .any(|(n, _)| *n == target)
        {
            Ok(target.to_string())
        } else {
            Err(anyhow!(
                "--fault `{s}`: `{target}` is not one of frames, measurements, references, forces, nav"
            ))
        }
    };
    let (kind, process) = match kind {
        "kill" => {
            if dur.is_some() {
                bail!("--fault `{s}`: kill takes no duration");
            }
            (FaultKind::Kill, Some(process()?))
        }
        "stall" => (
            FaultKind::Stall {
                duration_s: duration(dur)?,
            },
            Some(process()?),
        ),
        "drop" => (
            FaultKind::Drop {
                topic: topic()?,
                duration_s: duration(dur)?,
            },
            None,
        ),
        "corrupt" => {
            if target != "frames" {
                bail!("--fault `{s}`: only frames have a corruption model (corrupt:frames@Ts)");
            }
            (FaultKind::Corrupt { topic: topic()? }, None)
        }
        _ => bail!("--fault `{s}`: unknown kind `{kind}`; expected {FAULT_SYNTAX}"),
    };
    Ok(Fault {
        kind,
        process,
        at_s,
        done: false,
        end_done: false,
        stalled_pid: None,
    })
}

/// Writes the topic faults into the run's config (the publishers inject
/// them; the resolved config reproduces the run).
pub fn add_topic_faults(cfg: &mut Config, faults: &[Fault]) {
    for f in faults {
        match &f.kind {
            FaultKind::Drop { topic, duration_s } => {
                cfg.faults.drop.push(netinspect_config::DropFault {
                    topic: topic.clone(),
                    start_s: f.at_s,
                    duration_s: *duration_s,
                })
            }
            FaultKind::Corrupt { topic } => {
                cfg.faults.corrupt.push(netinspect_config::CorruptFault {
                    topic: topic.clone(),
                    at_s: f.at_s,
                })
            }
            _ => {}
        }
    }
}

fn event(
    events: &mut Pub<MissionEvent>,
    now_ns: u64,
    code: u32,
    process: ProcessId,
    text: &str,
) -> Result<()> {
    events.publish_with(now_ns, now_ns, |e| {
        e.code = code;
        e.process = process as u32;
        e.text = fixed_str(text);
    })?;
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn inject_faults(
    faults: &mut [Fault],
    sim_s: f64,
    children: &mut [Supervised],
    events: &mut Pub<MissionEvent>,
    ctx: &RunContext,
    now_ns: u64,
    sp: &Spawner,
    tick: Option<(&Sub<TickAck>, u64, Duration)>,
) -> Result<()> {
    for f in faults.iter_mut() {
        let target = f.process.unwrap_or(ProcessId::Launcher);
        if !f.done && sim_s >= f.at_s {
            f.done = true;
            tracing::warn!("{} at {sim_s:.1} s", f.describe());
            event(events, now_ns, event_code::FAULT, target, &f.describe())?;
            let child = f
                .process
                .and_then(|p| children.iter_mut().find(|c| c.process == p));
            match (&f.kind, child) {
                (FaultKind::Kill, Some(c)) => {
                    let _ = c.child.kill();
                    // Reap it now, so the outage starts at this instant on any machine.
                    if let Ok(status) = c.child.wait() {
                        if c.restart_at_ns.is_none() {
                            on_exit(c, status, events, ctx, now_ns, sp)?;
                        }
                    }
                }
                (FaultKind::Stall { .. }, Some(c)) if c.restart_at_ns.is_none() => {
                    // Lockstep: let it finish this tick first, so what it
                    // published before the stall is the same on any machine.
                    if let Some((acks, seq, timeout)) = tick {
                        let start = Instant::now();
                        'ack: while start.elapsed() < timeout {
                            while let Some(a) = acks.take()? {
                                if a.tick_seq == seq && a.process == c.process as u32 {
                                    break 'ack;
                                }
                            }
                            acks.wait(Duration::from_millis(5))?;
                        }
                    }
                    // SAFETY: signalling a child we spawned and have not reaped.
                    unsafe { libc::kill(c.child.id() as libc::pid_t, libc::SIGSTOP) };
                    f.stalled_pid = Some(c.child.id());
                    if !sp.realtime {
                        // The rest of the stack goes on without it.
                        event(
                            events,
                            now_ns,
                            event_code::PARTICIPANT_LEFT,
                            c.process,
                            "participant left (stalled)",
                        )?;
                    }
                }
                _ => {}
            }
        }
        if f.done && !f.end_done && f.end_s().is_some_and(|e| sim_s >= e) {
            f.end_done = true;
            let text = format!("fault end: {}", f.describe().trim_start_matches("fault: "));
            tracing::warn!("{text} at {sim_s:.1} s");
            event(events, now_ns, event_code::FAULT, target, &text)?;
            if let (FaultKind::Stall { .. }, Some(p)) = (&f.kind, f.process) {
                // Only the process the stall stopped: one killed and restarted
                // meanwhile is already running (and back in the barrier).
                if let Some(c) = children.iter_mut().find(|c| {
                    c.process == p
                        && c.restart_at_ns.is_none()
                        && f.stalled_pid == Some(c.child.id())
                }) {
                    // SAFETY: as above.
                    unsafe { libc::kill(c.child.id() as libc::pid_t, libc::SIGCONT) };
                    // Lockstep: hold this tick until it has announced itself.
                    c.awaiting_ready = !sp.realtime;
                }
            }
        }
    }
    Ok(())
}

/// What a restart needs to start a process again.
struct Spawner<'a> {
    run_name: &'a str,
    cfg_path: &'a Path,
    realtime: bool,
    participants: &'a str,
    max_restarts: u32,
    restart_delay_ns: u64,
}

impl Spawner<'_> {
    fn spawn(&self, p: ProcessId) -> Result<Child> {
        spawn(
            p,
            self.run_name,
            self.cfg_path,
            self.realtime,
            self.participants,
        )
    }
}

/// A child has exited with `status` at run time `now_ns`: it leaves the
/// barrier and its restart is scheduled (or the mission fails).
fn on_exit(
    c: &mut Supervised,
    status: std::process::ExitStatus,
    events: &mut Pub<MissionEvent>,
    ctx: &RunContext,
    now_ns: u64,
    sp: &Spawner,
) -> Result<()> {
    let name = c.process.name();
    if c.process == ProcessId::Plant {
        bail!("process plant (pid {}) exited with {status}", c.child.id());
    }
    if c.restarts >= sp.max_restarts {
        bail!(
            "process {name} (pid {}) exited with {status}; {} restarts used (supervision.max_restarts)",
            c.child.id(),
            c.restarts
        );
    }
    tracing::warn!(
        "{name} (pid {}) exited with {status}; restarting",
        c.child.id()
    );
    event(
        events,
        now_ns,
        event_code::PARTICIPANT_LEFT,
        c.process,
        "participant left",
    )?;
    // The dead node's ports still hold service slots until cleaned.
    let _ = ctx.cleanup_dead_nodes();
    c.restart_at_ns = Some(if sp.realtime {
        now_ns
    } else {
        now_ns + sp.restart_delay_ns
    });
    Ok(())
}

/// Reaps crashed children and restarts those whose restart is due.
fn supervise(
    children: &mut [Supervised],
    events: &mut Pub<MissionEvent>,
    ctx: &RunContext,
    now_ns: u64,
    sp: &Spawner,
) -> Result<()> {
    for c in children.iter_mut() {
        if c.restart_at_ns.is_some() {
            continue;
        }
        let Ok(Some(status)) = c.child.try_wait() else {
            continue;
        };
        if status.success() {
            continue;
        }
        on_exit(c, status, events, ctx, now_ns, sp)?;
    }
    for c in children.iter_mut() {
        if c.restart_at_ns.is_some_and(|t| t <= now_ns) {
            c.restart_at_ns = None;
            c.child = sp.spawn(c.process)?;
            c.restarts += 1;
            c.awaiting_ready = !sp.realtime;
            event(
                events,
                now_ns,
                event_code::RESTART,
                c.process,
                &format!("restarted {}", c.process.name()),
            )?;
        }
    }
    Ok(())
}

/// Lockstep: holds the current tick (the launcher has not answered it yet)
/// until every restarted child has announced itself, so it rejoins the
/// barrier at the next tick whatever the machine's load.
fn await_rejoin(children: &mut [Supervised], acks: &Sub<TickAck>, timeout: Duration) -> Result<()> {
    let start = Instant::now();
    while children.iter().any(|c| c.awaiting_ready) {
        while let Some(a) = acks.take()? {
            if a.tick_seq != shared_types::TICK_ACK_READY {
                continue;
            }
            for c in children.iter_mut() {
                if c.awaiting_ready && a.process == c.process as u32 && a.header.pid == c.child.id()
                {
                    c.awaiting_ready = false;
                }
            }
        }
        for c in children.iter_mut().filter(|c| c.awaiting_ready) {
            // Died again while starting: the next supervise() handles it.
            if matches!(c.child.try_wait(), Ok(Some(_))) {
                c.awaiting_ready = false;
            }
        }
        if shutdown::requested() {
            return Err(RuntimeError::Shutdown.into());
        }
        if start.elapsed() > timeout {
            let names: Vec<&str> = children
                .iter()
                .filter(|c| c.awaiting_ready)
                .map(|c| c.process.name())
                .collect();
            bail!(
                "restarted {} did not announce itself within {:.1} s",
                names.join(", "),
                timeout.as_secs_f64()
            );
        }
        acks.wait(Duration::from_millis(20))?;
    }
    Ok(())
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
