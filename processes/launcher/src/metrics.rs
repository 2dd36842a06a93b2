//! Mission metrics (thesis Section 6.1.6-6.1.7, Tables 6.4-6.7) computed from
//! the recorded series. Plain functions, unit-tested without shared memory.
//!
//! [`Metrics`] is what a run measured, one typed struct from the recorder
//! (`metrics.json`) through [`crate::MissionOutcome`] to the command line,
//! the report, `compare` and the tests.

use crate::coverage::CoverageSummary;
use crate::footprint::FootprintSummary;
use crate::json::EventJson;
use crate::latency::LatencySummary;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use shared_types::angle::wrap_pi;
use std::collections::BTreeMap;
use std::path::Path;

/// One sample per control period, from ground truth and the references in force.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Sample {
    /// Simulated time, s.
    pub t_s: f64,
    /// Position NED, m.
    pub x_m: f64,
    /// East, m.
    pub y_m: f64,
    /// Depth, m.
    pub z_m: f64,
    /// Yaw (continuous), rad.
    pub yaw_rad: f64,
    /// Surge over ground, m/s.
    pub u_mps: f64,
    /// Sway over ground, m/s.
    pub v_mps: f64,
    /// Yaw rate, rad/s.
    pub r_radps: f64,
    /// Body current u_c, v_c, m/s.
    pub uc_mps: f64,
    /// Body current v_c, m/s.
    pub vc_mps: f64,
    /// Surge reference, m/s.
    pub surge_ref_mps: f64,
    /// Sway reference, m/s.
    pub sway_ref_mps: f64,
    /// Desired yaw ψ_d, rad.
    pub yaw_d_rad: f64,
    /// Depth reference, m.
    pub depth_ref_m: f64,
    /// Guidance phase code.
    pub phase: u32,
    /// Laps completed.
    pub laps: u32,
    /// True when references had been received.
    pub has_refs: bool,
    /// Actual distance (Eq. 6.11), m.
    pub d_actual_m: f64,
    /// Ideal yaw (Eq. 6.9), rad.
    pub yaw_ideal_rad: f64,
    /// Clearance to the nearest post surface, m.
    pub post_clearance_m: f64,
    /// Horizontal thruster RPM.
    pub rpm: [f64; 4],
}

/// One detector output.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct MeasSample {
    /// Ping time, s.
    pub t_s: f64,
    /// Valid.
    pub valid: bool,
    /// Raw distance, m.
    pub d_m: f64,
    /// Corrected distance, m.
    pub d_corr_m: f64,
    /// Actual distance at ping time, m.
    pub d_actual_m: f64,
    /// Centre estimate error against the truth, m (NaN when invalid).
    pub center_err_m: f64,
    /// Reason code when invalid.
    pub reason: u32,
    /// Points used.
    pub n_points: u32,
    /// Pole detected.
    pub pole: bool,
}

/// Eq. 6.11: distance from the vehicle to the circle of posts.
/// `center` is the TRUE cage centre (`SceneConfig::true_cage_center_ned_m`:
/// the map's plus `scene.map_error_ned_m`).
pub fn d_actual(x: f64, y: f64, center: [f64; 2], r_m: f64) -> f64 {
    ((x - center[0]).powi(2) + (y - center[1]).powi(2)).sqrt() - r_m
}

/// Eq. 6.9: heading that points at the centre.
pub fn yaw_ideal(x: f64, y: f64, center: [f64; 2]) -> f64 {
    (center[1] - y).atan2(center[0] - x)
}

/// Clearance from the vehicle centre to the nearest post surface, posts at
/// `posts_ned_m` (`SceneConfig::post_positions_ned_m`); infinite without.
pub fn post_clearance(x: f64, y: f64, posts_ned_m: &[[f64; 2]], post_d_m: f64) -> f64 {
    posts_ned_m
        .iter()
        .map(|p| ((x - p[0]).powi(2) + (y - p[1]).powi(2)).sqrt() - post_d_m / 2.0)
        .fold(f64::INFINITY, f64::min)
}

fn rmse(xs: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for x in xs {
        if x.is_finite() {
            s += x * x;
            n += 1;
        }
    }
    (n > 0).then(|| (s / n as f64).sqrt())
}

