//! What the operator sees over the data (issue 18), in the recording and
//! live: the measurement drawn over the sonar image
//! (`/sonar/annotations`, `foxglove.ImageAnnotations`, in the pixels of
//! `/sonar/frame`: column = beam, row = range bin) and the pen, the vehicle
//! and its track in 3D (`/scene`, `foxglove.SceneUpdate`).
//!
//! The 3D scene is in a frame `world` that is east-north-up (x east, y
//! north, z up) so that Foxglove's 3D panel shows the pen right side up;
//! NED positions are converted here.

use netinspect_config::Config;
use serde_json::{json, Value};
use shared_types::{invalid_reason, NetMeasurement, SonarFrame, MAX_BEAMS};
use std::collections::VecDeque;

/// The official schema of `foxglove.ImageAnnotations` (@foxglove/schemas
/// 2.1.0; the checker compares the recording's with the same file).
pub const IMAGE_ANNOTATIONS_SCHEMA: &str =
    include_str!("../../../tools/python/foxglove_schemas/ImageAnnotations.json");
/// The official schema of `foxglove.SceneUpdate` (@foxglove/schemas 2.1.0).
pub const SCENE_UPDATE_SCHEMA: &str =
    include_str!("../../../tools/python/foxglove_schemas/SceneUpdate.json");

/// Topic of the annotations.
pub const ANNOTATIONS_TOPIC: &str = "sonar/annotations";
/// Topic of the 3D scene.
pub const SCENE_TOPIC: &str = "scene";

/// Where the pixels of a frame are: what the annotations need of it.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameGeometry {
    /// `seq` of the frame.
    pub seq: u64,
    /// Ping time, ns.
    pub stamp_ns: u64,
    /// Range of bin 0 and bin step, m.
    pub range_start_m: f64,
    /// Bin step, m.
    pub range_step_m: f64,
    /// Bins (rows).
    pub n_bins: usize,
    /// Azimuth of each beam (column), rad, positive to starboard, ascending.
    pub azimuth_rad: Vec<f64>,
}

impl FrameGeometry {
    /// The geometry of a frame.
    pub fn of(f: &SonarFrame) -> Self {
        let n = (f.n_beams as usize).min(MAX_BEAMS);
        Self {
            seq: f.header.seq,
            stamp_ns: f.header.stamp_ns,
            range_start_m: f.range_start_m,
            range_step_m: f.range_step_m,
            n_bins: f.n_bins as usize,
            azimuth_rad: f.beam_azimuth_rad[..n]
                .iter()
                .map(|a| f64::from(*a))
                .collect(),
        }
    }

