//! Per-run iceoryx2 setup: explicit configuration, per-run prefix, node
//! creation and cleanup of what dead nodes or crashed runs left behind.

use crate::error::{ipc_err, RuntimeError};
use crate::mem::MemBus;
use crate::time::Mode;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

/// Root directory of iceoryx2's files for every netinspect run. Short, since a
/// listener's unix socket path must fit in 108 bytes.
pub const IOX_ROOT: &str = "/dev/shm/ni/";

// A listener's socket, `<root>ni_<run>_<u128 id>.event` with a run name of
// up to 40 characters, fits in `sun_path` (108 bytes with its NUL).
const _: () = assert!(IOX_ROOT.len() + "ni_".len() + 40 + 1 + 39 + ".event".len() < 108);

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

/// Topic and process faults, by service topic or process, on the run clock
/// (ns).
#[derive(Debug, Clone, Default)]
pub struct TopicFaults {
    /// (topic, start, end): messages published in [start, end) are dropped.
    pub drops: Vec<(String, u64, u64)>,
    /// (topic, at): the first message published at or after `at` is corrupted.
    pub corrupt: Vec<(String, u64)>,
    /// (process, start, end): the process's loop activations at run times
    /// in [start, end) work `slow_extra_ns` longer (its monitor spins).
    pub slow: Vec<(String, u64, u64)>,
    /// Extra execution time of a slow activation, ns.
    pub slow_extra_ns: u64,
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
            slow: f
                .slow
                .iter()
                .map(|w| {
                    (
                        w.process.clone(),
                        ns(w.start_s),
                        ns(w.start_s + w.duration_s),
                    )
                })
                .collect(),
            slow_extra_ns: crate::time::ns(f.slow_extra_exec_s),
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
    let mut removed = 0;
    for (dir, name) in run_entries(run) {
        let p = std::path::Path::new(&dir).join(name);
        let r = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        if r.is_ok() {
            removed += 1;
        }
    }
    removed
}

/// The entries of a run (named with its prefix) in the folders where a
/// run's files live: (the folder, the entry's name).
fn run_entries(run: &str) -> Vec<(String, String)> {
    let prefix = prefix_of(run);
    let mut out = Vec::new();
    for dir in run_file_dirs() {
        let Ok(rd) = std::fs::read_dir(&dir) else {
            continue;
        };
        for name in rd
            .flatten()
            .filter_map(|e| e.file_name().to_str().map(str::to_string))
        {
            if name.starts_with(&prefix) {
                out.push((dir.clone(), name));
            }
        }
    }
    out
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

/// The folders where a run's files live: `/dev/shm` and the iceoryx2 root.
fn run_file_dirs() -> [String; 4] {
    [
        "/dev/shm".to_string(),
        IOX_ROOT.to_string(),
        format!("{IOX_ROOT}services"),
        format!("{IOX_ROOT}nodes"),
    ]
}

/// The run a file of ours belongs to: `ni_<run>_<iceoryx2's part>`, where
/// iceoryx2's part begins with a 40-digit hex hash (services) or a decimal
/// id of at least 20 digits (nodes, ports). A run name may hold `_`, so the
/// run is the shortest valid name followed by such a part.
pub fn run_of_file(name: &str) -> Option<String> {
    let rest = name.strip_prefix("ni_")?;
    let iox_part = |tail: &str| {
        let hex = tail.bytes().take_while(u8::is_ascii_hexdigit).count();
        let dec = tail.bytes().take_while(u8::is_ascii_digit).count();
        let ends = |n: usize| matches!(tail.as_bytes().get(n), None | Some(b'_' | b'.'));
        (hex == 40 && ends(40)) || (dec >= 20 && ends(dec))
    };
    rest.match_indices('_').find_map(|(i, _)| {
        let run = &rest[..i];
        (check_run_name(run).is_ok() && iox_part(&rest[i + 1..])).then(|| run.to_string())
    })
}

/// A dead run whose resources [`cleanup_dead_runs`] removed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeadRun {
    /// The run's name.
    pub run: String,
    /// Dead nodes whose resources iceoryx2 removed.
    pub dead_nodes_cleaned: usize,
    /// Files removed from /dev/shm and the iceoryx2 root.
    pub files_removed: usize,
}

/// Removes what stacks killed outright (`kill -9`, a power cut of the
/// launcher) left behind: every run but `except` that has files in
/// `/dev/shm` or the iceoryx2 root, no live node (iceoryx2's dead-node
/// check: the node's owner lock is not held), and no file touched in the
/// last `grace` (a run being set up may have files before its nodes are
/// listed). Each such run's dead nodes are cleaned with iceoryx2's
/// `try_remove_stale_resources`, then its remaining files removed.
pub fn cleanup_dead_runs(except: &str, grace: std::time::Duration) -> Vec<DeadRun> {
    use std::collections::BTreeMap;
    let now = std::time::SystemTime::now();
    // Run → its newest file's age.
    let mut runs: BTreeMap<String, std::time::Duration> = BTreeMap::new();
    for dir in run_file_dirs() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let Some(run) = e.file_name().to_str().and_then(run_of_file) else {
                continue;
            };
            if run == except {
                continue;
            }
            let age = e
                .metadata()
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| now.duration_since(t).ok())
                .unwrap_or_default();
            runs.entry(run)
                .and_modify(|a| *a = (*a).min(age))
                .or_insert(age);
        }
    }
    let mut cleaned = Vec::new();
    for (run, age) in runs {
        if age < grace {
            continue;
        }
        // A run whose name is a prefix of another's sees that one's nodes
        // too (`ni_a_` matches `ni_a_b_`): then it is kept while either
        // lives, never removed while one of them is alive.
        let Ok(report) = scan_nodes(&run) else {
            continue;
        };
        if report.alive_nodes > 0 {
            continue;
        }
        let files_removed = remove_run_files(&run);
        if report.dead_nodes_cleaned + files_removed > 0 {
            cleaned.push(DeadRun {
                run,
                dead_nodes_cleaned: report.dead_nodes_cleaned,
                files_removed,
            });
        }
    }
    cleaned
}

/// Lists the files of a run left in /dev/shm and the iceoryx2 root (for
/// tests and diagnostics): the names in `/dev/shm`, the paths elsewhere.
pub fn shm_files_of(run: &str) -> Vec<String> {
    run_entries(run)
        .into_iter()
        .map(|(dir, name)| {
            if dir == "/dev/shm" {
                name
            } else {
                format!("{}/{name}", dir.trim_end_matches('/'))
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_run_of_a_file_is_read_from_its_name() {
        let h = "0354a209029e7d094a819e2d4030ea331e6caaf0";
        let id = "1029966255613425684015696840414";
        for run in ["T1-4242", "kx_a-b", "a_1", "it-kill9-77"] {
            for name in [
                format!("ni_{run}_{h}_{id}.data"),
                format!("ni_{run}_{h}.service"),
                format!("ni_{run}_{h}_node.0_10_0.global_mgmt"),
                format!("ni_{run}_{id}.node_monitor"),
                format!("ni_{run}_{id}.event"),
            ] {
                assert_eq!(run_of_file(&name).as_deref(), Some(run), "{name}");
            }
        }
        for other in [
            "nodes",
            "services",
            "ni_",
            "ni_x",
            "foo_T1_123.data",
            "ni__12.data",
        ] {
            assert_eq!(run_of_file(other), None, "{other}");
        }
    }
}
