//! The per-frame pipeline of Sections 4.3–4.5 and 6.1.8: [`Detector`], its
//! state between pings and the order of the stages. Each stage is a file of
//! its own (`impl Detector` blocks):
//!
//! 1. the image (segment.rs): evidence of an image, ξ of Eq. 4.8, bilateral
//!    filter + threshold, blobs;
//! 2. net following (wall.rs), or the post circle: acquired by the search
//!    (acquire.rs) or tracked (circle.rs: nearest blob, pole detection, the
//!    fit of Eq. 4.9–4.20, centre adjustment, plausibility);
//! 3. the circle's evidence and its posts on the lattice (posts.rs);
//! 4. the centre, distance and bearing from the circle (distance.rs:
//!    Eq. 4.24, 5.26, 6.12–6.13).

use std::time::Instant;

use netinspect_config::{Acquisition, DetectorConfig, SceneConfig, SonarConfig, WallShape};
use shared_types::frames::Mount;
use shared_types::{invalid_reason, stage, SonarFrame};

use crate::bilateral::{Accumulation, Bilateral};
use crate::canvas::{canvas_dims, canvas_m_per_px, frame_canvas_range_m, m_to_px, px_to_m};
use crate::cfar::RangeCfar;
use crate::wall::{WallModel, WallParams};
use crate::{validate_frame, DetectError, Detection, Dump, GrayCanvas, ScanConverter};

/// A tracked circle that explains this many returns more than an acquired
/// one needs (`detector.acquire_min_returns`) is a cage: the track's check
/// keeps it (a wrong lock, on a circle through a few fish or the net band,
/// explains fewer).
const TRACK_KEEP_MARGIN_BLOBS: f64 = 2.0;

/// Nanoseconds since `t`.
pub(crate) fn ns(t: Instant) -> u64 {
    t.elapsed().as_nanos().min(u128::from(u64::MAX)) as u64
}

/// The largest step of the track's own prediction ([`Detector`]'s circle
/// between two pings without navigation), m. ASSUMPTION: a vehicle at 0.6
/// m/s for one 0.8 s ping.
pub const MAX_TRACK_STEP_M: f64 = 0.5;

/// The most pings the track's own prediction moves on by its step, and the
/// longest gap (invalid pings and one) it learns a step over.
pub const TRACK_STEP_MAX_PINGS: u32 = 3;

/// Valid pings in a row (the search's that founded it included) a track
/// founded by a search needs, on the blobs alone, before its circle counts
/// the sites the threshold missed ([`Detector`]'s local evidence,
/// `local_return_z`). ASSUMPTION: 2, measured (`accuracy --distance 2.5
/// --depth 2.0 --n 40 --clutter heavy --set mission.seed=777`): a new
/// track through a school of fish, founded by a search on 4 fish, held its
/// second ping only by one faint fish at a site (no-cage false valid 7.5 %
/// when a search's track counted the sites at once, 0 % with this).
pub const LOCAL_TRACK_MIN_PINGS: u32 = 2;

