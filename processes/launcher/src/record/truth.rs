//! The truth the metrics are measured against: the pen as it is (map error,
//! posts leaning in current) and the true vehicle pose at every instant.
//! It turns a GroundTruth into a series [`Sample`] and a detector output
//! into a [`MeasSample`] (what the detector should have found at that ping).

use crate::metrics::{self, MeasSample, Sample};
use netinspect_config::{Config, SceneConfig};
use shared_types::frames::{self, Mount};
use shared_types::{GroundTruth, NetMeasurement};
use std::collections::VecDeque;

/// True poses remembered for [`Truth::pose_at`]: measurements arrive within
/// a few control periods of their ping.
const TRUTH_POSES: usize = 256;

/// The pen as it is and the recent true poses.
pub(super) struct Truth {
    /// The pen as it is (map error, deformation in current): the truth of
    /// the distance metrics.
    structure: netinspect_world::Structure,
    scene: SceneConfig,
    /// Where the sonar sits (`sonar.mount_position_body_m`).
    mount: Mount,
    /// A measurement's truth pose is the one within this of its ping, ns.
    pose_tol_ns: u64,
    /// Recent true vehicle poses (stamp, x, y, yaw): the truth at a ping.
    poses: VecDeque<(u64, [f64; 3])>,
}

impl Truth {
    pub fn new(cfg: &Config, control_period_ns: u64) -> Self {
        Self {
            structure: netinspect_world::Structure::from_config(cfg),
            scene: cfg.scene.clone(),
            mount: Mount::new(cfg.sonar.mount_position_body_m),
            pose_tol_ns: (control_period_ns / 2).max(1),
            poses: VecDeque::new(),
        }
    }

    /// Remembers the true pose of `g`.
    pub fn remember(&mut self, g: &GroundTruth) {
        if self.poses.len() == TRUTH_POSES {
            self.poses.pop_front();
        }
        let p = g.position_ned_m;
        self.poses
            .push_back((g.header.stamp_ns, [p[0], p[1], g.yaw_rad()]));
    }

    /// The series sample of `g` at run time `t_s`, without the references
    /// (the recorder adds those in force).
    pub fn sample(&self, g: &GroundTruth, t_s: f64) -> Sample {
        let sc = &self.scene;
        let p = g.position_ned_m;
        let bv = g.body_velocity_mps;
        // Ground truth: the cage where it really is (map + map error), its
        // post circle at the vehicle's depth (posts lean in current).
        let c = self.structure.post_circle_centre_at(p[2]);
        let r_m = sc.post_radius_m();
        Sample {
            t_s,
            x_m: p[0],
            y_m: p[1],
            z_m: p[2],
            yaw_rad: g.yaw_rad(),
            u_mps: bv[0],
            v_mps: bv[1],
            r_radps: g.yaw_rate_radps(),
            uc_mps: g.current_body_mps[0],
            vc_mps: g.current_body_mps[1],
            d_actual_m: metrics::d_actual(p[0], p[1], c, r_m),
            yaw_ideal_rad: metrics::yaw_ideal(p[0], p[1], c),
            post_clearance_m: metrics::post_clearance(
                p[0],
                p[1],
                &sc.true_post_positions_ned_m(c),
                sc.post_diameter_m,
            ),
            rpm: [
                g.thruster_rpm[0],
                g.thruster_rpm[1],
                g.thruster_rpm[2],
                g.thruster_rpm[3],
            ],
            ..Default::default()
        }
    }

    /// The true vehicle pose (x, y, yaw) within half a control period of
    /// `stamp_ns`, if still remembered.
    fn pose_at(&self, stamp_ns: u64) -> Option<[f64; 3]> {
        self.poses
            .iter()
            .rev()
            .find(|(t, _)| t.abs_diff(stamp_ns) <= self.pose_tol_ns)
            .map(|(_, p)| *p)
    }

    /// The sample of detector output `m` at run time `t_s`: its distances
    /// and the error of its centre against the truth. `depth_m` is the
    /// vehicle's last true depth, for a measurement without a ping pose.
    pub fn measurement(&self, m: &NetMeasurement, t_s: f64, depth_m: f64) -> MeasSample {
        let sc = &self.scene;
        // The true cage (map + map error), its post circle at the ping's
        // depth (posts lean in current): what the detector should find.
        let z = if m.ping_pose_valid == 1 {
            m.ping_position_ned_m()[2]
        } else {
            depth_m
        };
        let c = self.structure.post_circle_centre_at(z);
        // Truth at ping time: the true vehicle pose of that instant (the
        // frame carries navigation's, which drifts); without one, the pose
        // carried by the measurement (sonar pose).
        let truth = self.pose_at(m.header.stamp_ns);
        let (d_act, cerr) = if truth.is_some() || m.ping_pose_valid == 1 {
            let (v, yaw) = match truth {
                Some([x, y, yaw]) => ([x, y], yaw),
                None => {
                    let [sx, sy, _] = m.ping_position_ned_m();
                    let yaw = m.ping_yaw_rad();
                    (self.mount.vehicle_ned([sx, sy], yaw), yaw)
                }
            };
            // {U} position of the sonar, then of the centre it saw in {M}
            // (each summed left to right, as the sonar renders).
            let [sx, sy, _] = self.mount.sonar_position_ned([v[0], v[1], 0.0], yaw);
            let est = frames::body_to_ned([sx, sy], yaw, m.center_m);
            (
                metrics::d_actual(v[0], v[1], c, sc.post_radius_m()),
                ((est[0] - c[0]).powi(2) + (est[1] - c[1]).powi(2)).sqrt(),
            )
        } else {
            (f64::NAN, f64::NAN)
        };
        MeasSample {
            t_s,
            valid: m.valid == 1,
            d_m: m.distance_m,
            d_corr_m: m.distance_corrected_m,
            d_actual_m: d_act,
            center_err_m: if m.valid == 1 { cerr } else { f64::NAN },
            reason: m.reason,
            n_points: m.n_points,
            pole: m.pole_detected == 1,
        }
    }
}
