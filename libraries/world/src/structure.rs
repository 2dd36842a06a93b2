//! The pen's structure: posts, the net (the thesis's spheroid or a commercial
//! cylinder-and-cone), its deformation in current, its mesh texture and
//! fouling, and the floating collar.
//!
//! Deformation model (`pen.drift_m_per_mps2`, `pen.lift_per_mps2`): a point
//! u of the rigid structure moves to
//!   z = z_top + (u_z − z_top)(1 − λ),   x_h = u_h + ĉ · s · (u_z − z_top),
//! with ĉ the current's direction, s = drift · U² / (z_bottom − z_top) and
//! λ = min(0.6, lift · U²): downstream displacement growing linearly from
//! the net's top to drift · U² at its bottom (posts lean with it), and the
//! bottom lifting by λ of the net's height. The map is affine, so a ray of
//! the world maps to a ray of the rigid structure with the same parameter t
//! and every intersection stays exact.

use crate::rng::{hash3, unit};
use netinspect_config::{Config, NetShape};

/// The affine deformation of the structure in current.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deform {
    /// Unit direction of the current, NED (horizontal).
    dir: [f64; 2],
    /// Horizontal displacement per metre below the top (rigid frame), m/m.
    shear: f64,
    /// Relative shortening of the height.
    lam: f64,
    /// Depth of the net's top (fixed), m.
    z_top: f64,
}

impl Deform {
    /// World point → rigid-structure point.
    #[inline]
    pub fn to_rigid(&self, p: [f64; 3]) -> [f64; 3] {
        let zu = self.z_top + (p[2] - self.z_top) / (1.0 - self.lam);
        let sh = self.shear * (zu - self.z_top);
        [p[0] - self.dir[0] * sh, p[1] - self.dir[1] * sh, zu]
    }

    /// World direction → rigid-structure direction (same ray parameter).
    #[inline]
    pub fn dir_to_rigid(&self, d: [f64; 3]) -> [f64; 3] {
        let dzu = d[2] / (1.0 - self.lam);
        let sh = self.shear * dzu;
        [d[0] - self.dir[0] * sh, d[1] - self.dir[1] * sh, dzu]
    }

    /// Rigid-structure point → world point.
    #[inline]
    pub fn to_world(&self, u: [f64; 3]) -> [f64; 3] {
        let sh = self.shear * (u[2] - self.z_top);
        [
            u[0] + self.dir[0] * sh,
            u[1] + self.dir[1] * sh,
            self.z_top + (u[2] - self.z_top) * (1.0 - self.lam),
        ]
    }

    /// The gradient of a rigid-frame implicit surface, in the world
    /// (Jᵀ ∇g with J the Jacobian of [`Deform::to_rigid`]).
    #[inline]
    pub fn normal_to_world(&self, n: [f64; 3]) -> [f64; 3] {
        let k = 1.0 / (1.0 - self.lam);
        [
            n[0],
            n[1],
            (n[2] - self.shear * (self.dir[0] * n[0] + self.dir[1] * n[1])) * k,
        ]
    }

    /// Horizontal displacement of the rigid depth `zu`, m (downstream).
    pub fn displacement_m(&self, zu: f64) -> f64 {
        self.shear * (zu - self.z_top)
    }
}

/// The net's surface in the rigid frame, centred on the cage centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NetGeom {
    /// x²/a² + y²/a² + (z − cz)²/c² = 1, z ≥ 0.
    Spheroid {
        /// Equator radius, m.
        a: f64,
        /// Half height, m.
        c: f64,
        /// Equator depth, m.
        cz: f64,
    },
    /// Vertical wall of radius `r` from the surface to `wall`, then a cone to
    /// its tip at `tip`.
    CylinderCone {
        /// Wall radius, m.
        r: f64,
        /// Depth of the wall's bottom, m.
        wall: f64,
        /// Depth of the cone's tip, m.
        tip: f64,
    },
}

/// A world ray with its form in the rigid frame of the structure, as the
/// tracers take it ([`Structure::ray_to_rigid`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidRay {
    /// The world ray's unit direction.
    pub d: [f64; 3],
    /// Origin in the rigid frame.
    pub ou: [f64; 3],
    /// Unit direction in the rigid frame.
    pub du: [f64; 3],
}

/// One crossing of the net by a ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetHit {
    /// Ray parameter (range from the ray's origin), m.
    pub t: f64,
    /// World depth of the crossing, m.
    pub z: f64,
    /// |cos| of the incidence angle.
    pub cos_inc: f64,
    /// Power weight of the texture there (1 on a smooth, clean net).
    pub weight: f64,
}

