//! `netinspect accuracy`: the centre-estimation accuracy of Table 4.3.
//!
//! The vehicle moves once around the cage at a distance `D` from the circle
//! of posts (Eq. 6.11: |P − C| − r = D) and depth `Z`, facing the centre; `n`
//! frames are spread evenly over the lap. Each pose gets a small seeded
//! jitter (ASSUMPTION: ±3° yaw error, ±0.1 m radial and ±0.05 m tangential
//! position error, uniform) so that the frames are not all perfectly centred.
//! The detector runs as the detector process runs it: the first frame's prior
//! is the known cage centre seen from the frame's pose (Eq. 4.16–4.18), later
//! ones the previous valid estimate carried through the vehicle's motion
//! ([`PriorTracker`]). An estimate is accurate when it is valid and within
//! 0.5 m of the true centre (Section 4.4.4); invalid detections are misses.
//!
//! Beyond Table 4.3 (issue 15): frames are rendered at their instant (ping
//! `i` at `i` sonar periods, the vehicle swaying at 0.2 m/s), so with
//! `clutter.level` set the fish swim through the lap; every pose is also
//! rendered once more with the pen left out (fish and clutter only, no cage
//! in view) and detected with its own tracker from the same first prior: the
//! share of those reported valid is the false-valid share.

use anyhow::{Context, Result};
use netinspect_config::Config;
use netinspect_detector::prior::PriorTracker;
use netinspect_detector::{Detection, Detector, Dump};
use netinspect_sonar::{PingContext, Simulator, SonarPose};
use serde::Serialize;
use serde_json::{json, Value};
use shared_types::frames::Mount;
use shared_types::SonarFrame;
use std::f64::consts::TAU;
use std::path::Path;

/// Error bound of an accurate estimate (Section 4.4.4), m.
pub const ACCURACY_BOUND_M: f64 = 0.5;

/// The rows of Table 4.3: (distance m, depth m, thesis accuracy %).
pub const TABLE_4_3: [(f64, f64, f64); 7] = [
    (2.5, 2.0, 92.8),
    (2.5, 4.0, 79.8),
    (2.5, 5.5, 88.65),
    (4.0, 2.5, 88.95),
    (6.0, 2.5, 96.45),
    (8.0, 2.5, 91.25),
    (10.0, 2.5, 83.60),
];

/// Frames of a row when `--n` is not given.
pub const DEFAULT_N: usize = 200;

/// One row of Table 4.3.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Row {
    /// Distance to the circle of posts (Eq. 6.11), m.
    pub distance_m: f64,
    /// Vehicle depth, m.
    pub depth_m: f64,
    /// Frames.
    pub n: usize,
    /// Valid estimates within 0.5 m of the true centre, % of `n`.
    pub accuracy_pct: f64,
    /// Valid estimates, % of `n`.
    pub valid_pct: f64,
    /// Median centre error of the valid estimates, m (NaN if none).
    pub median_error_m: f64,
    /// Median |corrected distance − d_actual| (Eq. 6.13 vs Eq. 6.11) of the
    /// valid estimates, m (NaN if none).
    pub distance_error_median_m: f64,
    /// Median signed corrected distance − d_actual of the valid
    /// estimates, m (the bias; NaN if none).
    pub distance_bias_m: f64,
    /// Frames with no cage in view (fish and clutter only) reported valid, %.
    pub false_valid_pct: f64,
    /// Frames with at least one fish in view, %.
    pub fish_frames_pct: f64,
    /// Frames with a fish outside the net in view (between the vehicle and
    /// the net), %.
    pub fish_outside_frames_pct: f64,
    /// Frames whose corrected distance (Eq. 6.13) is valid and within
    /// [`DISTANCE_BOUND_M`] of d_actual (Eq. 6.11), % of `n`.
    pub distance_within_pct: f64,
    /// The first frame (0-based, in ping order) whose estimate was
    /// accurate: the ping the cage was acquired at (None: never).
    pub acquired_ping: Option<usize>,
    /// Accurate estimates among the frames from `acquired_ping` on, % (NaN
    /// if never acquired): the accuracy "within a few pings" of issue 16,
    /// once the acquisition's own pings are past.
    pub accuracy_after_acquisition_pct: f64,
    /// Why the cage frames that were not valid were rejected:
    /// (`invalid_reason` name, frames), most frequent first.
    pub invalid_reasons: Vec<(String, usize)>,
    /// Why the frames without the cage were rejected, as above (`ok` =
    /// reported valid).
    pub no_cage_reasons: Vec<(String, usize)>,
}

