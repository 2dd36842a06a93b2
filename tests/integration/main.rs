//! End-to-end tests: they run the real binaries as separate OS processes
//! talking through real iceoryx2 shared memory. One test binary (as ripgrep
//! does), one module per concern, a distinct run name per test.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod cli;
mod faults;
mod golden;
mod hil;
mod layering;
mod lifecycle;
mod live;
mod missions;
mod python;
mod soak;
mod stack;
mod topside;
mod vehicle;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

/// The `netinspect` binary under test.
/// `NETINSPECT_BIN` runs another build instead (e.g. a copy of the
/// binaries for an hour-long soak while the tree is rebuilt).
pub fn netinspect() -> Command {
    let bin = std::env::var_os("NETINSPECT_BIN")
        .unwrap_or_else(|| env!("CARGO_BIN_EXE_netinspect").into());
    let mut c = Command::new(bin);
    c.env("RUST_BACKTRACE", "0");
    c
}

/// A fresh temporary folder for a test, removed when the test passes.
///
/// A mission's recording is 100–500 MB of frames: a whole run left 3.3 GB
/// behind in the temporary folder, which filled a CI machine's disk. The
/// folder stays when the test fails (it is what one reads to see why), or
/// when `NETINSPECT_KEEP_TEST_DIRS` is set.
pub struct TmpDir(PathBuf);

impl TmpDir {
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl std::ops::Deref for TmpDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TmpDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for TmpDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for TmpDir {
    fn drop(&mut self) {
        if !std::thread::panicking() && std::env::var_os("NETINSPECT_KEEP_TEST_DIRS").is_none() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A fresh temporary folder for a test (see [`TmpDir`]).
pub fn tmp_dir(name: &str) -> TmpDir {
    let d = std::env::temp_dir().join(format!("netinspect-it-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("tmp dir");
    TmpDir(d)
}

/// A run name unique to this test process.
pub fn run_name(name: &str) -> String {
    format!("it-{name}-{}", std::process::id())
}

/// A run name and a fresh output folder, both named after `name`.
pub fn run_and_dir(name: &str) -> (String, TmpDir) {
    (run_name(name), tmp_dir(name))
}

/// The rows of a CSV file with a header line (`series.csv`,
/// `measurements.csv`), each cell by its column's name.
pub fn csv_rows(path: &Path) -> Vec<BTreeMap<String, String>> {
    let s = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = s.lines();
    let head: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    lines
        .map(|l| {
            head.iter()
                .map(|h| h.to_string())
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect()
}

/// The metrics a `mission --json` or `up --json` printed on stdout (the
/// command line adds `run`, `out` and `pids` or `stopped_by_signal`, which
/// the typed struct does not carry).
pub fn metrics_of(o: &Output) -> netinspect_launcher::metrics::Metrics {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(o)))
}

/// The texts of a run's events of one code (`fault`, `operator`, …), in order.
pub fn event_texts<'a>(m: &'a netinspect_launcher::metrics::Metrics, code: &str) -> Vec<&'a str> {
    m.events
        .iter()
        .filter(|e| e.code == code)
        .map(|e| e.text.as_str())
        .collect()
}

/// `netinspect mission SCENARIO ARGS… --run RUN --out OUT`.
pub fn mission(scenario: &str, args: &[&str], run: &str, out: &Path) -> Command {
    let mut c = netinspect();
    c.args(["mission", scenario])
        .args(args)
        .args(["--run", run, "--out"])
        .arg(out);
    c
}

/// [`mission`] as a run and into a fresh output folder both named after
/// `name` ([`run_and_dir`]), which must succeed: its output and the folder.
pub fn mission_named(scenario: &str, args: &[&str], name: &str) -> (Output, TmpDir) {
    let (run, out) = run_and_dir(name);
    (succeeded(&mut mission(scenario, args, &run, &out)), out)
}

/// Starts `cmd` in the background, its stdout piped and its stderr to `stderr`.
pub fn spawned(cmd: &mut Command, stderr: Stdio) -> Child {
    cmd.stdout(Stdio::piped()).stderr(stderr).spawn().unwrap()
}

/// Runs `cmd`, which must succeed; its output.
pub fn succeeded(cmd: &mut Command) -> Output {
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    o
}

/// Runs `netinspect ARGS`, which must fail; its stderr (the error message).
pub fn stderr_of_failed(args: &[&str]) -> String {
    let o = netinspect().args(args).output().unwrap();
    assert!(!o.status.success(), "{}", text(&o));
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The JSON lines a command printed on stdout (`detect --json`).
pub fn json_lines(o: &Output) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// Output as text, for assertion messages.
pub fn text(o: &Output) -> String {
    format!(
        "status {}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// True while a process with this pid exists (and is not a zombie we own).
pub fn alive(pid: u32) -> bool {
    // SAFETY: kill with signal 0 only checks for existence/permission.
    let r = unsafe { libc::kill(pid as libc::pid_t, 0) };
    if r != 0 {
        return false;
    }
    // A zombie still "exists"; read its state.
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| s.split_whitespace().nth(2).is_none_or(|st| st != "Z"))
        .unwrap_or(false)
}
