use super::*;
use netinspect_config::{ClutterLevel, Config, NetShape};

fn cfg() -> Config {
    Config::default_config().unwrap()
}

#[test]
fn the_default_world_is_the_thesis_scene() {
    let c = cfg();
    let w = World::from_config(&c);
    assert!(w.fish.is_empty());
    assert!(w.tether.is_none());
    assert!(w.volume.is_empty());
    assert!(w.structure.deform.is_none() && w.structure.texture.is_none());
    assert!(w.structure.collar.is_none());
    assert_eq!(w.structure.posts.len(), 20);
}

#[test]
fn the_deformed_net_moves_downstream_by_the_model() {
    let mut c = cfg();
    c.environment.current_ned_mps = [0.0, 0.15];
    c.pen.drift_m_per_mps2 = 10.0;
    let st = Structure::from_config(&c);
    let r_rigid = st.rigid_radius_at(4.0);
    // Displacement at 4 m: drift U² (z − top)/(bottom − top).
    let (top, bottom) = (st.net_top_m(), st.net_bottom_m());
    let disp = 10.0 * 0.15 * 0.15 * (4.0 - top) / (bottom - top);
    let down = st.net_radius_at(4.0, std::f64::consts::FRAC_PI_2); // east = downstream
    let up = st.net_radius_at(4.0, -std::f64::consts::FRAC_PI_2);
    assert!(
        (down - (r_rigid + disp)).abs() < 1e-9,
        "{down} {r_rigid} {disp}"
    );
    assert!((up - (r_rigid - disp)).abs() < 1e-9);
    // Across the current the radius barely changes (sqrt(r² − disp²)).
    let across = st.net_radius_at(4.0, 0.0);
    assert!((across - (r_rigid * r_rigid - disp * disp).sqrt()).abs() < 1e-9);
    // A ray from the west along y hits the net where the model says.
    let o = [30.0, -20.0, 4.0];
    let d = [0.0, 1.0, 0.0];
    let ray = st.ray_to_rigid(&o, &d);
    let mut hits = Vec::new();
    st.trace_net(&ray, 100.0, |h| hits.push(h));
    assert_eq!(hits.len(), 2);
    assert!((hits[0].t - (20.0 - up)).abs() < 1e-9, "{:?}", hits[0]);
    assert!((hits[1].t - (20.0 + down)).abs() < 1e-9);
    // Posts lean: the bottom of a post moves downstream.
    c.pen.lift_per_mps2 = 2.0;
    let st = Structure::from_config(&c);
    let df = st.deform.unwrap();
    let b = df.to_world([30.0, 0.0, bottom]);
    assert!(b[1] > 0.2 && b[2] < bottom - 0.3, "{b:?}");
    let back = df.to_rigid(b);
    assert!((back[2] - bottom).abs() < 1e-12 && back[1].abs() < 1e-12);
    // The post circle's centre at a world depth moves with the posts (the
    // truth of the distance metrics): the rigid centre at the top, the
    // leaning posts' at the bottom.
    assert_eq!(st.post_circle_centre_at(top), st.center);
    assert_eq!(st.post_circle_centre_at(top - 1.0), st.center);
    let cb = st.post_circle_centre_at(b[2]);
    assert!(
        (cb[0] - b[0]).abs() < 1e-9 && (cb[1] - b[1]).abs() < 1e-9,
        "{cb:?} {b:?}"
    );
    assert_eq!(
        Structure::from_config(&cfg()).post_circle_centre_at(5.0),
        [30.0, 0.0]
    );
}

