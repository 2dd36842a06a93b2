//! `netinspect compare`: the runs of T1-T9 beside Tables 6.4-6.7 of the
//! thesis, plus the beyond-thesis goals.

use crate::thesis::{self, Metric, TESTS};
use anyhow::{bail, Result};
use netinspect_launcher::metrics::Metrics;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

fn cell(test: &str, metric: Metric, runs: &BTreeMap<String, Metrics>) -> Value {
    json!({
        "thesis": metric.thesis(test),
        "run": runs.get(test).and_then(|m| metric.of(m)),
    })
}

fn table(title: &str, tests: &[&str], cols: &[Metric], runs: &BTreeMap<String, Metrics>) -> Value {
    let rows: Vec<Value> = tests
        .iter()
        .map(|t| {
            let mut o = serde_json::Map::new();
            o.insert("test".into(), json!(t));
            for c in cols {
                o.insert(c.key().into(), cell(t, *c, runs));
            }
            Value::Object(o)
        })
        .collect();
    json!({"title": title, "rows": rows})
}

/// Reads the runs, runs the missing T1..T9 when asked, and builds Tables
/// 6.4-6.7 beside the project's values plus the beyond-thesis goals.
pub fn compare(dirs: &[PathBuf], run_missing: bool) -> Result<Value> {
    let mut runs: BTreeMap<String, Metrics> = BTreeMap::new();
    let mut sources: BTreeMap<String, String> = BTreeMap::new();
    for d in dirs {
        let p = d.join("metrics.json");
        let m = Metrics::read(&p)?;
        if m.scenario.is_empty() {
            bail!("{}: no scenario", p.display());
        }
        sources.insert(m.scenario.clone(), d.display().to_string());
        runs.insert(m.scenario.clone(), m);
    }
    if run_missing {
        for t in TESTS {
            if runs.contains_key(t) {
                continue;
            }
            tracing::info!("compare: running missing test {t}");
            let opts = netinspect_launcher::MissionOptions {
                scenario: t.to_string(),
                run: None,
                out: None,
                seed: None,
                set: Vec::new(),
                realtime: false,
                progress: false,
                processes: shared_types::ProcessId::STACK.to_vec(),
                faults: Vec::new(),
                report: Some(super::write_report),
            };
            let o = netinspect_launcher::run_mission(&opts)?;
            sources.insert(t.to_string(), o.out.display().to_string());
            runs.insert(t.to_string(), o.metrics);
        }
    }
    let t16 = &TESTS[..6];
    let tables = json!({
        "6.4": table("Table 6.4: RMSE values, T1-T6", t16,
            &[Metric::DActualRmse, Metric::YawRefErrorRmse], &runs),
        "6.5": table("Table 6.5: distance steady-state error, T1-T6", t16,
            &[Metric::DActualSteadyState], &runs),
        "6.6": table("Table 6.6: RMSE, T8-T9 (with current)", &["T8", "T9"],
            &[Metric::DActualRmse, Metric::SurgeRmse, Metric::SwayRmse], &runs),
        "6.7": table("Table 6.7: RMSE of the measured and actual distance", &TESTS,
            &[Metric::DRmse, Metric::DActualRmse], &runs),
    });
    let realistic = realistic_table(&runs);
    let goals: Vec<Value> = thesis::goals()
        .into_iter()
        .map(|g| {
            let value = runs.get(g.test).and_then(|m| g.metric.of(m));
            let reached = value.map(|v| g.reached_by(v));
            json!({"goal": g.text, "test": g.test, "metric": g.metric.key(),
                "limit": g.limit, "value": value, "reached": reached})
        })
        .collect();
    Ok(json!({"tables": tables, "realistic": realistic, "goals": goals, "runs": sources}))
}

/// The realistic scenarios (R1–R3, pen50; issue 15) that were given: no
/// thesis numbers, the run's metrics and how many detections were valid.
fn realistic_table(runs: &BTreeMap<String, Metrics>) -> Value {
    let rows: Vec<Value> = thesis::REALISTIC
        .iter()
        .filter_map(|t| runs.get(*t).map(|m| (t, m)))
        .map(|(t, m)| {
            let valid_pct = if m.detections_total > 0 {
                Some(100.0 * m.detections_valid as f64 / m.detections_total as f64)
            } else {
                None
            };
            json!({
                "test": t,
                "d_actual_rmse_m": Metric::DActualRmse.of(m),
                "d_actual_steady_state_m": Metric::DActualSteadyState.of(m),
                "d_rmse_m": Metric::DRmse.of(m),
                "yaw_ref_error_rmse_deg": Metric::YawRefErrorRmse.of(m),
                "laps_completed": m.laps_completed,
                "detections_valid_pct": valid_pct,
                "min_post_clearance_m": m.min_post_clearance_m,
            })
        })
        .collect();
    json!({"title": "Realistic scenarios (no thesis numbers)", "rows": rows})
}

