//! `netinspect compare`: the runs of T1-T9 beside Tables 6.4-6.7 of the
//! thesis, plus the beyond-thesis goals.

use crate::thesis::{self, Metric, TESTS};
use anyhow::{bail, Result};
use netinspect_launcher::metrics::Metrics;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

/// The result of [`compare`]: what `--json` prints ([`Comparison::to_json`])
/// and [`compare_summary`] writes as text.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Tables 6.4-6.7, by number (`"6.4"` …).
    pub tables: BTreeMap<String, Table>,
    /// The realistic scenarios given.
    pub realistic: Realistic,
    /// The beyond-thesis goals.
    pub goals: Vec<GoalRow>,
    /// The run folder of each test.
    pub runs: BTreeMap<String, String>,
}

impl Comparison {
    /// The JSON object (serde_json's map: keys sorted, at every level).
    pub fn to_json(&self) -> Value {
        // Numbers, strings and maps with string keys cannot fail.
        serde_json::to_value(self).unwrap_or_default()
    }
}

/// One of the thesis's tables beside the runs.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// Its title.
    pub title: String,
    /// One row per test.
    pub rows: Vec<Row>,
}

/// One test's row: a cell per metric, by the metric's key.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The test.
    pub test: String,
    /// The cells, by [`Metric::key`].
    #[serde(flatten)]
    pub cells: BTreeMap<String, Cell>,
}

/// The thesis's value and the run's.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// The thesis's value, if it gives one.
    pub thesis: Option<f64>,
    /// The run's, if there is a run.
    pub run: Option<f64>,
}

/// The realistic scenarios (R1–R3, pen50; issue 15) that were given.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Realistic {
    /// Its title.
    pub title: String,
    /// One row per scenario given, in the order of `thesis::REALISTIC`.
    pub rows: Vec<RealisticRow>,
}

/// One realistic scenario's metrics (no thesis numbers).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RealisticRow {
    /// The scenario.
    pub test: String,
    /// RMSE of d_actual, m.
    pub d_actual_rmse_m: Option<f64>,
    /// Steady-state error of d_actual, m.
    pub d_actual_steady_state_m: Option<f64>,
    /// RMSE of the measured distance, m.
    pub d_rmse_m: Option<f64>,
    /// RMSE of ψ_d − ψ_ideal, degrees.
    pub yaw_ref_error_rmse_deg: Option<f64>,
    /// Laps completed.
    pub laps_completed: u32,
    /// Share of the detector's outputs that were valid, %.
    pub detections_valid_pct: Option<f64>,
    /// Least clearance to a post, m.
    pub min_post_clearance_m: Option<f64>,
}

/// One beyond-thesis goal and the run's value.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalRow {
    /// What the goal says.
    pub goal: String,
    /// Its test.
    pub test: String,
    /// Its metric's key.
    pub metric: String,
    /// The bound.
    pub limit: f64,
    /// The run's value (None without a run).
    pub value: Option<f64>,
    /// Whether the run reached it (None without a run).
    pub reached: Option<bool>,
}

fn table(title: &str, tests: &[&str], cols: &[Metric], runs: &BTreeMap<String, Metrics>) -> Table {
    let rows = tests
        .iter()
        .map(|t| Row {
            test: t.to_string(),
            cells: cols
                .iter()
                .map(|c| {
                    let cell = Cell {
                        thesis: c.thesis(t),
                        run: runs.get(*t).and_then(|m| c.of(m)),
                    };
                    (c.key().to_string(), cell)
                })
                .collect(),
        })
        .collect();
    Table {
        title: title.to_string(),
        rows,
    }
}

/// Reads the runs, runs the missing T1..T9 when asked, and builds Tables
/// 6.4-6.7 beside the project's values plus the beyond-thesis goals.
pub fn compare(dirs: &[PathBuf], run_missing: bool) -> Result<Comparison> {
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
    let tables = [
        (
            "6.4",
            table(
                "Table 6.4: RMSE values, T1-T6",
                t16,
                &[Metric::DActualRmse, Metric::YawRefErrorRmse],
                &runs,
            ),
        ),
        (
            "6.5",
            table(
                "Table 6.5: distance steady-state error, T1-T6",
                t16,
                &[Metric::DActualSteadyState],
                &runs,
            ),
        ),
        (
            "6.6",
            table(
                "Table 6.6: RMSE, T8-T9 (with current)",
                &["T8", "T9"],
                &[Metric::DActualRmse, Metric::SurgeRmse, Metric::SwayRmse],
                &runs,
            ),
        ),
        (
            "6.7",
            table(
                "Table 6.7: RMSE of the measured and actual distance",
                &TESTS,
                &[Metric::DRmse, Metric::DActualRmse],
                &runs,
            ),
        ),
    ]
    .into_iter()
    .map(|(k, t)| (k.to_string(), t))
    .collect();
    let realistic = realistic_table(&runs);
    let goals = thesis::goals()
        .into_iter()
        .map(|g| {
            let value = runs.get(g.test).and_then(|m| g.metric.of(m));
            GoalRow {
                reached: value.map(|v| g.reached_by(v)),
                goal: g.text,
                test: g.test.to_string(),
                metric: g.metric.key().to_string(),
                limit: g.limit,
                value,
            }
        })
        .collect();
    Ok(Comparison {
        tables,
        realistic,
        goals,
        runs: sources,
    })
}