/// The metrics of a run (`metrics.json`). The field names are the file's
/// keys; a key missing from a file reads as its default. The RMSE figures
/// (distance, yaw, surge, sway) score the inspection: up to a return to
/// start (phase return, issue 34), if there is one; the rest take the run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Metrics {
    /// Scenario.
    pub scenario: String,
    /// RMSE of the measured (corrected) distance against d_desired, m.
    pub d_rmse_m: Option<f64>,
    /// RMSE of the actual distance (Eq. 6.11) against d_desired, m.
    pub d_actual_rmse_m: Option<f64>,
    /// RMSE of the actual distance after it first reached d_desired, m.
    pub d_actual_steady_state_m: Option<f64>,
    /// RMSE of the measured distance after the actual distance first reached d_desired, m.
    pub d_steady_state_m: Option<f64>,
    /// RMSE of ψ_d − ψ_ideal (Eq. 6.10), degrees.
    pub yaw_ref_error_rmse_deg: Option<f64>,
    /// RMSE of u − u_d while references were in force, m/s.
    pub surge_rmse_mps: Option<f64>,
    /// RMSE of v − v_d while encircling, m/s.
    pub sway_rmse_mps: Option<f64>,
    /// Laps completed.
    pub laps_completed: u32,
    /// Minimum clearance to any post surface, m.
    pub min_post_clearance_m: Option<f64>,
    /// Detector outputs.
    pub detections_total: u64,
    /// Valid detector outputs.
    pub detections_valid: u64,
    /// Share of valid centre estimates within 0.5 m of the truth.
    pub center_within_0_5m_pct: Option<f64>,
    /// Deadline misses reported by all loops: stale inputs, rate separation,
    /// and (realtime only) late activations and execution overruns.
    pub deadline_misses: u64,
    /// Lockstep only: activations whose wall-clock execution exceeded the
    /// deadline (machine-dependent, reported, not acted on).
    pub exec_overruns_wall: u64,
    /// Failsafe entries recorded.
    pub failsafe_entries: u64,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall time, s.
    pub wall_time_s: f64,
    /// Simulated over wall time.
    pub speedup_over_realtime: f64,
    /// True when the run was stopped by Ctrl-C.
    pub interrupted: bool,
    /// The last Health of every loop, by `process/loop`.
    pub loops: BTreeMap<String, LoopStats>,
    /// Sonar frames recorded.
    pub frames_recorded: u64,
    /// Per-stage latency and each loop's jitter (wall clock).
    pub latency: LatencySummary,
    /// Every MissionEvent of the run, in arrival order.
    pub events: Vec<EventJson>,
    /// CPU and memory of every process (wall clock).
    pub footprint: FootprintSummary,
    /// What of the net the inspection camera saw (issue 17).
    pub coverage: CoverageSummary,
    /// RMSE of the yaw ψ against the net's normal (ψ_ideal, Eq. 6.9) after
    /// the distance first reached d_desired, degrees.
    pub yaw_to_normal_rmse_deg: Option<f64>,
    /// Set when the recorder kept only the last this many seconds of the
    /// series in memory (`recording.series_memory_s`): the series metrics
    /// are then over that window; the counts and the CSV files over the run.
    pub series_window_s: Option<f64>,
    /// Least Eq. 6.11 distance of the run (vehicle centre to the circle of
    /// posts; on a pen without posts, to its rigid net), m.
    pub min_d_actual_m: Option<f64>,
    /// Each fault injected and the seconds until the chain worked again.
    #[serde(default)]
    pub faults: Vec<crate::recovery::FaultRecovery>,
    /// The cage track and the wrong measurements guidance used (issue 16).
    #[serde(default)]
    pub track: crate::trackaudit::TrackSummary,
}

/// One loop's counters from its last Health (`loops` in metrics.json): the
/// monitor's own statistics type.
pub use netinspect_runtime::monitor::LoopStats;

impl Metrics {
    /// The JSON object of `metrics.json` (serde_json's map: keys sorted,
    /// at every level).
    pub fn to_json(&self) -> serde_json::Value {
        // A struct of numbers, strings and maps with string keys cannot fail.
        serde_json::to_value(self).unwrap_or_default()
    }

    /// Writes `metrics.json` (pretty-printed [`Metrics::to_json`]).
    pub fn write(&self, path: &Path) -> Result<()> {
        std::fs::write(path, serde_json::to_string_pretty(&self.to_json())?)
            .with_context(|| format!("writing {}", path.display()))
    }

    /// Reads a `metrics.json`.
    pub fn read(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
    }

    /// The events with this code and process, in order.
    pub fn events_of<'a>(
        &'a self,
        code: &'a str,
        process: &'a str,
    ) -> impl Iterator<Item = &'a EventJson> + 'a {
        self.events
            .iter()
            .filter(move |e| e.code == code && e.process == process)
    }
}

/// The distance "reaches" the desired value when within this of it, m.
pub const REACH_TOL_M: f64 = 0.05;

