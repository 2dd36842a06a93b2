use super::*;
use crate::debug_view::{bilateral, to_cartesian, H, W};
use netinspect_config::Config;

fn cfg() -> Config {
    Config::default_config().unwrap()
}

fn sim(c: &Config) -> Simulator {
    Simulator::new(c).unwrap()
}

fn pose(x: f64, y: f64, z: f64, yaw: f64) -> SonarPose {
    SonarPose {
        position_ned_m: [x, y, z],
        yaw_rad: yaw,
    }
}

/// The frame `s` renders at `p` (`seed`, `ping_seq`).
fn frame(s: &mut Simulator, p: &SonarPose, seed: u64, ping_seq: u64) -> Box<SonarFrame> {
    let mut f = SonarFrame::new_boxed();
    s.render(p, seed, ping_seq, &mut f).unwrap();
    f
}

/// A ping `time_s` into the mission, the vehicle swaying at 0.2 m/s
/// through the water, the pen's structure rendered.
fn swaying_at(time_s: f64) -> PingContext {
    PingContext {
        time_s,
        velocity_rel_water_body_mps: [0.0, 0.2, 0.0],
        structure: true,
    }
}

/// The bytes of the frame a fresh simulator of `c` renders at `p` in `ctx`
/// (seed 7, `ping_seq`).
fn fresh_render(c: &Config, p: &SonarPose, ctx: &PingContext, ping_seq: u64) -> Vec<u8> {
    let mut f = SonarFrame::new_boxed();
    sim(c).render_at(p, ctx, 7, ping_seq, &mut f).unwrap();
    f.data.to_vec()
}

/// Pixels among the first `n` that differ between two frames.
fn differing_px(a: &SonarFrame, b: &SonarFrame, n: usize) -> usize {
    a.data[..n]
        .iter()
        .zip(&b.data[..n])
        .filter(|(x, y)| x != y)
        .count()
}

/// Vehicle x such that the SONAR is `d` m in front of the post circle (on the
/// cage's west side, facing north).
fn x_at_distance(c: &Config, d: f64) -> f64 {
    c.scene.cage_center_ned_m[0] - c.scene.post_radius_m() - d - c.sonar.mount().forward_m()
}

/// Post centres in {M}: (range to the centre, bearing).
fn posts_in_m(c: &Config, s: &Simulator, p: &SonarPose) -> Vec<(f64, f64)> {
    let so = s.sonar_position_ned(p);
    let n = c.scene.post_count as usize;
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            let px = c.scene.cage_center_ned_m[0] + c.scene.post_radius_m() * a.cos() - so[0];
            let py = c.scene.cage_center_ned_m[1] + c.scene.post_radius_m() * a.sin() - so[1];
            let (sy, cy) = p.yaw_rad.sin_cos();
            let x = cy * px + sy * py;
            let y = -sy * px + cy * py;
            (x.hypot(y), y.atan2(x))
        })
        .collect()
}

fn beam_of(s: &Simulator, b: f64) -> usize {
    let az = s.beam_azimuths_rad();
    let (b0, b1) = (f64::from(az[0]), f64::from(az[az.len() - 1]));
    (((b - b0) / (b1 - b0)) * (az.len() - 1) as f64).round() as usize
}

/// Max and mean grey in a polar window.
fn window(f: &SonarFrame, bin: usize, beam: usize, dbin: usize, dbeam: usize) -> (u8, f64) {
    let nb = f.n_beams as usize;
    let nr = f.n_bins as usize;
    let (mut mx, mut sum, mut n) = (0u8, 0.0, 0.0);
    for i in bin.saturating_sub(dbin)..(bin + dbin + 1).min(nr) {
        for j in beam.saturating_sub(dbeam)..(beam + dbeam + 1).min(nb) {
            let v = f.data[i * nb + j];
            mx = mx.max(v);
            sum += f64::from(v);
            n += 1.0;
        }
    }
    (mx, sum / n)
}

/// Bilateral (d=9, 75, 75) + threshold of the Cartesian canvas.
fn binary(c: &Config, f: &SonarFrame) -> Vec<bool> {
    let cart = to_cartesian(f);
    let bil = bilateral(&cart, W, H, 9, 75.0, 75.0);
    bil.iter().map(|&v| v > c.detector.threshold).collect()
}

