//! netinspect-sonar: forward-looking multibeam sonar simulator of the net-cage
//! scene (thesis Sections 4.1–4.2, 6.1.1; ARCHITECTURE.md §2, the sonar process).
//!
//! A point-scattering model in the spirit of the NPS multibeam plugin of
//! Choi et al. (2021):
//!
//! * every beam (azimuth `b`, uniform from −HFOV/2 at beam 0 (port) to +HFOV/2
//!   at the last beam (starboard)) is sampled by `rays_per_beam` rays spread
//!   uniformly over the vertical aperture;
//! * every ray is intersected with analytic primitives: the vertical
//!   cylinders of the posts (z in [0, post_height]), the net spheroid, the water
//!   surface z = 0 and an optional flat seabed. Posts, surface and seabed are
//!   opaque (they end the ray: posts shadow what is behind them). The net is a
//!   permeable mesh: a ray crossing it leaves a weak echo at the near surface
//!   *and* at the far surface, and its amplitude is multiplied by
//!   `scene.net_transmission` at every crossing, so far posts are seen through
//!   the net, dimmer;
//! * echo amplitude per hit = ξ · √ρ · cos(incidence) · e^{−2αr} / r / √rays,
//!   where ξ is a unit complex Gaussian (speckle, Rayleigh magnitude), ρ the
//!   reflectivity, α the absorption, and 1/r the two-way spherical spreading of
//!   an extended target filling the ray footprint (intensity ∝ r²/r⁴). The
//!   source level is normalised so that a unit reflector at 1 m, normal
//!   incidence, has amplitude 1 (0 dB);
//! * every echo is deposited coherently into a complex (beam, bin) field with a
//!   Gaussian band-limited pulse along range (`pulse_sigma_bins`, Δr = c/2B =
//!   one bin) and a sinc beam pattern across beams: main lobe plus side lobes of
//!   relative amplitude `beam_coupling` (the arcs around bright posts);
//! * surface multipath: each direct hit gets a ghost via the mirror image of the
//!   sonar in the surface (at the longer path's range, weighted by the surface
//!   reflectivity and the vertical beam pattern), and the sonar–surface–sonar
//!   reverberation makes lines of constant range at multiples of the depth;
//! * complex Gaussian background noise (rms `noise_level`) is added per cell,
//!   the magnitude is log-compressed to 8 bits: grey = 255 · (1 + (20 log10 A +
//!   gain_db + tvg(r)) / dynamic_range_db), clamped, where tvg(r) =
//!   `tvg_slope_db_per_m` · (r − range_max / 2) is a time-varied gain off
//!   the echo's loss (0 by default; the gain of a 4-cell chunk is its first
//!   cell's bin, exact when n_beams is a multiple of 4).
//!
//! Bin `i` has range `i · range_step_m` (`range_start_m` = 0), with
//! `range_step_m = range_max_m / n_bins`.
//!
//! The per-cell loops use no transcendental functions (only one `exp` per ray
//! hit, for absorption): speckle and noise come from a
//! table of complex Gaussians indexed by a seeded xoshiro256++ generator, the
//! log compression is a table indexed by the high bits of the f32 power.

pub mod debug_view;
pub mod logs;

pub mod oculus;
pub mod oculus_emu;
pub mod process;
pub mod replay;
pub mod sensor_faults;

use netinspect_config::Config;
use netinspect_world::{FishState, Rng, Scatterer, World};
use shared_types::frames::Mount;
use shared_types::{SonarFrame, MAX_BEAMS, MAX_BINS};

/// Producer name written into every frame.
pub const PRODUCER_NAME: &str = "netinspect-sim";

/// Errors of the simulator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SonarError {
    /// The configuration cannot be simulated.
    #[error("sonar simulator config: {0}")]
    Config(String),
    /// A pose component is NaN or infinite.
    #[error("sonar pose is not finite: position {position:?}, yaw {yaw}")]
    NonFinitePose {
        /// Vehicle position, NED, m.
        position: [f64; 3],
        /// Vehicle yaw, rad.
        yaw: f64,
    },
    /// The sonar is above the water surface.
    #[error("sonar is above the water surface: depth z = {z_m} m < 0")]
    AboveSurface {
        /// Depth of the sonar, m.
        z_m: f64,
    },
    /// The sonar is inside the net cage (or inside a post).
    #[error(
        "sonar is inside the net cage: horizontal distance {distance_m:.3} m from the cage centre \
         < {limit_m:.3} m at depth {z_m:.3} m"
    )]
    InsideCage {
        /// Horizontal distance from the cage centre, m.
        distance_m: f64,
        /// Smallest allowed distance, m.
        limit_m: f64,
        /// Depth of the sonar, m.
        z_m: f64,
    },
}

/// Pose of the VEHICLE ({B}) at ping time; the simulator applies the mount
/// offset of the sonar.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SonarPose {
    /// Position of {B} in {U}, NED, m.
    pub position_ned_m: [f64; 3],
    /// Yaw of {B}, rad (roll and pitch are zero).
    pub yaw_rad: f64,
}

/// What else a ping depends on besides the pose: the instant (fish swim,
/// the tether meanders) and the vehicle's velocity through the water (the
/// tether streams with it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PingContext {
    /// Ping instant, s since the mission's start.
    pub time_s: f64,
    /// Vehicle velocity relative to the water in {B}, m/s.
    pub velocity_rel_water_body_mps: [f64; 3],
    /// Render the pen's structure (posts, net, collar); false renders only
    /// what else is in the water (fish, tether, particles): a frame with no
    /// cage in view.
    pub structure: bool,
}

impl Default for PingContext {
    fn default() -> Self {
        PingContext {
            time_s: 0.0,
            velocity_rel_water_body_mps: [0.0; 3],
            structure: true,
        }
    }
}

/// What one render did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RenderStats {
    /// Rays traced.
    pub rays: u32,
    /// Ray hits on posts.
    pub post_hits: u32,
    /// Ray crossings of the net surface within range.
    pub net_hits: u32,
    /// Ray hits on the water surface within range.
    pub surface_hits: u32,
    /// Ray hits on the seabed within range.
    pub seabed_hits: u32,
    /// Deposits that used the wide (side-lobe) beam kernel.
    pub sidelobe_deposits: u32,
    /// Ray hits on fish (their shadows).
    pub fish_ray_hits: u32,
    /// Fish echoes deposited (fish in view, summed over beams).
    pub fish_echoes: u32,
    /// Distinct fish with an echo in this frame.
    pub fish_in_view: u32,
    /// Of those, fish outside the net (between an outside vehicle and the net).
    pub fish_outside_in_view: u32,
    /// Tether echoes deposited (beams).
    pub tether_echoes: u32,
    /// Collar echoes deposited (beams).
    pub collar_echoes: u32,
    /// Particles and bubbles deposited.
    pub volume_scatterers: u32,
    /// Largest echo amplitude of a hit (linear, before speckle).
    pub max_echo_amplitude: f32,
}

/// Stack of the thread that draws a ping's speckle ahead, bytes.
const SPECKLE_THREAD_STACK_BYTES: usize = 64 * 1024;

/// Number of complex Gaussians in the speckle / noise table (16-bit index).
const GAUSS_TABLE_LEN: usize = 1 << 16;
/// Sub-positions of each ray inside its cell of the vertical aperture; a ray
/// takes a random one per ping (stratified jitter: no discrete ray arcs).
const RAY_SUBS: usize = 16;
/// Sub-bin phases of the pulse table.
const PULSE_PHASES: usize = 32;
/// Half-width of the main-lobe beam kernel, beams.
const MAIN_LOBE_HALF: usize = 4;
/// Half-width of the side-lobe beam kernel, beams (ASSUMPTION: side lobes over
/// ±12 % of the fan, the visible length of the arcs around a bright post).
const SIDE_LOBE_HALF: usize = 64;
/// Beams from the peak to the first null of the beam pattern (ASSUMPTION).
const BEAM_NULL_BEAMS: f64 = 4.0;
/// A hit whose side lobes would stay below this fraction of the noise rms uses
/// the main-lobe kernel only (saves time, invisible in the image).
const SIDELOBE_CUTOFF: f32 = 0.25;
/// Ghosts / reverberation below this fraction of the noise rms are skipped
/// (invisible under the speckle).
const GHOST_CUTOFF: f32 = 0.3;

/// Draws by which a stream is read ahead of its use ([`Ahead`]).
const DRAWS_AHEAD: usize = 16;

/// A random stream read [`DRAWS_AHEAD`] draws ahead of its use, the
/// Gaussian table's entry of each draw prefetched as it is drawn (issue 35:
/// the table, 512 KiB, is out of the cache by each ping, and the load of its
/// entry was half the ray tracing's time). The draws come in the stream's
/// order, so they are the same draws, and the frame the same bytes.
struct Ahead<'a> {
    rng: Rng,
    ring: [u64; DRAWS_AHEAD],
    head: usize,
    table: &'a [[f32; 2]],
}

