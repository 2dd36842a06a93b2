//! Validity from the image's evidence (beyond the thesis; issue 16 item 1,
//! ARCHITECTURE.md §12). The thesis accepts any fit that converged; an
//! all-white frame then "is" a cage at 0.03 m. Here a detection must also be
//! supported by the image:
//!
//! * the frame holds an image: not blank (almost no pixel of the fan above
//!   0) and not saturated (a gain spike: most of the fan at full scale);
//! * the thresholded image is sparse, as a scene of posts and net is: a
//!   frame whose fan is largely white after the threshold (noise, a gain
//!   change) carries no circle;
//! * the fitted circle is supported: white pixels within a band around it
//!   over an angular span of the circle (the posts and net it explains),
//!   and the band is brighter than the water just outside it, between it
//!   and the sonar.
//!
//! Plain functions on the canvases, unit tested on synthetic frames.

use crate::blobs::Blob;
use crate::canvas::GrayCanvas;
use shared_types::invalid_reason;

/// Grey level counted as full scale.
pub const SATURATED_GREY: u8 = 250;
/// Angular bins of the support test around the circle.
const SUPPORT_BINS: usize = 720;

/// Counts of the grey canvas.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameStats {
    /// Pixels of the sonar's fan (the converter's count, or the whole
    /// canvas for a canvas read from a file).
    pub fan_px: usize,
    /// Fan pixels above 0.
    pub nonzero_px: usize,
    /// Pixels at or above [`SATURATED_GREY`].
    pub saturated_px: usize,
    /// Brightest pixel.
    pub max_grey: u8,
}

/// Counts the canvas. `fan_px`: pixels of the fan, if known (else the whole
/// canvas counts: a canvas read from a file does not say where its fan is).
pub fn frame_stats(gray: &GrayCanvas, fan_px: Option<usize>) -> FrameStats {
    let mut nonzero = 0usize;
    let mut sat = 0usize;
    let mut max = 0u8;
    for &v in gray.data() {
        nonzero += usize::from(v > 0);
        sat += usize::from(v >= SATURATED_GREY);
        max = max.max(v);
    }
    FrameStats {
        fan_px: fan_px.unwrap_or(gray.data().len()).max(1),
        nonzero_px: nonzero,
        saturated_px: sat,
        max_grey: max,
    }
}

/// [`frame_stats`] from the canvas's grey histogram (`bilateral::
/// grey_histogram`), for a detector that counts the histogram anyway (the
/// CFAR threshold): one pass over the frame instead of two.
pub fn frame_stats_of(hist: &[u64; 256], fan_px: Option<usize>) -> FrameStats {
    let total: u64 = hist.iter().sum();
    let count = |h: &[u64]| usize::try_from(h.iter().sum::<u64>()).unwrap_or(usize::MAX);
    FrameStats {
        fan_px: fan_px
            .unwrap_or(usize::try_from(total).unwrap_or(usize::MAX))
            .max(1),
        nonzero_px: count(&hist[1..]),
        saturated_px: count(&hist[usize::from(SATURATED_GREY)..]),
        max_grey: hist.iter().rposition(|&c| c > 0).unwrap_or(0) as u8,
    }
}

/// The frame-level reason a frame carries no cage: blank (fewer than
/// `blank_share` of the fan above 0 and nothing reaching the detection
/// threshold `xi`: a dark frame with a few strong returns is not blank) or
/// saturated (more than `saturated_share` of it at full scale). A share of 0
/// turns its test off.
pub fn frame_reason(
    st: &FrameStats,
    blank_share: f64,
    saturated_share: f64,
    xi: u8,
) -> Option<u32> {
    let fan = st.fan_px as f64;
    if blank_share > 0.0 && (st.nonzero_px as f64) < blank_share * fan && st.max_grey <= xi {
        return Some(invalid_reason::BLANK);
    }
    if saturated_share > 0.0 && st.saturated_px as f64 > saturated_share * fan {
        return Some(invalid_reason::SATURATED);
    }
    None
}

/// How well the image supports a fitted circle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Support {
    /// Angular bins (of 720) whose circle point lies in the fan.
    pub visible_bins: u32,
    /// Of those, bins with a white pixel within the band.
    pub supported_bins: u32,
    /// Mean grey in the band over the supported bins.
    pub band_mean: f64,
    /// Mean grey of the water just outside the circle (towards the sonar on
    /// the near side), over the same bins.
    pub outer_mean: f64,
}

impl Support {
    /// Angular span of the supported bins, degrees.
    pub fn span_deg(&self) -> f64 {
        f64::from(self.supported_bins) * 360.0 / SUPPORT_BINS as f64
    }

    /// Band minus outside, grey levels.
    pub fn contrast(&self) -> f64 {
        self.band_mean - self.outer_mean
    }
}