/// Computes the metrics from the series.
pub fn compute(
    scenario: &str,
    samples: &[Sample],
    meas: &[MeasSample],
    d_desired_m: f64,
) -> Metrics {
    let mut m = Metrics {
        scenario: scenario.to_string(),
        ..Default::default()
    };
    // The inspection is scored up to a return to start (issue 34): the way
    // back leaves the desired distance on purpose. The safety figures
    // (clearances, laps) take the whole run.
    let (all, all_meas) = (samples, meas);
    let n_inspection = samples
        .iter()
        .position(|s| s.phase == shared_types::Phase::Return as u32)
        .unwrap_or(samples.len());
    let t_return = samples.get(n_inspection).map_or(f64::INFINITY, |s| s.t_s);
    let samples = &samples[..n_inspection];
    let inspection_meas: Vec<MeasSample> =
        meas.iter().filter(|x| x.t_s < t_return).copied().collect();
    let meas = &inspection_meas[..];
    m.d_actual_rmse_m = rmse(samples.iter().map(|s| s.d_actual_m - d_desired_m));
    // "Steady state": after the distance first reaches the desired value
    // (within REACH_TOL_M, so that a small steady offset still counts).
    let first_reach = samples
        .iter()
        .position(|s| s.d_actual_m - d_desired_m <= REACH_TOL_M)
        .map(|i| samples[i].t_s);
    if let Some(t0) = first_reach {
        m.d_actual_steady_state_m = rmse(
            samples
                .iter()
                .filter(|s| s.t_s >= t0)
                .map(|s| s.d_actual_m - d_desired_m),
        );
        m.d_steady_state_m = rmse(
            meas.iter()
                .filter(|x| x.valid && x.t_s >= t0)
                .map(|x| x.d_corr_m - d_desired_m),
        );
        m.yaw_to_normal_rmse_deg = rmse(
            samples
                .iter()
                .filter(|s| s.t_s >= t0)
                .map(|s| wrap_pi(s.yaw_rad - s.yaw_ideal_rad).to_degrees()),
        );
    }
    m.d_rmse_m = rmse(
        meas.iter()
            .filter(|x| x.valid)
            .map(|x| x.d_corr_m - d_desired_m),
    );
    m.yaw_ref_error_rmse_deg = rmse(
        samples
            .iter()
            .filter(|s| s.has_refs)
            // Squared: a half turn counts the same as −180° or +180°.
            .map(|s| wrap_pi(s.yaw_d_rad - s.yaw_ideal_rad).to_degrees()),
    );
    m.surge_rmse_mps = rmse(
        samples
            .iter()
            .filter(|s| s.has_refs)
            .map(|s| s.u_mps - s.surge_ref_mps),
    );
    m.sway_rmse_mps = rmse(
        samples
            .iter()
            .filter(|s| s.has_refs && s.sway_ref_mps != 0.0)
            .map(|s| s.v_mps - s.sway_ref_mps),
    );
    let (samples, meas) = (all, all_meas);
    m.laps_completed = samples.iter().map(|s| s.laps).max().unwrap_or(0);
    m.min_post_clearance_m = samples
        .iter()
        .map(|s| s.post_clearance_m)
        .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.min(x))));
    m.min_d_actual_m = samples
        .iter()
        .map(|s| s.d_actual_m)
        .filter(|d| d.is_finite())
        .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.min(x))));
    m.detections_total = meas.len() as u64;
    m.detections_valid = meas.iter().filter(|x| x.valid).count() as u64;
    let valid: Vec<&MeasSample> = meas.iter().filter(|x| x.valid).collect();
    if !valid.is_empty() {
        let ok = valid.iter().filter(|x| x.center_err_m <= 0.5).count();
        m.center_within_0_5m_pct = Some(100.0 * ok as f64 / valid.len() as f64);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometry_helpers() {
        assert!((d_actual(15.0, 0.0, [30.0, 0.0], 6.4) - 8.6).abs() < 1e-12);
        assert!(yaw_ideal(15.0, 0.0, [30.0, 0.0]).abs() < 1e-12);
        // Post at angle 180°: (23.6, 0); vehicle at (21.6, 0) → 2 m − 0.15 m.
        let posts = netinspect_config::Config::default_config()
            .unwrap()
            .scene
            .post_positions_ned_m([30.0, 0.0]);
        let c = post_clearance(21.6, 0.0, &posts, 0.3);
        assert!((c - 1.85).abs() < 1e-9, "{c}");
    }

    #[test]
    fn steady_state_starts_at_first_reach() {
        let mut s = Vec::new();
        for i in 0..100 {
            let t = f64::from(i);
            let d = if i < 10 {
                5.0 - 0.3 * t
            } else {
                2.5 + if i % 2 == 0 { 0.1 } else { -0.1 }
            };
            s.push(Sample {
                t_s: t,
                d_actual_m: d,
                has_refs: true,
                ..Default::default()
            });
        }
        let m = compute("T1", &s, &[], 2.5);
        let ss = m.d_actual_steady_state_m.unwrap();
        assert!((ss - 0.1).abs() < 0.01, "{ss}");
        assert!(m.d_actual_rmse_m.unwrap() > ss);
    }
}
