//! netinspect-world: what is in the water, where and when (ARCHITECTURE.md
//! §13). Pure, seeded and time-parameterised: the pen's structure and its
//! deformation in current, the net's texture, fish, the vehicle's tether and
//! the volume clutter. The sonar simulator (`netinspect-sonar`) asks it
//! where things are and how they are shaped; how they sound is the
//! simulator's business.
//!
//! Everything is off at `clutter.level = "none"` and the `[pen]` defaults:
//! the world is then the thesis's scene, exactly.

pub mod fish;
pub mod rng;
pub mod structure;
pub mod tether;
pub mod volume;

pub use fish::{Fish, FishState};
pub use rng::Rng;
pub use structure::{Collar, NetGeom, NetHit, RigidRay, Structure};
pub use tether::Tether;
pub use volume::{Scatterer, Volume};

use netinspect_config::Config;

/// The whole simulated scene.
#[derive(Debug, Clone)]
pub struct World {
    /// Posts, net, collar.
    pub structure: Structure,
    /// Fish.
    pub fish: Fish,
    /// The tether (None: not modelled).
    pub tether: Option<Tether>,
    /// Particles and bubbles.
    pub volume: Volume,
}

impl World {
    /// The world of a configuration.
    pub fn from_config(cfg: &Config) -> World {
        let structure = Structure::from_config(cfg);
        let fish = Fish::from_config(cfg, &structure);
        let p = cfg.clutter.params();
        let cl = &cfg.clutter;
        let tether = (p.tether_length_m > 0.0).then(|| {
            let mut rng = Rng::new(cfg.mission.seed, 0x7465_7468); // "teth"
            Tether {
                length_m: p.tether_length_m,
                diameter_m: cl.tether_diameter_m,
                sqrt_refl: cl.tether_reflectivity.sqrt(),
                meander_m: cl.tether_meander_m,
                phase: rng.range(0.0, std::f64::consts::TAU),
            }
        });
        World {
            structure,
            fish,
            tether,
            volume: Volume {
                particles_per_m3: p.particles_per_m3,
                particle_range_m: cl.particle_range_m,
                particle_amplitude: cl.particle_amplitude,
                bubbles_per_m3: p.bubbles_per_m3,
                bubble_layer_m: p.bubble_layer_m,
                bubble_amplitude: cl.bubble_amplitude,
            },
        }
    }
}

#[cfg(test)]
mod tests;
