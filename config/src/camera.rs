//! `[camera]`: the inspection camera (issue 17), what the inspection is for.
//! The recorder accumulates the net it saw (coverage); guidance's depths can
//! be planned from its footprint on the net (`guidance.depth_plan_m`).

use serde::{Deserialize, Serialize};

/// A forward-looking camera on the vehicle's x axis, level.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Horizontal field of view in water, degrees.
    pub horizontal_fov_deg: f64,
    /// Vertical field of view in water, degrees.
    pub vertical_fov_deg: f64,
    /// Farthest distance at which the net is seen well enough to inspect, m.
    pub max_range_m: f64,
    /// Largest angle between the line of sight and the net's normal at
    /// which the net counts as inspected, degrees.
    pub max_incidence_deg: f64,
    /// Share of the footprint's height that neighbouring laps overlap
    /// (`guidance.depth_plan_m`).
    pub depth_overlap: f64,
    /// Coverage grid: azimuth cell around the pen, degrees.
    pub coverage_azimuth_cell_deg: f64,
    /// Coverage grid: depth cell, m.
    pub coverage_depth_cell_m: f64,
}

impl CameraConfig {
    /// Half the height of the net the camera inspects at `distance_m` from
    /// it, facing it: bounded by the vertical field of view, the incidence
    /// and the range, m.
    pub fn footprint_half_height_m(&self, distance_m: f64) -> f64 {
        let half = (self.vertical_fov_deg / 2.0).min(self.max_incidence_deg);
        let by_angle = distance_m * half.to_radians().tan();
        let by_range = (self.max_range_m.powi(2) - distance_m.powi(2))
            .max(0.0)
            .sqrt();
        by_angle.min(by_range)
    }

    /// Lap depths from `from_m` to `to_m` (both included, evenly spaced)
    /// whose footprints at `distance_m` overlap by `depth_overlap`: T7's
    /// depth change, planned from the camera instead of listed.
    pub fn plan_depths(&self, from_m: f64, to_m: f64, distance_m: f64) -> Vec<f64> {
        let step = 2.0 * self.footprint_half_height_m(distance_m) * (1.0 - self.depth_overlap);
        let span = (to_m - from_m).max(0.0);
        if step.is_nan() || step <= 0.0 || span == 0.0 {
            return vec![from_m];
        }
        let gaps = (span / step - 1e-9).ceil().max(1.0) as usize;
        (0..=gaps)
            .map(|i| from_m + span * i as f64 / gaps as f64)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> CameraConfig {
        CameraConfig {
            horizontal_fov_deg: 80.0,
            vertical_fov_deg: 64.0,
            max_range_m: 3.0,
            max_incidence_deg: 60.0,
            depth_overlap: 0.1,
            coverage_azimuth_cell_deg: 1.0,
            coverage_depth_cell_m: 0.25,
        }
    }

    #[test]
    fn footprint_and_depth_plan() {
        let c = cam();
        // 1.5 m · tan 32° = 0.937 m.
        assert!((c.footprint_half_height_m(1.5) - 0.9373).abs() < 1e-3);
        // Range-bound: at 2.9 m only √(9 − 8.41) = 0.768 m is within 3 m.
        assert!((c.footprint_half_height_m(2.9) - 0.768).abs() < 1e-3);
        // 2..14 m with steps ≤ 2 · 0.937 · 0.9 = 1.687 m: 9 depths, 1.5 m apart.
        let d = c.plan_depths(2.0, 14.0, 1.5);
        assert_eq!(d.len(), 9, "{d:?}");
        assert!((d[1] - 3.5).abs() < 1e-12 && (d[8] - 14.0).abs() < 1e-12);
        assert_eq!(c.plan_depths(3.0, 3.0, 1.5), vec![3.0]);
    }
}