impl<'a> Ahead<'a> {
    fn new(mut rng: Rng, table: &'a [[f32; 2]]) -> Self {
        let mut ring = [0u64; DRAWS_AHEAD];
        for r in &mut ring {
            *r = rng.next_u64();
            prefetch(table, *r);
        }
        Ahead {
            rng,
            ring,
            head: 0,
            table,
        }
    }

    /// The stream's next draw.
    #[inline(always)]
    fn next_u64(&mut self) -> u64 {
        let v = self.ring[self.head];
        let n = self.rng.next_u64();
        prefetch(self.table, n);
        self.ring[self.head] = n;
        self.head = (self.head + 1) % DRAWS_AHEAD;
        v
    }

    /// The table's complex Gaussian of the next draw (its top 16 bits).
    #[inline(always)]
    fn gauss(&mut self) -> [f32; 2] {
        let i = (self.next_u64() >> 48) as usize;
        self.table[i]
    }
}

/// Asks the CPU to bring the table's entry of draw `r` (its top 16 bits)
/// into the cache; no effect on any value (nothing on other CPUs).
#[inline(always)]
fn prefetch(table: &[[f32; 2]], r: u64) {
    #[cfg(target_arch = "x86_64")]
    if let Some(e) = table.get((r >> 48) as usize) {
        // SAFETY: a prefetch reads nothing the program sees and cannot
        // fault; the address is of a live element.
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                (e as *const [f32; 2]).cast(),
            );
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (table, r);
}

/// What the speckle, the gain and the log compression of a cell read.
struct Speckle<'a> {
    nrms: f32,
    n_beams: usize,
    gain_sq: f32,
    tvg_power: &'a [f32],
    lut: &'a [u8],
}

impl Speckle<'_> {
    /// The power gain of the cell at `i` (range-major: bin i / n_beams).
    #[inline]
    fn gain(&self, i: usize) -> f32 {
        match self.tvg_power.get(i / self.n_beams) {
            Some(t) => self.gain_sq * t,
            None => self.gain_sq,
        }
    }

    /// The grey of a cell of field `re`, `im`, power gain `g2` and unit
    /// normal pair `g`.
    #[inline]
    fn cell(&self, re: f32, im: f32, g2: f32, g: [f32; 2]) -> u8 {
        let re = re + self.nrms * g[0];
        let im = im + self.nrms * g[1];
        let p = (re * re + im * im) * g2;
        self.lut[(p.to_bits() >> 16) as usize]
    }

    /// Four-cell groups from cell `i0` on, with each cell's unit normal
    /// pair `g` (drawn ahead, [`SpeckleDraws`]) and the gain of the group's
    /// first cell.
    fn groups(&self, i0: usize, re: &[f32], im: &[f32], out: &mut [u8], g: &[[f32; 2]]) {
        for (k, (((r4, i4), o4), g4)) in re
            .chunks_exact(4)
            .zip(im.chunks_exact(4))
            .zip(out.chunks_exact_mut(4))
            .zip(g.chunks_exact(4))
            .enumerate()
        {
            let g2 = self.gain(i0 + 4 * k);
            for m in 0..4 {
                o4[m] = self.cell(r4[m], i4[m], g2, g4[m]);
            }
        }
    }
}

/// The speckle's unit normal pairs of one ping, one per cell: a function of
/// the seed and the ping number only (their own random stream, drawn in
/// order: one draw per four cells, its four 16-bit quarters indexing the
/// Gaussian table, then one draw per cell of the remainder). So they can be
/// drawn before the ping, off its critical path ([`Simulator::prepare_speckle`],
/// issue 35), and the frame is the same bytes as when drawn at the ping.
#[derive(Debug, Default)]
struct SpeckleDraws {
    /// The (seed, ping) they were drawn for.
    key: Option<(u64, u64)>,
    /// Per cell, range-major.
    g: Vec<[f32; 2]>,
}

impl SpeckleDraws {
    /// Draws the pairs of `(seed, ping_seq)` for `n` cells.
    fn draw(&mut self, seed: u64, ping_seq: u64, n: usize, gauss: &[[f32; 2]]) {
        if self.key == Some((seed, ping_seq)) && self.g.len() == n {
            return;
        }
        let mut rng = Rng::new(seed, ping_seq ^ 0x8000_0000_0000_0000);
        let groups = n / 4;
        // Written in place (pushed one by one, the capacity check was
        // half the draw's time).
        self.g.resize(n, [0.0; 2]);
        let (g4, rest) = self.g.split_at_mut(4 * groups);
        for four in g4.chunks_exact_mut(4) {
            let r = rng.next_u64();
            for (m, g) in four.iter_mut().enumerate() {
                *g = gauss[((r >> (16 * m)) & 0xFFFF) as usize];
            }
        }
        for g in rest {
            *g = gauss[(rng.next_u64() >> 48) as usize];
        }
        self.key = Some((seed, ping_seq));
    }
}

/// Issue 36's looks beyond the default render: background noise correlated
/// over `corr` cells (range, beams; a normalised moving average of white
/// complex noise) and patchy volume reverberation (a log-normal amplitude
/// field, bilinear over a grid of `patch` cells, times complex noise).
#[derive(Debug)]
struct LookNoise {
    n_beams: usize,
    n_bins: usize,
    /// Moving-average window along range (bins) and across beams.
    corr: [usize; 2],
    reverb_level: f32,
    /// Grid cell of the reverberation's patches: bins, beams.
    patch: [f64; 2],
    patchiness: f64,
    wr: Vec<f32>,
    wi: Vec<f32>,
    tmp: Vec<f32>,
    amp: Vec<f32>,
}

impl LookNoise {
    /// The look of `sonar`, or None when it has none of these effects.
    fn of(
        sonar: &netinspect_config::SonarConfig,
        n_beams: usize,
        n_bins: usize,
    ) -> Option<LookNoise> {
        let win = |c: f64| (c.round().max(1.0)) as usize;
        let corr = [win(sonar.noise_corr_bins), win(sonar.noise_corr_beams)];
        let reverb = sonar.volume_reverb_level;
        if corr == [1, 1] && reverb <= 0.0 {
            return None;
        }
        let step = sonar.range_max_m / n_bins.max(1) as f64;
        let beam_rad = sonar.horizontal_fov_deg.to_radians() / n_beams.max(1) as f64;
        let patch_m = sonar.volume_reverb_patch_m;
        Some(LookNoise {
            n_beams,
            n_bins,
            corr,
            reverb_level: reverb as f32,
            patch: [
                (patch_m / step).max(1.0),
                (patch_m / (0.5 * sonar.range_max_m * beam_rad)).max(1.0),
            ],
            patchiness: sonar.volume_reverb_patchiness,
            wr: Vec::new(),
            wi: Vec::new(),
            tmp: Vec::new(),
            amp: Vec::new(),
        })
    }

    /// The noise is correlated (the per-cell white noise is replaced).
    fn correlated(&self) -> bool {
        self.corr != [1, 1]
    }

    /// Adds this ping's look noise to the field (range-major).
    fn add(
        &mut self,
        seed: u64,
        ping_seq: u64,
        noise_rms: f32,
        gauss: &[[f32; 2]],
        re: &mut [f32],
        im: &mut [f32],
    ) {
        let (nb, nr) = (self.n_beams, self.n_bins);
        let n = nb * nr;
        let mut rng = Rng::new(seed ^ 0x6C6F_6F6B_0000_0000, ping_seq);
        let mut draw = |out: &mut Vec<f32>, out2: &mut Vec<f32>| {
            out.clear();
            out2.clear();
            for _ in 0..n {
                let g = gauss[(rng.next_u64() >> 48) as usize];
                out.push(g[0]);
                out2.push(g[1]);
            }
        };
        if self.correlated() {
            let (mut wr, mut wi) = (std::mem::take(&mut self.wr), std::mem::take(&mut self.wi));
            draw(&mut wr, &mut wi);
            let scale = noise_rms / ((self.corr[0] * self.corr[1]) as f32).sqrt();
            for w in [&mut wr, &mut wi] {
                box_filter(w, &mut self.tmp, nb, nr, self.corr);
            }
            for k in 0..n {
                re[k] += scale * wr[k];
                im[k] += scale * wi[k];
            }
            self.wr = wr;
            self.wi = wi;
        }
        if self.reverb_level > 0.0 {
            // Patches: N(0, 1) on a grid, bilinear, exp(σ G), scaled so that
            // the mean power over the frame is the level's.
            let gr = (nr as f64 / self.patch[0]).ceil() as usize + 2;
            let gb = (nb as f64 / self.patch[1]).ceil() as usize + 2;
            let grid: Vec<f64> = (0..gr * gb)
                .map(|_| f64::from(gauss[(rng.next_u64() >> 48) as usize][0]) * 2f64.sqrt())
                .collect();
            self.amp.clear();
            for i in 0..nr {
                let fi = i as f64 / self.patch[0];
                let (i0, ti) = (fi.floor() as usize, fi.fract());
                for j in 0..nb {
                    let fj = j as f64 / self.patch[1];
                    let (j0, tj) = (fj.floor() as usize, fj.fract());
                    let g = |a: usize, b: usize| grid[a * gb + b];
                    let v = (1.0 - ti) * ((1.0 - tj) * g(i0, j0) + tj * g(i0, j0 + 1))
                        + ti * ((1.0 - tj) * g(i0 + 1, j0) + tj * g(i0 + 1, j0 + 1));
                    self.amp.push((self.patchiness * v).exp() as f32);
                }
            }
            let mean_p = self.amp.iter().map(|a| f64::from(a * a)).sum::<f64>() / n.max(1) as f64;
            let k = self.reverb_level / mean_p.sqrt().max(1e-12) as f32;
            for c in 0..n {
                let g = gauss[(rng.next_u64() >> 48) as usize];
                let a = k * self.amp[c];
                re[c] += a * g[0];
                im[c] += a * g[1];
            }
        }
    }
}

