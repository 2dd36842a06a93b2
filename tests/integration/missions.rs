//! Thesis scenarios end to end through the real multi-process stack
//! (Section 6.2.2): each completes a lap, keeps clear of the posts, and is no
//! worse than the thesis on every metric the thesis gives for it (Tables
//! 6.4–6.7, from `netinspect_tools::thesis`, the numbers `compare` prints).
//!
//! The whole-run distance RMSE is mostly the approach transient: it beats
//! the thesis's through guidance's approach profile (beyond the thesis; with
//! the thesis's 0.3 m/s-capped PI, T1 gives 0.985 m against 0.79, see the
//! README).

use crate::{metrics_of, netinspect, run_name, text, tmp_dir};
use netinspect_launcher::metrics::Metrics;
use netinspect_tools::thesis;

/// Runs a scenario; its ground truth must be the recorded one
/// (`crate::golden`).
fn run(scenario: &str) -> Metrics {
    run_args(scenario, &[], scenario, "")
}

/// Runs `scenario` with `args`; its ground truth must be the one recorded
/// under `golden_name`. `tag` tells apart two tests of the same golden run.
pub fn run_args(scenario: &str, args: &[&str], golden_name: &str, tag: &str) -> Metrics {
    let name = format!("{}{tag}", golden_name.replace('@', "-"));
    let out = tmp_dir(&format!("mission-{name}"));
    let o = netinspect()
        .args([
            "mission",
            scenario,
            "--json",
            "--run",
            &run_name(&format!("m{name}")),
        ])
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    crate::golden::assert_ground_truth(golden_name, &out);
    metrics_of(&o)
}

/// A thesis test: it completes a lap, keeps clear of the posts, has no
/// invalid detection, is no worse than the thesis on every metric the thesis
/// gives for it (`netinspect_tools::thesis`) and reaches the beyond-thesis
/// goals set on it.
fn check(scenario: &str) -> Metrics {
    check_metrics(scenario, &run(scenario))
}

/// [`check`] of a run's metrics.
pub fn check_metrics(scenario: &str, v: &Metrics) -> Metrics {
    let v = v.clone();
    assert!(v.laps_completed >= 1, "{scenario}: no full lap: {v:?}");
    let clearance = v.min_post_clearance_m.unwrap();
    assert!(
        clearance > 1.0,
        "{scenario}: came within {clearance} m of a post"
    );
    let thesis = thesis::reference(scenario).unwrap();
    for (metric, limit) in thesis.given() {
        let key = metric.key();
        let x = metric
            .of(&v)
            .unwrap_or_else(|| panic!("{scenario}: no {key}"));
        assert!(x <= limit, "{scenario}: {key} {x} > thesis {limit}");
    }
    assert_goals(scenario, &v);
    assert_eq!(
        v.detections_total, v.detections_valid,
        "{scenario}: invalid detections: {v:?}"
    );
    v
}

/// The beyond-thesis goals of `compare` for one test are reached.
fn assert_goals(scenario: &str, v: &Metrics) {
    for g in thesis::goals_of(scenario) {
        let x = g.metric.of(v);
        assert!(
            x.is_some_and(|x| g.reached_by(x)),
            "{}: {:?} (goal limit {})",
            g.text,
            x,
            g.limit
        );
    }
}

#[test]
fn t1() {
    check("T1");
}
#[test]
fn t2() {
    check("T2");
}
#[test]
fn t3() {
    check("T3");
}
#[test]
fn t4() {
    check("T4");
}
#[test]
fn t5() {
    check("T5");
}
#[test]
fn t6() {
    check("T6");
}
// T8 (current (0, 0.1) m/s, gains of Table 6.2), Table 6.6: surge and sway
// RMSE no worse than the thesis's 0.02 and 0.04 m/s (the current observer
// and the sway ramp do it; without them sway was 0.071 m/s).
#[test]
fn t8() {
    check("T8");
}

// T7 (four laps at four depths), T9, the open-loop steps and the smoke
// scenario: their ground truth is the recorded one; T7 completes its four
// laps (a beyond-thesis goal).
#[test]
fn t7_t9_steps_smoke_ground_truth() {
    for s in ["T7", "T9", "steps", "smoke"] {
        let v = run(s);
        assert_goals(s, &v);
    }
}