/// Where a row's first prior comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prior {
    /// The map: the cage position offset by this (NED, m; 0 = the known
    /// position), then the track.
    Map([f64; 2]),
    /// No map: no prior until the detector finds the cage in the image
    /// alone, then the track.
    NoMap,
    /// Every frame on its own: no prior and no track.
    Cold,
}

/// Error bound of an accurate distance (issue 16), m.
pub const DISTANCE_BOUND_M: f64 = 0.2;

/// splitmix64: a tiny seeded generator for the pose jitter.
struct Mix(u64);

impl Mix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [−1, 1).
    fn sym(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// Pose jitter amplitudes: yaw (rad), radial (m), tangential (m). ASSUMPTION.
const JITTER: (f64, f64, f64) = (3.0 * std::f64::consts::PI / 180.0, 0.1, 0.05);

/// Vehicle pose (x, y, z, yaw) of frame `i` of `n` and the true centre in {M}.
fn pose_of(
    cfg: &Config,
    distance_m: f64,
    depth_m: f64,
    i: usize,
    n: usize,
    rng: &mut Mix,
) -> ([f64; 4], [f64; 2]) {
    let c = cfg.scene.cage_center_ned_m;
    let r_post = cfg.scene.post_radius_m();
    let theta = TAU * i as f64 / n.max(1) as f64;
    let radial = r_post + distance_m + JITTER.1 * rng.sym();
    let tangential = JITTER.2 * rng.sym();
    let (s, co) = theta.sin_cos();
    // Position on the circle (bearing theta from the centre) + tangential offset.
    let x = c[0] + radial * co - tangential * s;
    let y = c[1] + radial * s + tangential * co;
    // Facing the centre (Eq. 6.9) with a yaw error.
    let yaw = (c[1] - y).atan2(c[0] - x) + JITTER.0 * rng.sym();
    // True centre in {M} (Eq. 4.16–4.17).
    let truth = Mount::new(cfg.sonar.mount_position_body_m).ned_to_sonar([x, y], yaw, c);
    ([x, y, depth_m, yaw], truth)
}

/// One row of Table 4.3: `n` frames around the cage at `distance_m`, `depth_m`.
pub fn accuracy_row(cfg: &Config, distance_m: f64, depth_m: f64, n: usize) -> Result<Row> {
    let frames = run_row(
        cfg,
        distance_m,
        depth_m,
        n,
        Prior::Map([0.0; 2]),
        None,
        None,
    )?;
    Ok(summarise(distance_m, depth_m, n, &frames))
}

/// The centre error (m) of each frame of a row; `None` for an invalid
/// detection. [`Prior::Map`]'s offset (NED) is added to the cage position
/// the first prior is computed from (0 = the known position; non-zero tests
/// how far off an initial condition the tracking recovers from);
/// [`Prior::NoMap`] starts with no prior at all, [`Prior::Cold`] has no
/// prior and no track, every frame acquired alone.
pub fn row_errors(
    cfg: &Config,
    distance_m: f64,
    depth_m: f64,
    n: usize,
    prior: Prior,
) -> Result<Vec<Option<f64>>> {
    Ok(run_row(cfg, distance_m, depth_m, n, prior, None, None)?
        .into_iter()
        .map(|f| f.center_error_m)
        .collect())
}

/// What one frame of a row yields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameResult {
    /// Centre error, m; `None` for an invalid detection.
    pub center_error_m: Option<f64>,
    /// γ of the nearest blob (Eq. 6.12), rad (NaN without blobs).
    pub gamma_rad: f64,
    /// Measured (uncorrected) distance (Eq. 4.24), m.
    pub distance_m: f64,
    /// Measured (uncorrected) distance minus d_actual (Eq. 6.11), m.
    pub distance_error_m: f64,
    /// Corrected distance (Eq. 6.13) minus d_actual, m; `None` if invalid.
    pub corrected_distance_error_m: Option<f64>,
    /// `invalid_reason` of the detection (0 = valid).
    pub reason: u32,
    /// The same pose with no cage in view was reported valid.
    pub no_cage_valid: bool,
    /// `invalid_reason` of the detection with no cage in view.
    pub no_cage_reason: u32,
    /// A fish was in view.
    pub fish_in_view: bool,
    /// A fish outside the net was in view.
    pub fish_outside_in_view: bool,
}

