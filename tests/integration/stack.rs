//! The whole stack as separate processes exchanging real messages.

use crate::{
    csv_rows, metrics_of, mission, mission_named, netinspect, run_and_dir, run_name, spawned,
    succeeded, text, tmp_dir,
};
use netinspect_launcher::latency::LatencySummary;
use netinspect_launcher::metrics::Metrics;
use netinspect_runtime::ports::{Message, Sub};
use netinspect_runtime::{Mode, RunContext};
use shared_types::*;
use std::collections::{BTreeMap, BTreeSet};
use std::process::Stdio;
use std::time::{Duration, Instant};

fn pids_of(v: &serde_json::Value) -> BTreeMap<String, u32> {
    v["pids"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["process"].as_str().unwrap().to_string(),
                p["pid"].as_u64().unwrap() as u32,
            )
        })
        .collect()
}

fn note<T: Message + Copy>(sub: &Sub<T>, seen: &mut BTreeSet<(u32, u32)>) {
    while let Ok(Some(m)) = sub.take() {
        seen.insert((m.header().source, m.header().pid));
    }
}

/// The test subscribes to the run's services itself and sees messages from
/// five different processes, whose PIDs are the ones the launcher reports.
#[test]
fn five_processes_talk_through_shared_memory() {
    let (run, out) = run_and_dir("stack");
    // Our own node and subscribers exist before the stack starts.
    let ctx = RunContext::new(&run, "observer", Mode::Lockstep).unwrap();
    let nav = Sub::<NavState>::open(&ctx, topic::NAV_STATE).unwrap();
    let frames = Sub::<SonarFrame>::open(&ctx, topic::SONAR_FRAME).unwrap();
    let meas = Sub::<NetMeasurement>::open(&ctx, topic::NET_MEASUREMENT).unwrap();
    let refs = Sub::<References>::open(&ctx, topic::REFERENCES).unwrap();
    let force = Sub::<ForceCommand>::open(&ctx, topic::FORCE_COMMAND).unwrap();
    let args = ["--json", "--set", "mission.max_duration_s=40"];
    let mut child = spawned(&mut mission("smoke", &args, &run, &out), Stdio::piped());
    let mut seen = BTreeSet::new();
    let mut frame_pids = BTreeSet::new();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() && start.elapsed() < Duration::from_secs(120) {
        note(&nav, &mut seen);
        note(&meas, &mut seen);
        note(&refs, &mut seen);
        note(&force, &mut seen);
        while let Ok(Some(s)) = frames.receive() {
            let h = s.payload().header;
            frame_pids.insert((h.source, h.pid));
            // Zero-copy: the payload lives in the shared-memory segment.
            assert_eq!(s.payload().n_beams, 512);
        }
        let _ = nav.wait(Duration::from_millis(2));
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    // The command line's own keys beside the metrics.
    let v: serde_json::Value =
        serde_json::from_slice(&o.stdout).unwrap_or_else(|_| panic!("{}", text(&o)));
    let pids = pids_of(&v);
    assert_eq!(pids.len(), 5, "{v}");
    let distinct: BTreeSet<u32> = pids.values().copied().collect();
    assert_eq!(distinct.len(), 5, "five distinct PIDs: {pids:?}");
    seen.extend(frame_pids);
    for (proc_name, id) in [
        ("plant", ProcessId::Plant),
        ("sonar", ProcessId::Sonar),
        ("detector", ProcessId::Detector),
        ("guidance", ProcessId::Guidance),
        ("control", ProcessId::Control),
    ] {
        let pid = pids[proc_name];
        assert!(
            seen.contains(&(id as u32, pid)),
            "no message from {proc_name} (pid {pid}) seen; saw {seen:?}"
        );
    }
    let m = metrics_of(&o);
    assert!(m.detections_valid > 10, "{m:?}");
    assert_eq!(Metrics::read(&out.join("metrics.json")).unwrap(), m);
    // The official Python `mcap` reader reads every topic back.
    let rec = out.join("recording.mcap");
    let r = python_tool("read_mcap.py", &rec);
    let m: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    for t in [
        "/clock/tick",
        "/plant/ground_truth",
        "/plant/nav_state",
        "/sonar/frame",
        "/sonar/frame_meta",
        "/detector/measurement",
        "/guidance/references",
        "/control/force",
        "/monitor/health",
        "/monitor/events",
    ] {
        assert!(
            m["topics"][t]["count"].as_u64().unwrap_or(0) > 0,
            "topic {t} missing: {m}"
        );
    }
    assert_eq!(m["topics"]["/sonar/frame"]["schema"], "foxglove.RawImage");
    // Every message validates against its schema; the frames against the
    // official foxglove.RawImage schema (what Foxglove needs to open the
    // recording without conversion).
    python_tool("check_foxglove.py", &rec);
    // The observer outlived the stack: leaving last, it leaves nothing.
    drop((nav, frames, meas, refs, force, ctx));
    netinspect_runtime::run::leave_run(&run);
    let left = netinspect_runtime::run::shm_files_of(&run);
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
}

/// Runs `tools/python/<script> <file>` (in the tests' virtual environment)
/// and asserts that it succeeded.
pub(crate) fn python_tool(script: &str, file: &std::path::Path) -> std::process::Output {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tools/python")
        .join(script);
    let r = crate::python::python()
        .arg(path)
        .arg(file)
        .output()
        .expect("the virtual environment's python");
    assert!(r.status.success(), "{script}: {}", text(&r));
    r
}

fn ground_truth_of(name: &str, hog: bool) -> Vec<u8> {
    let out = tmp_dir(name);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let hog_thread = hog.then(|| {
        let s = stop.clone();
        std::thread::spawn(move || {
            let mut x = 0u64;
            while !s.load(std::sync::atomic::Ordering::Relaxed) {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
                std::hint::black_box(x);
            }
        })
    });
    let o = mission("smoke", &["--quiet", "--seed", "7"], &run_name(name), &out)
        .output()
        .unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    if let Some(h) = hog_thread {
        h.join().unwrap();
    }
    assert!(o.status.success(), "{}", text(&o));
    std::fs::read(out.join("ground_truth.csv")).unwrap()
}

/// Same scenario and seed, once with a CPU hog on the other core: the
/// recorded ground truth is byte-identical (lockstep simulated time).
#[test]
fn lockstep_is_deterministic_under_load() {
    let a = ground_truth_of("det-a", false);
    let b = ground_truth_of("det-b", true);
    assert!(
        a.len() > 10_000,
        "ground truth too short: {} bytes",
        a.len()
    );
    assert!(
        a == b,
        "ground truth differs between an idle and a loaded run"
    );
}

/// The step-response scenario runs the inner loops without the sonar loop
/// and completes.
#[test]
fn steps_scenario_completes() {
    let (_, out) = mission_named("steps", &["--json"], "steps");
    // The surge reference steps away from zero and the vehicle follows.
    let max_u = csv_rows(&out.join("series.csv"))
        .iter()
        .map(|r| r["u_mps"].parse::<f64>().unwrap_or(f64::NAN))
        .fold(0.0, f64::max);
    assert!(max_u > 0.15, "surge never followed its step: max u {max_u}");
}

fn mission_json(name: &str, sets: &[&str]) -> Metrics {
    let out = tmp_dir(name);
    let mut c = mission("smoke", &["--json"], &run_name(name), &out);
    for s in sets {
        c.args(["--set", s]);
    }
    metrics_of(&succeeded(&mut c))
}

/// A control loop made too slow by the launcher (`--fault slow:control`:
/// 70 ms more work in a 100 ms period with a 50 ms deadline) is reported as
/// missing its deadline. In lockstep the overrun is wall time: recorded as a
/// DeadlineMiss, counted apart from the deterministic misses. The fault acts
/// through the loop's monitor, so plant's loop is made slow the same way.
#[test]
fn slow_loop_misses_its_deadline() {
    for (process, key) in [("control", "control/control"), ("plant", "plant/plant")] {
        let out = tmp_dir(&format!("slow-{process}"));
        let mut c = mission(
            "smoke",
            &["--json"],
            &run_name(&format!("slow-{process}")),
            &out,
        );
        c.args(["--set", "mission.max_duration_s=3"])
            .args(["--set", "faults.slow_extra_exec_s=0.07"])
            .args(["--fault", &format!("slow:{process}@0s+3s")]);
        let v = metrics_of(&succeeded(&mut c));
        assert!(v.exec_overruns_wall >= 10, "{process}: {v:?}");
        assert_eq!(v.deadline_misses, 0, "{process}: {v:?}");
        assert!(v.loops[key].misses >= 10, "{process}: {v:?}");
    }
}

/// Measurements as fast as the inner loop (sonar at 10 Hz): the rate
/// separation of Section 5.3 is violated, reported, and guidance holds.
#[test]
fn rate_separation_violation_is_reported_and_holds() {
    let v = mission_json(
        "ratesep",
        &[
            "mission.max_duration_s=6",
            "time.sonar_period_s=0.1",
            "time.detector_latency_s=0.1",
        ],
    );
    assert!(v.deadline_misses >= 1, "{v:?}");
    assert!(
        v.events.iter().any(|e| e.text.contains("rate separation")),
        "no hold for the rate separation: {:?}",
        v.events
    );
}

/// `--sonar external` with no producer: four processes, no detections, and
/// the vehicle stays where it started (guidance never leaves Detect).
#[test]
fn external_sonar_without_producer_holds() {
    let (o, _out) = mission_named(
        "smoke",
        &[
            "--sonar",
            "external",
            "--json",
            "--set",
            "mission.max_duration_s=8",
            // Starts at once (no wait for a producer): the stack holds.
            "--set",
            "sonar.external_wait_s=0",
        ],
        "ext",
    );
    assert!(text(&o).contains("waiting for SonarFrame"), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(pids_of(&v).len(), 4, "{v}");
    let m = metrics_of(&o);
    assert_eq!(m.detections_total, 0);
    // Start (15, 0): 8.6 m from the posts' circle, 8.45 m from the nearest post surface.
    assert!(
        (m.min_post_clearance_m.unwrap() - 8.45).abs() < 0.05,
        "{m:?}"
    );
}

/// `netinspect latency` attached to a running lockstep stack reports the
/// same per-stage numbers as the recorder computes from the recording.
#[test]
fn latency_profiler_agrees_with_the_recording() {
    let (run, out) = run_and_dir("lat");
    let args = ["--quiet", "--json", "--set", "mission.max_duration_s=150"];
    let mission = spawned(&mut mission("smoke", &args, &run, &out), Stdio::null());
    std::thread::sleep(Duration::from_millis(300));
    let prof = netinspect()
        .args(["latency", "--json", "--duration", "60", "--run", &run])
        .output()
        .unwrap();
    let m = mission.wait_with_output().unwrap();
    assert!(m.status.success());
    assert!(prof.status.success(), "{}", text(&prof));
    // Whichever of the two left last removed the run's files.
    let left = netinspect_runtime::run::shm_files_of(&run);
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
    let p: LatencySummary = serde_json::from_slice(&prof.stdout).unwrap();
    let r = metrics_of(&m);
    for stage in [
        "detector_processing",
        "frame_to_measurement",
        "ping_to_frame",
    ] {
        let a = p.stages[stage].p50_ns as f64;
        let b = r.latency.stages[stage].p50_ns as f64;
        assert!(p.stages[stage].n >= 20, "{p:?}");
        assert!(a > 0.0 && b > 0.0, "{stage}: {a} {b}");
        assert!(
            (a - b).abs() <= 0.25 * b,
            "{stage}: profiler p50 {a} ns vs recording {b} ns"
        );
    }
}

/// Issue 18: `netinspect latency` without `--run` finds the one running
/// stack in the launcher's registry and, attached to a realtime stack,
/// measures every stage (the realtime ticks say so in their flags).
#[test]
fn latency_profiler_finds_a_realtime_stack_and_measures_every_stage() {
    let (run, out) = run_and_dir("lat-rt");
    // A registry of this test's own, so other tests' stacks are not seen.
    let reg = tmp_dir("lat-rt-registry");
    let args = [
        "--quiet",
        "--json",
        "--realtime",
        "--set",
        "mission.max_duration_s=24",
    ];
    let mut cmd = mission("T1", &args, &run, &out);
    cmd.env("NETINSPECT_REGISTRY_DIR", &reg);
    let mission = spawned(&mut cmd, Stdio::null());
    let entry = reg.join(format!("{run}.json"));
    let t0 = std::time::Instant::now();
    while !entry.exists() && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(entry.exists(), "{} not written", entry.display());
    let trace = reg.join("trace.json");
    let prof = netinspect()
        // Longer than the mission: it attaches, and leaves when the run ends.
        .args(["latency", "--json", "--duration", "40", "--trace"])
        .arg(&trace)
        .env("NETINSPECT_REGISTRY_DIR", &reg)
        .output()
        .unwrap();
    let m = mission.wait_with_output().unwrap();
    assert!(m.status.success());
    assert!(prof.status.success(), "{}", text(&prof));
    assert!(!entry.exists(), "the registry entry outlived its run");
    let v: serde_json::Value = serde_json::from_slice(&prof.stdout).unwrap();
    assert_eq!(v["run"], run.as_str());
    let p: LatencySummary = serde_json::from_value(v).unwrap();
    let r = metrics_of(&m);
    for (stage, s) in &p.stages {
        assert!(s.n > 0 && s.p50_ns > 0, "{stage}: {s:?}");
    }
    // The trace is Chrome / Perfetto JSON: complete ("X") events with
    // microsecond start and duration, one per stage of each chain.
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(&trace).unwrap()).unwrap();
    let ev = t["traceEvents"].as_array().unwrap();
    assert!(ev.len() >= 6 * 5, "{} trace events", ev.len());
    for e in ev {
        assert_eq!(e["ph"], "X", "{e}");
        assert!(e["name"].is_string() && e["pid"].is_u64(), "{e}");
        assert!(
            e["ts"].as_f64().unwrap() > 0.0 && e["dur"].as_f64().unwrap() > 0.0,
            "{e}"
        );
    }
    // The profiler saw the run from just after its start to its end: every
    // stage's figures agree with the recording's within 25 %.
    for (stage, rec) in &r.latency.stages {
        let prof = &p.stages[stage];
        assert!(
            prof.n as f64 >= 0.8 * rec.n as f64,
            "{stage}: profiler n {} vs recording n {}",
            prof.n,
            rec.n
        );
        let (a, b) = (prof.p50_ns as f64, rec.p50_ns as f64);
        assert!(
            (a - b).abs() <= 0.25 * b,
            "{stage}: profiler p50 {a} ns vs recording {b} ns"
        );
    }
}
