//! Thesis scenarios end to end through the real multi-process stack
//! (Section 6.2.2): each completes a lap, keeps clear of the posts, and beats
//! the thesis on the metrics that do not depend on how long the test ran.
//!
//! The thesis's whole-run distance RMSE (Tables 6.4, 6.7) averages the
//! approach transient over a test length the thesis does not give; it is
//! reported by `netinspect compare`, not asserted here.

use crate::{netinspect, run_name, text, tmp_dir};

fn run(scenario: &str) -> serde_json::Value {
    let out = tmp_dir(&format!("mission-{scenario}"));
    let o = netinspect()
        .args([
            "mission",
            scenario,
            "--json",
            "--run",
            &run_name(&format!("m{scenario}")),
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|_| panic!("{}", text(&o)))
}

fn check(scenario: &str, steady_max_m: f64, yaw_ref_max_deg: Option<f64>) -> serde_json::Value {
    let v = run(scenario);
    assert!(
        v["laps_completed"].as_u64().unwrap() >= 1,
        "{scenario}: no full lap: {v}"
    );
    let clearance = v["min_post_clearance_m"].as_f64().unwrap();
    assert!(
        clearance > 1.0,
        "{scenario}: came within {clearance} m of a post"
    );
    let ss = v["d_actual_steady_state_m"].as_f64().unwrap();
    assert!(
        ss <= steady_max_m,
        "{scenario}: steady-state {ss} m > thesis {steady_max_m} m"
    );
    if let Some(y) = yaw_ref_max_deg {
        let e = v["yaw_ref_error_rmse_deg"].as_f64().unwrap();
        assert!(e <= y, "{scenario}: yaw reference error {e}° > thesis {y}°");
    }
    assert_eq!(
        v["detections_total"], v["detections_valid"],
        "{scenario}: invalid detections: {v}"
    );
    v
}

// Thesis Tables 6.4 and 6.5.
#[test]
fn t1() {
    check("T1", 0.03, Some(1.96));
}
#[test]
fn t2() {
    check("T2", 0.04, Some(2.21));
}
#[test]
fn t3() {
    check("T3", 0.09, Some(2.50));
}
#[test]
fn t4() {
    check("T4", 0.04, Some(1.60));
}
#[test]
fn t5() {
    check("T5", 0.05, Some(1.13));
}
#[test]
fn t6() {
    check("T6", 0.08, Some(1.76));
}
// T8 (current (0, 0.1) m/s, gains of Table 6.2), Table 6.6: surge and sway
// RMSE no worse than the thesis's 0.02 and 0.04 m/s (the current observer
// and the sway ramp do it; without them sway was 0.071 m/s).
#[test]
fn t8() {
    let v = check("T8", 0.08, None);
    for (key, thesis) in [("surge_rmse_mps", 0.02), ("sway_rmse_mps", 0.04)] {
        let x = v[key].as_f64().unwrap();
        assert!(x <= thesis, "T8: {key} {x} > thesis {thesis}");
    }
}
