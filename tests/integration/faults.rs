//! Supervision: a process killed with SIGKILL in the middle of a mission is
//! taken out of the lockstep barrier, restarted, and rejoins; guidance (or
//! the plant's thruster watchdog) holds meanwhile; the lap completes.

use crate::{netinspect, run_name, text, tmp_dir};

fn run_with_fault(name: &str, fault: &str) -> (serde_json::Value, std::path::PathBuf) {
    let out = tmp_dir(name);
    let o = netinspect()
        .args([
            "mission",
            "T4",
            "--json",
            "--fault",
            fault,
            "--run",
            &run_name(name),
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    (
        serde_json::from_slice(&o.stdout).unwrap_or_else(|_| panic!("{}", text(&o))),
        out,
    )
}

fn has_event(v: &serde_json::Value, code: &str, process: &str) -> Option<f64> {
    v["events"].as_array().unwrap().iter().find_map(|e| {
        (e["code"] == code && e["process"] == process)
            .then(|| e["header"]["stamp_ns"].as_f64().unwrap() * 1e-9)
    })
}

#[test]
fn detector_killed_mid_mission_is_restarted_and_guidance_holds() {
    let (v, out) = run_with_fault("kill-det", "kill:detector@60s");
    assert!(v["laps_completed"].as_u64().unwrap() >= 1, "{v}");
    assert!(v["min_post_clearance_m"].as_f64().unwrap() > 1.0, "{v}");
    assert!(has_event(&v, "fault", "detector").is_some(), "{v}");
    assert!(has_event(&v, "restart", "detector").is_some(), "{v}");
    let hold = has_event(&v, "failsafe_enter", "guidance").expect("guidance must hold");
    // The measurement due at 60.0 s (+0.2 s latency) is missing; the hold
    // comes within one frame period of it.
    assert!(hold > 60.0 && hold <= 61.2, "hold at {hold} s");
    assert!(
        has_event(&v, "failsafe_exit", "guidance").is_some(),
        "measurements resume: {v}"
    );
    // The recording shows the outage and nothing lost outside it: pings are
    // 0.8 s apart except one gap around the kill.
    let meas = std::fs::read_to_string(out.join("measurements.csv")).unwrap();
    let t: Vec<f64> = meas
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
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
    assert!(v["laps_completed"].as_u64().unwrap() >= 1, "{v}");
    assert!(v["min_post_clearance_m"].as_f64().unwrap() > 1.0, "{v}");
    assert!(has_event(&v, "restart", "control").is_some(), "{v}");
}

#[test]
fn unknown_fault_is_a_clear_error() {
    let o = netinspect()
        .args(["mission", "T4", "--fault", "melt:detector@3s"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("melt:detector@3s"), "{}", text(&o));
}