/// Mesh texture and fouling of the net (frozen to the net).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Texture {
    mesh_m: f64,
    contrast: f64,
    fouling_share: f64,
    fouling_gain: f64,
    patch_m: f64,
    seed: u64,
    /// The dim stretch: bearings (rad, from north clockwise, from → to),
    /// depths (m; to <= from: all) and its power factor (1 = none).
    dim_az_rad: [f64; 2],
    dim_z_m: [f64; 2],
    dim_factor: f64,
    hole_share: f64,
    hole_m: f64,
}

/// The floating collar: a pipe ring at the surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Collar {
    /// Ring radius, m.
    pub radius_m: f64,
    /// Pipe diameter, m.
    pub pipe_diameter_m: f64,
    /// Depth of the pipe's axis, m.
    pub depth_m: f64,
    /// √reflectivity.
    pub sqrt_refl: f64,
}

/// Posts, net, collar, and how current deforms them.
#[derive(Debug, Clone, PartialEq)]
pub struct Structure {
    /// The TRUE cage centre, NED, m.
    pub center: [f64; 2],
    /// Post centres (rigid frame), NED, m.
    pub posts: Vec<[f64; 2]>,
    /// Post radius, m.
    pub post_r: f64,
    /// Post height (depth of the bottom), m.
    pub post_h: f64,
    /// The net.
    pub net: NetGeom,
    /// Deformation in current (None: rigid).
    pub deform: Option<Deform>,
    /// Net texture (None: smooth).
    pub texture: Option<Texture>,
    /// Floating collar (None: none).
    pub collar: Option<Collar>,
}

impl Structure {
    /// The structure of a configuration.
    pub fn from_config(cfg: &Config) -> Structure {
        let sc = &cfg.scene;
        let pen = &cfg.pen;
        let center = sc.true_cage_center_ned_m();
        let posts = sc.true_post_positions_ned_m(center);
        let net = match pen.net_shape {
            NetShape::Spheroid => NetGeom::Spheroid {
                a: sc.net_equator_radius_m,
                c: sc.net_height_m / 2.0,
                cz: sc.net_equator_depth_m,
            },
            NetShape::CylinderCone => NetGeom::CylinderCone {
                r: sc.net_equator_radius_m,
                wall: pen.wall_depth_m,
                tip: pen.wall_depth_m + pen.cone_depth_m,
            },
        };
        let mut s = Structure {
            center,
            posts,
            post_r: sc.post_diameter_m / 2.0,
            post_h: sc.post_height_m,
            net,
            deform: None,
            texture: None,
            collar: None,
        };
        let cur = cfg.environment.current_ned_mps;
        let u = cur[0].hypot(cur[1]);
        let drift = pen.drift_m_per_mps2 * u * u;
        let lam = (pen.lift_per_mps2 * u * u).min(0.6);
        if u > 0.0 && (drift > 0.0 || lam > 0.0) {
            let (top, bottom) = (s.net_top_m(), s.net_bottom_m());
            s.deform = Some(Deform {
                dir: [cur[0] / u, cur[1] / u],
                shear: drift / (bottom - top).max(0.1),
                lam,
                z_top: top,
            });
        }
        let dim = pen.dim_db > 0.0 && pen.dim_azimuth_deg[0] != pen.dim_azimuth_deg[1];
        if pen.mesh_size_m > 0.0 || pen.fouling_share > 0.0 || dim || pen.hole_share > 0.0 {
            s.texture = Some(Texture {
                mesh_m: pen.mesh_size_m,
                contrast: pen.mesh_contrast,
                fouling_share: pen.fouling_share,
                fouling_gain: pen.fouling_gain,
                patch_m: pen.fouling_patch_m,
                seed: cfg.mission.seed ^ 0x6E65_745F_7465_7874,
                dim_az_rad: pen.dim_azimuth_deg.map(f64::to_radians),
                dim_z_m: pen.dim_depth_m,
                dim_factor: if dim {
                    10f64.powf(-pen.dim_db / 10.0)
                } else {
                    1.0
                },
                hole_share: pen.hole_share,
                hole_m: pen.hole_size_m,
            });
        }
        if pen.collar_pipe_diameter_m > 0.0 {
            s.collar = Some(Collar {
                radius_m: s.outer_radius_m() + pen.collar_offset_m,
                pipe_diameter_m: pen.collar_pipe_diameter_m,
                depth_m: pen.collar_depth_m,
                sqrt_refl: pen.collar_reflectivity.sqrt(),
            });
        }
        s
    }