/// The support of the circle (centre `c`, radius `r_px`) in the binary
/// and grey canvases: white pixels within ±`band_px`, the band's grey
/// against the ring from `band_px + gap_px` to `band_px + gap_px + ring_px`
/// outside it.
pub fn circle_support(
    gray: &GrayCanvas,
    binary: &GrayCanvas,
    c: [f64; 2],
    r_px: f64,
    band_px: f64,
    gap_px: f64,
    ring_px: f64,
) -> Support {
    let (w, h) = (gray.width() as isize, gray.height() as isize);
    let at = |img: &GrayCanvas, x: f64, y: f64| -> Option<u8> {
        let (xi, yi) = (x.round() as isize, y.round() as isize);
        (xi >= 0 && yi >= 0 && xi < w && yi < h).then(|| img.get(xi as usize, yi as usize))
    };
    let band = band_px.max(0.5).ceil() as i32;
    let (mut vis, mut sup) = (0u32, 0u32);
    let (mut band_sum, mut band_n, mut out_sum, mut out_n) = (0.0, 0usize, 0.0, 0usize);
    for k in 0..SUPPORT_BINS {
        let th = std::f64::consts::TAU * k as f64 / SUPPORT_BINS as f64;
        let (s, co) = th.sin_cos();
        let (px, py) = (c[0] + r_px * co, c[1] + r_px * s);
        if at(gray, px, py).is_none_or(|v| v == 0) {
            continue; // off the canvas or outside the fan
        }
        vis += 1;
        let mut white = false;
        let (mut bs, mut bn) = (0.0, 0usize);
        for d in -band..=band {
            let rr = r_px + f64::from(d);
            let (x, y) = (c[0] + rr * co, c[1] + rr * s);
            if let (Some(g), Some(b)) = (at(gray, x, y), at(binary, x, y)) {
                white |= b != 0;
                bs += f64::from(g);
                bn += 1;
            }
        }
        if !white {
            continue;
        }
        sup += 1;
        band_sum += bs;
        band_n += bn;
        let mut d = band_px + gap_px;
        while d <= band_px + gap_px + ring_px {
            let rr = r_px + d;
            if let Some(g) = at(gray, c[0] + rr * co, c[1] + rr * s).filter(|g| *g > 0) {
                out_sum += f64::from(g);
                out_n += 1;
            }
            d += 1.0;
        }
    }
    Support {
        visible_bins: vis,
        supported_bins: sup,
        band_mean: if band_n > 0 {
            band_sum / band_n as f64
        } else {
            0.0
        },
        outer_mean: if out_n > 0 {
            out_sum / out_n as f64
        } else {
            0.0
        },
    }
}

/// The band ±`band_px` about a circle of radius `r_px`: `holds(dx, dy)` is
/// exactly `(dx.hypot(dy) - r_px).abs() <= band_px`, with libm's `hypot`
/// (a fifth of the acquisition's time) called only for offsets whose
/// squared length lies within 1e-9 of the band's edges (the rest are
/// certainly in or out).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Band {
    r_px: f64,
    band_px: f64,
    /// Squared radii certainly outside (below `out_lo2`, above `out_hi2`)
    /// and certainly inside (`in_lo2`..`in_hi2`) the band.
    out_lo2: f64,
    out_hi2: f64,
    in_lo2: f64,
    in_hi2: f64,
    /// A finite, nonnegative radius and band (else the exact test alone).
    fast: bool,
}

impl Band {
    pub(crate) fn new(r_px: f64, band_px: f64) -> Self {
        const MARGIN: f64 = 1e-9;
        let lo = (r_px - band_px).max(0.0);
        let hi = r_px + band_px;
        Self {
            r_px,
            band_px,
            out_lo2: lo * lo * (1.0 - MARGIN),
            out_hi2: hi * hi * (1.0 + MARGIN),
            in_lo2: lo * lo * (1.0 + MARGIN),
            in_hi2: hi * hi * (1.0 - MARGIN),
            fast: r_px.is_finite() && band_px.is_finite() && r_px >= 0.0 && band_px >= 0.0,
        }
    }

    #[inline]
    pub(crate) fn holds(&self, dx: f64, dy: f64) -> bool {
        if self.fast {
            let d2 = dx * dx + dy * dy;
            if !(d2 >= self.out_lo2 && d2 <= self.out_hi2) {
                // Certainly out (or NaN, which the exact test rejects too).
                return false;
            }
            if d2 > self.in_lo2 && d2 < self.in_hi2 {
                return true;
            }
        }
        (dx.hypot(dy) - self.r_px).abs() <= self.band_px
    }
}

/// Blobs with a pixel within ±`band_px` of the circle (centre `c`, radius
/// `r_px`), each weighted min(1, area / `full_weight_area_px`): how many
/// separate returns (posts, net patches) the circle explains. A circle along
/// one long band counts it once; a circle through the posts counts each.
pub fn blobs_on_circle(
    blobs: &[Blob],
    c: [f64; 2],
    r_px: f64,
    band_px: f64,
    full_weight_area_px: f64,
) -> f64 {
    let band = Band::new(r_px, band_px);
    blobs
        .iter()
        .filter(|b| b.pixels().any(|q| band.holds(q[0] - c[0], q[1] - c[1])))
        .map(|b| (f64::from(b.area) / full_weight_area_px.max(1.0)).min(1.0))
        .sum()
}

/// Returns on the circle (centre `c`, radius `r_px`, band ±`band_px`)
/// spaced as the posts are: the largest number of sites of one lattice of
/// step `spacing_rad` (2π / post count) occupied by a blob whose angle
/// around the centre sits on the site within ±`tol_rad` (each site counts
/// once). Each blob's angle is that of its pixels in the band.
/// The posts of a cage line up on the lattice; fish, the tether and
/// particles that a circle happens to pass through do not. With
/// `max_elongation` > 0 only compact blobs count (a post's return, not a
/// fish's streak: Section 7.1's pole detection by shape). Also returns the
/// lattice's phase: the angle (rad, around `c`, canvas axes) of one of its
/// sites.
pub fn lattice_returns(blobs: &[Blob], c: [f64; 2], l: &Lattice) -> (u32, f64) {
    if !(l.spacing_rad.is_finite() && l.spacing_rad > 0.0) {
        return (0, 0.0);
    }
    let angles = return_angles(blobs, c, l.r_px, l.band_px, l.max_elongation);
    best_lattice(&angles, l.spacing_rad, l.tol_rad)
}