/// Runs the frames of a row (see [`row_errors`]). With `dump_misses`, every
/// cage frame that is not accurate, every accurate one whose distance is
/// off by more than [`DISTANCE_BOUND_M`] and every frame without the cage
/// that is reported valid is written there as an overlay PNG
/// (`D_Z_FRAME_{miss,distance,false}_REASON.png`: the fit as `detect
/// --dump` draws it, the true centre and post circle in magenta). With
/// `display_scale`, every frame reaches the detector as another viewer's
/// display would hand it over: scan-converted, resized by that factor and
/// read back as a fan image ([`crate::offline::as_display`]).
pub fn run_row(
    cfg: &Config,
    distance_m: f64,
    depth_m: f64,
    n: usize,
    prior: Prior,
    dump_misses: Option<&Path>,
    display_scale: Option<f64>,
) -> Result<Vec<FrameResult>> {
    if let Some(dir) = dump_misses {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut sim = Simulator::new(cfg).context("sonar simulator")?;
    let mut det = Detector::new(&cfg.detector, &cfg.scene, &cfg.sonar)?;
    let mut tracker_cfg = cfg.clone();
    // Cold: every frame on its own, no prior and no track (the acquisition
    // alone).
    let cold = prior == Prior::Cold;
    if let Prior::Map(off) = prior {
        tracker_cfg.scene.cage_center_ned_m[0] += off[0];
        tracker_cfg.scene.cage_center_ned_m[1] += off[1];
    }
    let new_tracker = || match prior {
        Prior::NoMap => PriorTracker::without_map(&tracker_cfg),
        _ => PriorTracker::new(&tracker_cfg),
    };
    let mut tracker = new_tracker();
    let mut det_nc = Detector::new(&cfg.detector, &cfg.scene, &cfg.sonar)?;
    let mut tracker_nc = new_tracker();
    let mut frame = SonarFrame::new_boxed();
    // Distinct jitter per row, reproducible from the mission seed.
    let mut rng =
        Mix(cfg.mission.seed ^ (distance_m.to_bits().rotate_left(17)) ^ depth_m.to_bits());
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let (p, truth) = pose_of(cfg, distance_m, depth_m, i, n, &mut rng);
        let pose = SonarPose {
            position_ned_m: [p[0], p[1], p[2]],
            yaw_rad: p[3],
        };
        let mut ctx = PingContext {
            time_s: i as f64 * cfg.time.sonar_period_s,
            velocity_rel_water_body_mps: [0.0, 0.2, 0.0],
            structure: true,
        };
        let st = sim
            .render_at(&pose, &ctx, cfg.mission.seed, i as u64, &mut frame)
            .with_context(|| format!("rendering frame {i} at {p:?}"))?;
        if cold {
            det.set_previous_px(None);
            det_nc.set_previous_px(None);
        }
        // Judged as published: after the track's confirmation.
        let (d, dump) = detect_tracked(
            cfg,
            &frame,
            display_scale,
            &mut det,
            &mut tracker,
            cold,
            dump_misses.is_some(),
        )?;
        let truth_px = det.prior_from_m(truth);
        let c = cfg.scene.cage_center_ned_m;
        let d_actual = (p[0] - c[0]).hypot(p[1] - c[1]) - cfg.scene.post_radius_m();
        let miss = !d.valid
            || (d.center_m[0] - truth[0]).hypot(d.center_m[1] - truth[1]) > ACCURACY_BOUND_M;
        let distance_miss = (d.distance_corrected_m - d_actual).abs() > DISTANCE_BOUND_M;
        if let (Some(dir), Some(dump)) = (dump_misses, &dump) {
            if miss {
                write_miss(dir, distance_m, depth_m, i, "miss", &d, dump, truth_px)?;
            } else if distance_miss {
                write_miss(dir, distance_m, depth_m, i, "distance", &d, dump, truth_px)?;
            }
        }
        ctx.structure = false;
        sim.render_at(&pose, &ctx, cfg.mission.seed, i as u64, &mut frame)
            .with_context(|| format!("rendering frame {i} at {p:?} without the pen"))?;
        // Reported valid after the track's confirmation (a tentative
        // circle is not a false valid).
        let (d_nc, dump_nc) = detect_tracked(
            cfg,
            &frame,
            display_scale,
            &mut det_nc,
            &mut tracker_nc,
            cold,
            dump_misses.is_some(),
        )?;
        if let (Some(dir), Some(dump), true) = (dump_misses, &dump_nc, d_nc.valid) {
            write_miss(dir, distance_m, depth_m, i, "false", &d_nc, dump, truth_px)?;
        }
        out.push(FrameResult {
            center_error_m: d
                .valid
                .then(|| (d.center_m[0] - truth[0]).hypot(d.center_m[1] - truth[1])),
            gamma_rad: d.gamma_rad,
            distance_m: d.distance_m,
            distance_error_m: d.distance_m - d_actual,
            corrected_distance_error_m: d.valid.then_some(d.distance_corrected_m - d_actual),
            reason: d.reason,
            no_cage_valid: d_nc.valid,
            no_cage_reason: d_nc.reason,
            fish_in_view: st.fish_in_view > 0,
            fish_outside_in_view: st.fish_outside_in_view > 0,
        });
    }
    Ok(out)
}

