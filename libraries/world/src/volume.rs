//! Volume clutter: suspended particles in the near range and bubbles in a
//! layer below the surface, point scatterers drawn afresh at every ping
//! (they drift and the sonar's resolution cells never see the same ones
//! twice), seeded by the ping number.

use crate::rng::Rng;

/// One point scatterer in the sonar's fan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scatterer {
    /// Range from the sonar, m.
    pub range_m: f64,
    /// Azimuth relative to the sonar's axis, rad (positive starboard).
    pub azimuth_rad: f64,
    /// Echo amplitude at 1 m (0 dB = a unit reflector at 1 m).
    pub amplitude_1m: f64,
}

/// Densities of the volume clutter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Volume {
    /// Particles per m³, out to `particle_range_m`.
    pub particles_per_m3: f64,
    /// Particle range, m.
    pub particle_range_m: f64,
    /// Mean particle amplitude at 1 m.
    pub particle_amplitude: f64,
    /// Bubbles per m³ above `bubble_layer_m`.
    pub bubbles_per_m3: f64,
    /// Bubble layer thickness, m.
    pub bubble_layer_m: f64,
    /// Mean bubble amplitude at 1 m.
    pub bubble_amplitude: f64,
}

impl Volume {
    /// Nothing to draw.
    pub fn is_empty(&self) -> bool {
        let particles = self.particles_per_m3 > 0.0 && self.particle_amplitude > 0.0;
        let bubbles =
            self.bubbles_per_m3 > 0.0 && self.bubble_layer_m > 0.0 && self.bubble_amplitude > 0.0;
        !(particles || bubbles)
    }

    /// The scatterers of one ping of a sonar at depth `depth_m` with the
    /// given fan, into `out`.
    #[allow(clippy::too_many_arguments)]
    pub fn draw(
        &self,
        depth_m: f64,
        hfov_rad: f64,
        vfov_rad: f64,
        range_max_m: f64,
        seed: u64,
        ping_seq: u64,
        out: &mut Vec<Scatterer>,
    ) {
        out.clear();
        let mut rng = Rng::new(seed, ping_seq ^ 0x766F_6C75_6D65_0000); // "volume"
        let se = (vfov_rad / 2.0).sin();
        // Fan volume out to r: r³/3 · hfov · 2 sin(vfov/2).
        let fan = |r: f64| r * r * r / 3.0 * hfov_rad * 2.0 * se;
        let sample = |rng: &mut Rng, r_max: f64| {
            let r = r_max * rng.uniform_open0().cbrt();
            let az = rng.range(-hfov_rad / 2.0, hfov_rad / 2.0);
            let s = rng.range(-se, se); // sin(elevation), uniform in the aperture
            (r, az, s)
        };
        if self.particles_per_m3 > 0.0 && self.particle_amplitude > 0.0 {
            let rp = self.particle_range_m.min(range_max_m);
            let n = rng.poisson(self.particles_per_m3 * fan(rp));
            for _ in 0..n {
                let (r, az, _) = sample(&mut rng, rp);
                let a = self.particle_amplitude * rng.exp1().sqrt();
                if r > 0.2 {
                    out.push(Scatterer {
                        range_m: r,
                        azimuth_rad: az,
                        amplitude_1m: a,
                    });
                }
            }
        }
        if self.bubbles_per_m3 > 0.0 && self.bubble_layer_m > 0.0 && self.bubble_amplitude > 0.0 {
            // The highest point of the fan is depth − r_max sin(vfov/2).
            if depth_m - range_max_m * se < self.bubble_layer_m {
                let n = rng.poisson(self.bubbles_per_m3 * fan(range_max_m));
                for _ in 0..n {
                    let (r, az, s) = sample(&mut rng, range_max_m);
                    let z = depth_m + r * s;
                    let a = self.bubble_amplitude * rng.exp1().sqrt();
                    if z < self.bubble_layer_m && z > 0.0 && r > 0.2 {
                        out.push(Scatterer {
                            range_m: r,
                            azimuth_rad: az,
                            amplitude_1m: a,
                        });
                    }
                }
            }
        }
    }
}