/// Connected components (4-neighbour) of a binary canvas: labels, sizes.
fn components(b: &[bool]) -> (Vec<u32>, Vec<usize>) {
    let mut lab = vec![0u32; b.len()];
    let mut sizes = vec![0usize];
    let mut stack = Vec::new();
    for start in 0..b.len() {
        if !b[start] || lab[start] != 0 {
            continue;
        }
        let l = sizes.len() as u32;
        sizes.push(0);
        lab[start] = l;
        stack.push(start);
        while let Some(p) = stack.pop() {
            sizes[l as usize] += 1;
            let (x, y) = (p % W, p / W);
            let mut nb = Vec::with_capacity(4);
            if x > 0 {
                nb.push(p - 1);
            }
            if x + 1 < W {
                nb.push(p + 1);
            }
            if y > 0 {
                nb.push(p - W);
            }
            if y + 1 < H {
                nb.push(p + W);
            }
            for q in nb {
                if b[q] && lab[q] == 0 {
                    lab[q] = l;
                    stack.push(q);
                }
            }
        }
    }
    (lab, sizes)
}

/// Canvas pixel of a point of {M} (x fore, y starboard).
fn px_of(step: f64, x: f64, y: f64) -> usize {
    let (u, v) = debug_view::metres_to_px(x, y, step);
    (v.round() as usize).min(H - 1) * W + (u.round() as usize).min(W - 1)
}

#[test]
fn frame_metadata() {
    let mut s = sim(&cfg());
    let p = pose(13.6, 0.0, 2.5, 0.3);
    let f = frame(&mut s, &p, 1, 0);
    assert_eq!(f.n_beams, 512);
    assert_eq!(f.n_bins, 598);
    assert_eq!(f.range_start_m, 0.0);
    assert!((f.range_step_m - 15.0 / 598.0).abs() < 1e-12);
    assert_eq!(f.producer_name(), "netinspect-sim");
    assert_eq!(f.pose_valid, 1);
    assert!((f.beam_azimuth_rad[0] + 30f32.to_radians()).abs() < 1e-6);
    assert!((f.beam_azimuth_rad[511] - 30f32.to_radians()).abs() < 1e-6);
    assert!(f.beam_azimuth_rad.windows(2).all(|w| w[1] > w[0]));
    let so = s.sonar_position_ned(&p);
    assert!((so[0] - (13.6 + 0.2 * 0.3f64.cos())).abs() < 1e-12);
    assert!((so[1] - 0.2 * 0.3f64.sin()).abs() < 1e-12);
    assert_eq!(f.pose_ned, [so[0], so[1], so[2], 0.0, 0.0, 0.3]);
    assert!((f.vertical_fov_rad - 10f64.to_radians()).abs() < 1e-12);
}

/// (1) 10 m from the cage: every post in the fan is a bright blob where the
/// geometry puts it; the background is dark.
#[test]
fn posts_at_10m_where_geometry_predicts() {
    let c = cfg();
    let mut s = sim(&c);
    let p = pose(13.6, 0.0, 2.5, 0.0);
    let f = frame(&mut s, &p, 42, 3);
    let step = f.range_step_m;
    let r_post = c.scene.post_diameter_m / 2.0;
    let mut seen = 0;
    for (r, b) in posts_in_m(&c, &s, &p) {
        if r + r_post > 14.9 || b.abs() > 29f64.to_radians() || r - r_post > 14.5 {
            continue;
        }
        seen += 1;
        let bin = ((r - r_post) / step).round() as usize;
        let beam = beam_of(&s, b);
        let (mx, mean) = window(&f, bin + 3, beam, 6, 6);
        println!(
            "post r={r:.2} b={:.1}: max {mx} mean {mean:.1}",
            b.to_degrees()
        );
        assert!(
            mx >= 165,
            "post at r={r:.2} b={:.1}°: max {mx}",
            b.to_degrees()
        );
        assert!(mean > 85.0, "post at r={r:.2}: mean {mean}");
    }
    assert_eq!(seen, 7, "posts in the fan at 10 m");
    // Empty water between the sonar and the cage (3–8 m, away from the
    // surface reverberation line at 2.5 m) is dark.
    let (_, bg) = window(&f, (5.5 / step) as usize, 256, 80, 200);
    assert!(bg < 70.0, "background mean {bg}");
    // And the posts survive bilateral + threshold where they are.
    let bin = binary(&c, &f);
    for (r, b) in posts_in_m(&c, &s, &p) {
        if r + r_post > 14.5 || b.abs() > 27f64.to_radians() {
            continue;
        }
        let x = (r - r_post * 0.5) * b.cos();
        let y = (r - r_post * 0.5) * b.sin();
        let (u0, v0) = debug_view::metres_to_px(x, y, step);
        let mut any = false;
        for dv in -4i32..=4 {
            for du in -6i32..=6 {
                let (u, v) = (u0 as i32 + du, v0 as i32 + dv);
                if u >= 0 && v >= 0 && (u as usize) < W && (v as usize) < H {
                    any |= bin[v as usize * W + u as usize];
                }
            }
        }
        assert!(
            any,
            "post at r={r:.2} b={:.1}° not in the binary image",
            b.to_degrees()
        );
    }
    // Binary pixels in the empty water: (almost) none.
    let empty = (0..H)
        .filter(|&v| {
            let x = (H - v) as f64 * step;
            x > 3.2 && x < 8.5
        })
        .map(|v| (0..W).filter(|&u| bin[v * W + u]).count())
        .sum::<usize>();
    assert!(empty < 20, "{empty} binary pixels in empty water");
}

