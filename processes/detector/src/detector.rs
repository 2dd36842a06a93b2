//! The per-frame pipeline of Sections 4.3–4.5 and 6.1.8.

use std::time::Instant;

use netinspect_config::{
    Acquisition, DetectorConfig, FitEstimator, SceneConfig, SonarConfig, WallShape,
};
use shared_types::{invalid_reason, stage, NetMeasurement, SonarFrame};

use crate::acquire::{circle_candidates, HoughParams, FULL_WEIGHT_AREA_PX};
use crate::bilateral::{threshold, Accumulation, Bilateral};
use crate::blobs::{label_blobs, Blob};
use crate::cfar::RangeCfar;
use crate::evidence;
use crate::fit::{fit_tukey, fit_with_inner_filter, FilteredFit};
use crate::wall::{fit_wall, WallModel, WallParams, WallPrior, WallReject};
use crate::{DetectError, GrayCanvas, ScanConverter};

/// Everything one frame yields (all of [`NetMeasurement`] but the header,
/// frame sequence and ping pose, which the caller copies from the frame).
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
    /// Distance to the nearest blob (Eq. 4.24 + 4.3), m.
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
    /// Acquisition: separate returns the chosen circle explains (see
    /// [`evidence::blobs_on_circle`]), plus its supported arc / 360°; 0 when
    /// tracking.
    pub acquire_score: f64,
    /// Separate returns the circle explains (posts on the lattice, see
    /// [`Detector::lattice_on`]); 0 when not computed.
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
    fn invalid(reason: u32) -> Self {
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
            post_phase_rad: f64::NAN,
            ..Self::default()
        }
    }

    /// Copies the detection into a measurement (header, `frame_seq` and
    /// `ping_pose*` are left to the caller).
    pub fn write_to(&self, m: &mut NetMeasurement) {
        m.center_px = self.center_px;
        m.center_m = self.center_m;
        m.alpha_rad = self.alpha_rad;
        m.distance_m = self.distance_m;
        m.distance_corrected_m = self.distance_corrected_m;
        m.gamma_rad = self.gamma_rad;
        m.nearest_blob_px = self.nearest_blob_px;
        m.mse_px2 = self.mse_px2;
        m.stage_ns = self.stage_ns;
        m.valid = u32::from(self.valid);
        m.reason = self.reason;
        m.n_points = self.n_points;
        m.n_blobs = self.n_blobs;
        m.pole_detected = u32::from(self.pole_detected);
        m.n_poles = self.n_poles;
        m.lm_iterations = self.lm_iterations;
        m.thesis_distance_m = self.thesis_distance_m;
        m.post_phase_rad = self.post_phase_rad;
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

/// Eq. 4.16–4.18: the cage centre on the canvas from the vehicle pose.
/// `mount_body` is the sonar position in {B} (only x, y are used); the canvas
/// is the thesis's 512 × 598 with the sonar at (256, 598).
pub fn prior_from_pose(
    cage_center_ned: [f64; 2],
    vehicle_xy: [f64; 2],
    yaw_rad: f64,
    mount_body: [f64; 3],
    m_per_px: f64,
) -> [f64; 2] {
    let (dn, de) = (
        cage_center_ned[0] - vehicle_xy[0],
        cage_center_ned[1] - vehicle_xy[1],
    );
    let (s, c) = yaw_rad.sin_cos();
    // ^B C = R_U^B (^U C − ^U P), R_U^B = R_z(ψ)ᵀ.
    let bx = c * dn + s * de;
    let by = -s * dn + c * de;
    let m = [bx - mount_body[0], by - mount_body[1]];
    m_to_px(m, m_per_px)
}

/// A tracked circle that explains this many returns more than an acquired
/// one needs (`detector.acquire_min_returns`) is a cage: the track's check
/// keeps it (a wrong lock, on a circle through a few fish or the net band,
/// explains fewer).
const TRACK_KEEP_MARGIN_BLOBS: f64 = 2.0;

/// {M} metres → canvas px (Eq. 4.18/4.19).
pub fn m_to_px(m: [f64; 2], m_per_px: f64) -> [f64; 2] {
    let (w, h) = canvas_dims();
    [m[1] / m_per_px + w / 2.0, -m[0] / m_per_px + h]
}

/// Canvas px → {M} metres (inverse of [`m_to_px`]).
pub fn px_to_m(p: [f64; 2], m_per_px: f64) -> [f64; 2] {
    let (w, h) = canvas_dims();
    [(h - p[1]) * m_per_px, (p[0] - w / 2.0) * m_per_px]
}

fn canvas_dims() -> (f64, f64) {
    (
        shared_types::CANVAS_WIDTH_PX as f64,
        shared_types::CANVAS_HEIGHT_PX as f64,
    )
}

/// Least-squares quadratic f(γ) = c0 + c1 γ + c2 γ² through `(γ, error)`
/// samples (Fig. 6.3b), for the correction of Eq. 6.13.
pub fn fit_distance_correction(samples: &[(f64, f64)]) -> Result<[f64; 3], DetectError> {
    let good: Vec<(f64, f64)> = samples
        .iter()
        .copied()
        .filter(|(g, e)| g.is_finite() && e.is_finite())
        .collect();
    if good.len() < 3 {
        return Err(DetectError::Degenerate(format!(
            "{} finite samples, need at least 3",
            good.len()
        )));
    }
    let a = nalgebra::DMatrix::from_fn(good.len(), 3, |i, j| good[i].0.powi(j as i32));
    let b = nalgebra::DVector::from_iterator(good.len(), good.iter().map(|s| s.1));
    let svd = a.svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    if smax.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) || smin <= smax * 1e-10 {
        return Err(DetectError::Degenerate(
            "gamma samples do not determine a quadratic (fewer than 3 distinct values)".into(),
        ));
    }
    let x = svd
        .solve(&b, smax * 1e-12)
        .map_err(|e| DetectError::Degenerate(e.to_string()))?;
    Ok([x[0], x[1], x[2]])
}

fn ns(t: Instant) -> u64 {
    t.elapsed().as_nanos().min(u128::from(u64::MAX)) as u64
}

/// The detector: configuration, cached tables and the previous estimate
/// (the next initial condition, Section 4.4.1).
#[derive(Debug)]
pub struct Detector {
    cfg: DetectorConfig,
    m_per_px: f64,
    r_px: f64,
    d_pole_px: f64,
    converter: ScanConverter,
    bilateral: Bilateral,
    gray: GrayCanvas,
    binary: GrayCanvas,
    previous_px: Option<[f64; 2]>,
    /// Invalid detections since the last valid one.
    misses: u32,
    /// Pings since the last acquisition search.
    since_search: u32,
    /// Angle between neighbouring posts seen from the centre, rad.
    post_step_rad: f64,
    /// A post's radius, px: how far its face towards the sonar, which
    /// returns the echo, lies in front of its axis (0 without posts).
    face_px: f64,
    /// The sonar's position on the vehicle, body x and y, m.
    mount_body_m: [f64; 2],
    /// Net-wall mode (issue 17): the wall model's parameters.
    wall: Option<WallParams>,
    /// The last valid wall: distance from the sonar (px) and bearing of
    /// its normal (rad).
    previous_wall: Option<(f64, f64)>,
    /// The CFAR along range (`detector.threshold_range_rings` > 1).
    cfar: Option<RangeCfar>,
    /// The scan geometry (converter rebuild) whose fan `cfar` counts;
    /// `None`: a canvas, its nonzero pixels.
    cfar_fan: Option<u64>,
}