/// Detects one rendered frame as the detector process would (shown as
/// another viewer's display with `display_scale`; the prior from
/// `tracker`, none when `cold`), then confirms it through the track. With
/// `dump`, the detector's dump comes back too.
fn detect_tracked(
    cfg: &Config,
    frame: &SonarFrame,
    display_scale: Option<f64>,
    det: &mut Detector,
    tracker: &mut PriorTracker,
    cold: bool,
    dump: bool,
) -> Result<(Detection, Option<Dump>)> {
    let shown = display_scale
        .map(|s| crate::offline::as_display(cfg, frame, s))
        .transpose()?;
    let frame_in: &SonarFrame = shown.as_deref().unwrap_or(frame);
    let prior = tracker.prior_px(frame_in).filter(|_| !cold);
    let (mut d, dump) = if dump {
        let (d, dump) = det.process_frame_with_dump(frame_in, prior);
        (d, Some(dump))
    } else {
        (det.process_frame(frame_in, prior), None)
    };
    tracker.update(frame_in, &mut d);
    Ok((d, dump))
}

/// Writes the overlay of a missed frame, with the true centre marked.
#[allow(clippy::too_many_arguments)]
fn write_miss(
    dir: &Path,
    distance_m: f64,
    depth_m: f64,
    i: usize,
    what: &str,
    d: &Detection,
    dump: &Dump,
    truth_px: [f64; 2],
) -> Result<()> {
    let mut img = crate::offline::overlay(d, dump);
    let mut put = |x: f64, y: f64| {
        if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
            img.put_pixel(x as u32, y as u32, image::Rgb([255, 0, 255]));
        }
    };
    for k in -6i32..=6 {
        for (dx, dy) in [(k, k), (k, -k)] {
            put(truth_px[0] + f64::from(dx), truth_px[1] + f64::from(dy));
        }
    }
    // The true post circle, dotted.
    for k in 0..360 {
        let (s, c) = (f64::from(k) * TAU / 360.0).sin_cos();
        put(
            truth_px[0] + dump.radius_px * c,
            truth_px[1] + dump.radius_px * s,
        );
    }
    let path = dir.join(format!(
        "{distance_m:.1}_{depth_m:.1}_{i:04}_{what}_{}_{:.0}returns.png",
        shared_types::invalid_reason::name(d.reason),
        d.returns
    ));
    img.save(&path)
        .with_context(|| format!("writing {}", path.display()))
}

/// The median of `v` (NaN if empty).
pub(crate) fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else if v.len() % 2 == 1 {
        v[v.len() / 2]
    } else {
        0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2])
    }
}