/// (2) + (5) 2 m from the net: only the nearest post is bright at short range,
/// the net arc behind it is visible; post > net > background.
#[test]
fn at_2m_nearest_post_and_net_arc() {
    let c = cfg();
    let mut s = sim(&c);
    let z = 2.0;
    let p = pose(x_at_distance(&c, 2.0), 0.0, z, 0.0);
    let f = frame(&mut s, &p, 5, 11);
    let step = f.range_step_m;
    let r_post = c.scene.post_diameter_m / 2.0;
    // Nearest post: straight ahead at 2 m (centre), front face at 1.85 m.
    let (pmx, pmean) = window(&f, ((2.0 - r_post) / step) as usize + 3, 256, 4, 20);
    assert!(pmx == 255 && pmean > 170.0, "post max {pmx} mean {pmean}");
    // The net in front of the vehicle at this depth: spheroid radius at z.
    let sc = &c.scene;
    let cz = (z - sc.net_equator_depth_m) / (sc.net_height_m / 2.0);
    let r_net = sc.net_equator_radius_m * (1.0 - cz * cz).sqrt();
    let x_net = sc.post_radius_m() - r_net + 2.0;
    // Beams at ±12° (outside the post's shadow): the net is near x_net / cos.
    let mut net_means = Vec::new();
    for deg in [-12.0f64, -8.0, 8.0, 12.0] {
        let b = deg.to_radians();
        // Range to the net circle along bearing b (2-D).
        let ox = -(sc.post_radius_m() + 2.0);
        let dx = b.cos();
        let bq = ox * dx;
        let t = -bq - (bq * bq - (ox * ox - r_net * r_net)).sqrt();
        let (mx, mean) = window(&f, (t / step) as usize, beam_of(&s, b), 8, 3);
        assert!(mx > 180, "net at {deg}°, r={t:.2}: max {mx}");
        net_means.push(mean);
    }
    let net_mean = net_means.iter().sum::<f64>() / net_means.len() as f64;
    let (_, bg) = window(&f, (6.0 / step) as usize, 256, 60, 200);
    assert!(pmean > net_mean + 20.0, "post {pmean} vs net {net_mean}");
    assert!(net_mean > bg + 40.0, "net {net_mean} vs background {bg}");
    assert!(x_net > 2.5, "geometry: net behind the post at {x_net}");
    // Binary image: within 6 m only one compact bright blob (the post) besides
    // the net arc; the post blob is large enough for A_min.
    let bin = binary(&c, &f);
    let (lab, sizes) = components(&bin);
    let post_label = lab[px_of(step, 2.0 - r_post + 0.05, 0.0)];
    assert!(post_label != 0, "post not in binary image");
    assert!(
        sizes[post_label as usize] >= c.detector.a_min_px as usize,
        "post area {}",
        sizes[post_label as usize]
    );
    let net_label = lab[px_of(
        step,
        x_net / 12f64.to_radians().cos(),
        x_net * 12f64.to_radians().tan(),
    )];
    let _ = net_label;
    let mut big_near = std::collections::BTreeSet::new();
    for v in 0..H {
        for u in 0..W {
            let l = lab[v * W + u];
            let x = (H - v) as f64 * step;
            if l != 0 && x < 6.0 && sizes[l as usize] >= 30 {
                big_near.insert(l);
            }
        }
    }
    // Post and the net arc (possibly split in two by the post's shadow).
    assert!(big_near.contains(&post_label));
    assert!(big_near.len() <= 4, "blobs within 6 m: {}", big_near.len());
}