impl Detector {
    /// A detector for the thesis canvas of the sonar `sonar` (its range and
    /// its mount on the vehicle).
    pub fn new(
        cfg: &DetectorConfig,
        scene: &SceneConfig,
        sonar: &SonarConfig,
    ) -> Result<Self, DetectError> {
        let range_max_m = sonar.range_max_m;
        let bad = |name: &'static str, v: f64| DetectError::BadParameter {
            name,
            message: format!("{v}"),
        };
        if !(range_max_m.is_finite() && range_max_m > 0.0) {
            return Err(bad("range_max_m", range_max_m));
        }
        let m_per_px = range_max_m / shared_types::CANVAS_HEIGHT_PX as f64;
        let r_m = scene.post_radius_m();
        if !(r_m.is_finite() && r_m > 0.0) {
            return Err(bad("scene.post_circle_diameter_m", r_m * 2.0));
        }
        let limits = netinspect_config::named_fields!("detector.", cfg;
            mse_threshold_px2, d_max_px, d_critical_m,
            d_pole_tolerance_px, max_center_jump_m, fit_gate_m);
        for (name, v) in limits {
            if !v.is_finite() || v < 0.0 {
                return Err(bad(name, v));
            }
        }
        if !(0.0..=1.0).contains(&cfg.inner_filter_min_keep) {
            return Err(bad(
                "detector.inner_filter_min_keep",
                cfg.inner_filter_min_keep,
            ));
        }
        if cfg.distance_correction.iter().any(|c| !c.is_finite()) {
            return Err(bad("detector.distance_correction", f64::NAN));
        }
        Ok(Self {
            cfg: cfg.clone(),
            m_per_px,
            r_px: r_m / m_per_px,
            d_pole_px: scene.post_spacing_m() / m_per_px,
            converter: ScanConverter::thesis(range_max_m)?,
            bilateral: Bilateral::new(
                cfg.bilateral_d,
                cfg.bilateral_sigma_color,
                cfg.bilateral_sigma_space,
                Accumulation::Auto,
            )?,
            gray: GrayCanvas::thesis(),
            binary: GrayCanvas::thesis(),
            previous_px: None,
            misses: 0,
            since_search: 0,
            post_step_rad: if scene.post_count > 0 {
                std::f64::consts::TAU / f64::from(scene.post_count)
            } else {
                0.0
            },
            mount_body_m: [
                sonar.mount_position_body_m[0],
                sonar.mount_position_body_m[1],
            ],
            face_px: if scene.post_count > 0 {
                0.5 * scene.post_diameter_m.max(0.0) / m_per_px
            } else {
                0.0
            },
            wall: Self::wall_params(cfg, scene, m_per_px)?,
            previous_wall: None,
            cfar: (cfg.threshold_range_rings > 1 && cfg.threshold_false_alarm > 0.0).then(|| {
                let (w, h) = canvas_dims();
                RangeCfar::new(
                    w as usize,
                    h as usize,
                    range_max_m / m_per_px,
                    cfg.threshold_range_rings as usize,
                )
            }),
            cfar_fan: None,
        })
    }

    /// The wall model when `detector.model` (or, for `auto`, a pen without
    /// posts) asks for net following.
    fn wall_params(
        cfg: &DetectorConfig,
        scene: &SceneConfig,
        m_per_px: f64,
    ) -> Result<Option<WallParams>, DetectError> {
        if !cfg.model.fits_wall(scene.post_count) {
            return Ok(None);
        }
        let model = match cfg.wall_shape {
            WallShape::Line => WallModel::Line,
            WallShape::Arc => {
                let r = scene.net_equator_radius_m;
                if !(r.is_finite() && r > 0.0) {
                    return Err(DetectError::BadParameter {
                        name: "scene.net_equator_radius_m",
                        message: format!("{r} (the wall arc's radius must be > 0)"),
                    });
                }
                WallModel::Arc { r_px: r / m_per_px }
            }
        };
        Ok(Some(WallParams {
            model,
            band_px: cfg.wall_band_m / m_per_px,
            iterations: cfg.wall_ransac_iterations,
            min_span_rad: cfg.wall_min_span_deg.to_radians(),
            min_fill: cfg.wall_min_fill,
            min_length_px: cfg.wall_min_length_m / m_per_px,
        }))
    }

    /// Metres per canvas pixel.
    pub fn m_per_px(&self) -> f64 {
        self.m_per_px
    }
    /// r_px of Eq. 4.10.
    pub fn radius_px(&self) -> f64 {
        self.r_px
    }
    /// d_pole in px.
    pub fn pole_spacing_px(&self) -> f64 {
        self.d_pole_px
    }
    /// The previous valid estimate (next initial condition), px.
    pub fn previous_px(&self) -> Option<[f64; 2]> {
        self.previous_px
    }
    /// Sets or clears the stored initial condition, px.
    pub fn set_previous_px(&mut self, p: Option<[f64; 2]>) {
        self.previous_px = p;
        self.misses = 0;
    }
    /// A prior in {M} metres converted to px (for `--prior-center-m`).
    pub fn prior_from_m(&self, center_m: [f64; 2]) -> [f64; 2] {
        m_to_px(center_m, self.m_per_px)
    }
    /// The scan converter (e.g. to inspect rebuilds).
    pub fn converter(&self) -> &ScanConverter {
        &self.converter
    }
    /// The bilateral filter (e.g. `last_evaluated`).
    pub fn bilateral(&self) -> &Bilateral {
        &self.bilateral
    }

    /// Scan-converts and processes one polar frame.
    pub fn process_frame(&mut self, frame: &SonarFrame, prior_px: Option<[f64; 2]>) -> Detection {
        let t0 = Instant::now();
        let mut gray = std::mem::take(&mut self.gray);
        let res = self.converter.convert(frame, &mut gray);
        let scan_ns = ns(t0);
        let fan = Some(self.converter.fan_pixels());
        let mut det = match res {
            Ok(()) => self.run(&gray, fan, prior_px, None),
            Err(_) => Detection::invalid(invalid_reason::BAD_FRAME),
        };
        self.gray = gray;
        det.stage_ns[stage::SCAN_CONVERSION] = scan_ns;
        det.stage_ns[stage::TOTAL] = ns(t0);
        det
    }

    /// Processes a Cartesian 512 × 598 canvas.
    pub fn process_canvas(&mut self, canvas: &GrayCanvas, prior_px: Option<[f64; 2]>) -> Detection {
        let t0 = Instant::now();
        let mut det = self.run(canvas, None, prior_px, None);
        det.stage_ns[stage::TOTAL] = ns(t0);
        det
    }

    /// [`Detector::process_canvas`] also returning the intermediate images
    /// (full bilateral filter, computed separately) and fit geometry.
    pub fn process_canvas_with_dump(
        &mut self,
        canvas: &GrayCanvas,
        prior_px: Option<[f64; 2]>,
    ) -> (Detection, Dump) {
        let t0 = Instant::now();
        let mut dump = Dump {
            gray: canvas.clone(),
            radius_px: self.r_px,
            ..Dump::default()
        };
        let mut det = self.run(canvas, None, prior_px, Some(&mut dump));
        det.stage_ns[stage::TOTAL] = ns(t0);
        (det, dump)
    }

    /// [`Detector::process_frame`] with the dump of
    /// [`Detector::process_canvas_with_dump`].
    pub fn process_frame_with_dump(
        &mut self,
        frame: &SonarFrame,
        prior_px: Option<[f64; 2]>,
    ) -> (Detection, Dump) {
        let mut gray = GrayCanvas::thesis();
        let t0 = Instant::now();
        if self.converter.convert(frame, &mut gray).is_err() {
            return (
                Detection::invalid(invalid_reason::BAD_FRAME),
                Dump::default(),
            );
        }
        let scan_ns = ns(t0);
        let (mut det, dump) = self.process_canvas_with_dump(&gray, prior_px);
        det.stage_ns[stage::SCAN_CONVERSION] = scan_ns;
        det.stage_ns[stage::TOTAL] += scan_ns;
        (det, dump)
    }

    /// `fan_px`: pixels of the sonar's fan on the canvas, when known.
    fn run(
        &mut self,
        canvas: &GrayCanvas,
        fan_px: Option<usize>,
        prior_px: Option<[f64; 2]>,
        dump: Option<&mut Dump>,
    ) -> Detection {
        if let Some(c) = &mut self.cfar {
            let want = fan_px.map(|_| self.converter.rebuilds());
            if self.cfar_fan != want {
                c.set_fan(fan_px.map(|_| self.converter.fan_pixel_indices()));
                self.cfar_fan = want;
            }
        }
        let det = self.detect(canvas, fan_px, prior_px, dump);
        if det.valid {
            self.previous_px = Some(det.center_px);
            self.misses = 0;
        } else {
            self.misses = self.misses.saturating_add(1);
        }
        det
    }

    fn detect(
        &mut self,
        canvas: &GrayCanvas,
        fan_px: Option<usize>,
        prior_px: Option<[f64; 2]>,
        mut dump: Option<&mut Dump>,
    ) -> Detection {
        let (w, h) = canvas_dims();
        if canvas.width() != w as usize || canvas.height() != h as usize {
            return Detection::invalid(invalid_reason::BAD_FRAME);
        }
        // Evidence (issue 16): is there an image at all?
        // The CFAR threshold reads the frame's histogram; the frame's
        // counts then come from it too (one pass).
        let t_xi = Instant::now();
        let hist = (self.cfg.threshold_false_alarm > 0.0).then(|| match &mut self.cfar {
            Some(c) => c.count(canvas),
            None => crate::bilateral::grey_histogram(canvas),
        });
        let stats = match &hist {
            Some(h) => evidence::frame_stats_of(h, fan_px),
            None => evidence::frame_stats(canvas, fan_px),
        };
        if let Some(r) = evidence::frame_reason(
            &stats,
            self.cfg.blank_share,
            self.cfg.saturated_share,
            self.cfg.threshold,
        ) {
            return Detection::invalid(r);
        }
        let mut stage_ns = [0u64; stage::COUNT];
        let sonar = [w / 2.0, h];

        // Bilateral + threshold (Eq. 4.5–4.8); ξ fixed, at the water's
        // false-alarm share (a Weibull CFAR) or over the water's level.
        let xi = if let Some(h) = &hist {
            crate::bilateral::weibull_threshold(
                h,
                fan_px,
                self.cfg.threshold,
                self.cfg.threshold_false_alarm,
                self.cfg.threshold_floor_above_median_grey,
            )
        } else {
            crate::bilateral::frame_threshold_at(
                canvas,
                fan_px,
                self.cfg.threshold,
                self.cfg.threshold_above_median_grey,
                self.cfg.threshold_level_quantile,
            )
        };
        // Along range: each ring's own ξ, the whole fan's where it has none.
        let xi_map = match (&mut self.cfar, &hist) {
            (Some(c), Some(_)) => Some(c.thresholds(
                xi,
                self.cfg.threshold_false_alarm,
                self.cfg.threshold_floor_above_median_grey,
            )),
            _ => None,
        };
        let xi_grey = xi_map.as_ref().map_or([xi, xi], |m| {
            [
                m.iter().copied().min().unwrap_or(xi),
                m.iter().copied().max().unwrap_or(xi),
            ]
        });
        // The threshold stage: ξ's computation (and, with a dump, the
        // thresholding of the full filter's image).
        stage_ns[stage::THRESHOLD] = ns(t_xi);
        let t = Instant::now();
        let mut binary = std::mem::take(&mut self.binary);
        if let Some(d) = dump.as_deref_mut() {
            let mut bf = GrayCanvas::thesis();
            self.bilateral.filter(canvas, &mut bf);
            stage_ns[stage::BILATERAL] = ns(t);
            let t = Instant::now();
            binary = match xi_map {
                Some(m) => crate::cfar::threshold_map(&bf, m),
                None => threshold(&bf, xi),
            };
            stage_ns[stage::THRESHOLD] += ns(t);
            d.bilateral = bf;
            d.binary = binary.clone();
        } else {
            match xi_map {
                Some(m) => self.bilateral.filter_threshold_map(canvas, m, &mut binary),
                None => self.bilateral.filter_threshold(canvas, xi, &mut binary),
            }
            stage_ns[stage::BILATERAL] = ns(t);
        }

        // Blobs.
        let t = Instant::now();
        let blobs = label_blobs(&binary, self.cfg.min_blob_area_px, sonar);
        self.binary = binary;
        stage_ns[stage::BLOBS] = ns(t);
        // Evidence: a fan mostly white after the threshold is no image of
        // a net, whatever circle fits it.
        let white_share = evidence::white_share(&self.binary, stats.fan_px);
        if self.cfg.max_white_share > 0.0 && white_share > self.cfg.max_white_share {
            let mut det = Detection::invalid(invalid_reason::CLUTTERED);
            det.n_blobs = blobs.len() as u32;
            det.white_share = white_share;
            det.xi_grey = xi_grey;
            det.stage_ns = stage_ns;
            return det;
        }

        if let Some(wp) = self.wall {
            let t = Instant::now();
            let tracking = self.misses < self.cfg.reacquire_after_invalid;
            let prior = self
                .previous_wall
                .filter(|_| tracking)
                .map(|(d, a)| WallPrior {
                    distance_px: d,
                    bearing_rad: a,
                    gate_px: self.cfg.wall_gate_m / self.m_per_px,
                    gate_rad: self.cfg.wall_gate_deg.to_radians(),
                });
            let mut det = self.wall_stage(canvas, &blobs, sonar, &wp, prior.as_ref(), dump);
            self.previous_wall = if det.valid {
                Some((
                    (det.distance_m - self.cfg.wall_distance_offset_m) / self.m_per_px,
                    det.alpha_rad,
                ))
            } else {
                self.previous_wall.filter(|_| tracking)
            };
            stage_ns[stage::FIT] = ns(t);
            det.stage_ns = stage_ns;
            det.white_share = white_share;
            det.xi_grey = xi_grey;
            return det;
        }

        let t = Instant::now();
        // The prior is the cage's centre (the posts' axes); the circle of
        // the returns is the posts' faces, one post radius nearer.
        let prior = prior_px
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .map(|p| self.along_sight(p, sonar, -self.face_px));
        let tracking = self.previous_px.is_some() && self.misses < self.cfg.reacquire_after_invalid;
        let search = self.cfg.acquisition == Acquisition::Search;
        // While tracking, the search runs again every `acquire_check_every`
        // pings with the track as the first hypothesis: a track locked on a
        // wrong circle is corrected, a right one kept.
        let check = tracking
            && self.cfg.acquire_check_every > 0
            && self.since_search + 1 >= self.cfg.acquire_check_every;
        let mut det = if search && (!tracking || check) {
            self.since_search = 0;
            let keep = tracking.then_some(self.cfg.acquire_min_returns + TRACK_KEEP_MARGIN_BLOBS);
            self.acquire(
                canvas,
                &blobs,
                sonar,
                prior.or(self.previous_px),
                keep,
                dump,
            )
        } else {
            self.since_search = self.since_search.saturating_add(1);
            let mut det = self.fit_stage(&blobs, sonar, prior.or(self.previous_px), dump);
            if det.valid {
                self.check_evidence(canvas, &mut det);
            }
            if search && det.valid {
                self.count_posts(
                    canvas,
                    &blobs,
                    sonar,
                    self.cfg.acquire_min_returns,
                    &mut det,
                );
                if det.returns < self.cfg.track_min_returns || self.too_few_of_visible(&det) {
                    det.valid = false;
                    det.reason = invalid_reason::NO_SUPPORT;
                }
            }
            det
        };
        det.post_phase_rad = if det.valid {
            self.post_phase_m(&blobs, det.center_px)
        } else {
            f64::NAN
        };
        stage_ns[stage::FIT] = ns(t);
        stage_ns[stage::SCAN_CONVERSION] = 0;
        det.stage_ns = stage_ns;
        det.white_share = white_share;
        det.xi_grey = xi_grey;
        det
    }

    /// The post lattice of the configured cage: the post circle, the
    /// evidence band, the posts' spacing within the band's angle, compact
    /// blobs only.
    fn lattice(&self) -> evidence::Lattice {
        let band_px = self.cfg.evidence_band_m / self.m_per_px;
        evidence::Lattice {
            r_px: self.r_px,
            band_px,
            spacing_rad: self.post_step_rad,
            tol_rad: band_px / self.r_px,
            max_elongation: self.cfg.post_max_elongation,
        }
    }

    /// The phase of the post lattice on the circle centred at `center`
    /// (px) in {M}: the angle about the centre, from x (forward) towards y
    /// (starboard), of one post, in [0, 2π / `post_count`); NaN without
    /// posts or with fewer than two on the lattice. The fitted circle is
    /// the posts' faces, the axes' circle moved along the line of sight:
    /// the posts' angles about either centre are the same.
    fn post_phase_m(&self, blobs: &[Blob], center: [f64; 2]) -> f64 {
        if self.post_step_rad <= 0.0 {
            return f64::NAN;
        }
        evidence::lattice_phase(blobs, center, &self.lattice())
            // Canvas angle a (x right = starboard, y down = aft) → {M}: a + π/2.
            .map_or(f64::NAN, |(a, _)| {
                (a + std::f64::consts::FRAC_PI_2).rem_euclid(self.post_step_rad)
            })
    }

    /// Acquisition (issue 16 item 4, `detector.acquisition = "search"`): the
    /// prior (if any) and the Hough search's peaks (acquire.rs) are each
    /// refined by the gated fit and checked against the evidence; the
    /// hypothesis whose circle explains the most separate returns (blobs
    /// within `evidence_band_m` of it; ties by supported arc) wins. The prior
    /// keeps its result unless another valid hypothesis, more than
    /// `SAME_CIRCLE_M` from it, explains `PRIOR_MARGIN_BLOBS` more returns;
    /// with `keep_at` (a track being checked) a prior whose circle explains
    /// at least that many returns is kept whatever else the image holds (a
    /// neighbouring cage with more posts in view does not take the track).
    fn acquire(
        &self,
        canvas: &GrayCanvas,
        blobs: &[Blob],
        sonar: [f64; 2],
        prior: Option<[f64; 2]>,
        keep_at: Option<f64>,
        dump: Option<&mut Dump>,
    ) -> Detection {
        const SAME_CIRCLE_M: f64 = 0.5;
        const PRIOR_MARGIN_BLOBS: f64 = 1.0;
        const ACQUIRE_REFITS: usize = 4;
        // Measured (`accuracy --table --n 100`, heavy clutter): with no
        // margin a slid search peak raised no-cage false valid to 4/5/2 %
        // in the 2.5 m rows; with 1, 2/0/0 % as without sliding them.
        const SEARCH_SLIDE_MARGIN_RETURNS: f64 = 1.0;
        let params = HoughParams {
            r_px: self.r_px,
            cell_px: self.cfg.acquire_cell_m / self.m_per_px,
            // A track being checked needs fewer: its circle is the first
            // hypothesis, and the check runs on tracked pings.
            max_candidates: if keep_at.is_some() {
                self.cfg.check_candidates
            } else {
                self.cfg.acquire_candidates
            } as usize,
        };
        let hyps: Vec<[f64; 2]> = prior
            .into_iter()
            .chain(
                circle_candidates(blobs, &params)
                    .into_iter()
                    .map(|c| c.center_px),
            )
            .collect();
        let mut results: Vec<([f64; 2], Detection, f64)> = Vec::with_capacity(hyps.len());
        for (i, h0) in hyps.into_iter().enumerate() {
            // The gate around a coarse hypothesis cuts off part of the
            // returns; refit from the refined centre until it settles.
            let mut h = h0;
            let mut det = self.fit_stage(blobs, sonar, Some(h), None);
            for _ in 0..ACQUIRE_REFITS {
                if !det.valid {
                    break;
                }
                let moved = (det.center_px[0] - h[0]).hypot(det.center_px[1] - h[1]);
                if moved * self.m_per_px < 0.02 {
                    break;
                }
                // A refit that fails (its gate lost the returns) keeps the
                // last valid fit and the hypothesis it came from.
                let next = self.fit_stage(blobs, sonar, Some(det.center_px), None);
                if !next.valid {
                    break;
                }
                h = det.center_px;
                det = next;
            }
            let mut score = f64::NEG_INFINITY;
            if det.valid {
                self.check_evidence(canvas, &mut det);
            }
            if det.valid {
                // A search peak is free enough already (a circle through
                // fish finds posts): its slide must explain one post more
                // than the prior's.
                let slide_min = if prior.is_some() && i == 0 {
                    self.cfg.acquire_min_returns
                } else {
                    self.cfg.acquire_min_returns + SEARCH_SLIDE_MARGIN_RETURNS
                };
                self.count_posts(canvas, blobs, sonar, slide_min, &mut det);
                score = det.returns + det.support_deg / 360.0;
            }
            results.push((h, det, score));
        }
        let best = results
            .iter()
            .enumerate()
            .filter(|(_, r)| r.1.valid)
            .max_by(|a, b| a.1 .2.total_cmp(&b.1 .2))
            .map(|(i, _)| i);
        // Without a valid hypothesis: the one that got furthest names why.
        let furthest = |d: &Detection| match d.reason {
            invalid_reason::LOW_CONTRAST | invalid_reason::NO_SUPPORT => 3,
            invalid_reason::IMPLAUSIBLE => 2,
            invalid_reason::FIT_FAILED => 1,
            _ => 0,
        };
        let chosen = match (prior.is_some(), best) {
            (_, None) => results
                .iter()
                .enumerate()
                .max_by_key(|(i, r)| (furthest(&r.1), std::cmp::Reverse(*i)))
                .map_or(0, |(i, _)| i),
            (true, Some(b)) if results[0].1.valid => {
                let (p, q) = (&results[0], &results[b]);
                let apart_m = (p.1.center_px[0] - q.1.center_px[0])
                    .hypot(p.1.center_px[1] - q.1.center_px[1])
                    * self.m_per_px;
                let solid = keep_at.is_some_and(|k| p.2 >= k);
                if solid || apart_m <= SAME_CIRCLE_M || q.2 <= p.2 + PRIOR_MARGIN_BLOBS {
                    0
                } else {
                    b
                }
            }
            (_, Some(b)) => b,
        };
        let Some(&(h, det, score)) = results.get(chosen) else {
            let mut det = Detection::invalid(invalid_reason::NO_BLOBS);
            det.n_blobs = blobs.len() as u32;
            return det;
        };
        let mut det = match dump {
            // Again with the dump (the same inputs give the same result).
            Some(d) => {
                let mut again = self.fit_stage(blobs, sonar, Some(h), Some(d));
                if again.valid {
                    self.check_evidence(canvas, &mut again);
                    // The chosen hypothesis's post count and its slide.
                    self.place_center(&mut again, blobs, sonar, det.center_px);
                    (again.returns, again.sites_visible) = (det.returns, det.sites_visible);
                }
                again
            }
            None => det,
        };
        det.hypotheses = results.len() as u32;
        det.acquire_score = score.max(0.0);
        // The prior (the map, or the track being checked) is evidence of
        // its own: its circle needs only the tracking minimum.
        let min_returns = if prior.is_some() && chosen == 0 {
            self.cfg.track_min_returns
        } else {
            self.cfg.acquire_min_returns
        };
        if det.valid && (score < min_returns || self.too_few_of_visible(&det)) {
            det.valid = false;
            det.reason = invalid_reason::NO_SUPPORT;
        }
        det
    }

    /// The circle explains fewer than `min_visible_share` of the posts its
    /// lattice puts in the fan.
    fn too_few_of_visible(&self, det: &Detection) -> bool {
        self.cfg.min_visible_share > 0.0
            && det.sites_visible > 0
            && det.returns < self.cfg.min_visible_share * f64::from(det.sites_visible)
    }

    /// Separate returns the circle centred at `center` explains: posts on
    /// the configured spacing (evidence::lattice_returns); without posts,
    /// blobs on the circle (evidence::blobs_on_circle).
    /// With the grey canvas, also the lattice's sites in the fan (see
    /// [`evidence::visible_sites`]; 0 without posts or canvas).
    pub fn lattice_on(
        &self,
        canvas: Option<&GrayCanvas>,
        blobs: &[Blob],
        center: [f64; 2],
    ) -> (f64, u32) {
        let band_px = self.cfg.evidence_band_m / self.m_per_px;
        if self.post_step_rad > 0.0 {
            let (n, phase) = evidence::lattice_returns(blobs, center, &self.lattice());
            let visible = canvas.map_or(0, |g| {
                evidence::visible_sites(g, center, self.r_px, self.post_step_rad, phase)
            });
            (f64::from(n), visible)
        } else {
            (
                evidence::blobs_on_circle(blobs, center, self.r_px, band_px, FULL_WEIGHT_AREA_PX),
                0,
            )
        }
    }

    /// Validity from the image's evidence (evidence.rs): a sparse
    /// thresholded fan, and a fitted circle supported by returns in its band
    /// that stand out from the water outside it.
    fn check_evidence(&self, canvas: &GrayCanvas, det: &mut Detection) {
        let cfg = &self.cfg;
        let fail = |det: &mut Detection, reason| {
            det.valid = false;
            det.reason = reason;
        };
        let band = cfg.evidence_band_m / self.m_per_px;
        let s = evidence::circle_support(
            canvas,
            &self.binary,
            det.center_px,
            self.r_px,
            band,
            0.1 / self.m_per_px,
            0.3 / self.m_per_px,
        );
        det.support_deg = s.span_deg();
        det.contrast_grey = s.contrast();
        if cfg.min_support_deg > 0.0 && det.support_deg < cfg.min_support_deg {
            return fail(det, invalid_reason::NO_SUPPORT);
        }
        if cfg.min_contrast_grey > 0.0 && det.contrast_grey < cfg.min_contrast_grey {
            fail(det, invalid_reason::LOW_CONTRAST);
        }
    }

    /// Net following (issue 17, wall.rs): the net band in front of the
    /// vehicle, fitted to every blob's pixels without a prior. The
    /// measurement is the post-circle one with the wall's geometry: the
    /// centre is the arc's (for a line, the point a pen radius beyond the
    /// net along its normal), so α (Eq. 5.26) is the bearing of the net's
    /// normal; the distance is the model's, along that normal.
    fn wall_stage(
        &self,
        canvas: &GrayCanvas,
        blobs: &[Blob],
        sonar: [f64; 2],
        wp: &WallParams,
        prior: Option<&WallPrior>,
        dump: Option<&mut Dump>,
    ) -> Detection {
        let cfg = &self.cfg;
        let mut det = Detection::invalid(invalid_reason::NO_BLOBS);
        det.n_blobs = blobs.len() as u32;
        let Some(nearest) = blobs
            .iter()
            .min_by(|a, b| a.centroid_dist(sonar).total_cmp(&b.centroid_dist(sonar)))
        else {
            return det;
        };
        // The thesis's distance (Eq. 4.24) for comparison.
        self.set_distance(&mut det, nearest, sonar);
        det.thesis_distance_m = det.distance_m;
        let n_px: usize = blobs.iter().map(|b| b.area as usize).sum();
        let stride = n_px.div_ceil(cfg.max_fit_points.max(1) as usize).max(1);
        let points: Vec<[f64; 2]> = blobs
            .iter()
            .flat_map(|b| b.pixels())
            .step_by(stride)
            .collect();
        det.n_points = points.len() as u32;
        if points.len() < cfg.min_points.max(3) as usize {
            det.reason = invalid_reason::TOO_FEW_POINTS;
            return det;
        }
        let (w, h) = (canvas.width() as f64, canvas.height() as f64);
        let in_view = |q: [f64; 2]| {
            q[0] >= 0.0
                && q[1] >= 0.0
                && q[0] < w
                && q[1] < h
                && canvas.get(q[0] as usize, q[1] as usize) > 0
        };
        let f = match fit_wall(&points, sonar, &in_view, prior, wp) {
            Ok(f) => f,
            Err(e) => {
                det.reason = match e {
                    WallReject::TooFewPoints => invalid_reason::TOO_FEW_POINTS,
                    WallReject::FitFailed => invalid_reason::FIT_FAILED,
                    WallReject::NoSupport { span_rad, .. } => {
                        det.support_deg = span_rad.to_degrees();
                        invalid_reason::NO_SUPPORT
                    }
                };
                return det;
            }
        };
        let center = f.center_px.unwrap_or([
            f.foot_px[0] + f.normal[0] * self.r_px,
            f.foot_px[1] + f.normal[1] * self.r_px,
        ]);
        det.center_px = center;
        det.center_m = px_to_m(center, self.m_per_px);
        // Eq. 5.26.
        det.alpha_rad = (-(sonar[0] - center[0])).atan2(sonar[1] - center[1]);
        det.distance_m = f.distance_px * self.m_per_px + cfg.wall_distance_offset_m;
        // Eq. 6.13's f(γ) corrects the nearest blob's distance; the model's
        // needs none.
        det.distance_corrected_m = det.distance_m;
        det.nearest_blob_px = f.foot_px;
        // Eq. 6.12 at the model's nearest point.
        det.gamma_rad = (sonar[0] - f.foot_px[0]).atan2(sonar[1] - f.foot_px[1]);
        det.mse_px2 = f.mse_px2;
        det.n_points = f.inliers.len() as u32;
        det.support_deg = f.span_rad.to_degrees();
        if let WallModel::Arc { r_px } = wp.model {
            let band = cfg.wall_band_m / self.m_per_px;
            let s = evidence::circle_support(
                canvas,
                &self.binary,
                center,
                r_px,
                band,
                0.1 / self.m_per_px,
                0.3 / self.m_per_px,
            );
            det.contrast_grey = s.contrast();
        }
        if let Some(d) = dump {
            d.blobs = blobs.iter().map(|b| (b.centroid, b.area)).collect();
            d.points = f.inliers;
            d.radius_px = match wp.model {
                WallModel::Arc { r_px } => r_px,
                WallModel::Line => self.r_px,
            };
            d.prior_px = center;
        }
        if cfg.min_contrast_grey > 0.0
            && matches!(wp.model, WallModel::Arc { .. })
            && det.contrast_grey < cfg.min_contrast_grey
        {
            det.reason = invalid_reason::LOW_CONTRAST;
            return det;
        }
        det.valid = true;
        det.reason = invalid_reason::NONE;
        det
    }

    /// Eq. 4.24 (to `blob`), 6.12 and 6.13 into `det`.
    /// Eq. 4.24 with (x_sonar, y_sonar) (the print repeats y_sonar): the
    /// sonar's distance to the blob (its nearest pixel, or its centroid
    /// with `distance_to_centroid`), px.
    fn blob_range_px(&self, blob: &Blob, sonar: [f64; 2]) -> f64 {
        if self.cfg.distance_to_centroid {
            blob.centroid_dist(sonar)
        } else {
            blob.nearest_dist_px
        }
    }

    fn set_distance(&self, det: &mut Detection, blob: &Blob, sonar: [f64; 2]) {
        let cfg = &self.cfg;
        let w_c = blob.centroid;
        det.nearest_blob_px = w_c;
        det.distance_m = self.blob_range_px(blob, sonar) * self.m_per_px;
        // Eq. 6.12.
        det.gamma_rad = (sonar[0] - w_c[0]).atan2(sonar[1] - w_c[1]);
        let [c0, c1, c2] = cfg.distance_correction;
        let g = det.gamma_rad;
        // Eq. 6.13, plus a range-proportional term (improvement: the
        // measurement bias grows with range, +0.05 m at 5 m with f fitted at
        // 2.5 m); 0 = the thesis's f(γ) alone.
        let k = cfg.distance_correction_per_m;
        det.distance_corrected_m =
            det.distance_m - (c0 + c1 * g + c2 * g * g + k * (det.distance_m - 2.5));
    }

    /// `p` moved by `l_px` along the sonar's line of sight through it
    /// (positive: away from the sonar).
    fn along_sight(&self, p: [f64; 2], sonar: [f64; 2], l_px: f64) -> [f64; 2] {
        let (dx, dy) = (p[0] - sonar[0], p[1] - sonar[1]);
        let n = dx.hypot(dy);
        if n < 1e-9 {
            return p;
        }
        [p[0] + l_px * dx / n, p[1] + l_px * dy / n]
    }

    /// Puts the circle's centre at `center` (px) and derives what follows
    /// from it: the cage's centre in metres, the distance and α (Eq. 5.26).
    /// IMPROVEMENT: the sonar's echo of a post comes from its face towards
    /// the sonar, one post radius (`scene.post_diameter_m` / 2) in front of
    /// its axis, near and far posts alike (they all lie within the fan's
    /// ±30° of the line of sight), so the circle fitted to the returns is
    /// the axes' circle moved that far towards the sonar; the cage's centre
    /// is the fitted one moved back. Measured (Table 4.3's poses, typical
    /// clutter): the fitted centre lies 0.11–0.16 m short along the line
    /// of sight, 0.00 m across; the moved one 0.02–0.10 m from the truth.
    /// Along the line of sight α does not change.
    fn place_center(&self, det: &mut Detection, blobs: &[Blob], sonar: [f64; 2], center: [f64; 2]) {
        det.center_px = center;
        det.center_m = px_to_m(self.along_sight(center, sonar, self.face_px), self.m_per_px);
        // IMPROVEMENT (`model_band_m`, issue 16 item 2): the distance is to
        // the nearest blob the fitted circle explains (its nearest pixel
        // within the band of the circle), not to the nearest blob of any
        // kind; `thesis_distance_m` keeps Eq. 4.24 as printed.
        if self.cfg.model_band_m > 0.0 {
            let band = self.cfg.model_band_m / self.m_per_px;
            let on_model = |b: &&Blob| {
                ((b.nearest_px[0] - center[0]).hypot(b.nearest_px[1] - center[1]) - self.r_px).abs()
                    <= band
            };
            if let Some(m) = blobs
                .iter()
                .filter(on_model)
                .min_by(|a, b| a.centroid_dist(sonar).total_cmp(&b.centroid_dist(sonar)))
            {
                self.set_distance(det, m, sonar);
            }
            // The model's own distance: from the vehicle centre to the
            // posts' circle about the cage's centre. A blob whose corrected
            // distance disagrees with it by more than `evidence_band_m` is
            // not the posts (the net hanging inside them, a fish on the
            // band): the model's distance is taken instead.
            let c = det.center_m;
            let [mx, my] = self.mount_body_m;
            let model_m = (c[0] + mx).hypot(c[1] + my) - self.r_px * self.m_per_px;
            if !(det.distance_corrected_m - model_m)
                .abs()
                .le(&self.cfg.evidence_band_m)
            {
                det.distance_corrected_m = model_m;
            }
        }
        // Eq. 5.26.
        det.alpha_rad = (-(sonar[0] - center[0])).atan2(sonar[1] - center[1]);
    }

    /// Counts the posts the valid circle `det` explains (`returns`,
    /// `sites_visible`: [`Self::lattice_on`]). IMPROVEMENT
    /// (`lattice_search_m`): the circle first slides along the sonar's line
    /// of sight, up to that far in steps of `evidence_band_m` / 3, to the
    /// centre whose lattice explains the most posts (the middle of the run
    /// of such slides nearest to none) if that centre explains more than
    /// the fitted one and at least `slide_min` posts (infinite: no slide);
    /// a circle fitted to a net that hangs inside the posts, or is pushed
    /// in by the current, sits beyond the near posts and misses the far
    /// ones.
    fn count_posts(
        &self,
        canvas: &GrayCanvas,
        blobs: &[Blob],
        sonar: [f64; 2],
        slide_min: f64,
        det: &mut Detection,
    ) {
        let (returns, visible) = self.lattice_on(Some(canvas), blobs, det.center_px);
        (det.returns, det.sites_visible) = (returns, visible);
        let step_m = self.cfg.evidence_band_m / 3.0;
        if !slide_min.is_finite()
            || self.post_step_rad <= 0.0
            || self.cfg.lattice_search_m <= 0.0
            || step_m <= 0.0
        {
            return;
        }
        let c = det.center_px;
        let k_max = (self.cfg.lattice_search_m / step_m).floor() as i32;
        let at = |k: f64| self.along_sight(c, sonar, k * step_m / self.m_per_px);
        // Only blobs with a pixel within the band plus the slide of the
        // circle can be on a slid circle's band (the same counts, fewer
        // pixels to visit on each of the 2 k_max + 1 circles).
        let reach_px = (self.cfg.evidence_band_m + self.cfg.lattice_search_m) / self.m_per_px;
        let reach = evidence::Band::new(self.r_px, reach_px);
        let near: Vec<Blob> = blobs
            .iter()
            .filter(|b| b.pixels().any(|q| reach.holds(q[0] - c[0], q[1] - c[1])))
            .cloned()
            .collect();
        // The unslid circle's count is `returns`; a best slide beats it, so
        // its run never contains k = 0.
        let counts: Vec<(i32, f64)> = (-k_max..=k_max)
            .filter(|k| *k != 0)
            .map(|k| (k, self.lattice_on(None, &near, at(f64::from(k))).0))
            .collect();
        let best = counts.iter().map(|c| c.1).fold(returns, f64::max);
        // A slide is a small search: it must meet the search's standard.
        if best <= returns || best < slide_min {
            return;
        }
        // The middle of the run of best slides nearest to none: the posts'
        // band is as wide as the run, its centre the circle through them.
        let Some(k0) = counts
            .iter()
            .filter(|c| c.1 == best)
            .min_by_key(|c| c.0.abs())
            .map(|c| c.0)
        else {
            return;
        };
        let in_run = |k: i32| counts.iter().any(|c| c.0 == k && c.1 == best);
        let (mut lo, mut hi) = (k0, k0);
        while in_run(lo - 1) {
            lo -= 1;
        }
        while in_run(hi + 1) {
            hi += 1;
        }
        let mut q = at(0.5 * f64::from(lo + hi));
        let mut counted = self.lattice_on(Some(canvas), &near, q);
        if counted.0 < best {
            q = at(f64::from(k0));
            counted = self.lattice_on(Some(canvas), &near, q);
        }
        self.place_center(det, blobs, sonar, q);
        (det.returns, det.sites_visible) = counted;
    }

    /// The thesis's fit (Sections 4.4.1–4.4.3) from the initial condition
    /// `given` (a prior or the previous estimate; None = behind the nearest
    /// blob), gated around it.
    fn fit_stage(
        &self,
        blobs: &[Blob],
        sonar: [f64; 2],
        given: Option<[f64; 2]>,
        mut dump: Option<&mut Dump>,
    ) -> Detection {
        let cfg = &self.cfg;
        let mut det = Detection::invalid(invalid_reason::NO_BLOBS);
        det.n_blobs = blobs.len() as u32;
        if let Some(d) = dump.as_deref_mut() {
            d.blobs = blobs.iter().map(|b| (b.centroid, b.area)).collect();
        }
        // Nearest blob to the sonar by centroid (Section 4.4.3 criterion 1, Eq. 4.24).
        let Some((ni, nearest)) = blobs.iter().enumerate().min_by(|a, b| {
            a.1.centroid_dist(sonar)
                .total_cmp(&b.1.centroid_dist(sonar))
        }) else {
            return det;
        };
        let w_c = nearest.centroid;
        self.set_distance(&mut det, nearest, sonar);
        det.thesis_distance_m = det.distance_m;

        // Initial condition (Section 4.4.1): explicit, else previous, else
        // straight behind the nearest blob at r_px.
        let init = given.unwrap_or_else(|| {
            let (dx, dy) = (w_c[0] - sonar[0], w_c[1] - sonar[1]);
            let n = dx.hypot(dy).max(1e-9);
            [w_c[0] + dx / n * self.r_px, w_c[1] + dy / n * self.r_px]
        });
        if let Some(d) = dump.as_deref_mut() {
            d.prior_px = init;
        }

        // Pole detection (Section 4.4.3, Fig. 4.9).
        // IMPROVEMENT (`pole_gate_m`): with an initial condition the pole
        // is the nearest blob on the prior circle, not a fish in front of it.
        let pole = match given.filter(|_| cfg.pole_gate_m > 0.0) {
            None => Some((ni, nearest)),
            Some(p) => {
                let gate = cfg.pole_gate_m / self.m_per_px;
                blobs
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| (b.centroid_dist(p) - self.r_px).abs() <= gate)
                    .min_by(|a, b| {
                        a.1.centroid_dist(sonar)
                            .total_cmp(&b.1.centroid_dist(sonar))
                    })
            }
        };
        let mut is_pole = vec![false; blobs.len()];
        let mut pole_detected = false;
        let (ni, nearest) = pole.unwrap_or((ni, nearest));
        let w_c = nearest.centroid;
        let pole_range_m = self.blob_range_px(nearest, sonar) * self.m_per_px;
        if pole.is_some() && pole_range_m < cfg.d_critical_m && nearest.area > cfg.a_min_px {
            let d_w = nearest.centroid_dist(sonar);
            let behind = blobs.iter().enumerate().any(|(i, b)| {
                i != ni && b.centroid_dist(w_c) < cfg.d_max_px && b.centroid_dist(sonar) > d_w
            });
            if behind {
                pole_detected = true;
                is_pole[ni] = true;
                for (i, b) in blobs.iter().enumerate() {
                    if i != ni
                        && (b.centroid_dist(w_c) - self.d_pole_px).abs() <= cfg.d_pole_tolerance_px
                    {
                        is_pole[i] = true;
                    }
                }
            }
        }
        det.pole_detected = pole_detected;
        det.n_poles = is_pole.iter().filter(|p| **p).count() as u32;
        if let Some(d) = dump.as_deref_mut() {
            d.poles = std::iter::once(w_c)
                .filter(|_| pole_detected)
                .chain(
                    blobs
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| is_pole[*i] && *i != ni)
                        .map(|(_, b)| b.centroid),
                )
                .collect();
        }

        // Points: every white pixel of the non-pole blobs (Fig. 4.6).
        // IMPROVEMENT (`fit_gate_m`, not in the thesis): with a known initial
        // condition only the pixels within the gate around the prior circle
        // are used. Above max_fit_points they are subsampled with a stride.
        let gate_px =
            (cfg.fit_gate_m > 0.0 && given.is_some()).then_some(cfg.fit_gate_m / self.m_per_px);
        let gate = gate_px.map(|g| evidence::Band::new(self.r_px, g));
        let in_gate = |q: &[f64; 2]| gate.is_none_or(|g| g.holds(q[0] - init[0], q[1] - init[1]));
        let candidates: Vec<[f64; 2]> = blobs
            .iter()
            .zip(&is_pole)
            .filter(|(_, p)| !**p)
            .flat_map(|(b, _)| b.pixels())
            .filter(|q| in_gate(q))
            .collect();
        let stride = candidates
            .len()
            .div_ceil(cfg.max_fit_points.max(1) as usize)
            .max(1);
        let points: Vec<[f64; 2]> = candidates.into_iter().step_by(stride).collect();
        det.n_points = points.len() as u32;
        if points.len() < cfg.min_points.max(3) as usize {
            det.reason = invalid_reason::TOO_FEW_POINTS;
            return det;
        }
        // IMPROVEMENT (`inner_filter_min_keep`): the filter keeps at least this
        // share of the points.
        let min_keep = (cfg.min_points as usize)
            .max((cfg.inner_filter_min_keep * points.len() as f64).ceil() as usize);

        // Fit + inner-point filter (Eq. 4.11–4.20, Fig. 4.8), or the
        // M-estimator (`fit_estimator`, fit.rs `fit_tukey`), which starts
        // at the gate's scale (without a gate: at that of
        // `model_band_m`, the widest band a return of the model lies in).
        let FilteredFit {
            fit,
            points,
            rounds,
        } = match cfg.fit_estimator {
            FitEstimator::InnerFilter => fit_with_inner_filter(
                points,
                self.r_px,
                init,
                cfg.mse_threshold_px2,
                cfg.max_filter_rounds,
                min_keep,
            ),
            FitEstimator::Tukey => fit_tukey(
                &points,
                self.r_px,
                init,
                gate_px.unwrap_or(cfg.model_band_m / self.m_per_px),
                cfg.tukey_c_m / self.m_per_px,
                cfg.max_filter_rounds,
                cfg.min_points as usize,
            ),
        };
        det.n_points = points.len() as u32;
        det.lm_iterations = fit.iterations;
        det.filter_rounds = rounds;
        det.mse_px2 = fit.mse;
        if let Some(d) = dump.as_deref_mut() {
            d.points = points;
        }
        if !fit.converged {
            det.reason = invalid_reason::FIT_FAILED;
            return det;
        }
        let mut center = fit.center;

        // Centre adjustment (Eq. 4.21–4.23). The print's
        // h = arctan((a' − x_W)/(b' − y_W)) with a = a' + l cos h,
        // b = b' + l sin h swaps the axes and loses the quadrant; the intended
        // geometry (Fig. 4.11) is a translation by l along the line from the
        // fitted centre β' towards the pole centroid W, which puts W on the
        // circle: β = β' + l (W − β')/|W − β'|.
        // IMPROVEMENT (`pole_adjust_max_m`): only a pole the fitted circle
        // nearly passes through moves it; a nearest blob far off the circle
        // (a fish in front of the net taken for a pole) does not.
        let pole_on_model = |c: [f64; 2]| {
            cfg.pole_adjust_max_m <= 0.0
                || ((w_c[0] - c[0]).hypot(w_c[1] - c[1]) - self.r_px).abs() * self.m_per_px
                    <= cfg.pole_adjust_max_m
        };
        if pole_detected && pole_on_model(center) {
            if let Some(d) = dump {
                d.center_before_adjust_px = Some(center);
            }
            let (dx, dy) = (w_c[0] - center[0], w_c[1] - center[1]);
            let dist = dx.hypot(dy);
            if dist > 1e-9 {
                let l = dist - self.r_px;
                center = [center[0] + l * dx / dist, center[1] + l * dy / dist];
            }
        }

        self.place_center(&mut det, blobs, sonar, center);

        // Plausibility: finite, in front of the sonar, no jump from the prior.
        let jump_m = given
            .map(|p| (center[0] - p[0]).hypot(center[1] - p[1]) * self.m_per_px)
            .unwrap_or(0.0);
        if !center.iter().all(|v| v.is_finite())
            || det.center_m[0] <= 0.0
            || jump_m > cfg.max_center_jump_m
        {
            det.reason = invalid_reason::IMPLAUSIBLE;
            return det;
        }
        det.valid = true;
        det.reason = invalid_reason::NONE;
        det
    }
}
