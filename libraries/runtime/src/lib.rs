//! Runtime kit shared by every netinspect process.
//!
//! - [`run`]: per-run iceoryx2 configuration (explicit `Config`, per-run
//!   prefix), node creation, service names `netinspect/<run>/<topic>`, cleanup
//!   of resources left by dead nodes or crashed runs.
//! - [`ports`]: publishers and subscribers paired with an event service so
//!   consumers are woken, never busy-poll; deliberate sizing per topic.
//! - [`clock`]: `CLOCK_MONOTONIC`, and the lockstep/realtime [`clock::Driver`]
//!   that activates a process's periodic work.
//! - [`monitor`]: the deadline monitor carried by every periodic loop.
//! - [`node`]: the node harness every process runs in (periodic and
//!   event-driven nodes, lockstep and realtime), and `process_main`.
//! - [`mem`], [`testing`]: the in-memory transport and test clock that run a
//!   node's per-tick logic in a unit test without shared memory.
//! - [`shutdown`]: the one SIGINT/SIGTERM mechanism (ctrlc, iceoryx2's own
//!   handling disabled everywhere).
//! - [`rt`]: `SCHED_FIFO` priority, CPU affinity and memory locking from
//!   `NETINSPECT_*` environment variables, with a quiet fallback.

pub mod args;
pub mod clock;
pub mod mem;
pub mod monitor;
pub mod node;
pub mod ports;
pub mod rt;
pub mod run;
pub mod shutdown;
pub mod testing;

pub use clock::{mono_ns, Activation, Driver, Mode};
pub use mem::MemBus;
pub use monitor::LoopMonitor;
pub use node::{
    process_main, run_node, EventNode, Flow, Harness, LoopSpec, NodeError, Periodic, PeriodicNode,
    Reactive, Turn,
};
pub use ports::{Pub, Sub};
pub use run::RunContext;

/// Errors of the runtime kit.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// An iceoryx2 call failed.
    #[error("iceoryx2 {what}: {detail}")]
    Ipc {
        /// The operation.
        what: String,
        /// iceoryx2's error, formatted.
        detail: String,
    },
    /// A run name that cannot be used in file and service names.
    #[error("invalid run name `{0}`: use 1-40 characters of [A-Za-z0-9_-]")]
    BadRunName(String),
    /// The lockstep clock did not answer in time.
    #[error("no tick from plant for {0:.1} s")]
    ClockTimeout(f64),
    /// A shutdown was requested (SIGINT/SIGTERM).
    #[error("shutdown requested")]
    Shutdown,
}

/// Formats an iceoryx2 error into [`RuntimeError::Ipc`].
pub fn ipc_err<E: core::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> RuntimeError {
    let what = what.into();
    move |e| RuntimeError::Ipc {
        what,
        detail: format!("{e:?}"),
    }
}

/// Installs the tracing subscriber writing to stderr (stdout is kept for
/// `--json` output). `RUST_LOG` overrides the level.
pub fn init_logging(process: &str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    tracing::debug!(process, "logging initialised");
}
