//! Sonar sensor faults as a user meets them (issue 15), applied by the sonar
//! process to a rendered frame before it is published: a gain spike
//! (`saturate`), no returns (`blank`), missing beams (`beams`) and another
//! acoustic source (`interference`). ARCHITECTURE.md §7.
//!
//! The frame functions are pure: they take the range-major intensities
//! (`data[bin * n_beams + beam]`, as [`SonarFrame::data`]) and, where the
//! fault has a random part, a seed. [`SensorFaultPlan`] decides from
//! `[faults]` which fault (if any) hits the frame of a ping: a configured
//! window (`faults.sensor`) or the seeded random share
//! (`faults.sensor_random_share`). With no window and a zero share nothing is
//! computed and no random number is drawn, so a run without sensor faults is
//! bit-identical to one before this module existed.

use netinspect_config::{Config, SensorFaultKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shared_types::SonarFrame;

/// Lowest grey value of an interference stripe. ASSUMPTION: another sonar's
/// direct path is far above the scene's echoes, near or at saturation.
pub const INTERFERENCE_GREY_MIN: u8 = 200;

/// Thickness of an interference arc or streak, range bins. ASSUMPTION: about
/// one pulse length of the other source (2 bins ≈ 5 cm at the defaults).
pub const INTERFERENCE_THICKNESS_BINS: usize = 2;

/// Streak slopes are drawn in ±[min, max] range bins per beam. ASSUMPTION:
/// an unsynchronised source's pulse crosses the fan in a slanted line.
const STREAK_SLOPE_BINS_PER_BEAM: (f64, f64) = (0.2, 1.2);

/// Domain tags of the seeds, so the draws of different purposes differ.
const TAG_RANDOM: u64 = 0x7365_6e73_6f72_5f72; // "sensor_r"
const TAG_BEAMS: u64 = 0x7365_6e73_6f72_5f62; // "sensor_b"
const TAG_INTERFERENCE: u64 = 0x7365_6e73_6f72_5f69; // "sensor_i"

/// SplitMix64 finaliser of `a` combined with `b`: a well-mixed seed from two
/// numbers (mission seed and ping number).
pub fn mix_seed(a: u64, b: u64) -> u64 {
    let mut z = a ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Gain spike: every grey value raised by 255 · `gain_db` /
/// `dynamic_range_db` (the simulator's log law, grey = 255 · (1 + (20 log10 A
/// + gain) / DR), with the gain raised), rounded and clamped to 255.
pub fn saturate(data: &mut [u8], gain_db: f64, dynamic_range_db: f64) {
    let offset = 255.0 * gain_db / dynamic_range_db;
    let mut lut = [0u8; 256];
    for (g, out) in lut.iter_mut().enumerate() {
        *out = (g as f64 + offset).round().clamp(0.0, 255.0) as u8;
    }
    for c in data.iter_mut() {
        *c = lut[usize::from(*c)];
    }
}

/// No returns: every cell 0.
pub fn blank(data: &mut [u8]) {
    data.fill(0);
}

/// The blocks of missing beams: `count` blocks of `width` contiguous beams
/// (clamped to the fan) at positions drawn from `seed`; blocks may overlap.
pub fn beam_blocks(
    n_beams: usize,
    width: usize,
    count: usize,
    seed: u64,
) -> Vec<std::ops::Range<usize>> {
    let width = width.clamp(1, n_beams.max(1));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let start = rng.gen_range(0..=n_beams.saturating_sub(width));
            start..(start + width).min(n_beams)
        })
        .collect()
}

/// Missing beams: every bin of the beams in `blocks` reads 0; the other
/// beams are untouched.
pub fn zero_beams(
    data: &mut [u8],
    n_beams: usize,
    n_bins: usize,
    blocks: &[std::ops::Range<usize>],
) {
    for row in data.chunks_exact_mut(n_beams).take(n_bins) {
        for b in blocks {
            let b = b.start.min(n_beams)..b.end.min(n_beams);
            row[b].fill(0);
        }
    }
}

