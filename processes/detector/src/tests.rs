use super::*;
use netinspect_config::{Config, DetectorConfig};
use shared_types::frames::Mount;
use shared_types::{invalid_reason, SonarFrame, MAX_BEAMS};

fn cfg() -> Config {
    Config::default_config().unwrap()
}

/// The configuration's bilateral filter, the accumulation chosen by the CPU.
fn config_bilateral(dc: &DetectorConfig) -> Bilateral {
    Bilateral::new(
        dc.bilateral_d,
        dc.bilateral_sigma_color,
        dc.bilateral_sigma_space,
        Accumulation::Auto,
    )
    .unwrap()
}

/// A detector with the detector config `c` (the default scene, 15 m range).
fn with(c: &DetectorConfig) -> Detector {
    Detector::new(c, &cfg().scene, &cfg().sonar).unwrap()
}

/// The measurement is invalid for `reason`.
fn assert_invalid(det: &Detection, reason: u32) {
    assert!(!det.valid && det.reason == reason, "{det:?}");
}

/// The default detector, its circle radius (px) and scale (m/px), the pixel
/// of a cage centre `ahead_m` m straight ahead, and a black canvas to draw on.
fn blank_scene(ahead_m: f64) -> (Detector, f64, f64, [f64; 2], GrayCanvas) {
    let d = detector();
    let (r, m) = (d.radius_px(), d.m_per_px());
    (d, r, m, m_to_px([ahead_m, 0.0], m), GrayCanvas::thesis())
}

fn detector() -> Detector {
    let c = cfg();
    Detector::new(&c.detector, &c.scene, &c.sonar).unwrap()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The cage's centre (the posts' axes, what priors and `center_m` give)
/// of a synthetic canvas whose returns (the posts' faces) lie on the
/// circle centred at `faces` px: one post radius further from the sonar.
fn axis_of(faces: [f64; 2], m_per_px: f64) -> [f64; 2] {
    let face_px = 0.5 * cfg().scene.post_diameter_m / m_per_px;
    let (dx, dy) = (faces[0] - 256.0, faces[1] - 598.0);
    let n = dx.hypot(dy);
    [faces[0] + face_px * dx / n, faces[1] + face_px * dy / n]
}

/// Uniform frame: `nb` beams over ±30°, optionally right to left.
fn frame(nb: usize, nr: usize, reversed: bool) -> Box<SonarFrame> {
    let mut f = SonarFrame::new_boxed();
    f.n_beams = nb as u32;
    f.n_bins = nr as u32;
    f.range_start_m = 0.0;
    f.range_step_m = 15.0 / 598.0;
    let half = 30f64.to_radians();
    for i in 0..nb {
        let u = -half + 2.0 * half * i as f64 / (nb - 1) as f64;
        f.beam_azimuth_rad[i] = if reversed { -u } else { u } as f32;
    }
    f
}

#[test]
fn scan_conversion_point_target_reversed_128_beams() {
    let mut f = frame(128, 598, true);
    let (beam, bin) = (20usize, 400usize);
    f.data[bin * 128 + beam] = 255;
    let mut sc = ScanConverter::thesis(15.0).unwrap();
    let mut out = GrayCanvas::thesis();
    sc.convert(&f, &mut out).unwrap();
    let r = bin as f64 * f.range_step_m;
    let th = f64::from(f.beam_azimuth_rad[beam]);
    assert!(th > 0.0, "reversed order: beam 20 is to starboard");
    let m = sc.m_per_px();
    let expect = [r * th.sin() / m + 256.0, 598.0 - r * th.cos() / m];
    let (mut best, mut bv) = ([0.0; 2], 0u8);
    for y in 0..598 {
        for x in 0..512 {
            if out.get(x, y) > bv {
                bv = out.get(x, y);
                best = [x as f64, y as f64];
            }
        }
    }
    assert!(bv > 100, "peak {bv}");
    assert!(dist(best, expect) <= 1.0, "{best:?} vs {expect:?}");
    // Outside the fan is 0; the cache is reused.
    assert_eq!(out.get(0, 597), 0);
    sc.convert(&f, &mut out).unwrap();
    assert_eq!(sc.rebuilds(), 1);
    f.range_start_m = 0.5;
    sc.convert(&f, &mut out).unwrap();
    assert_eq!(sc.rebuilds(), 2);
}

#[test]
fn scan_conversion_nonuniform_and_same_as_forward_order() {
    // A frame and its beam-reversed copy convert to the same canvas.
    let mut a = frame(64, 300, false);
    let mut b = frame(64, 300, true);
    let mut rng = synth::SplitMix::new(3);
    for bin in 0..300 {
        for beam in 0..64 {
            let v = (rng.next_u64() & 0xff) as u8;
            a.data[bin * 64 + beam] = v;
            b.data[bin * 64 + (63 - beam)] = v;
        }
    }
    let mut sc = ScanConverter::thesis(15.0).unwrap();
    let (mut ca, mut cb) = (GrayCanvas::thesis(), GrayCanvas::thesis());
    sc.convert(&a, &mut ca).unwrap();
    sc.convert(&b, &mut cb).unwrap();
    assert_eq!(ca, cb);
    // Non-uniform spacing (denser in the middle) is accepted.
    for i in 0..64 {
        let u = -1.0 + 2.0 * i as f64 / 63.0;
        a.beam_azimuth_rad[i] = (0.5 * u * u.abs()) as f32;
    }
    sc.convert(&a, &mut ca).unwrap();
    assert!(ca.data().iter().any(|&v| v > 0));
}

#[test]
fn bad_frames_are_errors_not_panics() {
    let mut sc = ScanConverter::thesis(15.0).unwrap();
    let mut out = GrayCanvas::thesis();
    let mut d = detector();
    let mut f = frame(512, 598, false);
    f.n_beams = 0;
    assert!(sc.convert(&f, &mut out).is_err());
    assert_eq!(d.process_frame(&f, None).reason, invalid_reason::BAD_FRAME);
    f.n_beams = (MAX_BEAMS + 1) as u32;
    assert!(sc.convert(&f, &mut out).is_err());
    f.n_beams = 512;
    f.n_bins = 599;
    assert!(sc.convert(&f, &mut out).is_err());
    f.n_bins = 598;
    f.range_step_m = f64::NAN;
    assert_eq!(d.process_frame(&f, None).reason, invalid_reason::BAD_FRAME);
    f.range_step_m = 0.025;
    f.beam_azimuth_rad[7] = f32::NAN;
    assert!(sc.convert(&f, &mut out).is_err());
    f.beam_azimuth_rad[7] = f.beam_azimuth_rad[8];
    assert!(sc.convert(&f, &mut out).is_err(), "duplicate azimuth");
    // Empty (all-zero) and saturated frames.
    let mut f = frame(512, 598, false);
    assert_eq!(d.process_frame(&f, None).reason, invalid_reason::BLANK);
    f.data.fill(255);
    // A saturated frame is one blob, the whole fan, touching the sonar; the
    // thesis's pipeline accepted it as the net at 0.025 m. The evidence
    // checks name it (evidence.rs).
    let det = d.process_frame(&f, None);
    assert_invalid(&det, invalid_reason::SATURATED);
    // With the saturation test off, the fan is white after the threshold.
    let mut c = cfg().detector;
    c.saturated_share = 0.0;
    assert_invalid(&with(&c).process_frame(&f, None), invalid_reason::CLUTTERED);
    // And with that off too, no contrast between the band and the water.
    c.max_white_share = 0.0;
    assert_invalid(
        &with(&c).process_frame(&f, None),
        invalid_reason::LOW_CONTRAST,
    );
    // Uniform noise: cluttered, or without a supported, contrasted circle.
    let mut x = 0x1234_5678u32;
    for v in f.data.iter_mut() {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        *v = (x >> 24) as u8;
    }
    let det = d.process_frame(&f, None);
    assert!(!det.valid, "uniform noise: {det:?}");
    // Also with the per-frame threshold (median + 39 = 167 here), which
    // keeps sparse blobs of the noise: the band around any circle through
    // them is no brighter than the water beside it; with or without a prior.
    let mut c = cfg().detector;
    c.threshold_above_median_grey = 39.0;
    let mut valid = 0;
    for seed in 0..16u32 {
        let mut x = 0x1234_5678u32.wrapping_add(seed * 7919);
        for v in f.data.iter_mut() {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            *v = (x >> 24) as u8;
        }
        let mut da = with(&c);
        let prior = (seed % 2 == 1).then(|| da.prior_from_m([10.0, 0.0]));
        valid += usize::from(da.process_frame(&f, prior).valid);
    }
    assert_eq!(valid, 0, "uniform noise with the per-frame threshold");
    // Wrong canvas size.
    let det = d.process_canvas(&GrayCanvas::new(10, 10), None);
    assert_eq!(det.reason, invalid_reason::BAD_FRAME);
}

fn assert_fast_equals_full(img: &GrayCanvas, d: i32, sc: f64, ss: f64) {
    let full = bilateral_filter(img, d, sc, ss).unwrap();
    for xi in [1u8, 40, 90, 128, 200, 255] {
        let fast = bilateral_threshold_fast(img, d, sc, ss, xi).unwrap();
        assert!(fast == threshold(&full, xi), "xi {xi} d {d}");
    }
}

#[test]
fn fast_threshold_is_identical() {
    let c = cfg();
    let img = synth::speckled_scene(7, [300.0, 180.0], 255.0, 30.0);
    let dc = &c.detector;
    assert_fast_equals_full(
        &img,
        dc.bilateral_d,
        dc.bilateral_sigma_color,
        dc.bilateral_sigma_space,
    );
    assert_fast_equals_full(&img, 5, 20.0, 3.0);
    assert_fast_equals_full(&img, 0, 30.0, 2.0);
    for (w, h) in [(1, 1), (2, 3), (5, 1), (9, 9)] {
        let mut t = GrayCanvas::new(w, h);
        for (i, v) in t.data_mut().iter_mut().enumerate() {
            *v = (i * 97 % 256) as u8;
        }
        assert_fast_equals_full(&t, 9, 75.0, 75.0);
    }
    let flat = GrayCanvas::from_vec(20, 10, vec![77; 200]).unwrap();
    assert!(bilateral_filter(&flat, 9, 75.0, 75.0).unwrap() == flat);
}

#[test]
fn bilateral_matches_hand_computation() {
    // 3x3 image, radius 1 (taps: the 5-point cross), reflect-101 borders.
    let img = GrayCanvas::from_vec(3, 3, vec![10, 20, 30, 40, 50, 60, 70, 80, 90]).unwrap();
    let out = bilateral_filter(&img, 3, 10.0, 1.0).unwrap();
    let px = |x: isize, y: isize| {
        let r = |p: isize| {
            if p < 0 {
                -p
            } else if p > 2 {
                4 - p
            } else {
                p
            }
        };
        f32::from(img.get(r(x) as usize, r(y) as usize))
    };
    for y in 0..3isize {
        for x in 0..3isize {
            let c = px(x, y);
            let (mut s, mut ws) = (0f32, 0f32);
            for (dy, dx) in [(-1, 0), (0, -1), (0, 0), (0, 1), (1, 0)] {
                let v = px(x + dx, y + dy);
                let r2 = (dx * dx + dy * dy) as f64;
                let w = ((r2 * -0.5f64).exp() as f32)
                    * ((f64::from((v - c).abs()).powi(2) * -0.5 / 100.0).exp() as f32);
                ws += w;
                s = v.mul_add(w, s);
            }
            let e = (s / ws).round_ties_even() as u8;
            assert!(
                (i32::from(out.get(x as usize, y as usize)) - i32::from(e)).abs() <= 1,
                "({x},{y})"
            );
        }
    }
}

