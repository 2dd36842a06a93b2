//! What one frame yields ([`Detection`], converted into the published
//! [`NetMeasurement`] by [`Detection::to_measurement`]) and the intermediate
//! images of `--dump` ([`Dump`]).

use shared_types::{stage, NetMeasurement, SonarFrame};

use crate::GrayCanvas;

/// Everything one frame yields: the fields of [`NetMeasurement`] but the
/// header, frame sequence and ping pose (which come from the frame, see
/// [`Detection::to_measurement`]), and the detector's own diagnostics
/// (evidence, acquisition, post count) that the message does not carry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Detection {
    /// The estimate may be used.
    pub valid: bool,
    /// Code of [`shared_types::invalid_reason`].
    pub reason: u32,
    /// Centre (a, b) on the canvas of the circle fitted to the returns,
    /// px: the circle of the posts' faces towards the sonar.
    pub center_px: [f64; 2],
    /// The cage's centre (the circle of the posts' axes) in {M}: x
    /// forward, y starboard, m; `center_px` moved one post radius away from
    /// the sonar.
    pub center_m: [f64; 2],
    /// Bearing to the centre (Eq. 5.26), rad, positive to starboard.
    pub alpha_rad: f64,
    /// Distance to the nearest blob (Eq. 4.24 + 4.3; with
    /// `post_leading_edge` at the peak of its front, not its nearest
    /// pixel), m.
    pub distance_m: f64,
    /// `distance_m − f(γ)` (Eq. 6.13), m; the model's distance (vehicle
    /// centre to the posts' circle about `center_m`) where the two disagree
    /// by more than `evidence_band_m`.
    pub distance_corrected_m: f64,
    /// γ of the nearest blob (Eq. 6.12), rad.
    pub gamma_rad: f64,
    /// Centroid of the nearest blob, px.
    pub nearest_blob_px: [f64; 2],
    /// MSE of the final fit (Eq. 4.20), px².
    pub mse_px2: f64,
    /// Points of the final fit.
    pub n_points: u32,
    /// Blobs at least `min_blob_area_px` large.
    pub n_blobs: u32,
    /// The pole of Section 4.4.3 was detected.
    pub pole_detected: bool,
    /// Blobs excluded as poles.
    pub n_poles: u32,
    /// LM residual evaluations of the final fit.
    pub lm_iterations: u32,
    /// Inner-point filter rounds run.
    pub filter_rounds: u32,
    /// Evidence (issue 16): angular span of the fitted circle supported by
    /// returns within its band, degrees (0 when not computed).
    pub support_deg: f64,
    /// Evidence: grey contrast of the band against the water outside it.
    pub contrast_grey: f64,
    /// Evidence: share of the fan white after the threshold.
    pub white_share: f64,
    /// The lowest and highest ξ of Eq. 4.8 this frame used (the same
    /// with one ξ for the fan; the CFAR along range's span otherwise),
    /// grey; [0, 0] when the frame was rejected before the threshold.
    pub xi_grey: [u8; 2],
    /// The thesis's distance (Eq. 4.24) to the nearest blob of any kind, m.
    pub thesis_distance_m: f64,
    /// Hypotheses refined by an acquisition (0 = tracking, one fit).
    pub hypotheses: u32,
    /// An acquisition chose a search peak's circle (over the prior or the
    /// track, or with neither), not the prior's or the track's; false when
    /// tracking.
    pub from_search: bool,
    /// The circle was refitted to the posts the threshold missed
    /// ([`crate::Detector`]'s `fit_to_local_returns`), not fitted to the
    /// blobs alone.
    pub local_refit: bool,
    /// Acquisition: separate returns the chosen circle explains (see
    /// [`crate::evidence::blobs_on_circle`]), plus its supported arc / 360°; 0 when
    /// tracking.
    pub acquire_score: f64,
    /// Separate returns the circle explains (posts on the lattice, see
    /// [`crate::Detector::lattice_on`]); 0 when not computed.
    pub returns: f64,
    /// Sites of that lattice in the sonar's fan (where a post would be
    /// seen); 0 when not computed.
    pub sites_visible: u32,
    /// Phase of the post lattice in {M} (see [`NetMeasurement::post_phase_rad`]),
    /// rad; NaN without one.
    pub post_phase_rad: f64,
    /// ns per stage, [`shared_types::stage`] indices. In the fused fast path
    /// the threshold is part of BILATERAL and THRESHOLD is 0.
    pub stage_ns: [u64; stage::COUNT],
}

impl Detection {
    /// An invalid detection for `reason`: every estimate NaN.
    pub(crate) fn invalid(reason: u32) -> Self {
        Self {
            valid: false,
            reason,
            center_px: [f64::NAN; 2],
            center_m: [f64::NAN; 2],
            alpha_rad: f64::NAN,
            distance_m: f64::NAN,
            distance_corrected_m: f64::NAN,
            gamma_rad: f64::NAN,
            nearest_blob_px: [f64::NAN; 2],
            mse_px2: f64::NAN,
            thesis_distance_m: f64::NAN,
            from_search: false,
            local_refit: false,
            post_phase_rad: f64::NAN,
            ..Self::default()
        }
    }

    /// The measurement of `frame`: this detection with the frame's stamp,
    /// sequence and ping pose (`publish_ns` is left to the publisher). The
    /// one conversion of a [`Detection`] into a [`NetMeasurement`] (the
    /// detector process and the tools that publish or record one).
    pub fn to_measurement(&self, frame: &SonarFrame) -> NetMeasurement {
        let mut m = NetMeasurement {
            center_px: self.center_px,
            center_m: self.center_m,
            alpha_rad: self.alpha_rad,
            distance_m: self.distance_m,
            distance_corrected_m: self.distance_corrected_m,
            gamma_rad: self.gamma_rad,
            nearest_blob_px: self.nearest_blob_px,
            mse_px2: self.mse_px2,
            stage_ns: self.stage_ns,
            valid: u32::from(self.valid),
            reason: self.reason,
            n_points: self.n_points,
            n_blobs: self.n_blobs,
            pole_detected: u32::from(self.pole_detected),
            n_poles: self.n_poles,
            lm_iterations: self.lm_iterations,
            thesis_distance_m: self.thesis_distance_m,
            post_phase_rad: self.post_phase_rad,
            frame_seq: frame.header.seq,
            ping_pose_valid: frame.pose_valid,
            ..NetMeasurement::default()
        };
        m.set_ping_pose(frame.pose_position_ned_m(), frame.pose_yaw_rad());
        m.header.stamp_ns = frame.header.stamp_ns;
        m
    }
}

/// Intermediate images and geometry of one frame, for `--dump` and overlays.
#[derive(Debug, Clone, Default)]
pub struct Dump {
    /// Grey canvas.
    pub gray: GrayCanvas,
    /// Full bilateral filter output.
    pub bilateral: GrayCanvas,
    /// Binary image (Eq. 4.8).
    pub binary: GrayCanvas,
    /// Points of the final fit, px.
    pub points: Vec<[f64; 2]>,
    /// Centroids of all blobs, px, and their areas.
    pub blobs: Vec<([f64; 2], u32)>,
    /// Centroids of the blobs excluded as poles, px (the first is the pole).
    pub poles: Vec<[f64; 2]>,
    /// Fitted centre before the pole adjustment, px.
    pub center_before_adjust_px: Option<[f64; 2]>,
    /// Circle radius r_px.
    pub radius_px: f64,
    /// The initial condition used, px.
    pub prior_px: [f64; 2],
}
