//! `[pen]` and `[clutter]`: the simulated sea beyond the thesis's clean
//! scene (issue 15; ARCHITECTURE.md §13). Everything here is off by default,
//! so T1–T9 render exactly the thesis's world.

use crate::{ClutterLevel, NetShape};
use serde::{Deserialize, Serialize};

/// The pen as it is: the net's shape, its mesh texture and fouling, its
/// deformation in current, and the floating collar.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PenConfig {
    /// "spheroid" (the thesis's net, `scene.net_*`) or "cylinder_cone".
    pub net_shape: NetShape,
    /// cylinder_cone: depth of the vertical wall's bottom, m (the wall's
    /// radius is `scene.net_equator_radius_m`).
    pub wall_depth_m: f64,
    /// cylinder_cone: height of the bottom cone below the wall, m.
    pub cone_depth_m: f64,
    /// Mesh cell of the net texture, m; 0 = a smooth net (the thesis).
    pub mesh_size_m: f64,
    /// 0 = every mesh cell echoes alike, 1 = the echo is fully carried by
    /// discrete knots of random strength (frozen to the net, not per ping).
    pub mesh_contrast: f64,
    /// Share of the net area covered by biofouling patches (0–1).
    pub fouling_share: f64,
    /// Reflectivity multiplier inside a fouling patch.
    pub fouling_gain: f64,
    /// Size of the fouling patches (lattice spacing of the patch field), m.
    pub fouling_patch_m: f64,
    /// Downstream displacement of the net's bottom per (current speed)², m
    /// per (m/s)²; the displacement grows linearly from the net's top.
    pub drift_m_per_mps2: f64,
    /// Relative shortening of the net's height per (current speed)², per
    /// (m/s)² (the bottom lifts); capped at 0.6.
    pub lift_per_mps2: f64,
    /// Diameter of the floating collar's pipe, m; 0 = no collar.
    pub collar_pipe_diameter_m: f64,
    /// The collar's radius beyond the outermost of posts and net, m.
    pub collar_offset_m: f64,
    /// Depth of the pipe's axis, m.
    pub collar_depth_m: f64,
    /// Collar reflectivity (0–1).
    pub collar_reflectivity: f64,
    /// A stretch of net that returns weakly (issue 36: older netting, a
    /// clean panel among fouled ones, a flatter incidence): compass
    /// bearings from the pen's centre, from → to clockwise, degrees;
    /// equal = none.
    pub dim_azimuth_deg: [f64; 2],
    /// ... between these depths, m (to <= from: at every depth).
    pub dim_depth_m: [f64; 2],
    /// ... this much dimmer, dB of echo power.
    pub dim_db: f64,
    /// Share of the net torn away (issue 36: holes): square patches of
    /// `hole_size_m` that return nothing, at random places frozen to the
    /// net (0–1).
    pub hole_share: f64,
    /// Side of a hole, m.
    pub hole_size_m: f64,
}

impl Default for PenConfig {
    fn default() -> Self {
        PenConfig {
            net_shape: NetShape::Spheroid,
            wall_depth_m: 15.0,
            cone_depth_m: 5.0,
            mesh_size_m: 0.0,
            mesh_contrast: 0.0,
            fouling_share: 0.0,
            fouling_gain: 4.0,
            fouling_patch_m: 1.5,
            drift_m_per_mps2: 0.0,
            lift_per_mps2: 0.0,
            collar_pipe_diameter_m: 0.0,
            collar_offset_m: 0.5,
            collar_depth_m: 0.15,
            collar_reflectivity: 0.8,
            dim_azimuth_deg: [0.0, 0.0],
            dim_depth_m: [0.0, 0.0],
            dim_db: 0.0,
            hole_share: 0.0,
            hole_size_m: 1.0,
        }
    }
}

/// What else is in the water. `level` selects the densities; each density
/// key set to −1 (the default) takes the level's value, any other value
/// overrides it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ClutterConfig {
    /// "none", "typical" or "heavy".
    pub level: ClutterLevel,
    /// Fish schools inside the pen per 1000 m³ of pen volume (−1 = level).
    pub fish_schools_per_1000m3: f64,
    /// Fish per school (−1 = level).
    pub fish_per_school: i64,
    /// Solitary fish outside the net per 100 m of net circumference, swimming
    /// 0.3–3.5 m off the net (between the vehicle and the net) (−1 = level).
    pub fish_outside_per_100m: f64,
    /// Suspended particles in the near range, per m³ (−1 = level).
    pub particles_per_m3: f64,
    /// Bubbles in the near-surface layer, per m³ (−1 = level).
    pub bubbles_per_m3: f64,
    /// Thickness of the near-surface bubble layer, m (−1 = level).
    pub bubble_layer_m: f64,
    /// Length of the tether modelled behind the vehicle, m; 0 = none (−1 = level).
    pub tether_length_m: f64,
    /// Radius of a school around its centre, m.
    pub school_radius_m: f64,
    /// Fish length range, m (salmon 0.5–0.8 m).
    pub fish_length_m: [f64; 2],
    /// Fish reflectivity range (the net's is `scene.net_reflectivity`).
    pub fish_reflectivity: [f64; 2],
    /// Fish swimming speed range, m/s.
    pub fish_speed_mps: [f64; 2],
    /// Particles are drawn out to this range, m.
    pub particle_range_m: f64,
    /// Mean echo amplitude of a particle at 1 m (0 dB = a unit reflector at 1 m).
    pub particle_amplitude: f64,
    /// Mean echo amplitude of a bubble at 1 m.
    pub bubble_amplitude: f64,
    /// Tether diameter, m.
    pub tether_diameter_m: f64,
    /// Tether reflectivity (0–1).
    pub tether_reflectivity: f64,
    /// Lateral amplitude of the tether's slow meander at its far end, m.
    pub tether_meander_m: f64,
}