#[test]
fn the_cylinder_cone_net_is_a_wall_then_a_cone() {
    let mut c = cfg();
    c.pen.net_shape = NetShape::CylinderCone;
    c.scene.net_equator_radius_m = 25.0;
    c.scene.post_circle_diameter_m = 50.4;
    c.scene.post_count = 0;
    let st = Structure::from_config(&c);
    assert_eq!(st.rigid_radius_at(10.0), 25.0);
    assert!((st.rigid_radius_at(17.5) - 12.5).abs() < 1e-9);
    let o = [0.0, 0.0, 5.0];
    let d = [1.0, 0.0, 0.0];
    let mut hits = Vec::new();
    st.trace_net(&RigidRay { d, ou: o, du: d }, 200.0, |h| hits.push(h));
    assert_eq!(hits.len(), 2);
    assert!((hits[0].t - 5.0).abs() < 1e-9 && (hits[0].cos_inc - 1.0).abs() < 1e-9);
    // Straight down through the cone from inside.
    let o = [30.0 + 12.5, 0.0, 16.0];
    let d = [0.0, 0.0, 1.0];
    hits.clear();
    st.trace_net(&RigidRay { d, ou: o, du: d }, 200.0, |h| hits.push(h));
    assert_eq!(hits.len(), 1);
    assert!((hits[0].z - 17.5).abs() < 1e-9, "{:?}", hits[0]);
}

/// The share of 20 000 points on the net (radius 6.15 m, bearings 0 to
/// 6 rad, depths 0 to 7 m) whose texture weight passes `keep`.
fn share_of_net(st: &Structure, keep: impl Fn(f64) -> bool) -> f64 {
    let n = 20_000;
    (0..n)
        .filter(|i| {
            let a = *i as f64 * 0.0003;
            keep(st.texture_weight(6.15 * a.cos(), 6.15 * a.sin(), (i % 89) as f64 * 0.08))
        })
        .count() as f64
        / n as f64
}

#[test]
fn texture_keeps_the_mean_power_and_fouling_its_share() {
    let mut c = cfg();
    c.pen.mesh_size_m = 0.05;
    c.pen.mesh_contrast = 0.8;
    let st = Structure::from_config(&c);
    let n = 20_000;
    let mean: f64 = (0..n)
        .map(|i| {
            let a = i as f64 * 0.001;
            st.texture_weight(6.15 * a.cos(), 6.15 * a.sin(), 1.0 + (i % 97) as f64 * 0.05)
        })
        .sum::<f64>()
        / n as f64;
    assert!((mean - 1.0).abs() < 0.05, "{mean}");
    c.pen.mesh_size_m = 0.0;
    c.pen.fouling_share = 0.25;
    let fouled = share_of_net(&Structure::from_config(&c), |w| w > 2.5);
    assert!((0.1..0.45).contains(&fouled), "{fouled}");
}

/// Issue 36: a dim stretch is `dim_db` dimmer exactly in its bearings
/// (compass, clockwise, across north too) and depths, and holes take their
/// share of the net to nothing.
#[test]
fn a_dim_stretch_and_holes_are_where_they_are_configured() {
    let mut c = cfg();
    c.pen.dim_azimuth_deg = [350.0, 20.0];
    c.pen.dim_depth_m = [2.0, 4.0];
    c.pen.dim_db = 10.0;
    let st = Structure::from_config(&c);
    let at = |az_deg: f64, z: f64| {
        let a = az_deg.to_radians();
        st.texture_weight(6.15 * a.cos(), 6.15 * a.sin(), z)
    };
    for (az, z, want) in [
        (0.0, 3.0, 0.1),
        (355.0, 2.5, 0.1),
        (15.0, 3.9, 0.1),
        (25.0, 3.0, 1.0),
        (0.0, 1.0, 1.0),
        (180.0, 3.0, 1.0),
    ] {
        assert!(
            (at(az, z) - want).abs() < 1e-9,
            "{az} deg, {z} m: {}",
            at(az, z)
        );
    }
    let mut c = cfg();
    c.pen.hole_share = 0.2;
    let torn = share_of_net(&Structure::from_config(&c), |w| w == 0.0);
    assert!((0.1..0.3).contains(&torn), "{torn}");
}

