//! Offline tools: `render` (one simulated frame) and `detect` (the detection
//! pipeline on Cartesian PNG canvases or raw polar frames).

use anyhow::{anyhow, bail, Context, Result};
use netinspect_config::Config;
use netinspect_detector::{validate_frame, Detection, Detector, Dump, GrayCanvas, ScanConverter};
use netinspect_sonar::{PingContext, RenderStats, Simulator, SonarPose};
use serde_json::{json, Value};
use shared_types::{
    invalid_reason, stage, SonarFrame, CANVAS_HEIGHT_PX, CANVAS_WIDTH_PX, FRAME_DATA_LEN,
};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Parses "a,b,c" into floats.
pub fn parse_floats(s: &str, n: usize, what: &str) -> Result<Vec<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow!("{what}: `{s}` is not {n} comma-separated numbers ({e})"))?;
    if v.len() != n || v.iter().any(|x| !x.is_finite()) {
        bail!("{what}: `{s}` must be {n} finite comma-separated numbers");
    }
    Ok(v)
}

/// One frame to render: where, when and what.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderRequest {
    /// Vehicle x, y, z (NED, m) and yaw (degrees).
    pub pose: [f64; 4],
    /// Ping number (speckle, particles).
    pub ping: u64,
    /// Instant, s since the mission's start (fish, tether).
    pub time_s: f64,
    /// Vehicle velocity relative to the water in {B}, m/s (the tether).
    pub velocity_body_mps: [f64; 3],
    /// Render the pen's structure (false: only fish and clutter).
    pub structure: bool,
    /// A sensor fault applied to the rendered frame, as the sonar process
    /// applies `--fault KIND:frames@…`.
    pub sensor_fault: Option<netinspect_config::SensorFaultKind>,
}

impl RenderRequest {
    /// A frame at `pose` (x, y, z in NED m, yaw in degrees), ping 0, t = 0.
    pub fn at(pose: [f64; 4]) -> Self {
        RenderRequest {
            pose,
            ping: 0,
            time_s: 0.0,
            velocity_body_mps: [0.0; 3],
            structure: true,
            sensor_fault: None,
        }
    }
}

/// Renders one frame; also the render time, ms, and what the render did.
pub fn render_frame(
    cfg: &Config,
    req: &RenderRequest,
) -> Result<(Box<SonarFrame>, f64, RenderStats)> {
    let mut sim = Simulator::new(cfg)?;
    let mut frame = SonarFrame::new_boxed();
    let p = SonarPose {
        position_ned_m: [req.pose[0], req.pose[1], req.pose[2]],
        yaw_rad: req.pose[3].to_radians(),
    };
    let ctx = PingContext {
        time_s: req.time_s,
        velocity_rel_water_body_mps: req.velocity_body_mps,
        structure: req.structure,
    };
    let t0 = Instant::now();
    let stats = sim.render_at(&p, &ctx, cfg.mission.seed, req.ping, &mut frame)?;
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    if let Some(kind) = req.sensor_fault {
        let params = netinspect_sonar::sensor_faults::SensorFaultParams::from_config(cfg);
        netinspect_sonar::sensor_faults::apply(
            kind,
            &mut frame,
            &params,
            cfg.mission.seed,
            req.ping,
        );
    }
    Ok((frame, ms, stats))
}

/// The Cartesian canvas of a frame.
pub fn canvas_of(cfg: &Config, frame: &SonarFrame) -> Result<GrayCanvas> {
    let mut conv = ScanConverter::thesis(cfg.sonar.range_max_m)?;
    let mut canvas = GrayCanvas::new(CANVAS_WIDTH_PX, CANVAS_HEIGHT_PX);
    conv.convert(frame, &mut canvas)?;
    Ok(canvas)
}

