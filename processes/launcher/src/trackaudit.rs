//! What guidance did with the detector's measurements (issue 16): how many
//! valid measurements were wrong (centre > 0.5 m from the truth), how many
//! of those guidance used (the track took them in: `References
//! .track_frame_seq`; without a track, every valid one), and how far the
//! track's distance was from the truth.

use shared_types::{time::ns_to_s, track_state, References};
use std::collections::VecDeque;

/// A valid measurement is wrong when its centre is farther than this from
/// the truth, m (the bound).
pub const WRONG_CENTRE_M: f64 = 0.5;

/// Valid measurements remembered for matching with the references.
const RECENT: usize = 64;

/// The audit, fed by the recorder.
#[derive(Debug, Default)]
pub struct TrackAudit {
    /// The net-wall model (a pen without posts) fits no cage centre: its
    /// measurements are not judged by one.
    wall: bool,
    recent: VecDeque<(u64, bool)>,
    last_taken_seq: u64,
    tracked: bool,
    wrong_valid: u64,
    wrong_used_tracked: u64,
    rejected: u32,
    track_sq: f64,
    track_n: u64,
    meas_sq: f64,
    meas_n: u64,
    /// The true post lattice: spacing 2π / n, phase (the map's plus
    /// `scene.map_post_rotation_deg`) and radius of the post circle.
    lattice: Option<(f64, f64, f64)>,
    lattice_sq: f64,
    lattice_n: u64,
}

/// The audit's figures (metrics.json `track`).
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct TrackSummary {
    /// A track ran (`track.enabled`).
    pub enabled: bool,
    /// Valid measurements whose centre was > 0.5 m from the truth.
    pub wrong_valid: u64,
    /// Of those, the ones guidance used.
    pub wrong_used: u64,
    /// Measurements the track's gate rejected.
    pub rejected: u32,
    /// RMSE of the track's distance (carried to the ground-truth instant
    /// with its rate) against Eq. 6.11's true distance, over every control
    /// step with a track, m.
    pub track_distance_rmse_m: Option<f64>,
    /// RMSE of the valid measurements' corrected distance against the true
    /// distance at their pings, m (the same run, for comparison).
    pub measured_distance_rmse_m: Option<f64>,
    /// RMS, over every control step with a track, of how far along the
    /// post circle guidance's remembered posts (`track_post_phase_rad`)
    /// stand from the true ones, m (issue 16 item 6).
    #[serde(default)]
    pub post_lattice_rmse_m: Option<f64>,
}

impl TrackAudit {
    /// An audit of a detector that fits the net wall (`wall`) or the post
    /// circle.
    pub fn new(wall: bool) -> Self {
        Self {
            wall,
            ..Self::default()
        }
    }

    /// The true lattice of `post_count` posts on a circle of radius
    /// `radius_m`, post 0 at bearing `phase_rad` from north (none without
    /// posts).
    pub fn with_posts(mut self, post_count: u32, phase_rad: f64, radius_m: f64) -> Self {
        self.lattice = (post_count > 0 && !self.wall).then(|| {
            (
                std::f64::consts::TAU / f64::from(post_count),
                phase_rad,
                radius_m,
            )
        });
        self
    }

    /// A measurement: its `frame_seq`, validity, centre error and the
    /// corrected distance's error against the truth at its ping (NaN when
    /// unknown).
    pub fn on_measurement(&mut self, frame_seq: u64, valid: bool, centre_err_m: f64, d_err_m: f64) {
        if !valid || self.wall {
            return;
        }
        let wrong = centre_err_m > WRONG_CENTRE_M;
        self.wrong_valid += u64::from(wrong);
        if self.recent.len() == RECENT {
            self.recent.pop_front();
        }
        self.recent.push_back((frame_seq, wrong));
        if d_err_m.is_finite() {
            self.meas_sq += d_err_m * d_err_m;
            self.meas_n += 1;
        }
    }

    /// References as they arrive: a new `track_frame_seq` is a measurement
    /// the track (and so guidance) took in.
    pub fn on_references(&mut self, r: &References) {
        if r.track_state == track_state::OFF {
            return;
        }
        self.tracked = true;
        self.rejected = self.rejected.max(r.track_rejected);
        if r.track_frame_seq != 0 && r.track_frame_seq != self.last_taken_seq {
            self.last_taken_seq = r.track_frame_seq;
            if let Some((_, wrong)) = self.recent.iter().find(|(s, _)| *s == r.track_frame_seq) {
                self.wrong_used_tracked += u64::from(*wrong);
            }
        }
    }