fn summarise(distance_m: f64, depth_m: f64, n: usize, frames: &[FrameResult]) -> Row {
    let valid: Vec<f64> = frames.iter().filter_map(|f| f.center_error_m).collect();
    let accurate = |f: &FrameResult| f.center_error_m.is_some_and(|e| e <= ACCURACY_BOUND_M);
    let good = frames.iter().filter(|f| accurate(f)).count();
    let pct = |k: usize| {
        if n == 0 {
            0.0
        } else {
            100.0 * k as f64 / n as f64
        }
    };
    let count = |p: fn(&FrameResult) -> bool| frames.iter().filter(|f| p(f)).count();
    let acquired_ping = frames.iter().position(accurate);
    let accuracy_after_acquisition_pct = acquired_ping.map_or(f64::NAN, |k| {
        let rest = &frames[k..];
        100.0 * rest.iter().filter(|f| accurate(f)).count() as f64 / rest.len() as f64
    });
    Row {
        acquired_ping,
        accuracy_after_acquisition_pct,
        distance_m,
        depth_m,
        n,
        accuracy_pct: pct(good),
        valid_pct: pct(valid.len()),
        median_error_m: median(valid),
        distance_error_median_m: median(
            frames
                .iter()
                .filter_map(|f| f.corrected_distance_error_m.map(f64::abs))
                .collect(),
        ),
        distance_bias_m: median(
            frames
                .iter()
                .filter_map(|f| f.corrected_distance_error_m)
                .collect(),
        ),
        false_valid_pct: pct(count(|f| f.no_cage_valid)),
        fish_frames_pct: pct(count(|f| f.fish_in_view)),
        fish_outside_frames_pct: pct(count(|f| f.fish_outside_in_view)),
        distance_within_pct: pct(frames
            .iter()
            .filter(|f| {
                f.corrected_distance_error_m
                    .is_some_and(|e| e.abs() <= DISTANCE_BOUND_M)
            })
            .count()),
        invalid_reasons: reason_counts(frames.iter().filter(|f| f.reason != 0).map(|f| f.reason)),
        no_cage_reasons: reason_counts(frames.iter().map(|f| f.no_cage_reason)),
    }
}

/// (`invalid_reason` name, count), most frequent first.
pub(crate) fn reason_counts(codes: impl Iterator<Item = u32>) -> Vec<(String, usize)> {
    let mut m = std::collections::BTreeMap::<u32, usize>::new();
    for c in codes {
        *m.entry(c).or_default() += 1;
    }
    let mut v: Vec<(String, usize)> = m
        .into_iter()
        .map(|(c, k)| (shared_types::invalid_reason::name(c).to_string(), k))
        .collect();
    v.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    v
}

/// The 7 rows of Table 4.3 (rows run in parallel on the available cores).
pub fn table(cfg: &Config, n: usize) -> Result<Vec<Row>> {
    rows(
        cfg,
        &TABLE_4_3.map(|(d, z, _)| (d, z)),
        n,
        Prior::Map([0.0; 2]),
        None,
        None,
    )
}

/// Several rows, run in parallel on the available cores, in input order.
pub fn rows(
    cfg: &Config,
    cases: &[(f64, f64)],
    n: usize,
    prior: Prior,
    dump_misses: Option<&Path>,
    display_scale: Option<f64>,
) -> Result<Vec<Row>> {
    in_parallel(cases, |&(d, z)| {
        run_row(cfg, d, z, n, prior, dump_misses, display_scale)
            .map(|frames| summarise(d, z, n, &frames))
    })
}

/// `f` of every job, on as many threads as the machine has cores, each
/// thread taking the next job when it is done with one (rows differ in
/// cost); the results in the jobs' order, the first error returned.
pub fn in_parallel<T, R, F>(jobs: &[T], f: F) -> Result<Vec<R>>
where
    T: Sync,
    R: Send,
    F: Fn(&T) -> Result<R> + Sync,
{
    let workers = std::thread::available_parallelism()
        .map(|p| p.get())
        .unwrap_or(1)
        .min(jobs.len())
        .max(1);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<std::sync::Mutex<Option<Result<R>>>> =
        jobs.iter().map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(job) = jobs.get(k) else { break };
                let r = f(job);
                if let Ok(mut slot) = results[k].lock() {
                    *slot = Some(r);
                }
            });
        }
    });
    results
        .into_iter()
        .map(|m| {
            m.into_inner()
                .ok()
                .flatten()
                .unwrap_or_else(|| Err(anyhow::anyhow!("a worker thread panicked")))
        })
        .collect()
}

