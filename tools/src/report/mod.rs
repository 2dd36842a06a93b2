//! Mission report: reads a run folder (`series.csv`, `measurements.csv`,
//! `metrics.json`, `config.resolved.toml`) and writes `report.md` with SVG
//! plots in `plots/` (thesis Figs. 6.4-6.54), and the cross-test comparison
//! of Tables 6.4-6.7 (`netinspect compare`).
//!
//! Parts: [`svg`] (the plot helper), [`compare`](mod@compare) (Tables
//! 6.4-6.7 across runs); this module writes the report of one run. The CSV
//! files are read back as the recorder's typed rows
//! (`netinspect_launcher::record::csv`): a column missing from a file is an
//! error naming it.

pub mod compare;
pub mod svg;

pub use compare::{compare, compare_summary};
pub use svg::{Axes, Circle, Plot, Series, Style, PALETTE};

use crate::thesis::{self, Metric};
use anyhow::{bail, Context, Result};
use netinspect_config::{Config, MissionKind};
use netinspect_launcher::metrics::{MeasSample, Metrics, Sample};
use netinspect_launcher::record::csv;
use serde_json::{json, Value};
use shared_types::angle::{wrap_deg_360, wrap_pi_upper};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn zip(a: &[f64], b: &[f64]) -> Vec<(f64, f64)> {
    a.iter().copied().zip(b.iter().copied()).collect()
}

fn deg360(rad: f64) -> f64 {
    wrap_deg_360(rad.to_degrees())
}

/// What `write_report` produced.
#[derive(Debug, Clone)]
pub struct Report {
    /// `DIR/report.md`.
    pub report: PathBuf,
    /// The SVG files written, in report order.
    pub plots: Vec<PathBuf>,
}

impl Report {
    /// `{"report": path, "plots": [...]}`.
    pub fn to_json(&self) -> Value {
        json!({
            "report": self.report.display().to_string(),
            "plots": self.plots.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        })
    }
}

/// Writes `DIR/report.md` and `DIR/plots/*.svg`; returns the report path.
pub fn write_report(dir: &Path) -> Result<PathBuf> {
    Ok(generate(dir)?.report)
}

fn f3(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.3}"),
        _ => "-".to_string(),
    }
}

/// A loop's variable and its reference in the series: the axis label,
/// their names, and each one's column.
type Tracked = (&'static str, [&'static str; 2], [fn(&Sample) -> f64; 2]);
const SURGE: Tracked = ("u [m/s]", ["u", "u_d"], [|r| r.u_mps, |r| r.surge_ref_mps]);
const SWAY: Tracked = ("v [m/s]", ["v", "v_d"], [|r| r.v_mps, |r| r.sway_ref_mps]);
const DEPTH: Tracked = ("z [m]", ["z", "z_d"], [|r| r.z_m, |r| r.depth_ref_m]);