#[test]
fn ring_of_disks_recovers_centre() {
    let mut d = detector();
    let r = d.radius_px();
    // Vehicle ~4 m from the posts: centre 10.4 m ahead, 0.5 m to starboard.
    let truth = m_to_px([10.4, 0.5], d.m_per_px());
    let img = synth::ring_of_disks(truth, r, 20, 1.5, 255);
    let axis = axis_of(truth, d.m_per_px());
    let det = d.process_canvas(&img, Some([axis[0] + 8.0, axis[1] - 6.0]));
    assert!(det.valid, "{det:?}");
    assert!(
        dist(det.center_px, truth) < 1.0,
        "{:?} vs {truth:?}",
        det.center_px
    );
    // The disks are the posts' faces: the cage's centre is one post radius
    // (0.15 m) beyond the circle through them.
    let k = 1.0 + 0.15 / 10.4f64.hypot(0.5);
    assert!(
        (det.center_m[0] - 10.4 * k).abs() < 0.03 && (det.center_m[1] - 0.5 * k).abs() < 0.03,
        "{:?}",
        det.center_m
    );
    assert!(det.alpha_rad > 0.0, "centre to starboard: alpha > 0");
    assert!((det.alpha_rad - (0.5f64).atan2(10.4)).abs() < 0.01);
    assert!(!det.pole_detected);
    assert_eq!(d.previous_px(), Some(det.center_px));
    // The stored estimate is the next initial condition.
    let det2 = d.process_canvas(&img, None);
    assert!(det2.valid && dist(det2.center_px, truth) < 1.0);
    // Bigger disks: the plain fit (no filter) is unbiased.
    let img = synth::ring_of_disks(truth, r, 20, 4.0, 255);
    let pts: Vec<[f64; 2]> = label_blobs(&img, 4, [256.0, 598.0])
        .iter()
        .flat_map(|b| b.pixels().collect::<Vec<_>>())
        .collect();
    let f = fit_circle(&pts, r, [truth[0] - 20.0, truth[1] + 15.0]);
    assert!(f.converged && dist(f.center, truth) < 0.3, "{f:?}");
}

/// The M-estimator (`fit_estimator = "tukey"`): points on an arc with
/// outliers on both sides of it (a fish in front, a band behind). Least
/// squares is pulled; the inner filter drops only the points inside the
/// circle, so the band behind still pulls it; Tukey's biweight, started a
/// few px off, gives the outliers no weight.
#[test]
fn tukey_fit_ignores_outliers_on_both_sides() {
    let (r, truth) = (200.0, [256.0, 100.0]);
    let on = |deg: f64, dr: f64| {
        let a = deg.to_radians();
        [truth[0] + (r + dr) * a.cos(), truth[1] + (r + dr) * a.sin()]
    };
    let mut pts: Vec<[f64; 2]> = (0..60).map(|k| on(60.0 + f64::from(k), 0.0)).collect();
    // A band 6 px outside the circle over a third of the arc, and a fish
    // 8 px inside it.
    pts.extend((0..25).map(|k| on(95.0 + 0.8 * f64::from(k), 6.0)));
    pts.extend((0..10).map(|k| on(70.0 + 0.3 * f64::from(k), -8.0)));
    let init = [truth[0] + 3.0, truth[1] - 2.0];
    let ls = fit_circle(&pts, r, init);
    let inner = crate::fit::fit_with_inner_filter(pts.clone(), r, init, 0.5, 10, 30).fit;
    let tukey = crate::fit::fit_tukey(&pts, r, init, 12.0, 2.0, 10, 10);
    assert!(dist(ls.center, truth) > 1.0, "{ls:?}");
    assert!(dist(inner.center, truth) > 1.0, "{inner:?}");
    assert!(
        tukey.fit.converged && dist(tukey.fit.center, truth) < 0.2,
        "{tukey:?}"
    );
    assert_eq!(tukey.points.len(), 60, "the outliers end with no weight");
    assert!(tukey.fit.mse < 1e-6, "{tukey:?}");
    // Through the detector, on a ring of posts with a prior.
    let mut c = cfg();
    c.detector.fit_estimator = netinspect_config::FitEstimator::Tukey;
    let mut d = Detector::new(&c.detector, &c.scene, &c.sonar).unwrap();
    let faces = m_to_px([10.4, 0.0], d.m_per_px());
    let img = synth::ring_of_disks(faces, d.radius_px(), 20, 2.0, 255);
    let prior = d.prior_from_m(px_to_m(axis_of(faces, d.m_per_px()), d.m_per_px()));
    let det = d.process_canvas(&img, Some(prior));
    assert!(det.valid && dist(det.center_px, faces) < 1.0, "{det:?}");
    assert!(det.filter_rounds >= 1, "{det:?}");
}

#[test]
fn implausible_jump_and_prior_from_pose() {
    let mut d = detector();
    let m = d.m_per_px();
    // Eq. 4.16-4.18: start of Section 6.2.2, cage 15 m north, sonar 0.2 m forward.
    let sonar_ahead = Mount::new([0.2, 0.0, 0.0]);
    let p = prior_from_pose([30.0, 0.0], [15.0, 0.0], 0.0, &sonar_ahead, m);
    assert!(dist(p, [256.0, 598.0 - 14.8 / m]) < 1e-9);
    // Facing east, the cage to the north is on the port side (x < w/2).
    let p = prior_from_pose(
        [30.0, 0.0],
        [20.0, 0.0],
        std::f64::consts::FRAC_PI_2,
        &Mount::new([0.0; 3]),
        m,
    );
    assert!(dist(p, [256.0 - 10.0 / m, 598.0]) < 1e-6);
    assert!(dist(px_to_m(m_to_px([3.0, -1.0], m), m), [3.0, -1.0]) < 1e-12);
    let truth = m_to_px([10.4, 0.0], m);
    let img = synth::ring_of_disks(truth, d.radius_px(), 20, 1.5, 255);
    // A prior 5 m away: the search (default) finds the cage anyway.
    let det = d.process_canvas(&img, Some(d.prior_from_m([10.4, 5.0])));
    assert!(det.valid && dist(det.center_px, truth) < 2.0, "{det:?}");
    // The thesis's acquisition from the prior: with the fit gate (default)
    // no pixel is near the prior circle, so nothing is fitted.
    let mut c = cfg();
    c.detector.acquisition = netinspect_config::Acquisition::Prior;
    let mut d = Detector::new(&c.detector, &c.scene, &c.sonar).unwrap();
    let det = d.process_canvas(&img, Some(d.prior_from_m([10.4, 5.0])));
    assert_eq!(det.reason, invalid_reason::TOO_FEW_POINTS, "{det:?}");
    assert!(d.previous_px().is_none());
    // Without the gate (the thesis): the fit converges to the truth but the
    // jump is implausible.
    c.detector.fit_gate_m = 0.0;
    let mut d = Detector::new(&c.detector, &c.scene, &c.sonar).unwrap();
    let det = d.process_canvas(&img, Some(d.prior_from_m([10.4, 5.0])));
    assert_eq!(det.reason, invalid_reason::IMPLAUSIBLE, "{det:?}");
    assert!(d.previous_px().is_none());
}

#[test]
fn fit_gate_ignores_the_net_band_inside_the_posts() {
    // 2.5 m from the posts: one post ahead, a thick net band 1.0-1.6 m inside
    // the post circle (the spheroid net at 2 m depth) and far posts.
    let (mut d, r, m, truth, mut img) = blank_scene(8.7);
    for p in synth::post_positions(truth, r, 20, std::f64::consts::FRAC_PI_2) {
        if synth::in_fan(p[0], p[1], 512.0, 598.0) {
            synth::draw_disk(&mut img, p, 3.0, 255);
        }
    }
    draw_near_band(&mut img, truth, r - 1.0 / m, 24, 0.16, 255);
    let det = d.process_canvas(&img, Some([truth[0] + 4.0, truth[1] - 4.0]));
    assert!(det.valid, "{det:?}");
    assert!(
        dist(det.center_px, truth) < 0.5 / m,
        "{:?} vs {truth:?}",
        det.center_px
    );
}

/// A solid band of net on the near side of the circle centred at `truth`:
/// `thickness_px` rings inwards from radius `r0_px`, ±`half_span_rad`
/// around the line of sight.
fn draw_near_band(
    img: &mut GrayCanvas,
    truth: [f64; 2],
    r0_px: f64,
    thickness_px: u32,
    half_span_rad: f64,
    value: u8,
) {
    let steps = (half_span_rad / 0.003).round() as i32;
    for k in -steps..=steps {
        let a = std::f64::consts::FRAC_PI_2 + f64::from(k) * half_span_rad / f64::from(steps);
        for t in 0..thickness_px {
            let rr = r0_px - f64::from(t);
            synth::draw_disk(
                img,
                [truth[0] + rr * a.cos(), truth[1] + rr * a.sin()],
                1.0,
                value,
            );
        }
    }
}

/// Posts of radius `radius_px` on the posts' circle (centre `truth`,
/// radius `r` px), `k` post spacings (τ / 20) from the one nearest the
/// sonar for each `k` of `ks`.
fn draw_posts_at(
    img: &mut GrayCanvas,
    truth: [f64; 2],
    r: f64,
    ks: impl IntoIterator<Item = i32>,
    radius_px: f64,
) {
    for k in ks {
        let a = std::f64::consts::FRAC_PI_2 + f64::from(k) * std::f64::consts::TAU / 20.0;
        synth::draw_disk(
            img,
            [truth[0] + r * a.cos(), truth[1] + r * a.sin()],
            radius_px,
            255,
        );
    }
}

/// Net: fragments of an arc 10 px (0.25 m) inside the posts' circle
/// (centre `truth`, radius `r` px), on the near side.
fn draw_net_arc(img: &mut GrayCanvas, truth: [f64; 2], r: f64) {
    let rn = r - 10.0;
    for k in -14..=14 {
        let a0 = std::f64::consts::FRAC_PI_2 + f64::from(k) * 0.035;
        for t in 0..8 {
            let a = a0 + f64::from(t) * 0.0035;
            synth::draw_disk(
                img,
                [truth[0] + rn * a.cos(), truth[1] + rn * a.sin()],
                1.0,
                200,
            );
        }
    }
}

#[test]
fn pole_in_front_of_an_arc_is_detected_and_centre_adjusted() {
    // 1.8 m from the post circle: centre 8.2 m ahead.
    let (mut d, r, m, truth, mut img) = blank_scene(8.2);
    let pole = [truth[0], truth[1] + r];
    synth::draw_disk(&mut img, pole, 7.0, 255);
    // Neighbouring posts (further poles) at the post spacing.
    draw_posts_at(&mut img, truth, r, [-1, 1], 7.0);
    draw_net_arc(&mut img, truth, r);
    let axis = axis_of(truth, m);
    let (det, dump) = d.process_canvas_with_dump(&img, Some([axis[0] + 5.0, axis[1] - 5.0]));
    assert!(det.valid, "{det:?}");
    assert!(det.pole_detected);
    // The pole, its two neighbours at d_pole and (as the thesis notes) any
    // net fragment at that distance.
    assert!(det.n_poles >= 3, "{det:?}");
    assert!(dist(det.nearest_blob_px, pole) < 0.5);
    // Distance to the front of the pole (`post_leading_edge`): its
    // nearest pixel is (598 - pole_y - 7) px away. A solid saturated disk
    // is one flat top 14 px deep (no real post returns from behind its
    // face), read where its flanks' lines meet: within the disk.
    let behind_px = det.distance_m / m - (598.0 - pole[1] - 7.0);
    assert!(
        (-0.5..14.0).contains(&behind_px),
        "{behind_px} px behind the nearest pixel: {det:?}"
    );
    let before = dump.center_before_adjust_px.unwrap();
    assert!(
        dist(before, truth) > 5.0,
        "fit on the net is offset: {before:?}"
    );
    assert!(
        dist(det.center_px, truth) < 1.5,
        "{:?} vs {truth:?}",
        det.center_px
    );
    // The adjusted circle passes through the pole centroid.
    assert!((dist(det.center_px, det.nearest_blob_px) - r).abs() < 1e-6);
    assert!(dump.poles.len() == det.n_poles as usize && !dump.points.is_empty());
    assert!(dump.binary == bilateral_threshold_fast(&img, 9, 75.0, 75.0, 90).unwrap());
}

