//! Supervision of the children: spawning a process binary, reaping a crashed
//! one, taking it out of the lockstep barrier, restarting it after
//! `supervision.restart_delay_s` and holding the barrier until it has
//! announced itself again; terminating everything at the end.

use anyhow::{anyhow, bail, Context, Result};
use netinspect_runtime::ports::{Pub, Sub};
use netinspect_runtime::{shutdown, RunContext, RuntimeError};
use shared_types::{event_code, fixed_str, MissionEvent, ProcessId, TickAck};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Path of a process binary: next to the running `netinspect` executable.
pub fn process_binary(p: ProcessId) -> Result<PathBuf> {
    named_binary(p.name())
}

/// Path of the binary `netinspect-NAME` next to the running executable
/// (`bridge` and `sitl` stand in the plant's place with `--vehicle`).
pub fn named_binary(short: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the netinspect executable")?;
    let dir = exe
        .parent()
        .ok_or_else(|| anyhow!("executable {} has no parent folder", exe.display()))?;
    // `cargo test` runs from target/<profile>/deps; the binaries are one level up.
    let name = format!("netinspect-{short}");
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

/// One child process and its supervision state.
pub(crate) struct Supervised {
    pub(crate) process: ProcessId,
    /// Its name in logs (`bridge`, `sitl` in the plant's role).
    pub(crate) label: &'static str,
    pub(crate) child: Child,
    restarts: u32,
    /// Crashed: restart at this run time (lockstep: simulated, after
    /// `supervision.restart_delay_s`).
    pub(crate) restart_at_ns: Option<u64>,
    /// Restarted: the barrier is held until it announces itself.
    pub(crate) awaiting_ready: bool,
}

impl Supervised {
    /// Named `label` in logs.
    pub(crate) fn labelled(mut self, label: &'static str) -> Self {
        self.label = label;
        self
    }

    pub(crate) fn new(process: ProcessId, child: Child) -> Self {
        Self {
            process,
            label: process.name(),
            child,
            restarts: 0,
            restart_at_ns: None,
            awaiting_ready: false,
        }
    }
}

/// Starts one process binary of the run.
pub(crate) fn spawn(
    p: ProcessId,
    run: &str,
    cfg_path: &Path,
    realtime: bool,
    participants: &str,
) -> Result<Child> {
    spawn_binary(
        &process_binary(p)?,
        p == ProcessId::Plant,
        run,
        cfg_path,
        realtime,
        participants,
    )
}

/// Starts `bin` as a process of the run; `clock`: it owns the run clock
/// (plant, or the vehicle bridge in its place) and gets the participants.
pub(crate) fn spawn_binary(
    bin: &Path,
    clock: bool,
    run: &str,
    cfg_path: &Path,
    realtime: bool,
    participants: &str,
) -> Result<Child> {
    let mut cmd = Command::new(bin);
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
    if clock {
        cmd.arg("--participants").arg(participants);
    }
    cmd.spawn()
        .with_context(|| format!("starting {}", bin.display()))
}

/// SIGTERM to every child still running, SIGKILL after `grace`.
pub(crate) fn terminate(children: &mut [Supervised], grace: Duration) {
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

/// Publishes a launcher `MissionEvent` about `process`.
pub(crate) fn event(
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

/// What a restart needs to start a process again.
pub(crate) struct Spawner<'a> {
    pub(crate) run_name: &'a str,
    pub(crate) cfg_path: &'a Path,
    pub(crate) realtime: bool,
    pub(crate) participants: &'a str,
    pub(crate) max_restarts: u32,
    pub(crate) restart_delay_ns: u64,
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
pub(crate) fn on_exit(
    c: &mut Supervised,
    status: std::process::ExitStatus,
    events: &mut Pub<MissionEvent>,
    ctx: &RunContext,
    now_ns: u64,
    sp: &Spawner,
) -> Result<()> {
    let name = c.process.name();
    if c.process == ProcessId::Plant {
        bail!(
            "process {} (pid {}) exited with {status}",
            c.label,
            c.child.id()
        );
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

/// Whether a child of this process has exited and is not reaped yet
/// (`waitid(P_ALL, WEXITED | WNOHANG | WNOWAIT)`: nothing is reaped, so
/// `Child::try_wait` still sees its status). An error of the call counts
/// as "yes": the caller then asks every child, as before.
fn any_child_exited() -> bool {
    // SAFETY: waitid(2) with a zeroed siginfo_t it fills in; WNOWAIT leaves
    // the child waitable, so no pid is reaped behind `Child`'s back.
    unsafe {
        let mut info: libc::siginfo_t = std::mem::zeroed();
        let r = libc::waitid(
            libc::P_ALL,
            0,
            &mut info,
            libc::WEXITED | libc::WNOHANG | libc::WNOWAIT,
        );
        r != 0 || info.si_pid() != 0
    }
}

/// Reaps crashed children and restarts those whose restart is due.
pub(crate) fn supervise(
    children: &mut [Supervised],
    events: &mut Pub<MissionEvent>,
    ctx: &RunContext,
    now_ns: u64,
    sp: &Spawner,
) -> Result<()> {
    // One `waitid` that reaps nothing tells whether any child has exited;
    // only then is each one asked (issue 35: six `wait4` at every tick
    // were most of the launcher's system calls).
    let exited = any_child_exited();
    for c in children.iter_mut() {
        if c.restart_at_ns.is_some() || !exited {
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
pub(crate) fn await_rejoin(
    children: &mut [Supervised],
    acks: &Sub<TickAck>,
    timeout: Duration,
) -> Result<()> {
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
