//! One shutdown mechanism for every process: `ctrlc` (with its `termination`
//! feature, so SIGINT and SIGTERM) sets a flag; iceoryx2's own signal handling
//! is disabled on every node and WaitSet (`SignalHandlingMode::Disabled`).
//! Every blocking wait in the runtime has a bounded timeout and checks the flag.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

static FLAG: OnceLock<&'static AtomicBool> = OnceLock::new();

fn flag() -> &'static AtomicBool {
    FLAG.get_or_init(|| Box::leak(Box::new(AtomicBool::new(false))))
}

/// Installs the SIGINT/SIGTERM handler once; later calls are no-ops.
pub fn install() {
    static ONCE: OnceLock<()> = OnceLock::new();
    ONCE.get_or_init(|| {
        let f = flag();
        if let Err(e) = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst)) {
            tracing::warn!("cannot install the signal handler: {e}");
        }
    });
}

/// True once SIGINT or SIGTERM arrived (or [`request`] was called).
pub fn requested() -> bool {
    flag().load(Ordering::SeqCst)
}

/// Requests shutdown from inside the process.
pub fn request() {
    flag().store(true, Ordering::SeqCst);
}