/// `frame` as another viewer's display would hand it over: scan-converted
/// onto this project's canvas, resized by `scale` (a triangle filter, as
/// an image viewer resamples) and read back as a fan image
/// ([`netinspect_sonar_adapters::fan_image_to_frame`]); the ping's pose
/// and header are kept.
pub fn as_display(cfg: &Config, frame: &SonarFrame, scale: f64) -> Result<Box<SonarFrame>> {
    let canvas = canvas_of(cfg, frame)?;
    let img = image::GrayImage::from_raw(
        canvas.width() as u32,
        canvas.height() as u32,
        canvas.data().to_vec(),
    )
    .ok_or_else(|| anyhow!("canvas of {}x{}", canvas.width(), canvas.height()))?;
    let (w, h) = (
        ((canvas.width() as f64 * scale).round() as u32).max(2),
        ((canvas.height() as f64 * scale).round() as u32).max(2),
    );
    let shown = image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle);
    let meta = netinspect_sonar_adapters::FrameMeta {
        seq: frame.header.seq,
        stamp_ns: frame.header.stamp_ns,
        sound_speed_mps: frame.sound_speed_mps,
        frequency_hz: frame.frequency_hz,
        vertical_fov_rad: frame.vertical_fov_rad,
        pose_ned: (frame.pose_valid != 0).then_some(frame.pose_ned),
    };
    // This project's canvas, scaled: the apex at the bottom centre, the
    // range over the image's height (the fan layout's defaults).
    let layout = ImageLayout::Fan {
        fov_rad: cfg.sonar.horizontal_fov_deg.to_radians(),
        range_max_m: cfg.sonar.range_max_m,
        apex_px: None,
        m_per_px: None,
        flip: false,
        mirror: false,
    };
    let mut out = layout.to_frame(w as usize, h as usize, shown.as_raw(), &meta)?;
    out.header = frame.header;
    Ok(out)
}

/// Writes the polar frame as a PNG (rows = range bins, nearest at the top).
pub fn write_polar_png(frame: &SonarFrame, path: &Path) -> Result<()> {
    let w = frame.n_beams as usize;
    let h = frame.n_bins as usize;
    image::save_buffer(
        path,
        &frame.data[..w * h],
        w as u32,
        h as u32,
        image::ExtendedColorType::L8,
    )
    .with_context(|| format!("writing {}", path.display()))
}

/// Writes a raw polar frame file: the `SonarFrame` bytes as laid out in shared memory.
pub fn write_raw_frame(frame: &SonarFrame, path: &Path) -> Result<()> {
    // SAFETY: SonarFrame is repr(C) plain old data; every byte of a boxed,
    // zero-initialised frame is initialised.
    let bytes = unsafe {
        std::slice::from_raw_parts(
            (frame as *const SonarFrame).cast::<u8>(),
            std::mem::size_of::<SonarFrame>(),
        )
    };
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// Reads a raw polar frame file written by [`write_raw_frame`].
pub fn read_raw_frame(path: &Path) -> Result<Box<SonarFrame>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let size = std::mem::size_of::<SonarFrame>();
    if bytes.len() != size {
        bail!(
            "{}: a raw frame is {size} bytes (SonarFrame), this file has {}",
            path.display(),
            bytes.len()
        );
    }
    let mut f = SonarFrame::new_boxed();
    // SAFETY: the destination is one SonarFrame of exactly `size` bytes;
    // any byte pattern is a valid SonarFrame (plain old data).
    unsafe {
        std::ptr::copy_nonoverlapping(
            bytes.as_ptr(),
            (&mut *f as *mut SonarFrame).cast::<u8>(),
            size,
        );
    }
    let _ = FRAME_DATA_LEN;
    Ok(f)
}

/// `netinspect render`.
pub fn render(
    cfg: &Config,
    req: &RenderRequest,
    out: &Path,
    polar: bool,
    raw: Option<&Path>,
) -> Result<Value> {
    let (frame, ms, st) = render_frame(cfg, req)?;
    if polar {
        write_polar_png(&frame, out)?;
    } else {
        canvas_of(cfg, &frame)?.to_png(out)?;
    }
    if let Some(r) = raw {
        write_raw_frame(&frame, r)?;
    }
    Ok(json!({
        "out": out.display().to_string(), "polar": polar,
        "width": if polar { frame.n_beams as usize } else { CANVAS_WIDTH_PX },
        "height": if polar { frame.n_bins as usize } else { CANVAS_HEIGHT_PX },
        "n_beams": frame.n_beams, "n_bins": frame.n_bins, "range_step_m": frame.range_step_m,
        "sonar_pose_ned": frame.pose_ned, "render_ms": ms,
        "time_s": req.time_s, "ping": req.ping, "structure": req.structure,
        "sensor_fault": req.sensor_fault.map(|k| k.as_str()),
        "clutter_level": cfg.clutter.level.as_str(),
        "stats": {"rays": st.rays, "post_hits": st.post_hits, "net_hits": st.net_hits,
                  "surface_hits": st.surface_hits, "seabed_hits": st.seabed_hits,
                  "fish_ray_hits": st.fish_ray_hits, "fish_in_view": st.fish_in_view,
                  "fish_echoes": st.fish_echoes, "tether_echoes": st.tether_echoes,
                  "collar_echoes": st.collar_echoes, "volume_scatterers": st.volume_scatterers},
    }))
}