    /// Depth of the net's top (rigid), m.
    pub fn net_top_m(&self) -> f64 {
        match self.net {
            NetGeom::Spheroid { c, cz, .. } => (cz - c).max(0.0),
            NetGeom::CylinderCone { .. } => 0.0,
        }
    }

    /// Depth of the net's bottom (rigid), m.
    pub fn net_bottom_m(&self) -> f64 {
        match self.net {
            NetGeom::Spheroid { c, cz, .. } => cz + c,
            NetGeom::CylinderCone { tip, .. } => tip,
        }
    }

    /// Largest horizontal radius of the net, m.
    pub fn net_max_radius_m(&self) -> f64 {
        match self.net {
            NetGeom::Spheroid { a, .. } => a,
            NetGeom::CylinderCone { r, .. } => r,
        }
    }

    /// Radius outside everything under water (posts and net), m.
    pub fn outer_radius_m(&self) -> f64 {
        let posts = self
            .posts
            .first()
            .map(|p| (p[0] - self.center[0]).hypot(p[1] - self.center[1]) + self.post_r)
            .unwrap_or(0.0);
        posts.max(self.net_max_radius_m())
    }

    /// Volume enclosed by the net, m³.
    pub fn net_volume_m3(&self) -> f64 {
        let pi = std::f64::consts::PI;
        match self.net {
            NetGeom::Spheroid { a, c, .. } => 4.0 / 3.0 * pi * a * a * c,
            NetGeom::CylinderCone { r, wall, tip } => pi * r * r * (wall + (tip - wall) / 3.0),
        }
    }

    /// Horizontal radius of the rigid net at depth `zu`, m (0 outside it).
    pub fn rigid_radius_at(&self, zu: f64) -> f64 {
        match self.net {
            NetGeom::Spheroid { a, c, cz } => {
                let q = (zu - cz) / c;
                if zu < 0.0 || q.abs() >= 1.0 {
                    0.0
                } else {
                    a * (1.0 - q * q).sqrt()
                }
            }
            NetGeom::CylinderCone { r, wall, tip } => {
                if zu < 0.0 || zu > tip {
                    0.0
                } else if zu <= wall {
                    r
                } else {
                    r * (tip - zu) / (tip - wall).max(1e-9)
                }
            }
        }
    }

    /// Horizontal distance from the cage centre to the (deformed) net at
    /// world depth `z`, along the NED bearing `bearing_rad` from the centre, m
    /// (0 where the net does not reach that depth).
    pub fn net_radius_at(&self, z: f64, bearing_rad: f64) -> f64 {
        let (zu, shift) = match &self.deform {
            Some(d) => {
                let zu = d.to_rigid([0.0, 0.0, z])[2];
                let s = d.displacement_m(zu);
                (zu, [d.dir[0] * s, d.dir[1] * s])
            }
            None => (z, [0.0, 0.0]),
        };
        let r = self.rigid_radius_at(zu);
        if r <= 0.0 {
            return 0.0;
        }
        // |ρ e − shift| = r, ρ > 0.
        let e = [bearing_rad.cos(), bearing_rad.sin()];
        let b = e[0] * shift[0] + e[1] * shift[1];
        let c = shift[0] * shift[0] + shift[1] * shift[1] - r * r;
        b + (b * b - c).max(0.0).sqrt()
    }

    /// A world ray in the rigid frame (same parameter t).
    #[inline]
    pub fn ray_to_rigid(&self, o: &[f64; 3], d: &[f64; 3]) -> RigidRay {
        let (ou, du) = match &self.deform {
            Some(df) => (df.to_rigid(*o), df.dir_to_rigid(*d)),
            None => (*o, *d),
        };
        RigidRay { d: *d, ou, du }
    }