/// Writes the report and plots of one run folder.
pub fn generate(dir: &Path) -> Result<Report> {
    let series_path = dir.join("series.csv");
    if !series_path.is_file() {
        bail!(
            "{} has no series.csv (not a mission run folder?)",
            dir.display()
        );
    }
    let s: Vec<Sample> = csv::read(&series_path)?;
    let meas_path = dir.join("measurements.csv");
    let m: Vec<MeasSample> = if meas_path.is_file() {
        csv::read(&meas_path)?
    } else {
        Vec::new()
    };
    let metrics_path = dir.join("metrics.json");
    let metrics = if metrics_path.is_file() {
        Some(Metrics::read(&metrics_path)?)
    } else {
        None
    };
    let cfg_path = dir.join("config.resolved.toml");
    let cfg = match Config::from_resolved_file(&cfg_path) {
        Ok(c) => c,
        Err(e) => {
            let sc = metrics
                .as_ref()
                .map(|m| m.scenario.as_str())
                .filter(|s| !s.is_empty())
                .unwrap_or("T1");
            tracing::warn!(
                "{}: {e}; using the shipped scenario `{sc}`",
                cfg_path.display()
            );
            Config::for_scenario(sc, &[])?
        }
    };
    let scenario = metrics
        .as_ref()
        .map(|m| m.scenario.clone())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| cfg.mission.name.clone());
    let steps = scenario == "steps" || cfg.mission.kind == MissionKind::Steps;

    let plots_dir = dir.join("plots");
    std::fs::create_dir_all(&plots_dir)
        .with_context(|| format!("creating {}", plots_dir.display()))?;

    let col = |f: fn(&Sample) -> f64| s.iter().map(f).collect::<Vec<f64>>();
    let t = col(|r| r.t_s);
    let deg = |f: fn(&Sample) -> f64| s.iter().map(|r| deg360(f(r))).collect::<Vec<_>>();
    let deg180 = |f: fn(&Sample) -> f64| {
        s.iter()
            .map(|r| wrap_pi_upper(f(r)).to_degrees())
            .collect::<Vec<_>>()
    };
    let mut figs: Vec<(&str, String, Plot)> = Vec::new();
    let traj = trajectory_plot(&cfg, &col(|r| r.x_m), &col(|r| r.y_m));
    let rpm = Plot::new("Horizontal thruster commands", "t [s]", "RPM")
        .line("thruster 0", zip(&t, &col(|r| r.rpm[0])))
        .line("thruster 1", zip(&t, &col(|r| r.rpm[1])))
        .line("thruster 2", zip(&t, &col(|r| r.rpm[2])))
        .line("thruster 3", zip(&t, &col(|r| r.rpm[3])));
    // A loop's variable against its reference, titled `title`.
    let versus = |title: &str, (axis, names, of): Tracked| {
        Plot::new(title, "t [s]", axis)
            .line(names[0], zip(&t, &col(of[0])))
            .dashed(names[1], zip(&t, &col(of[1])))
    };
    // Yaw and desired yaw, degrees by `angle` (wrapped to ±180° or to 0–360°).
    let yaw = |title, angle: &dyn Fn(fn(&Sample) -> f64) -> Vec<f64>| {
        Plot::new(title, "t [s]", "ψ [deg]")
            .line("ψ", zip(&t, &angle(|r| r.yaw_rad)))
            .dashed("ψ_d", zip(&t, &angle(|r| r.yaw_d_rad)))
            .break_jumps(180.0)
    };
    if steps {
        figs.push((
            "step_surge",
            "Surge step response (cf. thesis Fig. 6.4a)".into(),
            versus("Surge step response", SURGE),
        ));
        figs.push((
            "step_sway",
            "Sway step response (cf. thesis Fig. 6.4b)".into(),
            versus("Sway step response", SWAY),
        ));
        figs.push((
            "step_yaw",
            "Yaw step response (cf. thesis Fig. 6.5a)".into(),
            yaw("Yaw step response", &deg180),
        ));
        figs.push((
            "step_depth",
            "Depth step response (cf. thesis Fig. 6.5b)".into(),
            versus("Depth step response", DEPTH),
        ));
        figs.push(("trajectory", "Trajectory in the x-y plane".into(), traj));
        figs.push(("rpm", "Horizontal thruster RPM commands".into(), rpm));
    } else {
        let d_des = cfg.guidance.desired_distance_m;
        let meas_pts: Vec<(f64, f64)> = m
            .iter()
            .filter(|x| x.valid)
            .map(|x| (x.t_s, x.d_corr_m))
            .collect();
        let t_span: Vec<(f64, f64)> = match (t.first(), t.last()) {
            (Some(a), Some(b)) => vec![(*a, d_des), (*b, d_des)],
            _ => Vec::new(),
        };
        figs.push((
            "trajectory",
            "Trajectory in the x-y plane with the posts and the net (cf. thesis Fig. 6.7)".into(),
            traj,
        ));
        figs.push((
            "distance",
            "Measured, actual and desired distance to the net (cf. Fig. 6.8)".into(),
            Plot::new("Distance to the net", "t [s]", "d [m]")
                .scatter("d measured (valid)", meas_pts)
                .line("d actual", zip(&t, &col(|r| r.d_actual_m)))
                .dashed("d desired", t_span),
        ));
        figs.push((
            "surge",
            "Surge velocity and its reference (cf. Fig. 6.9)".into(),
            versus("Surge", SURGE),
        ));
        figs.push((
            "sway",
            "Sway velocity and its reference (cf. Fig. 6.10)".into(),
            versus("Sway", SWAY),
        ));
        figs.push((
            "yaw",
            "Yaw ψ and desired yaw ψ_d (cf. Fig. 6.11)".into(),
            yaw("Yaw", &deg).y_range(0.0, 360.0).y_step(60.0),
        ));
        // Yaw reference error (Eq. 6.10) while references were in force.
        let has_refs = refs_in_force(&s);
        let yd = col(|r| r.yaw_d_rad);
        let yi = col(|r| r.yaw_ideal_rad);
        let err: Vec<(f64, f64)> = (0..t.len())
            .map(|i| {
                let e = if has_refs[i] {
                    wrap_pi_upper(yd[i] - yi[i]).to_degrees()
                } else {
                    f64::NAN
                };
                (t[i], e)
            })
            .collect();
        figs.push((
            "yaw_ref_error",
            "Yaw reference error ψ_d − ψ_ideal (cf. Fig. 6.12)".into(),
            Plot::new("Yaw reference error", "t [s]", "ψ_d − ψ_ideal [deg]")
                .line("ψ_d − ψ_ideal", err)
                .break_jumps(180.0),
        ));
        figs.push((
            "depth",
            "Depth and its reference (cf. Fig. 6.37)".into(),
            versus("Depth", DEPTH),
        ));
        figs.push((
            "rpm",
            "Horizontal thruster RPM commands (cf. Fig. 6.34)".into(),
            rpm,
        ));
        let uc = col(|r| r.uc_mps);
        let vc = col(|r| r.vc_mps);
        if uc
            .iter()
            .chain(vc.iter())
            .any(|x| x.is_finite() && *x != 0.0)
        {
            figs.push((
                "current",
                "Ocean current in the body frame (cf. Fig. 6.44)".into(),
                Plot::new("Body-frame current", "t [s]", "[m/s]")
                    .line("u_c", zip(&t, &uc))
                    .line("v_c", zip(&t, &vc)),
            ));
        }
    }

    let mut plots = Vec::new();
    let mut images = String::new();
    for (name, caption, plot) in &figs {
        if plot.is_empty() && *name != "trajectory" {
            continue;
        }
        let p = plots_dir.join(format!("{name}.svg"));
        std::fs::write(&p, plot.to_svg()).with_context(|| format!("writing {}", p.display()))?;
        let _ = writeln!(images, "### {caption}\n\n![{caption}](plots/{name}.svg)\n");
        plots.push(p);
    }

    let md = markdown(&scenario, &cfg, metrics.as_ref(), s.len(), m.len(), &images);
    let report = dir.join("report.md");
    std::fs::write(&report, md).with_context(|| format!("writing {}", report.display()))?;
    Ok(Report { report, plots })
}

