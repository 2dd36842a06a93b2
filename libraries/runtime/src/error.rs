//! The runtime kit's error.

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
    /// A lockstep participant did not answer the clock in time (the clock
    /// owner's side of the barrier).
    #[error("lockstep: {0}")]
    Barrier(String),
    /// A shutdown was requested (SIGINT/SIGTERM).
    #[error("shutdown requested")]
    Shutdown,
}

/// `ipc_err` of `"{verb} {topic}"`, formatted only on an error: the hot
/// paths (every send, notify and receive) allocate nothing when they
/// succeed (issue 35).
pub fn ipc_err_on<'a, E: core::fmt::Debug>(
    verb: &'static str,
    topic: &'a str,
) -> impl FnOnce(E) -> RuntimeError + 'a {
    move |e| RuntimeError::Ipc {
        what: format!("{verb} {topic}"),
        detail: format!("{e:?}"),
    }
}

/// Formats an iceoryx2 error into [`RuntimeError::Ipc`].
pub fn ipc_err<E: core::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> RuntimeError {
    let what = what.into();
    move |e| RuntimeError::Ipc {
        what,
        detail: format!("{e:?}"),
    }
}
