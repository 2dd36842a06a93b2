//! The registry of running stacks (issue 18): one small JSON file per run,
//! written by its launcher when the run starts and removed when it ends, so
//! that observers (`netinspect latency`) find the stack(s) without parsing
//! shared-memory file names. An entry whose launcher pid is no longer alive
//! (a launcher that was killed) is stale: it is ignored and removed.
//!
//! The folder is `$NETINSPECT_REGISTRY_DIR` when set (tests, several users
//! on one machine), else `$XDG_RUNTIME_DIR/netinspect/runs`, else
//! `/tmp/netinspect-<uid>/runs`.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One running stack.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunEntry {
    /// Run name (the iceoryx2 service prefix).
    pub run: String,
    /// The launcher's pid.
    pub launcher_pid: u32,
    /// Start, seconds since the Unix epoch.
    pub started_unix_s: f64,
    /// "lockstep" or "realtime".
    pub mode: String,
    /// Scenario name.
    pub scenario: String,
    /// The run folder.
    pub out: String,
}

/// The registry folder (see the module's header).
pub fn dir() -> PathBuf {
    if let Some(d) = std::env::var_os("NETINSPECT_REGISTRY_DIR") {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_RUNTIME_DIR") {
        return PathBuf::from(d).join("netinspect").join("runs");
    }
    // SAFETY: getuid has no preconditions and cannot fail.
    let uid = unsafe { libc::getuid() };
    std::env::temp_dir()
        .join(format!("netinspect-{uid}"))
        .join("runs")
}

/// Whether a process with this pid exists (signal 0: no signal is sent).
pub fn pid_alive(pid: u32) -> bool {
    if pid == 0 || pid > i32::MAX as u32 {
        return false;
    }
    // SAFETY: kill with signal 0 only checks that the pid exists.
    let r = unsafe { libc::kill(pid as libc::pid_t, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// The entry of a run, removed from the registry when dropped.
#[derive(Debug)]
pub struct Registration {
    path: PathBuf,
}

impl Registration {
    /// Writes `entry` into the registry folder `dir`.
    pub fn register(dir: &Path, entry: &RunEntry) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let path = dir.join(format!("{}.json", entry.run));
        let tmp = dir.join(format!(".{}.json.tmp", entry.run));
        std::fs::write(
            &tmp,
            serde_json::to_vec_pretty(entry).map_err(std::io::Error::other)?,
        )?;
        std::fs::rename(&tmp, &path)?;
        Ok(Self { path })
    }
}

impl Drop for Registration {
    fn drop(&mut self) {
        let _removed = std::fs::remove_file(&self.path);
    }
}

/// The running stacks in `dir`, oldest first; stale entries (their launcher
/// is gone) and unreadable files are removed.
pub fn list(dir: &Path) -> Vec<RunEntry> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.extension().and_then(|x| x.to_str()) != Some("json") {
            continue;
        }
        let entry = std::fs::read(&p)
            .ok()
            .and_then(|b| serde_json::from_slice::<RunEntry>(&b).ok());
        match entry {
            Some(en) if pid_alive(en.launcher_pid) => out.push(en),
            _ => {
                let _removed = std::fs::remove_file(&p);
            }
        }
    }
    out.sort_by(|a, b| a.started_unix_s.total_cmp(&b.started_unix_s));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(run: &str, pid: u32) -> RunEntry {
        RunEntry {
            run: run.into(),
            launcher_pid: pid,
            started_unix_s: 1.0,
            mode: "realtime".into(),
            scenario: "T1".into(),
            out: "runs/x".into(),
        }
    }

    #[test]
    fn entries_of_live_launchers_are_listed_and_stale_ones_removed() {
        let d = std::env::temp_dir().join(format!("ni-registry-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let me = std::process::id();
        let live = Registration::register(&d, &entry("live", me)).unwrap();
        // A pid that cannot exist (above the kernel's pid_max).
        let stale = Registration::register(&d, &entry("stale", 0x7fff_fff0)).unwrap();
        std::mem::forget(stale); // as a killed launcher would leave it
        std::fs::write(d.join("garbage.json"), b"{").unwrap();
        let got = list(&d);
        assert_eq!(got, vec![entry("live", me)]);
        assert!(!d.join("stale.json").exists() && !d.join("garbage.json").exists());
        drop(live);
        assert!(
            list(&d).is_empty(),
            "the entry is removed with its registration"
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}