/// The realistic scenarios (R1–R3, pen50; issue 15) that were given: no
/// thesis numbers, the run's metrics and how many detections were valid.
fn realistic_table(runs: &BTreeMap<String, Metrics>) -> Realistic {
    let rows = thesis::REALISTIC
        .iter()
        .filter_map(|t| runs.get(*t).map(|m| (t, m)))
        .map(|(t, m)| RealisticRow {
            test: t.to_string(),
            d_actual_rmse_m: Metric::DActualRmse.of(m),
            d_actual_steady_state_m: Metric::DActualSteadyState.of(m),
            d_rmse_m: Metric::DRmse.of(m),
            yaw_ref_error_rmse_deg: Metric::YawRefErrorRmse.of(m),
            laps_completed: m.laps_completed,
            detections_valid_pct: (m.detections_total > 0)
                .then(|| 100.0 * m.detections_valid as f64 / m.detections_total as f64),
            min_post_clearance_m: m.min_post_clearance_m,
        })
        .collect();
    Realistic {
        title: "Realistic scenarios (no thesis numbers)".into(),
        rows,
    }
}

/// A column of the realistic table's text: a row's value.
type RealisticColumn = fn(&RealisticRow) -> Option<f64>;

/// Human text of [`compare`]'s result.
pub fn compare_summary(c: &Comparison) -> String {
    let mut s = String::new();
    // As in the JSON: a value that is not finite is `null`, shown "-".
    let num = |x: Option<f64>| match x {
        Some(f) if f.is_finite() => format!("{f:.3}"),
        _ => "-".into(),
    };
    for t in c.tables.values() {
        let _ = writeln!(s, "{}", t.title);
        let keys: Vec<&String> = t
            .rows
            .first()
            .map(|r| r.cells.keys().collect())
            .unwrap_or_default();
        let _ = write!(s, "  {:<5}", "test");
        for k in &keys {
            let _ = write!(s, " {:>24}", format!("{k} thesis/run"));
        }
        let _ = writeln!(s);
        for r in &t.rows {
            let _ = write!(s, "  {:<5}", r.test);
            for k in &keys {
                let c = r.cells.get(*k).copied().unwrap_or_default();
                let _ = write!(s, " {:>24}", format!("{} / {}", num(c.thesis), num(c.run)));
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(s);
    }
    if !c.realistic.rows.is_empty() {
        let _ = writeln!(s, "{}", c.realistic.title);
        let cols: [(&str, RealisticColumn); 7] = [
            ("d_actual_rmse_m", |r| r.d_actual_rmse_m),
            ("d_actual_steady_state_m", |r| r.d_actual_steady_state_m),
            ("d_rmse_m", |r| r.d_rmse_m),
            ("yaw_ref_error_rmse_deg", |r| r.yaw_ref_error_rmse_deg),
            ("laps_completed", |r| Some(f64::from(r.laps_completed))),
            ("detections_valid_pct", |r| r.detections_valid_pct),
            ("min_post_clearance_m", |r| r.min_post_clearance_m),
        ];
        let _ = write!(s, "  {:<6}", "test");
        for (c, _) in cols {
            let _ = write!(s, " {c:>24}");
        }
        let _ = writeln!(s);
        for r in &c.realistic.rows {
            let _ = write!(s, "  {:<6}", r.test);
            for (_, get) in cols {
                let _ = write!(s, " {:>24}", num(get(r)));
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "Beyond-thesis goals");
    for g in &c.goals {
        let state = match g.reached {
            Some(true) => "reached",
            Some(false) => "not reached",
            None => "no run",
        };
        let _ = writeln!(s, "  {:<46} {:>10}  {}", g.goal, num(g.value), state);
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
        let c = compare(std::slice::from_ref(&t1), false).unwrap();
        let row = &c.tables["6.4"].rows[0];
        assert_eq!(row.test, "T1");
        assert_eq!(row.cells["d_actual_rmse_m"].thesis, Some(0.79));
        assert_eq!(row.cells["d_actual_rmse_m"].run, Some(0.8));
        let g = c
            .goals
            .iter()
            .find(|g| g.test == "T1" && g.metric == "yaw_ref_error_rmse_deg")
            .unwrap();
        assert_eq!(g.reached, Some(false));
        let g7 = c.goals.iter().find(|g| g.test == "T7").unwrap();
        assert!(g7.reached.is_none());
        // The JSON of `--json`, and back.
        let v = c.to_json();
        assert_eq!(v["tables"]["6.4"]["rows"][0]["d_actual_rmse_m"]["run"], 0.8);
        assert!(v["goals"][0]["reached"].is_boolean() || v["goals"][0]["reached"].is_null());
        let back: Comparison = serde_json::from_value(v).unwrap();
        assert_eq!(back, c);
        let txt = compare_summary(&c);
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
        let c = compare(&[r1, pen], false).unwrap();
        let rows = &c.realistic.rows;
        let tests: Vec<&str> = rows.iter().map(|r| r.test.as_str()).collect();
        assert_eq!(tests, ["R1", "pen50"], "in the order of thesis::REALISTIC");
        assert_eq!(rows[0].d_actual_rmse_m, Some(0.8));
        let pct = rows[0].detections_valid_pct.unwrap();
        assert!((pct - 200.0 / 3.0).abs() < 1e-9, "{pct}");
        // Not in the thesis's tables.
        assert!(c.tables["6.7"].rows.iter().all(|r| r.test != "R1"));
        let txt = compare_summary(&c);
        assert!(
            txt.contains("Realistic scenarios") && txt.contains("pen50"),
            "{txt}"
        );
        let _ = std::fs::remove_dir_all(&base);
    }
}