/// JSON line of one detection (`netinspect detect --json`, ARCHITECTURE.md §8).
pub fn detection_json(file: &str, d: &Detection, cfg: &Config) -> Value {
    let mut stages = serde_json::Map::new();
    for (i, n) in stage::NAMES.iter().enumerate() {
        stages.insert((*n).to_string(), json!(d.stage_ns[i]));
    }
    let dc = &cfg.detector;
    // The measurement's distances are the vehicle centre's (d' of Eq. 6.13,
    // guidance's d_desired); the sonar sits the mount's forward offset
    // ahead of it (`sonar.mount_position_body_m`).
    let forward_m = cfg.sonar.mount().forward_m();
    json!({
        // `reason` is NetMeasurement's field name (ABI.md); `invalid_reason`
        // the name of its codes (`shared_types::invalid_reason`): both.
        "file": file, "valid": d.valid, "reason": invalid_reason::name(d.reason),
        "invalid_reason": invalid_reason::name(d.reason),
        "distance_from_vehicle_m": d.distance_corrected_m,
        "distance_from_sonar_m": d.distance_corrected_m - forward_m,
        "sonar_forward_of_vehicle_m": forward_m,
        "evidence": {"support_deg": d.support_deg, "contrast_grey": d.contrast_grey,
                     "returns": d.returns,
                     "hypotheses": d.hypotheses, "acquire_score": d.acquire_score,
                     "xi_grey": d.xi_grey},
        "thesis_distance_m": d.thesis_distance_m,
        "model": if dc.model.fits_wall(cfg.scene.post_count) { "wall" } else { "posts" },
        "hint": model_hint(d, cfg),
        "center_px": d.center_px, "center_m": d.center_m, "alpha_rad": d.alpha_rad,
        "distance_m": d.distance_m, "distance_corrected_m": d.distance_corrected_m,
        "gamma_rad": d.gamma_rad, "nearest_blob_px": d.nearest_blob_px,
        "n_points": d.n_points, "n_blobs": d.n_blobs, "pole_detected": d.pole_detected,
        "n_poles": d.n_poles, "mse": d.mse_px2, "lm_iterations": d.lm_iterations,
        "xi_grey": d.xi_grey,
        "params": {"d": dc.bilateral_d, "sigma_color": dc.bilateral_sigma_color,
                   "sigma_space": dc.bilateral_sigma_space, "threshold": dc.threshold},
        "stage_ns": stages,
    })
}

/// What to try when the post-circle model found no circle in an image
/// with returns: a net pen without posts in view is the wall model's
/// (`detector.model`); None otherwise.
fn model_hint(d: &Detection, cfg: &Config) -> Option<String> {
    let posts = !cfg.detector.model.fits_wall(cfg.scene.post_count);
    let circle_failed = matches!(
        d.reason,
        invalid_reason::NO_SUPPORT
            | invalid_reason::TOO_FEW_POINTS
            | invalid_reason::FIT_FAILED
            | invalid_reason::IMPLAUSIBLE
            | invalid_reason::LOW_CONTRAST
    );
    (posts && !d.valid && circle_failed && d.n_blobs > 0).then(|| {
        format!(
            "the post-circle model ({} posts, scene.post_circle_diameter_m {} m) found no \
             circle; for the net wall of a pen try --set detector.model=wall (or --config pen50)",
            cfg.scene.post_count, cfg.scene.post_circle_diameter_m
        )
    })
}