/// Fits f(γ) of Eq. 6.13 (`detector.distance_correction`) from `(γ, d − d_actual)`
/// of the frames of rows at the given (distance, depth) cases; where the
/// cases span several distances, the range term
/// (`detector.distance_correction_per_m`) with it, else f alone against the
/// errors less the configured range term.
pub fn calibrate_distance(cfg: &Config, cases: &[(f64, f64)], n: usize) -> Result<Value> {
    let mut samples = Vec::new();
    for &(d, z) in cases {
        for f in run_row(cfg, d, z, n, Prior::Map([0.0; 2]), None, None)? {
            if f.gamma_rad.is_finite() && f.distance_error_m.is_finite() {
                samples.push((f.gamma_rad, f.distance_m, f.distance_error_m));
            }
        }
    }
    // Several distances: f(γ) and the range term together; one: f(γ)
    // alone, the range term as configured.
    let several = cases.iter().any(|c| (c.0 - cases[0].0).abs() > 1e-9);
    let k_cfg = cfg.detector.distance_correction_per_m;
    let (c, k) = if several {
        let (c, k) = netinspect_detector::fit_distance_correction_with_range(&samples)?;
        (c, Some(k))
    } else {
        let s: Vec<(f64, f64)> = samples
            .iter()
            .map(|s| (s.0, s.2 - k_cfg * (s.1 - 2.5)))
            .collect();
        (netinspect_detector::fit_distance_correction(&s)?, None)
    };
    let k_used = k.unwrap_or(k_cfg);
    let resid: Vec<f64> = samples
        .iter()
        .map(|(g, d, e)| e - (c[0] + c[1] * g + c[2] * g * g + k_used * (d - 2.5)))
        .collect();
    let rms = (resid.iter().map(|r| r * r).sum::<f64>() / resid.len().max(1) as f64).sqrt();
    let mean_err = samples.iter().map(|s| s.2).sum::<f64>() / samples.len().max(1) as f64;
    let mut v = json!({
        "distance_correction": c, "samples": samples.len(),
        "mean_error_m": mean_err, "residual_rms_m": rms,
        "cases": cases.iter().map(|(d, z)| json!([d, z])).collect::<Vec<_>>(),
    });
    if let Some(k) = k {
        v["distance_correction_per_m"] = json!(k);
    }
    Ok(v)
}

/// Thesis accuracy of a Table 4.3 row, %.
pub fn thesis_pct(distance_m: f64, depth_m: f64) -> Option<f64> {
    TABLE_4_3
        .iter()
        .find(|(d, z, _)| (d - distance_m).abs() < 1e-9 && (z - depth_m).abs() < 1e-9)
        .map(|t| t.2)
}

/// JSON of rows: `{"rows":[{distance_m, depth_m, n, accuracy_pct, ...}]}`.
pub fn rows_json(rows: &[Row]) -> Value {
    json!({
        "rows": rows.iter().map(|r| json!({
            "distance_m": r.distance_m, "depth_m": r.depth_m, "n": r.n,
            "accuracy_pct": r.accuracy_pct, "valid_pct": r.valid_pct,
            "median_error_m": if r.median_error_m.is_finite() { json!(r.median_error_m) } else { Value::Null },
            "distance_error_median_m": if r.distance_error_median_m.is_finite() { json!(r.distance_error_median_m) } else { Value::Null },
            "distance_bias_m": if r.distance_bias_m.is_finite() { json!(r.distance_bias_m) } else { Value::Null },
            "false_valid_pct": r.false_valid_pct, "fish_frames_pct": r.fish_frames_pct,
            "fish_outside_frames_pct": r.fish_outside_frames_pct,
            "distance_within_pct": r.distance_within_pct,
            "acquired_ping": r.acquired_ping,
            "accuracy_after_acquisition_pct": if r.accuracy_after_acquisition_pct.is_finite() { json!(r.accuracy_after_acquisition_pct) } else { Value::Null },
            "invalid_reasons": r.invalid_reasons.iter().map(|(k, n)| json!([k, n])).collect::<Vec<_>>(),
            "no_cage_reasons": r.no_cage_reasons.iter().map(|(k, n)| json!([k, n])).collect::<Vec<_>>(),
            "thesis_pct": thesis_pct(r.distance_m, r.depth_m),
        })).collect::<Vec<_>>()
    })
}