/// The post lattice a circle's returns are counted on
/// ([`lattice_returns`], [`lattice_phase`]): a circle of radius `r_px`, its
/// band ±`band_px`, sites every `spacing_rad` (2π / post count) within
/// ±`tol_rad`, only blobs at most `max_elongation` long for their width (0:
/// every blob).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lattice {
    /// Radius of the circle, px.
    pub r_px: f64,
    /// Half-width of its band, px.
    pub band_px: f64,
    /// Step between sites, rad.
    pub spacing_rad: f64,
    /// Angular tolerance of a site, rad.
    pub tol_rad: f64,
    /// Largest major/minor axis ratio of a post's blob (0 = off).
    pub max_elongation: f64,
    /// The sonar's beam, which widens a far post's return across the
    /// beams ([`compact_return`]); None: no widening allowed.
    pub beam: Option<Beam>,
}

/// The sonar's horizontal beam on the canvas (issue 36 item 1): a point at
/// range R (px) returns across about R · `width_rad` (the −3 dB width) of
/// arc, so a post at the far side of the cage reads as long across the
/// beams as a fish's streak does near the sonar.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    /// The sonar's position on the canvas, px.
    pub sonar_px: [f64; 2],
    /// The −3 dB horizontal beam width, rad.
    pub width_rad: f64,
}

/// The canvas angle about `c` of each compact blob's pixels within
/// `band_px` of the circle of radius `r_px` (their circular mean), rad.
fn return_angles(
    blobs: &[Blob],
    c: [f64; 2],
    r_px: f64,
    band_px: f64,
    max_elongation: f64,
) -> Vec<f64> {
    let band = Band::new(r_px, band_px);
    blobs
        .iter()
        .filter(|b| max_elongation <= 0.0 || b.elongation() <= max_elongation)
        .filter_map(|b| {
            let (mut sx, mut sy, mut n) = (0.0, 0.0, 0u32);
            for q in b.pixels() {
                let (dx, dy) = (q[0] - c[0], q[1] - c[1]);
                if band.holds(dx, dy) {
                    // The pixel's unit vector (cos a, sin a) without atan2
                    // and sin_cos (a third of the lattice count's time);
                    // atan2(0, 0) = 0 at the centre itself.
                    let h = (dx * dx + dy * dy).sqrt();
                    if h > 0.0 {
                        sx += dx / h;
                        sy += dy / h;
                    } else {
                        sx += 1.0;
                    }
                    n += 1;
                }
            }
            (n > 0).then(|| sy.atan2(sx))
        })
        .collect()
}

/// The lattice site of angle `d` from the lattice's origin (step
/// `spacing_rad`, `sites` sites), and the offset from it, when within
/// `tol_rad` of one.
fn lattice_site(d: f64, spacing_rad: f64, tol_rad: f64, sites: i64) -> Option<(i64, f64)> {
    let d = d.rem_euclid(std::f64::consts::TAU);
    [d, d - std::f64::consts::TAU].into_iter().find_map(|d| {
        let k = (d / spacing_rad).round();
        let off = d - k * spacing_rad;
        (off.abs() <= tol_rad).then(|| ((k as i64).rem_euclid(sites), off))
    })
}

/// [`lattice_returns`] on the returns' angles.
fn best_lattice(angles: &[f64], spacing_rad: f64, tol_rad: f64) -> (u32, f64) {
    // Each lattice site counts once: a post is one return, and a school of
    // fish whose blobs crowd one site (or a post split in two) is not
    // several posts.
    let sites = lattice_sites(spacing_rad);
    let mut occupied: Vec<i64> = Vec::with_capacity(angles.len());
    let mut best = (0u32, 0.0f64);
    for a0 in angles {
        occupied.clear();
        occupied.extend(
            angles
                .iter()
                .filter_map(|a| lattice_site(*a - a0, spacing_rad, tol_rad, sites).map(|(k, _)| k)),
        );
        occupied.sort_unstable();
        occupied.dedup();
        if occupied.len() as u32 > best.0 {
            best = (occupied.len() as u32, *a0);
        }
    }
    best
}

fn lattice_sites(spacing_rad: f64) -> i64 {
    ((std::f64::consts::TAU / spacing_rad).round() as i64).max(1)
}

/// The phase of the post lattice on the circle (centre `c`, radius
/// `r_px`; arguments as [`lattice_returns`]): the canvas angle of one of
/// its sites, in [0, `spacing_rad`), placed by all the returns on it (the
/// lattice [`lattice_returns`] finds, moved by the mean offset of the
/// returns from their sites), and the sites occupied; `None` with fewer
/// than two. Issue 16 item 6: guidance places the posts it remembers on
/// this lattice, not on the map's layout.
pub fn lattice_phase(blobs: &[Blob], c: [f64; 2], l: &Lattice) -> Option<(f64, u32)> {
    lattice_phase_with(blobs, &[], c, l)
}

