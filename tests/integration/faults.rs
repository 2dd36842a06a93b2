//! Supervision: a process killed with SIGKILL in the middle of a mission is
//! taken out of the lockstep barrier, restarted, and rejoins; guidance (or
//! the plant's thruster watchdog) holds meanwhile; the lap completes.

use crate::{
    csv_rows, metrics_of, mission, run_name, stderr_of_failed, succeeded, tmp_dir, TmpDir,
};
use netinspect_launcher::metrics::Metrics;

fn run_with_fault(name: &str, fault: &str) -> (Metrics, TmpDir) {
    run_with_faults(name, &[fault])
}

fn run_with_faults(name: &str, faults: &[&str]) -> (Metrics, TmpDir) {
    let out = tmp_dir(name);
    let mut cmd = mission("T4", &["--json"], &run_name(name), &out);
    for f in faults {
        cmd.args(["--fault", f]);
    }
    (metrics_of(&succeeded(&mut cmd)), out)
}

/// The lap completed and the vehicle kept more than 1 m from every post.
fn assert_lap_without_collision(v: &Metrics) {
    assert!(v.laps_completed >= 1, "{v:?}");
    assert!(v.min_post_clearance_m.unwrap() > 1.0, "{v:?}");
}

fn has_event(v: &Metrics, code: &str, process: &str) -> Option<f64> {
    v.events_of(code, process).next().map(|e| e.t_s())
}

#[test]
fn detector_killed_mid_mission_is_restarted_and_guidance_holds() {
    let (v, out) = run_with_fault("kill-det", "kill:detector@60s");
    assert_lap_without_collision(&v);
    assert!(has_event(&v, "fault", "detector").is_some(), "{v:?}");
    assert!(has_event(&v, "restart", "detector").is_some(), "{v:?}");
    let hold = has_event(&v, "failsafe_enter", "guidance").expect("guidance must hold");
    // The measurement due at 60.0 s (+0.2 s latency) is missing; the hold
    // comes within one frame period of it.
    assert!(hold > 60.0 && hold <= 61.2, "hold at {hold} s");
    assert!(
        has_event(&v, "failsafe_exit", "guidance").is_some(),
        "measurements resume: {v:?}"
    );
    // The recording shows the outage and nothing lost outside it: pings are
    // 0.8 s apart except one gap around the kill.
    let t: Vec<f64> = measurements(&out).iter().map(|m| m.0).collect();
    let gaps: Vec<(f64, f64)> = t
        .windows(2)
        .filter(|w| w[1] - w[0] > 0.85)
        .map(|w| (w[0], w[1]))
        .collect();
    assert_eq!(gaps.len(), 1, "gaps {gaps:?}");
    assert!(
        gaps[0].0 < 60.0 && gaps[0].1 > 60.0 && gaps[0].1 - gaps[0].0 < 4.0,
        "{gaps:?}"
    );
}

#[test]
fn control_killed_mid_mission_is_restarted() {
    let (v, _) = run_with_fault("kill-ctl", "kill:control@60s");
    assert_lap_without_collision(&v);
    assert!(has_event(&v, "restart", "control").is_some(), "{v:?}");
}

#[test]
fn unknown_fault_is_a_clear_error() {
    let e = stderr_of_failed(&["mission", "T4", "--fault", "melt:detector@3s"]);
    assert!(e.contains("melt:detector@3s"), "{e}");
}

/// Measurement stamps (s), validity and reason from measurements.csv.
fn measurements(out: &std::path::Path) -> Vec<(f64, bool, String)> {
    csv_rows(&out.join("measurements.csv"))
        .iter()
        .map(|r| {
            (
                r["t_s"].parse().unwrap(),
                r["valid"] == "1",
                r["reason"].clone(),
            )
        })
        .collect()
}

fn event_times(v: &Metrics, code: &str, process: &str) -> Vec<f64> {
    v.events_of(code, process).map(|e| e.t_s()).collect()
}