/// Runs `scenario` with `set`; its ground truth must be the one recorded
/// under `golden_name`.
fn run_with(scenario: &str, set: &[&str], golden_name: &str) -> Metrics {
    let out = tmp_dir(&format!("mission-{}", golden_name.replace('@', "-")));
    let mut cmd = netinspect();
    cmd.args([
        "mission",
        scenario,
        "--json",
        "--run",
        &run_name(&format!("m{scenario}")),
    ]);
    for s in set {
        cmd.args(["--set", s]);
    }
    let o = cmd.arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    crate::golden::assert_ground_truth(golden_name, &out);
    metrics_of(&o)
}

// The realistic scenarios (issue 15) run end to end through the real stack
// with their recorded ground truth (R3 and pen50 shortened to 150 s): the
// world, its faults and the closed loop are deterministic. R1 and R2
// complete their lap with the steady-state distance error (to the posts as
// they lean in R2's current) within 0.05 m, more than 1.5 m from every post,
// and guidance used no valid measurement whose centre was more than 0.5 m
// wrong (issue 16: the cage track's gate); on pen50 (no posts) the detector
// follows the net wall (issue 17): every ping valid, the distance held
// within 0.05 m after the approach.
#[test]
fn realistic_scenarios_run_end_to_end() {
    let posts_ok = |s: &str, v: &Metrics| {
        let clearance = v.min_post_clearance_m.unwrap_or(0.0);
        assert!(clearance > 1.5, "{s}: within {clearance} m of a post");
        assert!(v.track.enabled, "{s}: no cage track");
        assert_eq!(
            v.track.wrong_used, 0,
            "{s}: wrong measurements used: {:?}",
            v.track
        );
    };
    for s in ["R1", "R2"] {
        let v = run_with(s, &[], s);
        assert!(v.laps_completed >= 1, "{s}: {v:?}");
        assert!(v.detections_total > 100, "{s}: {v:?}");
        let ss = v.d_actual_steady_state_m.unwrap_or(f64::INFINITY);
        assert!(ss <= 0.05, "{s}: steady-state distance error {ss} m");
        posts_ok(s, &v);
    }
    for s in ["R3", "pen50"] {
        let v = run_with(s, &["mission.max_duration_s=150"], &format!("{s}@150s"));
        assert!(v.detections_total > 100, "{s}: {v:?}");
        if s == "R3" {
            posts_ok(s, &v);
        }
        if s == "pen50" {
            assert!(
                v.detections_valid * 100 >= v.detections_total * 95,
                "net wall found in under 95 % of the pings: {v:?}"
            );
            let ss = v.d_actual_steady_state_m.unwrap_or(f64::INFINITY);
            assert!(ss <= 0.05, "distance after the approach: RMS {ss} m");
            // The camera's coverage grid of the 15 m wall (1° × 0.25 m), and
            // some of it seen in 130 s along the net.
            let c = &v.coverage;
            assert_eq!((c.azimuth_cells, c.depth_cells), (360, 60), "{c:?}");
            assert!(c.coverage_pct > 1.0 && c.coverage_pct < 10.0, "{c:?}");
        }
    }
}

/// Runs `scenario` with `set` (no golden ground truth).
fn run_set(scenario: &str, set: &[&str], tag: &str) -> Metrics {
    let out = tmp_dir(&format!("mission-{scenario}-{tag}"));
    let mut cmd = netinspect();
    cmd.args(["mission", scenario, "--json", "--run", &run_name(tag)]);
    for s in set {
        cmd.args(["--set", s]);
    }
    let o = cmd.arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&out);
    metrics_of(&o)
}

// Issue 16 item 6: the posts are remembered around the tracked centre and
// guidance keeps `guidance.post_clearance_m` from every one. T1 asked to
// circle 1.0 m from the post circle (0.85 m from a post's face): without
// the clearance the vehicle comes within 0.4 m of a post and completes no
// lap; with 1.5 m it keeps more than 1.45 m and completes its lap.
#[test]
fn guidance_keeps_clear_of_the_remembered_posts() {
    let near = "guidance.desired_distance_m=1.0";
    let off = run_set("T1", &[near, "guidance.post_clearance_m=0"], "clear-off");
    let on = run_set("T1", &[near, "guidance.post_clearance_m=1.5"], "clear-on");
    let (c_off, c_on) = (
        off.min_post_clearance_m.unwrap(),
        on.min_post_clearance_m.unwrap(),
    );
    assert!(c_off < 1.0, "without the clearance: {c_off} m");
    assert!(c_on > 1.45, "with 1.5 m of clearance: {c_on} m");
    assert!(on.laps_completed >= 1, "{on:?}");
    assert!(
        on.events
            .iter()
            .any(|e| e.text.contains("keeping clear of a post")),
        "{:?}",
        on.events
    );
}