fn put(img: &mut image::RgbImage, x: f64, y: f64, c: [u8; 3]) {
    if x.is_finite() && y.is_finite() && x >= 0.0 && y >= 0.0 {
        let (xi, yi) = (x as u32, y as u32);
        if xi < img.width() && yi < img.height() {
            img.put_pixel(xi, yi, image::Rgb(c));
        }
    }
}

/// Overlay of the fit on the grey canvas (Figs. 4.6, 4.10): fit points green,
/// circle blue, pole blobs red, centre yellow.
pub fn overlay(d: &Detection, dump: &Dump) -> image::RgbImage {
    let g = &dump.gray;
    let mut img = image::RgbImage::new(g.width() as u32, g.height() as u32);
    for (i, v) in g.data().iter().enumerate() {
        let (x, y) = ((i % g.width()) as u32, (i / g.width()) as u32);
        img.put_pixel(x, y, image::Rgb([*v, *v, *v]));
    }
    for p in &dump.points {
        put(&mut img, p[0], p[1], [0, 255, 0]);
    }
    for p in &dump.poles {
        for dx in -2..=2 {
            for dy in -2..=2 {
                put(
                    &mut img,
                    p[0] + f64::from(dx),
                    p[1] + f64::from(dy),
                    [255, 0, 0],
                );
            }
        }
    }
    let [a, b] = d.center_px;
    let r = dump.radius_px;
    for k in 0..3600 {
        let t = f64::from(k) * std::f64::consts::TAU / 3600.0;
        put(&mut img, a + r * t.cos(), b + r * t.sin(), [64, 128, 255]);
    }
    for dx in -3..=3 {
        put(&mut img, a + f64::from(dx), b, [255, 255, 0]);
        put(&mut img, a, b + f64::from(dx), [255, 255, 0]);
    }
    img
}

/// One input of `detect`: a Cartesian canvas or a raw polar frame.
pub enum Input {
    /// A 512 × 598 PNG canvas.
    Canvas(GrayCanvas),
    /// A raw `SonarFrame` (scan-converted by the detector).
    Frame(Box<SonarFrame>),
}

/// How a PNG input of `detect` is laid out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImageLayout {
    /// This project's 512 × 598 canvas (`render`'s output, the thesis's).
    Canvas,
    /// Another sonar's polar image: columns are beams over `fov_rad` (the
    /// first at −FOV/2, the last at +FOV/2), rows range samples from
    /// `range_m[0]` (the nearest row) to `range_m[1]` (the far edge).
    Polar {
        /// Horizontal field of view, rad.
        fov_rad: f64,
        /// Nearest row's range and far edge of the last row, m.
        range_m: [f64; 2],
        /// The first row is the farthest.
        flip: bool,
        /// The first column is the starboard beam.
        mirror: bool,
    },
    /// Another sonar's Cartesian fan display.
    Fan {
        /// Horizontal field of view, rad.
        fov_rad: f64,
        /// Maximum range shown, m.
        range_max_m: f64,
        /// The sonar's pixel; `None`: the middle of the bottom edge (of the
        /// top edge with `flip`), as on this project's canvas.
        apex_px: Option<[f64; 2]>,
        /// Metres per pixel across and down the image; `None`: the range
        /// over the apex's distance to the far edge of the image, both ways.
        m_per_px: Option<[f64; 2]>,
        /// Range grows down the image (the apex at the top).
        flip: bool,
        /// Starboard is to the left.
        mirror: bool,
    },
}

impl ImageLayout {
    /// The sonar geometry the detector must be built for: the canvas's
    /// range (`sonar.range_max_m`) and the field of view
    /// (`sonar.horizontal_fov_deg`) of the images, written into `cfg`.
    pub fn apply_to(&self, cfg: &mut Config) {
        match *self {
            ImageLayout::Canvas => {}
            ImageLayout::Polar {
                fov_rad, range_m, ..
            } => {
                cfg.sonar.horizontal_fov_deg = fov_rad.to_degrees();
                cfg.sonar.range_max_m = range_m[1];
            }
            ImageLayout::Fan {
                fov_rad,
                range_max_m,
                ..
            } => {
                cfg.sonar.horizontal_fov_deg = fov_rad.to_degrees();
                cfg.sonar.range_max_m = range_max_m;
            }
        }
    }