/// A moving sum of `win` = [bins, beams] cells over a range-major plane of
/// `nb` beams × `nr` bins, in place (edges: the window shrinks).
fn box_filter(w: &mut [f32], tmp: &mut Vec<f32>, nb: usize, nr: usize, win: [usize; 2]) {
    tmp.clear();
    tmp.resize(w.len(), 0.0);
    // Along range, per beam.
    let (lo_r, hi_r) = (win[0] / 2, win[0] - win[0] / 2);
    for j in 0..nb {
        for i in 0..nr {
            let a = i.saturating_sub(lo_r);
            let b = (i + hi_r).min(nr);
            tmp[i * nb + j] = (a..b).map(|k| w[k * nb + j]).sum();
        }
    }
    // Across beams, per bin.
    let (lo_b, hi_b) = (win[1] / 2, win[1] - win[1] / 2);
    for i in 0..nr {
        let row = &tmp[i * nb..(i + 1) * nb];
        for j in 0..nb {
            let a = j.saturating_sub(lo_b);
            let b = (j + hi_b).min(nb);
            w[i * nb + j] = row[a..b].iter().sum();
        }
    }
}

/// One echo of a ping, as drawn: laid into the field afterwards.
#[derive(Debug, Clone, Copy)]
struct Echo {
    beam: usize,
    r: f64,
    a: [f32; 2],
    half: usize,
}

/// What laying an echo into the field reads (the pulse and beam tables).
struct Lay<'a> {
    range_step: f64,
    pulse_half: isize,
    pulse_taps: usize,
    n_bins: usize,
    n_beams: usize,
    pulse: &'a [f32],
    kern_main: &'a [f32],
    kern_side: &'a [f32],
}