/// A fish between the sonar and the net (issue 16): with an initial
/// condition it is not taken for the pole of Section 4.4.3, so it neither
/// drags the centre onto itself (Eq. 4.21-4.23) nor removes the real posts
/// from the fit; with the thesis (`pole_gate_m` = `pole_adjust_max_m` = 0)
/// the fish is the pole and the cage is lost.
#[test]
fn a_fish_in_front_of_the_pole_is_not_taken_for_it() {
    let draw = |truth: [f64; 2], r: f64, m: f64| {
        let mut img = GrayCanvas::thesis();
        draw_posts_at(&mut img, truth, r, -2..=2, 7.0);
        draw_net_arc(&mut img, truth, r);
        // A fish the size of a post, 0.8 m in front of the nearest one.
        let fish = [truth[0], truth[1] + r + 0.8 / m];
        synth::draw_disk(&mut img, fish, 7.0, 255);
        (img, fish)
    };
    // 1.8 m from the post circle: centre 8.2 m ahead.
    let (mut d, r, m, truth, _) = blank_scene(8.2);
    let (img, fish) = draw(truth, r, m);
    let axis = axis_of(truth, m);
    let prior = Some([axis[0] + 5.0, axis[1] - 5.0]);
    let det = d.process_canvas(&img, prior);
    assert!(det.valid, "{det:?}");
    assert!(det.pole_detected, "{det:?}");
    assert!(dist(det.center_px, truth) * m < 0.1, "{det:?} vs {truth:?}");
    // The thesis: the fish is the pole, and the circle is moved through it.
    let mut c = cfg().detector;
    c.pole_gate_m = 0.0;
    c.pole_adjust_max_m = 0.0;
    let mut thesis = with(&c);
    let det0 = thesis.process_canvas(&img, prior);
    assert!(dist(det0.nearest_blob_px, fish) < 0.5, "{det0:?}");
    // Moved through the fish, its circle misses the posts: the cage is lost.
    assert!(dist(det0.center_px, truth) * m > 0.5, "{det0:?}");
    assert_invalid(&det0, invalid_reason::NO_SUPPORT);
}

/// Three returns on three neighbouring post sites, with the lattice's
/// other sites in the fan empty (fish that happen to line up), are not a
/// cage (`min_visible_share`); the same three are accepted with the share
/// test off (`track_min_returns` = 3 alone).
#[test]
fn a_circle_that_explains_few_of_the_posts_in_view_is_not_a_cage() {
    let (mut d, r, _, truth, _) = blank_scene(9.0);
    let mut img = GrayCanvas::thesis();
    img.fill(30);
    draw_posts_at(&mut img, truth, r, -1..=1, 4.0);
    let det = d.process_canvas(&img, Some(truth));
    assert_invalid(&det, invalid_reason::NO_SUPPORT);
    assert_eq!(det.returns, 3.0, "{det:?}");
    assert!(det.sites_visible >= 9, "{det:?}");
    let mut c = cfg().detector;
    c.min_visible_share = 0.0;
    let det0 = with(&c).process_canvas(&img, Some(truth));
    assert!(det0.valid, "{det0:?}");
    // A cage showing its posts in view: every site drawn.
    let mut full = GrayCanvas::thesis();
    full.fill(30);
    for p in synth::post_positions(truth, r, 20, std::f64::consts::FRAC_PI_2) {
        synth::draw_disk(&mut full, p, 4.0, 255);
    }
    let det1 = detector().process_canvas(&full, Some(truth));
    assert!(det1.valid, "{det1:?}");
    assert!(
        det1.returns >= 0.35 * f64::from(det1.sites_visible),
        "{det1:?}"
    );
}

#[test]
fn degenerate_inputs_do_not_panic() {
    let mut d = detector();
    assert_eq!(
        d.process_canvas(&GrayCanvas::thesis(), None).reason,
        invalid_reason::BLANK
    );
    let mut one = GrayCanvas::thesis();
    synth::draw_disk(&mut one, [256.0, 400.0], 1.0, 255);
    let det = d.process_canvas(&one, None);
    assert_eq!(det.reason, invalid_reason::TOO_FEW_POINTS, "{det:?}");
    assert_eq!(det.n_blobs, 1);
    // A straight line of pixels (collinear) and a single repeated point.
    let mut line = GrayCanvas::thesis();
    for x in 100..400 {
        line.set(x, 300, 255);
        line.set(x, 301, 255);
    }
    let _ = d.process_canvas(&line, None);
    let _ = d.process_canvas(&line, Some([f64::NAN, 1.0]));
    let same = vec![[10.0, 10.0]; 50];
    let f = fit_circle(&same, 20.0, [10.0, 10.0]);
    assert!(!f.center[0].is_nan());
    let f = fit_circle(&[], 20.0, [0.0, 0.0]);
    assert!(!f.converged);
    let col: Vec<[f64; 2]> = (0..50).map(|i| [f64::from(i), 5.0]).collect();
    let _ = fit_with_inner_filter(col, 1e9, [0.0, 1e12], 0.5, 10, 10);
    // Bad parameters are typed errors.
    assert!(Bilateral::new(9, f64::NAN, 1.0, Accumulation::Auto).is_err());
    assert!(ScanConverter::new(512, 598, 0.0).is_err());
    let mut c = cfg();
    c.sonar.range_max_m = -1.0;
    assert!(Detector::new(&c.detector, &c.scene, &c.sonar).is_err());
}

#[test]
fn distance_correction_fit() {
    let truth = [0.02, -0.05, 0.3];
    let s: Vec<(f64, f64)> = (0..40)
        .map(|i| {
            let g = -0.5 + f64::from(i) * 0.025;
            (g, truth[0] + truth[1] * g + truth[2] * g * g)
        })
        .collect();
    let c = fit_distance_correction(&s).unwrap();
    for i in 0..3 {
        assert!((c[i] - truth[i]).abs() < 1e-9, "{c:?}");
    }
    assert!(fit_distance_correction(&s[..2]).is_err());
    assert!(fit_distance_correction(&[(0.1, 1.0), (0.1, 2.0), (0.1, 3.0), (0.2, 1.0)]).is_err());
    // Applied as d' = d - f(gamma), with f 0.05 m off the calibrated one
    // (the blob's corrected distance then still agrees with the model's).
    let mut c2 = cfg();
    let [k0, k1, k2] = c2.detector.distance_correction;
    c2.detector.distance_correction = [k0 + 0.05, k1, k2];
    c2.detector.distance_correction_per_m = 0.0;
    let mut d = Detector::new(&c2.detector, &c2.scene, &c2.sonar).unwrap();
    let truth = m_to_px([10.4, 0.0], d.m_per_px());
    let img = synth::ring_of_disks(truth, d.radius_px(), 20, 1.5, 255);
    let det = d.process_canvas(&img, Some(axis_of(truth, d.m_per_px())));
    let g = det.gamma_rad;
    let f = k0 + 0.05 + k1 * g + k2 * g * g;
    assert!(
        (det.distance_m - det.distance_corrected_m - f).abs() < 1e-12,
        "{det:?}"
    );
    // A correction that puts the blob 0.6 m off the model: the model's
    // distance (vehicle centre, 0.2 m behind the sonar, to the posts'
    // circle about the cage's centre) is taken instead.
    c2.detector.distance_correction = [k0 + 0.6, k1, k2];
    let mut d = Detector::new(&c2.detector, &c2.scene, &c2.sonar).unwrap();
    let det = d.process_canvas(&img, Some(axis_of(truth, d.m_per_px())));
    let c = det.center_m;
    let model = (c[0] + 0.2).hypot(c[1]) - c2.scene.post_radius_m();
    assert!(
        det.valid && (det.distance_corrected_m - model).abs() < 1e-12,
        "{det:?}"
    );
    assert!((det.distance_m - det.distance_corrected_m - 0.6 - k0).abs() > 0.1);
}

