//! Real-time scheduling, CPU affinity and memory locking for a deployed stack,
//! with a quiet fallback: nothing here ever fails the process.
//!
//! The settings come from environment variables, so a systemd unit (or the
//! launcher, whose children inherit its environment) can pass them without
//! config keys:
//!
//! | variable | value | effect |
//! |---|---|---|
//! | `NETINSPECT_RT_PRIORITY` | `1`..=`99` | `SCHED_FIFO` at that priority |
//! | `NETINSPECT_CPUS` | e.g. `2,3`, `2-3`, `0,2-3` | CPU affinity |
//! | `NETINSPECT_MLOCK` | `0` or `1` | `mlockall(MCL_CURRENT \| MCL_FUTURE)` |
//!
//! Each may be given per process with the process name appended in upper
//! case (`NETINSPECT_RT_PRIORITY_CONTROL=60`), which wins over the plain one
//! in [`RtPolicy::from_env_for`]. Unset or empty means "leave as is".
//!
//! [`apply_realtime`] tries each requested setting; a setting the OS refuses
//! (`EPERM` without `CAP_SYS_NICE` / `RLIMIT_RTPRIO`, `EINVAL` for CPUs that
//! are offline or outside the cgroup's cpuset) is reported in the
//! [`RtOutcome`], which the caller logs once ([`RtOutcome::log`]). [`setup`]
//! does the three steps for a process main.
//!
//! Linux applies the scheduling policy and the affinity to the calling thread
//! only; threads (and child processes) created afterwards inherit them. Call
//! this at the start of `main`, before the process spawns its worker threads.

use std::fmt;

/// Variable of the `SCHED_FIFO` priority.
pub const PRIORITY_VAR: &str = "NETINSPECT_RT_PRIORITY";
/// Variable of the CPU affinity list.
pub const CPUS_VAR: &str = "NETINSPECT_CPUS";
/// Variable of memory locking.
pub const MLOCK_VAR: &str = "NETINSPECT_MLOCK";

/// Lowest `SCHED_FIFO` priority accepted.
pub const MIN_PRIORITY: u8 = 1;
/// Highest `SCHED_FIFO` priority accepted (Linux's maximum).
pub const MAX_PRIORITY: u8 = 99;

/// Number of CPUs a `cpu_set_t` can name (CPU indices are below this).
fn cpu_setsize() -> usize {
    libc::CPU_SETSIZE as usize
}

/// What a process asks for. `Default` asks for nothing.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtPolicy {
    /// `SCHED_FIFO` priority, [`MIN_PRIORITY`]..=[`MAX_PRIORITY`].
    pub priority: Option<u8>,
    /// CPUs to run on (sorted, no duplicates, non-empty when `Some`).
    pub cpus: Option<Vec<usize>>,
    /// Lock current and future memory (no page faults in the loops).
    pub lock_memory: bool,
}

/// A bad value in one of the variables.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RtError {
    /// The value cannot be used; names the variable, the value and what is
    /// allowed.
    #[error("{var}={value:?}: {reason}; allowed: {allowed}")]
    BadValue {
        /// The environment variable.
        var: String,
        /// Its value.
        value: String,
        /// What is wrong.
        reason: String,
        /// What is allowed, in words.
        allowed: String,
    },
}

fn bad(var: &str, value: &str, reason: impl Into<String>, allowed: impl Into<String>) -> RtError {
    RtError::BadValue {
        var: var.to_string(),
        value: value.to_string(),
        reason: reason.into(),
        allowed: allowed.into(),
    }
}

/// Parses a `SCHED_FIFO` priority (`var` only names it in the error).
pub fn parse_priority(var: &str, value: &str) -> Result<u8, RtError> {
    let allowed = format!(
        "an integer {MIN_PRIORITY}..={MAX_PRIORITY} (SCHED_FIFO priority), or empty for none"
    );
    let n: i64 = value
        .trim()
        .parse()
        .map_err(|_| bad(var, value, "not an integer", allowed.clone()))?;
    if n < i64::from(MIN_PRIORITY) || n > i64::from(MAX_PRIORITY) {
        return Err(bad(var, value, "out of range", allowed));
    }
    u8::try_from(n).map_err(|_| bad(var, value, "out of range", allowed))
}

