//! Per-run iceoryx2 setup: explicit configuration, per-run prefix, node
//! creation and cleanup of what dead nodes or crashed runs left behind.

use crate::error::{ipc_err, RuntimeError};
use crate::mem::MemBus;
use crate::time::Mode;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

/// Root directory of iceoryx2's files for every netinspect run. Short, since a
/// listener's unix socket path must fit in 108 bytes.
pub const IOX_ROOT: &str = "/tmp/netinspect/";

/// How a process's ports talk.
pub(crate) enum Transport {
    /// iceoryx2 shared memory: this process's node (created with the
    /// run's explicit configuration, [`iox_config`]).
    Shm(Node<ipc::Service>),
    /// The in-memory bus of a unit test.
    Mem(MemBus),
}

/// Everything a process needs to talk on one run's services.
pub struct RunContext {
    /// Run name (isolates concurrent runs and tests).
    pub run: String,
    /// Shared memory, or the in-memory bus of a test.
    transport: Transport,
    /// Lockstep or realtime.
    pub mode: Mode,
    /// OS pid, copied into every header.
    pub pid: u32,
    /// Topic faults this process's publishers inject (config `[faults]`).
    pub faults: TopicFaults,
}

/// Topic faults, by service topic, on the run clock (ns).
#[derive(Debug, Clone, Default)]
pub struct TopicFaults {
    /// (topic, start, end): messages published in [start, end) are dropped.
    pub drops: Vec<(String, u64, u64)>,
    /// (topic, at): the first message published at or after `at` is corrupted.
    pub corrupt: Vec<(String, u64)>,
}

impl TopicFaults {
    /// From config; realtime times count from `origin_mono_ns`.
    pub fn from_config(f: &netinspect_config::FaultsConfig, mode: Mode) -> Self {
        let origin = if mode == Mode::Realtime {
            f.origin_mono_ns
        } else {
            0
        };
        let service = |short: &str| {
            netinspect_config::FAULT_TOPICS
                .iter()
                .find(|(n, _)| *n == short)
                .map(|(_, t)| t.to_string())
        };
        let ns = |s: f64| origin + crate::time::ns(s);
        TopicFaults {
            drops: f
                .drop
                .iter()
                .filter_map(|d| {
                    service(&d.topic).map(|t| (t, ns(d.start_s), ns(d.start_s + d.duration_s)))
                })
                .collect(),
            corrupt: f
                .corrupt
                .iter()
                .filter_map(|c| service(&c.topic).map(|t| (t, ns(c.at_s))))
                .collect(),
        }
    }
}

/// Checks that a run name is usable in file and service names.
pub fn check_run_name(run: &str) -> Result<(), RuntimeError> {
    let ok = !run.is_empty()
        && run.len() <= 40
        && run
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(RuntimeError::BadRunName(run.to_string()))
    }
}

/// The shared-memory / file prefix of a run.
pub fn prefix_of(run: &str) -> String {
    format!("ni_{run}_")
}

/// The iceoryx2 configuration of a run: defaults, our root path, a per-run
/// prefix. Never read from the current directory.
pub fn iox_config(run: &str) -> Result<iceoryx2::config::Config, RuntimeError> {
    check_run_name(run)?;
    let mut cfg = iceoryx2::config::Config::default();
    let root = Path::new(IOX_ROOT.as_bytes()).map_err(ipc_err("root path"))?;
    cfg.global.set_root_path(&root);
    cfg.global.prefix = FileName::new(prefix_of(run).as_bytes()).map_err(ipc_err("prefix"))?;
    Ok(cfg)
}