/// Gap in canvas px between the nearest post's blob and the closest other
/// bright pixel (0 when they merged).
fn post_net_gap_px(c: &Config, s: &mut Simulator, d: f64, z: f64, seed: u64) -> f64 {
    let mut f = SonarFrame::new_boxed();
    let p = pose(x_at_distance(c, d), 0.0, z, 0.0);
    s.render(&p, seed, 0, &mut f).unwrap();
    let step = f.range_step_m;
    let r_post = c.scene.post_diameter_m / 2.0;
    let bin = binary(c, &f);
    let (lab, _) = components(&bin);
    let pl = lab[px_of(step, d - r_post + 0.05, 0.0)];
    assert!(pl != 0, "post not detected at d={d} z={z}");
    let mut post_px = Vec::new();
    let mut other_px = Vec::new();
    for v in 0..H {
        for u in 0..W {
            let l = lab[v * W + u];
            let x = (H - v) as f64 * step;
            if l == pl {
                post_px.push((u, v));
            } else if l != 0 && x < d + 3.0 {
                other_px.push((u, v));
            }
        }
    }
    // Merged: the post blob reaches the net's range.
    let mut gap = f64::INFINITY;
    for &(u, v) in &post_px {
        for &(a, b) in &other_px {
            let g = ((u as f64 - a as f64).powi(2) + (v as f64 - b as f64).powi(2)).sqrt();
            gap = gap.min(g);
        }
    }
    let depth_px = post_px.iter().map(|p| p.1).max().unwrap_or(0)
        - post_px.iter().map(|p| p.1).min().unwrap_or(0);
    if depth_px as f64 * step > 0.45 {
        0.0
    } else {
        gap
    }
}

/// (3) 2.5 m from the net: at 4 m depth (net equator) post and net nearly
/// merge; at 2 m depth there is a clear gap.
#[test]
fn post_and_net_merge_at_4m_depth() {
    let c = cfg();
    let mut s = sim(&c);
    let g4 = post_net_gap_px(&c, &mut s, 2.5, 4.0, 9);
    let g2 = post_net_gap_px(&c, &mut s, 2.5, 2.0, 9);
    assert!(g4 < 10.0, "gap at 4 m depth {g4} px");
    assert!(g2 > 25.0, "gap at 2 m depth {g2} px");
}

/// (4) Background before compression is Rayleigh: std/mean = sqrt(4/π − 1).
#[test]
fn background_is_rayleigh() {
    let c = cfg();
    let mut s = sim(&c);
    let a = s
        .debug_linear_amplitudes(&pose(13.6, 0.0, 2.5, 0.0), 3, 4, false)
        .unwrap();
    let n = a.len() as f64;
    let mean = a.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let var = a
        .iter()
        .map(|&v| (f64::from(v) - mean).powi(2))
        .sum::<f64>()
        / n;
    let ratio = var.sqrt() / mean;
    assert!((ratio - 0.5227).abs() < 0.01, "std/mean {ratio}");
    let sigma = c.sonar.noise_level;
    assert!(
        (mean / (sigma * std::f64::consts::PI.sqrt() / 2.0) - 1.0).abs() < 0.01,
        "mean {mean}"
    );
    // Rayleigh CDF 1 − exp(−a²/σ²) at a few points (E|n|² = σ²).
    for q in [0.5, 1.0, 1.5] {
        let emp = a.iter().filter(|&&v| f64::from(v) < q * sigma).count() as f64 / n;
        let th = 1.0 - (-(q * q)).exp();
        assert!((emp - th).abs() < 0.01, "CDF at {q}σ: {emp} vs {th}");
    }
}

/// (6) Same inputs → same bytes; other seed or ping → other speckle.
#[test]
fn deterministic_and_seeded() {
    let c = cfg();
    let mut s = sim(&c);
    let p = pose(20.0, 1.0, 3.0, 0.1);
    let mut f1 = SonarFrame::new_boxed();
    let mut f2 = SonarFrame::new_boxed();
    s.render(&p, 7, 100, &mut f1).unwrap();
    s.render(&p, 8, 100, &mut f2).unwrap();
    let n = 512 * 598;
    let diff = differing_px(&f1, &f2, n);
    assert!(diff > n / 2, "other seed changes only {diff} px");
    s.render(&p, 7, 101, &mut f2).unwrap();
    let diff = differing_px(&f1, &f2, n);
    assert!(diff > n / 2, "other ping changes only {diff} px");
    // A fresh simulator gives the same bytes.
    let mut s2 = sim(&c);
    s2.render(&p, 7, 100, &mut f2).unwrap();
    assert!(f1.data[..] == f2.data[..]);
    s.render(&p, 7, 100, &mut f2).unwrap();
    assert!(f1.data[..] == f2.data[..]);
}