/// Human text of [`compare`]'s result.
pub fn compare_summary(v: &Value) -> String {
    let mut s = String::new();
    let num = |x: &Value| match x.as_f64() {
        Some(f) => format!("{f:.3}"),
        None => "-".into(),
    };
    for id in ["6.4", "6.5", "6.6", "6.7"] {
        let t = &v["tables"][id];
        let _ = writeln!(s, "{}", t["title"].as_str().unwrap_or(id));
        let Some(rows) = t["rows"].as_array() else {
            continue;
        };
        let keys: Vec<String> = rows
            .first()
            .and_then(|r| r.as_object())
            .map(|o| o.keys().filter(|k| *k != "test").cloned().collect())
            .unwrap_or_default();
        let _ = write!(s, "  {:<5}", "test");
        for k in &keys {
            let _ = write!(s, " {:>24}", format!("{k} thesis/run"));
        }
        let _ = writeln!(s);
        for r in rows {
            let _ = write!(s, "  {:<5}", r["test"].as_str().unwrap_or("?"));
            for k in &keys {
                let c = &r[k.as_str()];
                let _ = write!(
                    s,
                    " {:>24}",
                    format!("{} / {}", num(&c["thesis"]), num(&c["run"]))
                );
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(s);
    }
    if let Some(rows) = v["realistic"]["rows"].as_array().filter(|r| !r.is_empty()) {
        let _ = writeln!(
            s,
            "{}",
            v["realistic"]["title"].as_str().unwrap_or("Realistic")
        );
        let cols = [
            "d_actual_rmse_m",
            "d_actual_steady_state_m",
            "d_rmse_m",
            "yaw_ref_error_rmse_deg",
            "laps_completed",
            "detections_valid_pct",
            "min_post_clearance_m",
        ];
        let _ = write!(s, "  {:<6}", "test");
        for c in cols {
            let _ = write!(s, " {c:>24}");
        }
        let _ = writeln!(s);
        for r in rows {
            let _ = write!(s, "  {:<6}", r["test"].as_str().unwrap_or("?"));
            for c in cols {
                let _ = write!(s, " {:>24}", num(&r[c]));
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "Beyond-thesis goals");
    if let Some(goals) = v["goals"].as_array() {
        for g in goals {
            let state = match g["reached"].as_bool() {
                Some(true) => "reached",
                Some(false) => "not reached",
                None => "no run",
            };
            let _ = writeln!(
                s,
                "  {:<46} {:>10}  {}",
                g["goal"].as_str().unwrap_or("?"),
                num(&g["value"]),
                state
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::tests::synthetic_run;

    #[test]
    fn compare_of_a_synthetic_run() {
        let t1 = std::env::temp_dir().join(format!("netinspect-cmp-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&t1);
        synthetic_run(&t1, "T1");
        let v = compare(std::slice::from_ref(&t1), false).unwrap();
        let row = &v["tables"]["6.4"]["rows"][0];
        assert_eq!(row["test"], "T1");
        assert_eq!(row["d_actual_rmse_m"]["thesis"], 0.79);
        assert_eq!(row["d_actual_rmse_m"]["run"], 0.8);
        let goals = v["goals"].as_array().unwrap();
        let g = goals
            .iter()
            .find(|g| g["test"] == "T1" && g["metric"] == "yaw_ref_error_rmse_deg")
            .unwrap();
        assert_eq!(g["reached"], false);
        let g7 = goals.iter().find(|g| g["test"] == "T7").unwrap();
        assert!(g7["reached"].is_null());
        let txt = compare_summary(&v);
        assert!(txt.contains("Table 6.7"));
        assert!(txt.contains("not reached"));
        let _ = std::fs::remove_dir_all(&t1);
    }

    #[test]
    fn realistic_runs_are_listed_without_thesis_numbers() {
        let base = std::env::temp_dir().join(format!("netinspect-cmp-r-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let (r1, pen) = (base.join("R1"), base.join("pen50"));
        synthetic_run(&r1, "R1");
        synthetic_run(&pen, "pen50");
        let v = compare(&[r1, pen], false).unwrap();
        let rows = v["realistic"]["rows"].as_array().unwrap();
        let tests: Vec<&str> = rows.iter().filter_map(|r| r["test"].as_str()).collect();
        assert_eq!(tests, ["R1", "pen50"], "in the order of thesis::REALISTIC");
        assert_eq!(rows[0]["d_actual_rmse_m"], 0.8);
        let pct = rows[0]["detections_valid_pct"].as_f64().unwrap();
        assert!((pct - 200.0 / 3.0).abs() < 1e-9, "{pct}");
        // Not in the thesis's tables.
        assert!(v["tables"]["6.7"]["rows"]
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r["test"] != "R1"));
        let txt = compare_summary(&v);
        assert!(
            txt.contains("Realistic scenarios") && txt.contains("pen50"),
            "{txt}"
        );
        let _ = std::fs::remove_dir_all(&base);
    }
}