    /// Pixel (column, row) of a point at `range_m`, `azimuth_rad` (None outside the image).
    pub fn pixel(&self, range_m: f64, azimuth_rad: f64) -> Option<(f64, f64)> {
        let az = &self.azimuth_rad;
        let (first, last) = (*az.first()?, *az.last()?);
        if az.len() < 2 || !(first..=last).contains(&azimuth_rad) || self.range_step_m <= 0.0 {
            return None;
        }
        let j = az
            .partition_point(|a| *a < azimuth_rad)
            .clamp(1, az.len() - 1);
        let (a0, a1) = (az[j - 1], az[j]);
        let col = (j - 1) as f64
            + if a1 > a0 {
                (azimuth_rad - a0) / (a1 - a0)
            } else {
                0.0
            };
        let row = (range_m - self.range_start_m) / self.range_step_m;
        (row >= 0.0 && row < self.n_bins as f64).then_some((col + 0.5, row + 0.5))
    }
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

fn time(ns: u64) -> Value {
    let (sec, nsec) = shared_types::time::sec_nsec(ns);
    json!({"sec": sec, "nsec": nsec})
}

/// The radius of the model the detector fits: the post circle, or the net
/// for the wall model (`detector.model`, as the detector resolves `auto`).
pub fn model_radius_m(cfg: &Config) -> f64 {
    if cfg.detector.model.fits_wall(cfg.scene.post_count) {
        cfg.scene.net_equator_radius_m
    } else {
        cfg.scene.post_radius_m()
    }
}

/// Where the map puts the posts, NED, m.
pub fn map_posts_ned_m(cfg: &Config) -> Vec<[f64; 2]> {
    cfg.scene.post_positions_ned_m(cfg.scene.cage_center_ned_m)
}

/// The measurement of a frame drawn over it: the fitted circle where the
/// beams cross it (a line per run of beams), the model's nearest point,
/// the posts where the map puts them, and a line of text.
pub fn annotations(
    g: &FrameGeometry,
    m: &NetMeasurement,
    radius_m: f64,
    map_posts_ned_m: &[[f64; 2]],
    post_diameter_m: f64,
) -> Value {
    let ts = time(g.stamp_ns);
    let valid = m.valid == 1;
    let fit = if valid {
        color(0.25, 0.95, 0.45, 1.0)
    } else {
        color(1.0, 0.35, 0.3, 0.8)
    };
    let none = color(0.0, 0.0, 0.0, 0.0);
    let mut points = Vec::new();
    let mut circles = Vec::new();
    let c = m.center_m;
    let has_fit = c[0].is_finite() && c[1].is_finite() && c != [0.0, 0.0];
    if has_fit {
        // Range along each beam to the circle: the nearest positive root of
        // |r u - C| = R.
        let c2 = c[0] * c[0] + c[1] * c[1];
        let mut strip: Vec<Value> = Vec::new();
        let flush = |strip: &mut Vec<Value>, points: &mut Vec<Value>| {
            if strip.len() >= 2 {
                points.push(json!({"timestamp": ts, "type": 3, "points": std::mem::take(strip),
                    "outline_color": fit, "outline_colors": [], "fill_color": none, "thickness": 2.0}));
            }
            strip.clear();
        };
        for (k, az) in g.azimuth_rad.iter().enumerate() {
            if k % 4 != 0 && k + 1 != g.azimuth_rad.len() {
                continue;
            }
            let b = az.cos() * c[0] + az.sin() * c[1];
            let disc = b * b - c2 + radius_m * radius_m;
            let r = if disc < 0.0 {
                None
            } else if b - disc.sqrt() > 0.0 {
                Some(b - disc.sqrt())
            } else if b + disc.sqrt() > 0.0 {
                Some(b + disc.sqrt())
            } else {
                None
            };
            match r.and_then(|r| g.pixel(r, *az)) {
                Some((x, y)) => strip.push(json!({"x": x, "y": y})),
                None => flush(&mut strip, &mut points),
            }
        }
        flush(&mut strip, &mut points);
        // The model's nearest point: along α, |C| − R (or R − |C| inside).
        let near = (c2.sqrt() - radius_m).abs();
        if let Some((x, y)) = g.pixel(near, m.alpha_rad) {
            circles.push(
                json!({"timestamp": ts, "position": {"x": x, "y": y}, "diameter": 12.0,
                "thickness": 2.0, "fill_color": none, "outline_color": color(1.0, 1.0, 1.0, 1.0)}),
            );
        }
    }
    // The map's posts seen from the ping pose (yaw positive clockwise from north).
    let [px, py, _] = m.ping_position_ned_m();
    let yaw = m.ping_yaw_rad();
    let post_px = (post_diameter_m / g.range_step_m.max(1e-6)).max(6.0);
    for p in map_posts_ned_m {
        let [fwd, stbd] = shared_types::frames::ned_to_body([px, py], yaw, *p);
        if let Some((x, y)) = g.pixel(fwd.hypot(stbd), stbd.atan2(fwd)) {
            circles.push(
                json!({"timestamp": ts, "position": {"x": x, "y": y}, "diameter": post_px,
                "thickness": 1.5, "fill_color": none, "outline_color": color(1.0, 0.65, 0.1, 0.9)}),
            );
        }
    }
    // The posts of the lattice the detector saw (issue 16 item 6: what
    // guidance remembers), around the fitted centre, in {M}.
    let n_posts = map_posts_ned_m.len();
    if has_fit && valid && m.post_phase_rad.is_finite() && n_posts > 0 {
        let step = std::f64::consts::TAU / n_posts as f64;
        for k in 0..n_posts {
            let a = m.post_phase_rad + step * k as f64;
            let (fwd, stbd) = (c[0] + radius_m * a.cos(), c[1] + radius_m * a.sin());
            if let Some((x, y)) = g.pixel(fwd.hypot(stbd), stbd.atan2(fwd)) {
                circles.push(
                    json!({"timestamp": ts, "position": {"x": x, "y": y}, "diameter": post_px,
                    "thickness": 1.5, "fill_color": none, "outline_color": color(0.2, 0.85, 1.0, 0.9)}),
                );
            }
        }
    }
    let text = if valid {
        format!(
            "valid  d {:.2} m  alpha {:.1} deg  (posts: orange map, cyan seen)",
            m.distance_corrected_m,
            m.alpha_rad.to_degrees()
        )
    } else {
        format!("invalid: {}", invalid_reason::name(m.reason))
    };
    let texts = vec![
        json!({"timestamp": ts, "position": {"x": 6.0, "y": 18.0}, "text": text,
        "font_size": 14.0, "text_color": fit, "background_color": color(0.0, 0.0, 0.0, 0.6)}),
    ];
    json!({"circles": circles, "points": points, "texts": texts})
}

/// NED (north, east, down) to the scene's east-north-up.
fn enu(n: f64, e: f64, d: f64) -> Value {
    json!({"x": e, "y": n, "z": -d})
}

fn pose(n: f64, e: f64, d: f64, yaw_ned_rad: f64) -> Value {
    // A yaw ψ clockwise from north is a rotation of π/2 − ψ about ENU's z.
    let h = (std::f64::consts::FRAC_PI_2 - yaw_ned_rad) / 2.0;
    json!({"position": enu(n, e, d), "orientation": {"x": 0.0, "y": 0.0, "z": h.sin(), "w": h.cos()}})
}

fn entity(ts: &Value, id: &str) -> serde_json::Map<String, Value> {
    let mut e = serde_json::Map::new();
    e.insert("timestamp".into(), ts.clone());
    e.insert("frame_id".into(), json!("world"));
    e.insert("id".into(), json!(id));
    e.insert("lifetime".into(), json!({"sec": 0, "nsec": 0}));
    e.insert("frame_locked".into(), json!(false));
    e.insert("metadata".into(), json!([]));
    for k in [
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ] {
        e.insert(k.into(), json!([]));
    }
    e
}

fn circle_line(center: [f64; 2], r: f64, depth: f64, col: &Value, thickness: f64) -> Value {
    let pts: Vec<Value> = (0..72)
        .map(|i| {
            let a = std::f64::consts::TAU * f64::from(i) / 72.0;
            enu(center[0] + r * a.cos(), center[1] + r * a.sin(), depth)
        })
        .collect();
    json!({"type": 1, "pose": pose(0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2), "thickness": thickness,
           "scale_invariant": true, "points": pts, "color": col, "colors": [], "indices": []})
}

/// The vehicle's pose for the scene: NED position, m, and yaw, rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScenePose {
    /// North, east, down, m.
    pub position_ned_m: [f64; 3],
    /// Yaw, rad, clockwise from north.
    pub yaw_rad: f64,
}

