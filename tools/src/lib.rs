//! The `netinspect` command-line tools: mission launcher and recorder,
//! offline detection and rendering, benchmarks, config checks, ABI dump.

pub mod abi;
pub mod accuracy;
pub mod bench;
pub mod cli;
pub mod footprint;
pub mod json;
pub mod latency;
pub mod launcher;
pub mod metrics;
pub mod offline;
pub mod record;
pub mod report;

/// Human summary of a mission's metrics.
pub fn metrics_summary(v: &serde_json::Value) -> String {
    let f = |k: &str| match v[k].as_f64() {
        Some(x) => format!("{x:.3}"),
        None => "-".to_string(),
    };
    let scenario = v["scenario"].as_str().unwrap_or("?");
    let thesis = metrics::thesis_values(scenario);
    let t = |i: usize| match thesis.and_then(|t| t[i]) {
        Some(x) => format!("{x:.2}"),
        None => "-".to_string(),
    };
    let mut s = format!(
        "mission {scenario}: {} s simulated in {} s wall ({}x real time), out {}\n",
        f("sim_time_s"),
        f("wall_time_s"),
        f("speedup_over_realtime"),
        v["out"].as_str().unwrap_or("-")
    );
    s.push_str(&format!(
        "{:<34} {:>10} {:>10}\n",
        "metric", "this run", "thesis"
    ));
    for (k, i) in [
        ("d_rmse_m", 0),
        ("d_actual_rmse_m", 1),
        ("d_actual_steady_state_m", 2),
        ("yaw_ref_error_rmse_deg", 3),
        ("surge_rmse_mps", 4),
        ("sway_rmse_mps", 5),
    ] {
        s.push_str(&format!("{k:<34} {:>10} {:>10}\n", f(k), t(i)));
    }
    for k in [
        "laps_completed",
        "min_post_clearance_m",
        "detections_total",
        "detections_valid",
        "center_within_0_5m_pct",
        "deadline_misses",
        "exec_overruns_wall",
        "failsafe_entries",
    ] {
        let x = &v[k];
        let txt = if let Some(u) = x.as_u64() {
            u.to_string()
        } else {
            f(k)
        };
        s.push_str(&format!("{k:<34} {txt:>10}\n"));
    }
    let fp = &v["footprint"];
    if let (Some(cpu), Some(pss)) = (
        fp["total_cpu_pct_of_one_core"].as_f64(),
        fp["total_pss_max_mb"].as_f64(),
    ) {
        s.push_str(&format!(
            "{:<34} {cpu:>10.2}\n{:<34} {pss:>10.1}\n",
            "stack_cpu_pct_of_one_core", "stack_pss_max_mb"
        ));
    }
    s
}