    /// |cos| of the incidence of world direction `d` on a rigid-frame normal.
    #[inline]
    fn cos_world(&self, n: [f64; 3], d: &[f64; 3]) -> f64 {
        let n = match &self.deform {
            Some(df) => df.normal_to_world(n),
            None => n,
        };
        let nn = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-12);
        ((n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) / nn).abs()
    }

    /// The first post a ray hits before `t_end`: (t, world z, cos incidence).
    #[inline]
    pub fn trace_posts(&self, ray: &RigidRay, t_end: f64) -> Option<(f64, f64, f64)> {
        let RigidRay { d, ou, du } = ray;
        let hh = du[0] * du[0] + du[1] * du[1];
        if hh <= 1e-12 {
            return None;
        }
        let inv_hh = 1.0 / hh;
        let r2 = self.post_r * self.post_r;
        let mut t_end = t_end;
        let mut best = None;
        for p in &self.posts {
            let ox = ou[0] - p[0];
            let oy = ou[1] - p[1];
            let b = ox * du[0] + oy * du[1];
            if b >= 0.0 {
                continue; // moving away
            }
            let c = ox * ox + oy * oy - r2;
            let disc = b * b - hh * c;
            if disc < 0.0 {
                continue;
            }
            let t = (-b - disc.sqrt()) * inv_hh;
            if t <= 0.0 || t >= t_end {
                continue;
            }
            let zu = ou[2] + t * du[2];
            if zu < 0.0 || zu > self.post_h {
                continue;
            }
            let nx = (ox + t * du[0]) / self.post_r;
            let ny = (oy + t * du[1]) / self.post_r;
            let (z, cosi) = match &self.deform {
                None => (zu, -(nx * d[0] + ny * d[1])),
                Some(df) => {
                    let n = df.normal_to_world([nx, ny, 0.0]);
                    let nn = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                    (
                        df.to_world([0.0, 0.0, zu])[2],
                        -(n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) / nn,
                    )
                }
            };
            t_end = t;
            best = Some((t, z, cosi));
        }
        best
    }

    /// Every crossing of the net by a ray before `t_end`, in the world, above
    /// the water surface excluded.
    #[inline]
    pub fn trace_net(&self, ray: &RigidRay, t_end: f64, mut hit: impl FnMut(NetHit)) {
        let RigidRay { d, ou, du } = ray;
        match self.net {
            NetGeom::Spheroid { a: na, c: nc, cz } => {
                // Scale z by a/c to a sphere of radius a.
                let k = na / nc;
                let ox = ou[0] - self.center[0];
                let oy = ou[1] - self.center[1];
                let oz = (ou[2] - cz) * k;
                let dz = du[2] * k;
                let hh = du[0] * du[0] + du[1] * du[1];
                let a = hh + dz * dz;
                let b = ox * du[0] + oy * du[1] + oz * dz;
                let c = ox * ox + oy * oy + oz * oz - na * na;
                let disc = b * b - a * c;
                if disc <= 0.0 {
                    return;
                }
                let sq = disc.sqrt();
                for t in [(-b - sq) / a, (-b + sq) / a] {
                    if t <= 0.0 || t >= t_end {
                        continue;
                    }
                    let zu = ou[2] + t * du[2];
                    let z = self.world_depth(zu);
                    if z < 0.0 {
                        continue; // the part above the surface does not exist
                    }
                    // Gradient of the spheroid: (x/a², y/a², (z−cz)/c²).
                    let px = ox + t * du[0];
                    let py = oy + t * du[1];
                    let pz = zu - cz;
                    let ia2 = 1.0 / (na * na);
                    let ic2 = 1.0 / (nc * nc);
                    let cos_inc = match &self.deform {
                        None => {
                            let n = [px * ia2, py * ia2, pz * ic2];
                            let nn = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-12);
                            ((n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) / nn).abs()
                        }
                        Some(_) => self.cos_world([px * ia2, py * ia2, pz * ic2], d),
                    };
                    hit(NetHit {
                        t,
                        z,
                        cos_inc,
                        weight: self.texture_weight(px, py, zu),
                    });
                }
            }
            NetGeom::CylinderCone { r, wall, tip } => {
                let ox = ou[0] - self.center[0];
                let oy = ou[1] - self.center[1];
                let mut roots = [f64::NAN; 4];
                // Wall: x² + y² = r², 0 <= z <= wall.
                let a = du[0] * du[0] + du[1] * du[1];
                let b = ox * du[0] + oy * du[1];
                let c = ox * ox + oy * oy - r * r;
                let disc = b * b - a * c;
                if a > 1e-12 && disc > 0.0 {
                    let sq = disc.sqrt();
                    roots[0] = (-b - sq) / a;
                    roots[1] = (-b + sq) / a;
                }
                // Cone: x² + y² = k² (tip − z)², wall <= z <= tip.
                let h = tip - wall;
                if h > 1e-6 {
                    let k2 = (r / h) * (r / h);
                    let w = tip - ou[2];
                    let a = du[0] * du[0] + du[1] * du[1] - k2 * du[2] * du[2];
                    let b = ox * du[0] + oy * du[1] + k2 * w * du[2];
                    let c = ox * ox + oy * oy - k2 * w * w;
                    if a.abs() > 1e-12 {
                        let disc = b * b - a * c;
                        if disc > 0.0 {
                            let sq = disc.sqrt();
                            roots[2] = (-b - sq) / a;
                            roots[3] = (-b + sq) / a;
                        }
                    } else if b.abs() > 1e-12 {
                        roots[2] = -c / (2.0 * b);
                    }
                }
                let mut found = [(0.0f64, 0usize); 4];
                let mut n_found = 0;
                for (i, &t) in roots.iter().enumerate() {
                    if !(t > 0.0 && t < t_end) {
                        continue;
                    }
                    let zu = ou[2] + t * du[2];
                    let on_part = if i < 2 {
                        (0.0..=wall).contains(&zu)
                    } else {
                        zu > wall && zu <= tip
                    };
                    if on_part {
                        found[n_found] = (t, i);
                        n_found += 1;
                    }
                }
                let found = &mut found[..n_found];
                found.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
                for &(t, i) in found.iter() {
                    let zu = ou[2] + t * du[2];
                    let z = self.world_depth(zu);
                    if z < 0.0 {
                        continue;
                    }
                    let px = ox + t * du[0];
                    let py = oy + t * du[1];
                    let n = if i < 2 {
                        [px, py, 0.0]
                    } else {
                        let k2 = (r / h) * (r / h);
                        [px, py, k2 * (tip - zu)]
                    };
                    hit(NetHit {
                        t,
                        z,
                        cos_inc: self.cos_world(n, d),
                        weight: self.texture_weight(px, py, zu),
                    });
                }
            }
        }
    }

    /// The centre of the post circle at world depth `z`, NED, m: the true
    /// centre, moved downstream as far as the posts lean there in current
    /// (the rigid centre above the net's top and without deformation).
    pub fn post_circle_centre_at(&self, z: f64) -> [f64; 2] {
        match &self.deform {
            None => self.center,
            Some(df) => {
                let zu = df.to_rigid([0.0, 0.0, z])[2].max(df.z_top);
                let sh = df.displacement_m(zu);
                [
                    self.center[0] + df.dir[0] * sh,
                    self.center[1] + df.dir[1] * sh,
                ]
            }
        }
    }

    /// World depth of the rigid depth `zu`, m.
    #[inline]
    pub fn world_depth(&self, zu: f64) -> f64 {
        match &self.deform {
            None => zu,
            Some(df) => df.z_top + (zu - df.z_top) * (1.0 - df.lam),
        }
    }

    /// Power weight of the net's texture at the rigid point (x, y) relative
    /// to the centre and depth zu (1 without texture).
    #[inline]
    pub fn texture_weight(&self, x: f64, y: f64, zu: f64) -> f64 {
        let Some(tx) = &self.texture else {
            return 1.0;
        };
        let arc = y.atan2(x) * self.net_max_radius_m();
        let mut w = 1.0;
        if tx.mesh_m > 0.0 {
            let i = (arc / tx.mesh_m).floor() as i64;
            let j = (zu / tx.mesh_m).floor() as i64;
            let e = -(1.0 - unit(hash3(tx.seed, i, j))).max(1e-12).ln();
            w = (1.0 - tx.contrast) + tx.contrast * e;
        }
        if tx.fouling_share > 0.0 {
            let fu = arc / tx.patch_m;
            let fz = zu / tx.patch_m;
            let (i0, j0) = (fu.floor(), fz.floor());
            let (su, sz) = (smooth(fu - i0), smooth(fz - j0));
            let seed = tx.seed ^ 0x666F_756C;
            let corner = |di: i64, dj: i64| {
                let h = hash3(seed, i0 as i64 + di, j0 as i64 + dj);
                if unit(h) < tx.fouling_share {
                    1.0
                } else {
                    0.0
                }
            };
            let f = (corner(0, 0) * (1.0 - su) + corner(1, 0) * su) * (1.0 - sz)
                + (corner(0, 1) * (1.0 - su) + corner(1, 1) * su) * sz;
            w *= 1.0 + (tx.fouling_gain - 1.0) * f;
        }
        if tx.dim_factor < 1.0 {
            let az = y.atan2(x);
            let from = tx.dim_az_rad[0];
            let span = (tx.dim_az_rad[1] - from).rem_euclid(std::f64::consts::TAU);
            let in_az = (az - from).rem_euclid(std::f64::consts::TAU) <= span;
            let [z0, z1] = tx.dim_z_m;
            let in_z = z1 <= z0 || (z0..=z1).contains(&zu);
            if in_az && in_z {
                w *= tx.dim_factor;
            }
        }
        if tx.hole_share > 0.0 {
            let i = (arc / tx.hole_m).floor() as i64;
            let j = (zu / tx.hole_m).floor() as i64;
            if unit(hash3(tx.seed ^ 0x686F_6C65, i, j)) < tx.hole_share {
                w = 0.0;
            }
        }
        w
    }
}

fn smooth(x: f64) -> f64 {
    x * x * (3.0 - 2.0 * x)
}
