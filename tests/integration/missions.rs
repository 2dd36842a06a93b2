//! Thesis scenarios end to end through the real multi-process stack
//! (Section 6.2.2): each completes a lap, keeps clear of the posts, and is no
//! worse than the thesis on every metric the thesis gives for it (Tables
//! 6.4–6.7).
//!
//! The whole-run distance RMSE is mostly the approach transient: it beats
//! the thesis's through guidance's approach profile (beyond the thesis; with
//! the thesis's 0.3 m/s-capped PI, T1 gives 0.985 m against 0.79, see the
//! README).

use crate::{metrics_of, netinspect, run_name, text, tmp_dir};
use netinspect_launcher::metrics::Metrics;

/// Runs a scenario; its ground truth must be the recorded one
/// (`crate::golden`).
fn run(scenario: &str) -> Metrics {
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
    crate::golden::assert_ground_truth(scenario, &out);
    metrics_of(&o)
}

/// The thesis's values for one test; `None` where it gives none.
struct Thesis {
    /// Table 6.7: measured distance d RMSE, m.
    d_rmse_m: f64,
    /// Tables 6.4/6.6/6.7: actual distance RMSE, m.
    d_actual_rmse_m: f64,
    /// Table 6.5: steady-state d_actual error, m (T8: the text of its
    /// section, 0.08 m).
    steady_state_m: f64,
    /// Table 6.4: yaw reference error RMSE, degrees.
    yaw_ref_deg: Option<f64>,
}

fn check(scenario: &str, thesis: Thesis) -> Metrics {
    let v = run(scenario);
    assert!(v.laps_completed >= 1, "{scenario}: no full lap: {v:?}");
    let clearance = v.min_post_clearance_m.unwrap();
    assert!(
        clearance > 1.0,
        "{scenario}: came within {clearance} m of a post"
    );
    let mut limits = vec![
        ("d_rmse_m", v.d_rmse_m, thesis.d_rmse_m),
        ("d_actual_rmse_m", v.d_actual_rmse_m, thesis.d_actual_rmse_m),
        (
            "d_actual_steady_state_m",
            v.d_actual_steady_state_m,
            thesis.steady_state_m,
        ),
    ];
    if let Some(y) = thesis.yaw_ref_deg {
        limits.push(("yaw_ref_error_rmse_deg", v.yaw_ref_error_rmse_deg, y));
    }
    for (key, x, limit) in limits {
        let x = x.unwrap();
        assert!(x <= limit, "{scenario}: {key} {x} > thesis {limit}");
    }
    assert_eq!(
        v.detections_total, v.detections_valid,
        "{scenario}: invalid detections: {v:?}"
    );
    v
}

#[test]
fn t1() {
    check(
        "T1",
        Thesis {
            d_rmse_m: 0.85,
            d_actual_rmse_m: 0.79,
            steady_state_m: 0.03,
            yaw_ref_deg: Some(1.96),
        },
    );
}
#[test]
fn t2() {
    check(
        "T2",
        Thesis {
            d_rmse_m: 0.89,
            d_actual_rmse_m: 0.83,
            steady_state_m: 0.04,
            yaw_ref_deg: Some(2.21),
        },
    );
}
#[test]
fn t3() {
    check(
        "T3",
        Thesis {
            d_rmse_m: 1.35,
            d_actual_rmse_m: 1.25,
            steady_state_m: 0.09,
            yaw_ref_deg: Some(2.50),
        },
    );
}
#[test]
fn t4() {
    check(
        "T4",
        Thesis {
            d_rmse_m: 0.41,
            d_actual_rmse_m: 0.36,
            steady_state_m: 0.04,
            yaw_ref_deg: Some(1.60),
        },
    );
}
#[test]
fn t5() {
    check(
        "T5",
        Thesis {
            d_rmse_m: 0.62,
            d_actual_rmse_m: 0.55,
            steady_state_m: 0.05,
            yaw_ref_deg: Some(1.13),
        },
    );
}
#[test]
fn t6() {
    check(
        "T6",
        Thesis {
            d_rmse_m: 0.65,
            d_actual_rmse_m: 0.57,
            steady_state_m: 0.08,
            yaw_ref_deg: Some(1.76),
        },
    );
}
// T8 (current (0, 0.1) m/s, gains of Table 6.2), Table 6.6: surge and sway
// RMSE no worse than the thesis's 0.02 and 0.04 m/s (the current observer
// and the sway ramp do it; without them sway was 0.071 m/s).
#[test]
fn t8() {
    let v = check(
        "T8",
        Thesis {
            d_rmse_m: 0.63,
            d_actual_rmse_m: 0.55,
            steady_state_m: 0.08,
            yaw_ref_deg: None,
        },
    );
    for (key, x, thesis) in [
        ("surge_rmse_mps", v.surge_rmse_mps, 0.02),
        ("sway_rmse_mps", v.sway_rmse_mps, 0.04),
    ] {
        let x = x.unwrap();
        assert!(x <= thesis, "T8: {key} {x} > thesis {thesis}");
    }
}

// T7 (four laps at four depths), T9, the open-loop steps and the smoke
// scenario: their ground truth is the recorded one.
#[test]
fn t7_t9_steps_smoke_ground_truth() {
    for s in ["T7", "T9", "steps", "smoke"] {
        run(s);
    }
}
