//! Inspection coverage (issue 17): which parts of the net the camera saw.
//!
//! The net is a grid of cells, azimuth around the pen × depth, from the
//! net's top to the bottom of its wall (a commercial pen's cone is not
//! wall). A cell is seen when, from the camera at some instant of the run,
//! its point on the true (deformed) net lies inside the camera's field of
//! view, within its range and within its largest incidence from the net's
//! normal (`[camera]`). Plain functions and a grid, tested on known
//! trajectories; the recorder feeds it ground truth.

use netinspect_config::CameraConfig;
use netinspect_world::{NetGeom, Structure};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// The camera's pose: position NED (m) and yaw (rad); the camera looks
/// along the vehicle's x axis, level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// North, east, depth, m.
    pub position_ned_m: [f64; 3],
    /// Yaw, rad.
    pub yaw_rad: f64,
}

/// One unseen region of the net (a 4-connected component of unseen cells).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CoverageGap {
    /// Azimuth (NED bearing from the pen's centre) where it starts, deg, [0, 360).
    pub azimuth_from_deg: f64,
    /// Azimuth where it ends (clockwise from the start; may wrap past 360), deg.
    pub azimuth_to_deg: f64,
    /// Shallowest depth, m.
    pub depth_from_m: f64,
    /// Deepest depth, m.
    pub depth_to_m: f64,
    /// Its share of the net wall, %.
    pub area_pct: f64,
}

/// The coverage of a run (`coverage` in metrics.json).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CoverageSummary {
    /// Share of the net wall's cells seen, %.
    pub coverage_pct: f64,
    /// Cells of the grid (azimuth × depth).
    pub cells: u64,
    /// Azimuth cells.
    pub azimuth_cells: u32,
    /// Depth cells.
    pub depth_cells: u32,
    /// Depth band of the grid, m.
    pub depth_from_m: f64,
    /// Depth band of the grid, m.
    pub depth_to_m: f64,
    /// The largest gaps, largest first (at most [`MAX_GAPS`]).
    pub gaps: Vec<CoverageGap>,
    /// Gaps in all.
    pub gap_count: u64,
}

/// Gaps listed in the summary.
pub const MAX_GAPS: usize = 20;

/// The coverage grid of one net.
#[derive(Debug, Clone)]
pub struct Coverage {
    net: Structure,
    cam: CameraConfig,
    az_cells: usize,
    depth_cells: usize,
    top_m: f64,
    cell_m: f64,
    seen: Vec<bool>,
    n_seen: u64,
    /// Each cell's net point and normal, computed the first time the
    /// camera could see it (the net does not move: the same values each
    /// time; a cell is looked at every half second while in reach).
    points: Vec<Option<CellPoint>>,
}

/// A cell's point on the net and its outward normal (None: the net does
/// not reach the cell's depth).
type CellPoint = Option<([f64; 3], [f64; 3])>;

impl Coverage {
    /// The grid of `net` for the camera `cam`.
    pub fn new(net: Structure, cam: &CameraConfig) -> Self {
        let top_m = net.net_top_m();
        let bottom_m = match net.net {
            NetGeom::CylinderCone { wall, .. } => wall,
            NetGeom::Spheroid { .. } => net.net_bottom_m(),
        };
        let cell_m = cam.coverage_depth_cell_m.max(1e-3);
        let az_cells = (360.0 / cam.coverage_azimuth_cell_deg.max(1e-3))
            .round()
            .max(1.0) as usize;
        let depth_cells = ((bottom_m - top_m) / cell_m).ceil().max(1.0) as usize;
        Self {
            net,
            cam: cam.clone(),
            az_cells,
            depth_cells,
            top_m,
            cell_m,
            seen: vec![false; az_cells * depth_cells],
            n_seen: 0,
            points: vec![None; az_cells * depth_cells],
        }
    }

    fn az_of(&self, i: usize) -> f64 {
        TAU * (i as f64 + 0.5) / self.az_cells as f64
    }