/// [`lattice_phase`] placed by the compact blobs on the circle and also by
/// `peaks` (canvas px: the returns the threshold missed,
/// [`local_return_peaks`]), each one return: one blob post alone leaves
/// the phase to its blob's centroid, whose error is the far sites' error
/// times nothing less than one (the sites' offsets are angles about `c`).
pub fn lattice_phase_with(
    blobs: &[Blob],
    peaks: &[[f64; 2]],
    c: [f64; 2],
    l: &Lattice,
) -> Option<(f64, u32)> {
    let (spacing_rad, tol_rad) = (l.spacing_rad, l.tol_rad);
    if !(spacing_rad.is_finite() && spacing_rad > 0.0) {
        return None;
    }
    let mut angles = return_angles(blobs, c, l.r_px, l.band_px, l.max_elongation);
    angles.extend(peaks.iter().map(|p| (p[1] - c[1]).atan2(p[0] - c[0])));
    let (n, a0) = best_lattice(&angles, spacing_rad, tol_rad);
    if n < 2 {
        return None;
    }
    let sites = lattice_sites(spacing_rad);
    let offsets: Vec<f64> = angles
        .iter()
        .filter_map(|a| lattice_site(*a - a0, spacing_rad, tol_rad, sites).map(|(_, off)| off))
        .collect();
    let mean = offsets.iter().sum::<f64>() / offsets.len().max(1) as f64;
    Some(((a0 + mean).rem_euclid(spacing_rad), n))
}

/// Sites of the lattice (step `spacing_rad`, one site at `phase_rad`) on the
/// circle (centre `c`, radius `r_px`) that lie in the sonar's fan (a
/// nonzero pixel of `gray`): where a post would be seen if it were there.
pub fn visible_sites(
    gray: &GrayCanvas,
    c: [f64; 2],
    r_px: f64,
    spacing_rad: f64,
    phase_rad: f64,
) -> u32 {
    if !(spacing_rad.is_finite() && spacing_rad > 0.0) {
        return 0;
    }
    let sites = ((std::f64::consts::TAU / spacing_rad).round() as i64).max(1);
    let (w, h) = (gray.width() as f64, gray.height() as f64);
    (0..sites)
        .filter(|k| {
            let a = phase_rad + *k as f64 * spacing_rad;
            let (x, y) = (c[0] + r_px * a.cos(), c[1] + r_px * a.sin());
            x >= 0.0 && y >= 0.0 && x < w && y < h && gray.get(x as usize, y as usize) > 0
        })
        .count() as u32
}

/// Side of the mean that smooths the speckle before [`local_returns`]
/// reads it, px.
const LOCAL_BOX_PX: i64 = 5;

/// The least robust standard deviation of the water [`local_returns`]
/// divides by, grey (a flat synthetic water has none).
const LOCAL_MIN_SIGMA_GREY: f64 = 2.0;

/// Returns the threshold missed (issue 36 item 1: evidence that scales
/// with the image): the sites of the lattice (phase `phase_rad`, as
/// [`lattice_returns`] found it around `c`) in the fan with no blob
/// within the band of them where the water around the site shows a post
/// ([`LocalTest`]: its brightest 5 × 5 mean near the site stands `z`
/// robust standard deviations above the water 2–4 bands around it, and
/// its half-maximum region is a post's, compact and small). The water's
/// statistics are the site's own (its range and bearing), so a post that
/// stands out to the eye counts at any display gain, dynamic range or
/// noise level, where a fan-wide ξ set for the brightest water misses it.
///
/// Less the circle's own background rate: the same test at the midpoints
/// between the sites (a compact blob on one counts as a hit there too). A
/// cage puts nothing between its posts; a circle through a school of fish
/// or clutter crosses as many faint returns between the sites as on
/// them, and those are not evidence of posts.
pub fn local_returns(
    gray: &GrayCanvas,
    blobs: &[Blob],
    c: [f64; 2],
    l: &Lattice,
    phase_rad: f64,
    z: f64,
) -> u32 {
    let half_band = 0.5 * l.band_px.max(2.0);
    let (peaks, background) = local_return_peaks(gray, blobs, c, l, phase_rad, z, half_band);
    (peaks.len() as u32).saturating_sub(background)
}

/// The returns of [`local_returns`] before the background is subtracted,
/// their peaks taken up to `peak_reach_px` from each site (at most the
/// lattice's band; [`local_returns`] half of it): each hit's peak (the
/// brightest box mean's centre, canvas px), in site order, and the hits
/// between the sites (0 where no site has one).
pub fn local_return_peaks(
    gray: &GrayCanvas,
    blobs: &[Blob],
    c: [f64; 2],
    l: &Lattice,
    phase_rad: f64,
    z: f64,
    peak_reach_px: f64,
) -> (Vec<[f64; 2]>, u32) {
    if !(l.spacing_rad.is_finite() && l.spacing_rad > 0.0 && phase_rad.is_finite() && z > 0.0) {
        return (Vec::new(), 0);
    }
    let sites = lattice_sites(l.spacing_rad);
    let angles = return_angles(blobs, c, l.r_px, l.band_px, l.max_elongation);
    let taken_at = |offset: f64| -> Vec<i64> {
        angles
            .iter()
            .filter_map(|a| {
                lattice_site(*a - phase_rad - offset, l.spacing_rad, l.tol_rad, sites).map(|s| s.0)
            })
            .collect()
    };
    let mut test = LocalTest::new(gray, l.band_px, peak_reach_px, z, l.max_elongation, l.beam);
    let mut hits = |offset: f64| -> (Vec<[f64; 2]>, u32) {
        let taken = taken_at(offset);
        let (mut peaks, mut blobs_on) = (Vec::new(), 0);
        for k in 0..sites {
            let a = phase_rad + offset + k as f64 * l.spacing_rad;
            let at = [c[0] + l.r_px * a.cos(), c[1] + l.r_px * a.sin()];
            if taken.contains(&k) {
                // A compact blob on it: a return the lattice counts (at a
                // site), or clutter (between the sites).
                blobs_on += u32::from(offset != 0.0);
            } else if let Some(Some(p)) = test.site(blobs, at) {
                // None: outside the fan, or on a blob that is no post (the
                // net's band, a fish's streak: too elongated for the
                // lattice).
                peaks.push(p);
            }
        }
        (peaks, blobs_on)
    };
    let (on_sites, _) = hits(0.0);
    if on_sites.is_empty() {
        return (on_sites, 0);
    }
    let (between, blobs_between) = hits(0.5 * l.spacing_rad);
    (on_sites, between.len() as u32 + blobs_between)
}