    /// The frame of a `w` × `h` grey image laid out as `self` (polar or
    /// fan; the canvas is read as a canvas, not through a frame).
    pub fn to_frame(
        &self,
        w: usize,
        h: usize,
        grey: &[u8],
        meta: &netinspect_sonar_adapters::FrameMeta,
    ) -> Result<Box<SonarFrame>> {
        let mut frame = SonarFrame::new_boxed();
        let opts = netinspect_sonar_adapters::ConvertOptions::default();
        match *self {
            ImageLayout::Canvas => bail!("the canvas layout is read as a canvas, not a frame"),
            ImageLayout::Polar {
                fov_rad,
                range_m,
                flip,
                mirror,
            } => netinspect_sonar_adapters::polar_image_to_frame(
                &netinspect_sonar_adapters::PolarImage {
                    width: w,
                    height: h,
                    grey,
                    fov_rad,
                    range_start_m: range_m[0],
                    range_end_m: range_m[1],
                    far_row_first: flip,
                    starboard_column_first: mirror,
                },
                meta,
                &opts,
                &mut frame,
            )?,
            ImageLayout::Fan {
                fov_rad,
                range_max_m,
                apex_px,
                m_per_px,
                flip,
                mirror,
            } => {
                let apex = apex_px.unwrap_or([w as f64 / 2.0, if flip { 0.0 } else { h as f64 }]);
                let far_px = if flip { h as f64 - apex[1] } else { apex[1] };
                let m_per_px = m_per_px.unwrap_or([range_max_m / far_px.max(1.0); 2]);
                netinspect_sonar_adapters::fan_image_to_frame(
                    &netinspect_sonar_adapters::FanImage {
                        width: w,
                        height: h,
                        grey,
                        apex_px: apex,
                        m_per_px,
                        fov_rad,
                        range_max_m,
                        range_down: flip,
                        starboard_left: mirror,
                    },
                    meta,
                    &opts,
                    &mut frame,
                )?
            }
        }
        Ok(frame)
    }
}

/// Loads an input: a PNG laid out as `layout`, or a raw polar frame
/// (`.bin`/`.frame`, whose own header gives its geometry).
pub fn load_input(path: &Path, layout: &ImageLayout) -> Result<Input> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let image = ["png", "jpg", "jpeg"]
        .iter()
        .any(|x| ext.eq_ignore_ascii_case(x));
    if image {
        if *layout == ImageLayout::Canvas {
            return Ok(Input::Canvas(GrayCanvas::from_png(path)?));
        }
        let img = GrayCanvas::from_png_any(path)?;
        let (w, h) = (img.width(), img.height());
        let frame = layout
            .to_frame(
                w,
                h,
                img.data(),
                &netinspect_sonar_adapters::FrameMeta::default(),
            )
            .with_context(|| format!("{} ({w}x{h}, {layout:?})", path.display()))?;
        validate_frame(&frame).with_context(|| format!("{}", path.display()))?;
        Ok(Input::Frame(frame))
    } else {
        if *layout != ImageLayout::Canvas {
            bail!(
                "{}: --layout applies to PNG and JPEG images; this file (not .png, .jpg or .jpeg) is read as a raw frame, which carries its own geometry",
                path.display()
            );
        }
        let f = read_raw_frame(path)?;
        // A frame the scan conversion rejects is an error naming the file,
        // as for a canvas that does not decode.
        validate_frame(&f).with_context(|| format!("{}", path.display()))?;
        Ok(Input::Frame(f))
    }
}

