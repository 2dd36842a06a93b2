//! The run clock's units and modes, shared by every side of the barrier:
//! `CLOCK_MONOTONIC`, seconds to nanoseconds, the time [`Mode`] and one
//! [`Activation`] of a loop.

/// `CLOCK_MONOTONIC` in nanoseconds.
pub fn mono_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC is always
    // available on Linux, so the call cannot fail.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

/// Seconds to nanoseconds, rounded (config periods to clock units):
/// [`shared_types::time::s_to_ns`] under its short name.
pub use shared_types::time::s_to_ns as ns;

/// Time mode of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Simulated time, advanced by plant after every participant answered.
    Lockstep,
    /// Wall clock.
    Realtime,
}

/// One activation of a periodic process.
#[derive(Debug, Clone, Copy)]
pub struct Activation {
    /// Run-clock time of this activation, ns.
    pub now_ns: u64,
    /// Tick number (lockstep) or activation count (realtime).
    pub seq: u64,
    /// Lateness of the activation against its schedule (wall clock), ns.
    pub lateness_ns: u64,
    /// The mission is ending: finish and exit.
    pub stop: bool,
}