impl Lay<'_> {
    /// Clears the band of the field that starts at bin `bin0` (`re`, `im`:
    /// its cells, range-major) and lays `echoes` into it, in order.
    fn band(&self, echoes: &[Echo], bin0: usize, re: &mut [f32], im: &mut [f32]) {
        re.fill(0.0);
        im.fill(0.0);
        let n_beams = self.n_beams;
        let bin1 = (bin0 + re.len() / n_beams.max(1)) as isize;
        let nb = self.n_bins as isize;
        for e in echoes {
            let f = e.r / self.range_step;
            let i0 = f.floor();
            let frac = f - i0;
            let q = ((frac * PULSE_PHASES as f64) as usize).min(PULSE_PHASES - 1);
            let first_bin = i0 as isize - self.pulse_half;
            let t_lo = (-first_bin).max(0) as usize;
            let t_hi = ((nb - first_bin).max(0) as usize).min(self.pulse_taps);
            if t_lo >= t_hi {
                continue;
            }
            // This band's part of the pulse.
            let t_lo = t_lo.max((bin0 as isize - first_bin).max(0) as usize);
            let t_hi = t_hi.min((bin1 - first_bin).max(0) as usize);
            if t_lo >= t_hi {
                continue;
            }
            let taps = &self.pulse[q * self.pulse_taps..(q + 1) * self.pulse_taps];
            let (kern, kc) = if e.half > MAIN_LOBE_HALF {
                (self.kern_side, SIDE_LOBE_HALF)
            } else {
                (self.kern_main, MAIN_LOBE_HALF)
            };
            let half = e.half.min(kc);
            let beam = e.beam;
            let j_lo = beam.saturating_sub(half);
            let j_hi = (beam + half + 1).min(n_beams);
            let kofs = kc + j_lo - beam;
            let k = &kern[kofs..kofs + (j_hi - j_lo)];
            for (t, &w) in taps.iter().enumerate().take(t_hi).skip(t_lo) {
                let bin = (first_bin + t as isize) as usize;
                let o = (bin - bin0) * n_beams;
                let ar = e.a[0] * w;
                let ai = e.a[1] * w;
                for (cell, &kw) in re[o + j_lo..o + j_hi].iter_mut().zip(k) {
                    *cell += ar * kw;
                }
                for (cell, &kw) in im[o + j_lo..o + j_hi].iter_mut().zip(k) {
                    *cell += ai * kw;
                }
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Hit {
    t: f64,
    kind: HitKind,
    /// Amplitude factor of the hit itself: √ρ · cos(incidence).
    factor: f64,
    z: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum HitKind {
    Post,
    Net,
    Surface,
    Seabed,
    /// A fish ends the ray (its shadow); its echo is deposited per beam.
    Fish,
}

/// A fish in the fan this ping: index into the fish states and the beams
/// its outline can cover.
#[derive(Debug, Clone, Copy)]
struct FishCand {
    idx: usize,
    j_lo: usize,
    j_hi: usize,
}

/// The simulator: precomputed tables and reused buffers.
#[derive(Debug)]
pub struct Simulator {
    // Scene.
    world: World,
    sqrt_post_refl: f64,
    sqrt_net_refl: f64,
    sqrt_surf_refl: f64,
    surf_refl: f64,
    sqrt_bed_refl: f64,
    seabed_z: f64,
    net_transmission: f64,
    keep_out_r: f64,
    keep_out_z: f64,
    // Sonar.
    n_beams: usize,
    n_bins: usize,
    range_step: f64,
    range_max: f64,
    sound_speed: f64,
    frequency: f64,
    vfov: f64,
    mount: Mount,
    /// Two-way amplitude absorption, Np per m of one-way range.
    alpha2: f64,
    noise_rms: f32,
    gain_sq: f32,
    /// Power gain of each range bin's time-varied gain
    /// (`sonar.tvg_slope_db_per_m`); empty when there is none.
    tvg_power: Vec<f32>,
    beam_coupling: f64,
    surface_multipath: bool,
    reverb_level: f64,
    vsl: f64,
    // Tables.
    beam_az: Vec<f32>,
    beam_cs: Vec<[f64; 2]>,
    /// (cos e, sin e) of ray `k`, sub-position `s` at `k * RAY_SUBS + s`.
    ray_ce_se: Vec<[f64; 2]>,
    rays_per_beam: usize,
    ray_weight: f64,
    pulse: Vec<f32>,
    pulse_taps: usize,
    pulse_half: isize,
    kern_main: Vec<f32>,
    kern_side: Vec<f32>,
    /// Largest |side lobe| of `kern_side` outside the main lobe.
    side_peak: f32,
    /// Shared with the thread that draws a ping's speckle ahead.
    gauss: std::sync::Arc<[[f32; 2]]>,
    grey_lut: Vec<u8>,
    // Buffers.
    /// Complex field, real and imaginary planes, range-major.
    field_re: Vec<f32>,
    field_im: Vec<f32>,
    /// This ping's echoes, in the order they were drawn; laid into the
    /// field once the rays are traced (`lay_echoes`), in bands of bins.
    echoes: Vec<Echo>,
    /// The speckle's draws of the next ping to compress (`compress_into`),
    /// drawn ahead when the caller asks ([`Simulator::prepare_speckle`]).
    speckle: SpeckleDraws,
    /// The draws being made on a thread of their own
    /// ([`Simulator::draw_speckle_ahead`]); taken by the next render if
    /// finished.
    speckle_ahead: Option<std::thread::JoinHandle<SpeckleDraws>>,
    /// Threads of the banded stages (`sonar.render_threads`).
    threads: usize,
    /// Correlated noise and volume reverberation (issue 36's looks).
    look: Option<LookNoise>,
    hits: Vec<Hit>,
    fish_now: Vec<FishState>,
    fish_cands: Vec<FishCand>,
    /// Per fish of this ping (candidates only): its elevation from the
    /// sonar, rad, and that angle's sine and cosine, computed once for all
    /// the beams it covers (issue 35).
    fish_elev: Vec<[f64; 3]>,
    fish_beam: Vec<usize>,
    fish_seen: Vec<bool>,
    /// This ping's sonar is outside the net (fish inside are seen through it).
    sonar_outside_net: bool,
    tether_pts: Vec<[f64; 3]>,
    scatterers: Vec<Scatterer>,
    ray_end_t: Vec<f64>,
}

fn check(cond: bool, what: &str) -> Result<(), SonarError> {
    if cond {
        Ok(())
    } else {
        Err(SonarError::Config(what.to_string()))
    }
}

impl Simulator {
    /// Builds the simulator: beam table, ray elevations, pulse and beam
    /// kernels, speckle table, log-compression table and the field buffer.
    pub fn new(cfg: &Config) -> Result<Simulator, SonarError> {
        let (scene, sonar) = (&cfg.scene, &cfg.sonar);
        let n_beams = sonar.n_beams as usize;
        let n_bins = sonar.n_bins as usize;
        check(
            (2..=MAX_BEAMS).contains(&n_beams),
            "sonar.n_beams must be in [2, 512]",
        )?;
        check(
            (2..=MAX_BINS).contains(&n_bins),
            "sonar.n_bins must be in [2, 598]",
        )?;
        let finite_pos = |v: f64| v.is_finite() && v > 0.0;
        check(
            finite_pos(sonar.range_max_m),
            "sonar.range_max_m must be > 0",
        )?;
        check(
            finite_pos(sonar.horizontal_fov_deg) && sonar.horizontal_fov_deg < 180.0,
            "sonar.horizontal_fov_deg must be in (0, 180)",
        )?;
        check(
            finite_pos(sonar.vertical_fov_deg) && sonar.vertical_fov_deg < 180.0,
            "sonar.vertical_fov_deg must be in (0, 180)",
        )?;
        check(
            (1..=64).contains(&sonar.rays_per_beam),
            "sonar.rays_per_beam must be in [1, 64]",
        )?;
        check(
            sonar.pulse_sigma_bins.is_finite() && (0.1..=20.0).contains(&sonar.pulse_sigma_bins),
            "sonar.pulse_sigma_bins must be in [0.1, 20]",
        )?;
        check(
            finite_pos(sonar.dynamic_range_db),
            "sonar.dynamic_range_db must be > 0",
        )?;
        check(
            sonar.gain_db.is_finite()
                && sonar.noise_level.is_finite()
                && sonar.noise_level >= 0.0
                && sonar.absorption_db_per_m.is_finite()
                && sonar.absorption_db_per_m >= 0.0
                && sonar.beam_coupling.is_finite()
                && (0.0..=1.0).contains(&sonar.beam_coupling)
                && sonar.surface_reverb_level.is_finite()
                && sonar.surface_reverb_level >= 0.0
                && sonar.vertical_sidelobe_level.is_finite()
                && (0.0..=1.0).contains(&sonar.vertical_sidelobe_level)
                && sonar.tvg_slope_db_per_m.is_finite(),
            "sonar gain/noise/absorption/coupling/reverb/sidelobe/tvg values out of range",
        )?;
        check(
            sonar.mount_position_body_m.iter().all(|v| v.is_finite()),
            "sonar.mount_position_body_m must be finite",
        )?;
        check(
            finite_pos(scene.post_circle_diameter_m)
                && finite_pos(scene.post_diameter_m)
                && finite_pos(scene.post_height_m)
                && finite_pos(scene.net_height_m)
                && finite_pos(scene.net_equator_radius_m)
                && scene.net_equator_depth_m.is_finite()
                && scene.cage_center_ned_m.iter().all(|v| v.is_finite()),
            "scene geometry must be finite and positive",
        )?;
        let shares = netinspect_config::named_fields!("scene.", scene;
            post_reflectivity, net_reflectivity, surface_reflectivity,
            seabed_reflectivity, net_transmission);
        for (name, v) in shares {
            check(
                v.is_finite() && (0.0..=1.0).contains(&v),
                &format!("{name} must be in [0, 1]"),
            )?;
        }
        check(
            scene.seabed_depth_m.is_finite() && scene.seabed_depth_m >= 0.0,
            "scene.seabed_depth_m must be >= 0",
        )?;

        // Scene.
        let world = World::from_config(cfg);
        let keep_out_r = world.structure.outer_radius_m() + 0.05;
        let keep_out_z = scene.post_height_m.max(world.structure.net_bottom_m());

        // Beams: uniform, beam 0 at −HFOV/2 (port), last at +HFOV/2 (starboard).
        let hfov = sonar.horizontal_fov_deg.to_radians();
        let beam_az: Vec<f32> = (0..n_beams)
            .map(|j| (-hfov / 2.0 + hfov * j as f64 / (n_beams - 1) as f64) as f32)
            .collect();
        let beam_cs = (0..n_beams)
            .map(|j| {
                let b = -hfov / 2.0 + hfov * j as f64 / (n_beams - 1) as f64;
                [b.cos(), b.sin()]
            })
            .collect();
        // Rays: cell centres of the vertical aperture (z down: +e looks down).
        let vfov = sonar.vertical_fov_deg.to_radians();
        let nr = sonar.rays_per_beam as usize;
        let ray_ce_se = (0..nr * RAY_SUBS)
            .map(|i| {
                let (k, sub) = (i / RAY_SUBS, i % RAY_SUBS);
                let cell = (k as f64 + (sub as f64 + 0.5) / RAY_SUBS as f64) / nr as f64;
                let e = -vfov / 2.0 + vfov * cell;
                [e.cos(), e.sin()]
            })
            .collect();

        // Pulse: Gaussian of sigma `pulse_sigma_bins`, peak 1, ±2.7 sigma
        // (tails below 2.6 %), per sub-bin phase.
        // With `pulse_tail_bins` τ > 0 (issue 36's looks): the Gaussian's
        // leading half, then exp(−x/τ) behind the peak, out to 4τ (1.8 %).
        let sigma = sonar.pulse_sigma_bins;
        let tail = sonar.pulse_tail_bins;
        let pulse_half = (2.7 * sigma).ceil() as isize;
        let trail = if tail > 0.0 {
            pulse_half.max((4.0 * tail).ceil() as isize)
        } else {
            pulse_half
        };
        let pulse_taps = (pulse_half + trail + 2) as usize;
        let mut pulse = vec![0.0f32; PULSE_PHASES * pulse_taps];
        for q in 0..PULSE_PHASES {
            let frac = (q as f64 + 0.5) / PULSE_PHASES as f64;
            for t in 0..pulse_taps {
                let x = (t as isize - pulse_half) as f64 - frac;
                pulse[q * pulse_taps + t] = if tail > 0.0 && x > 0.0 {
                    (-x / tail).exp() as f32
                } else {
                    (-0.5 * (x / sigma).powi(2)).exp() as f32
                };
            }
        }

        // Beam pattern: sinc with first null at BEAM_NULL_BEAMS; main lobe
        // kernel plus a side-lobe kernel scaled so that the first side lobe has
        // relative amplitude `beam_coupling`, tapered to zero at its ends.
        let sinc = |x: f64| {
            if x.abs() < 1e-12 {
                1.0
            } else {
                (std::f64::consts::PI * x).sin() / (std::f64::consts::PI * x)
            }
        };
        let first_side = 0.217_233_6; // |sinc| at its first side-lobe peak
        let kern_main: Vec<f32> = (0..=2 * MAIN_LOBE_HALF)
            .map(|i| {
                let k = i as f64 - MAIN_LOBE_HALF as f64;
                sinc(k / BEAM_NULL_BEAMS).max(0.0) as f32
            })
            .collect();
        let mut side_peak = 0.0f32;
        let kern_side: Vec<f32> = (0..=2 * SIDE_LOBE_HALF)
            .map(|i| {
                let k = i as f64 - SIDE_LOBE_HALF as f64;
                let x = k / BEAM_NULL_BEAMS;
                if x.abs() < 1.0 {
                    sinc(x) as f32
                } else {
                    let taper = 0.5
                        * (1.0 + (std::f64::consts::PI * k / (SIDE_LOBE_HALF as f64 + 1.0)).cos());
                    let v = (sonar.beam_coupling / first_side * sinc(x) * taper) as f32;
                    side_peak = side_peak.max(v.abs());
                    v
                }
            })
            .collect();

        // Complex Gaussian table, E|g|² = 1, from a fixed seed (Box–Muller
        // here, once, not in the hot loop).
        let mut trng = Rng::new(0x5eed_5eed, 0);
        let gauss: std::sync::Arc<[[f32; 2]]> = (0..GAUSS_TABLE_LEN)
            .map(|_| {
                let u1 = trng.uniform_open0();
                let u2 = trng.uniform_open0();
                let r = (-u1.ln()).sqrt(); // per-component sigma 1/√2
                let th = std::f64::consts::TAU * u2;
                [(r * th.cos()) as f32, (r * th.sin()) as f32]
            })
            .collect();

        // Log compression table indexed by the top 16 bits of the f32 power.
        let dr = sonar.dynamic_range_db;
        let log_display = sonar.display_law != "linear";
        let gamma = sonar.display_gamma;
        let grey_lut = (0..=u16::MAX)
            .map(|hi| {
                let p = f32::from_bits((u32::from(hi) << 16) | 0x8000);
                if !p.is_finite() {
                    return if p.is_nan() || p < 0.0 { 0 } else { 255 };
                }
                if p <= 0.0 {
                    return 0;
                }
                let db = 10.0 * f64::from(p).log10();
                if log_display && gamma == 1.0 {
                    let g = 255.0 * (1.0 + db / dr);
                    return g.clamp(0.0, 255.0).round() as u8;
                }
                // Issue 36's looks: another law, a gamma.
                let x = if log_display {
                    1.0 + db / dr
                } else {
                    f64::from(p).sqrt()
                };
                (255.0 * x.clamp(0.0, 1.0).powf(gamma)).round() as u8
            })
            .collect();

        let gain = 10f64.powf(sonar.gain_db / 20.0);
        Ok(Simulator {
            world,
            sqrt_post_refl: scene.post_reflectivity.sqrt(),
            sqrt_net_refl: scene.net_reflectivity.sqrt(),
            sqrt_surf_refl: scene.surface_reflectivity.sqrt(),
            surf_refl: scene.surface_reflectivity,
            sqrt_bed_refl: scene.seabed_reflectivity.sqrt(),
            seabed_z: scene.seabed_depth_m,
            net_transmission: scene.net_transmission,
            keep_out_r,
            keep_out_z,
            n_beams,
            n_bins,
            range_step: sonar.range_max_m / n_bins as f64,
            range_max: sonar.range_max_m,
            sound_speed: sonar.sound_speed_mps,
            frequency: sonar.frequency_hz,
            vfov,
            mount: sonar.mount(),
            alpha2: 2.0 * sonar.absorption_db_per_m * std::f64::consts::LN_10 / 20.0,
            noise_rms: sonar.noise_level as f32,
            gain_sq: (gain * gain) as f32,
            tvg_power: if sonar.tvg_slope_db_per_m == 0.0 {
                Vec::new()
            } else {
                let step = sonar.range_max_m / n_bins as f64;
                (0..n_bins)
                    .map(|b| {
                        let db =
                            sonar.tvg_slope_db_per_m * (b as f64 * step - 0.5 * sonar.range_max_m);
                        10f64.powf(db / 10.0) as f32
                    })
                    .collect()
            },
            beam_coupling: sonar.beam_coupling,
            surface_multipath: sonar.surface_multipath,
            reverb_level: sonar.surface_reverb_level,
            vsl: sonar.vertical_sidelobe_level,
            beam_az,
            beam_cs,
            ray_ce_se,
            rays_per_beam: nr,
            ray_weight: 1.0 / (nr as f64).sqrt(),
            pulse,
            pulse_taps,
            pulse_half,
            kern_main,
            kern_side,
            side_peak,
            gauss,
            grey_lut,
            field_re: vec![0.0; n_beams * n_bins],
            field_im: vec![0.0; n_beams * n_bins],
            echoes: Vec::new(),
            speckle: SpeckleDraws::default(),
            speckle_ahead: None,
            threads: sonar.render_threads.max(1) as usize,
            look: LookNoise::of(sonar, n_beams, n_bins),
            hits: Vec::with_capacity(16),
            fish_now: Vec::new(),
            fish_cands: Vec::new(),
            fish_elev: Vec::new(),
            fish_beam: Vec::new(),
            fish_seen: Vec::new(),
            sonar_outside_net: true,
            tether_pts: Vec::new(),
            scatterers: Vec::new(),
            ray_end_t: vec![0.0; nr],
        })
    }

    /// The world it renders.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The world it renders, to place things by hand (tests, figures).
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// Number of beams of the frames this simulator renders.
    pub fn n_beams(&self) -> usize {
        self.n_beams
    }

    /// Number of range bins of the frames this simulator renders.
    pub fn n_bins(&self) -> usize {
        self.n_bins
    }

    /// Range step, m (`range_max_m / n_bins`; bin `i` is at `i * step`).
    pub fn range_step_m(&self) -> f64 {
        self.range_step
    }

    /// Beam azimuths, rad, positive to starboard.
    pub fn beam_azimuths_rad(&self) -> &[f32] {
        &self.beam_az
    }

    /// Sonar position in {U} for a vehicle pose (mount offset applied).
    pub fn sonar_position_ned(&self, pose: &SonarPose) -> [f64; 3] {
        self.mount
            .sonar_position_ned(pose.position_ned_m, pose.yaw_rad)
    }

    fn check_pose(&self, pose: &SonarPose) -> Result<[f64; 3], SonarError> {
        if !pose.position_ned_m.iter().all(|v| v.is_finite()) || !pose.yaw_rad.is_finite() {
            return Err(SonarError::NonFinitePose {
                position: pose.position_ned_m,
                yaw: pose.yaw_rad,
            });
        }
        let p = self.sonar_position_ned(pose);
        if p[2] < 0.0 {
            return Err(SonarError::AboveSurface { z_m: p[2] });
        }
        let c = self.world.structure.center;
        let d = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt();
        if d < self.keep_out_r && p[2] <= self.keep_out_z {
            return Err(SonarError::InsideCage {
                distance_m: d,
                limit_m: self.keep_out_r,
                z_m: p[2],
            });
        }
        Ok(p)
    }

    /// Renders one ping into `frame` (metadata and `data`). Same
    /// `(pose, seed, ping_seq)` → byte-identical frame. `frame.header` is left
    /// to the caller.
    pub fn render(
        &mut self,
        pose: &SonarPose,
        seed: u64,
        ping_seq: u64,
        frame: &mut SonarFrame,
    ) -> Result<RenderStats, SonarError> {
        self.render_at(pose, &PingContext::default(), seed, ping_seq, frame)
    }

    /// [`Simulator::render`] at an instant and vehicle velocity (fish, tether).
    /// Same `(pose, ctx, seed, ping_seq)` → byte-identical frame.
    pub fn render_at(
        &mut self,
        pose: &SonarPose,
        ctx: &PingContext,
        seed: u64,
        ping_seq: u64,
        frame: &mut SonarFrame,
    ) -> Result<RenderStats, SonarError> {
        let stats = self.render_field(pose, ctx, seed, ping_seq, true)?;
        self.compress_into(seed, ping_seq, &mut frame.data);
        frame.set_producer_name(PRODUCER_NAME);
        frame.n_beams = self.n_beams as u32;
        frame.n_bins = self.n_bins as u32;
        frame.range_start_m = 0.0;
        frame.range_step_m = self.range_step;
        frame.sound_speed_mps = self.sound_speed;
        frame.frequency_hz = self.frequency;
        frame.vertical_fov_rad = self.vfov;
        let p = self.sonar_position_ned(pose);
        frame.set_pose(p, pose.yaw_rad);
        frame.beam_azimuth_rad[..self.n_beams].copy_from_slice(&self.beam_az);
        frame.beam_azimuth_rad[self.n_beams..].fill(0.0);
        Ok(stats)
    }

    /// Debug: linear amplitudes (|signal + noise|, before gain and log
    /// compression) of one ping, range-major like `SonarFrame::data`. With
    /// `scene = false` only the background noise is drawn (empty scene).
    pub fn debug_linear_amplitudes(
        &mut self,
        pose: &SonarPose,
        seed: u64,
        ping_seq: u64,
        scene: bool,
    ) -> Result<Vec<f32>, SonarError> {
        self.render_field(pose, &PingContext::default(), seed, ping_seq, scene)?;
        let mut rng = Rng::new(seed, ping_seq ^ 0x8000_0000_0000_0000);
        let nrms = self.noise_rms;
        let mut out = Vec::with_capacity(self.field_re.len());
        for (fr, fi) in self.field_re.iter().zip(&self.field_im) {
            let g = self.gauss[(rng.next_u64() >> 48) as usize];
            let re = fr + nrms * g[0];
            let im = fi + nrms * g[1];
            out.push((re * re + im * im).sqrt());
        }
        Ok(out)
    }

    /// Adds noise, compresses and writes the 8-bit image. The random draws
    /// are taken first, in order (one per four cells, then one per cell of
    /// the remainder); the cells then in bands of four-cell groups, each on
    /// its own thread: the same bytes for any thread count.
    fn compress_into(&mut self, seed: u64, ping_seq: u64, data: &mut [u8]) {
        let n = self.field_re.len();
        let groups = n / 4;
        self.join_speckle_ahead();
        let mut speckle = std::mem::take(&mut self.speckle);
        speckle.draw(seed, ping_seq, n, &self.gauss[..GAUSS_TABLE_LEN]);
        // Issue 36's looks: correlated noise (then no white noise per cell)
        // and volume reverberation, added to the field first, from their own
        // random stream.
        let white = match self.look.as_mut() {
            Some(look) => {
                look.add(
                    seed,
                    ping_seq,
                    self.noise_rms,
                    &self.gauss,
                    &mut self.field_re,
                    &mut self.field_im,
                );
                !look.correlated()
            }
            None => true,
        };
        let px = Speckle {
            nrms: if white { self.noise_rms } else { 0.0 },
            n_beams: self.n_beams.max(1),
            gain_sq: self.gain_sq,
            tvg_power: &self.tvg_power,
            lut: &self.grey_lut[..=usize::from(u16::MAX)],
        };
        let out = &mut data[..n];
        let band_groups = groups.div_ceil(self.threads.clamp(1, groups.max(1))).max(1);
        let (re4, re_rest) = self.field_re.split_at(4 * groups);
        let (im4, im_rest) = self.field_im.split_at(4 * groups);
        let (out4, out_rest) = out.split_at_mut(4 * groups);
        let (g4, g_rest) = speckle.g.split_at(4 * groups);
        let cells = 4 * band_groups;
        let mut bands = re4
            .chunks(cells)
            .zip(im4.chunks(cells))
            .zip(out4.chunks_mut(cells))
            .zip(g4.chunks(cells));
        let first = bands.next();
        std::thread::scope(|sc| {
            for (b, (((re, im), o), g)) in bands.enumerate() {
                let px = &px;
                sc.spawn(move || px.groups((b + 1) * cells, re, im, o, g));
            }
            if let Some((((re, im), o), g)) = first {
                px.groups(0, re, im, o, g);
            }
        });
        let rest = 4 * groups;
        for (k, (((fr, fi), o), g)) in re_rest
            .iter()
            .zip(im_rest)
            .zip(out_rest)
            .zip(g_rest)
            .enumerate()
        {
            *o = px.cell(*fr, *fi, px.gain(rest + k), *g);
        }
        self.speckle = speckle;
    }

    /// Draws the speckle of ping `ping_seq` now, so that its render does not
    /// (issue 35; the sonar process draws it ahead on a thread,
    /// [`Self::draw_speckle_ahead`]). The frame is the same bytes whether
    /// this was called or not; a render of another ping draws its own.
    pub fn prepare_speckle(&mut self, seed: u64, ping_seq: u64) {
        self.join_speckle_ahead();
        let n = self.field_re.len();
        self.speckle
            .draw(seed, ping_seq, n, &self.gauss[..GAUSS_TABLE_LEN]);
    }

    /// [`Self::prepare_speckle`] on a thread of its own, in the background
    /// (it takes a core only where the loops leave one idle), so the caller
    /// goes on at once; the next render (or preparation) takes its draws if
    /// it has finished ([`Self::join_speckle_ahead`]). The frame is the
    /// same bytes: the draws are a function of the seed and the ping alone.
    pub fn draw_speckle_ahead(&mut self, seed: u64, ping_seq: u64) {
        self.join_speckle_ahead();
        let mut speckle = std::mem::take(&mut self.speckle);
        let gauss = std::sync::Arc::clone(&self.gauss);
        let n = self.field_re.len();
        let spawned = std::thread::Builder::new()
            .name("speckle".into())
            // Its own work needs little stack (a locked 2 MiB default under
            // NETINSPECT_MLOCK would be faulted in at every ping).
            .stack_size(SPECKLE_THREAD_STACK_BYTES)
            .spawn(move || {
                // Refused (no permission to lower it): drawn at full priority.
                let _ = netinspect_runtime::rt::background_thread();
                speckle.draw(seed, ping_seq, n, &gauss[..GAUSS_TABLE_LEN]);
                speckle
            });
        // No thread to be had: the render draws them itself.
        self.speckle_ahead = spawned.ok();
    }

    /// Takes back the draws of [`Self::draw_speckle_ahead`] if its thread
    /// has finished. One still drawing (a low-priority thread on a busy
    /// machine) is not waited for: it is left to end on its own and the
    /// render draws its own, the same draws (a thread that panicked leaves
    /// none either).
    fn join_speckle_ahead(&mut self) {
        if let Some(h) = self.speckle_ahead.take() {
            if !h.is_finished() {
                return;
            }
            if let Ok(s) = h.join() {
                self.speckle = s;
            }
        }
    }

    /// Traces all rays and fills the complex field (signal only).
    fn render_field(
        &mut self,
        pose: &SonarPose,
        ctx: &PingContext,
        seed: u64,
        ping_seq: u64,
        scene: bool,
    ) -> Result<RenderStats, SonarError> {
        let s = self.check_pose(pose)?;
        self.echoes.clear();
        let mut st = RenderStats::default();
        if !scene {
            // No echoes: the field is cleared (lay_echoes clears it in its
            // bands otherwise).
            self.lay_echoes();
            return Ok(st);
        }
        let gauss = std::sync::Arc::clone(&self.gauss);
        let mut rng = Ahead::new(Rng::new(seed, ping_seq), &gauss);
        let (sy, cy) = pose.yaw_rad.sin_cos();
        let mirror_z = -s[2];
        let nrms = self.noise_rms.max(1e-12);
        let mut hits = std::mem::take(&mut self.hits);
        self.prepare_objects(&s, pose, ctx);
        let mut fish_beam = std::mem::take(&mut self.fish_beam);
        let mut ray_end_t = std::mem::take(&mut self.ray_end_t);
        for j in 0..self.n_beams {
            fish_beam.clear();
            fish_beam.extend(
                self.fish_cands
                    .iter()
                    .filter(|c| (c.j_lo..=c.j_hi).contains(&j))
                    .map(|c| c.idx),
            );
            let [cb, sb] = self.beam_cs[j];
            // World azimuth ψ + b.
            let ca = cy * cb - sy * sb;
            let sa = sy * cb + cy * sb;
            let mut sub_bits = 0u64;
            #[allow(clippy::needless_range_loop)] // k also picks the ray's elevation
            for k in 0..self.rays_per_beam {
                if k % 16 == 0 {
                    sub_bits = rng.next_u64();
                }
                let sub = ((sub_bits >> (4 * (k % 16))) & 0xF) as usize % RAY_SUBS;
                let [ce, se] = self.ray_ce_se[k * RAY_SUBS + sub];
                let d = [ce * ca, ce * sa, se];
                st.rays += 1;
                self.trace(&s, &d, ctx.structure, &fish_beam, &mut hits);
                ray_end_t[k] = hits.last().map_or(f64::INFINITY, |h| {
                    if h.kind == HitKind::Net {
                        f64::INFINITY
                    } else {
                        h.t
                    }
                });
                let mut trans = 1.0;
                for h in hits.iter() {
                    let r = h.t;
                    if r > self.range_max + 0.1 {
                        break;
                    }
                    match h.kind {
                        HitKind::Post => st.post_hits += 1,
                        HitKind::Net => st.net_hits += 1,
                        HitKind::Surface => st.surface_hits += 1,
                        HitKind::Seabed => st.seabed_hits += 1,
                        HitKind::Fish => {
                            st.fish_ray_hits += 1;
                            break; // opaque, its echo comes per beam below
                        }
                    }
                    let rr = r.max(0.05);
                    let amp = self.ray_weight * trans * h.factor * (-self.alpha2 * rr).exp() / rr;
                    if h.kind == HitKind::Net {
                        trans *= self.net_transmission;
                    }
                    let amp32 = amp as f32;
                    st.max_echo_amplitude = st.max_echo_amplitude.max(amp32);
                    // Side lobes (envelope ≈ side_peak · 1.5 N / k at k beams)
                    // only as far as they stay above the cutoff.
                    let reach = amp32 * self.side_peak * (1.5 * BEAM_NULL_BEAMS as f32)
                        / (SIDELOBE_CUTOFF * nrms);
                    // Only posts get side lobes: the net and the surface are
                    // extended along the arc, so their own main-lobe echoes in
                    // the neighbouring beams hide their side lobes.
                    let half = if h.kind == HitKind::Post
                        && amp32 * self.side_peak > SIDELOBE_CUTOFF * nrms
                    {
                        st.sidelobe_deposits += 1;
                        (reach as usize).clamp(MAIN_LOBE_HALF, SIDE_LOBE_HALF)
                    } else {
                        MAIN_LOBE_HALF
                    };
                    let g = rng.gauss();
                    self.deposit(j, r, [amp32 * g[0], amp32 * g[1]], half);
                    // Surface multipath ghosts via the mirror image of the
                    // sonar: one-bounce path (range (r + r2)/2) and two-bounce
                    // path (range r2), weighted by the vertical beam pattern of
                    // the arrival elevation.
                    if self.surface_multipath && h.kind != HitKind::Surface && self.surf_refl > 0.0
                    {
                        let px = s[0] + d[0] * r;
                        let py = s[1] + d[1] * r;
                        let dz = h.z - mirror_z;
                        let hor2 = (px - s[0]).powi(2) + (py - s[1]).powi(2);
                        let r2 = (hor2 + dz * dz).sqrt();
                        let sin_e2 = dz / r2.max(1e-9);
                        let vpat = if sin_e2.abs() <= (self.vfov / 2.0).sin() {
                            1.0
                        } else {
                            self.vsl
                        };
                        for (bounces, rg) in [(1, 0.5 * (r + r2)), (2, r2)] {
                            if rg > self.range_max + 0.1 {
                                continue;
                            }
                            let (refl, pat) = if bounces == 1 {
                                (self.sqrt_surf_refl, vpat)
                            } else {
                                (self.surf_refl, vpat * vpat)
                            };
                            let ag =
                                amp * refl * pat * (rr / rg) * (-self.alpha2 * (rg - rr)).exp();
                            let ag32 = ag as f32;
                            if ag32 < GHOST_CUTOFF * nrms {
                                continue;
                            }
                            let g = rng.gauss();
                            self.deposit(j, rg, [ag32 * g[0], ag32 * g[1]], MAIN_LOBE_HALF);
                        }
                    }
                }
            }
            if !fish_beam.is_empty()
                || self.world.tether.is_some()
                || self.world.structure.collar.is_some()
            {
                // Own stream per (ping, beam): the structure's speckle is the
                // same with and without clutter.
                let mut crng = Rng::new(seed ^ 0x636C_7574_7465_7200, (ping_seq << 12) | j as u64);
                self.beam_objects(
                    j,
                    &s,
                    [ca, sa],
                    &fish_beam,
                    &ray_end_t,
                    ctx.structure,
                    &mut crng,
                    &mut st,
                );
            }
        }
        self.hits = hits;
        self.fish_beam = fish_beam;
        self.ray_end_t = ray_end_t;
        self.deposit_volume(&s, seed, ping_seq, &mut st);

        // Sonar–surface–sonar reverberation: lines of constant range at n·z.
        if self.surface_multipath && self.reverb_level > 0.0 && s[2] > 2.0 * self.range_step {
            let mut n = 1usize;
            let mut level = self.reverb_level;
            loop {
                let r = n as f64 * s[2];
                if r > self.range_max {
                    break;
                }
                let a = level / n as f64;
                if (a as f32) < GHOST_CUTOFF * nrms {
                    break;
                }
                for j in 0..self.n_beams {
                    let g = rng.gauss();
                    let a32 = a as f32;
                    self.deposit(j, r, [a32 * g[0], a32 * g[1]], MAIN_LOBE_HALF);
                }
                level *= self.sqrt_surf_refl;
                n += 1;
            }
        }
        self.lay_echoes();
        Ok(st)
    }

    /// All hits of one ray, sorted by range, ending at the first opaque one.
    /// `structure`: trace the pen (posts, net); `fish`: indices of the fish
    /// that may cross this beam.
    fn trace(
        &self,
        o: &[f64; 3],
        d: &[f64; 3],
        structure: bool,
        fish: &[usize],
        hits: &mut Vec<Hit>,
    ) {
        hits.clear();
        let tmax = self.range_max + 0.1;
        let mut t_end = tmax;
        let mut end: Option<Hit> = None;
        let st = &self.world.structure;
        let ray = st.ray_to_rigid(o, d);
        // Posts: vertical cylinders (leaning with the net in current).
        if structure {
            if let Some((t, z, cosi)) = st.trace_posts(&ray, t_end) {
                t_end = t;
                end = Some(Hit {
                    t,
                    kind: HitKind::Post,
                    factor: self.sqrt_post_refl * cosi.max(0.0),
                    z,
                });
            }
        }
        // Water surface.
        if d[2] < -1e-9 {
            let t = -o[2] / d[2];
            if t > 0.0 && t < t_end {
                t_end = t;
                end = Some(Hit {
                    t,
                    kind: HitKind::Surface,
                    factor: self.sqrt_surf_refl * (-d[2]),
                    z: 0.0,
                });
            }
        }
        // Seabed.
        if self.seabed_z > 0.0 && d[2] > 1e-9 {
            let t = (self.seabed_z - o[2]) / d[2];
            if t > 0.0 && t < t_end {
                t_end = t;
                end = Some(Hit {
                    t,
                    kind: HitKind::Seabed,
                    factor: self.sqrt_bed_refl * d[2],
                    z: self.seabed_z,
                });
            }
        }
        // Fish: opaque, they cast the shadow.
        for &i in fish {
            if let Some((t, _)) = self.fish_now[i].intersect(o, d) {
                if t < t_end {
                    t_end = t;
                    end = Some(Hit {
                        t,
                        kind: HitKind::Fish,
                        factor: 0.0,
                        z: o[2] + t * d[2],
                    });
                }
            }
        }
        // The net: permeable, a weak echo at every crossing.
        if structure {
            let sqrt_net_refl = self.sqrt_net_refl;
            let textured = st.texture.is_some();
            st.trace_net(&ray, t_end, |h| {
                let w = if textured { h.weight.sqrt() } else { 1.0 };
                hits.push(Hit {
                    t: h.t,
                    kind: HitKind::Net,
                    factor: if textured {
                        sqrt_net_refl * h.cos_inc * w
                    } else {
                        sqrt_net_refl * h.cos_inc
                    },
                    z: h.z,
                });
            });
        }
        if let Some(e) = end {
            hits.push(e);
        }
        // At most three entries; sort by range.
        hits.sort_unstable_by(|x, y| x.t.total_cmp(&y.t));
    }

    /// The fish in this ping's fan (and the beams each may cover), and the
    /// tether's shape.
    fn prepare_objects(&mut self, s: &[f64; 3], pose: &SonarPose, ctx: &PingContext) {
        self.fish_cands.clear();
        self.tether_pts.clear();
        self.sonar_outside_net = {
            let c = self.world.structure.center;
            let r = (s[0] - c[0]).hypot(s[1] - c[1]);
            r > self
                .world
                .structure
                .net_radius_at(s[2], (s[1] - c[1]).atan2(s[0] - c[0]))
        };

        if !self.world.fish.is_empty() {
            self.world
                .fish
                .at(&self.world.structure, ctx.time_s, &mut self.fish_now);
            let (sy, cy) = pose.yaw_rad.sin_cos();
            let hfov = f64::from(self.beam_az[self.n_beams - 1] - self.beam_az[0]);
            let b0 = f64::from(self.beam_az[0]);
            let per_beam = (self.n_beams - 1) as f64 / hfov;
            self.fish_elev.clear();
            self.fish_elev.resize(self.fish_now.len(), [0.0; 3]);
            for (idx, f) in self.fish_now.iter().enumerate() {
                let p = f.position_ned_m;
                let (dx, dy, dz) = (p[0] - s[0], p[1] - s[1], p[2] - s[2]);
                let h = dx.hypot(dy);
                let r = (h * h + dz * dz).sqrt();
                // Fish keep clear of the vehicle; out of range is out of view.
                if r < 0.3 || r - f.half_length_m > self.range_max {
                    continue;
                }
                if (dz.abs() - f.half_length_m) / h.max(1e-6) > (self.vfov / 2.0).tan() * 1.5 + 0.05
                {
                    continue; // far above or below the fan
                }
                let x = cy * dx + sy * dy;
                let y = -sy * dx + cy * dy;
                let bearing = y.atan2(x);
                let half = (f.half_length_m / h.max(f.half_length_m)).min(1.0).asin() + 0.01;
                let lo = (bearing - half - b0) * per_beam;
                let hi = (bearing + half - b0) * per_beam;
                if hi < 0.0 || lo > (self.n_beams - 1) as f64 {
                    continue;
                }
                let e = dz.atan2(h);
                let (se, ce) = e.sin_cos();
                self.fish_elev[idx] = [e, se, ce];
                self.fish_cands.push(FishCand {
                    idx,
                    j_lo: lo.max(0.0).floor() as usize,
                    j_hi: (hi.ceil() as usize).min(self.n_beams - 1),
                });
            }
            self.fish_seen.clear();
            self.fish_seen.resize(self.fish_now.len(), false);
        }
        if let Some(t) = &self.world.tether {
            t.shape(
                pose.position_ned_m,
                pose.yaw_rad,
                ctx.velocity_rel_water_body_mps,
                ctx.time_s,
                &mut self.tether_pts,
            );
        }
    }

    /// Vertical beam pattern (amplitude) at elevation `e` off the axis.
    #[inline]
    fn vertical_pattern(&self, e: f64) -> f64 {
        if e.abs() <= self.vfov / 2.0 {
            1.0
        } else {
            self.vsl
        }
    }

    /// Echo amplitude of a thin horizontal object (tether, collar pipe) of
    /// `diameter_m` crossing the beam's vertical plane at range `t` and
    /// elevation `e`: the share of the vertical aperture it fills, the
    /// vertical beam pattern, absorption and spreading as for a ray hit.
    #[inline]
    fn thin_echo(&self, t: f64, e: f64, cosi: f64, diameter_m: f64, sqrt_refl: f64) -> f32 {
        let fill = (diameter_m / (t * self.vfov)).min(1.0);
        (fill.sqrt() * sqrt_refl * cosi * self.vertical_pattern(e) * (-self.alpha2 * t).exp() / t)
            as f32
    }

    /// Echoes of beam `j` from the objects thinner than the ray spacing:
    /// fish (their outline in the beam's vertical plane, the share of the
    /// aperture they fill, dimmed by what blocks the beam before them and by
    /// the net they are behind), the tether and the collar (where they cross
    /// the beam's plane, through the vertical side lobes outside the
    /// aperture).
    #[allow(clippy::too_many_arguments)]
    fn beam_objects(
        &mut self,
        j: usize,
        s: &[f64; 3],
        dir: [f64; 2],
        fish: &[usize],
        ray_end_t: &[f64],
        structure: bool,
        rng: &mut Rng,
        st: &mut RenderStats,
    ) {
        let nrms = self.noise_rms.max(1e-12);
        let [ca, sa] = dir;
        let sonar_outside = self.sonar_outside_net;
        let mut echoes: [(f64, f32, bool); 8] = [(0.0, 0.0, false); 8];
        let mut n_echo = 0usize;
        for &i in fish {
            let f = self.fish_now[i];
            // The fish's elevation from the sonar, the same in every beam
            // it covers (`prepare_objects`).
            let [e, se, ce] = self.fish_elev[i];
            let d = [ce * ca, ce * sa, se];
            let Some((t, cosi)) = f.intersect(s, &d) else {
                continue;
            };
            if t > self.range_max {
                continue;
            }
            // Share of the vertical aperture the body fills.
            let half = f.half_height_m / t;
            let lo = (e - half).max(-self.vfov / 2.0);
            let hi = (e + half).min(self.vfov / 2.0);
            let fill = ((hi - lo) / self.vfov).max(0.0);
            if fill <= 0.0 {
                continue;
            }
            let open = ray_end_t.iter().filter(|&&x| x >= t - 0.05).count() as f64
                / ray_end_t.len().max(1) as f64;
            if open <= 0.0 {
                continue;
            }
            let net = if f.inside && sonar_outside && structure {
                self.net_transmission
            } else {
                1.0
            };
            let amp = (fill * open).sqrt() * f.sqrt_refl * cosi * net * (-self.alpha2 * t).exp()
                / t.max(0.05);
            if n_echo < echoes.len() {
                echoes[n_echo] = (t, amp as f32, true);
                n_echo += 1;
            }
            st.fish_echoes += 1;
            if !self.fish_seen[i] {
                self.fish_seen[i] = true;
                st.fish_in_view += 1;
                if !f.inside {
                    st.fish_outside_in_view += 1;
                }
            }
        }
        if let Some(teth) = self.world.tether {
            let n = [-sa, ca];
            let pts = &self.tether_pts;
            for w in pts.windows(2) {
                let d0 = n[0] * (w[0][0] - s[0]) + n[1] * (w[0][1] - s[1]);
                let d1 = n[0] * (w[1][0] - s[0]) + n[1] * (w[1][1] - s[1]);
                if (d0 > 0.0) == (d1 > 0.0) || d0 == d1 {
                    continue;
                }
                let a = d0 / (d0 - d1);
                let q = [
                    w[0][0] + a * (w[1][0] - w[0][0]) - s[0],
                    w[0][1] + a * (w[1][1] - w[0][1]) - s[1],
                    w[0][2] + a * (w[1][2] - w[0][2]) - s[2],
                ];
                let fwd = q[0] * ca + q[1] * sa;
                if fwd <= 0.0 {
                    continue;
                }
                let t = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
                if t > self.range_max || t < 0.3 {
                    continue;
                }
                let e = (q[2] / t).asin();
                if e.abs() > 1.5 * self.vfov {
                    continue;
                }
                let u = [w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]];
                let un = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt().max(1e-9);
                let along = (u[0] * q[0] + u[1] * q[1] + u[2] * q[2]) / (un * t);
                let cosi = (1.0 - along * along).max(0.0).sqrt();
                let amp = self.thin_echo(t, e, cosi, teth.diameter_m, teth.sqrt_refl);
                if n_echo < echoes.len() {
                    echoes[n_echo] = (t, amp, false);
                    n_echo += 1;
                }
                st.tether_echoes += 1;
            }
        }
        if let (Some(col), true) = (self.world.structure.collar, structure) {
            let c = self.world.structure.center;
            let ox = s[0] - c[0];
            let oy = s[1] - c[1];
            let b = ox * ca + oy * sa;
            let cc = ox * ox + oy * oy - col.radius_m * col.radius_m;
            let disc = b * b - cc;
            if disc > 0.0 {
                let sq = disc.sqrt();
                let tau = if -b - sq > 0.0 { -b - sq } else { -b + sq };
                if tau > 0.0 {
                    let dz = col.depth_m - s[2];
                    let t = (tau * tau + dz * dz).sqrt();
                    if t <= self.range_max {
                        let e = dz.atan2(tau);
                        let nx = (ox + tau * ca) / col.radius_m;
                        let ny = (oy + tau * sa) / col.radius_m;
                        let cosi = (nx * ca + ny * sa).abs() * e.cos();
                        let amp = self.thin_echo(t, e, cosi, col.pipe_diameter_m, col.sqrt_refl);
                        if n_echo < echoes.len() {
                            echoes[n_echo] = (t, amp, true);
                            n_echo += 1;
                        }
                        st.collar_echoes += 1;
                    }
                }
            }
        }
        for &(t, amp32, bright) in &echoes[..n_echo] {
            st.max_echo_amplitude = st.max_echo_amplitude.max(amp32);
            let half = if bright && amp32 * self.side_peak > SIDELOBE_CUTOFF * nrms {
                st.sidelobe_deposits += 1;
                let reach = amp32 * self.side_peak * (1.5 * BEAM_NULL_BEAMS as f32)
                    / (SIDELOBE_CUTOFF * nrms);
                (reach as usize).clamp(MAIN_LOBE_HALF, SIDE_LOBE_HALF)
            } else {
                MAIN_LOBE_HALF
            };
            let g = self.gauss[(rng.next_u64() >> 48) as usize];
            self.deposit(j, t, [amp32 * g[0], amp32 * g[1]], half);
        }
    }

    /// Particles and bubbles of this ping: point echoes falling as 1/r².
    fn deposit_volume(&mut self, s: &[f64; 3], seed: u64, ping_seq: u64, st: &mut RenderStats) {
        if self.world.volume.is_empty() {
            return;
        }
        let hfov = f64::from(self.beam_az[self.n_beams - 1] - self.beam_az[0]);
        let mut sc = std::mem::take(&mut self.scatterers);
        self.world.volume.draw(
            s[2],
            hfov,
            self.vfov,
            self.range_max,
            seed,
            ping_seq,
            &mut sc,
        );
        let gauss = std::sync::Arc::clone(&self.gauss);
        let mut rng = Ahead::new(Rng::new(seed ^ 0x7061_7274, ping_seq), &gauss); // "part"
        let b0 = f64::from(self.beam_az[0]);
        let per_beam = (self.n_beams - 1) as f64 / hfov;
        for p in &sc {
            let j = ((p.azimuth_rad - b0) * per_beam).round();
            if !(0.0..self.n_beams as f64).contains(&j) {
                continue;
            }
            let r = p.range_m;
            let amp = (p.amplitude_1m * (-self.alpha2 * r).exp() / (r * r)) as f32;
            let g = rng.gauss();
            self.deposit(j as usize, r, [amp * g[0], amp * g[1]], MAIN_LOBE_HALF);
            st.volume_scatterers += 1;
        }
        self.scatterers = sc;
    }

    /// Adds one complex echo at range `r` of beam `beam`, spread by the pulse
    /// along range and by the beam pattern across beams (laid into the field
    /// by [`Simulator::lay_echoes`] once the ping's rays are traced).
    /// `half`: beams each side; the main-lobe kernel when ≤ `MAIN_LOBE_HALF`,
    /// else the side-lobe kernel truncated to `half`.
    #[inline]
    fn deposit(&mut self, beam: usize, r: f64, a: [f32; 2], half: usize) {
        self.echoes.push(Echo { beam, r, a, half });
    }

    /// Clears the field and lays this ping's echoes into it, in the order
    /// they were drawn, each band of range bins on its own thread (the
    /// band's clearing too; `sonar.render_threads`):
    /// every cell receives the same sums in the same order as on one thread,
    /// so the field is bit-identical for any thread count.
    fn lay_echoes(&mut self) {
        let Simulator {
            field_re,
            field_im,
            echoes,
            pulse,
            kern_main,
            kern_side,
            ..
        } = self;
        let lay = Lay {
            range_step: self.range_step,
            pulse_half: self.pulse_half,
            pulse_taps: self.pulse_taps,
            n_bins: self.n_bins,
            n_beams: self.n_beams,
            pulse,
            kern_main,
            kern_side,
        };
        let band_bins = self
            .n_bins
            .div_ceil(self.threads.clamp(1, self.n_bins.max(1)));
        let cells = (band_bins * self.n_beams).max(1);
        let echoes = &echoes[..];
        let mut bands = field_re.chunks_mut(cells).zip(field_im.chunks_mut(cells));
        let first = bands.next();
        std::thread::scope(|sc| {
            for (b, (re, im)) in bands.enumerate() {
                let lay = &lay;
                sc.spawn(move || lay.band(echoes, (b + 1) * band_bins, re, im));
            }
            if let Some((re, im)) = first {
                lay.band(echoes, 0, re, im);
            }
        });
    }

    /// Beam coupling (first side-lobe relative amplitude) in use.
    pub fn beam_coupling(&self) -> f64 {
        self.beam_coupling
    }
}

#[cfg(test)]
mod tests;