/// The pen (posts and net outline where the map puts them), the vehicle at
/// its pose and its track (NED positions, oldest first).
pub fn scene(cfg: &Config, stamp_ns: u64, at: ScenePose, track_ned: &VecDeque<[f64; 3]>) -> Value {
    let ts = time(stamp_ns);
    let sc = &cfg.scene;
    let mut pen = entity(&ts, "pen");
    let post_col = color(1.0, 0.65, 0.1, 1.0);
    let cyl: Vec<Value> = map_posts_ned_m(cfg)
        .iter()
        .map(|p| {
            json!({"pose": pose(p[0], p[1], sc.post_height_m / 2.0, std::f64::consts::FRAC_PI_2),
               "size": {"x": sc.post_diameter_m, "y": sc.post_diameter_m, "z": sc.post_height_m},
               "bottom_scale": 1.0, "top_scale": 1.0, "color": post_col})
        })
        .collect();
    pen.insert("cylinders".into(), json!(cyl));
    let net_col = color(0.4, 0.7, 1.0, 0.8);
    let structure = netinspect_world::Structure::from_config(cfg);
    let (top, bottom) = (structure.net_top_m(), structure.net_bottom_m());
    let mut lines = vec![
        circle_line(
            sc.cage_center_ned_m,
            sc.net_equator_radius_m,
            top.max(0.0),
            &net_col,
            2.0,
        ),
        circle_line(
            sc.cage_center_ned_m,
            sc.net_equator_radius_m,
            sc.net_equator_depth_m,
            &net_col,
            1.0,
        ),
    ];
    if bottom > top {
        lines.push(circle_line(
            sc.cage_center_ned_m,
            structure.rigid_radius_at(bottom - 0.01).max(0.05),
            bottom - 0.01,
            &net_col,
            1.0,
        ));
    }
    pen.insert("lines".into(), json!(lines));
    let mut vehicle = entity(&ts, "vehicle");
    vehicle.insert(
        "cubes".into(),
        json!([{"pose": pose(at.position_ned_m[0], at.position_ned_m[1],
                             at.position_ned_m[2], at.yaw_rad),
                "size": {"x": 0.6, "y": 0.4, "z": 0.3}, "color": color(0.95, 0.95, 0.3, 1.0)}]),
    );
    let mut track = entity(&ts, "track");
    let pts: Vec<Value> = track_ned.iter().map(|p| enu(p[0], p[1], p[2])).collect();
    track.insert(
        "lines".into(),
        json!([{"type": 0, "pose": pose(0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2), "thickness": 2.0,
                "scale_invariant": true, "points": pts, "color": color(0.95, 0.95, 0.3, 0.8),
                "colors": [], "indices": []}]),
    );
    json!({"deletions": [], "entities": [Value::Object(pen), Value::Object(vehicle), Value::Object(track)]})
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry() -> FrameGeometry {
        // 512 beams over ±65°, 598 bins of 2.5 cm from 0.
        let n = 512;
        FrameGeometry {
            seq: 1,
            stamp_ns: 5_000_000_000,
            range_start_m: 0.0,
            range_step_m: 0.025,
            n_bins: 598,
            azimuth_rad: (0..n)
                .map(|i| (-65.0 + 130.0 * i as f64 / (n - 1) as f64).to_radians())
                .collect(),
        }
    }

    /// A valid measurement of a centre 8 m dead ahead.
    fn valid_8m_ahead() -> NetMeasurement {
        NetMeasurement {
            center_m: [8.0, 0.0],
            valid: 1,
            ..Default::default()
        }
    }

    #[test]
    fn a_point_straight_ahead_is_in_the_middle_column_at_its_range_bin() {
        let g = geometry();
        let (x, y) = g.pixel(5.0, 0.0).unwrap();
        assert!((x - 256.0).abs() < 0.6, "{x}");
        assert!((y - 200.5).abs() < 1e-9, "{y}");
        assert!(
            g.pixel(5.0, 80f64.to_radians()).is_none(),
            "outside the fan"
        );
        assert!(g.pixel(20.0, 0.0).is_none(), "beyond the last bin");
    }

    #[test]
    fn the_circle_is_drawn_at_the_range_where_each_beam_meets_it() {
        let g = geometry();
        // A circle of radius 3 m centred 8 m ahead: the nearest point 5 m ahead.
        let m = valid_8m_ahead();
        let a = annotations(&g, &m, 3.0, &[], 0.2);
        let strips = a["points"].as_array().unwrap();
        assert_eq!(strips.len(), 1);
        let pts = strips[0]["points"].as_array().unwrap();
        // The middle of the strip is the circle's nearest point (5 m: row 200.5).
        let mid = pts.iter().min_by(|p, q| {
            let d = |v: &Value| (v["x"].as_f64().unwrap() - 256.0).abs();
            d(p).total_cmp(&d(q))
        });
        let y = mid.unwrap()["y"].as_f64().unwrap();
        assert!((y - 200.5).abs() < 1.0, "{y}");
        // Beams beyond asin(3/8) = 22° miss the circle.
        for p in pts {
            let col = p["x"].as_f64().unwrap();
            let az = -65.0 + 130.0 * (col - 0.5) / 511.0;
            assert!(az.abs() <= 22.1, "{az}");
        }
        assert_eq!(
            a["circles"].as_array().unwrap().len(),
            1,
            "the nearest point"
        );
        assert!(a["texts"][0]["text"].as_str().unwrap().starts_with("valid"));
    }

    #[test]
    fn the_posts_of_the_seen_lattice_are_drawn_around_the_fitted_centre() {
        let g = geometry();
        // Centre 8 m ahead, posts on a 3 m circle, one at π from x (5 m
        // dead ahead), four in all; the map's four posts are behind the
        // vehicle (not drawn).
        let m = NetMeasurement {
            post_phase_rad: std::f64::consts::PI,
            ..valid_8m_ahead()
        };
        let behind = [[-50.0, 0.0], [-50.0, 1.0], [-51.0, 0.0], [-50.0, -1.0]];
        let a = annotations(&g, &m, 3.0, &behind, 0.2);
        let circles = a["circles"].as_array().unwrap();
        let cyan: Vec<&Value> = circles
            .iter()
            .filter(|c| c["outline_color"]["r"].as_f64() == Some(0.2))
            .collect();
        // 5 m ahead, 8.5 m at ±20.6°, 11 m ahead: all in the fan.
        assert_eq!(cyan.len(), 4, "{circles:?}");
        let ahead = cyan
            .iter()
            .filter(|c| (c["position"]["x"].as_f64().unwrap() - 256.0).abs() < 0.6)
            .count();
        assert_eq!(ahead, 2);
        assert!(cyan
            .iter()
            .any(|c| (c["position"]["y"].as_f64().unwrap() - 200.5).abs() < 1e-9));
        // No phase, no lattice.
        let m = NetMeasurement {
            post_phase_rad: f64::NAN,
            ..m
        };
        assert_eq!(
            annotations(&g, &m, 3.0, &behind, 0.2)["circles"]
                .as_array()
                .unwrap()
                .len(),
            1
        );
    }

    #[test]
    fn an_invalid_measurement_says_why_and_the_map_posts_are_placed_from_the_ping_pose() {
        let g = geometry();
        // Vehicle at the origin facing east (yaw 90°): a post 4 m east is dead ahead.
        let m = NetMeasurement {
            reason: invalid_reason::NO_BLOBS,
            ping_pose: [0.0, 0.0, 2.0, std::f64::consts::FRAC_PI_2],
            ..Default::default()
        };
        let a = annotations(&g, &m, 3.0, &[[0.0, 4.0], [0.0, -4.0]], 0.2);
        assert!(a["points"].as_array().unwrap().is_empty());
        let circles = a["circles"].as_array().unwrap();
        assert_eq!(circles.len(), 1, "the post behind is not in the fan");
        assert!((circles[0]["position"]["x"].as_f64().unwrap() - 256.0).abs() < 0.6);
        assert!((circles[0]["position"]["y"].as_f64().unwrap() - 160.5).abs() < 1e-9);
        assert!(a["texts"][0]["text"]
            .as_str()
            .unwrap()
            .contains(invalid_reason::name(invalid_reason::NO_BLOBS)));
    }

    #[test]
    fn the_scene_is_east_north_up() {
        let cfg = Config::for_scenario("T1", &[]).unwrap();
        let mut track = VecDeque::new();
        track.push_back([1.0, 2.0, 3.0]);
        let at = ScenePose {
            position_ned_m: [1.0, 2.0, 3.0],
            yaw_rad: 0.0,
        };
        let s = scene(&cfg, 1, at, &track);
        let v = &s["entities"][1]["cubes"][0]["pose"];
        assert_eq!(
            (
                v["position"]["x"].as_f64(),
                v["position"]["y"].as_f64(),
                v["position"]["z"].as_f64()
            ),
            (Some(2.0), Some(1.0), Some(-3.0))
        );
        // Facing north (yaw 0) is +y in ENU: a rotation of 90° about z.
        assert!(
            (v["orientation"]["z"].as_f64().unwrap() - (std::f64::consts::FRAC_PI_4).sin()).abs()
                < 1e-12
        );
        assert_eq!(
            s["entities"][0]["cylinders"].as_array().unwrap().len(),
            cfg.scene.post_count as usize
        );
    }

    #[test]
    fn the_embedded_schemas_are_the_official_ones() {
        for (s, t) in [
            (IMAGE_ANNOTATIONS_SCHEMA, "foxglove.ImageAnnotations"),
            (SCENE_UPDATE_SCHEMA, "foxglove.SceneUpdate"),
        ] {
            let v: Value = serde_json::from_str(s).unwrap();
            assert_eq!(v["title"], t);
        }
    }
}
