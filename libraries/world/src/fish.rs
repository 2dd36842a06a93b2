//! Fish: schools of salmon circling inside the pen and solitary fish
//! outside it, each a prolate spheroid whose position is a pure function of
//! the seed and the time (no state: any instant can be rendered alone).
//!
//! Salmon in sea cages swim in a circular, toroidal pattern around the pen's
//! centre, avoiding the net and the surface in daylight (Johansson et al.
//! 2014, Aquaculture Environment Interactions 5); wild fish (saithe,
//! mackerel) gather outside the net. A school's centre orbits the pen centre
//! at a constant radius, depth and speed; its fish keep their offsets in the
//! school and wobble slowly. Solitary outside fish orbit 0.3–3.5 m off the
//! net in either direction, so they pass between an inspecting vehicle and
//! the net.

use crate::rng::Rng;
use crate::structure::Structure;
use netinspect_config::Config;

/// One fish at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FishState {
    /// Centre, NED, m.
    pub position_ned_m: [f64; 3],
    /// Unit swimming direction (horizontal), NED.
    pub heading: [f64; 2],
    /// Half length (spheroid semi-major axis), m.
    pub half_length_m: f64,
    /// Half body height (semi-minor axes), m.
    pub half_height_m: f64,
    /// √reflectivity.
    pub sqrt_refl: f64,
    /// Inside the net (seen through it from outside).
    pub inside: bool,
}

#[derive(Debug, Clone, Copy)]
struct Swimmer {
    radius_m: f64,
    theta0: f64,
    omega_radps: f64,
    depth_m: f64,
    wobble_m: [f64; 2],
    wobble_radps: f64,
    phase: f64,
    /// Along-track offset in the school, m.
    along_m: f64,
    half_length_m: f64,
    half_height_m: f64,
    sqrt_refl: f64,
    inside: bool,
}

/// The fish of a scene.
#[derive(Debug, Clone)]
pub struct Fish {
    swimmers: Vec<Swimmer>,
    /// Net radius limits for fish inside, at depth: (top, bottom).
    inside_depth_m: [f64; 2],
    /// Fish placed by hand (tests, figures): they hold their state.
    fixed: Vec<FishState>,
}

/// Body height / length of a salmon (a 0.7 m fish is ~0.15 m high).
const HEIGHT_RATIO: f64 = 0.22;

impl Fish {
    /// The fish population of a configuration (empty at `clutter.level =
    /// "none"`).
    pub fn from_config(cfg: &Config, st: &Structure) -> Fish {
        let p = cfg.clutter.params();
        let cl = &cfg.clutter;
        let mut rng = Rng::new(cfg.mission.seed, 0x6669_7368); // "fish"
        let top = (st.net_top_m() + 0.8).max(0.8);
        let bottom = (st.net_bottom_m() - 1.2).max(top + 0.1);
        let mut swimmers = Vec::new();
        let body = |rng: &mut Rng| {
            let len = rng.range(cl.fish_length_m[0], cl.fish_length_m[1]);
            let refl = rng.range(cl.fish_reflectivity[0], cl.fish_reflectivity[1]);
            (len / 2.0, HEIGHT_RATIO * len / 2.0, refl.sqrt())
        };
        let r_net = st.net_max_radius_m();
        let n_schools = (p.fish_schools_per_1000m3 * st.net_volume_m3() / 1000.0).round() as usize;
        let dir = if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
        for _ in 0..n_schools {
            let rs = rng.range(0.35, 0.85) * r_net;
            let theta = rng.range(0.0, std::f64::consts::TAU);
            let zs = rng.range(top, bottom);
            let v = rng.range(cl.fish_speed_mps[0], cl.fish_speed_mps[1]);
            for _ in 0..p.fish_per_school {
                // Offsets uniform in a ball (flattened vertically).
                let (dr, ds, dz) = loop {
                    let q = [
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                    ];
                    if q[0] * q[0] + q[1] * q[1] + q[2] * q[2] <= 1.0 {
                        let s = cl.school_radius_m;
                        break (q[0] * s, q[1] * s, q[2] * s * 0.5);
                    }
                };
                let (hl, hh, sr) = body(&mut rng);
                let r = (rs + dr).max(0.5);
                swimmers.push(Swimmer {
                    radius_m: r,
                    theta0: theta,
                    omega_radps: dir * v / r,
                    depth_m: (zs + dz).clamp(top, bottom),
                    wobble_m: [rng.range(0.05, 0.3), rng.range(0.05, 0.3)],
                    wobble_radps: std::f64::consts::TAU / rng.range(15.0, 60.0),
                    phase: rng.range(0.0, std::f64::consts::TAU),
                    along_m: ds,
                    half_length_m: hl,
                    half_height_m: hh,
                    sqrt_refl: sr,
                    inside: true,
                });
            }
        }
        let outer = st.outer_radius_m();
        let n_out =
            (p.fish_outside_per_100m * std::f64::consts::TAU * outer / 100.0).round() as usize;
        let out_bottom = st.net_bottom_m().clamp(1.0, 12.0);
        for _ in 0..n_out {
            let r = outer + rng.range(0.3, 3.5);
            let v = rng.range(cl.fish_speed_mps[0], cl.fish_speed_mps[1]);
            let sign = if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
            let (hl, hh, sr) = body(&mut rng);
            swimmers.push(Swimmer {
                radius_m: r,
                theta0: rng.range(0.0, std::f64::consts::TAU),
                omega_radps: sign * v / r,
                depth_m: rng.range(0.5, out_bottom),
                wobble_m: [rng.range(0.05, 0.3), rng.range(0.1, 0.5)],
                wobble_radps: std::f64::consts::TAU / rng.range(15.0, 60.0),
                phase: rng.range(0.0, std::f64::consts::TAU),
                along_m: 0.0,
                half_length_m: hl,
                half_height_m: hh,
                sqrt_refl: sr,
                inside: false,
            });
        }
        Fish {
            swimmers,
            inside_depth_m: [top, bottom],
            fixed: Vec::new(),
        }
    }