/// Rows where guidance references had been received (any reference field set).
fn refs_in_force(s: &[Sample]) -> Vec<bool> {
    let set = |x: f64| x.is_finite() && x != 0.0;
    let mut seen = false;
    s.iter()
        .map(|r| {
            seen = seen
                || [r.surge_ref_mps, r.sway_ref_mps, r.yaw_d_rad, r.depth_ref_m]
                    .into_iter()
                    .any(set)
                || r.phase != 0
                || r.laps != 0;
            seen
        })
        .collect()
}

fn trajectory_plot(cfg: &Config, x: &[f64], y: &[f64]) -> Plot {
    // East (y) to the right, North (x) up.
    let sc = &cfg.scene;
    // The cage where it really is (map + `scene.map_error_ned_m`); the map's
    // circle of posts, if it differs, dashed.
    let c = sc.true_cage_center_ned_m();
    let mut p = Plot::new(
        &format!("Trajectory ({})", cfg.mission.name),
        "y (East) [m]",
        "x (North) [m]",
    )
    .line("vehicle", zip(y, x))
    .scatter(
        "start",
        y.iter()
            .zip(x.iter())
            .find(|(a, b)| a.is_finite() && b.is_finite())
            .map(|(a, b)| vec![(*a, *b)])
            .unwrap_or_default(),
    )
    .equal_aspect()
    .circle(c[1], c[0], sc.net_equator_radius_m, false, "#555555")
    .circle(c[1], c[0], sc.post_radius_m(), false, "#bbbbbb");
    if sc.map_error_ned_m != [0.0, 0.0] {
        let m = sc.cage_center_ned_m;
        let ring = (0..=90)
            .map(|i| {
                let a = std::f64::consts::TAU * f64::from(i) / 90.0;
                (
                    m[1] + sc.post_radius_m() * a.sin(),
                    m[0] + sc.post_radius_m() * a.cos(),
                )
            })
            .collect();
        p = p.dashed("posts on the map", ring);
    }
    let n = sc.post_count.max(1);
    for i in 0..n {
        let a = 2.0 * std::f64::consts::PI * f64::from(i) / f64::from(n);
        p = p.circle(
            c[1] + sc.post_radius_m() * a.sin(),
            c[0] + sc.post_radius_m() * a.cos(),
            sc.post_diameter_m / 2.0,
            true,
            "#333333",
        );
    }
    p
}