    fn depth_of(&self, j: usize) -> f64 {
        self.top_m + (j as f64 + 0.5) * self.cell_m
    }

    /// Share of the cells seen, %.
    pub fn coverage_pct(&self) -> f64 {
        100.0 * self.n_seen as f64 / self.seen.len().max(1) as f64
    }

    /// Cells seen so far.
    pub fn cells_seen(&self) -> u64 {
        self.n_seen
    }

    /// Whether the cell (azimuth index, depth index) was seen.
    pub fn is_seen(&self, i: usize, j: usize) -> bool {
        self.seen
            .get(j * self.az_cells + i)
            .copied()
            .unwrap_or(false)
    }

    /// Grid size: (azimuth cells, depth cells).
    pub fn dims(&self) -> (usize, usize) {
        (self.az_cells, self.depth_cells)
    }

    /// The net's point and unit outward normal at azimuth `az` and depth
    /// `z` (None where the net does not reach that depth).
    fn net_point(&self, az: f64, z: f64) -> Option<([f64; 3], [f64; 3])> {
        let r = self.net.net_radius_at(z, az);
        if r <= 0.0 {
            return None;
        }
        // The surface of revolution's slope dr/dz gives the normal's
        // vertical part: n ∝ (cos az, sin az, −dr/dz).
        let dz = 0.05;
        let (r0, r1) = (
            self.net.net_radius_at((z - dz).max(0.0), az),
            self.net.net_radius_at(z + dz, az),
        );
        let slope = if r0 > 0.0 && r1 > 0.0 {
            (r1 - r0) / (z + dz - (z - dz).max(0.0))
        } else {
            0.0
        };
        let (s, c) = az.sin_cos();
        let n = [c, s, -slope];
        let nn = (1.0 + slope * slope).sqrt();
        let ctr = self.net.center;
        Some((
            [ctr[0] + r * c, ctr[1] + r * s, z],
            [n[0] / nn, n[1] / nn, n[2] / nn],
        ))
    }

    /// Marks the cells the camera sees from `pose`; returns how many were
    /// new.
    pub fn observe(&mut self, pose: &CameraPose) -> u64 {
        let cam = self.cam.clone();
        let p = pose.position_ned_m;
        let ctr = self.net.center;
        let rho = (p[0] - ctr[0]).hypot(p[1] - ctr[1]);
        let range = cam.max_range_m;
        // Azimuths within range of the camera: |Δaz| ≤ asin(range / r) on
        // the smallest radius the net has near the camera's depth, or all.
        let r_min = (0..=8)
            .map(|k| {
                let z = p[2] - range + range * k as f64 / 4.0;
                self.net.rigid_radius_at(z.max(0.0))
            })
            .filter(|r| *r > 0.0)
            .fold(f64::INFINITY, f64::min);
        if !r_min.is_finite() || rho < 1e-9 {
            return 0;
        }
        let az0 = (p[1] - ctr[1]).atan2(p[0] - ctr[0]);
        let reach = if range < r_min {
            (range / r_min).asin() * 1.2 + TAU / self.az_cells as f64
        } else {
            std::f64::consts::PI
        };
        let n_az =
            ((reach / TAU * self.az_cells as f64).ceil() as i64).min(self.az_cells as i64 / 2);
        let i0 = (az0.rem_euclid(TAU) / TAU * self.az_cells as f64).floor() as i64;
        let j_lo = (((p[2] - range - self.top_m) / self.cell_m).floor() as i64).max(0);
        let j_hi = (((p[2] + range - self.top_m) / self.cell_m).ceil() as i64)
            .min(self.depth_cells as i64 - 1);
        let (tan_h, tan_v) = (
            (cam.horizontal_fov_deg / 2.0).to_radians().tan(),
            (cam.vertical_fov_deg / 2.0).to_radians().tan(),
        );
        let cos_inc = cam.max_incidence_deg.to_radians().cos();
        let mut new = 0;
        for di in -n_az..=n_az {
            let i = (i0 + di).rem_euclid(self.az_cells as i64) as usize;
            let az = self.az_of(i);
            for j in j_lo.max(0)..=j_hi {
                let j = j as usize;
                let k = j * self.az_cells + i;
                if self.seen[k] {
                    continue;
                }
                let point = match self.points[k] {
                    Some(p) => p,
                    None => {
                        let p = self.net_point(az, self.depth_of(j));
                        self.points[k] = Some(p);
                        p
                    }
                };
                let Some((q, n)) = point else {
                    continue;
                };
                let v = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
                let dist = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                if dist > range || dist < 1e-6 {
                    continue;
                }
                // A rectilinear (pinhole) camera: the image coordinates
                // y/x and z/x in the camera frame within tan(fov/2).
                let [xc, yc] = shared_types::frames::rotate_ned_to_body([v[0], v[1]], pose.yaw_rad);
                if xc <= 0.0 || (yc / xc).abs() > tan_h || (v[2] / xc).abs() > tan_v {
                    continue;
                }
                // The line of sight against the outward normal (seen from
                // outside: −v·n > 0).
                if -(v[0] * n[0] + v[1] * n[1] + v[2] * n[2]) / dist < cos_inc {
                    continue;
                }
                self.seen[k] = true;
                self.n_seen += 1;
                new += 1;
            }
        }
        new
    }