/// The local test of [`local_returns`] at one place of the canvas, with
/// its buffers.
struct LocalTest<'a> {
    gray: &'a GrayCanvas,
    /// The lattice's band, at least 2 px.
    rho: f64,
    /// How far from the place its return's peak may lie, px (at most the
    /// band: the water's annulus starts at two).
    peak_reach_px: f64,
    z: f64,
    max_elongation: f64,
    beam: Option<Beam>,
    /// The window's integral image (the box means), reused per place.
    integral: Vec<u32>,
    water: Vec<f64>,
}

impl<'a> LocalTest<'a> {
    fn new(
        gray: &'a GrayCanvas,
        band_px: f64,
        peak_reach_px: f64,
        z: f64,
        max_elongation: f64,
        beam: Option<Beam>,
    ) -> Self {
        let rho = band_px.max(2.0);
        Self {
            gray,
            rho,
            peak_reach_px: peak_reach_px.min(rho),
            z,
            max_elongation,
            beam,
            integral: Vec::new(),
            water: Vec::new(),
        }
    }

    /// At `at` (px): None outside the fan, on a blob's pixels or without
    /// enough water around it; else the peak of a post's return standing
    /// there (canvas px), if one does.
    fn site(&mut self, blobs: &[Blob], at: [f64; 2]) -> Option<Option<[f64; 2]>> {
        let gray = self.gray;
        let (sx, sy) = (at[0], at[1]);
        if !(sx.is_finite() && sy.is_finite()) {
            return None;
        }
        let (w, h) = (gray.width() as i64, gray.height() as i64);
        let (xi, yi) = (sx.round() as i64, sy.round() as i64);
        if xi < 0 || yi < 0 || xi >= w || yi >= h || gray.get(xi as usize, yi as usize) == 0 {
            return None;
        }
        let rho = self.rho;
        if blobs.iter().any(|b| b.any_pixel_within([sx, sy], rho)) {
            return None;
        }
        let (r_in, r_out) = (2.0 * rho, 4.0 * rho);
        let reach = r_out.ceil() as i64;
        let half_box = LOCAL_BOX_PX / 2;
        let side = (2 * (reach + half_box) + 2) as usize;
        self.integral.resize(side * side, 0);
        let integral = &mut self.integral;
        // integral[(y + 1) * side + (x + 1)]: the sum over the window's
        // pixels before (x, y), from its corner (x0, y0).
        let (x0, y0) = (xi - reach - half_box, yi - reach - half_box);
        let px = |x: i64, y: i64| -> u32 {
            if x < 0 || y < 0 || x >= w || y >= h {
                0
            } else {
                u32::from(gray.get(x as usize, y as usize))
            }
        };
        for v in 0..side - 1 {
            let mut row = 0u32;
            for u in 0..side - 1 {
                row += px(x0 + u as i64, y0 + v as i64);
                integral[(v + 1) * side + u + 1] = integral[v * side + u + 1] + row;
            }
        }
        let integral = &self.integral;
        let boxed = |x: i64, y: i64| -> f64 {
            if (x - xi).abs() > reach || (y - yi).abs() > reach {
                return f64::NEG_INFINITY; // beyond the window
            }
            // The box of side LOCAL_BOX_PX centred on (x, y), window coords.
            let (u0, v0) = ((x - half_box - x0) as usize, (y - half_box - y0) as usize);
            let (u1, v1) = (u0 + LOCAL_BOX_PX as usize, v0 + LOCAL_BOX_PX as usize);
            let s = integral[v1 * side + u1] + integral[v0 * side + u0]
                - integral[v0 * side + u1]
                - integral[v1 * side + u0];
            f64::from(s) / (LOCAL_BOX_PX * LOCAL_BOX_PX) as f64
        };
        let water = &mut self.water;
        water.clear();
        let mut peak = (0.0f64, 0i64, 0i64);
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let (x, y) = (xi + dx, yi + dy);
                if x < 0 || y < 0 || x >= w || y >= h || gray.get(x as usize, y as usize) == 0 {
                    continue;
                }
                let d = ((dx * dx + dy * dy) as f64).sqrt();
                // Boxes centred within half a band of the site (a post
                // beside the site, as the blob lattice's tolerance would
                // miss it, is not taken).
                if d <= self.peak_reach_px {
                    let v = boxed(x, y);
                    if v > peak.0 {
                        peak = (v, dx, dy);
                    }
                } else if d >= r_in && d <= r_out {
                    water.push(boxed(x, y));
                }
            }
        }
        if water.len() < 40 {
            return None;
        }
        water.sort_by(f64::total_cmp);
        let q = |p: f64| water[((water.len() - 1) as f64 * p).round() as usize];
        let sigma = ((q(0.75) - q(0.25)) / 1.349).max(LOCAL_MIN_SIGMA_GREY);
        let median = q(0.5);
        let post = peak.0 >= median + self.z * sigma
            && compact_return(
                &boxed,
                [xi + peak.1, yi + peak.2],
                r_in,
                0.5 * (peak.0 + median),
                self.max_elongation,
                self.beam,
            );
        Some(post.then_some([(xi + peak.1) as f64, (yi + peak.2) as f64]))
    }
}