impl RunContext {
    /// Creates this process's node on the run.
    pub fn new(run: &str, node_name: &str, mode: Mode) -> Result<RunContext, RuntimeError> {
        let iox = iox_config(run)?;
        let name = NodeName::new(node_name).map_err(ipc_err("node name"))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&iox)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(ipc_err(format!("create node {node_name}")))?;
        Ok(RunContext {
            run: run.to_string(),
            transport: Transport::Shm(node),
            mode,
            pid: std::process::id(),
            faults: TopicFaults::default(),
        })
    }

    /// A context on an in-memory bus (unit tests of a node's logic): the
    /// same ports, no shared memory.
    pub fn in_memory(bus: &MemBus, run: &str, mode: Mode) -> RunContext {
        RunContext {
            run: run.to_string(),
            transport: Transport::Mem(bus.clone()),
            mode,
            pid: std::process::id(),
            faults: TopicFaults::default(),
        }
    }

    pub(crate) fn transport(&self) -> &Transport {
        &self.transport
    }

    /// This process's iceoryx2 node (an error on the in-memory bus).
    pub fn shm_node(&self) -> Result<&Node<ipc::Service>, RuntimeError> {
        match &self.transport {
            Transport::Shm(node) => Ok(node),
            Transport::Mem(_) => Err(RuntimeError::Ipc {
                what: "node".into(),
                detail: "this context is on the in-memory bus".into(),
            }),
        }
    }

    /// True when the ports use shared memory.
    pub fn is_shared_memory(&self) -> bool {
        matches!(self.transport, Transport::Shm(_))
    }

    /// Sets the topic faults of this process's publishers from config.
    pub fn with_faults(mut self, f: &netinspect_config::FaultsConfig) -> Self {
        self.faults = TopicFaults::from_config(f, self.mode);
        self
    }

    /// Full service name of a topic: `netinspect/<run>/<topic>`.
    pub fn service_name(&self, topic: &str) -> String {
        service_name(&self.run, topic)
    }

    /// Removes the resources of dead nodes of this run (after a crash).
    pub fn cleanup_dead_nodes(&self) -> (u64, u64) {
        match &self.transport {
            Transport::Shm(node) => {
                let s = node.try_cleanup_dead_nodes();
                (s.cleanups, s.failed_cleanups)
            }
            Transport::Mem(_) => (0, 0),
        }
    }
}

/// `netinspect/<run>/<topic>`.
pub fn service_name(run: &str, topic: &str) -> String {
    format!("netinspect/{run}/{topic}")
}

/// What [`prepare_run`] found.
#[derive(Debug, Default, Clone, Copy)]
pub struct CleanupReport {
    /// Nodes of this run still alive.
    pub alive_nodes: usize,
    /// Of those, nodes of the stack itself (plant, sonar, detector,
    /// guidance, control, launcher); the others are observers.
    pub alive_stack_nodes: usize,
    /// Dead nodes whose resources were removed.
    pub dead_nodes_cleaned: usize,
    /// Leftover files removed from /dev/shm and the iceoryx2 root.
    pub files_removed: usize,
}

/// Counts live nodes of a run and removes the resources of dead ones.
pub fn scan_nodes(run: &str) -> Result<CleanupReport, RuntimeError> {
    let cfg = iox_config(run)?;
    let mut report = CleanupReport::default();
    Node::<ipc::Service>::list(&cfg, |state| {
        match state {
            NodeState::Alive(view) => {
                report.alive_nodes += 1;
                let is_stack = view
                    .details()
                    .as_ref()
                    .map(|d| {
                        let n = d.name().as_str();
                        [
                            "plant", "sonar", "detector", "guidance", "control", "launcher",
                        ]
                        .contains(&n)
                    })
                    .unwrap_or(true);
                if is_stack {
                    report.alive_stack_nodes += 1;
                }
            }
            NodeState::Dead(view) => {
                if view.try_remove_stale_resources().is_ok() {
                    report.dead_nodes_cleaned += 1;
                }
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(ipc_err("list nodes"))?;
    Ok(report)
}

/// Removes every file of a run from /dev/shm and the iceoryx2 root. Only call
/// when no node of the run is alive.
pub fn remove_run_files(run: &str) -> usize {
    let prefix = prefix_of(run);
    let mut removed = 0;
    for dir in [
        "/dev/shm",
        IOX_ROOT,
        &format!("{IOX_ROOT}services"),
        &format!("{IOX_ROOT}nodes"),
    ] {
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name();
            let Some(name) = name.to_str() else { continue };
            if name.starts_with(&prefix) {
                let p = e.path();
                let r = if p.is_dir() {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                };
                if r.is_ok() {
                    removed += 1;
                }
            }
        }
    }
    removed
}

/// When a participant or an observer leaves a run (its node dropped): if no
/// node of the run is alive any more, removes the run's files, so the last
/// one out leaves nothing in `/dev/shm` whoever it is (the launcher, or
/// `netinspect latency` still attached when the stack ended). Returns the
/// files removed.
pub fn leave_run(run: &str) -> usize {
    match scan_nodes(run) {
        Ok(r) if r.alive_nodes == 0 => remove_run_files(run),
        _ => 0,
    }
}

/// Before a run starts: cleans dead nodes, and when nothing of the run is
/// alive removes every leftover file, so a crashed previous run never blocks
/// this one.
pub fn prepare_run(run: &str) -> Result<CleanupReport, RuntimeError> {
    let mut report = scan_nodes(run)?;
    if report.alive_nodes == 0 {
        report.files_removed = remove_run_files(run);
    }
    Ok(report)
}

/// Lists the files of a run left in /dev/shm (for tests and diagnostics).
pub fn shm_files_of(run: &str) -> Vec<String> {
    let prefix = prefix_of(run);
    std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.flatten()
                .filter_map(|e| e.file_name().to_str().map(str::to_string))
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default()
}