/// Parses a CPU list: comma-separated indices or inclusive ranges
/// (`2,3`, `2-3`, `0,2-3`). Sorted and deduplicated.
pub fn parse_cpus(var: &str, value: &str) -> Result<Vec<usize>, RtError> {
    let max = cpu_setsize() - 1;
    let allowed = format!(
        "a list of CPU indices 0..={max} or ranges, e.g. \"2,3\", \"2-3\" or \"0,2-3\", or empty for none"
    );
    let index = |s: &str| -> Result<usize, RtError> {
        let n: usize = s.trim().parse().map_err(|_| {
            bad(
                var,
                value,
                format!("`{}` is not a CPU index", s.trim()),
                allowed.clone(),
            )
        })?;
        if n > max {
            return Err(bad(
                var,
                value,
                format!("CPU {n} is out of range"),
                allowed.clone(),
            ));
        }
        Ok(n)
    };
    let mut cpus = Vec::new();
    for part in value.split(',') {
        if part.trim().is_empty() {
            return Err(bad(var, value, "empty list entry", allowed));
        }
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (index(a)?, index(b)?);
                if a > b {
                    return Err(bad(
                        var,
                        value,
                        format!("range {a}-{b} is reversed"),
                        allowed,
                    ));
                }
                cpus.extend(a..=b);
            }
            None => cpus.push(index(part)?),
        }
    }
    cpus.sort_unstable();
    cpus.dedup();
    Ok(cpus)
}

/// Parses a memory-locking switch: `0` or `1`.
pub fn parse_mlock(var: &str, value: &str) -> Result<bool, RtError> {
    match value.trim() {
        "0" => Ok(false),
        "1" => Ok(true),
        _ => Err(bad(
            var,
            value,
            "not 0 or 1",
            "0 (off) or 1 (mlockall), or empty for off",
        )),
    }
}

impl RtPolicy {
    /// True when nothing is asked for.
    pub fn is_empty(&self) -> bool {
        self.priority.is_none() && self.cpus.is_none() && !self.lock_memory
    }

    /// Reads `NETINSPECT_RT_PRIORITY`, `NETINSPECT_CPUS`, `NETINSPECT_MLOCK`.
    pub fn from_env() -> Result<RtPolicy, RtError> {
        Self::from_lookup(|k| std::env::var(k).ok(), None)
    }

    /// As [`RtPolicy::from_env`], with per-process variables
    /// (`NETINSPECT_RT_PRIORITY_CONTROL` for `control`) winning over the
    /// plain ones.
    pub fn from_env_for(process: &str) -> Result<RtPolicy, RtError> {
        Self::from_lookup(|k| std::env::var(k).ok(), Some(process))
    }

    /// Reads the variables through `lookup` (testable without touching the
    /// process environment). Unset or empty (after trimming) means none.
    pub fn from_lookup(
        lookup: impl Fn(&str) -> Option<String>,
        process: Option<&str>,
    ) -> Result<RtPolicy, RtError> {
        let suffix = process.map(|p| p.to_ascii_uppercase().replace('-', "_"));
        // The per-process variable if set, else the plain one: (name, value).
        let get = |base: &str| -> Option<(String, String)> {
            let specific = suffix.as_ref().map(|s| format!("{base}_{s}"));
            specific
                .and_then(|k| lookup(&k).map(|v| (k, v)))
                .or_else(|| lookup(base).map(|v| (base.to_string(), v)))
                .filter(|(_, v)| !v.trim().is_empty())
        };
        Ok(RtPolicy {
            priority: get(PRIORITY_VAR)
                .map(|(k, v)| parse_priority(&k, &v))
                .transpose()?,
            cpus: get(CPUS_VAR).map(|(k, v)| parse_cpus(&k, &v)).transpose()?,
            lock_memory: get(MLOCK_VAR)
                .map(|(k, v)| parse_mlock(&k, &v))
                .transpose()?
                .unwrap_or(false),
        })
    }
}