impl Default for ClutterConfig {
    fn default() -> Self {
        ClutterConfig {
            level: ClutterLevel::None,
            fish_schools_per_1000m3: -1.0,
            fish_per_school: -1,
            fish_outside_per_100m: -1.0,
            particles_per_m3: -1.0,
            bubbles_per_m3: -1.0,
            bubble_layer_m: -1.0,
            tether_length_m: -1.0,
            school_radius_m: 1.5,
            fish_length_m: [0.5, 0.8],
            fish_reflectivity: [0.3, 0.9],
            fish_speed_mps: [0.3, 0.7],
            particle_range_m: 5.0,
            particle_amplitude: 0.02,
            bubble_amplitude: 0.01,
            tether_diameter_m: 0.012,
            tether_reflectivity: 0.8,
            tether_meander_m: 1.5,
        }
    }
}

/// The densities a level selects (see `config/default.toml`, `[clutter]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutterParams {
    /// Schools per 1000 m³ of pen.
    pub fish_schools_per_1000m3: f64,
    /// Fish per school.
    pub fish_per_school: u32,
    /// Fish outside per 100 m of net.
    pub fish_outside_per_100m: f64,
    /// Particles per m³.
    pub particles_per_m3: f64,
    /// Bubbles per m³.
    pub bubbles_per_m3: f64,
    /// Bubble layer thickness, m.
    pub bubble_layer_m: f64,
    /// Tether length, m (0 = none).
    pub tether_length_m: f64,
}

impl ClutterLevel {
    /// The preset densities of the level.
    pub fn preset(self) -> ClutterParams {
        match self {
            ClutterLevel::None => ClutterParams {
                fish_schools_per_1000m3: 0.0,
                fish_per_school: 0,
                fish_outside_per_100m: 0.0,
                particles_per_m3: 0.0,
                bubbles_per_m3: 0.0,
                bubble_layer_m: 0.0,
                tether_length_m: 0.0,
            },
            ClutterLevel::Typical => ClutterParams {
                fish_schools_per_1000m3: 7.0,
                fish_per_school: 6,
                fish_outside_per_100m: 70.0,
                particles_per_m3: 1.0,
                bubbles_per_m3: 2.0,
                bubble_layer_m: 0.5,
                tether_length_m: 15.0,
            },
            ClutterLevel::Heavy => ClutterParams {
                fish_schools_per_1000m3: 18.0,
                fish_per_school: 12,
                fish_outside_per_100m: 250.0,
                particles_per_m3: 4.0,
                bubbles_per_m3: 8.0,
                bubble_layer_m: 1.2,
                tether_length_m: 25.0,
            },
        }
    }
}

impl ClutterConfig {
    /// The densities in use: the level's preset, overridden by every key
    /// not left at −1.
    pub fn params(&self) -> ClutterParams {
        let p = self.level.preset();
        let pick = |v: f64, d: f64| if v < 0.0 { d } else { v };
        ClutterParams {
            fish_schools_per_1000m3: pick(self.fish_schools_per_1000m3, p.fish_schools_per_1000m3),
            fish_per_school: u32::try_from(self.fish_per_school).unwrap_or(p.fish_per_school),
            fish_outside_per_100m: pick(self.fish_outside_per_100m, p.fish_outside_per_100m),
            particles_per_m3: pick(self.particles_per_m3, p.particles_per_m3),
            bubbles_per_m3: pick(self.bubbles_per_m3, p.bubbles_per_m3),
            bubble_layer_m: pick(self.bubble_layer_m, p.bubble_layer_m),
            tether_length_m: pick(self.tether_length_m, p.tether_length_m),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_replace_the_level_preset() {
        let mut c = ClutterConfig {
            level: ClutterLevel::Typical,
            ..ClutterConfig::default()
        };
        assert_eq!(c.params(), ClutterLevel::Typical.preset());
        c.fish_per_school = 0;
        c.tether_length_m = 3.0;
        let p = c.params();
        assert_eq!(p.fish_per_school, 0);
        assert_eq!(p.tether_length_m, 3.0);
        assert_eq!(p.particles_per_m3, 1.0);
        assert_eq!(
            ClutterConfig::default().params(),
            ClutterLevel::None.preset()
        );
    }
}