/// (7) Bad poses are errors, not panics.
#[test]
fn bad_poses() {
    let c = cfg();
    let mut s = sim(&c);
    let mut f = SonarFrame::new_boxed();
    let cases = [
        pose(f64::NAN, 0.0, 2.0, 0.0),
        pose(10.0, f64::INFINITY, 2.0, 0.0),
        pose(10.0, 0.0, 2.0, f64::NAN),
        pose(10.0, 0.0, -0.5, 0.0),
        pose(30.0, 0.0, 2.0, 0.0),
        pose(30.0 - 6.4, 0.0, 2.0, 0.0),
    ];
    for p in cases {
        let e = s.render(&p, 1, 1, &mut f).unwrap_err();
        assert!(!e.to_string().is_empty());
    }
    assert!(matches!(
        s.render(&pose(10.0, 0.0, -0.5, 0.0), 1, 1, &mut f),
        Err(SonarError::AboveSurface { .. })
    ));
    assert!(matches!(
        s.render(&pose(30.0, 1.0, 2.0, 0.0), 1, 1, &mut f),
        Err(SonarError::InsideCage { .. })
    ));
    // At the surface, below the cage, far away, facing anywhere: fine.
    for p in [
        pose(10.0, 0.0, 0.0, 1.0),
        pose(30.0, 0.0, 12.0, 0.0),
        pose(-1e3, 5e2, 50.0, -7.0),
        pose(23.0, 0.0, 0.05, 0.0),
    ] {
        s.render(&p, 1, 1, &mut f).unwrap();
    }
    let mut bad = c.clone();
    bad.sonar.n_beams = 1000;
    assert!(matches!(Simulator::new(&bad), Err(SonarError::Config(_))));
}

// --- The world beyond the thesis (issue 15; ARCHITECTURE.md §13) ---

use netinspect_world::FishState;

/// Range along the world azimuth `az` from `s` to the net at depth s[2]
/// (rigid or deformed), by marching the world model.
fn net_range(sim: &Simulator, s: [f64; 3], az: f64) -> f64 {
    let st = &sim.world().structure;
    let c = st.center;
    let mut r = 0.05;
    while r < 15.0 {
        let p = [s[0] + r * az.cos(), s[1] + r * az.sin()];
        let b = (p[1] - c[1]).atan2(p[0] - c[0]);
        if (p[0] - c[0]).hypot(p[1] - c[1]) <= st.net_radius_at(s[2], b) {
            return r;
        }
        r += 0.005;
    }
    f64::NAN
}

/// Mean grey over beams around relative bearing `b` (rad, ±`db` beams) and
/// bins around range `r` (±`dr` bins).
fn mean_at(s: &Simulator, f: &SonarFrame, r: f64, b: f64, dr: usize, db: usize) -> f64 {
    let bin = (r / s.range_step_m()).round() as usize;
    window(f, bin, beam_of(s, b), dr, db).1
}

#[test]
fn a_fish_between_the_vehicle_and_the_net_returns_above_the_net_and_shadows_it() {
    let c = cfg();
    let x = x_at_distance(&c, 3.0);
    let p = pose(x, 0.0, 2.0, 0.0);
    let b = 12f64.to_radians();
    let mut plain = sim(&c);
    let so = plain.sonar_position_ned(&p);
    let fish_at = |r: f64| [so[0] + r * b.cos(), so[1] + r * b.sin(), 2.0];
    let fish = FishState {
        position_ned_m: fish_at(1.6),
        heading: [-b.sin(), b.cos()], // broadside to the sonar
        half_length_m: 0.35,
        half_height_m: 0.08,
        sqrt_refl: 0.7f64.sqrt(),
        inside: false,
    };
    let mut with = sim(&c);
    with.world_mut().fish.add_fixed(fish);
    let (mut f0, mut f1) = (SonarFrame::new_boxed(), SonarFrame::new_boxed());
    plain.render(&p, 1, 3, &mut f0).unwrap();
    let st = with.render(&p, 1, 3, &mut f1).unwrap();
    assert_eq!(st.fish_in_view, 1, "{st:?}");
    assert!(st.fish_ray_hits > 0);
    let front = 1.6 - 0.08;
    let fish_grey = mean_at(&with, &f1, front, b, 2, 6);
    let net_r = net_range(&plain, so, b);
    // The net's level: its band at the same bearing without the fish.
    let net_grey = mean_at(&plain, &f0, net_r + 0.03, b, 2, 6);
    assert!(
        fish_grey > net_grey + 25.0,
        "fish {fish_grey:.0} vs net {net_grey:.0} (net at {net_r:.2} m)"
    );
    // Without the fish its place is background.
    assert!(mean_at(&plain, &f0, front, b, 2, 6) < net_grey);
    // Its shadow: the net behind it is darker.
    let shadowed = mean_at(&with, &f1, net_r + 0.03, b, 2, 3);
    let lit = mean_at(&plain, &f0, net_r + 0.03, b, 2, 3);
    assert!(shadowed < lit - 10.0, "shadow {shadowed:.0} vs {lit:.0}");
}