/// Human table of [`rows_json`].
pub fn rows_summary(v: &Value) -> String {
    let mut s = format!(
        "{:>8} {:>8} {:>6} {:>10} {:>8} {:>10} {:>8} {:>11} {:>10} {:>12} {:>6} {:>9} {:>9} {:>11}\n",
        "dist_m",
        "depth_m",
        "n",
        "accuracy%",
        "valid%",
        "median_m",
        "thesis%",
        "dist_err_m",
        "dist<=0.2%",
        "false_valid%",
        "fish%",
        "outside%",
        "acq_ping",
        "after_acq%"
    );
    let f = |x: &Value, p: usize| x.as_f64().map_or("-".to_string(), |v| format!("{v:.p$}"));
    for r in v["rows"].as_array().into_iter().flatten() {
        s.push_str(&format!(
            "{:>8} {:>8} {:>6} {:>10} {:>8} {:>10} {:>8} {:>11} {:>10} {:>12} {:>6} {:>9} {:>9} {:>11}\n",
            f(&r["distance_m"], 1),
            f(&r["depth_m"], 1),
            r["n"],
            f(&r["accuracy_pct"], 2),
            f(&r["valid_pct"], 2),
            f(&r["median_error_m"], 3),
            f(&r["thesis_pct"], 2),
            f(&r["distance_error_median_m"], 3),
            f(&r["distance_within_pct"], 1),
            f(&r["false_valid_pct"], 2),
            f(&r["fish_frames_pct"], 1),
            f(&r["fish_outside_frames_pct"], 1),
            r["acquired_ping"]
                .as_u64()
                .map_or("never".to_string(), |k| k.to_string()),
            f(&r["accuracy_after_acquisition_pct"], 1),
        ));
    }
    // Why frames were rejected, per row (cage frames / frames without it).
    let reasons = |x: &Value| {
        x.as_array()
            .into_iter()
            .flatten()
            .map(|p| format!("{} {}", p[0].as_str().unwrap_or("?"), p[1]))
            .collect::<Vec<_>>()
            .join(", ")
    };
    s.push_str("rejected: cage frames | frames without the cage (ok = reported valid)\n");
    for r in v["rows"].as_array().into_iter().flatten() {
        s.push_str(&format!(
            "{:>8} {:>8}  {} | {}\n",
            f(&r["distance_m"], 1),
            f(&r["depth_m"], 1),
            reasons(&r["invalid_reasons"]),
            reasons(&r["no_cage_reasons"]),
        ));
    }
    s
}