/// One setting of a policy.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RtStep {
    /// `SCHED_FIFO` at this priority.
    Priority(u8),
    /// Affinity to these CPUs (when applied: the affinity the OS reports
    /// afterwards, which is the requested set minus offline CPUs).
    Cpus(Vec<usize>),
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    LockMemory,
}

impl fmt::Display for RtStep {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RtStep::Priority(p) => write!(f, "SCHED_FIFO priority {p}"),
            RtStep::Cpus(c) => write!(f, "CPUs {}", format_cpus(c)),
            RtStep::LockMemory => write!(f, "memory locked"),
        }
    }
}

/// A setting the OS did not apply, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotApplied {
    /// What was asked.
    pub step: RtStep,
    /// `errno` of the refused call (`None` when it was not attempted).
    pub errno: Option<i32>,
    /// Why, in words, with the fix where there is one.
    pub reason: String,
}

/// What [`apply_realtime`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtOutcome {
    /// Settings in force.
    pub applied: Vec<RtStep>,
    /// Settings refused or skipped; the process runs on without them.
    pub not_applied: Vec<NotApplied>,
}

impl RtOutcome {
    /// True when nothing was asked for.
    pub fn is_noop(&self) -> bool {
        self.applied.is_empty() && self.not_applied.is_empty()
    }

    /// True when everything asked for is in force.
    pub fn fully_applied(&self) -> bool {
        self.not_applied.is_empty()
    }

    /// Logs the outcome once: at debug when nothing was asked, else at info
    /// (a refused setting is the expected fallback, not a warning).
    pub fn log(&self, process: &str) {
        if self.is_noop() {
            tracing::debug!("{process}: no real-time settings requested");
        } else {
            tracing::info!("{process}: {self}");
        }
    }
}

impl fmt::Display for RtOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_noop() {
            return write!(f, "no real-time settings requested");
        }
        let mut parts: Vec<String> = Vec::new();
        if !self.applied.is_empty() {
            let a: Vec<String> = self.applied.iter().map(ToString::to_string).collect();
            parts.push(a.join(", "));
        }
        for n in &self.not_applied {
            parts.push(format!("{} not applied: {}", n.step, n.reason));
        }
        write!(f, "real-time: {}", parts.join("; "))
    }
}

/// Formats a CPU list with ranges: `[0, 1, 2, 5]` → `0-2,5`.
pub fn format_cpus(cpus: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let start = cpus[i];
        let mut end = start;
        while i + 1 < cpus.len() && cpus[i + 1] == end + 1 {
            end += 1;
            i += 1;
        }
        out.push(if end == start {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    if out.is_empty() {
        "none".into()
    } else {
        out.join(",")
    }
}

fn errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

fn errno_name(e: i32) -> String {
    match e {
        libc::EPERM => "EPERM".into(),
        libc::EINVAL => "EINVAL".into(),
        libc::ESRCH => "ESRCH".into(),
        libc::ENOMEM => "ENOMEM".into(),
        libc::EAGAIN => "EAGAIN".into(),
        _ => format!("errno {e}"),
    }
}

/// A resource limit's soft value.
fn soft_limit(resource: ResourceKind) -> Limit {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    let which = match resource {
        ResourceKind::RtPrio => libc::RLIMIT_RTPRIO,
        ResourceKind::MemLock => libc::RLIMIT_MEMLOCK,
    };
    // SAFETY: `r` is a valid, writable rlimit; getrlimit only writes it.
    let rc = unsafe { libc::getrlimit(which, &mut r) };
    if rc != 0 {
        Limit::Unknown
    } else if r.rlim_cur == libc::RLIM_INFINITY {
        Limit::Unlimited
    } else {
        Limit::Finite(r.rlim_cur)
    }
}

#[derive(Clone, Copy)]
enum Limit {
    Unlimited,
    Finite(libc::rlim_t),
    Unknown,
}

impl fmt::Display for Limit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Limit::Unlimited => write!(f, "unlimited"),
            Limit::Finite(n) => write!(f, "{n}"),
            Limit::Unknown => write!(f, "unknown"),
        }
    }
}

#[derive(Clone, Copy)]
enum ResourceKind {
    RtPrio,
    MemLock,
}