    /// A control step's truth: the references in force and the true
    /// distance at `stamp_ns`.
    pub fn on_truth(&mut self, r: Option<&References>, stamp_ns: u64, d_actual_m: f64) {
        let Some(r) = r else { return };
        if r.track_state != track_state::TRACKING {
            return;
        }
        if let (Some((spacing, phase, radius)), true) =
            (self.lattice, r.track_post_phase_rad.is_finite())
        {
            let d = (r.track_post_phase_rad - phase + spacing / 2.0).rem_euclid(spacing)
                - spacing / 2.0;
            self.lattice_sq += (radius * d).powi(2);
            self.lattice_n += 1;
        }
        if !d_actual_m.is_finite() {
            return;
        }
        let dt = ns_to_s(stamp_ns) - ns_to_s(r.header.stamp_ns);
        let d = r.track_distance_m + r.track_distance_rate_mps * dt;
        if d.is_finite() {
            self.track_sq += (d - d_actual_m).powi(2);
            self.track_n += 1;
        }
    }

    /// The figures.
    pub fn summary(&self) -> TrackSummary {
        let rmse = |sq: f64, n: u64| (n > 0).then(|| (sq / n as f64).sqrt());
        TrackSummary {
            enabled: self.tracked,
            wrong_valid: self.wrong_valid,
            wrong_used: if self.tracked {
                self.wrong_used_tracked
            } else {
                self.wrong_valid
            },
            rejected: self.rejected,
            track_distance_rmse_m: rmse(self.track_sq, self.track_n),
            measured_distance_rmse_m: rmse(self.meas_sq, self.meas_n),
            post_lattice_rmse_m: rmse(self.lattice_sq, self.lattice_n),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refs(seq: u64, state: u32) -> References {
        References {
            track_frame_seq: seq,
            track_state: state,
            ..Default::default()
        }
    }

    #[test]
    fn wrong_measurements_count_as_used_only_when_the_track_took_them() {
        let mut a = TrackAudit::default();
        a.on_measurement(1, true, 0.1, 0.0);
        a.on_measurement(2, true, 0.9, 0.0);
        a.on_measurement(3, true, 1.2, 0.0);
        a.on_measurement(4, false, f64::NAN, f64::NAN);
        a.on_references(&refs(1, track_state::TRACKING));
        // 2 was rejected: the track still names 1, then takes 3.
        a.on_references(&refs(1, track_state::TRACKING));
        a.on_references(&refs(3, track_state::TRACKING));
        a.on_references(&refs(3, track_state::TRACKING));
        let s = a.summary();
        assert_eq!((s.wrong_valid, s.wrong_used), (2, 1));
        assert!(s.enabled);
    }

    #[test]
    fn without_a_track_every_wrong_valid_measurement_was_used() {
        let mut a = TrackAudit::default();
        a.on_measurement(1, true, 0.9, 0.3);
        a.on_references(&refs(0, track_state::OFF));
        let s = a.summary();
        assert_eq!((s.wrong_valid, s.wrong_used, s.enabled), (1, 1, false));
        assert!((s.measured_distance_rmse_m.unwrap() - 0.3).abs() < 1e-12);
        assert!(s.track_distance_rmse_m.is_none());
    }

    #[test]
    fn a_net_wall_detector_is_not_judged_by_a_centre() {
        let mut a = TrackAudit::new(true);
        a.on_measurement(1, true, 20.0, 0.1);
        let s = a.summary();
        assert_eq!((s.wrong_valid, s.wrong_used), (0, 0));
    }

    #[test]
    fn the_track_distance_is_carried_to_the_truth_instant_with_its_rate() {
        let mut a = TrackAudit::default();
        let mut r = refs(1, track_state::TRACKING);
        r.header.stamp_ns = 1_000_000_000;
        r.track_distance_m = 3.0;
        r.track_distance_rate_mps = -0.5;
        a.on_truth(Some(&r), 1_100_000_000, 2.95);
        assert!(a.summary().track_distance_rmse_m.unwrap() < 1e-9);
    }

    #[test]
    fn the_remembered_lattice_is_judged_along_the_circle_modulo_the_spacing() {
        // 20 posts on r = 6.4 m, truly turned by 3°; guidance remembers
        // 2°, then 22° (one spacing, 18°, beyond 4°): 1° off each time.
        let mut a = TrackAudit::default().with_posts(20, 3f64.to_radians(), 6.4);
        let mut r = refs(1, track_state::TRACKING);
        r.track_post_phase_rad = 2f64.to_radians();
        a.on_truth(Some(&r), 0, f64::NAN);
        r.track_post_phase_rad = 22f64.to_radians();
        a.on_truth(Some(&r), 0, f64::NAN);
        let arc = 6.4 * 1f64.to_radians();
        assert!((a.summary().post_lattice_rmse_m.unwrap() - arc).abs() < 1e-9);
        assert!(TrackAudit::new(true)
            .with_posts(20, 0.0, 6.4)
            .summary()
            .post_lattice_rmse_m
            .is_none());
    }
}
