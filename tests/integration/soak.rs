//! Long unattended runs (issue 18): `up --realtime` on the simulated
//! vehicle with faults from a schedule. Shortened in CI (75 s); the full
//! hour is `NETINSPECT_SOAK_S=3600 cargo test --release --test integration
//! soak -- --nocapture` (README), which prints the figures as one JSON line.

use crate::*;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// The schedule: one fault every `period_s` from `period_s` on, cycling
/// through kills, stalls and drops, the last one ending ≥ 20 s before the end.
fn schedule(duration_s: f64, period_s: f64) -> Vec<String> {
    const CYCLE: [&str; 6] = [
        "kill:detector@{t}s",
        "stall:sonar@{t}s+5s",
        "drop:measurements@{t}s+3s",
        "kill:guidance@{t}s",
        "stall:detector@{t}s+4s",
        "kill:control@{t}s",
    ];
    let mut out = Vec::new();
    let mut t = period_s;
    let mut i = 0;
    while t + 5.0 + 20.0 <= duration_s {
        out.push(CYCLE[i % CYCLE.len()].replace("{t}", &format!("{t:.0}")));
        t += period_s;
        i += 1;
    }
    out
}

#[test]
fn soak_up_realtime_with_a_fault_schedule() {
    let duration_s: f64 = std::env::var("NETINSPECT_SOAK_S")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(75.0);
    // A fault every 5 minutes over the hour; three in the short run.
    let period_s = if duration_s >= 1800.0 {
        300.0
    } else {
        (duration_s / 5.0).max(10.0)
    };
    let faults = schedule(duration_s, period_s);
    assert!(faults.len() >= 3, "{faults:?}");
    let (run, out) = run_and_dir("soak");
    let rotate_s = (duration_s / 4.0).max(10.0);
    let mut cmd = netinspect();
    cmd.args([
        "up",
        "--config",
        "T1",
        "--realtime",
        "--json",
        "--run",
        &run,
        "--out",
    ])
    .arg(&out)
    .args(["--set", &format!("recording.rotate_s={rotate_s}")])
    .args(["--set", "recording.series_memory_s=600"]);
    for f in &faults {
        cmd.args(["--fault", f]);
    }
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs_f64(duration_s) {
        assert!(child.try_wait().unwrap().is_none(), "up ended by itself");
        std::thread::sleep(Duration::from_millis(200));
    }
    // SAFETY: signalling a child we spawned and have not reaped.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let m = metrics_of(&o);

    // Every fault recovered: the whole chain worked again after its end.
    assert_eq!(m.faults.len(), faults.len(), "{:?}", m.faults);
    for f in &m.faults {
        assert!(f.recovered_after_s.is_some(), "not recovered: {f:?}");
    }
    // Memory flat: summed PSS of the stack, last minute vs the first minute.
    let fp = &m.footprint;
    assert!(fp.total_pss_growth_mb <= 5.0, "{fp:?}");
    // No lost segment: recording-0000 … N, every one a finished MCAP file.
    let mut segs: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("recording-") && n.ends_with(".mcap"))
        .collect();
    segs.sort();
    assert!(segs.len() >= 3, "{segs:?}");
    let mut bytes = 0u64;
    for (i, name) in segs.iter().enumerate() {
        assert_eq!(name, &format!("recording-{i:04}.mcap"), "{segs:?}");
        let data = std::fs::read(out.join(name)).unwrap();
        assert_eq!(
            &data[data.len() - 8..],
            b"\x89MCAP0\r\n",
            "{name} not finished"
        );
        bytes += data.len() as u64;
    }
    assert!(!m
        .events
        .iter()
        .any(|e| e.code == "recording_segment_dropped"));
    let left = netinspect_runtime::run::shm_files_of(&run);
    assert!(left.is_empty(), "shared memory left behind: {left:?}");

    // The figures (README's soak table).
    let loops: BTreeMap<_, _> = m
        .loops
        .iter()
        .map(|(k, l)| {
            (
                k.clone(),
                serde_json::json!({"activations": l.activations, "misses": l.misses,
                                   "jitter_p99_ms": l.jitter_p99_ns as f64 / 1e6,
                                   "exec_p99_ms": l.exec_p99_ns as f64 / 1e6}),
            )
        })
        .collect();
    let recoveries: Vec<f64> = m
        .faults
        .iter()
        .filter_map(|f| f.recovered_after_s)
        .collect();
    let summary = serde_json::json!({
        "duration_s": duration_s,
        "wall_s": m.wall_time_s,
        "faults": m.faults,
        "faults_recovered": recoveries.len(),
        "recovery_max_s": recoveries.iter().copied().fold(0.0, f64::max),
        "pss_early_mb": fp.total_pss_early_mb,
        "pss_late_mb": fp.total_pss_late_mb,
        "pss_growth_mb": fp.total_pss_growth_mb,
        "pss_max_mb": fp.total_pss_max_mb,
        "deadline_misses": m.deadline_misses,
        "loops": loops,
        "segments": segs.len(),
        "recording_mb": bytes as f64 / 1e6,
        "recording_mb_per_h": bytes as f64 / 1e6 * 3600.0 / m.wall_time_s.max(1.0),
        "detections_valid": m.detections_valid,
        "detections_total": m.detections_total,
        "laps": m.laps_completed,
    });
    println!("soak: {summary}");
    if std::env::var_os("NETINSPECT_SOAK_KEEP").is_none() {
        let _ = std::fs::remove_dir_all(&out);
    }
}
