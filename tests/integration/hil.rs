//! Hardware-in-the-loop swap of the sonar producer: replay of a recording,
//! and an outside producer written in Python against the iceoryx2 package
//! from PyPI. Nothing else in the stack changes between them.

use crate::{
    csv_rows, metrics_of, mission, mission_named, run_and_dir, spawned, stderr_of_failed,
    succeeded, text, tmp_dir, TmpDir,
};
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// Runs the 20 s smoke mission with the simulated sonar; returns its folder.
fn reference_run(name: &str) -> TmpDir {
    mission_named("smoke", &["--quiet", "--json"], name).1
}

/// measurements.csv rows as columns by name.
fn measurements(dir: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    csv_rows(&dir.join("measurements.csv"))
}

/// A replayed run publishes the recorded frames at their original instants:
/// the detector's measurements are reproduced exactly, and so (the closed
/// loop being deterministic) is the whole trajectory.
#[test]
fn replay_reproduces_the_original_measurements_exactly() {
    let a = reference_run("replay-src");
    let rec = a.join("recording.mcap");
    let replay = format!("replay:{}", rec.display());
    let (o, b) = mission_named(
        "smoke",
        &["--quiet", "--json", "--sonar", &replay],
        "replay-dst",
    );
    assert!(text(&o).contains("replaying the frames of"), "{}", text(&o));
    let ma = std::fs::read_to_string(a.join("measurements.csv")).unwrap();
    let mb = std::fs::read_to_string(b.join("measurements.csv")).unwrap();
    assert!(ma.lines().count() > 20, "{ma}");
    assert_eq!(ma, mb, "replayed measurements differ");
    let ga = std::fs::read_to_string(a.join("ground_truth.csv")).unwrap();
    let gb = std::fs::read_to_string(b.join("ground_truth.csv")).unwrap();
    assert!(ga == gb, "replayed trajectory differs");
}

#[test]
fn replay_of_a_missing_or_bad_file_is_a_clear_error() {
    let e = stderr_of_failed(&[
        "mission",
        "smoke",
        "--sonar",
        "replay:/nonexistent/recording.mcap",
    ]);
    assert!(e.contains("/nonexistent/recording.mcap"), "{e}");
    let e = stderr_of_failed(&["mission", "smoke", "--sonar", "sonarx"]);
    assert!(e.contains("expected sim, external, replay:FILE"), "{e}");
    // A file that is neither a recording nor an Oculus log: refused before
    // the stack starts, naming the file and what it holds.
    let junk = tmp_dir("replay-junk");
    let f = junk.join("frames.bin");
    std::fs::write(&f, b"not a sonar log").unwrap();
    let e = stderr_of_failed(&[
        "mission",
        "smoke",
        "--sonar",
        &format!("replay:{}", f.display()),
    ]);
    assert!(e.contains("neither a netinspect recording"), "{e}");
    assert!(!e.contains("restarting"), "the stack was started: {e}");
}

/// A mission with `--sonar external` (and `extra` arguments) fed by the
/// Python producer (iceoryx2 from PyPI) with the frames of `reference`'s
/// recording, the producer started once the mission's log has a line
/// containing `start_when` (read as it comes, not after a fixed sleep: a
/// loaded machine starts the stack slower). Returns the mission's output
/// (its log in stderr) and folder.
fn with_python_producer(
    name: &str,
    reference: &Path,
    extra: &[&str],
    start_when: &'static str,
) -> (std::process::Output, TmpDir) {
    // Before the stack starts: the first call creates the virtual environment.
    let mut producer = crate::python::python();
    let (run, b) = run_and_dir(name);
    let mut args = vec!["--quiet", "--json", "--sonar", "external"];
    args.extend_from_slice(extra);
    let mut mission = spawned(&mut mission("smoke", &args, &run, &b), Stdio::piped());
    let stderr = mission.stderr.take().unwrap();
    let (seen_tx, seen_rx) = std::sync::mpsc::sync_channel::<()>(1);
    let reader = std::thread::spawn(move || {
        use std::io::BufRead;
        let mut all = Vec::new();
        for line in std::io::BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            if line.contains(start_when) {
                let _ = seen_tx.try_send(());
            }
            all.extend_from_slice(line.as_bytes());
            all.push(b'\n');
        }
        all
    });
    let seen = seen_rx.recv_timeout(Duration::from_secs(60));
    assert!(seen.is_ok(), "the mission never logged `{start_when}`");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/python/sonar_producer.py");
    let started = Instant::now();
    let producer = producer
        .arg(&script)
        .args(["--run", &run, "--mcap"])
        .arg(reference.join("recording.mcap"))
        .output()
        .unwrap();
    let mut o = mission.wait_with_output().unwrap();
    o.stderr = reader.join().unwrap();
    assert!(
        producer.status.success(),
        "producer after {:.1} s: {}",
        started.elapsed().as_secs_f64(),
        text(&producer)
    );
    assert!(o.status.success(), "{}", text(&o));
    (o, b)
}