/// Writes `distance_correction = [c0, c1, c2]` (and, where the calibration
/// fitted it, `distance_correction_per_m = k`) into a TOML file: replaces
/// the existing lines; a line the file lacks goes right after its
/// `[detector]` header, or with a new `[detector]` section at the end. The
/// result is validated as a config layer before it is written.
pub fn write_distance_correction(
    path: &std::path::Path,
    c: &Value,
    per_m: Option<f64>,
) -> Result<()> {
    let arr = c
        .as_array()
        .filter(|a| a.len() == 3 && a.iter().all(|x| x.as_f64().is_some_and(f64::is_finite)))
        .ok_or_else(|| anyhow::anyhow!("calibration produced no finite coefficients: {c}"))?;
    let mut lines = vec![(
        "distance_correction =",
        format!(
            "distance_correction = [{:.4}, {:.4}, {:.4}]",
            arr[0].as_f64().unwrap_or(0.0),
            arr[1].as_f64().unwrap_or(0.0),
            arr[2].as_f64().unwrap_or(0.0)
        ),
        false,
    )];
    if let Some(k) = per_m.filter(|k| k.is_finite()) {
        lines.push((
            "distance_correction_per_m =",
            format!("distance_correction_per_m = {k:.4}"),
            false,
        ));
    }
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut out: Vec<String> = text
        .lines()
        .map(|l| {
            for (key, line, replaced) in lines.iter_mut() {
                if !*replaced && l.trim_start().starts_with(*key) {
                    *replaced = true;
                    return line.clone();
                }
            }
            l.to_string()
        })
        .collect();
    let missing: Vec<String> = lines
        .iter()
        .filter(|(_, _, replaced)| !replaced)
        .map(|(_, line, _)| line.clone())
        .collect();
    if !missing.is_empty() {
        match out.iter().position(|l| l.trim() == "[detector]") {
            Some(i) => {
                let at = i + 1;
                out.splice(at..at, missing);
            }
            None => {
                out.push(String::new());
                out.push("[detector]".to_string());
                out.push("# fitted by `netinspect accuracy --calibrate --write`".to_string());
                out.extend(missing);
            }
        }
    }
    let new_text = out.join("\n") + "\n";
    netinspect_config::Loader::new()?.layer(
        &new_text,
        &netinspect_config::Source::File(path.to_path_buf()),
    )?;
    std::fs::write(path, new_text)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The writer replaces the lines it finds, puts a missing one under
    /// the file's own `[detector]` (never a second table) and adds a
    /// `[detector]` section to a file without one.
    #[test]
    fn the_correction_is_written_into_the_files_detector_table() {
        let dir = std::env::temp_dir().join(format!("ni-writecorr-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let c = json!([-0.3, 0.01, 1.5]);
        let with = dir.join("with.toml");
        std::fs::write(
            &with,
            "[detector]\ndistance_correction = [0.0, 0.0, 0.0]\n\n[guidance]\n",
        )
        .unwrap();
        write_distance_correction(&with, &c, Some(0.004)).unwrap();
        let t = std::fs::read_to_string(&with).unwrap();
        assert_eq!(t.matches("[detector]").count(), 1, "{t}");
        assert!(
            t.contains("distance_correction = [-0.3000, 0.0100, 1.5000]"),
            "{t}"
        );
        assert!(t.contains("distance_correction_per_m = 0.0040"), "{t}");
        let without = dir.join("without.toml");
        std::fs::write(&without, "[guidance]\n").unwrap();
        write_distance_correction(&without, &c, None).unwrap();
        let t = std::fs::read_to_string(&without).unwrap();
        assert_eq!(t.matches("[detector]").count(), 1, "{t}");
        assert!(!t.contains("distance_correction_per_m"), "{t}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn poses_are_at_the_distance_and_face_the_centre() {
        let cfg = Config::for_scenario("T1", &[]).expect("default config");
        let mut rng = Mix(7);
        for i in 0..16 {
            let (p, truth) = pose_of(&cfg, 4.0, 2.5, i, 16, &mut rng);
            let c = cfg.scene.cage_center_ned_m;
            let d = (p[0] - c[0]).hypot(p[1] - c[1]) - cfg.scene.post_radius_m();
            assert!((d - 4.0).abs() < 0.12, "distance {d}");
            // Centre nearly straight ahead: bearing within the yaw jitter.
            let bearing = truth[1].atan2(truth[0]);
            assert!(bearing.abs() < 3.2f64.to_radians(), "bearing {bearing}");
            assert!((truth[0].hypot(truth[1]) - (d + 6.4 - 0.2)).abs() < 0.05);
        }
    }

    #[test]
    fn summary_counts_invalid_as_misses() {
        let f = |e: Option<f64>, nc: bool| FrameResult {
            center_error_m: e,
            gamma_rad: 0.0,
            distance_m: 2.5,
            distance_error_m: 0.0,
            corrected_distance_error_m: e.map(|x| -x),
            reason: if e.is_some() { 0 } else { 9 },
            no_cage_valid: nc,
            no_cage_reason: if nc { 0 } else { 9 },
            fish_in_view: nc,
            fish_outside_in_view: false,
        };
        let frames = [
            f(Some(0.1), false),
            f(None, true),
            f(Some(0.7), false),
            f(Some(0.3), false),
        ];
        let r = summarise(2.5, 2.0, 4, &frames);
        assert_eq!(r.accuracy_pct, 50.0);
        assert_eq!(r.valid_pct, 75.0);
        assert!((r.median_error_m - 0.3).abs() < 1e-12);
        assert!((r.distance_error_median_m - 0.3).abs() < 1e-12);
        assert_eq!(r.false_valid_pct, 25.0);
        assert_eq!(r.fish_frames_pct, 25.0);
        // |error| <= 0.2 m: 0.1 only (0.7 and 0.3 are beyond).
        assert_eq!(r.distance_within_pct, 25.0);
        // Accurate from the first frame: 2 of the 4 from there.
        assert_eq!(r.acquired_ping, Some(0));
        assert_eq!(r.accuracy_after_acquisition_pct, 50.0);
        // Acquired at the fourth frame (after a miss and a wrong one): 1 of 1.
        let r = summarise(2.5, 2.0, 4, &[frames[1], frames[2], frames[1], frames[3]]);
        assert_eq!(r.acquired_ping, Some(3));
        assert_eq!(r.accuracy_after_acquisition_pct, 100.0);
        let r = summarise(2.5, 2.0, 1, &[frames[1]]);
        assert_eq!(r.acquired_ping, None);
        assert!(r.accuracy_after_acquisition_pct.is_nan());
        let r = summarise(2.5, 2.0, 4, &frames);
        assert_eq!(r.invalid_reasons, vec![("no_support".to_string(), 1)]);
        assert_eq!(
            r.no_cage_reasons,
            vec![("no_support".to_string(), 3), ("ok".to_string(), 1)]
        );
    }
}