/// Largest elongation of a local return's half-maximum region in the box
/// means (the 5 × 5 mean rounds every shape: a post's return reads 1–1.5,
/// a fish's streak across the beams 2 or more), when the lattice itself
/// has no limit.
const LOCAL_MAX_ELONGATION: f64 = 2.0;

/// A post's local return as long for its width as it may read before the
/// beam widens it ([`compact_return`]: 1–1.5 near the sonar).
const LOCAL_POST_ELONGATION: f64 = 1.5;

/// The most a widened local return may be long for its width (or the
/// lattice's `max_elongation`, if less). Measured: posts 14–15 m off read
/// 2.0–2.6 in the box means; a fish's streak 0.6 m long (24 px) and 3 px
/// thick 450–500 px off reads more (one 0.4 m long reads about as long as
/// a widened post: shape alone cannot tell them apart there).
const LOCAL_WIDE_MAX_ELONGATION: f64 = 2.6;

/// Largest angle between a local return's long axis and the sonar's arc
/// through it for the beam's widening to count ([`compact_return`]), rad.
const BEAM_AXIS_TOL_RAD: f64 = 0.5;

/// The local return whose brightest box mean is at `peak` (canvas px) is
/// a post's: the 4-connected region of box means at least `level` around
/// it stays inside the disc of radius `r_in` about the peak (a fish's
/// streak or the net's band runs out of it) and is at most
/// `max_elongation` (the lattice's, [`LOCAL_MAX_ELONGATION`] where that is
/// 0 or looser) long for its width, by its second moments. With `beam`,
/// a region long across the beams (its long axis within
/// [`BEAM_AXIS_TOL_RAD`] of the sonar's arc) may be as long as a post's
/// shape ([`LOCAL_POST_ELONGATION`]) widened by a point's spread there,
/// √(1 + σ_b² / σ_0²) (σ_b the beam's spread at the peak's range, its −3
/// dB width over 2.355; σ_0² what a post's return is as wide as without
/// it, the 5 × 5 box and the band each a uniform width: (5² + (r_in /
/// 2)²) / 12), at most the lattice's `max_elongation`
/// ([`LOCAL_WIDE_MAX_ELONGATION`] without one). A post 14–15 m off reads
/// 2.0–2.6 long across the beams (a 1° beam) where one at 3 m reads
/// 1–1.5; a fish is widened as much, so the cap stands.
fn compact_return(
    boxed: &dyn Fn(i64, i64) -> f64,
    peak: [i64; 2],
    r_in: f64,
    level: f64,
    max_elongation: f64,
    beam: Option<Beam>,
) -> bool {
    let reach = r_in.floor() as i64;
    let side = (2 * reach + 1) as usize;
    let mut seen = vec![false; side * side];
    let idx = |dx: i64, dy: i64| ((dy + reach) as usize) * side + (dx + reach) as usize;
    let mut stack = vec![[0i64, 0i64]];
    seen[idx(0, 0)] = true;
    let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy) = (0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0);
    while let Some([dx, dy]) = stack.pop() {
        if ((dx * dx + dy * dy) as f64).sqrt() >= r_in - 1.0 {
            return false; // runs out of the post's disc
        }
        let (fx, fy) = (dx as f64, dy as f64);
        n += 1.0;
        sx += fx;
        sy += fy;
        sxx += fx * fx;
        syy += fy * fy;
        sxy += fx * fy;
        for [ex, ey] in [[1, 0], [-1, 0], [0, 1], [0, -1]] {
            let (ux, uy) = (dx + ex, dy + ey);
            let (x, y) = (peak[0] + ux, peak[1] + uy);
            if ux.abs() > reach || uy.abs() > reach || seen[idx(ux, uy)] {
                continue;
            }
            seen[idx(ux, uy)] = true;
            if boxed(x, y) >= level {
                stack.push([ux, uy]);
            }
        }
    }
    let (mx, my) = (sx / n, sy / n);
    let (cxx, cyy, cxy) = (sxx / n - mx * mx, syy / n - my * my, sxy / n - mx * my);
    let tr = cxx + cyy;
    let disc = ((cxx - cyy).powi(2) + 4.0 * cxy * cxy).sqrt();
    let (l1, l2) = (0.5 * (tr + disc), (0.5 * (tr - disc)).max(1.0 / 12.0));
    let mut limit = if max_elongation > 0.0 {
        max_elongation.min(LOCAL_MAX_ELONGATION)
    } else {
        LOCAL_MAX_ELONGATION
    };
    if let Some(b) = beam {
        let (px, py) = (peak[0] as f64 + mx, peak[1] as f64 + my);
        let (sx, sy) = (px - b.sonar_px[0], py - b.sonar_px[1]);
        let range_px = sx.hypot(sy);
        // The long axis's angle, and the arc's (across the line of sight).
        let axis = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
        let arc = sx.atan2(-sy);
        let off = (axis - arc).rem_euclid(std::f64::consts::PI);
        let off = off.min(std::f64::consts::PI - off);
        if range_px > 0.0 && off <= BEAM_AXIS_TOL_RAD {
            let sigma_b = range_px * b.width_rad.max(0.0) / 2.355;
            let rho = 0.5 * r_in;
            let sigma0_sq = ((LOCAL_BOX_PX * LOCAL_BOX_PX) as f64 + rho * rho) / 12.0;
            let widening = (1.0 + sigma_b * sigma_b / sigma0_sq).sqrt();
            // A post's own shape widened, never more than a blob post may
            // be long: the beam widens a fish as much as a post.
            let cap = if max_elongation > 0.0 {
                max_elongation.min(LOCAL_WIDE_MAX_ELONGATION)
            } else {
                LOCAL_WIDE_MAX_ELONGATION
            };
            limit = limit.max((LOCAL_POST_ELONGATION * widening).min(cap));
        }
    }
    (l1 / l2).sqrt() <= limit
}