/// Effective capability bit `bit` of this process, from /proc/self/status.
fn has_capability(bit: u32) -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("CapEff:"))
                .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
        })
        .is_some_and(|caps| caps & (1u64 << bit) != 0)
}

const CAP_IPC_LOCK: u32 = 14;

fn set_fifo(priority: u8) -> Result<(), NotApplied> {
    // SAFETY: an all-zero sched_param is valid (plain integers on every libc).
    let mut param: libc::sched_param = unsafe { std::mem::zeroed() };
    param.sched_priority = libc::c_int::from(priority);
    // SAFETY: pid 0 is the calling thread; `param` is a valid sched_param
    // that lives across the call, which only reads it.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        return Ok(());
    }
    let e = errno();
    let reason = match e {
        libc::EPERM => {
            let limit = soft_limit(ResourceKind::RtPrio);
            format!(
                "not permitted (EPERM; RLIMIT_RTPRIO is {limit}): needs CAP_SYS_NICE or LimitRTPRIO>={priority} \
                 (or, with CONFIG_RT_GROUP_SCHED, an RT budget for the cgroup); \
                 running with the default scheduler"
            )
        }
        libc::EINVAL => format!(
            "rejected (EINVAL): priority {priority} is not valid for SCHED_FIFO on this kernel; \
             running with the default scheduler"
        ),
        other => format!(
            "refused ({}); running with the default scheduler",
            errno_name(other)
        ),
    };
    Err(NotApplied {
        step: RtStep::Priority(priority),
        errno: Some(e),
        reason,
    })
}

fn get_affinity() -> Option<Vec<usize>> {
    // SAFETY: an all-zero cpu_set_t is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: pid 0 is the calling thread; `set` is a valid, writable
    // cpu_set_t of the size passed.
    let rc =
        unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if rc != 0 {
        return None;
    }
    Some(
        (0..cpu_setsize())
            // SAFETY: `c` < CPU_SETSIZE, inside the set's bit array.
            .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
            .collect(),
    )
}

fn set_affinity(cpus: &[usize]) -> Result<Vec<usize>, NotApplied> {
    // SAFETY: an all-zero cpu_set_t is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus.iter().filter(|&&c| c < cpu_setsize()) {
        // SAFETY: `c` < CPU_SETSIZE, inside the set's bit array.
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: pid 0 is the calling thread; `set` is a valid cpu_set_t of the
    // size passed, only read by the call.
    let rc = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
    if rc == 0 {
        return Ok(get_affinity().unwrap_or_else(|| cpus.to_vec()));
    }
    let e = errno();
    let reason = match e {
        libc::EINVAL => format!(
            "rejected (EINVAL): none of CPUs {} is online and allowed to this process \
             (cgroup cpuset, systemd CPUAffinity= or the parent's affinity: {}); \
             running on the inherited CPUs",
            format_cpus(cpus),
            get_affinity().map_or_else(|| "unknown".into(), |a| format_cpus(&a)),
        ),
        libc::EPERM => "not permitted (EPERM); running on the inherited CPUs".into(),
        other => format!(
            "refused ({}); running on the inherited CPUs",
            errno_name(other)
        ),
    };
    Err(NotApplied {
        step: RtStep::Cpus(cpus.to_vec()),
        errno: Some(e),
        reason,
    })
}

fn lock_memory() -> Result<(), NotApplied> {
    // With MCL_FUTURE and a finite RLIMIT_MEMLOCK, later allocations beyond
    // the limit would fail; only lock when the limit cannot be hit.
    let limit = soft_limit(ResourceKind::MemLock);
    if !matches!(limit, Limit::Unlimited) && !has_capability(CAP_IPC_LOCK) {
        let limit = match limit {
            Limit::Finite(n) => format!("{} KiB", n / 1024),
            other => other.to_string(),
        };
        return Err(NotApplied {
            step: RtStep::LockMemory,
            errno: None,
            reason: format!(
                "skipped: RLIMIT_MEMLOCK is {limit}, not unlimited, and no CAP_IPC_LOCK \
                 (set LimitMEMLOCK=infinity); memory stays pageable"
            ),
        });
    }
    // SAFETY: mlockall takes only flags and touches no memory of ours.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        return Ok(());
    }
    let e = errno();
    Err(NotApplied {
        step: RtStep::LockMemory,
        errno: Some(e),
        reason: format!("refused ({}); memory stays pageable", errno_name(e)),
    })
}