/// Range of the first bin whose mean grey over beams [b0, b1] (deg) exceeds `level`.
fn onset(s: &Simulator, f: &SonarFrame, b0: f64, b1: f64, level: f64) -> f64 {
    let nb = f.n_beams as usize;
    let (j0, j1) = (beam_of(s, b0.to_radians()), beam_of(s, b1.to_radians()));
    for i in 10..f.n_bins as usize {
        let m: f64 = (j0..=j1)
            .map(|j| f64::from(f.data[i * nb + j]))
            .sum::<f64>()
            / (j1 - j0 + 1) as f64;
        if m > level {
            return i as f64 * s.range_step_m();
        }
    }
    f64::NAN
}

#[test]
fn the_deformed_net_comes_closer_on_its_downstream_side_by_the_model() {
    let mut c = cfg();
    let x = x_at_distance(&c, 3.0);
    let p = pose(x, 0.0, 2.0, 0.0);
    let mut rigid = sim(&c);
    // Current towards the vehicle (south): the near wall is downstream.
    c.environment.current_ned_mps = [-0.5, 0.0];
    c.pen.drift_m_per_mps2 = 10.0;
    let mut bent = sim(&c);
    let so = rigid.sonar_position_ned(&p);
    let st = &bent.world().structure;
    let expected = 10.0 * 0.25 * (2.0 - st.net_top_m()) / (st.net_bottom_m() - st.net_top_m());
    let b = (-12f64).to_radians();
    let model = net_range(&rigid, so, b) - net_range(&bent, so, b);
    assert!((model - expected).abs() < 0.05, "{model} vs {expected}");
    let (mut f0, mut f1) = (SonarFrame::new_boxed(), SonarFrame::new_boxed());
    rigid.render(&p, 1, 0, &mut f0).unwrap();
    bent.render(&p, 1, 0, &mut f1).unwrap();
    let (r0, r1) = (
        onset(&rigid, &f0, -16.0, -8.0, 110.0),
        onset(&bent, &f1, -16.0, -8.0, 110.0),
    );
    assert!(
        ((r0 - r1) - expected).abs() < 0.12,
        "band onset {r0:.2} -> {r1:.2} m, model {expected:.2} m"
    );
}

#[test]
fn the_tether_is_in_view_when_the_vehicle_backs_up() {
    let mut c = cfg();
    c.clutter.tether_length_m = 15.0;
    c.clutter.tether_meander_m = 0.0;
    let mut s = sim(&c);
    let mut f = SonarFrame::new_boxed();
    let p = pose(12.0, 0.0, 3.0, 0.0);
    let at = |v: [f64; 3]| PingContext {
        time_s: 10.0,
        velocity_rel_water_body_mps: v,
        structure: true,
    };
    let fwd = s.render_at(&p, &at([0.3, 0.0, 0.0]), 1, 0, &mut f).unwrap();
    assert_eq!(fwd.tether_echoes, 0);
    let back = s
        .render_at(&p, &at([-0.3, 0.05, 0.0]), 1, 0, &mut f)
        .unwrap();
    assert!(back.tether_echoes > 20, "{back:?}");
}

#[test]
fn the_collar_shows_through_the_vertical_side_lobes() {
    let mut c = cfg();
    c.pen.collar_pipe_diameter_m = 0.45;
    let mut s = sim(&c);
    let mut f = SonarFrame::new_boxed();
    let p = pose(x_at_distance(&c, 3.0), 0.0, 1.5, 0.0);
    let st = s.render(&p, 1, 0, &mut f).unwrap();
    assert_eq!(st.collar_echoes, 512, "{st:?}");
    // The collar is 0.5 m outside the posts' outer face, ahead of them.
    let so = s.sonar_position_ned(&p);
    let col = s.world().structure.collar.unwrap();
    let b = (-20f64).to_radians();
    let (ox, oy) = (so[0] - 30.0, so[1]);
    let q = ox * b.cos() + oy * b.sin();
    let tau = -q - (q * q - (ox * ox + oy * oy - col.radius_m * col.radius_m)).sqrt();
    let r = (tau * tau + (1.5 - col.depth_m).powi(2)).sqrt();
    let on = mean_at(&s, &f, r, b, 1, 8);
    let before = mean_at(&s, &f, r - 0.3, b, 1, 8);
    assert!(on > before + 15.0, "collar {on:.0} vs {before:.0}");
}