/// Another acoustic source: `arcs` bright constant-range arcs across every
/// beam and `streaks` diagonal streaks (range changing linearly across the
/// beams), each [`INTERFERENCE_THICKNESS_BINS`] thick, grey drawn in
/// [`INTERFERENCE_GREY_MIN`, 255] per cell and kept where the echo is
/// brighter; positions and slopes drawn from `seed`.
pub fn interference(
    data: &mut [u8],
    n_beams: usize,
    n_bins: usize,
    arcs: usize,
    streaks: usize,
    seed: u64,
) {
    if n_beams == 0 || n_bins == 0 {
        return;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let th = INTERFERENCE_THICKNESS_BINS.min(n_bins);
    let bright = |rng: &mut ChaCha8Rng, cell: &mut u8| {
        let g: u8 = rng.gen_range(INTERFERENCE_GREY_MIN..=255);
        *cell = (*cell).max(g);
    };
    for _ in 0..arcs {
        let bin0 = rng.gen_range(0..=n_bins - th);
        for bin in bin0..bin0 + th {
            for beam in 0..n_beams {
                bright(&mut rng, &mut data[bin * n_beams + beam]);
            }
        }
    }
    for _ in 0..streaks {
        let bin0 = rng.gen_range(0.0..n_bins as f64);
        let (lo, hi) = STREAK_SLOPE_BINS_PER_BEAM;
        let slope = rng.gen_range(lo..hi) * if rng.gen::<bool>() { 1.0 } else { -1.0 };
        for beam in 0..n_beams {
            let b = (bin0 + slope * beam as f64).round();
            if b < 0.0 {
                continue;
            }
            let b = b as usize;
            for bin in b..(b + th).min(n_bins) {
                bright(&mut rng, &mut data[bin * n_beams + beam]);
            }
        }
    }
}

/// The parameters of the frame faults (`[faults]`).
#[derive(Debug, Clone, PartialEq)]
pub struct SensorFaultParams {
    /// `faults.saturate_gain_db`, dB.
    pub saturate_gain_db: f64,
    /// `sonar.dynamic_range_db`, dB (the log law's scale).
    pub dynamic_range_db: f64,
    /// `faults.beams_block_width`, beams.
    pub beams_block_width: usize,
    /// `faults.beams_block_count`.
    pub beams_block_count: usize,
    /// `faults.interference_arcs`.
    pub interference_arcs: usize,
    /// `faults.interference_streaks`.
    pub interference_streaks: usize,
}

impl SensorFaultParams {
    /// From the run's configuration.
    pub fn from_config(cfg: &Config) -> Self {
        let f = &cfg.faults;
        Self {
            saturate_gain_db: f.saturate_gain_db,
            dynamic_range_db: cfg.sonar.dynamic_range_db,
            beams_block_width: f.beams_block_width as usize,
            beams_block_count: f.beams_block_count as usize,
            interference_arcs: f.interference_arcs as usize,
            interference_streaks: f.interference_streaks as usize,
        }
    }
}

/// Applies `kind` to a rendered frame's intensities (geometry, pose and
/// beam table are left as rendered). The missing beams are drawn from the
/// mission seed alone (a dead block stays where it is for the whole run), the
/// interference from the mission seed and the ping number.
pub fn apply(
    kind: SensorFaultKind,
    frame: &mut SonarFrame,
    p: &SensorFaultParams,
    mission_seed: u64,
    ping_seq: u64,
) {
    let n_beams = (frame.n_beams as usize).min(shared_types::MAX_BEAMS);
    let n_bins = (frame.n_bins as usize).min(shared_types::MAX_BINS);
    let data = &mut frame.data[..n_beams * n_bins];
    match kind {
        SensorFaultKind::Saturate => saturate(data, p.saturate_gain_db, p.dynamic_range_db),
        SensorFaultKind::Blank => blank(data),
        SensorFaultKind::Beams => {
            let blocks = beam_blocks(
                n_beams,
                p.beams_block_width,
                p.beams_block_count,
                mix_seed(mission_seed, TAG_BEAMS),
            );
            zero_beams(data, n_beams, n_bins, &blocks);
        }
        SensorFaultKind::Interference => interference(
            data,
            n_beams,
            n_bins,
            p.interference_arcs,
            p.interference_streaks,
            mix_seed(mix_seed(mission_seed, TAG_INTERFERENCE), ping_seq),
        ),
    }
}

/// The random fault of a ping, if the seeded draw falls within `share`:
/// a uniform number from (mission seed, ping) below `share` hits the frame,
/// with a kind drawn from the same mix. `share = 0` draws nothing.
pub fn random_fault(share: f64, mission_seed: u64, ping_seq: u64) -> Option<SensorFaultKind> {
    if share <= 0.0 {
        return None;
    }
    let z = mix_seed(mix_seed(mission_seed, TAG_RANDOM), ping_seq);
    // 53 high bits → a uniform number in [0, 1).
    let u = (z >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    if u >= share {
        return None;
    }
    let all = SensorFaultKind::ALL;
    let k = mix_seed(z, 1) % all.len() as u64;
    Some(all[k as usize])
}

/// Why a frame is faulty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultCause {
    /// The window `faults.sensor[i]`.
    Window(usize),
    /// The random share.
    Random,
}

/// What happened at a ping, for the events of the sonar process.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PingFaults {
    /// The fault applied to this frame.
    pub applied: Option<(SensorFaultKind, FaultCause)>,
    /// Windows whose first frame this is (report their start).
    pub started: Vec<usize>,
    /// Windows that were hitting frames and are over (report their end).
    pub ended: Vec<usize>,
}