    /// Adds a fish that holds `state` at every instant (tests, figures).
    pub fn add_fixed(&mut self, state: FishState) {
        self.fixed.push(state);
    }

    /// Number of fish.
    pub fn len(&self) -> usize {
        self.swimmers.len() + self.fixed.len()
    }

    /// No fish at all.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every fish at time `t_s` (s since the mission's start) into `out`.
    pub fn at(&self, st: &Structure, t_s: f64, out: &mut Vec<FishState>) {
        out.clear();
        let c = st.center;
        for s in &self.swimmers {
            let w = (s.wobble_radps * t_s + s.phase).sin();
            let mut r = s.radius_m + s.wobble_m[0] * w;
            let z = if s.inside {
                (s.depth_m + s.wobble_m[1] * (0.7 * s.wobble_radps * t_s + s.phase).cos())
                    .clamp(self.inside_depth_m[0], self.inside_depth_m[1])
            } else {
                (s.depth_m + s.wobble_m[1] * (0.7 * s.wobble_radps * t_s + s.phase).cos()).max(0.3)
            };
            let theta = s.theta0 + s.omega_radps * t_s + s.along_m / s.radius_m;
            let (sn, cs) = theta.sin_cos();
            if s.inside {
                // Keep clear of the (deformed) net at this depth.
                let lim = st.net_radius_at(z, theta) - 0.4 - s.half_length_m;
                r = r.min(lim.max(0.3));
            }
            let sign = s.omega_radps.signum();
            out.push(FishState {
                position_ned_m: [c[0] + r * cs, c[1] + r * sn, z],
                heading: [-sn * sign, cs * sign],
                half_length_m: s.half_length_m,
                half_height_m: s.half_height_m,
                sqrt_refl: s.sqrt_refl,
                inside: s.inside,
            });
        }
        out.extend_from_slice(&self.fixed);
    }
}

impl FishState {
    /// The first intersection of the ray o + t d (unit d) with the fish's
    /// spheroid: (t, |cos incidence|).
    #[inline]
    pub fn intersect(&self, o: &[f64; 3], d: &[f64; 3]) -> Option<(f64, f64)> {
        // Fish frame: x along the heading, y across, z down; scale to a unit sphere.
        let h = self.heading;
        let q = [
            o[0] - self.position_ned_m[0],
            o[1] - self.position_ned_m[1],
            o[2] - self.position_ned_m[2],
        ];
        let (ia, ib) = (1.0 / self.half_length_m, 1.0 / self.half_height_m);
        let lo = [
            (q[0] * h[0] + q[1] * h[1]) * ia,
            (-q[0] * h[1] + q[1] * h[0]) * ib,
            q[2] * ib,
        ];
        let ld = [
            (d[0] * h[0] + d[1] * h[1]) * ia,
            (-d[0] * h[1] + d[1] * h[0]) * ib,
            d[2] * ib,
        ];
        let a = ld[0] * ld[0] + ld[1] * ld[1] + ld[2] * ld[2];
        let b = lo[0] * ld[0] + lo[1] * ld[1] + lo[2] * ld[2];
        let c = lo[0] * lo[0] + lo[1] * lo[1] + lo[2] * lo[2] - 1.0;
        let disc = b * b - a * c;
        if disc <= 0.0 || c <= 0.0 {
            return None;
        }
        let t = (-b - disc.sqrt()) / a;
        if t <= 0.0 {
            return None;
        }
        // Normal in the fish frame: gradient of the scaled sphere, (p·ia², …).
        let p = [lo[0] + t * ld[0], lo[1] + t * ld[1], lo[2] + t * ld[2]];
        let nl = [p[0] * ia, p[1] * ib, p[2] * ib];
        let n = [
            nl[0] * h[0] - nl[1] * h[1],
            nl[0] * h[1] + nl[1] * h[0],
            nl[2],
        ];
        let nn = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-12);
        Some((t, ((n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) / nn).abs()))
    }
}