/// An outside producer started while the stack waits for it before its
/// first tick (`sonar.external_wait_s`, issue 33 item 5) is in the barrier
/// from t = 0: two runs of it give the same measurements, stamps included,
/// and both are the measurements of the same frames through the Rust
/// producer.
#[test]
fn python_producer_joining_before_the_first_tick_is_reproducible() {
    let a = reference_run("py-ref");
    let wait = "before the first tick";
    let runs: Vec<_> = ["py-first", "py-second"]
        .iter()
        // (15 s: a loaded machine starts the Python producer slower.)
        .map(|n| with_python_producer(n, &a, &["--set", "sonar.external_wait_s=15"], wait))
        .collect();
    let ra = measurements(&a);
    for (o, b) in &runs {
        let log = text(o);
        assert!(
            log.contains("is in the barrier from the first tick"),
            "{log}"
        );
        let rb = measurements(b);
        assert_eq!(rb.len(), ra.len(), "{log}");
        assert!(rb.len() >= 10, "only {} measurements: {log}", rb.len());
        assert!(rb == ra, "the measurements differ from the reference run's");
    }
    assert!(measurements(&runs[0].1) == measurements(&runs[1].1));
}

/// With `sonar.external_wait_s = 0` the stack starts at once: before the
/// producer joins it holds and says it waits for frames; then the mission
/// proceeds, and the detector's measurements equal those of the same
/// frames through the Rust producer (the stamps shifted by the hold).
#[test]
fn python_producer_frames_give_the_rust_producer_measurements() {
    let a = reference_run("py-src");
    let (o, b) = with_python_producer(
        "py-dst",
        &a,
        &["--set", "sonar.external_wait_s=0"],
        "waiting for SonarFrame",
    );
    let log = text(&o);
    assert!(log.contains("waiting for SonarFrame"), "{log}");
    assert!(log.contains("sonar joins the lockstep barrier"), "{log}");

    let ra = measurements(&a);
    let rb = measurements(&b);
    assert!(rb.len() >= 10, "only {} measurements: {log}", rb.len());
    // Frame k of the producer is frame k of the reference run; the stamps
    // are shifted by the time the stack held before the producer joined.
    for (k, (x, y)) in ra.iter().zip(&rb).enumerate() {
        for col in ["valid", "reason", "d_m", "d_corr_m", "n_points", "pole"] {
            assert_eq!(
                x[col], y[col],
                "measurement {k}, column {col}: {x:?} vs {y:?}"
            );
        }
    }
    // The mission proceeded: it approached the net (from 8.6 m).
    let v = metrics_of(&o);
    assert_eq!(v.detections_valid, rb.len() as u64, "{v:?}");
    let last_d: f64 = rb.last().unwrap()["d_actual_m"].parse().unwrap();
    assert!(last_d < 8.0, "vehicle did not approach: d = {last_d}");
}