/// Applies what `policy` asks for to the calling thread (and, by
/// inheritance, to threads and children created afterwards). Never fails:
/// every refused setting is listed in the outcome.
pub fn apply_realtime(policy: &RtPolicy) -> RtOutcome {
    let mut out = RtOutcome::default();
    if let Some(cpus) = &policy.cpus {
        match set_affinity(cpus) {
            Ok(actual) => out.applied.push(RtStep::Cpus(actual)),
            Err(n) => out.not_applied.push(n),
        }
    }
    if policy.lock_memory {
        match lock_memory() {
            Ok(()) => out.applied.push(RtStep::LockMemory),
            Err(n) => out.not_applied.push(n),
        }
    }
    if let Some(p) = policy.priority {
        match set_fifo(p) {
            Ok(()) => out.applied.push(RtStep::Priority(p)),
            Err(n) => out.not_applied.push(n),
        }
    }
    out
}

/// Nice value of a background thread ([`background_thread`]).
pub const BACKGROUND_NICE: i32 = 10;

/// Makes the calling thread a background thread: `SCHED_OTHER` (a thread of
/// a `SCHED_FIFO` process inherits FIFO) at nice [`BACKGROUND_NICE`], so it
/// takes a core only where the loops leave it idle (the recorder's writer,
/// issue 35). Linux applies both to the thread alone. Refused settings are
/// returned, never fatal.
pub fn background_thread() -> Result<(), String> {
    // SAFETY: plain syscalls on the calling thread with valid arguments.
    unsafe {
        let param: libc::sched_param = std::mem::zeroed();
        if libc::sched_getscheduler(0) != libc::SCHED_OTHER
            && libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) != 0
        {
            return Err(format!("SCHED_OTHER refused ({})", errno_name(errno())));
        }
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        if libc::setpriority(libc::PRIO_PROCESS, tid, BACKGROUND_NICE) != 0 {
            return Err(format!(
                "nice {BACKGROUND_NICE} refused ({})",
                errno_name(errno())
            ));
        }
    }
    Ok(())
}

/// Largest allocation served from the heap rather than by its own `mmap`
/// ([`retain_freed_heap`]): glibc's upper bound for the threshold (32 MiB on
/// 64 bits, 512 KiB on 32).
pub const HEAP_MMAP_THRESHOLD_BYTES: i32 = if usize::BITS >= 64 {
    32 << 20
} else {
    512 << 10
};
/// Free memory at the top of a heap that is kept rather than given back to
/// the OS ([`retain_freed_heap`]).
pub const HEAP_TRIM_THRESHOLD_BYTES: i32 = 256 << 20;

/// Keeps freed memory in the process for the next allocation instead of
/// giving it back to the OS (glibc's `mallopt`: `M_MMAP_THRESHOLD`
/// [`HEAP_MMAP_THRESHOLD_BYTES`], `M_TRIM_THRESHOLD`
/// [`HEAP_TRIM_THRESHOLD_BYTES`]), as real-time Linux practice asks. Without
/// it a buffer of a few hundred KiB made and dropped each frame comes back
/// as fresh pages every time: a page fault and a zeroing per 4 KiB (issue
/// 35: 230 faults a frame in the detector, ≈ 12 % of its time). Only where
/// memory comes from is changed, never what is computed; a process's
/// resident memory stays at its peak. Returns false where the C library
/// refused either setting or is not glibc on Linux (the other still
/// applies; nothing else changes).
pub fn retain_freed_heap() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt takes two integers; called before the process
        // spawns threads, as its documentation prefers.
        let mmap = unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, HEAP_MMAP_THRESHOLD_BYTES) };
        // SAFETY: as above.
        let trim = unsafe { libc::mallopt(libc::M_TRIM_THRESHOLD, HEAP_TRIM_THRESHOLD_BYTES) };
        mmap == 1 && trim == 1
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