/// Share of the fan that is white in the binary canvas.
pub fn white_share(binary: &GrayCanvas, fan_px: usize) -> f64 {
    let white = binary.data().iter().filter(|v| **v != 0).count();
    white as f64 / fan_px.max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_compact_blobs_count_as_posts_on_the_lattice() {
        // Six returns on a circle of 150 px around (256, 300) at the posts'
        // 18° spacing: three disks (posts) and three 40 × 5 px streaks
        // across the radius's normal (fish broadside).
        let mut c = canvas(0);
        let (cx, cy, r) = (256.0f64, 300.0f64, 150.0f64);
        for k in 0..6 {
            let a = (k as f64 * 18.0 - 45.0).to_radians();
            let (px, py) = (cx + r * a.cos(), cy + r * a.sin());
            let (tx, ty) = (-a.sin(), a.cos());
            for y in 0..c.height() {
                for x in 0..c.width() {
                    let (dx, dy) = (x as f64 - px, y as f64 - py);
                    let inside = if k % 2 == 0 {
                        dx.hypot(dy) <= 4.0
                    } else {
                        let along = dx * tx + dy * ty;
                        let across = dx * a.cos() + dy * a.sin();
                        along.abs() <= 20.0 && across.abs() <= 2.5
                    };
                    if inside {
                        let w = c.width();
                        c.data_mut()[y * w + x] = 255;
                    }
                }
            }
        }
        let blobs = crate::blobs::label_blobs(&c, 4, [256.0, 598.0]);
        assert_eq!(blobs.len(), 6);
        let mut el: Vec<f64> = blobs.iter().map(|b| b.elongation()).collect();
        el.sort_by(f64::total_cmp);
        assert!(el[..3].iter().all(|e| *e < 1.3), "{el:?}");
        assert!(el[3..].iter().all(|e| *e > 5.0), "{el:?}");
        let step = 18f64.to_radians();
        let count = |max_el| {
            lattice_returns(
                &blobs,
                [cx, cy],
                &Lattice {
                    r_px: r,
                    band_px: 8.0,
                    spacing_rad: step,
                    tol_rad: 0.05,
                    max_elongation: max_el,
                    beam: None,
                },
            )
            .0
        };
        assert_eq!(count(0.0), 6);
        assert_eq!(count(3.0), 3);
    }

    #[test]
    fn the_band_test_is_the_exact_one_at_and_away_from_its_edges() {
        let exact = |r: f64, b: f64, dx: f64, dy: f64| (dx.hypot(dy) - r).abs() <= b;
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for (r, b) in [
            (150.0, 8.0),
            (3.0, 5.0),
            (0.0, 0.0),
            (200.0, 0.5),
            (-4.0, 6.0),
        ] {
            let band = Band::new(r, b);
            for i in 0..20_000 {
                let a = next() * std::f64::consts::TAU;
                // Offsets spread over the plane, and on the band's edges
                // to within a few ulps.
                let h = if i % 2 == 0 {
                    next() * 2.0 * (r.abs() + b + 1.0)
                } else {
                    let edge = if i % 4 == 1 { r - b } else { r + b };
                    edge * (1.0 + (next() - 0.5) * 1e-14)
                };
                let (dx, dy) = (h * a.cos(), h * a.sin());
                assert_eq!(band.holds(dx, dy), exact(r, b, dx, dy), "{r} {b} {dx} {dy}");
            }
            assert!(!band.holds(f64::NAN, 0.0));
        }
        assert!(Band::new(1.0, f64::INFINITY).holds(1e300, 0.0));
    }

    #[test]
    fn the_lattice_phase_is_placed_by_every_post_on_it_not_by_one() {
        // Five posts (disks of 4 px) on a circle of 150 px around (256, 300)
        // at 7° + k·18°, each off its site by ±0.6° (their sum 0), and a
        // compact fish in the band 8° off the lattice.
        let mut c = canvas(0);
        let (cx, cy, r) = (256.0f64, 300.0f64, 150.0f64);
        let jitter = [0.6, -0.6, 0.3, -0.3, 0.0];
        let mut disk = |a_deg: f64| {
            let a = a_deg.to_radians();
            let (px, py) = (cx + r * a.cos(), cy + r * a.sin());
            for y in 0..c.height() {
                for x in 0..c.width() {
                    if (x as f64 - px).hypot(y as f64 - py) <= 4.0 {
                        c.set(x, y, 255);
                    }
                }
            }
        };
        for (k, j) in jitter.iter().enumerate() {
            disk(7.0 + 18.0 * (k as f64 + 1.0) + j);
        }
        disk(7.0 + 18.0 * 7.0 + 8.0);
        let blobs = crate::blobs::label_blobs(&c, 4, [256.0, 598.0]);
        assert_eq!(blobs.len(), 6);
        let step = 18f64.to_radians();
        let lat = Lattice {
            r_px: r,
            band_px: 8.0,
            spacing_rad: step,
            tol_rad: 0.05,
            max_elongation: 3.0,
            beam: None,
        };
        let (phase, n) = lattice_phase(&blobs, [cx, cy], &lat).unwrap();
        assert_eq!(n, 5);
        // Within 0.1° of 7° (a single post's angle is up to 0.6° off).
        assert!(
            (phase.to_degrees() - 7.0).abs() < 0.1,
            "{}",
            phase.to_degrees()
        );
        // One post is no lattice; no spacing, no phase.
        assert!(lattice_phase(&blobs[..1], [cx, cy], &lat).is_none());
        assert!(lattice_phase(
            &blobs,
            [cx, cy],
            &Lattice {
                spacing_rad: 0.0,
                ..lat
            }
        )
        .is_none());
    }

    #[test]
    fn visible_sites_are_the_lattice_sites_in_the_fan() {
        // 20 sites on a circle of 150 px around (256, 300): all in a canvas
        // of water, none where the canvas is 0 (outside the fan).
        let step = 18f64.to_radians();
        assert_eq!(
            visible_sites(&canvas(30), [256.0, 300.0], 150.0, step, 0.05),
            20
        );
        assert_eq!(
            visible_sites(&canvas(0), [256.0, 300.0], 150.0, step, 0.05),
            0
        );
        // Only the lower half (y > 300) in the fan: the 10 sites below.
        let mut c = canvas(0);
        for y in 301..c.height() {
            for x in 0..c.width() {
                c.set(x, y, 30);
            }
        }
        assert_eq!(visible_sites(&c, [256.0, 300.0], 150.0, step, 0.05), 10);
        assert_eq!(visible_sites(&c, [256.0, 300.0], 150.0, 0.0, 0.05), 0);
    }

    #[test]
    fn a_school_crowding_one_lattice_site_is_one_return() {
        // Three posts on the 18° lattice, and a school of 4 compact fish
        // within ±1° of a fourth site, at different ranges in the band.
        let mut c = canvas(0);
        let (cx, cy, r) = (256.0f64, 300.0f64, 150.0f64);
        let disk = |c: &mut GrayCanvas, a_deg: f64, dr: f64| {
            let a = a_deg.to_radians();
            crate::synth::draw_disk(
                c,
                [cx + (r + dr) * a.cos(), cy + (r + dr) * a.sin()],
                2.0,
                255,
            );
        };
        for k in 0..3 {
            disk(&mut c, f64::from(k) * 18.0 - 45.0, 0.0);
        }
        for (k, dr) in [-9.0, -4.0, 1.0, 6.0].into_iter().enumerate() {
            disk(&mut c, 8.4 + 0.4 * k as f64, dr);
        }
        let blobs = crate::blobs::label_blobs(&c, 4, [256.0, 598.0]);
        assert_eq!(blobs.len(), 7);
        let step = 18f64.to_radians();
        // The school's site counts once: 4, not 7.
        assert_eq!(
            lattice_returns(
                &blobs,
                [cx, cy],
                &Lattice {
                    r_px: r,
                    band_px: 10.0,
                    spacing_rad: step,
                    tol_rad: 0.03,
                    max_elongation: 3.0,
                    beam: None,
                }
            )
            .0,
            4
        );
    }

    fn canvas(v: u8) -> GrayCanvas {
        let mut c = GrayCanvas::thesis();
        c.fill(v);
        c
    }

    #[test]
    fn blank_and_saturated_frames_are_named() {
        let st = frame_stats(&canvas(0), Some(100_000));
        assert_eq!(
            frame_reason(&st, 0.02, 0.3, 90),
            Some(invalid_reason::BLANK)
        );
        let st = frame_stats(&canvas(255), None);
        assert_eq!(
            frame_reason(&st, 0.02, 0.3, 90),
            Some(invalid_reason::SATURATED)
        );
        let st = frame_stats(&canvas(60), None);
        assert_eq!(frame_reason(&st, 0.02, 0.3, 90), None);
        // A dark frame with one strong return is not blank.
        let mut c = canvas(0);
        c.set(100, 100, 200);
        let st = frame_stats(&c, Some(100_000));
        assert_eq!(frame_reason(&st, 0.02, 0.3, 90), None);
        // Tests off.
        let st = frame_stats(&canvas(255), None);
        assert_eq!(frame_reason(&st, 0.0, 0.0, 90), None);
        // The same counts from the histogram.
        let hist = |c: &GrayCanvas| crate::bilateral::grey_histogram(c);
        for (c, fan) in [(canvas(0), Some(100_000)), (canvas(255), None), (c, None)] {
            assert_eq!(frame_stats_of(&hist(&c), fan), frame_stats(&c, fan));
        }
    }

    #[test]
    fn a_drawn_arc_supports_its_circle_and_not_another() {
        let mut gray = canvas(40);
        let mut bin = canvas(0);
        let (c, r) = ([256.0, 300.0], 200.0);
        // An arc of 40° of bright band, 4 px thick, at the bottom (towards
        // the sonar, y larger).
        for k in 0..400 {
            let th = (70.0 + 0.1 * k as f64).to_radians();
            for d in -2..=2 {
                let rr = r + f64::from(d);
                let (x, y) = (c[0] + rr * th.cos(), c[1] + rr * th.sin());
                gray.set(x.round() as usize, y.round() as usize, 200);
                bin.set(x.round() as usize, y.round() as usize, 255);
            }
        }
        let s = circle_support(&gray, &bin, c, r, 4.0, 4.0, 8.0);
        assert!((s.span_deg() - 40.0).abs() < 2.0, "{s:?}");
        assert!(s.contrast() > 60.0, "{s:?}");
        let off = circle_support(&gray, &bin, [256.0, 250.0], r, 4.0, 4.0, 8.0);
        assert!(off.span_deg() < 10.0, "{off:?}");
        // A white frame: everything supported, no contrast.
        let s = circle_support(&canvas(200), &canvas(255), c, r, 4.0, 4.0, 8.0);
        assert!(s.contrast().abs() < 1e-9 && s.span_deg() > 100.0);
        assert!((white_share(&canvas(255), 512 * 598) - 1.0).abs() < 1e-12);
    }
}