/// T1 with the sonar behind the Oculus M-series protocol
/// (`--sonar oculus:emu`: the device emulator renders each ping, the sonar
/// fires, reads the Simple Ping Result over TCP and converts it): the
/// thesis's T1 values, and the same ground truth every time (golden
/// `T1@oculus`). The run logs what the sonar sent (`sonar.oculus_log`, the
/// Oculus viewer's `.oculus` format); replaying that log
/// (`--sonar replay:sonar.oculus`) gives the same measurements, row for
/// row, and so the same trajectory (the same golden hash).
#[test]
fn t1_through_the_oculus_protocol_meets_the_thesis_and_its_log_replays() {
    let (o, live) = mission_named(
        "T1",
        &[
            "--json",
            "--sonar",
            "oculus:emu",
            "--set",
            "sonar.oculus_log=true",
        ],
        "oculus-live",
    );
    crate::golden::assert_ground_truth("T1@oculus", &live);
    crate::missions::check_metrics("T1", &metrics_of(&o));

    let log = live.join("sonar.oculus");
    let (o, replayed) = mission_named(
        "T1",
        &["--json", "--sonar", &format!("replay:{}", log.display())],
        "oculus-replay",
    );
    let t = text(&o);
    assert!(t.contains("replaying the pings of the Oculus log"), "{t}");
    let (a, b) = (measurements(&live), measurements(&replayed));
    assert!(a.len() > 300, "{} measurements", a.len());
    assert_eq!(
        a, b,
        "the replayed log's measurements differ from the live ones"
    );
    crate::golden::assert_ground_truth("T1@oculus", &replayed);
}

/// The smoke mission through the Oculus emulator with one `--set`: its
/// output and folder.
fn emulated_smoke(name: &str, set: &str) -> (std::process::Output, TmpDir) {
    let args = ["--quiet", "--json", "--sonar", "oculus:emu", "--set", set];
    mission_named("smoke", &args, name)
}

/// A sonar log as a user hands it over (the smoke mission's own Oculus
/// log, what the emulated sonar sent): `convert --to mcap` writes every
/// ping's frame beside its detection, the file passes the Foxglove schema
/// check, and the stack replays it (`--sonar replay:FILE.mcap`); a log cut
/// inside its last record keeps every ping before the cut, with a warning.
#[test]
fn an_oculus_log_converts_to_an_mcap_that_foxglove_opens_and_the_stack_replays() {
    let (_, live) = emulated_smoke("oculus-log-smoke", "sonar.oculus_log=true");
    let log = live.join("sonar.oculus");
    let converted = live.join("sonar.mcap");
    let convert = |input: &Path| {
        succeeded(
            crate::netinspect()
                .arg("convert")
                .arg(input)
                .arg("--out")
                .arg(&converted)
                .arg("--json"),
        )
    };
    let o = convert(&log);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let pings = v["pings"].as_u64().unwrap();
    assert_eq!(pings as usize, measurements(&live).len(), "{v}");
    assert!(v["valid"].as_u64().unwrap() * 10 >= pings * 8, "{v}");
    crate::stack::python_tool("check_foxglove.py", &converted);

    let replay = format!("replay:{}", converted.display());
    let (_, replayed) = mission_named(
        "smoke",
        &["--quiet", "--json", "--sonar", &replay],
        "oculus-mcap-replay",
    );
    assert!(!measurements(&replayed).is_empty());

    let bytes = std::fs::read(&log).unwrap();
    // The output named as the input by another path: refused, the log
    // untouched.
    let o = crate::netinspect()
        .arg("convert")
        .arg(&log)
        .arg("--out")
        .arg(live.join(".").join("sonar.oculus"))
        .output()
        .unwrap();
    assert!(
        !o.status.success() && text(&o).contains("the output is the input"),
        "{}",
        text(&o)
    );
    assert_eq!(std::fs::read(&log).unwrap(), bytes);
    let cut = live.join("cut.oculus");
    std::fs::write(&cut, &bytes[..bytes.len() - 1000]).unwrap();
    let o = convert(&cut);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["pings"].as_u64(), Some(pings - 1), "{v}");
    assert!(text(&o).contains("the log ends early"), "{}", text(&o));
}