#[test]
fn png_round_trip_and_errors() {
    let dir = std::env::temp_dir().join(format!("netinspect-det-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let img = synth::speckled_scene(1, [256.0, 100.0], 255.0, 30.0);
    let p = dir.join("a.png");
    img.to_png(&p).unwrap();
    assert!(GrayCanvas::from_png(&p).unwrap() == img);
    // Red colormap → grey keeps the intensity.
    let rgb: Vec<u8> = img.data().iter().flat_map(|&v| [v, v / 3, 0]).collect();
    let q = dir.join("red.png");
    image::save_buffer(&q, &rgb, 512, 598, image::ExtendedColorType::Rgb8).unwrap();
    assert!(GrayCanvas::from_png(&q).unwrap() == img);
    let small = dir.join("small.png");
    GrayCanvas::new(10, 10).to_png(&small).unwrap();
    let e = GrayCanvas::from_png(&small).unwrap_err().to_string();
    assert!(e.contains("10x10") && e.contains("512x598"), "{e}");
    assert!(GrayCanvas::from_png(&dir.join("missing.png")).is_err());
}

/// The fixtures of tools/python/check_bilateral.py (into
/// `NETINSPECT_BILATERAL_DIR` when set, else a temporary folder): the input,
/// the filter with fused and with separate accumulation, and the binary image
/// of the fused fast path. Each file reads back as written, the binary image
/// is the threshold of the full filter, and the two accumulations differ by
/// rounding only.
#[test]
fn write_bilateral_fixtures() {
    let dir = std::env::var_os("NETINSPECT_BILATERAL_DIR").map_or_else(
        || std::env::temp_dir().join(format!("netinspect-bf-{}", std::process::id())),
        std::path::PathBuf::from,
    );
    std::fs::create_dir_all(&dir).unwrap();
    let c = cfg().detector;
    let written = |name: String, img: &GrayCanvas| {
        let p = dir.join(name);
        img.to_png(&p).unwrap();
        assert!(GrayCanvas::from_png(&p).unwrap() == *img, "{}", p.display());
    };
    for (name, bg) in [("speckle30", 30.0), ("speckle45", 45.0)] {
        let img = synth::speckled_scene(11, [290.0, 190.0], 255.2, bg);
        written(format!("{name}_input.png"), &img);
        let mut filtered = Vec::new();
        for (tag, acc) in [
            ("fma", Accumulation::Fused),
            ("sep", Accumulation::Separate),
        ] {
            let mut f = Bilateral::new(
                c.bilateral_d,
                c.bilateral_sigma_color,
                c.bilateral_sigma_space,
                acc,
            )
            .unwrap();
            let mut out = GrayCanvas::thesis();
            f.filter(&img, &mut out);
            written(format!("{name}_ours_{tag}.png"), &out);
            filtered.push(out);
        }
        let max_diff = filtered[0]
            .data()
            .iter()
            .zip(filtered[1].data())
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(max_diff <= 1, "{name}: fma vs sep differ by {max_diff}");
        let binary = bilateral_threshold_fast(
            &img,
            c.bilateral_d,
            c.bilateral_sigma_color,
            c.bilateral_sigma_space,
            c.threshold,
        )
        .unwrap();
        let full = bilateral_filter(
            &img,
            c.bilateral_d,
            c.bilateral_sigma_color,
            c.bilateral_sigma_space,
        )
        .unwrap();
        assert!(binary == threshold(&full, c.threshold), "{name}");
        written(format!("{name}_ours_binary.png"), &binary);
    }
    if std::env::var_os("NETINSPECT_BILATERAL_DIR").is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// The pipeline on a speckled scene (its timing is `netinspect bench
/// detector`): the fused bilateral + threshold computes the filter only where
/// the neighbourhood straddles the threshold yet gives the full filter's
/// binary image, and the detection finds the centre, on a dark and on a
/// brighter background.
#[test]
fn fused_filter_computes_a_fraction_of_the_canvas_and_finds_the_centre() {
    let c = cfg();
    let dc = &c.detector;
    let mut d = Detector::new(dc, &c.scene, &c.sonar).unwrap();
    let truth = [290.0, 190.0];
    // Share of the canvas filtered exactly (measured: 12 % and 62 %).
    for (bg, max_share) in [(30.0, 0.25), (45.0, 0.75)] {
        let img = synth::speckled_scene(11, truth, 255.2, bg);
        let det = d.process_canvas(&img, Some(truth));
        assert!(det.valid, "bg {bg}: {det:?}");
        assert!(dist(det.center_px, truth) < 5.0, "bg {bg}: {det:?}");
        let evaluated = d.bilateral().last_evaluated;
        let total = img.width() * img.height();
        assert!(
            evaluated > 0 && (evaluated as f64) < max_share * total as f64,
            "bg {bg}: {evaluated} of {total} px"
        );
        let full = bilateral_filter(
            &img,
            dc.bilateral_d,
            dc.bilateral_sigma_color,
            dc.bilateral_sigma_space,
        )
        .unwrap();
        let mut fused = GrayCanvas::thesis();
        let mut f = config_bilateral(dc);
        f.filter_threshold(&img, dc.threshold, &mut fused);
        assert!(fused == threshold(&full, dc.threshold), "bg {bg}");
    }
}

#[test]
fn a_fish_in_front_of_the_posts_does_not_shorten_the_model_distance() {
    // Posts 8 m ahead (centre 14.4 m), a fish-sized blob 5 m ahead on the axis.
    let mut c = cfg().detector;
    c.model_band_m = 0.5;
    let mut d = Detector::new(&c, &cfg().scene, &cfg().sonar).unwrap();
    let r = d.radius_px();
    let m = d.m_per_px();
    let truth = m_to_px([14.4, 0.0], m);
    let mut img = synth::ring_of_disks(truth, r, 20, 4.0, 255);
    let fish = m_to_px([5.0, 0.0], m);
    synth::draw_disk(&mut img, fish, 4.0, 255);
    let det = d.process_canvas(&img, Some(truth));
    assert!(det.valid, "{det:?}");
    // The thesis's Eq. 4.24 measures to the fish; the model to the post.
    assert!((det.thesis_distance_m - 5.0).abs() < 0.2, "{det:?}");
    assert!((det.distance_m - 8.0).abs() < 0.2, "{det:?}");
    // Off (model_band_m = 0): the thesis's blob, the fish (read at its
    // front's peak; `thesis_distance_m` at its nearest pixel, Eq. 4.24 as
    // printed).
    let mut c0 = cfg().detector;
    c0.model_band_m = 0.0;
    let mut d0 = Detector::new(&c0, &cfg().scene, &cfg().sonar).unwrap();
    let det0 = d0.process_canvas(&img, Some(truth));
    assert!(
        (det0.distance_m - det0.thesis_distance_m).abs() < 0.1,
        "{det0:?}"
    );
    assert!((det0.distance_m - 5.0).abs() < 0.2, "{det0:?}");
}

/// Issue 16 item 4: the search finds a cage 5 m from the prior, or with no
/// prior at all, where the thesis's gated fit from the prior finds nothing.
#[test]
fn acquisition_finds_the_cage_far_from_the_prior_and_without_one() {
    let c = cfg();
    assert_eq!(
        c.detector.acquisition,
        netinspect_config::Acquisition::Search
    );
    let mut d = detector();
    let (r, m) = (d.radius_px(), d.m_per_px());
    let truth_m = [8.6, 0.4];
    let truth = m_to_px(truth_m, m);
    let img = synth::speckled_scene(5, truth, r, 30.0);
    let wrong = d.prior_from_m([truth_m[0] + 3.0, truth_m[1] - 4.0]);
    let det = d.process_canvas(&img, Some(wrong));
    assert!(det.valid, "{det:?}");
    assert!(dist(det.center_px, truth) * m < 0.2, "{det:?} vs {truth:?}");
    assert!(det.hypotheses >= 2 && det.acquire_score >= 4.0, "{det:?}");
    // Tracking: one fit, no search.
    let det = d.process_canvas(&img, Some(det.center_px));
    assert!(det.valid && det.hypotheses == 0, "{det:?}");
    // No prior, no track.
    let mut d = detector();
    let det = d.process_canvas(&img, None);
    assert!(det.valid && dist(det.center_px, truth) * m < 0.2, "{det:?}");
    // The thesis's acquisition from the wrong prior fits nothing.
    let mut t = c.detector.clone();
    t.acquisition = netinspect_config::Acquisition::Prior;
    let mut d = Detector::new(&t, &c.scene, &c.sonar).unwrap();
    let det = d.process_canvas(&img, Some(wrong));
    assert!(!det.valid, "{det:?}");
}

/// Returns that are not a cage (fish-sized blobs at random) are not
/// acquired: no lattice of posts explains them.
#[test]
fn scattered_returns_are_not_acquired_as_a_cage() {
    let mut rng = synth::SplitMix::new(9);
    let mut valid = 0;
    for _ in 0..20 {
        let mut img = GrayCanvas::thesis();
        let mut placed = 0;
        while placed < 12 {
            let (x, y) = (rng.uniform() * 512.0, rng.uniform() * 598.0);
            if synth::in_fan(x, y, 512.0, 598.0) {
                synth::draw_disk(&mut img, [x, y], 4.0, 220);
                placed += 1;
            }
        }
        let mut d = detector();
        valid += usize::from(d.process_canvas(&img, None).valid);
    }
    assert!(valid <= 1, "{valid} of 20 fish-only frames acquired");
}

/// After `reacquire_after_invalid` invalid pings the track is dropped and
/// the search runs again.
#[test]
fn a_lost_track_is_acquired_again() {
    let c = cfg();
    let mut d = detector();
    let m = d.m_per_px();
    let first = m_to_px([8.6, 0.4], m);
    let img = synth::speckled_scene(5, first, d.radius_px(), 30.0);
    assert!(d.process_canvas(&img, None).valid);
    let blank = GrayCanvas::thesis();
    for _ in 0..c.detector.reacquire_after_invalid {
        assert!(!d.process_canvas(&blank, Some(first)).valid);
    }
    // The cage is now 4 m to port: the old track's gate misses it.
    let moved = m_to_px([8.6, -3.6], m);
    let img = synth::speckled_scene(6, moved, d.radius_px(), 30.0);
    let det = d.process_canvas(&img, Some(first));
    assert!(det.valid && det.hypotheses >= 2, "{det:?}");
    assert!(dist(det.center_px, moved) * m < 0.2, "{det:?}");
}

/// Issue 17: on pen50 (no posts) the detector fits the net wall: from 1.5,
/// 3 and 6 m, facing the net or turned 20° from its normal, with the pen's
/// fish and clutter, the distance and the normal's bearing come from the
/// model; with only the fish and clutter in view no wall is reported.
#[test]
fn the_net_wall_of_a_commercial_pen_is_measured_from_the_model() {
    use netinspect_sonar::{PingContext, Simulator, SonarPose};
    let c = Config::for_scenario("pen50", &[]).unwrap();
    let mut sim = Simulator::new(&c).unwrap();
    let centre = c.scene.true_cage_center_ned_m();
    let r = c.scene.net_equator_radius_m;
    let mut frame = SonarFrame::new_boxed();
    let (mut n, mut empty_valid) = (0, 0);
    for (k, (d_m, turn_deg)) in [(1.5, 0.0f64), (1.5, 20.0), (3.0, -20.0), (6.0, 0.0)]
        .into_iter()
        .enumerate()
    {
        for az_deg in [180.0f64, 120.0, 250.0] {
            // The vehicle outside the net at bearing az from the centre.
            let az = az_deg.to_radians();
            let p = [
                centre[0] + (r + d_m) * az.cos(),
                centre[1] + (r + d_m) * az.sin(),
            ];
            let to_centre = (centre[1] - p[1]).atan2(centre[0] - p[0]);
            let pose = SonarPose {
                position_ned_m: [p[0], p[1], 4.0],
                yaw_rad: to_centre + turn_deg.to_radians(),
            };
            let seq = (k * 10) as u64 + az_deg as u64;
            for structure in [true, false] {
                let ctx = PingContext {
                    time_s: 30.0 + seq as f64,
                    structure,
                    ..PingContext::default()
                };
                sim.render_at(&pose, &ctx, 3, seq, &mut frame).unwrap();
                let mut d = Detector::new(&c.detector, &c.scene, &c.sonar).unwrap();
                let det = d.process_frame(&frame, None);
                if !structure {
                    empty_valid += usize::from(det.valid);
                    continue;
                }
                n += 1;
                assert!(det.valid, "{d_m} m, {turn_deg}°, az {az_deg}: {det:?}");
                // The current (0.1 m/s) moves the net by a few cm.
                let err = det.distance_corrected_m - d_m;
                assert!(
                    err.abs() < 0.1,
                    "{d_m} m, {turn_deg}°: distance {err:+.3} m off"
                );
                let alpha_err = det.alpha_rad + turn_deg.to_radians();
                assert!(
                    alpha_err.abs() < 1.5f64.to_radians(),
                    "{d_m} m, {turn_deg}°: normal {:.2}° off",
                    alpha_err.to_degrees()
                );
            }
        }
    }
    assert_eq!(n, 12);
    assert!(
        empty_valid <= 1,
        "{empty_valid} of 12 frames without the net reported a wall"
    );
}

/// The Weibull CFAR's ξ (`threshold_false_alarm`): on a linear sonar's
/// Rayleigh speckle and on a log-compressed image of the same speckle at
/// two gains, with 2 % of the fan returns, ξ admits the water's share it
/// is set to (1e-3, within a factor of 2) and moves with the gain; a fixed
/// offset over the median does not (it admits 2 % of the linear water);
/// black, flat and uniformly random water have no tail to fit.
#[test]
fn the_weibull_threshold_admits_its_share_of_any_water() {
    use crate::bilateral::{frame_threshold, grey_histogram, weibull_threshold};
    let pfa = 1e-3;
    // The water's pixels (every one but each 50th, a return at 230) from
    // `grey`, a function of a unit-mean Rayleigh sample.
    let make = |grey: &dyn Fn(f64) -> f64| {
        let mut rng = synth::SplitMix::new(5);
        let mut c = GrayCanvas::thesis();
        for (i, v) in c.data_mut().iter_mut().enumerate() {
            let g = grey(rng.rayleigh_unit_mean());
            *v = if i % 50 == 0 {
                230
            } else {
                g.round().clamp(1.0, 255.0) as u8
            };
        }
        c
    };
    let share_above = |c: &GrayCanvas, xi: u8| {
        let water = c.data().iter().enumerate().filter(|(i, _)| i % 50 != 0);
        let (mut n, mut above) = (0usize, 0usize);
        for (_, &v) in water {
            n += 1;
            above += usize::from(v >= xi);
        }
        above as f64 / n as f64
    };
    let xi_of = |c: &GrayCanvas| weibull_threshold(&grey_histogram(c), None, 90, pfa, 0.0);
    // Linear amplitude, mean 30: ξ near the speckle's 99.9 % point (88).
    let linear = make(&|r| 30.0 * r);
    let xi = xi_of(&linear);
    let share = share_above(&linear, xi);
    assert!((84..=94).contains(&xi), "linear: xi {xi}");
    assert!(share > pfa / 2.0 && share < pfa * 2.0, "linear: {share}");
    let offset = frame_threshold(&linear, None, 90, 39.0);
    assert!(
        share_above(&linear, offset) > 10.0 * pfa,
        "median + 39 = {offset}"
    );
    // Log-compressed (4 grey per dB of amplitude): the same share, and 6 dB
    // more gain moves ξ by the water's 24 grey.
    let log_at = |gain_db: f64| make(&|r: f64| 50.0 + 4.0 * (20.0 * r.log10() + gain_db));
    let (lo, hi) = (log_at(0.0), log_at(6.0));
    let (xi_lo, xi_hi) = (xi_of(&lo), xi_of(&hi));
    for (c, xi) in [(&lo, xi_lo), (&hi, xi_hi)] {
        let share = share_above(c, xi);
        assert!(
            share > pfa / 2.0 && share < pfa * 2.0,
            "log: xi {xi} admits {share}"
        );
        assert!(xi < 230, "log: xi {xi} loses the returns");
    }
    assert!((22..=26).contains(&(xi_hi - xi_lo)), "{xi_lo} -> {xi_hi}");
    // No tail to fit: black water (fan known), flat water: the fixed ξ.
    let flat = make(&|_| 60.0);
    assert_eq!(xi_of(&flat), 90);
    let half = Some(GrayCanvas::thesis().data().len() / 2);
    let mut black = GrayCanvas::thesis();
    for (i, v) in black.data_mut().iter_mut().enumerate() {
        *v = if i % 50 == 0 { 200 } else { 0 };
    }
    assert_eq!(
        weibull_threshold(&grey_histogram(&black), half, 90, pfa, 0.0),
        90
    );
    assert_eq!(
        weibull_threshold(&grey_histogram(&linear), None, 90, 0.0, 0.0),
        90
    );
    // Uniformly random grey (no water at all): ξ at the top of the scale.
    // (the Rayleigh sample through its own distribution function).
    let h = std::f64::consts::PI / 4.0;
    let noise = make(&|r: f64| 255.0 * (-h * r * r).exp());
    assert!(xi_of(&noise) >= 250, "noise: {}", xi_of(&noise));
}

// The floor over the water's median (`threshold_floor_above_median_grey`):
// speckle smoothed over 4 looks (a display resampled from the sonar's
// grid) has a short tail, and the fit falls to 29 grey over the median;
// the floor holds ξ 35 over it. On single-look speckle, log or linear, the
// fit is already above the floor, which changes nothing.
#[test]
fn the_floor_holds_xi_over_a_smoothed_waters_median() {
    use crate::bilateral::{grey_histogram, weibull_threshold};
    let pfa = 1e-4;
    let mut rng = synth::SplitMix::new(9);
    let log_grey = |r: f64| 50.0 + 4.0 * 20.0 * r.log10();
    let mut make = |looks: usize, grey: &dyn Fn(f64) -> f64| {
        let mut c = GrayCanvas::thesis();
        for v in c.data_mut().iter_mut() {
            let g: f64 = (0..looks)
                .map(|_| grey(rng.rayleigh_unit_mean()))
                .sum::<f64>()
                / looks as f64;
            *v = g.round().clamp(1.0, 255.0) as u8;
        }
        c
    };
    let smoothed = make(4, &log_grey);
    let median = {
        let mut v = smoothed.data().to_vec();
        v.sort_unstable();
        f64::from(v[v.len() / 2])
    };
    let h = grey_histogram(&smoothed);
    let fit = weibull_threshold(&h, None, 90, pfa, 0.0);
    let floored = weibull_threshold(&h, None, 90, pfa, 35.0);
    assert!(f64::from(fit) < median + 32.0, "fit {fit}, median {median}");
    assert!(
        (f64::from(floored) - (median + 35.0)).abs() <= 1.0,
        "floored {floored}, median {median}"
    );
    for (name, c) in [
        ("log", make(1, &log_grey)),
        ("linear", make(1, &|r: f64| 30.0 * r)),
    ] {
        let h = grey_histogram(&c);
        assert_eq!(
            weibull_threshold(&h, None, 90, pfa, 35.0),
            weibull_threshold(&h, None, 90, pfa, 0.0),
            "{name}"
        );
    }
}

#[test]
fn the_frame_threshold_follows_the_waters_level() {
    use crate::bilateral::frame_threshold;
    // A fan of water at 51 grey (half the canvas; the rest 0, outside the
    // fan) with 2 % returns at 150: ξ = 51 + 39 = 90, the thesis's.
    let make = |water: u8, ret: u8| {
        let mut c = GrayCanvas::thesis();
        let n = c.data().len();
        for (i, v) in c.data_mut().iter_mut().enumerate() {
            *v = if i < n / 2 {
                0
            } else if i % 50 == 0 {
                ret
            } else {
                water
            };
        }
        c
    };
    let half = Some(GrayCanvas::thesis().data().len() / 2);
    assert_eq!(frame_threshold(&make(51, 150), None, 90, 39.0), 90);
    assert_eq!(frame_threshold(&make(51, 150), half, 90, 39.0), 90);
    // 6 dB weaker (25 grey lower everywhere): ξ follows, the returns stay.
    let weak = frame_threshold(&make(26, 125), None, 90, 39.0);
    assert_eq!(weak, 65);
    assert!(125 >= weak && 26 < weak);
    // 0 = the fixed ξ; a blank canvas keeps it too.
    assert_eq!(frame_threshold(&make(26, 125), None, 90, 0.0), 90);
    assert_eq!(frame_threshold(&GrayCanvas::thesis(), None, 90, 39.0), 90);
    // Clamped below full scale.
    assert_eq!(frame_threshold(&make(250, 255), None, 90, 39.0), 254);
    // Black water (noise-gated): without the fan's size there is no level
    // (the nonzero pixels are the returns): fixed; with it, the fan's
    // median is 0 and ξ = 39.
    let black = make(0, 200);
    assert_eq!(frame_threshold(&black, None, 90, 39.0), 90);
    assert_eq!(frame_threshold(&black, half, 90, 39.0), 39);
    // The level at a quantile (`threshold_level_quantile`): 2 % of the
    // fan's pixels are returns, so its 0.95 quantile is water and its
    // 0.99 quantile a return; 0.5 is the median.
    let img = make(26, 125);
    use crate::bilateral::frame_threshold_at;
    assert_eq!(frame_threshold_at(&img, None, 90, 16.0, 0.95), 42);
    assert_eq!(frame_threshold_at(&img, None, 90, 16.0, 0.99), 141);
    assert_eq!(
        frame_threshold_at(&img, None, 90, 39.0, 0.5),
        frame_threshold(&img, None, 90, 39.0)
    );
}

/// A frame with two circles of posts (a neighbouring cage 7 m to port,
/// posts only): from either prior and without one the detector takes one
/// of them whole, never a circle between them, and keeps it while it
/// tracks it, through the track's checks too. (From a map prior on the
/// neighbour it takes the cage that explains more returns: a map gives way
/// to the image, a track that explains enough posts does not.)
#[test]
fn a_frame_with_two_cages_gives_one_of_them_never_a_mixture() {
    let (r, m) = (detector().radius_px(), detector().m_per_px());
    let (a, b) = (m_to_px([8.6, 3.5], m), m_to_px([8.6, -3.5], m));
    let mut img = synth::speckled_scene(11, a, r, 30.0);
    for p in synth::post_positions(b, r, 20, 0.1) {
        if synth::in_fan(p[0], p[1], 512.0, 598.0) {
            synth::draw_disk(&mut img, p, 5.0, 210);
        }
    }
    let whole = |det: &Detection| {
        let (ea, eb) = (dist(det.center_px, a) * m, dist(det.center_px, b) * m);
        assert!(det.valid && ea.min(eb) < 0.3, "{det:?}: {ea} m / {eb} m");
        if ea < eb {
            a
        } else {
            b
        }
    };
    for prior in [Some(a), Some(b), None] {
        let mut d = detector();
        let first = d.process_canvas(&img, prior);
        let which = whole(&first);
        // Tracking it: one fit in its gate, the same cage.
        let next = d.process_canvas(&img, Some(first.center_px));
        assert_eq!(next.hypotheses, 0, "{next:?}");
        assert_eq!(whole(&next), which);
    }
    // From the cage's own prior, that cage.
    let det = detector().process_canvas(&img, Some(a));
    assert_eq!(whole(&det), a);
    // A detector tracking the neighbour (it alone in view first) keeps it
    // through the track's checks, though the other shows more posts.
    let c = cfg();
    let mut d = detector();
    let alone = synth::speckled_scene(12, b, r, 30.0);
    let mut last = d.process_canvas(&alone, Some(b));
    assert_eq!(whole(&last), b);
    let mut checks = 0;
    for _ in 0..3 * c.detector.acquire_check_every {
        last = d.process_canvas(&img, Some(last.center_px));
        checks += usize::from(last.hypotheses > 0);
        assert_eq!(whole(&last), b, "{last:?}");
    }
    assert!(checks >= 2, "{checks} checks");
}

/// The net hangs 0.25 m inside the posts (scene.net_equator_radius_m at
/// 4 m depth) and its near band, many times the posts' pixels, pulls the
/// fitted circle beyond the near posts: the far posts then fall out of its
/// band. Sliding the circle along the line of sight
/// (`lattice_search_m`) finds the centre whose lattice explains them.
#[test]
fn a_net_inside_the_posts_does_not_hide_the_far_posts() {
    let (mut d, r, m, truth, mut img) = blank_scene(8.6);
    img.fill(30);
    let mut posts = 0;
    for p in synth::post_positions(truth, r, 20, std::f64::consts::FRAC_PI_2) {
        if synth::in_fan(p[0], p[1], 512.0, 598.0) && p[1] > 4.0 {
            synth::draw_disk(&mut img, p, 3.0, 255);
            posts += 1;
        }
    }
    // A thick near band of net, 10 px (0.25 m) inside the posts.
    draw_near_band(&mut img, truth, r - 0.25 / m, 6, 0.18, 230);
    let prior = Some(axis_of(truth, m));
    let mut c = cfg().detector;
    c.lattice_search_m = 0.0;
    let det0 = with(&c).process_canvas(&img, prior);
    // The fit alone: on the net, 0.28 m beyond the near posts, explaining
    // 2 of the 9 posts in view.
    assert_invalid(&det0, invalid_reason::NO_SUPPORT);
    assert!(dist(det0.center_px, truth) * m > 0.2, "{det0:?}");
    assert!(det0.returns <= 2.0, "{det0:?}");
    let det = d.process_canvas(&img, prior);
    assert!(det.valid, "{det:?}");
    assert_eq!(det.returns, f64::from(posts), "{det:?}");
    assert!(dist(det.center_px, truth) * m < 0.1, "{det:?} vs {truth:?}");
    // Along the line of sight: α is the fit's.
    assert_eq!(det.alpha_rad, det0.alpha_rad);
}

/// The CFAR along range (`threshold_range_rings`): on log-compressed
/// Rayleigh water whose level rises 60 grey from the sonar to the fan's
/// range (a TVG off the echo's loss), with 2 % returns, six rings admit
/// the share of the water they are set to in every ring (1e-3, within a
/// factor of 3), where the whole fan's one ξ (the mixture's broad tail
/// puts it at the brightest water's) admits less than a tenth in the two
/// near ones. With a bright band (a
/// close pass's net, 10 dB over its water) over half of the second ring
/// no ring admits more than 3× the share and the band stands over its ξ.
/// One ring is the whole fan's ξ everywhere; the fused filter + threshold
/// against the per-pixel map is bit-identical to thresholding the full
/// filter.
#[test]
fn the_cfar_along_range_admits_its_share_in_every_ring() {
    use crate::bilateral::{grey_histogram, weibull_threshold};
    use crate::cfar::{threshold_map, RangeCfar};
    let pfa = 1e-3;
    let (w, h) = (GrayCanvas::thesis().width(), GrayCanvas::thesis().height());
    let range_px = h as f64;
    let range_of = |i: usize| {
        let (x, y) = ((i % w) as f64, (i / w) as f64);
        (h as f64 - y).hypot(x - w as f64 / 2.0)
    };
    let ring = |i: usize| ((range_of(i) / range_px * 6.0) as usize).min(5);
    let in_band = |i: usize| (1.0..1.5).contains(&(range_of(i) / range_px * 6.0));
    let make = |band: bool| {
        let mut rng = synth::SplitMix::new(9);
        let mut c = GrayCanvas::thesis();
        for (i, v) in c.data_mut().iter_mut().enumerate() {
            let level = 50.0 + 60.0 * (range_of(i) / range_px).min(1.0);
            let g = level + 4.0 * 20.0 * rng.rayleigh_unit_mean().log10();
            let g = if band && in_band(i) { g + 40.0 } else { g };
            *v = if i % 50 == 0 {
                250
            } else {
                g.round().clamp(1.0, 255.0) as u8
            };
        }
        c
    };
    // The share of ring r's water (not the returns, not the band) at or
    // over its ξ.
    let share = |c: &GrayCanvas, xi: &dyn Fn(usize) -> u8, r: usize, band: bool| {
        let (mut n, mut above) = (0usize, 0usize);
        for (i, &v) in c.data().iter().enumerate() {
            if i % 50 != 0 && ring(i) == r && !(band && in_band(i)) {
                n += 1;
                above += usize::from(v >= xi(i));
            }
        }
        above as f64 / n as f64
    };
    let mut cfar = RangeCfar::new(w, h, range_px, 6);
    cfar.set_fan(None::<std::iter::Empty<usize>>);
    for band in [false, true] {
        let c = make(band);
        let total = cfar.count(&c);
        assert_eq!(total, grey_histogram(&c));
        let whole = weibull_threshold(&total, None, 90, pfa, 0.0);
        let map = cfar.thresholds(whole, pfa, 0.0).to_vec();
        for r in 0..6 {
            let s = share(&c, &|i| map[i], r, band);
            let low = if band { 0.0 } else { pfa / 3.0 };
            assert!(
                s > low && s < pfa * 3.0,
                "band {band}, ring {r}: {s} (rings' levels {:?})",
                cfar.ring_levels()
            );
        }
        let levels = cfar.ring_levels();
        assert!(levels.windows(2).all(|p| p[0] < p[1]), "{levels:?}");
        if band {
            let (mut n, mut above) = (0usize, 0usize);
            for (i, &v) in c.data().iter().enumerate() {
                if i % 50 != 0 && in_band(i) {
                    n += 1;
                    above += usize::from(v >= map[i]);
                }
            }
            assert!(
                above as f64 > 0.3 * n as f64,
                "band: {above} of {n} over xi"
            );
            continue;
        }
        // The mixture's broad tail puts one ξ at the brightest water's.
        assert!(
            share(&c, &|_| whole, 0, false) < pfa / 10.0,
            "whole fan xi {whole}, near ring"
        );
        assert!(
            share(&c, &|_| whole, 1, false) < pfa / 10.0,
            "whole fan xi {whole}, ring 1"
        );
        // One ring: the whole fan's ξ.
        let mut one = RangeCfar::new(w, h, range_px, 1);
        one.count(&c);
        let xi_one = one.thresholds(whole, pfa, 0.0)[0];
        assert!(one.map().iter().all(|&x| x == xi_one));
        assert!(
            xi_one.abs_diff(whole) <= 1,
            "one ring {xi_one}, whole {whole}"
        );
        // The fused kernel against the map.
        let mut f = config_bilateral(&cfg().detector);
        let mut full = GrayCanvas::thesis();
        f.filter(&c, &mut full);
        let mut fused = GrayCanvas::thesis();
        f.filter_threshold_map(&c, &map, &mut fused);
        assert!(fused == threshold_map(&full, &map));
    }
}

/// The CFAR along range through the detector, on the simulator's frames
/// with a time-varied gain 2 dB/m off the echo's loss (the far water 15 dB
/// brighter than the near): from 2.5 m and 4 m in front of the posts, the
/// cage's centre is found within 0.5 m with 12 rings (the default) on
/// every ping, where the whole fan's one ξ, set by the far water, loses
/// the near returns from 2.5 m on most. The threshold alone is compared:
/// the posts the threshold missed (`local_return_z`) are off here (with
/// them one ξ finds the cage on 3 of the 4 pings from 2.5 m).
#[test]
fn the_cfar_along_range_finds_the_cage_through_a_time_varied_gain() {
    use netinspect_sonar::{PingContext, Simulator, SonarPose};
    let mut c = cfg();
    c.sonar.tvg_slope_db_per_m = 2.0;
    let mut sim = Simulator::new(&c).unwrap();
    let centre = c.scene.true_cage_center_ned_m();
    let r = c.scene.post_radius_m();
    let mut frame = SonarFrame::new_boxed();
    // Accurate pings per (distance, ring count).
    let mut found = [[0usize; 2]; 2];
    let n = 4;
    for (i, d_m) in [2.5, 4.0].into_iter().enumerate() {
        for ping in 0..4u64 {
            // The sonar d_m in front of the post circle, facing the centre.
            let x = centre[0] - r - d_m - Mount::new(c.sonar.mount_position_body_m).forward_m();
            let pose = SonarPose {
                position_ned_m: [x, centre[1], 2.5],
                yaw_rad: 0.0,
            };
            let ctx = PingContext {
                time_s: 10.0 + ping as f64,
                structure: true,
                ..PingContext::default()
            };
            sim.render_at(&pose, &ctx, 7, ping, &mut frame).unwrap();
            for (k, rings) in [12u32, 1].into_iter().enumerate() {
                let mut dc = c.detector.clone();
                dc.threshold_range_rings = rings;
                dc.local_return_z = 0.0;
                let mut det = Detector::new(&dc, &c.scene, &c.sonar).unwrap();
                let truth_m = [d_m + r, 0.0];
                let prior = det.prior_from_m(truth_m);
                let out = det.process_frame(&frame, Some(prior));
                let err = dist(out.center_m, truth_m);
                found[i][k] += usize::from(out.valid && err < 0.5);
            }
        }
    }
    assert_eq!([found[0][0], found[1][0]], [n, n], "12 rings: {found:?}");
    assert!(found[0][1] * 2 < n, "one fit at 2.5 m: {found:?}");
}

/// A frame of another range than the configured one (a 30 m sonar through
/// a detector and tracker configured for 15 m): the canvas is scaled from
/// the frame, so the detector and the prior tracker measure it as those
/// configured for 30 m do, and a frame of the configured range gives the
/// configured scale back.
#[test]
fn a_frame_of_another_range_is_scaled_from_the_frame() {
    use crate::PriorTracker;
    use netinspect_sonar::{Simulator, SonarPose};
    let c15 = cfg();
    let mut c30 = cfg();
    c30.sonar.range_max_m = 30.0;
    let pose = SonarPose {
        position_ned_m: [21.1, 0.0, 2.0],
        yaw_rad: 0.0,
    };
    let mut f30 = SonarFrame::new_boxed();
    Simulator::new(&c30)
        .unwrap()
        .render(&pose, 1, 0, &mut f30)
        .unwrap();
    f30.pose_valid = 1;
    f30.set_pose(pose.position_ned_m, pose.yaw_rad);
    assert_eq!(frame_canvas_range_m(15.0, &f30), 30.0);
    let p15 = PriorTracker::new(&c15).prior_px(&f30).unwrap();
    let p30 = PriorTracker::new(&c30).prior_px(&f30).unwrap();
    assert_eq!(p15, p30);
    let mut d15 = Detector::new(&c15.detector, &c15.scene, &c15.sonar).unwrap();
    let mut d30 = Detector::new(&c30.detector, &c30.scene, &c30.sonar).unwrap();
    let a = d15.process_frame(&f30, Some(p15));
    let b = d30.process_frame(&f30, Some(p30));
    assert!(a.valid, "{a:?}");
    assert_eq!((a.center_m, a.distance_m), (b.center_m, b.distance_m));
    assert_eq!(d15.m_per_px(), d30.m_per_px());
    // The configured range again: the configured scale.
    let mut f15 = SonarFrame::new_boxed();
    Simulator::new(&c15)
        .unwrap()
        .render(&pose, 1, 0, &mut f15)
        .unwrap();
    assert_eq!(frame_canvas_range_m(15.0, &f15), 15.0);
    d15.process_frame(&f15, None);
    assert_eq!(d15.m_per_px(), canvas_m_per_px(15.0));
}

/// The thresholded bilateral filter in bands of rows on several threads is
/// bit for bit the one-thread filter (a per-pixel ξ map, as the CFAR gives).
#[test]
fn banded_threshold_filter_is_the_one_thread_filter() {
    let c = cfg().detector;
    let img = synth::speckled_scene(5, [250.0, 200.0], 255.2, 40.0);
    let xi: Vec<u8> = (0..img.data().len())
        .map(|i| 60 + ((i / img.width()) % 70) as u8)
        .collect();
    let run = |threads: usize| {
        let mut f = Bilateral::new(
            c.bilateral_d,
            c.bilateral_sigma_color,
            c.bilateral_sigma_space,
            Accumulation::Auto,
        )
        .unwrap()
        .with_threads(threads);
        let mut out = GrayCanvas::thesis();
        f.filter_threshold_map(&img, &xi, &mut out);
        (out, f.last_evaluated)
    };
    let (one, n1) = run(1);
    assert!(n1 > 0);
    for t in [2, 3, 7] {
        let (many, n) = run(t);
        assert!(many == one, "{t} threads");
        assert_eq!(n, n1, "{t} threads");
    }
}

/// The scan conversion in bands of pixels gives the same canvas for any
/// thread count.
#[test]
fn scan_conversion_in_bands_is_the_same_canvas() {
    let mut f = frame(301, 598, true);
    for (i, v) in f.data.iter_mut().enumerate() {
        *v = (i.wrapping_mul(2_654_435_761) >> 13) as u8;
    }
    let convert = |threads: usize| {
        let mut sc = ScanConverter::thesis(15.0).unwrap().with_threads(threads);
        let mut out = GrayCanvas::thesis();
        sc.convert(&f, &mut out).unwrap();
        out.data().to_vec()
    };
    let one = convert(1);
    assert!(one.iter().any(|&v| v > 0));
    for t in [2, 3, 7] {
        assert!(convert(t) == one, "{t} threads");
    }
}

// Issue 36: a display that clips the water. Half the fan at 0 (a darker
// display): the fit reads the water above the clip and ξ admits about its
// share of it, as on the same water unclipped. Nine tenths at 0 (a 40 dB
// display): no tail to fit, ξ is the floor above black (not the thesis's
// fixed 90, which loses every dimmer return); with no speckle at all (a
// synthetic canvas), or without a known fan, the fixed ξ as before.
#[test]
fn clipped_water_gets_a_threshold_from_what_is_above_the_clip() {
    use crate::bilateral::{grey_histogram, weibull_threshold};
    let pfa = 1e-3;
    let mut rng = synth::SplitMix::new(11);
    let mut make = |offset: f64| {
        let mut c = GrayCanvas::thesis();
        for v in c.data_mut().iter_mut() {
            let g = offset + 4.0 * 20.0 * rng.rayleigh_unit_mean().log10();
            *v = g.round().clamp(0.0, 255.0) as u8;
        }
        c
    };
    let fan = Some(GrayCanvas::thesis().data().len());
    let exceed = |c: &GrayCanvas, xi: u8| {
        c.data().iter().filter(|&&v| v >= xi).count() as f64 / c.data().len() as f64
    };
    let half = make(5.0);
    let black = half.data().iter().filter(|&&v| v == 0).count() as f64 / half.data().len() as f64;
    assert!(black > 0.2 && black < 0.6, "{black}");
    let xi = weibull_threshold(&grey_histogram(&half), fan, 90, pfa, 0.0);
    let share = exceed(&half, xi);
    assert!(share > 0.2 * pfa && share < 5.0 * pfa, "xi {xi}: {share}");
    let dark = make(-20.0);
    let xi = weibull_threshold(&grey_histogram(&dark), fan, 90, pfa, 40.0);
    assert_eq!(xi, 40);
    assert_eq!(
        weibull_threshold(&grey_histogram(&dark), None, 90, pfa, 40.0),
        90
    );
    let synthetic = GrayCanvas::thesis();
    assert_eq!(
        weibull_threshold(&grey_histogram(&synthetic), fan, 90, pfa, 40.0),
        90
    );
}

/// A 512 × 598 canvas of log-compressed Rayleigh water (`60 + 80
/// log10(R)` grey, R of unit mean, speckle sd ≈ 19 grey) plus `offset`
/// and `extra(x, y)` grey, in the thesis's fan only (`fan`) or everywhere.
fn log_water(offset: f64, fan: bool, extra: impl Fn(f64, f64) -> f64) -> GrayCanvas {
    let mut rng = synth::SplitMix::new(21);
    let mut g = GrayCanvas::thesis();
    let (w, h) = (g.width() as f64, g.height() as f64);
    for y in 0..g.height() {
        for x in 0..g.width() {
            let (xf, yf) = (x as f64, y as f64);
            if fan && !synth::in_fan(xf, yf, w, h) {
                continue;
            }
            let v = offset + 60.0 + 4.0 * 20.0 * rng.rayleigh_unit_mean().log10() + extra(xf, yf);
            g.set(x, y, v.round().clamp(1.0, 255.0) as u8);
        }
    }
    g
}

/// The post lattice of the local-return tests: radius `r` px, band 6 px,
/// sites every `step` rad.
fn test_lattice(r: f64, step: f64, max_elongation: f64) -> crate::evidence::Lattice {
    crate::evidence::Lattice {
        r_px: r,
        band_px: 6.0,
        spacing_rad: step,
        tol_rad: 6.0 / r,
        max_elongation,
        beam: None,
    }
}

// Issue 36 item 1: posts the threshold missed, found against the water
// around each. Log-compressed speckle water (median ~60 grey) with, on a
// lattice of 18° around (256, 300), r 200 px, four faint posts (disks of
// 4 px, +40 grey, two speckle standard deviations: most of their pixels
// below a fan-wide ξ at the detector's false-alarm rate, plain to the eye)
// and no blob anywhere: the four count and the empty sites do not; the
// same water without the posts counts none, at any gain (the whole
// canvas 40 grey brighter).
#[test]
fn faint_posts_stand_out_of_the_water_around_them() {
    use crate::evidence::local_returns;
    let (c, r, step) = ([256.0f64, 300.0f64], 200.0f64, 18f64.to_radians());
    let make = |posts: bool, offset: f64| {
        log_water(offset, false, |x, y| {
            let on_post = [-2.0f64, -1.0, 1.0, 3.0].iter().any(|k| {
                let a = -std::f64::consts::FRAC_PI_2 + k * step;
                (x - (c[0] + r * a.cos())).hypot(y - (c[1] + r * a.sin())) <= 4.0
            });
            if posts && on_post {
                40.0
            } else {
                0.0
            }
        })
    };
    let l = test_lattice(r, step, 0.0);
    let phase = -std::f64::consts::FRAC_PI_2;
    assert_eq!(local_returns(&make(true, 0.0), &[], c, &l, phase, 8.0), 4);
    assert_eq!(local_returns(&make(true, 40.0), &[], c, &l, phase, 8.0), 4);
    assert_eq!(local_returns(&make(false, 0.0), &[], c, &l, phase, 8.0), 0);
    assert_eq!(local_returns(&make(false, 40.0), &[], c, &l, phase, 8.0), 0);
}

// The thesis's cage 9 m ahead (the near post 2.6 m away) in Rayleigh
// water: the near post saturated, the far posts in the fan faint (+40 grey,
// two speckle standard deviations), the prior 0.15 m or 0.4 m to the side.
// Only the near post is a blob, so the thesis's fit turns about it;
// refitted to the far posts that stand out of their water
// (`Detector::fit_to_local_returns`, the circle turned about the near post)
// the circle is valid and within 2 px of the truth. The same canvas without the faint posts, or with the
// local evidence off (`local_return_z = 0`), is not valid.
#[test]
fn a_circle_with_only_its_near_post_above_the_threshold_is_fitted_to_the_faint_ones() {
    let make = |faint: bool, d: &Detector| {
        let (r, m) = (d.radius_px(), d.m_per_px());
        let truth = m_to_px([9.0, 0.0], m);
        let posts = synth::post_positions(truth, r, 20, std::f64::consts::FRAC_PI_2);
        let g = log_water(0.0, true, |x, y| {
            let at = |k: usize, rad: f64| (x - posts[k][0]).hypot(y - posts[k][1]) <= rad;
            if at(0, 5.0) {
                200.0 // the near post, saturated
            } else if faint && (1..posts.len()).any(|k| at(k, 4.0)) {
                40.0
            } else {
                0.0
            }
        });
        (g, truth)
    };
    let with_z = |z: f64| {
        let mut c = cfg();
        c.detector.local_return_z = z;
        Detector::new(&c.detector, &c.scene, &c.sonar).unwrap()
    };
    let d = with_z(6.0);
    let (img, truth) = make(true, &d);
    let axis = axis_of(truth, d.m_per_px());
    let prior = [axis[0] + 0.15 / d.m_per_px(), axis[1]];
    // 0.15 m to the side; and 0.4 m: the far sites 20-30 px off the posts,
    // beyond the peaks' reach, where the circle turned about the near post
    // finds them.
    for side_m in [0.15, 0.4] {
        let mut d = with_z(6.0);
        let given = [axis[0] + side_m / d.m_per_px(), axis[1]];
        let det = d.process_canvas(&img, Some(given));
        assert!(det.valid, "{side_m} m: {det:?}");
        assert!(
            dist(det.center_px, truth) < 2.0,
            "{side_m} m: {:?} vs {truth:?}",
            det.center_px
        );
        if side_m < 0.2 {
            assert!(det.returns >= 4.0, "{det:?}");
        }
    }
    let (blank, _) = make(false, &d);
    let mut d = with_z(6.0);
    assert!(!d.process_canvas(&blank, Some(prior)).valid);
    let mut d = with_z(0.0);
    assert!(!d.process_canvas(&img, Some(prior)).valid);
}

/// The lattice of the two local-return shape tests below: centre (256,
/// 300), radius 200 px, a site every 18°, one at the top.
const SHAPE_C: [f64; 2] = [256.0, 300.0];
const SHAPE_R: f64 = 200.0;
const SHAPE_PHASE: f64 = -std::f64::consts::FRAC_PI_2;

/// Log-Rayleigh water with faint returns (+40 grey) on that lattice: each
/// (angle in lattice steps from the phase, half-length px, half-width px)
/// an ellipse at its site whose width lies along `across(site, angle)`
/// (a unit vector) and its length across that.
fn shape_canvas(
    returns: &[(f64, f64, f64)],
    across: impl Fn([f64; 2], f64) -> [f64; 2],
) -> GrayCanvas {
    let step = 18f64.to_radians();
    log_water(0.0, false, |x, y| {
        let on = returns.iter().any(|&(k, along, wide)| {
            let a = SHAPE_PHASE + k * step;
            let p = [
                SHAPE_C[0] + SHAPE_R * a.cos(),
                SHAPE_C[1] + SHAPE_R * a.sin(),
            ];
            let [nx, ny] = across(p, a);
            let (dx, dy) = (x - p[0], y - p[1]);
            let (t, n) = (-dx * ny + dy * nx, dx * nx + dy * ny);
            (t / along).powi(2) + (n / wide).powi(2) <= 1.0
        });
        if on {
            40.0
        } else {
            0.0
        }
    })
}

// The same water and lattice as above, with faint returns (+40 grey) of
// other shapes: streaks 24 px along the circle and 3 px across (a fish
// seen across the beams) at four sites are no posts; compact returns at
// four sites and at the four midpoints beside them (a circle through a
// school, returns everywhere on it) are the circle's background and count
// none; the four posts alone count four.
#[test]
fn a_site_counts_only_a_compact_return_that_stands_out_of_its_circle() {
    use crate::evidence::local_returns;
    let (c, r, step, phase) = (SHAPE_C, SHAPE_R, 18f64.to_radians(), SHAPE_PHASE);
    // Along the circle's tangent, across its radius.
    let make = |returns: &[(f64, f64, f64)]| shape_canvas(returns, |_, a| [a.cos(), a.sin()]);
    let l = test_lattice(r, step, 3.0);
    let sites = [-2.0, -1.0, 1.0, 3.0];
    let posts: Vec<_> = sites.iter().map(|&k| (k, 4.0, 4.0)).collect();
    assert_eq!(local_returns(&make(&posts), &[], c, &l, phase, 6.0), 4);
    let streaks: Vec<_> = sites.iter().map(|&k| (k, 12.0, 1.5)).collect();
    assert_eq!(local_returns(&make(&streaks), &[], c, &l, phase, 6.0), 0);
    let everywhere: Vec<_> = sites
        .iter()
        .flat_map(|&k| [(k, 4.0, 4.0), (k + 0.5, 4.0, 4.0)])
        .collect();
    assert_eq!(local_returns(&make(&everywhere), &[], c, &l, phase, 6.0), 0);
}

// A sonar's beam widens a far post across the beams (issue 36 item 1):
// at the top of the same lattice, 400-500 px from the sonar at (256,
// 598), a 1 deg beam spreads a point over 7-9 px of arc. Four posts drawn
// 15 px across the beams and 6.4 px along the line of sight are too long
// for the shape test without the beam and count with it; a fish's streak
// 24 px long and 3 px thick, as the test above draws them but across the
// beams, still counts none.
#[test]
fn a_far_post_widened_across_the_beams_is_a_post() {
    use crate::evidence::{local_returns, Beam};
    let (c, r, step, phase) = (SHAPE_C, SHAPE_R, 18f64.to_radians(), SHAPE_PHASE);
    let sonar = [256.0f64, 598.0f64];
    // Across the beams, along the line of sight.
    let make = |along: f64, across: f64| {
        let returns: Vec<_> = [-2.0, -1.0, 1.0, 3.0]
            .iter()
            .map(|&k| (k, along, across))
            .collect();
        shape_canvas(&returns, |p, _| {
            let (lx, ly) = (p[0] - sonar[0], p[1] - sonar[1]);
            let l = lx.hypot(ly);
            [lx / l, ly / l]
        })
    };
    let bare = test_lattice(r, step, 3.0);
    let beam = crate::evidence::Lattice {
        beam: Some(Beam {
            sonar_px: sonar,
            width_rad: 1f64.to_radians(),
        }),
        ..bare
    };
    let wide = make(7.5, 3.2);
    assert_eq!(local_returns(&wide, &[], c, &bare, phase, 6.0), 0);
    assert_eq!(local_returns(&wide, &[], c, &beam, phase, 6.0), 4);
    // Fish across the beams, 24 px long and 3 px thick: no posts with the
    // beam either. (One 16 px long reads as long as a widened post there:
    // 1 of 4 counts, which the circle's background and the lattice answer.)
    let streaks = make(12.0, 1.5);
    assert_eq!(local_returns(&streaks, &[], c, &beam, phase, 6.0), 0);
    assert!(local_returns(&make(8.0, 1.5), &[], c, &beam, phase, 6.0) <= 1);
}

/// A canvas of pen50's net wall for issue 33 item 6: Rayleigh water (mean
/// 30) in the fan; the net an arc of the pen's radius whose normal is at
/// bearing `a_rad` (to starboard) `d_m` from the sonar, drawn as 2.5 px
/// returns (a band 0.13 m deep) of grey `grey(r)` kept with probability `keep(r)` (`r`: the
/// return's range from the sonar, m); `school`:
/// that many 2.5 px returns of grey 220 scattered over a box (m, sonar
/// frame: x forward, y starboard, centre and half-sizes).
fn pen_wall_canvas(
    c: &Config,
    d_m: f64,
    a_rad: f64,
    keep: &dyn Fn(f64) -> f64,
    grey: &dyn Fn(f64) -> u8,
    school: Option<([f64; 2], [f64; 2], usize)>,
    seed: u64,
) -> GrayCanvas {
    let m = c.sonar.range_max_m / 598.0;
    let sonar = [256.0, 598.0];
    let mut rng = synth::SplitMix::new(seed);
    let mut img = GrayCanvas::thesis();
    for y in 0..598 {
        for x in 0..512 {
            if synth::in_fan(x as f64, y as f64, 512.0, 598.0) {
                let g = 30.0 * rng.rayleigh_unit_mean();
                img.set(x, y, g.round().clamp(1.0, 255.0) as u8);
            }
        }
    }
    // The pen's centre beyond the net along the normal.
    let r_px = c.scene.net_equator_radius_m / m;
    let n = [a_rad.sin(), -a_rad.cos()];
    let ctr = [
        sonar[0] + n[0] * (d_m / m + r_px),
        sonar[1] + n[1] * (d_m / m + r_px),
    ];
    for k in -4000..4000 {
        let t_px = f64::from(k) * 0.25;
        let th = t_px / r_px;
        // From the centre back towards the sonar, turned by th.
        let (s, co) = th.sin_cos();
        let u = [-n[0] * co + n[1] * s, -n[1] * co - n[0] * s];
        let q = [ctr[0] + r_px * u[0], ctr[1] + r_px * u[1]];
        let r_m = (q[0] - sonar[0]).hypot(q[1] - sonar[1]) * m;
        if synth::in_fan(q[0], q[1], 512.0, 598.0) && rng.uniform() < keep(r_m) {
            synth::draw_disk(&mut img, q, 2.5, grey(r_m));
        }
    }
    if let Some((at, half, count)) = school {
        for _ in 0..count {
            let x_m = at[0] + (rng.uniform() - 0.5) * 2.0 * half[0];
            let y_m = at[1] + (rng.uniform() - 0.5) * 2.0 * half[1];
            let q = [sonar[0] + y_m / m, sonar[1] - x_m / m];
            synth::draw_disk(&mut img, q, 2.5, 220);
        }
    }
    img
}

/// Issue 33 item 6, through the whole detector (pen50's wall model): a net
/// seen obliquely, its normal 25° to starboard 4 m ahead (it runs from
/// 4.4 m at the fan's starboard edge to 9 m at its port edge), whose far
/// half (beyond 6 m) returns faintly (grey 110 against 210) and broken
/// (0.5 m pieces, 0.5 m gaps, a third of the returns kept in the pieces):
/// the distance within 5 cm and the normal within 2°.
#[test]
fn an_oblique_net_with_a_faint_broken_far_half_is_measured() {
    let c = Config::for_scenario("pen50", &[]).unwrap();
    let a = 25f64.to_radians();
    let d_m = 4.0;
    let far = 6.0;
    let far_piece = |r: f64| ((r - far) / 0.5).floor() as i64 % 2 == 0;
    let img = pen_wall_canvas(
        &c,
        d_m,
        a,
        &|r| {
            if r < far {
                1.0
            } else if far_piece(r) {
                0.33
            } else {
                0.0
            }
        },
        &|r| if r < far { 210 } else { 110 },
        None,
        21,
    );
    let mut d = Detector::new(&c.detector, &c.scene, &c.sonar).unwrap();
    let det = d.process_canvas(&img, None);
    assert!(det.valid, "{det:?}");
    let from_sonar = det.distance_corrected_m - c.sonar.mount().forward_m();
    assert!((from_sonar - d_m).abs() < 0.05, "{from_sonar} m: {det:?}");
    assert!(
        (det.alpha_rad - a).abs() < 2f64.to_radians(),
        "normal {:.1}°",
        det.alpha_rad.to_degrees()
    );
}

/// Issue 33 item 6, through the whole detector: the vehicle turns until
/// the net runs nearly along the line of sight (its normal from 20° to 70°
/// to port, 10° a ping, 2.5 m away) beside a fish school 6 m ahead (3 m ×
/// 1.6 m, 400 returns brighter than the net): the track follows the net all
/// the way, never the school, though at 70° the net spans only 10° of
/// bearing (`detector.wall_oblique_length_m`); the same frame on
/// acquisition, without the track, is not taken for a wall.
#[test]
fn a_net_along_the_line_of_sight_beside_a_school_is_measured() {
    let c = Config::for_scenario("pen50", &[]).unwrap();
    let d_m = 2.5;
    let frame = |deg: f64| {
        pen_wall_canvas(
            &c,
            d_m,
            -deg.to_radians(),
            &|_| 1.0,
            &|_| 200,
            Some(([6.0, 1.5], [1.5, 0.8], 400)),
            22 + deg as u64,
        )
    };
    let mut d = Detector::new(&c.detector, &c.scene, &c.sonar).unwrap();
    for deg in [20.0f64, 30.0, 40.0, 50.0, 60.0, 70.0] {
        let det = d.process_canvas(&frame(deg), None);
        assert!(det.valid, "{deg}°: {det:?}");
        let from_sonar = det.distance_corrected_m - c.sonar.mount().forward_m();
        assert!((from_sonar - d_m).abs() < 0.05, "{deg}°: {from_sonar} m");
        assert!(
            (det.alpha_rad + deg.to_radians()).abs() < 2f64.to_radians(),
            "{deg}°: normal {:.1}°",
            det.alpha_rad.to_degrees()
        );
    }
    let mut fresh = Detector::new(&c.detector, &c.scene, &c.sonar).unwrap();
    let det = fresh.process_canvas(&frame(70.0), None);
    assert!(!det.valid, "acquired end-on: {det:?}");
}

/// Issue 36, look "another sonar B": a dark display with 31 % of its water
/// at grey 0 and 9 % at grey 1 (the interpolated quantile just above the
/// clip is still under 1 grey) is fitted above the clip and the grey next
/// to it, not sent to the fixed ξ; the ξ lies in the water's upper tail.
#[test]
fn a_dark_display_with_water_at_grey_one_is_fitted_above_it() {
    use crate::bilateral::weibull_fit;
    let n = 100_000u64;
    let mut hist = [0u64; 256];
    hist[0] = 31_000;
    hist[1] = 9_000;
    // The rest of the water falls off exponentially from grey 2 (a log
    // display's speckle tail), mean about 5 grey above it.
    let mut rng = synth::SplitMix::new(9);
    for _ in 0..(n - 40_000) {
        let g = 2.0 - 5.0 * rng.uniform().ln();
        hist[(g as usize).min(255)] += 1;
    }
    let xi = weibull_fit(&hist, Some(n as usize), 1e-4).expect("fitted");
    // The water's 99.99 % point is about 2 + 5 ln(6e3) = 45.5 grey.
    assert!((30.0..70.0).contains(&xi), "ξ {xi}");
}

/// A log without navigation (`detect` on a sonar log): the vehicle
/// speeds up towards the cage to 0.3 m a ping, more than the fit's gate
/// (0.25 m) from where the cage was. The track predicts it by its own last
/// step (`Detector::predicted_px`) and holds it on every ping, near the
/// truth; a still prediction loses it once the step passes the gate.
#[test]
fn a_track_without_navigation_follows_an_approach_by_its_own_motion() {
    let (mut d, r, m, _, _) = blank_scene(11.5);
    let mut ahead_m = 11.5;
    // The near post from 5.1 m to 2.6 m.
    for i in 0..10 {
        ahead_m -= (0.1 * f64::from(i)).min(0.3);
        let truth = m_to_px([ahead_m, 0.0], m);
        let mut img = GrayCanvas::thesis();
        draw_posts_at(&mut img, truth, r, -2..=2, 6.0);
        draw_net_arc(&mut img, truth, r);
        let prior = (i == 0).then(|| axis_of(truth, m));
        let det = d.process_canvas(&img, prior);
        assert!(det.valid, "ping {i}: {det:?}");
        assert!(
            dist(det.center_px, truth) < 0.1 / m,
            "ping {i}: {:?} against {truth:?}",
            det.center_px
        );
    }
}

// Issue 36 (`detector.post_core_elongation`): a bright post whose return
// the side lobes spread across the beams (a 36 × 7 px arc, its middle 22
// px at grey 230, the wings at 160) is too long for `post_max_elongation`
// by all its pixels and within it by its brighter half; the streak (all
// 230) is long either way.
#[test]
fn a_posts_side_lobes_leave_its_brighter_half_compact() {
    let make = |wing: u8| {
        let (mut grey, mut binary) = (GrayCanvas::thesis(), GrayCanvas::thesis());
        for y in 290..=296u32 {
            for x in 238..=273u32 {
                let g = if (245..=266).contains(&x) { 230 } else { wing };
                grey.set(x as usize, y as usize, g);
                binary.set(x as usize, y as usize, 255);
            }
        }
        let mut blobs = crate::label_blobs(&binary, 4, [256.0, 598.0]);
        assert_eq!(blobs.len(), 1);
        let mut b = blobs.remove(0);
        let all = b.elongation();
        b.measure_core(&grey);
        (all, b.elongation())
    };
    let (all, core) = make(160);
    let limit = cfg().detector.post_max_elongation;
    assert!(all > limit && core <= limit, "post: {all} {core}");
    let (all, core) = make(230);
    assert!(all > 4.0 && core > 3.0, "streak: {all} {core}");
}

#[test]
fn a_blobs_pixels_within_a_distance_as_testing_each_pixel() {
    // Blobs of several shapes; points all over and near them, at radii
    // whose circle passes through pixel centres exactly (ties) and not.
    let mut img = GrayCanvas::new(64, 64);
    for y in 0..64usize {
        for x in 0..64usize {
            let disk = (x as f64 - 20.0).hypot(y as f64 - 20.0) <= 6.0;
            let bar = (40..55).contains(&x) && (10..13).contains(&y);
            let ring = ((x as f64 - 44.0).hypot(y as f64 - 44.0) - 9.0).abs() <= 1.0;
            if disk || bar || ring {
                img.set(x, y, 255);
            }
        }
    }
    let blobs = crate::label_blobs(&img, 1, [32.0, 63.0]);
    assert_eq!(blobs.len(), 3);
    let mut tested = 0;
    for b in &blobs {
        for i in 0..260 {
            let p = [(i % 26) as f64 * 2.5 - 0.3, (i / 26) as f64 * 6.5 + 0.25];
            for rho in [2.0, 2.5, 3.0, 5.0, (2.0f64).sqrt() * 3.0, 13.0] {
                let brute = b.pixels().any(|q| (q[0] - p[0]).hypot(q[1] - p[1]) <= rho);
                assert_eq!(b.any_pixel_within(p, rho), brute, "{p:?} {rho}");
                tested += usize::from(brute);
            }
        }
        // Exactly on pixel centres, at integer distances.
        for q in b.pixels().step_by(7) {
            for (dx, dy, rho) in [(3.0, 4.0, 5.0), (0.0, 2.0, 2.0), (6.0, 8.0, 10.0)] {
                let p = [q[0] + dx, q[1] + dy];
                let brute = b.pixels().any(|q| (q[0] - p[0]).hypot(q[1] - p[1]) <= rho);
                assert!(brute);
                assert!(b.any_pixel_within(p, rho), "{p:?} {rho}");
            }
        }
    }
    assert!(tested > 100, "{tested}");
}