#[test]
fn clutter_frames_are_deterministic_and_move_with_time() {
    let mut c = cfg();
    c.clutter.level = netinspect_config::ClutterLevel::Heavy;
    c.pen.mesh_size_m = 0.05;
    c.pen.mesh_contrast = 0.8;
    c.pen.fouling_share = 0.25;
    let p = pose(x_at_distance(&c, 2.5), 0.0, 2.0, 0.0);
    let frames: Vec<Vec<u8>> = [40.0, 40.0, 41.6]
        .into_iter()
        .map(|t| fresh_render(&c, &p, &swaying_at(t), 2))
        .collect();
    assert!(frames[0] == frames[1], "same seed and instant: same bytes");
    assert!(frames[0] != frames[2], "the fish swim");
    // No cage in view: nothing of the pen is rendered.
    let mut s = sim(&c);
    let mut f = SonarFrame::new_boxed();
    let mut ctx = swaying_at(40.0);
    ctx.structure = false;
    let st = s.render_at(&p, &ctx, 7, 2, &mut f).unwrap();
    assert_eq!((st.post_hits, st.net_hits, st.collar_echoes), (0, 0, 0));
}

#[test]
fn the_commercial_pen_shows_a_nearly_straight_net_and_no_posts() {
    let c = Config::for_scenario("pen50", &[]).unwrap();
    let mut s = sim(&c);
    let mut f = SonarFrame::new_boxed();
    // 1.5 m outside the net, facing the centre, at 5 m depth.
    let x = 50.0 - 25.0 - 1.5 - c.sonar.mount().forward_m();
    let p = pose(x, 0.0, 5.0, 0.0);
    let st = s
        .render_at(&p, &PingContext::default(), 1, 0, &mut f)
        .unwrap();
    assert_eq!(st.post_hits, 0);
    assert!(st.net_hits > 1000, "{st:?}");
    // The band's onset: 1.5 m ahead, and at ±20° where a straight wall would
    // be at 1.5 / cos 20° = 1.60 m (the 25 m arc bends it away by ~2 cm).
    let ahead = onset(&s, &f, -3.0, 3.0, 110.0);
    let side = onset(&s, &f, 17.0, 23.0, 110.0);
    assert!((ahead - 1.5).abs() < 0.1, "{ahead}");
    assert!(
        (side - 1.5 / 20f64.to_radians().cos()).abs() < 0.12,
        "{side}"
    );
}

/// `sonar.tvg_slope_db_per_m`: the time-varied gain moves each range's
/// water by slope · (r − range_max / 2) dB, 255 / dynamic_range_db grey
/// per dB (the median grey of the water facing away from the cage, near
/// and far, against the frame without it); 0 leaves the frame as it was.
#[test]
fn the_time_varied_gain_moves_the_water_along_range() {
    let base = cfg();
    let p = pose(0.0, 0.0, 3.0, std::f64::consts::PI);
    let mut flat = sim(&base);
    let f0 = frame(&mut flat, &p, 5, 1);
    let mut c = cfg();
    c.sonar.tvg_slope_db_per_m = 2.0;
    let mut tvg = sim(&c);
    let f2 = frame(&mut tvg, &p, 5, 1);
    let nb = f0.n_beams as usize;
    let step = f0.range_step_m;
    let median_at = |f: &SonarFrame, r_m: f64| {
        let bin = (r_m / step) as usize;
        let mut v: Vec<u8> = (bin - 10..bin + 10)
            .flat_map(|b| f.data[b * nb..(b + 1) * nb].iter().copied())
            .collect();
        v.sort_unstable();
        f64::from(v[v.len() / 2])
    };
    let grey_per_db = 255.0 / c.sonar.dynamic_range_db;
    let mid = c.sonar.range_max_m / 2.0;
    for r_m in [3.0, 12.0] {
        let moved = median_at(&f2, r_m) - median_at(&f0, r_m);
        let want = 2.0 * (r_m - mid) * grey_per_db;
        assert!(
            (moved - want).abs() < 3.0,
            "{r_m} m: moved {moved}, want {want}"
        );
    }
    c.sonar.tvg_slope_db_per_m = 0.0;
    let f00 = frame(&mut sim(&c), &p, 5, 1);
    assert_eq!(differing_px(&f0, &f00, f0.data.len()), 0);
}

/// The render's banded stages (`sonar.render_threads`) give the same bytes
/// for any thread count: heavy clutter (fish, side lobes, volume), a TVG,
/// and a beam count that is no multiple of four (the groups' remainder).
#[test]
fn any_render_thread_count_gives_the_same_frame() {
    let mut c = cfg();
    c.clutter.level = netinspect_config::ClutterLevel::Heavy;
    c.sonar.tvg_slope_db_per_m = 0.5;
    c.sonar.surface_reverb_level = 0.01;
    let p = pose(x_at_distance(&c, 2.5), 0.0, 2.0, 0.1);
    for n_beams in [512, 301] {
        c.sonar.n_beams = n_beams;
        let render = |threads: u32| {
            let mut c = c.clone();
            c.sonar.render_threads = threads;
            fresh_render(&c, &p, &swaying_at(40.0), 3)
        };
        let one = render(1);
        for t in [2, 3, 16] {
            assert!(render(t) == one, "{n_beams} beams, {t} threads");
        }
    }
}