/// The emulated link's faults on every 4th ping of the smoke mission
/// (`sonar.oculus_emu_fault`): a slow link (under the timeout), a header
/// past any size cap, a message of an unknown id and noise bytes cost
/// nothing: the driver skips or resynchronises and the ground truth is the
/// unfaulted run's, byte for byte. A truncated ping (the rest never comes)
/// and a ping of an unknown message version cost that ping only: no frame,
/// a named event, and the next ping is back; both runs are the same run.
#[test]
fn oculus_link_faults_cost_at_most_the_faulted_ping() {
    let run_with = |name: &str, fault: Option<&str>| {
        let mut args = vec!["--quiet", "--json", "--sonar", "oculus:emu"];
        let sets;
        if let Some(f) = fault {
            sets = [
                format!("sonar.oculus_emu_fault={f}"),
                "sonar.oculus_emu_fault_every=4".to_string(),
                "sonar.oculus_timeout_s=0.3".to_string(),
                "sonar.oculus_emu_slow_s=0.2".to_string(),
            ];
            for s in &sets {
                args.extend(["--set", s.as_str()]);
            }
        }
        let (o, out) = mission_named("smoke", &args, name);
        let gt = std::fs::read(out.join("ground_truth.csv")).unwrap();
        (o, out, gt)
    };
    let (_, clean, clean_gt) = run_with("emu-clean", None);
    let n = measurements(&clean).len();
    assert!(n >= 20, "{n} measurements");
    for f in ["slow", "oversized", "wrong_id", "garbage"] {
        let (o, _, gt) = run_with(&format!("emu-{f}"), Some(f));
        assert!(text(&o).contains(&format!("sent {f}")), "{f}: {}", text(&o));
        assert!(
            gt == clean_gt,
            "{f}: the ground truth differs from the unfaulted run"
        );
    }
    let mut lossy = Vec::new();
    for (f, why) in [
        ("truncated", "no ping within"),
        ("wrong_version", "msg_version 9"),
    ] {
        let (o, out, gt) = run_with(&format!("emu-{f}"), Some(f));
        let stamps: Vec<String> = measurements(&out)
            .iter()
            .map(|r| r["t_s"].clone())
            .collect();
        let all: Vec<String> = measurements(&clean)
            .iter()
            .map(|r| r["t_s"].clone())
            .collect();
        // Pings 3, 7, 11, ... (from 0) are faulted: exactly those are missing.
        let missing: Vec<usize> = (0..all.len())
            .filter(|k| !stamps.contains(&all[*k]))
            .collect();
        let want: Vec<usize> = (0..all.len()).filter(|k| (k + 1) % 4 == 0).collect();
        assert_eq!(missing, want, "{f}");
        let v = metrics_of(&o);
        let named = v
            .events
            .iter()
            .filter(|e| e.text.contains("no frame: oculus"))
            .count();
        assert_eq!(named, want.len(), "{f}: {:?}", v.events);
        // The event's text is cut at 64 bytes; the log has the reason.
        assert!(text(&o).contains(why), "{f}: {}", text(&o));
        lossy.push(gt);
    }
    assert!(
        lossy[0] == lossy[1],
        "a lost ping is a lost ping, whatever the cause"
    );
}

/// The emulated sonar restarts at 8 s (drops the link, refuses connections
/// for 1 s): the pings of 8.0 and 8.8 s give no frame, each with a named
/// event, and the sonar is back at the next ping (within 2 pings).
#[test]
fn an_oculus_restart_mid_mission_recovers_within_two_pings() {
    let (o, out) = emulated_smoke("oculus-restart", "sonar.oculus_emu_restart_at_s=8.0");
    let log = text(&o);
    assert!(log.contains("oculus-emu: restarting at 8.0 s"), "{log}");
    assert!(log.contains("answers again"), "{log}");
    let stamps: Vec<f64> = measurements(&out)
        .iter()
        .map(|r| r["t_s"].parse().unwrap())
        .collect();
    let missing: Vec<f64> = (0..25)
        .map(|k| k as f64 * 0.8)
        .filter(|t| *t < stamps.last().copied().unwrap_or(0.0))
        .filter(|t| !stamps.iter().any(|s| (s - t).abs() < 1e-6))
        .collect();
    assert_eq!(missing.len(), 2, "pings without a frame: {missing:?}");
    assert!(
        missing.iter().all(|t| (8.0..9.0).contains(t)),
        "{missing:?}"
    );
    let v = metrics_of(&o);
    let lost: Vec<_> = v
        .events
        .iter()
        .filter(|e| e.text.contains("no frame: oculus"))
        .collect();
    assert!(!lost.is_empty(), "no event named the lost link: {v:?}");
}