/// For a process main: keeps freed memory ([`retain_freed_heap`]), reads the
/// variables for `process`, applies them and logs the outcome once. A bad
/// value is an error (the unit is misconfigured); a refused setting is not.
pub fn setup(process: &str) -> Result<RtOutcome, RtError> {
    if !retain_freed_heap() {
        tracing::debug!("{process}: mallopt refused; freed memory goes back to the OS");
    }
    let policy = RtPolicy::from_env_for(process)?;
    let outcome = apply_realtime(&policy);
    outcome.log(process);
    Ok(outcome)
}

/// A Linux scheduling policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SchedPolicy {
    /// `SCHED_OTHER` (CFS/EEVDF, the default).
    Other,
    /// `SCHED_FIFO`.
    Fifo,
    /// `SCHED_RR`.
    RoundRobin,
    /// `SCHED_BATCH`.
    Batch,
    /// `SCHED_IDLE`.
    Idle,
    /// `SCHED_DEADLINE`.
    Deadline,
    /// Another value (or -1 when it could not be read).
    Unknown(i32),
}

impl SchedPolicy {
    fn from_raw(p: i32) -> Self {
        match p & !libc::SCHED_RESET_ON_FORK {
            libc::SCHED_OTHER => SchedPolicy::Other,
            libc::SCHED_FIFO => SchedPolicy::Fifo,
            libc::SCHED_RR => SchedPolicy::RoundRobin,
            libc::SCHED_BATCH => SchedPolicy::Batch,
            libc::SCHED_IDLE => SchedPolicy::Idle,
            6 => SchedPolicy::Deadline,
            other => SchedPolicy::Unknown(other),
        }
    }
}

impl fmt::Display for SchedPolicy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SchedPolicy::Other => write!(f, "SCHED_OTHER"),
            SchedPolicy::Fifo => write!(f, "SCHED_FIFO"),
            SchedPolicy::RoundRobin => write!(f, "SCHED_RR"),
            SchedPolicy::Batch => write!(f, "SCHED_BATCH"),
            SchedPolicy::Idle => write!(f, "SCHED_IDLE"),
            SchedPolicy::Deadline => write!(f, "SCHED_DEADLINE"),
            SchedPolicy::Unknown(p) => write!(f, "policy {p}"),
        }
    }
}

/// The calling thread's scheduling state, for logging.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtState {
    /// Scheduling policy.
    pub policy: SchedPolicy,
    /// Static priority (0 for the non-real-time policies).
    pub priority: i32,
    /// CPUs the thread may run on (empty when unreadable).
    pub cpus: Vec<usize>,
    /// Locked memory of the process, KiB (`VmLck`), when readable.
    pub locked_kib: Option<u64>,
}

/// Reads the calling thread's policy, priority and affinity and the
/// process's locked memory.
pub fn current() -> RtState {
    // SAFETY: pid 0 is the calling thread; no memory is passed.
    let raw = unsafe { libc::sched_getscheduler(0) };
    // SAFETY: an all-zero sched_param is valid (plain integers on every libc).
    let mut param: libc::sched_param = unsafe { std::mem::zeroed() };
    // SAFETY: pid 0 is the calling thread; `param` is valid and writable.
    let prio = if unsafe { libc::sched_getparam(0, &mut param) } == 0 {
        param.sched_priority
    } else {
        0
    };
    let locked_kib = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmLck:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        });
    RtState {
        policy: SchedPolicy::from_raw(raw),
        priority: prio,
        cpus: get_affinity().unwrap_or_default(),
        locked_kib,
    }
}