/// The detector: configuration, cached tables and the previous estimate
/// (the next initial condition, Section 4.4.1).
#[derive(Debug)]
pub struct Detector {
    pub(crate) cfg: DetectorConfig,
    /// The pen (the posts' geometry in metres, for a rescale).
    scene: SceneConfig,
    /// The configured sonar (its nominal range and its mount).
    sonar: SonarConfig,
    /// The range the canvas spans now, m: the configured one, or that of
    /// the last frame of another range ([`frame_canvas_range_m`]).
    range_m: f64,
    /// Metres per canvas pixel ([`canvas_m_per_px`] of `range_m`).
    pub(crate) m_per_px: f64,
    /// r_px of Eq. 4.10.
    pub(crate) r_px: f64,
    /// d_pole in px.
    pub(crate) d_pole_px: f64,
    pub(crate) converter: ScanConverter,
    pub(crate) bilateral: Bilateral,
    pub(crate) gray: GrayCanvas,
    /// The binary image (Eq. 4.8) of the frame being processed.
    pub(crate) binary: GrayCanvas,
    pub(crate) previous_px: Option<[f64; 2]>,
    /// How far the circle moved between the last two valid detections of
    /// consecutive pings, px: the track's own motion, for a sequence
    /// without navigation (a sonar log handed to `detect`).
    pub(crate) previous_step_px: Option<[f64; 2]>,
    /// Invalid detections since the last valid one.
    pub(crate) misses: u32,
    /// The track is one whose circle may count the sites the threshold
    /// missed ([`Self::local_evidence`]): founded on the first prior (the
    /// map's), or held on the blobs alone for [`LOCAL_TRACK_MIN_PINGS`]
    /// pings in a row since a search founded it.
    pub(crate) trusted: bool,
    /// Valid detections in a row up to the last ping.
    pub(crate) valid_run: u32,
    /// The circle being counted may take the sites the threshold missed
    /// from the water around them (`local_return_z`): set per frame by
    /// [`Self::local_evidence`].
    pub(crate) local_ok: bool,
    /// Pings since the last acquisition search.
    pub(crate) since_search: u32,
    /// Angle between neighbouring posts seen from the centre, rad.
    pub(crate) post_step_rad: f64,
    /// A post's radius, px: how far its face towards the sonar, which
    /// returns the echo, lies in front of its axis (0 without posts).
    pub(crate) face_px: f64,
    /// The sonar on the vehicle ({M} ↔ {B}).
    pub(crate) mount: Mount,
    /// Net-wall mode (issue 17): the wall model's parameters.
    pub(crate) wall: Option<WallParams>,
    /// The last valid wall: distance from the sonar (px) and bearing of
    /// its normal (rad).
    pub(crate) previous_wall: Option<(f64, f64)>,
    /// The CFAR along range (`detector.threshold_range_rings` > 1).
    pub(crate) cfar: Option<RangeCfar>,
    /// The scan geometry (converter rebuild) whose fan `cfar` counts;
    /// `None`: a canvas, its nonzero pixels.
    pub(crate) cfar_fan: Option<u64>,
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
        let m_per_px = canvas_m_per_px(range_max_m);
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
            scene: scene.clone(),
            sonar: sonar.clone(),
            range_m: range_max_m,
            m_per_px,
            r_px: r_m / m_per_px,
            d_pole_px: scene.post_spacing_m() / m_per_px,
            converter: ScanConverter::thesis(range_max_m)?.with_threads(cfg.threads as usize),
            bilateral: Bilateral::new(
                cfg.bilateral_d,
                cfg.bilateral_sigma_color,
                cfg.bilateral_sigma_space,
                Accumulation::Auto,
            )?
            .with_threads(cfg.threads as usize),
            gray: GrayCanvas::thesis(),
            binary: GrayCanvas::thesis(),
            previous_px: None,
            previous_step_px: None,
            misses: 0,
            valid_run: 0,
            trusted: false,
            local_ok: false,
            since_search: 0,
            post_step_rad: if scene.post_count > 0 {
                std::f64::consts::TAU / f64::from(scene.post_count)
            } else {
                0.0
            },
            mount: Mount::new(sonar.mount_position_body_m),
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
            oblique_length_px: cfg.wall_oblique_length_m / m_per_px,
            track_support_share: cfg.wall_track_support_share,
        }))
    }

    /// Metres per canvas pixel (of the last frame's range).
    pub fn m_per_px(&self) -> f64 {
        self.m_per_px
    }
    /// r_px of Eq. 4.10.
    pub fn radius_px(&self) -> f64 {
        self.r_px
    }
    /// The sonar's mount on the vehicle.
    pub fn mount(&self) -> &Mount {
        &self.mount
    }
    /// The previous valid estimate (next initial condition), px.
    pub fn previous_px(&self) -> Option<[f64; 2]> {
        self.previous_px
    }
    /// Forgets the track (the last circle or wall, the misses, the
    /// pings since the last search): the next frame is processed as a
    /// first one.
    pub fn forget_track(&mut self) {
        self.previous_px = None;
        self.previous_step_px = None;
        self.previous_wall = None;
        self.misses = 0;
        self.valid_run = 0;
        self.trusted = false;
        self.since_search = 0;
    }
    /// The track's own prediction of the circle (without a prior from
    /// navigation): the previous valid circle moved on by its step per ping
    /// once for each ping since, at most [`TRACK_STEP_MAX_PINGS`] times (a
    /// constant velocity in the sonar's frame; a vehicle approaching at 0.3
    /// m/s moves the circle 0.24 m a ping, about `fit_gate_m`, so a still
    /// prediction loses it; a long gap does not send the prediction away).
    fn predicted_px(&self) -> Option<[f64; 2]> {
        let p = self.previous_px?;
        let Some(v) = self.previous_step_px else {
            return Some(p);
        };
        let k = f64::from(self.misses.min(TRACK_STEP_MAX_PINGS - 1) + 1);
        Some([p[0] + k * v[0], p[1] + k * v[1]])
            .filter(|q| q.iter().all(|c| c.is_finite()))
            .or(Some(p))
    }

    /// The step per ping the track learns from a valid detection at
    /// `center` when it predicted `predicted` ([`Self::predicted_px`]): the
    /// move from the previous valid circle over the pings since, kept only
    /// where the detection lies within [`MAX_TRACK_STEP_M`] of the
    /// prediction (consistent motion: a search that moved the track to
    /// another circle teaches no step), shortened to at most
    /// [`MAX_TRACK_STEP_M`], the gap at most [`TRACK_STEP_MAX_PINGS`] pings.
    fn learned_step_px(&self, center: [f64; 2], predicted: Option<[f64; 2]>) -> Option<[f64; 2]> {
        let (p, q) = (self.previous_px?, predicted?);
        let pings = self
            .misses
            .checked_add(1)
            .filter(|n| *n <= TRACK_STEP_MAX_PINGS)?;
        // Measured on the smoke mission's Oculus log: bound by the fit's
        // gate (0.25 m) the fits' own scatter taught no step on 6 of 25
        // pings, and those 6 were lost; by the step's bound, 25 of 25.
        let gate_m = MAX_TRACK_STEP_M;
        let v = [center[0] - p[0], center[1] - p[1]].map(|c| c / f64::from(pings));
        let consistent = (center[0] - q[0]).hypot(center[1] - q[1]) * self.m_per_px <= gate_m;
        let n_m = v[0].hypot(v[1]) * self.m_per_px;
        let shorten = if n_m > MAX_TRACK_STEP_M {
            MAX_TRACK_STEP_M / n_m
        } else {
            1.0
        };
        consistent.then_some(v.map(|c| c * shorten))
    }
    /// Sets or clears the stored initial condition, px.
    pub fn set_previous_px(&mut self, p: Option<[f64; 2]>) {
        self.previous_px = p;
        self.previous_step_px = None;
        self.misses = 0;
        self.valid_run = 0;
        self.trusted = false;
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

    /// The canvas scaled for `frame` ([`frame_canvas_range_m`]): a valid
    /// frame of another range than the canvas's now rebuilds everything
    /// measured in pixels (converter, radii, gates, CFAR rings) for its
    /// range, the previous circle and wall carried over in metres.
    fn scale_to(&mut self, frame: &SonarFrame) -> Result<(), DetectError> {
        let range_m = frame_canvas_range_m(self.sonar.range_max_m, frame);
        if range_m.to_bits() == self.range_m.to_bits() {
            return Ok(());
        }
        validate_frame(frame)?;
        let mut sonar = self.sonar.clone();
        sonar.range_max_m = range_m;
        let fresh = Self::new(&self.cfg, &self.scene, &sonar)?;
        let (old, new) = (self.m_per_px, fresh.m_per_px);
        *self = Self {
            sonar: self.sonar.clone(),
            previous_px: self.previous_px.map(|p| m_to_px(px_to_m(p, old), new)),
            previous_step_px: self.previous_step_px.map(|v| v.map(|c| c * old / new)),
            previous_wall: self.previous_wall.map(|(d, a)| (d * old / new, a)),
            misses: self.misses,
            since_search: self.since_search,
            ..fresh
        };
        Ok(())
    }

    /// Scan-converts and processes one polar frame.
    pub fn process_frame(&mut self, frame: &SonarFrame, prior_px: Option<[f64; 2]>) -> Detection {
        let t0 = Instant::now();
        if self.scale_to(frame).is_err() {
            return Detection::invalid(invalid_reason::BAD_FRAME);
        }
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
        if self.scale_to(frame).is_err() || self.converter.convert(frame, &mut gray).is_err() {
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
        let predicted = self.predicted_px();
        let first =
            self.previous_px.is_none() && prior_px.is_some_and(|p| p.iter().all(|v| v.is_finite()));
        let det = self.detect(canvas, fan_px, prior_px, dump);
        if det.valid {
            self.trusted = if det.from_search {
                false
            } else {
                self.trusted || first || self.valid_run + 1 >= LOCAL_TRACK_MIN_PINGS
            };
            self.previous_step_px = self.learned_step_px(det.center_px, predicted);
            self.previous_px = Some(det.center_px);
            self.misses = 0;
            self.valid_run = self.valid_run.saturating_add(1);
        } else {
            self.misses = self.misses.saturating_add(1);
            self.valid_run = 0;
            // A dropped track keeps no trust: what re-acquires it earns its
            // own.
            if self.misses >= self.cfg.reacquire_after_invalid {
                self.trusted = false;
            }
        }
        det
    }

    /// Whether this frame's circle may count the lattice's sites the
    /// threshold missed from the water around them (issue 36 item 1,
    /// `local_return_z`): a circle that is evidence of its own, a trusted
    /// track ([`Self::trusted`]) or the first prior (the map's, before any
    /// track). A circle found by a search, or
    /// a new track through a school of fish, is counted from the blobs
    /// alone: measured (`accuracy --distance 2.5 --depth 2.0 --n 40
    /// --clutter heavy --set mission.seed=777`), a faint fish at one site
    /// of a tentative track through fish otherwise made it a cage.
    fn local_evidence(&self, prior: Option<[f64; 2]>) -> bool {
        self.trusted || (prior.is_some() && self.previous_px.is_none())
    }

    /// One canvas through the stages.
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
        let sonar = [w / 2.0, h];
        // 1. The image: is there one, ξ, bilateral + threshold, blobs.
        let mut image = match self.segment(canvas, fan_px, sonar, dump.as_deref_mut()) {
            Ok(image) => image,
            Err(reason) => return Detection::invalid(reason),
        };
        // Evidence: a fan mostly white after the threshold is no image of
        // a net, whatever circle fits it.
        if self.cfg.max_white_share > 0.0 && image.white_share > self.cfg.max_white_share {
            let mut det = Detection::invalid(invalid_reason::CLUTTERED);
            det.n_blobs = image.blobs.len() as u32;
            return image.stamp(det);
        }
        // 2. The model: the net wall, or the post circle.
        let t = Instant::now();
        let det = match self.wall {
            Some(wp) => self.follow_wall(canvas, &image.blobs, sonar, &wp, dump),
            None => self.post_circle(canvas, &image.blobs, sonar, prior_px, dump),
        };
        image.stage_ns[stage::FIT] = ns(t);
        image.stamp(det)
    }

    /// The post circle: acquired by the search (without a track, and every
    /// `acquire_check_every` pings while tracking) or tracked from the
    /// prior, then the phase of its posts.
    fn post_circle(
        &mut self,
        canvas: &GrayCanvas,
        blobs: &[crate::Blob],
        sonar: [f64; 2],
        prior_px: Option<[f64; 2]>,
        dump: Option<&mut Dump>,
    ) -> Detection {
        // The prior is the cage's centre (the posts' axes); the circle of
        // the returns is the posts' faces, one post radius nearer.
        let prior = prior_px
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .map(|p| self.along_sight(p, sonar, -self.face_px));
        self.local_ok = self.local_evidence(prior);
        let given = prior.or_else(|| self.predicted_px());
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
            self.acquire(canvas, blobs, sonar, given, keep, dump)
        } else {
            self.since_search = self.since_search.saturating_add(1);
            self.track(canvas, blobs, sonar, given, search, dump)
        };
        det.post_phase_rad = if det.valid {
            self.post_phase_m(blobs, det.center_px)
        } else {
            f64::NAN
        };
        det
    }
}