/// `netinspect detect`: one JSON object per input.
///
/// The same path as the stack and `bench detector`: one [`Detector`] for
/// all files (scan-conversion tables, bilateral weights and work canvases
/// built once) and the fused bilateral + threshold; the full bilateral image
/// and the other intermediate images are only computed for `--dump`. A
/// second thread reads and decodes the next inputs meanwhile (at most
/// [`DECODE_AHEAD`] ahead).
///
/// Each file is a frame on its own (the detector forgets the track before
/// each, as for a first frame) unless `sequence`: then the files are one
/// sequence of pings, the track and its gates carried from file to file.
#[allow(clippy::too_many_arguments)]
pub fn detect(
    cfg: &Config,
    files: &[PathBuf],
    prior_m: Option<[f64; 2]>,
    prior_px: Option<[f64; 2]>,
    dump: Option<&Path>,
    layout: ImageLayout,
    sequence: bool,
) -> Result<Vec<Value>> {
    let mut det = Detector::new(&cfg.detector, &cfg.scene, &cfg.sonar)?;
    let prior = match (prior_px, prior_m) {
        (Some(p), _) => Some(p),
        (None, Some(m)) => Some(det.prior_from_m(m)),
        (None, None) => None,
    };
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Loaded>(DECODE_AHEAD);
        scope.spawn(move || {
            for f in files {
                // A closed channel: the detection loop stopped at an error.
                let sent = if is_sonar_log(f) {
                    send_log_pings(f, &tx)
                } else {
                    tx.send(Loaded {
                        name: f.clone(),
                        first_of_file: true,
                        input: load_input(f, &layout),
                    })
                    .is_ok()
                };
                if !sent {
                    break;
                }
            }
        });
        let several = files.len() > 1 || files.iter().any(|f| is_sonar_log(f));
        let mut out = Vec::with_capacity(files.len());
        for (i, l) in rx.into_iter().enumerate() {
            let sub = dump.map(|dir| {
                if several {
                    dir.join(format!("{i:04}"))
                } else {
                    dir.to_path_buf()
                }
            });
            // The pings of one log are one sequence whatever `sequence`.
            if !sequence && l.first_of_file {
                det.forget_track();
            }
            out.push(detect_one(
                &mut det,
                cfg,
                &l.name,
                &l.input?,
                prior,
                sub.as_deref(),
            )?);
        }
        Ok(out)
    })
}

/// One input of `detect` as its reader thread hands it over: a file, or
/// one ping of a `.oculus` log (named `FILE#PING_ID`).
struct Loaded {
    name: PathBuf,
    first_of_file: bool,
    input: Result<Input>,
}

/// A sonar log (an Oculus viewer `.oculus` log, an ARIS `.aris`
/// recording): by its first bytes whatever its name, or named as one (a
/// file named `.oculus` or `.aris` that is not one is refused as a log).
fn is_sonar_log(f: &Path) -> bool {
    let named = f
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("oculus") || e.eq_ignore_ascii_case("aris"));
    named
        || netinspect_sonar::logs::head_of(f, 8)
            .ok()
            .and_then(|h| netinspect_sonar::logs::LogFormat::of_head(&h))
            .is_some()
}

/// Sends every ping of the sonar log `f` as a frame (an Oculus log's other
/// messages skipped), named `FILE#ID` (the Oculus ping id, the ARIS frame
/// index); an error (unreadable, truncated, a ping that does not convert,
/// no ping at all) as the last item, naming the file and the ping. False
/// once the receiver is gone.
fn send_log_pings(f: &Path, tx: &std::sync::mpsc::SyncSender<Loaded>) -> bool {
    let fail = |e: anyhow::Error, first: bool| Loaded {
        name: f.to_path_buf(),
        first_of_file: first,
        input: Err(e),
    };
    let mut log = match netinspect_sonar::logs::SonarLog::open(f) {
        Ok(l) => l,
        Err(e) => return tx.send(fail(anyhow!(e), true)).is_ok(),
    };
    let mut pings = 0u64;
    while let Some(p) = log.next_ping() {
        let p = match p {
            Ok(p) => p,
            Err(e) => return tx.send(fail(anyhow!(e), pings == 0)).is_ok(),
        };
        let mut frame = SonarFrame::new_boxed();
        let meta = netinspect_sonar_adapters::FrameMeta {
            stamp_ns: (p.time_s.max(0.0) * 1e9) as u64,
            seq: pings,
            ..Default::default()
        };
        let name = PathBuf::from(format!("{}#{}", f.display(), p.id));
        let input = match p.to_frame(&meta, &mut frame) {
            Ok(()) => validate_frame(&frame)
                .map(|_| Input::Frame(frame))
                .with_context(|| name.display().to_string()),
            Err(why) => Err(anyhow!(
                "{}: ping {} (the {}th): {why}",
                f.display(),
                p.id,
                pings + 1
            )),
        };
        let stop = input.is_err();
        if tx
            .send(Loaded {
                name,
                first_of_file: pings == 0,
                input,
            })
            .is_err()
            || stop
        {
            return false;
        }
        pings += 1;
    }
    if pings == 0 {
        let e = anyhow!("{}: the {} holds no ping", f.display(), log.format().name());
        return tx.send(fail(e, true)).is_ok();
    }
    true
}