impl fmt::Display for RtState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.policy)?;
        if matches!(self.policy, SchedPolicy::Fifo | SchedPolicy::RoundRobin) {
            write!(f, " priority {}", self.priority)?;
        }
        write!(f, ", CPUs {}", format_cpus(&self.cpus))?;
        if let Some(k) = self.locked_kib.filter(|&k| k > 0) {
            write!(f, ", {k} KiB locked")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn lookup(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    /// Puts the calling (test) thread back on SCHED_OTHER.
    fn reset_scheduler() {
        // SAFETY: zeroed sched_param is valid; pid 0 is this thread.
        let param: libc::sched_param = unsafe { std::mem::zeroed() };
        // SAFETY: as above; `param` outlives the call.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
    }

    #[test]
    fn priority_parsing() {
        assert_eq!(parse_priority(PRIORITY_VAR, "1").unwrap(), 1);
        assert_eq!(parse_priority(PRIORITY_VAR, " 99 ").unwrap(), 99);
        assert_eq!(parse_priority(PRIORITY_VAR, "40").unwrap(), 40);
        for bad in [
            "0",
            "100",
            "-5",
            "abc",
            "4.5",
            "1e3",
            "99999999999999999999",
        ] {
            let e = parse_priority(PRIORITY_VAR, bad).unwrap_err().to_string();
            assert!(
                e.contains(PRIORITY_VAR) && e.contains("1..=99") && e.contains(bad),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn cpu_list_parsing() {
        assert_eq!(parse_cpus(CPUS_VAR, "2,3").unwrap(), vec![2, 3]);
        assert_eq!(parse_cpus(CPUS_VAR, "2-3").unwrap(), vec![2, 3]);
        assert_eq!(parse_cpus(CPUS_VAR, "0, 2-4").unwrap(), vec![0, 2, 3, 4]);
        assert_eq!(parse_cpus(CPUS_VAR, "3,1,3,1-2").unwrap(), vec![1, 2, 3]);
        assert_eq!(parse_cpus(CPUS_VAR, "5").unwrap(), vec![5]);
        let max = cpu_setsize() - 1;
        assert_eq!(parse_cpus(CPUS_VAR, &max.to_string()).unwrap(), vec![max]);
        for bad in [
            "3-2",
            "a",
            "1,,2",
            "1,",
            "-1",
            "1-",
            "2-x",
            "1.5",
            &cpu_setsize().to_string(),
            "0-100000",
        ] {
            let e = parse_cpus(CPUS_VAR, bad).unwrap_err().to_string();
            assert!(
                e.contains(CPUS_VAR) && e.contains(&format!("0..={max}")),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn mlock_parsing() {
        assert!(parse_mlock(MLOCK_VAR, "1").unwrap());
        assert!(!parse_mlock(MLOCK_VAR, "0").unwrap());
        let e = parse_mlock(MLOCK_VAR, "yes").unwrap_err().to_string();
        assert!(e.contains(MLOCK_VAR) && e.contains("0 (off) or 1"), "{e}");
    }

    #[test]
    fn policy_from_variables() {
        let p = RtPolicy::from_lookup(lookup(&[]), None).unwrap();
        assert!(p.is_empty());
        let p = RtPolicy::from_lookup(
            lookup(&[(PRIORITY_VAR, " "), (CPUS_VAR, ""), (MLOCK_VAR, "")]),
            None,
        )
        .unwrap();
        assert!(p.is_empty(), "empty values mean none: {p:?}");
        let p = RtPolicy::from_lookup(
            lookup(&[(PRIORITY_VAR, "40"), (CPUS_VAR, "2-3"), (MLOCK_VAR, "1")]),
            None,
        )
        .unwrap();
        assert_eq!(
            p,
            RtPolicy {
                priority: Some(40),
                cpus: Some(vec![2, 3]),
                lock_memory: true
            }
        );
        let e = RtPolicy::from_lookup(lookup(&[(CPUS_VAR, "3-1")]), None).unwrap_err();
        assert!(
            matches!(&e, RtError::BadValue { var, .. } if var == CPUS_VAR),
            "{e}"
        );
    }

    #[test]
    fn per_process_variables_win() {
        let vars = lookup(&[
            (PRIORITY_VAR, "40"),
            ("NETINSPECT_RT_PRIORITY_CONTROL", "60"),
            (CPUS_VAR, "1"),
            ("NETINSPECT_CPUS_BENCH_PEER", "2"),
        ]);
        let c = RtPolicy::from_lookup(&vars, Some("control")).unwrap();
        assert_eq!((c.priority, c.cpus), (Some(60), Some(vec![1])));
        let d = RtPolicy::from_lookup(&vars, Some("detector")).unwrap();
        assert_eq!(d.priority, Some(40));
        let b = RtPolicy::from_lookup(&vars, Some("bench-peer")).unwrap();
        assert_eq!(b.cpus, Some(vec![2]));
        // The error names the variable that holds the bad value.
        let e = RtPolicy::from_lookup(
            lookup(&[("NETINSPECT_RT_PRIORITY_GUIDANCE", "0")]),
            Some("guidance"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("NETINSPECT_RT_PRIORITY_GUIDANCE"), "{e}");
    }

    #[test]
    fn empty_policy_is_a_noop() {
        let before = current();
        let out = apply_realtime(&RtPolicy::default());
        assert!(out.is_noop() && out.fully_applied(), "{out:?}");
        assert_eq!(current(), before);
        assert_eq!(out.to_string(), "no real-time settings requested");
    }

    #[test]
    fn fifo_priority_is_applied_or_reported() {
        // May run as root or not, with or without CAP_SYS_NICE: either the
        // thread is on SCHED_FIFO 1 or the refusal is reported, never a panic.
        let out = apply_realtime(&RtPolicy {
            priority: Some(1),
            ..RtPolicy::default()
        });
        let state = current();
        if out.fully_applied() {
            assert_eq!(out.applied, vec![RtStep::Priority(1)]);
            assert_eq!((state.policy, state.priority), (SchedPolicy::Fifo, 1));
            assert!(out.to_string().contains("SCHED_FIFO priority 1"), "{out}");
            reset_scheduler();
            assert_eq!(current().policy, SchedPolicy::Other);
        } else {
            assert!(out.applied.is_empty(), "{out:?}");
            let n = &out.not_applied[0];
            assert_eq!(n.step, RtStep::Priority(1));
            assert!(n.errno.is_some(), "{n:?}");
            assert!(out.to_string().contains("not applied"), "{out}");
            assert_ne!(state.policy, SchedPolicy::Fifo);
        }
    }

    #[test]
    fn affinity_is_applied_and_read_back() {
        let mine = current().cpus;
        assert!(!mine.is_empty());
        let first = mine[0];
        let out = apply_realtime(&RtPolicy {
            cpus: Some(vec![first]),
            ..RtPolicy::default()
        });
        assert_eq!(out.applied, vec![RtStep::Cpus(vec![first])], "{out}");
        assert_eq!(current().cpus, vec![first]);
        assert!(current().to_string().contains(&format!("CPUs {first}")));
        // Restore this test thread's affinity.
        let back = apply_realtime(&RtPolicy {
            cpus: Some(mine.clone()),
            ..RtPolicy::default()
        });
        assert!(back.fully_applied(), "{back}");
        assert_eq!(current().cpus, mine);
    }

    #[test]
    fn impossible_affinity_is_reported_not_fatal() {
        let before = current().cpus;
        let cpu = cpu_setsize() - 1; // no test machine has 1024 CPUs online
        let out = apply_realtime(&RtPolicy {
            cpus: Some(vec![cpu]),
            ..RtPolicy::default()
        });
        assert!(out.applied.is_empty(), "{out:?}");
        assert_eq!(out.not_applied[0].errno, Some(libc::EINVAL));
        assert!(out.to_string().contains("EINVAL"), "{out}");
        assert_eq!(current().cpus, before);
    }

    #[test]
    fn cpu_list_formatting() {
        assert_eq!(format_cpus(&[]), "none");
        assert_eq!(format_cpus(&[3]), "3");
        assert_eq!(format_cpus(&[0, 1, 2, 5, 7, 8]), "0-2,5,7-8");
    }

    #[test]
    fn current_state_is_readable() {
        let s = current();
        assert!(!matches!(s.policy, SchedPolicy::Unknown(_)), "{s:?}");
        assert!(!s.cpus.is_empty());
        assert!(s.to_string().contains("CPUs"), "{s}");
    }

    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_takes_the_heap_thresholds() {
        // mallopt refuses a threshold above its bound (32 MiB on 64 bits,
        // 512 KiB on 32).
        assert!(retain_freed_heap());
    }
}