/// The report's metrics table: label, this run's value, and the metric of
/// the thesis's it is compared with.
fn metric_rows(m: &Metrics) -> Vec<(&'static str, String, Option<Metric>)> {
    let n = |x: u64| x.to_string();
    // A metric the thesis gives: its value as the comparison reads it.
    let compared = |label, c: Metric| (label, f3(c.of(m)), Some(c));
    vec![
        compared("measured distance d RMSE [m]", Metric::DRmse),
        compared("actual distance d_actual RMSE [m]", Metric::DActualRmse),
        compared(
            "d_actual steady-state error [m]",
            Metric::DActualSteadyState,
        ),
        ("d steady-state error [m]", f3(m.d_steady_state_m), None),
        compared(
            "yaw reference error ψ_d − ψ_ideal RMSE [°]",
            Metric::YawRefErrorRmse,
        ),
        compared("surge u RMSE [m/s]", Metric::SurgeRmse),
        compared("sway v RMSE [m/s]", Metric::SwayRmse),
        (
            "yaw ψ − ψ_ideal (to the net's normal) RMSE after the approach [°]",
            f3(m.yaw_to_normal_rmse_deg),
            None,
        ),
        ("laps completed", n(m.laps_completed.into()), None),
        ("least d_actual [m]", f3(m.min_d_actual_m), None),
        (
            "net wall seen by the camera [%]",
            f3((m.coverage.cells > 0).then_some(m.coverage.coverage_pct)),
            None,
        ),
        (
            "minimum post clearance [m]",
            f3(m.min_post_clearance_m),
            None,
        ),
        ("detector outputs", n(m.detections_total), None),
        ("valid detections", n(m.detections_valid), None),
        (
            "centre estimates within 0.5 m [%]",
            f3(m.center_within_0_5m_pct),
            None,
        ),
        ("deadline misses", n(m.deadline_misses), None),
        (
            "execution overruns, wall time (lockstep)",
            n(m.exec_overruns_wall),
            None,
        ),
        ("failsafe entries", n(m.failsafe_entries), None),
        ("simulated time [s]", f3(Some(m.sim_time_s)), None),
        ("wall time [s]", f3(Some(m.wall_time_s)), None),
        (
            "speed-up over real time",
            f3(Some(m.speedup_over_realtime)),
            None,
        ),
    ]
}