/// Inputs decoded ahead of the detection by `detect`'s reader thread.
pub const DECODE_AHEAD: usize = 2;

/// One input of `detect`; with `dump`, its intermediate images go there.
fn detect_one(
    det: &mut Detector,
    cfg: &Config,
    f: &Path,
    input: &Input,
    prior: Option<[f64; 2]>,
    dump: Option<&Path>,
) -> Result<Value> {
    let d = match dump {
        None => match input {
            Input::Canvas(c) => det.process_canvas(c, prior),
            Input::Frame(fr) => det.process_frame(fr, prior),
        },
        Some(dir) => {
            let (d, dmp) = match input {
                Input::Canvas(c) => det.process_canvas_with_dump(c, prior),
                Input::Frame(fr) => det.process_frame_with_dump(fr, prior),
            };
            write_dump(dir, &d, &dmp)?;
            d
        }
    };
    let mut v = detection_json(&f.display().to_string(), &d, cfg);
    if let Input::Frame(fr) = input {
        v["frame"] = frame_geometry_json(fr);
    }
    Ok(v)
}

/// What the detector was handed: beams, bins, the range they span and the
/// field of view between the outer beams (for an imported image, to check
/// the geometry given on the command line).
pub fn frame_geometry_json(f: &SonarFrame) -> Value {
    let nb = (f.n_beams as usize).min(f.beam_azimuth_rad.len());
    let az = &f.beam_azimuth_rad[..nb];
    let lo = az.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = az.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    json!({
        "n_beams": f.n_beams,
        "n_bins": f.n_bins,
        "range_m": [f.range_start_m, f.range_start_m + f64::from(f.n_bins) * f.range_step_m],
        "fov_deg": f64::from(hi - lo).to_degrees(),
    })
}