    /// The unseen regions, largest first.
    pub fn gaps(&self) -> Vec<CoverageGap> {
        let (na, nd) = (self.az_cells, self.depth_cells);
        let mut label = vec![usize::MAX; na * nd];
        let mut out: Vec<(usize, CoverageGap)> = Vec::new();
        let mut stack = Vec::new();
        for start in 0..na * nd {
            if self.seen[start] || label[start] != usize::MAX {
                continue;
            }
            let id = out.len();
            label[start] = id;
            stack.push(start);
            let (mut n, mut jlo, mut jhi) = (0usize, usize::MAX, 0usize);
            let mut az_cols = vec![false; na];
            while let Some(k) = stack.pop() {
                n += 1;
                let (i, j) = (k % na, k / na);
                jlo = jlo.min(j);
                jhi = jhi.max(j);
                az_cols[i] = true;
                let mut push = |kk: usize| {
                    if !self.seen[kk] && label[kk] == usize::MAX {
                        label[kk] = id;
                        stack.push(kk);
                    }
                };
                push(j * na + (i + 1) % na);
                push(j * na + (i + na - 1) % na);
                if j > 0 {
                    push(k - na);
                }
                if j + 1 < nd {
                    push(k + na);
                }
            }
            // The azimuth interval: the complement of the largest run of
            // columns the gap does not touch (it may wrap past 360°).
            let (from_i, len) = covered_arc(&az_cols);
            let cell = 360.0 / na as f64;
            out.push((
                n,
                CoverageGap {
                    azimuth_from_deg: from_i as f64 * cell,
                    azimuth_to_deg: (from_i + len) as f64 * cell,
                    depth_from_m: self.top_m + jlo as f64 * self.cell_m,
                    depth_to_m: self.top_m + (jhi + 1) as f64 * self.cell_m,
                    area_pct: 0.0,
                },
            ));
        }
        let total = (na * nd).max(1) as f64;
        out.sort_by_key(|g| std::cmp::Reverse(g.0));
        out.into_iter()
            .map(|(n, mut g)| {
                g.area_pct = 100.0 * n as f64 / total;
                g
            })
            .collect()
    }

    /// The summary for metrics.json.
    pub fn summary(&self) -> CoverageSummary {
        let gaps = self.gaps();
        CoverageSummary {
            coverage_pct: self.coverage_pct(),
            cells: self.seen.len() as u64,
            azimuth_cells: self.az_cells as u32,
            depth_cells: self.depth_cells as u32,
            depth_from_m: self.top_m,
            depth_to_m: self.top_m + self.depth_cells as f64 * self.cell_m,
            gap_count: gaps.len() as u64,
            gaps: gaps.into_iter().take(MAX_GAPS).collect(),
        }
    }

