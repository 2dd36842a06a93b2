//! Start, stop and crash behaviour of the launcher.

use crate::{
    alive, metrics_of, mission, netinspect, run_and_dir, stderr_of_failed, succeeded, text,
    tmp_dir, TmpDir,
};
use netinspect_launcher::metrics::Metrics;
use std::path::PathBuf;
use std::process::Child;
use std::time::{Duration, Instant};

fn wait_for_file(p: &std::path::Path, timeout: Duration) -> bool {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if p.is_file() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

fn children_of(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir("/proc") {
        for e in rd.flatten() {
            let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            if let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) {
                // pid (comm) state ppid ...
                if let Some(rest) = stat.rsplit(") ").next() {
                    let ppid: u32 = rest
                        .split_whitespace()
                        .nth(1)
                        .and_then(|x| x.parse().ok())
                        .unwrap_or(0);
                    if ppid == pid {
                        out.push(p);
                    }
                }
            }
        }
    }
    out
}

fn wait_children(pid: u32, n: usize) -> Vec<u32> {
    let start = Instant::now();
    loop {
        let c = children_of(pid);
        if c.len() >= n || start.elapsed() > Duration::from_secs(30) {
            return c;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The five processes the launcher `child` starts.
fn five_children(child: &Child) -> Vec<u32> {
    let kids = wait_children(child.id(), 5);
    assert_eq!(kids.len(), 5, "five processes expected, got {kids:?}");
    kids
}

/// Starts mission T1 in the background as run `name`: the run name, its
/// output folder, the launcher and its five processes.
fn spawn_t1(name: &str) -> (String, TmpDir, Child, Vec<u32>) {
    let (run, out) = run_and_dir(name);
    let child = mission("T1", &["--quiet"], &run, &out).spawn().unwrap();
    let kids = five_children(&child);
    (run, out, child, kids)
}

/// Starts T1 as run `name`, then `kill -9` of the launcher and its five
/// processes a second in; returns the run, whose files the crash left in
/// /dev/shm (checked, else a test of their removal proves nothing).
fn kill_whole_t1(name: &str) -> String {
    let (run, out, mut child, kids) = spawn_t1(name);
    assert!(wait_for_file(
        &out.join("config.resolved.toml"),
        Duration::from_secs(10)
    ));
    std::thread::sleep(Duration::from_millis(1000));
    for k in &kids {
        // SAFETY: SIGKILL to processes of our own test run.
        unsafe { libc::kill(*k as libc::pid_t, libc::SIGKILL) };
    }
    let _ = child.kill();
    let _ = child.wait();
    // Reap-free orphans die with SIGKILL; give the kernel a moment.
    std::thread::sleep(Duration::from_millis(200));
    assert!(
        !netinspect_runtime::run::shm_files_of(&run).is_empty(),
        "the crash should have left shared memory behind (else this test proves nothing)"
    );
    run
}

/// SIGINT to the launcher: every process ends, no shared memory of the run
/// is left, and the recording up to that moment is readable.
#[test]
fn sigint_leaves_no_process_and_no_shared_memory() {
    let (run, out, mut child, kids) = spawn_t1("sigint");
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: signalling a child we spawned and have not reaped.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
    let status = child.wait().unwrap();
    assert!(!status.success(), "an interrupted mission reports it");
    for k in &kids {
        assert!(!alive(*k), "process {k} still alive after SIGINT");
    }
    let left = netinspect_runtime::run::shm_files_of(&run);
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
    let m = Metrics::read(&out.join("metrics.json")).unwrap();
    assert!(m.interrupted);
    assert!(m.sim_time_s > 1.0, "{m:?}");
    let mcap = std::fs::read(out.join("recording.mcap")).unwrap();
    // A finished MCAP file starts and ends with the magic.
    assert_eq!(&mcap[..8], b"\x89MCAP0\r\n");
    assert_eq!(&mcap[mcap.len() - 8..], b"\x89MCAP0\r\n");
}

/// `kill -9` of every process of a run; the next run with the same name
/// starts without manual cleanup.
#[test]
fn run_after_kill9_of_everything_works() {
    let run = kill_whole_t1("kill9");
    let out2 = tmp_dir("kill9-again");
    succeeded(&mut mission("smoke", &["--quiet"], &run, &out2));
    assert!(netinspect_runtime::run::shm_files_of(&run).is_empty());
}

/// `kill -9` of a whole stack, then another run under another name: the
/// next launcher removes every file of the dead run (all its nodes dead)
/// and records an event naming it (issue 31: before, each crash left its
/// files in /dev/shm for good).
#[test]
fn the_next_run_removes_a_killed_stacks_shared_memory() {
    let run = kill_whole_t1("killed-stack");
    // A run younger than the launcher's grace (5 s) may be one setting up.
    std::thread::sleep(Duration::from_millis(5500));
    let (run2, out2) = run_and_dir("after-killed-stack");
    let o = succeeded(&mut mission("smoke", &["--quiet"], &run2, &out2));
    let left = netinspect_runtime::run::shm_files_of(&run);
    assert!(
        left.is_empty(),
        "{} files of {run} left: {left:?}",
        left.len()
    );
    // The launcher that removed it says so in its recording (the report's
    // event list) and on stderr. Tests run in parallel: another test's
    // launcher, started in the same second, may have been the one.
    let report = std::fs::read_to_string(out2.join("report.md")).unwrap();
    let named = report.contains(&format!(
        "removed dead run {run} (stale_run_removed, launcher"
    ));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        named,
        stderr.contains(&format!("removed dead run `{run}`")),
        "the event and the log disagree:\n{report}\n{stderr}"
    );
    if !named {
        eprintln!("{run} was removed by another test's launcher");
    }
}

/// `netinspect up`: the long-lived stack has no mission end (it runs past
/// the scenario's `max_duration_s`), and SIGTERM stops it cleanly: exit 0,
/// no process or shared memory left, a readable recording.
#[test]
fn up_runs_until_sigterm_and_stops_cleanly() {
    let (run, out) = run_and_dir("up");
    let mut child = netinspect()
        .args(["up", "--config", "smoke", "--json", "--run", &run, "--out"])
        .arg(&out)
        .args(["--set", "mission.max_duration_s=2"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let kids = five_children(&child);
    // Lockstep runs much faster than real time: well past 2 s simulated.
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        assert!(child.try_wait().unwrap().is_none(), "up ended by itself");
        std::thread::sleep(Duration::from_millis(100));
    }
    // SAFETY: signalling a child we spawned and have not reaped.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    // `stopped_by_signal` is the command line's, beside the metrics.
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["stopped_by_signal"], true, "{v}");
    assert!(metrics_of(&o).sim_time_s > 2.5, "{v}");
    for k in &kids {
        assert!(!alive(*k), "process {k} still alive after SIGTERM");
    }
    let left = netinspect_runtime::run::shm_files_of(&run);
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
    let mcap = std::fs::read(out.join("recording.mcap")).unwrap();
    assert_eq!(&mcap[mcap.len() - 8..], b"\x89MCAP0\r\n");
}

#[test]
fn up_without_plant_needs_realtime() {
    let e = stderr_of_failed(&["up", "--config", "smoke", "--no-plant"]);
    assert!(e.contains("--no-plant needs --realtime"), "{e}");
}

/// Issue 18: a long run's recording rotates into segments, each a complete
/// MCAP file, and the oldest finished ones are deleted past the disk bound,
/// each with an event; the recorder keeps only a window of the series in
/// memory.
#[test]
fn the_recording_rotates_and_stays_within_its_disk_bound() {
    let (run, out) = run_and_dir("rotate");
    let args = [
        "--json",
        "--set",
        "mission.max_duration_s=60",
        "--set",
        "recording.rotate_mb=5",
        "--set",
        "recording.max_total_mb=12",
        "--set",
        "recording.series_memory_s=10",
    ];
    let o = succeeded(&mut mission("smoke", &args, &run, &out));
    let m = metrics_of(&o);
    // Memory: the metrics over the last 10 s, the counts and the CSV files
    // over the whole run.
    assert_eq!(m.series_window_s, Some(10.0));
    assert_eq!(m.detections_total, m.frames_recorded, "{m:?}");
    let rows = crate::csv_rows(&out.join("series.csv"));
    assert_eq!(
        rows.len(),
        601,
        "one row per control period of 60 s, both ends"
    );
    let mut segs: Vec<PathBuf> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    segs.sort();
    assert!(!out.join("recording.mcap").exists());
    let dropped: Vec<_> = m
        .events
        .iter()
        .filter(|e| e.code == "recording_segment_dropped")
        .collect();
    assert!(
        segs.len() >= 3 && !dropped.is_empty(),
        "{segs:?} {dropped:?}"
    );
    // Numbered without gaps after the deleted ones.
    let last = segs.len() + dropped.len() - 1;
    assert!(
        segs[segs.len() - 1].ends_with(format!("recording-{last:04}.mcap")),
        "{segs:?}"
    );
    // The finished segments stay within 12 MB (the one written last adds
    // at most one more).
    let finished: u64 = segs[..segs.len() - 1]
        .iter()
        .map(|p| std::fs::metadata(p).unwrap().len())
        .sum();
    assert!(finished <= 12_000_000, "{finished} bytes");
    // Each is a whole MCAP file with frames in it (the last may hold only
    // what came after the last rotation: the end of the run); together the
    // frames of the last segments, none twice.
    let mut frames = 0;
    for (i, p) in segs.iter().enumerate() {
        let bytes = std::fs::read(p).unwrap();
        let mut n = 0;
        for msg in mcap::MessageStream::new(&bytes).unwrap() {
            let msg = msg.unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += usize::from(msg.channel.topic == "/sonar/frame");
        }
        assert!(n > 0 || i + 1 == segs.len(), "{}: no frame", p.display());
        frames += n;
    }
    assert!(
        frames < m.frames_recorded as usize,
        "{frames} of {}",
        m.frames_recorded
    );
}