/// Issue 36's looks. A pulse tail: a post's return along its beam rises
/// as before and lasts longer behind its peak (the grey 4 bins behind the
/// peak brighter than 4 bins in front). A linear display: the water
/// darker than on the log display at the same gain. Correlated noise and
/// volume reverberation: the water's mean power is the configured one
/// (noise rms², plus the reverberation's level²), and neighbouring cells
/// of correlated noise are alike. Each look is its own: the default frame
/// is unchanged by a look that is off.
#[test]
fn the_looks_change_the_frame_as_configured() {
    let base = cfg();
    let p = pose(x_at_distance(&base, 2.5), 0.0, 2.0, 0.0);
    let f0 = frame(&mut sim(&base), &p, 5, 1);
    let nb = f0.n_beams as usize;
    // The brightest cell of the frame (a post, not saturated at a lower
    // gain) and the profile along its beam.
    let mut dim = cfg();
    dim.sonar.gain_db = -10.0;
    let fd = frame(&mut sim(&dim), &p, 5, 1);
    let (k, _) = fd.data[..nb * fd.n_bins as usize]
        .iter()
        .enumerate()
        .max_by_key(|(_, &g)| g)
        .unwrap();
    let (bin, beam) = (k / nb, k % nb);
    let mut c = dim.clone();
    c.sonar.pulse_tail_bins = 4.0;
    let ft = frame(&mut sim(&c), &p, 5, 1);
    let at = |f: &SonarFrame, b: usize| i32::from(f.data[b * nb + beam]);
    let peak = (bin - 3..=bin + 3).max_by_key(|&b| at(&ft, b)).unwrap();
    assert!(
        at(&ft, peak + 4) > at(&ft, peak - 4) + 20,
        "tail: {} behind, {} in front",
        at(&ft, peak + 4),
        at(&ft, peak - 4)
    );
    let mut c = cfg();
    c.sonar.display_law = "linear".into();
    let fl = frame(&mut sim(&c), &p, 5, 1);
    let water = |f: &SonarFrame| {
        let mut v: Vec<u8> = f.data[nb * 100..nb * 200].to_vec();
        v.sort_unstable();
        v[v.len() / 2]
    };
    assert!(
        water(&fl) + 20 < water(&f0),
        "{} {}",
        water(&fl),
        water(&f0)
    );
    // The water's power, from the linear amplitudes of an empty scene.
    let mut c = cfg();
    c.sonar.noise_corr_bins = 3.0;
    c.sonar.noise_corr_beams = 3.0;
    c.sonar.volume_reverb_level = 2.0 * c.sonar.noise_level;
    c.sonar.volume_reverb_patchiness = 1.0;
    c.sonar.display_law = "linear".into();
    c.sonar.gain_db = 0.0;
    let mut s = sim(&c);
    let mut f = SonarFrame::new_boxed();
    let far = pose(0.0, 0.0, 3.0, std::f64::consts::PI);
    s.render(&far, 9, 2, &mut f).unwrap();
    let n = c.sonar.noise_level;
    let want = n * n * (1.0 + 4.0);
    // Amplitude from the linear grey: a = grey / 255 (gain 0 dB).
    let cells = &f.data[nb * 50..nb * 550];
    let power = cells
        .iter()
        .map(|&g| (f64::from(g) / 255.0).powi(2))
        .sum::<f64>()
        / cells.len() as f64;
    assert!(
        power > 0.6 * want && power < 1.6 * want,
        "{power} vs {want}"
    );
    let mut c = cfg();
    c.sonar.volume_reverb_patchiness = 2.0; // off without a level
    assert_eq!(
        differing_px(&f0, &frame(&mut sim(&c), &p, 5, 1), f0.data.len()),
        0
    );
}

#[test]
fn a_stream_read_ahead_gives_the_stream_s_draws_in_order() {
    let table: Vec<[f32; 2]> = (0..GAUSS_TABLE_LEN)
        .map(|i| [i as f32, -(i as f32)])
        .collect();
    let mut plain = Rng::new(7, 11);
    let mut ahead = Ahead::new(Rng::new(7, 11), &table);
    // More draws than the ring holds, the two kinds interleaved.
    for k in 0..5 * DRAWS_AHEAD {
        if k % 3 == 0 {
            assert_eq!(ahead.next_u64(), plain.next_u64(), "draw {k}");
        } else {
            let i = (plain.next_u64() >> 48) as usize;
            assert_eq!(ahead.gauss(), table[i], "draw {k}");
        }
    }
}