#[test]
fn fish_counts_follow_the_level_and_stay_on_their_side_of_the_net() {
    let mut c = cfg();
    c.clutter.level = ClutterLevel::Typical;
    let st = Structure::from_config(&c);
    let f = Fish::from_config(&c, &st);
    let schools = (7.0 * st.net_volume_m3() / 1000.0).round() as usize;
    let outside = (70.0 * std::f64::consts::TAU * st.outer_radius_m() / 100.0).round() as usize;
    assert_eq!(f.len(), schools * 6 + outside);
    let mut v = Vec::new();
    for t in [0.0, 100.0, 777.7] {
        f.at(&st, t, &mut v);
        for s in &v {
            let p = s.position_ned_m;
            let r = (p[0] - 30.0).hypot(p[1]);
            if s.inside {
                let bearing = (p[1]).atan2(p[0] - 30.0);
                assert!(r < st.net_radius_at(p[2], bearing), "{s:?}");
            } else {
                assert!(r > st.outer_radius_m() + 0.1, "{s:?}");
            }
        }
    }
    let mut w = Vec::new();
    Fish::from_config(&c, &st).at(&st, 777.7, &mut w);
    assert_eq!(v, w, "same seed, same fish");
    // They swim: positions change with time.
    f.at(&st, 10.0, &mut w);
    assert!(v
        .iter()
        .zip(&w)
        .all(|(a, b)| a.position_ned_m != b.position_ned_m));
}

#[test]
fn a_fish_is_hit_where_its_spheroid_is() {
    let f = FishState {
        position_ned_m: [10.0, 0.0, 2.0],
        heading: [0.0, 1.0],
        half_length_m: 0.35,
        half_height_m: 0.08,
        sqrt_refl: 0.8,
        inside: false,
    };
    // Broadside from the west: front at 10 − 0.08.
    let (t, cos) = f.intersect(&[0.0, 0.0, 2.0], &[1.0, 0.0, 0.0]).unwrap();
    assert!((t - 9.92).abs() < 1e-9 && (cos - 1.0).abs() < 1e-9);
    // Head-on from the south: 0.35 before the centre.
    let (t, _) = f.intersect(&[10.0, -5.0, 2.0], &[0.0, 1.0, 0.0]).unwrap();
    assert!((t - 4.65).abs() < 1e-9);
    assert!(f.intersect(&[0.0, 0.0, 2.3], &[1.0, 0.0, 0.0]).is_none());
}

#[test]
fn the_tether_trails_behind_and_comes_ahead_when_backing_up() {
    let t = Tether {
        length_m: 15.0,
        diameter_m: 0.012,
        sqrt_refl: 0.9,
        meander_m: 0.0,
        phase: 0.0,
    };
    let mut pts = Vec::new();
    t.shape([0.0, 0.0, 3.0], 0.0, [0.3, 0.0, 0.0], 0.0, &mut pts);
    assert!(pts.last().unwrap()[0] < -14.0);
    t.shape([0.0, 0.0, 3.0], 0.0, [-0.3, 0.0, 0.0], 0.0, &mut pts);
    let far = pts.last().unwrap();
    assert!(far[0] > 5.0, "backing up streams the cable ahead: {far:?}");
    // Swaying to starboard: the cable goes to port.
    t.shape([0.0, 0.0, 3.0], 0.0, [0.0, 0.3, 0.0], 0.0, &mut pts);
    assert!(pts.last().unwrap()[1] < -8.0);
}

#[test]
fn volume_clutter_is_seeded_per_ping_with_the_expected_count() {
    let v = Volume {
        particles_per_m3: 4.0,
        particle_range_m: 5.0,
        particle_amplitude: 0.02,
        bubbles_per_m3: 0.0,
        bubble_layer_m: 0.0,
        bubble_amplitude: 0.0,
    };
    let (h, vf) = (60f64.to_radians(), 10f64.to_radians());
    let expected = 4.0 * 125.0 / 3.0 * h * 2.0 * (vf / 2.0).sin();
    let mut a = Vec::new();
    let mut total = 0usize;
    for ping in 0..200 {
        v.draw(3.0, h, vf, 15.0, 7, ping, &mut a);
        total += a.len();
        assert!(a
            .iter()
            .all(|s| s.range_m <= 5.0 && s.azimuth_rad.abs() <= h / 2.0));
    }
    let mean = total as f64 / 200.0;
    assert!(
        (mean - expected).abs() < 0.1 * expected,
        "{mean} vs {expected}"
    );
    let mut b = Vec::new();
    v.draw(3.0, h, vf, 15.0, 7, 5, &mut a);
    v.draw(3.0, h, vf, 15.0, 7, 5, &mut b);
    assert_eq!(a, b);
    v.draw(3.0, h, vf, 15.0, 7, 6, &mut b);
    assert_ne!(a, b);
}