    /// The coverage map as an RGB image: azimuth 0–360° left to right,
    /// depth down; seen cells green, unseen dark red; each cell `sx` × `sy`
    /// px; grey lines every 30° and every metre (white every 5 m).
    pub fn image(&self, sx: u32, sy: u32) -> (u32, u32, Vec<u8>) {
        let (sx, sy) = (sx.max(1) as usize, sy.max(1) as usize);
        let (w, h) = (self.az_cells * sx, self.depth_cells * sy);
        let mut px = vec![0u8; w * h * 3];
        let az_step = ((30 * self.az_cells) / 360).max(1) * sx;
        for y in 0..h {
            let j = y / sy;
            // A line where the pixel row crosses a whole metre of depth.
            let depth = |y: usize| self.top_m + y as f64 / sy as f64 * self.cell_m;
            let metre = depth(y + 1).floor();
            let on_metre = y + 1 < h && metre > depth(y).floor();
            for x in 0..w {
                let i = x / sx;
                let rgb = if on_metre && (metre as i64) % 5 == 0 {
                    [235, 235, 235]
                } else if on_metre || x % az_step == 0 {
                    [150, 150, 150]
                } else if self.is_seen(i, j) {
                    [60, 170, 90]
                } else {
                    [120, 30, 30]
                };
                let o = (y * w + x) * 3;
                px[o..o + 3].copy_from_slice(&rgb);
            }
        }
        (w as u32, h as u32, px)
    }
}

/// The start and length of the shortest circular interval of `cols` that
/// holds every true column.
fn covered_arc(cols: &[bool]) -> (usize, usize) {
    let n = cols.len();
    if cols.iter().all(|c| *c) {
        return (0, n);
    }
    // Largest circular run of false.
    let (mut best_start, mut best_len) = (0, 0);
    let mut k = 0;
    while k < 2 * n {
        if !cols[k % n] {
            let s = k;
            while k < 2 * n && !cols[k % n] && k - s < n {
                k += 1;
            }
            if k - s > best_len {
                best_len = k - s;
                best_start = s;
            }
        } else {
            k += 1;
        }
    }
    ((best_start + best_len) % n, n - best_len)
}

#[cfg(test)]
mod tests {
    use super::*;
    use netinspect_config::Config;

    fn pen50() -> (Config, Coverage) {
        let c = Config::for_scenario("pen50", &["environment.current_ned_mps=[0.0, 0.0]".into()])
            .unwrap();
        let cov = Coverage::new(Structure::from_config(&c), &c.camera);
        (c, cov)
    }

    /// A lap at `depth` and `d` m from the net, facing it, every 0.5°.
    fn lap(cov: &mut Coverage, c: &Config, depth: f64, d: f64, from_deg: f64, to_deg: f64) {
        let ctr = c.scene.true_cage_center_ned_m();
        let r = c.scene.net_equator_radius_m + d;
        let mut a = from_deg;
        while a <= to_deg {
            let az = a.to_radians();
            cov.observe(&CameraPose {
                position_ned_m: [ctr[0] + r * az.cos(), ctr[1] + r * az.sin(), depth],
                yaw_rad: az + std::f64::consts::PI,
            });
            a += 0.5;
        }
    }

    #[test]
    fn one_lap_covers_its_footprint_band() {
        let (c, mut cov) = pen50();
        assert_eq!(cov.dims(), (360, 60));
        lap(&mut cov, &c, 5.0, 1.5, 0.0, 360.0);
        // 1.5 m · tan 32° = 0.94 m above and below 5 m: the cells centred
        // within 4.06–5.94 m, 8 of 60 rows.
        let rows: Vec<usize> = (0..60)
            .filter(|j| (0..360).all(|i| cov.is_seen(i, *j)))
            .collect();
        assert_eq!(rows, (16..24).collect::<Vec<_>>(), "{rows:?}");
        assert!(
            (cov.coverage_pct() - 100.0 * 8.0 / 60.0).abs() < 0.5,
            "{}",
            cov.coverage_pct()
        );
        // Two gaps: above and below the band, each all the way round.
        let g = cov.gaps();
        assert_eq!(g.len(), 2, "{g:?}");
        assert!((g[0].depth_from_m - 6.0).abs() < 1e-9 && (g[0].depth_to_m - 15.0).abs() < 1e-9);
        assert!((g[0].azimuth_to_deg - g[0].azimuth_from_deg - 360.0).abs() < 1e-9);
        assert!((g[1].depth_to_m - 4.0).abs() < 1e-9);
    }