// Issue 16 item 6: the posts are remembered one by one, on the lattice the
// sonar sees, not on the map's layout. T1 with the pen turned by half the
// posts' spacing (9°) against the map: the map's layout puts every post in
// a gap, 1.0 m along the circle from the true one; the lattice guidance
// remembers stands within 0.25 m of the true posts (RMS over the run), and
// guidance keeps clear of them.
#[test]
fn the_remembered_posts_follow_the_lattice_the_sonar_sees_not_the_map() {
    let v = run_set(
        "T1",
        &[
            "scene.map_post_rotation_deg=9",
            "guidance.desired_distance_m=1.0",
        ],
        "posts-turned",
    );
    let map_error_m = 6.4 * 9f64.to_radians();
    let rms = v.track.post_lattice_rmse_m.unwrap();
    assert!(
        rms < 0.25 && rms < map_error_m / 4.0,
        "remembered posts {rms} m from the true ones (the map's {map_error_m} m)"
    );
    let c = v.min_post_clearance_m.unwrap();
    assert!(c > 1.45, "within {c} m of a post");
    assert!(v.laps_completed >= 1, "{v:?}");
}

// Issue 34: `guidance.on_plan_done = "return"`. After T1's lap the stack
// goes back to where it acquired the cage (by the sonar and the compass:
// its bearing from the centre and its distance to the net), around the cage
// the short way at the inspection distance and out along the line from the
// centre, and ends there. The inspection is scored up to the return: its
// figures are the plain T1's.
#[test]
fn t1_may_end_where_it_started() {
    let out = tmp_dir("mission-T1-return");
    let o = netinspect()
        .args(["mission", "T1", "--json", "--run", &run_name("t1-return")])
        .args(["--set", "guidance.on_plan_done=return"])
        .args(["--set", "mission.max_duration_s=700"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let back = metrics_of(&o);
    let legs: Vec<&str> = crate::event_texts(&back, "return");
    assert_eq!(
        legs,
        [
            "guidance: return: around the cage to the start's bearing",
            "guidance: return: out to the start's distance",
            "guidance: return: to the start's depth",
            "guidance: return: at the start"
        ]
    );
    let truth = crate::csv_rows(&out.join("ground_truth.csv"));
    let xy = |r: &std::collections::BTreeMap<String, String>| {
        let f = |k: &str| r[k].parse::<f64>().unwrap();
        (f("x_m"), f("y_m"), f("z_m"))
    };
    let (x0, y0, z0) = xy(&truth[0]);
    let (x1, y1, z1) = xy(truth.last().unwrap());
    let miss_m = (x1 - x0).hypot(y1 - y0);
    eprintln!(
        "T1 return: ended {miss_m:.2} m from the start, {:.2} m deep (started at {z0:.2}), \
         {:.1} s, closest to the net {:.2} m, to a post {:.2} m",
        z1,
        back.sim_time_s,
        back.min_d_actual_m.unwrap(),
        back.min_post_clearance_m.unwrap()
    );
    assert!(miss_m < 0.5, "ended {miss_m} m from the start");
    assert!((z1 - z0).abs() < 0.2, "at {z1} m, started at {z0} m");
    assert!(back.min_post_clearance_m.unwrap() > 1.0, "{back:?}");
    let plain = run_args("T1", &[], "T1", "-beside-return");
    for (what, a, b) in [
        (
            "d_actual_steady_state_m",
            back.d_actual_steady_state_m.unwrap(),
            plain.d_actual_steady_state_m.unwrap(),
        ),
        ("d_rmse_m", back.d_rmse_m.unwrap(), plain.d_rmse_m.unwrap()),
        (
            "yaw_to_normal_rmse_deg",
            back.yaw_to_normal_rmse_deg.unwrap(),
            plain.yaw_to_normal_rmse_deg.unwrap(),
        ),
    ] {
        assert!(
            (a - b).abs() <= 0.02 * b.abs() + 1e-9,
            "{what}: {a} with the return, {b} without"
        );
    }
    assert_eq!(back.laps_completed, plain.laps_completed);
}