/// SIGSTOP of the sonar for 5 s: the rest of the stack goes on, guidance
/// holds within one frame period, the sonar rejoins on SIGCONT, measurements
/// resume, the lap completes, and the recording shows exactly that outage.
#[test]
fn sonar_stalled_by_sigstop_guidance_holds_and_resumes() {
    let (v, out) = run_with_fault("stall-sonar", "stall:sonar@60s+5s");
    assert_lap_without_collision(&v);
    // The sonar finishes its 60.0 s ping, then stops: the first missing
    // measurement is the one of the 60.8 s ping, due at 61.0 s.
    let hold = event_times(&v, "failsafe_enter", "guidance");
    assert!(
        hold.iter().any(|t| *t > 61.0 && *t <= 61.8),
        "hold within one frame period: {hold:?}"
    );
    let resume = event_times(&v, "failsafe_exit", "guidance");
    assert!(resume.iter().any(|t| *t > 65.0 && *t < 67.0), "{resume:?}");
    let m = measurements(&out);
    let gaps: Vec<(f64, f64)> = m
        .windows(2)
        .filter(|w| w[1].0 - w[0].0 > 0.85)
        .map(|w| (w[0].0, w[1].0))
        .collect();
    assert_eq!(gaps.len(), 1, "one outage only: {gaps:?}");
    assert!(
        (gaps[0].0 - 60.0).abs() < 1e-6 && gaps[0].1 >= 65.0 && gaps[0].1 < 66.5,
        "{gaps:?}"
    );
}

/// SIGSTOP of control for 3 s: the plant's thruster watchdog and guidance's
/// hold keep the vehicle clear; control rejoins and the lap completes.
#[test]
fn control_stalled_by_sigstop_rejoins() {
    let (v, out) = run_with_fault("stall-ctl", "stall:control@60s+3s");
    // The rejoin is deterministic: the same fault with a CPU hog beside the
    // stack gives the same trajectory to the last digit.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let s = stop.clone();
    let hog = std::thread::spawn(move || {
        while !s.load(std::sync::atomic::Ordering::Relaxed) {
            std::hint::spin_loop();
        }
    });
    let (_, out2) = run_with_fault("stall-ctl-2", "stall:control@60s+3s");
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    hog.join().unwrap();
    let gt = |d: &std::path::Path| std::fs::read_to_string(d.join("ground_truth.csv")).unwrap();
    assert!(gt(&out) == gt(&out2), "stall rejoin not deterministic");
    assert_lap_without_collision(&v);
    assert_eq!(
        event_times(&v, "fault", "control").len(),
        2,
        "stall and its end"
    );
    assert!(
        event_times(&v, "failsafe_enter", "guidance")
            .iter()
            .any(|t| *t > 60.0 && *t < 63.0),
        "{v:?}"
    );
}

/// A second stall soon after the first rejoin, and a kill during a stall:
/// the process rejoins each time (no 30 s barrier timeout) and the lap
/// completes.
#[test]
fn repeated_stall_and_kill_during_stall_rejoin() {
    let (v, _) = run_with_faults(
        "stall-twice",
        &["stall:control@60s+1s", "stall:control@61.5s+1s"],
    );
    assert!(v.laps_completed >= 1, "{v:?}");
    assert_eq!(event_times(&v, "fault", "control").len(), 4, "{v:?}");
    let (v, _) = run_with_faults("stall-kill", &["stall:control@60s+5s", "kill:control@62s"]);
    assert_lap_without_collision(&v);
    assert!(has_event(&v, "restart", "control").is_some(), "{v:?}");
}

/// Dropped frames for 5 s and one corrupted frame later: no measurement in
/// the drop window, one invalid `bad_frame` measurement for the corrupt
/// frame, every other frame measured; the mission completes.
#[test]
fn dropped_and_corrupted_frames_are_survived_and_recorded() {
    let (v, out) = run_with_faults(
        "drop-corrupt",
        &["drop:frames@60s+5s", "corrupt:frames@100s"],
    );
    assert_lap_without_collision(&v);
    let m = measurements(&out);
    assert!(
        m.iter().all(|(t, _, _)| !(60.0..65.0).contains(t)),
        "measured in the drop window"
    );
    assert!(
        m.iter().any(|(t, _, _)| (65.0..66.0).contains(t)),
        "frames resume after the drop"
    );
    let bad: Vec<&(f64, bool, String)> = m.iter().filter(|x| !x.1).collect();
    assert_eq!(bad.len(), 1, "{bad:?}");
    assert!(
        (bad[0].0 - 100.0).abs() < 0.85 && bad[0].2 == "bad_frame",
        "{bad:?}"
    );
    let faults: Vec<&str> = crate::event_texts(&v, "fault");
    assert_eq!(faults.len(), 3, "drop, its end, corrupt: {faults:?}");
}