#[derive(Debug, Clone)]
struct Window {
    kind: SensorFaultKind,
    start_ns: u64,
    end_ns: u64,
    start_s: f64,
    duration_s: f64,
    active: bool,
}

/// The sensor faults of a run (`[faults].sensor`, `sensor_random_share`)
/// on the run clock.
#[derive(Debug, Clone)]
pub struct SensorFaultPlan {
    windows: Vec<Window>,
    random_share: f64,
    mission_seed: u64,
    params: SensorFaultParams,
}

impl SensorFaultPlan {
    /// From config; realtime window times count from `origin_ns`
    /// (`faults.origin_mono_ns`), lockstep ones from 0.
    pub fn new(cfg: &Config, origin_ns: u64) -> Self {
        let windows = cfg
            .faults
            .sensor
            .iter()
            .map(|w| Window {
                kind: w.kind,
                start_ns: origin_ns + shared_types::time::s_to_ns(w.start_s),
                end_ns: origin_ns + shared_types::time::s_to_ns(w.start_s + w.duration_s),
                start_s: w.start_s,
                duration_s: w.duration_s,
                active: false,
            })
            .collect();
        Self {
            windows,
            random_share: cfg.faults.sensor_random_share,
            mission_seed: cfg.mission.seed,
            params: SensorFaultParams::from_config(cfg),
        }
    }

    /// True when no frame can be faulty.
    pub fn is_off(&self) -> bool {
        self.windows.is_empty() && self.random_share <= 0.0
    }

    /// The parameters of the frame faults.
    pub fn params(&self) -> &SensorFaultParams {
        &self.params
    }

    /// The fault of the frame of the ping at run time `now_ns` (number
    /// `ping_seq`): the first window covering it, else the random draw.
    /// Nothing changes until [`SensorFaultPlan::commit`].
    pub fn fault_at(&self, now_ns: u64, ping_seq: u64) -> Option<(SensorFaultKind, FaultCause)> {
        if self.is_off() {
            return None;
        }
        if let Some(i) = self
            .windows
            .iter()
            .position(|w| now_ns >= w.start_ns && now_ns < w.end_ns)
        {
            return Some((self.windows[i].kind, FaultCause::Window(i)));
        }
        random_fault(self.random_share, self.mission_seed, ping_seq)
            .map(|k| (k, FaultCause::Random))
    }

    /// Records that the frame of `now_ns` was published with `applied`;
    /// returns the windows that started and ended with it.
    pub fn commit(
        &mut self,
        now_ns: u64,
        applied: Option<(SensorFaultKind, FaultCause)>,
    ) -> PingFaults {
        let mut out = PingFaults {
            applied,
            ..PingFaults::default()
        };
        for (i, w) in self.windows.iter_mut().enumerate() {
            let hit = applied.is_some_and(|(_, c)| c == FaultCause::Window(i));
            if hit && !w.active {
                w.active = true;
                out.started.push(i);
            } else if w.active && now_ns >= w.end_ns {
                w.active = false;
                out.ended.push(i);
            }
        }
        out
    }

    /// Event text of a fault: `fault: blank frames 50 s + 2 s`,
    /// `fault: random beams frame, ping 17`.
    pub fn describe(&self, kind: SensorFaultKind, cause: FaultCause, ping_seq: u64) -> String {
        match cause {
            FaultCause::Window(i) => {
                let w = &self.windows[i];
                format!("fault: {kind} frames {} s + {} s", w.start_s, w.duration_s)
            }
            FaultCause::Random => format!("fault: random {kind} frame, ping {ping_seq}"),
        }
    }