/// Writes the intermediate images of one detection into `dir`.
fn write_dump(dir: &Path, d: &Detection, dmp: &Dump) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    dmp.gray.to_png(&dir.join("gray.png"))?;
    dmp.bilateral.to_png(&dir.join("bilateral.png"))?;
    dmp.binary.to_png(&dir.join("binary.png"))?;
    let overlay_png = dir.join("overlay.png");
    overlay(d, dmp)
        .save(&overlay_png)
        .with_context(|| format!("writing {}", overlay_png.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `.oculus` log of `n` simulated pings of T1, 2.5 m from the posts
    /// facing the centre (the emulator's message for each frame), and the
    /// distance to expect from the vehicle centre.
    fn oculus_log(path: &Path, n: u32) -> (Config, f64) {
        let cfg = Config::for_scenario("T1", &[]).unwrap();
        let mut sim = Simulator::new(&cfg).unwrap();
        let c = cfg.scene.cage_center_ned_m;
        let x = c[0] - cfg.scene.post_radius_m() - 2.5;
        let pose = SonarPose {
            position_ned_m: [x, c[1], 2.0],
            yaw_rad: 0.0,
        };
        let mut w = netinspect_oculus::LogWriter::new(
            std::io::BufWriter::new(std::fs::File::create(path).unwrap()),
            1.7e9,
        )
        .unwrap();
        let mut f = SonarFrame::new_boxed();
        for k in 0..n {
            sim.render(&pose, 7, u64::from(k), &mut f).unwrap();
            let msg = netinspect_sonar::oculus_emu::frame_to_ping_message(
                &f,
                Default::default(),
                100 + k,
                2.0,
                0.0,
                f64::from(k) * 0.8,
            );
            w.write_message(1.7e9 + f64::from(k) * 0.8, &msg).unwrap();
        }
        w.into_inner().unwrap();
        (cfg, 2.5)
    }

    /// `detect` on one sonar log, as the CLI runs it by default.
    fn detect_log(cfg: &Config, log: &Path) -> Vec<Value> {
        detect(
            cfg,
            std::slice::from_ref(&log.to_path_buf()),
            None,
            None,
            None,
            ImageLayout::Canvas,
            false,
        )
        .unwrap()
    }

    /// Checks `detect`'s rows of the log `file`: row k is FILE#(`first` + k)
    /// and valid, its distance `want_m` ± `tol_m`.
    fn assert_valid_at(rows: &[Value], file: &str, first: usize, want_m: f64, tol_m: f64) {
        for (k, r) in rows.iter().enumerate() {
            assert!(
                r["file"]
                    .as_str()
                    .unwrap()
                    .ends_with(&format!("{file}#{}", first + k)),
                "{r}"
            );
            assert_eq!(r["valid"], true, "{r}");
            let d = r["distance_from_vehicle_m"].as_f64().unwrap();
            assert!((d - want_m).abs() < tol_m, "{d}");
        }
    }

    /// Issue 33 item 4: `detect` reads an Oculus log's pings as one
    /// sequence (each named FILE#PING_ID); a log cut short names the file
    /// and how far it got; a file that is not a log says so.
    #[test]
    fn detect_reads_the_pings_of_an_oculus_log() {
        let dir = std::env::temp_dir().join(format!("ni-oculus-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("pass.oculus");
        let (cfg, want_m) = oculus_log(&log, 4);
        let rows = detect_log(&cfg, &log);
        assert_eq!(rows.len(), 4);
        assert_valid_at(&rows, "pass.oculus", 100, want_m, 0.3);
        let bytes = std::fs::read(&log).unwrap();
        let cut = dir.join("cut.oculus");
        std::fs::write(&cut, &bytes[..bytes.len() - 1000]).unwrap();
        let e = detect(&cfg, &[cut], None, None, None, ImageLayout::Canvas, false).unwrap_err();
        let t = format!("{e:#}");
        assert!(
            t.contains("cut.oculus") && t.contains("after 3 pings"),
            "{t}"
        );
        let not = dir.join("not.oculus");
        std::fs::write(&not, b"hello, this is no sonar log at all, not even close").unwrap();
        let e = detect(&cfg, &[not], None, None, None, ImageLayout::Canvas, false).unwrap_err();
        assert!(format!("{e:#}").contains("not a sonar log"), "{e:#}");
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Issue 33 item 2: an ARIS recording (ARIS 3000, 128 beams, its lens
    /// table, written by `netinspect_aris::Writer` from simulator frames
    /// rendered over a wider fan): `detect` reads every frame as one
    /// sequence, named FILE#FRAME_INDEX, and finds pen50's net wall at its
    /// range through the ARIS geometry (sample period and start delay in
    /// microseconds, beams right to left; a 30° fan sees no three posts of
    /// a cage, so the scene is a net wall).
    #[test]
    fn detect_reads_the_frames_of_an_aris_recording() {
        let dir = std::env::temp_dir().join(format!("ni-aris-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("pass.aris");
        let want_m = 4.0;
        let cfg = Config::for_scenario(
            "pen50",
            &[
                "sonar.horizontal_fov_deg=34".into(),
                "sonar.n_beams=340".into(),
            ],
        )
        .unwrap();
        let mut sim = Simulator::new(&cfg).unwrap();
        let c = cfg.scene.cage_center_ned_m;
        let x = c[0] - cfg.scene.net_equator_radius_m - want_m;
        let pose = SonarPose {
            position_ned_m: [x, c[1], 4.0],
            yaw_rad: 0.0,
        };
        let mut w =
            netinspect_aris::Writer::new(std::fs::File::create(&path).unwrap(), 77).unwrap();
        let mut f = SonarFrame::new_boxed();
        for k in 0..3u32 {
            sim.render(&pose, 7, u64::from(k), &mut f).unwrap();
            let t_us = 1_700_000_000_000_000 + u64::from(k) * 200_000;
            let (h, samples) = netinspect_sonar::logs::frame_to_aris(
                &f,
                netinspect_aris::beams::system::ARIS_3000,
                128,
                k,
                t_us,
            )
            .unwrap();
            w.write_frame(&h, &samples).unwrap();
        }
        w.into_inner().unwrap();
        let rows = detect_log(&cfg, &path);
        assert_eq!(rows.len(), 3);
        assert_valid_at(&rows, "pass.aris", 0, want_m, 0.05);
        std::fs::remove_dir_all(&dir).ok();
    }
}