#[test]
fn malformed_faults_name_the_problem() {
    for (f, want) in [
        ("stall:sonar@60s", "missing +DURATION"),
        ("corrupt:forces@3s", "only frames"),
        ("drop:pressure@3s+1s", "not one of frames"),
        ("kill:plant@3s", "not one of sonar"),
        ("blank:frames@3s", "missing +DURATION"),
        ("saturate:nav@3s+1s", "acts on the sonar's frames"),
        ("melt:frames@3s+1s", "saturate, blank, beams, interference"),
    ] {
        let e = stderr_of_failed(&["mission", "T4", "--fault", f]);
        assert!(e.contains(f) && e.contains(want), "{f}: {e}");
    }
}

/// A blank sonar (no returns) for 2 s: the frames of the pings in the window
/// are measured invalid (`blank`), guidance holds and resumes, the lap
/// completes; the sonar reports the window's first frame and its end; and
/// the run's config.resolved.toml, run again as a scenario, reproduces the
/// faulty run's ground truth byte for byte.
#[test]
fn blank_frames_are_invalid_measurements_and_survived() {
    let (v, out) = run_with_fault("blank", "blank:frames@60s+2s");
    assert_lap_without_collision(&v);
    let m = measurements(&out);
    let bad: Vec<&(f64, bool, String)> = m.iter().filter(|x| !x.1).collect();
    let in_window: Vec<f64> = m
        .iter()
        .filter(|(t, _, _)| (60.0..62.0).contains(t))
        .map(|x| x.0)
        .collect();
    // Pings at 60.0, 60.8 and 61.6 s: each measured, each invalid.
    assert_eq!(in_window.len(), 3, "{in_window:?}");
    assert_eq!(bad.len(), 3, "only the window's frames: {bad:?}");
    assert!(
        bad.iter()
            .all(|(t, _, r)| (60.0..62.0).contains(t) && r == "blank"),
        "{bad:?}"
    );
    assert!(
        m.iter().any(|(t, ok, _)| *ok && (62.0..63.0).contains(t)),
        "valid again after the window"
    );
    let faults: Vec<(f64, &str)> = v
        .events_of("fault", "sonar")
        .map(|e| (e.t_s(), e.text.as_str()))
        .collect();
    let texts: Vec<&str> = faults.iter().map(|f| f.1).collect();
    assert_eq!(
        texts,
        [
            "fault: blank frames 60 s + 2 s",
            "fault end: blank frames 60 s + 2 s"
        ],
        "{faults:?}"
    );
    // The first frame of the window (ping 60.0 s), the first after it (62.4 s).
    assert!((faults[0].0 - 60.0).abs() < 1e-6 && (faults[1].0 - 62.4).abs() < 1e-6);
    let hold = event_times(&v, "failsafe_enter", "guidance");
    assert!(hold.iter().any(|t| *t > 60.0 && *t < 62.0), "{hold:?}");
    let resume = event_times(&v, "failsafe_exit", "guidance");
    assert!(resume.iter().any(|t| *t > 62.0 && *t < 63.5), "{resume:?}");

    // The resolved config carries the fault and reproduces the run.
    let resolved = out.join("config.resolved.toml");
    let text_cfg = std::fs::read_to_string(&resolved).unwrap();
    assert!(text_cfg.contains("kind = \"blank\""), "{text_cfg}");
    let out2 = tmp_dir("blank-again");
    let resolved = resolved.to_string_lossy();
    succeeded(&mut mission(
        &resolved,
        &["--json"],
        &run_name("blank-again"),
        &out2,
    ));
    assert_eq!(
        std::fs::read(out.join("ground_truth.csv")).unwrap(),
        std::fs::read(out2.join("ground_truth.csv")).unwrap(),
        "the resolved config reproduces the faulty run"
    );
}