    /// Event text of the end of window `i`.
    pub fn describe_end(&self, i: usize) -> String {
        let w = &self.windows[i];
        format!(
            "fault end: {} frames {} s + {} s",
            w.kind, w.start_s, w.duration_s
        )
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::{Simulator, SonarPose};

    const NB: usize = 512;
    const NR: usize = 598;

    /// A frame rendered by the simulator at 5 m from the posts (T1).
    fn rendered() -> (Config, Box<SonarFrame>) {
        let cfg = Config::for_scenario("T1", &[]).unwrap();
        let mut sim = Simulator::new(&cfg).unwrap();
        let mut f = SonarFrame::new_boxed();
        let x = cfg.scene.cage_center_ned_m[0] - cfg.scene.post_radius_m() - 5.0;
        sim.render(
            &SonarPose {
                position_ned_m: [x, 0.0, 2.0],
                yaw_rad: 0.0,
            },
            1,
            0,
            &mut f,
        )
        .unwrap();
        (cfg, f)
    }

    /// The parameters of T1, the cells of [`rendered`]'s frame, and that
    /// frame with `kind` applied (seed 1, ping `ping`).
    fn with_fault(
        kind: SensorFaultKind,
        ping: u64,
    ) -> (
        SensorFaultParams,
        [u8; shared_types::FRAME_DATA_LEN],
        Box<SonarFrame>,
    ) {
        let (cfg, mut f) = rendered();
        let orig = f.data;
        let p = SensorFaultParams::from_config(&cfg);
        apply(kind, &mut f, &p, 1, ping);
        (p, orig, f)
    }

    /// T1 with one blank-sensor window.
    pub(crate) fn t1_with_blank_window(start_s: f64, duration_s: f64) -> Config {
        let window = format!(
            "faults.sensor=[{{kind=\"blank\", start_s={start_s:?}, duration_s={duration_s:?}}}]"
        );
        Config::for_scenario("T1", &[window]).unwrap()
    }

    fn cells(f: &SonarFrame) -> &[u8] {
        &f.data[..f.n_beams as usize * f.n_bins as usize]
    }

    #[test]
    fn saturated_frame_is_mostly_white() {
        let (cfg, mut f) = rendered();
        let before = cells(&f).iter().filter(|&&g| g == 255).count() as f64 / (NB * NR) as f64;
        apply(
            SensorFaultKind::Saturate,
            &mut f,
            &SensorFaultParams::from_config(&cfg),
            1,
            0,
        );
        let white = cells(&f).iter().filter(|&&g| g == 255).count() as f64 / (NB * NR) as f64;
        assert!(before < 0.01, "the rendered frame is not white: {before}");
        // 50 dB of 60: +212.5 grey levels; the background (median 53)
        // saturates. Measured: 0.68 of the cells at 255, none below 213.
        assert!(white > 0.6, "share of 255 after the spike: {white}");
        assert!(cells(&f).iter().all(|&g| g >= 213), "every cell near white");
    }

    #[test]
    fn saturate_follows_the_log_law() {
        let mut d: Vec<u8> = (0..=255).collect();
        // 6 dB of a 60 dB range: +25.5 grey levels, rounded.
        saturate(&mut d, 6.0, 60.0);
        assert_eq!(d[0], 26);
        assert_eq!(d[100], 126);
        assert_eq!(d[229], 255);
        assert_eq!(d[255], 255);
        assert!(d.windows(2).all(|w| w[0] <= w[1]), "monotonic");
    }

    #[test]
    fn blank_frame_has_no_returns() {
        let (cfg, mut f) = rendered();
        assert!(cells(&f).iter().any(|&g| g > 0));
        let (az, pose) = (f.beam_azimuth_rad, f.pose_ned);
        apply(
            SensorFaultKind::Blank,
            &mut f,
            &SensorFaultParams::from_config(&cfg),
            1,
            0,
        );
        assert!(f.data.iter().all(|&g| g == 0), "no cell above 0");
        assert_eq!(f.beam_azimuth_rad, az, "geometry kept");
        assert_eq!(f.pose_ned, pose, "pose kept");
        assert_eq!(f.n_beams as usize, NB);
    }

    #[test]
    fn missing_beams_are_zero_in_their_block_and_untouched_elsewhere() {
        let (p, orig, f) = with_fault(SensorFaultKind::Beams, 0);
        let blocks = beam_blocks(
            NB,
            p.beams_block_width,
            p.beams_block_count,
            mix_seed(1, TAG_BEAMS),
        );
        assert_eq!(blocks.len(), 1);
        assert_eq!(blocks[0].len(), 64);
        let in_block = |b: usize| blocks.iter().any(|r| r.contains(&b));
        for bin in 0..NR {
            for beam in 0..NB {
                let i = bin * NB + beam;
                if in_block(beam) {
                    assert_eq!(f.data[i], 0, "bin {bin} beam {beam}");
                } else {
                    assert_eq!(f.data[i], orig[i], "bin {bin} beam {beam}");
                }
            }
        }
        // The block was not already dark: the fault removed returns.
        assert!((0..NR).any(|bin| blocks[0].clone().any(|b| orig[bin * NB + b] > 0)));
        // Same seed, same block (a dead block stays put for the run); the
        // ping number does not move it.
        let mut g = rendered().1;
        apply(SensorFaultKind::Beams, &mut g, &p, 1, 99);
        assert_eq!(g.data[..], f.data[..]);
        // Several blocks, one clamped to the fan.
        let b = beam_blocks(10, 40, 3, 5);
        assert!(b.iter().all(|r| *r == (0..10)), "{b:?}");
    }

    #[test]
    fn interference_adds_bright_stripes() {
        let (p, orig, f) = with_fault(SensorFaultKind::Interference, 7);
        // Arcs: whole rows (every beam) at >= 200 that were not before.
        let bright_row = |d: &[u8], bin: usize| {
            d[bin * NB..(bin + 1) * NB]
                .iter()
                .all(|&g| g >= INTERFERENCE_GREY_MIN)
        };
        let new_rows = (0..NR)
            .filter(|&bin| bright_row(&f.data, bin) && !bright_row(&orig, bin))
            .count();
        assert!(
            (INTERFERENCE_THICKNESS_BINS..=3 * INTERFERENCE_THICKNESS_BINS).contains(&new_rows),
            "arc rows {new_rows}"
        );
        // Nothing got darker; streak cells brightened outside the arcs.
        let mut brightened = 0;
        for bin in 0..NR {
            for beam in 0..NB {
                let i = bin * NB + beam;
                assert!(f.data[i] >= orig[i]);
                if f.data[i] > orig[i] && !bright_row(&f.data, bin) {
                    assert!(f.data[i] >= INTERFERENCE_GREY_MIN);
                    brightened += 1;
                }
            }
        }
        assert!(brightened > 100, "streak cells {brightened}");
        // Deterministic for (seed, ping); another ping moves the stripes.
        let mut g = rendered().1;
        apply(SensorFaultKind::Interference, &mut g, &p, 1, 7);
        assert_eq!(g.data[..], f.data[..]);
        let mut h = rendered().1;
        apply(SensorFaultKind::Interference, &mut h, &p, 1, 8);
        assert_ne!(h.data[..], f.data[..]);
    }

    #[test]
    fn random_share_is_seeded_and_about_right() {
        assert_eq!(random_fault(0.0, 1, 5), None);
        let hits: Vec<_> = (0..20_000)
            .filter_map(|k| random_fault(0.01, 1, k))
            .collect();
        assert!((150..250).contains(&hits.len()), "{} of 20000", hits.len());
        for k in SensorFaultKind::ALL {
            assert!(hits.contains(k), "{k} drawn");
        }
        let again: Vec<_> = (0..20_000)
            .filter_map(|k| random_fault(0.01, 1, k))
            .collect();
        assert_eq!(hits, again);
        let other: Vec<_> = (0..20_000)
            .filter_map(|k| random_fault(0.01, 2, k))
            .collect();
        assert_ne!(hits, other);
        assert_eq!(
            (0..100).filter_map(|k| random_fault(1.0, 3, k)).count(),
            100
        );
    }

    #[test]
    fn plan_reports_window_start_and_end_once() {
        let cfg = t1_with_blank_window(1.0, 1.0);
        let mut plan = SensorFaultPlan::new(&cfg, 0);
        assert!(!plan.is_off());
        let ms = 1_000_000u64;
        let mut log = Vec::new();
        for (k, t) in [0u64, 800, 1600, 2400, 3200].iter().enumerate() {
            let f = plan.fault_at(t * ms, k as u64);
            let r = plan.commit(t * ms, f);
            log.push((f.map(|x| x.0), r.started, r.ended));
        }
        use SensorFaultKind::Blank;
        assert_eq!(
            log,
            vec![
                (None, vec![], vec![]),
                (None, vec![], vec![]),
                (Some(Blank), vec![0], vec![]),
                (None, vec![], vec![0]),
                (None, vec![], vec![]),
            ]
        );
        assert_eq!(
            plan.describe(Blank, FaultCause::Window(0), 2),
            "fault: blank frames 1 s + 1 s"
        );
        assert_eq!(plan.describe_end(0), "fault end: blank frames 1 s + 1 s");
        let off = SensorFaultPlan::new(&Config::for_scenario("T1", &[]).unwrap(), 0);
        assert!(off.is_off());
        assert_eq!(off.fault_at(0, 0), None);
    }
}