    #[test]
    fn the_planned_depths_cover_the_band_and_a_half_lap_leaves_a_gap() {
        let (c, mut cov) = pen50();
        let depths = c.camera.plan_depths(2.0, 14.0, 1.5);
        for z in &depths {
            lap(&mut cov, &c, *z, 1.5, 0.0, 360.0);
        }
        // Seen: 1.06–14.94 m of the 0–15 m wall, i.e. the rows 4..60
        // (centres 1.125–14.875), 56 of 60: the top metre is not seen from
        // 2 m.
        assert!(
            (cov.coverage_pct() - 100.0 * 56.0 / 60.0).abs() < 0.5,
            "{}",
            cov.coverage_pct()
        );
        // A last lap over half the circumference leaves the other half of
        // its band open.
        let (_, mut half) = pen50();
        for z in &depths[..depths.len() - 1] {
            lap(&mut half, &c, *z, 1.5, 0.0, 360.0);
        }
        lap(&mut half, &c, 14.0, 1.5, 0.0, 180.0);
        let g = half.gaps();
        let side = g
            .iter()
            .find(|g| g.depth_from_m > 12.0 && g.azimuth_to_deg - g.azimuth_from_deg < 200.0)
            .unwrap_or_else(|| panic!("no gap on the unswept half: {g:?}"));
        assert!(
            side.azimuth_from_deg > 170.0 && side.azimuth_to_deg < 370.0,
            "{side:?}"
        );
        // Too far away (4 m > 3 m of range): nothing seen; facing away:
        // nothing.
        let (_, mut far) = pen50();
        lap(&mut far, &c, 5.0, 4.0, 0.0, 360.0);
        assert_eq!(far.cells_seen(), 0);
        let ctr = c.scene.true_cage_center_ned_m();
        far.observe(&CameraPose {
            position_ned_m: [ctr[0] + 26.5, ctr[1], 5.0],
            yaw_rad: 0.0,
        });
        assert_eq!(far.cells_seen(), 0);
    }

    #[test]
    fn cached_net_points_see_what_fresh_ones_see() {
        let (c, mut cached) = pen50();
        let (_, mut fresh) = pen50();
        let ctr = c.scene.true_cage_center_ned_m();
        for (k, (depth, d)) in [(5.0, 1.5), (6.0, 2.5), (5.5, 1.0)].into_iter().enumerate() {
            let r = c.scene.net_equator_radius_m + d;
            for step in 0..200 {
                let az = (k as f64 * 7.0 + step as f64 * 0.9).to_radians();
                let pose = CameraPose {
                    position_ned_m: [ctr[0] + r * az.cos(), ctr[1] + r * az.sin(), depth],
                    yaw_rad: az + std::f64::consts::PI + 0.2 * (step as f64 * 0.1).sin(),
                };
                fresh.points.iter_mut().for_each(|p| *p = None);
                assert_eq!(cached.observe(&pose), fresh.observe(&pose));
            }
        }
        assert_eq!(cached.seen, fresh.seen);
        assert!(cached.cells_seen() > 0);
    }

    #[test]
    fn covered_arc_wraps() {
        let mut cols = vec![false; 10];
        cols[9] = true;
        cols[0] = true;
        cols[1] = true;
        assert_eq!(covered_arc(&cols), (9, 3));
        assert_eq!(covered_arc(&[true; 4]), (0, 4));
    }
}
