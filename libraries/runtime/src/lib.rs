//! Runtime kit shared by every netinspect process.
//!
//! - [`run`]: per-run iceoryx2 configuration (explicit `Config`, per-run
//!   prefix), node creation, service names `netinspect/<run>/<topic>`, cleanup
//!   of resources left by dead nodes or crashed runs.
//! - [`ports`]: publishers and subscribers paired with an event service so
//!   consumers are woken, never busy-poll; deliberate sizing per topic.
//! - [`time`]: `CLOCK_MONOTONIC`, seconds to nanoseconds, the time mode and
//!   one activation of a loop.
//! - [`driver`]: a participant's side of the clock, the lockstep/realtime
//!   [`Driver`] that activates a process's periodic work.
//! - [`barrier`]: the clock owner's side (plant, or a vehicle bridge in its
//!   place): the [`ClockNode`] trait and its harness [`Clock`] (state, tick,
//!   wait for every answer, step; or the wall clock in realtime).
//! - [`error`]: the kit's error type, [`RuntimeError`] (its own module).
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
pub mod barrier;
pub mod driver;
pub mod error;
pub mod mem;
pub mod monitor;
pub mod node;
pub mod ports;
pub mod rt;
pub mod run;
pub mod shutdown;
pub mod testing;
pub mod time;

pub use barrier::{Clock, ClockNode, ClockSpec, RunInstant};
pub use driver::Driver;
pub use error::{ipc_err, RuntimeError};
pub use mem::MemBus;
pub use monitor::LoopMonitor;
pub use node::{
    process_main, run_clock, run_node, EventNode, Flow, Harness, LoopSpec, NodeError, Periodic,
    PeriodicNode, Reactive, Turn,
};
pub use ports::{Pub, Sub};
pub use run::RunContext;
pub use time::{mono_ns, ns, Activation, Mode};

/// Installs the tracing subscriber writing to stderr (stdout is kept for
/// `--json` output). `RUST_LOG` overrides the level. Zenoh's own log (the
/// tether, issue 34) is kept to warnings (at info it lists every address
/// and session it opens), but for the handshakes it refuses (a peer without
/// the credentials: `Invalid password`, `Expected extension`).
pub fn init_logging(process: &str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new("info,zenoh=warn,zenoh_transport=warn,zenoh_link_commons=warn,zenoh_link_tcp=warn,zenoh_link_tls=warn,zenoh_runtime=warn,zenoh_transport::unicast::establishment::accept=debug"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    tracing::debug!(process, "logging initialised");
}