fn markdown(
    scenario: &str,
    cfg: &Config,
    metrics: Option<&Metrics>,
    n_series: usize,
    n_meas: usize,
    images: &str,
) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# Mission report: {scenario}\n");
    let _ = writeln!(md, "{}\n", cfg.mission.description);
    let g = &cfg.guidance;
    let e = &cfg.environment;
    let _ = writeln!(md, "| parameter | value |\n|---|---|");
    let _ = writeln!(md, "| scenario | {scenario} ({}) |", cfg.mission.kind);
    if scenario != "steps" {
        let _ = writeln!(md, "| desired distance | {} m |", g.desired_distance_m);
        let _ = writeln!(md, "| nominal sway | {} m/s |", g.nominal_sway_mps);
        let _ = writeln!(md, "| depths | {:?} m |", g.depths_m);
    }
    let _ = writeln!(
        md,
        "| initial position NED | {:?} m, yaw {}° |",
        e.initial_position_ned_m, e.initial_yaw_deg
    );
    let _ = writeln!(md, "| current NED | {:?} m/s |", e.current_ned_mps);
    let _ = writeln!(md, "| seed | {} |", cfg.mission.seed);
    let _ = writeln!(
        md,
        "| series rows / detector outputs | {n_series} / {n_meas} |"
    );
    if metrics.is_some_and(|m| m.interrupted) {
        let _ = writeln!(md, "| interrupted | yes (Ctrl-C) |");
    }
    let _ = writeln!(md, "\n## Metrics\n");
    if let Some(metrics) = metrics {
        let thesis = thesis::reference(scenario);
        let _ = writeln!(md, "| metric | this run | thesis |\n|---|---:|---:|");
        for (label, txt, metric) in metric_rows(metrics) {
            let th = match (thesis, metric) {
                (Some(r), Some(k)) => r.get(k).map_or("-".into(), |x| format!("{x:.2}")),
                _ => "-".to_string(),
            };
            let _ = writeln!(md, "| {label} | {txt} | {th} |");
        }
        if thesis.is_none() {
            let _ = writeln!(md, "\nThe thesis gives no table values for `{scenario}`.");
        }
    } else {
        let _ = writeln!(md, "metrics.json is missing.\n");
    }
    if let Some(c) = metrics.map(|m| &m.coverage).filter(|c| c.cells > 0) {
        let _ = writeln!(md, "\n## Coverage\n");
        let _ = writeln!(
            md,
            "The camera saw {:.1} % of the net wall ({} cells of azimuth x depth, {:.2}–{:.2} m deep; \
             `[camera]` in config.resolved.toml). Azimuth 0–360° (NED bearing from the pen's centre) left \
             to right, depth down; green seen, red not.\n\n![coverage](coverage.png)\n",
            c.coverage_pct, c.cells, c.depth_from_m, c.depth_to_m
        );
        if c.gaps.is_empty() {
            let _ = writeln!(md, "No gaps.");
        } else {
            let _ = writeln!(
                md,
                "{} gaps; the largest:\n\n| azimuth [°] | depth [m] | share of the wall [%] |\n|---|---|---:|",
                c.gap_count
            );
            for g in c.gaps.iter().take(10) {
                let _ = writeln!(
                    md,
                    "| {:.0}–{:.0} | {:.2}–{:.2} | {:.2} |",
                    g.azimuth_from_deg, g.azimuth_to_deg, g.depth_from_m, g.depth_to_m, g.area_pct
                );
            }
        }
    }
    let _ = writeln!(md, "\n## Events\n");
    match metrics.map(|m| &m.events) {
        Some(ev) if !ev.is_empty() => {
            for e in ev {
                let _ = writeln!(
                    md,
                    "- t = {:.1} s: {} ({}, {}, value {})",
                    e.t_s(),
                    e.text,
                    e.code,
                    e.process,
                    f3(e.value)
                );
            }
        }
        _ => {
            let _ = writeln!(md, "No events recorded.");
        }
    }
    let _ = writeln!(md, "\n## Loops\n");
    match metrics.map(|m| &m.loops) {
        Some(lp) if !lp.is_empty() => {
            let _ = writeln!(
                md,
                "| loop | activations | misses | jitter p99 [µs] | exec p99 [µs] | exec max [µs] |\n|---|---:|---:|---:|---:|---:|"
            );
            let us = |ns: u64| format!("{:.1}", ns as f64 / 1000.0);
            for (k, v) in lp {
                let _ = writeln!(
                    md,
                    "| {k} | {} | {} | {} | {} | {} |",
                    v.activations,
                    v.misses,
                    us(v.jitter_p99_ns),
                    us(v.exec_p99_ns),
                    us(v.exec_max_ns)
                );
            }
        }
        _ => {
            let _ = writeln!(md, "No loop health recorded.");
        }
    }
    let _ = writeln!(md, "\n## Plots\n");
    md.push_str(images);
    md
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::report::svg::tests::no_bad_numbers;

    pub(crate) fn synthetic_run(dir: &Path, scenario: &str) {
        std::fs::create_dir_all(dir).unwrap();
        let cfg = Config::for_scenario(scenario, &[]).unwrap();
        std::fs::write(dir.join("config.resolved.toml"), cfg.to_toml()).unwrap();
        let mut s = String::from("t_s,x_m,y_m,z_m,yaw_rad,u_mps,v_mps,r_radps,uc_mps,vc_mps,surge_ref_mps,sway_ref_mps,yaw_d_rad,depth_ref_m,phase,laps,d_actual_m,yaw_ideal_rad,post_clearance_m,rpm0,rpm1,rpm2,rpm3\n");
        for i in 0..50 {
            let t = f64::from(i) * 0.1;
            let _ = writeln!(
                s,
                "{t:.3},{:.3},0.1,2.0,{:.4},0.1,0.0,0.0,0.0,0.05,0.1,0.2,{:.4},2.0,2,0,{:.3},0.0,3.0,100,-100,50,-50",
                15.0 + t,
                -0.1 + 0.01 * t,
                0.02,
                8.6 - t
            );
        }
        std::fs::write(dir.join("series.csv"), s).unwrap();
        let meas = "t_s,valid,reason,d_m,d_corr_m,d_actual_m,center_err_m,n_points,pole\n\
                    1.000,1,ok,8.0,7.9,7.6,0.2,40,0\n\
                    2.000,0,too_few_points,nan,nan,nan,nan,3,0\n\
                    3.000,1,ok,6.0,5.9,5.6,0.1,50,1\n";
        std::fs::write(dir.join("measurements.csv"), meas).unwrap();
        let metrics = json!({"scenario": scenario, "d_rmse_m": 0.9, "d_actual_rmse_m": 0.8,
            "d_actual_steady_state_m": null, "yaw_ref_error_rmse_deg": 1.5,
            "laps_completed": 0, "detections_total": 3, "detections_valid": 2,
            "deadline_misses": 0, "sim_time_s": 4.9, "wall_time_s": 1.0,
            "loops": {"control/control": {"activations": 49, "misses": 0,
                "jitter_p99_ns": 1000, "exec_p99_ns": 20000, "exec_max_ns": 30000}},
            "events": [{"header": {"stamp_ns": 1_500_000_000u64}, "text": "approach started",
                "code": "phase", "process": "guidance", "value": 2.0}]});
        std::fs::write(dir.join("metrics.json"), metrics.to_string()).unwrap();
    }

    /// The report of a synthetic run of `scenario`, in a fresh temporary
    /// folder named after `tag`.
    fn generated(tag: &str, scenario: &str) -> (PathBuf, Report) {
        let dir = std::env::temp_dir().join(format!("netinspect-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        synthetic_run(&dir, scenario);
        let r = generate(&dir).unwrap();
        (dir, r)
    }

    #[test]
    fn report_of_a_synthetic_run() {
        let (dir, r) = generated("report", "T1");
        assert_eq!(r.report, dir.join("report.md"));
        let md = std::fs::read_to_string(&r.report).unwrap();
        assert!(md.contains("# Mission report: T1"));
        assert!(md.contains("| actual distance d_actual RMSE [m] | 0.800 | 0.79 |"));
        assert!(md.contains("approach started"));
        assert!(md.contains("| control/control | 49 |"));
        for name in [
            "trajectory",
            "distance",
            "surge",
            "sway",
            "yaw",
            "yaw_ref_error",
            "depth",
            "rpm",
            "current",
        ] {
            let p = dir.join("plots").join(format!("{name}.svg"));
            assert!(r.plots.contains(&p), "{name} missing");
            let svg = std::fs::read_to_string(&p).unwrap();
            assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
            no_bad_numbers(&svg);
            assert!(md.contains(&format!("(plots/{name}.svg)")));
        }
        // The trajectory draws the 20 posts plus the net and post circles.
        let traj = std::fs::read_to_string(dir.join("plots/trajectory.svg")).unwrap();
        assert!(traj.matches("<circle").count() >= 22);
        let j = r.to_json();
        assert_eq!(j["plots"].as_array().unwrap().len(), 9);
        assert_eq!(write_report(&dir).unwrap(), dir.join("report.md"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn report_of_steps() {
        let (dir, r) = generated("steps", "steps");
        let names: Vec<String> = r
            .plots
            .iter()
            .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
            .collect();
        assert!(names.contains(&"step_surge".to_string()));
        assert!(names.contains(&"step_depth".to_string()));
        assert!(!names.contains(&"distance".to_string()));

        let _ = std::fs::remove_dir_all(&dir);
    }
}
