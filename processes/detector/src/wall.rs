//! Net-wall perception (issue 17): the net of a pen too large for its posts
//! to be in view, seen as a band of returns across the fan.
//!
//! The model is an arc of the pen's known net radius whose centre lies
//! beyond the net (the vehicle is outside the pen), or a straight line. A
//! RANSAC over the thresholded returns draws pairs of returns, puts the
//! model through each pair and scores it by the bearing bins (1°, seen from
//! the sonar) that its returns within the band fill: a net in view crosses
//! the whole fan, a fish, a school or a patch of particles covers a few
//! degrees however bright it is. The best model is refined by least squares
//! on its returns (Levenberg–Marquardt on Eq. 4.11–4.15 with the net radius
//! for the arc, total least squares for the line). The distance to the net
//! and the bearing of its normal come from the model; returns off the model
//! never shorten the distance.
//!
//! In the detector this is stage 2 in net-following mode
//! (`Detector::follow_wall`, with the last wall's gates while tracking);
//! the distance is the sonar's plus the mount's forward offset (the
//! vehicle centre's, Eq. 6.11).

use crate::blobs::Blob;
use crate::canvas::px_to_m;
use crate::fit::fit_circle;
use crate::synth::SplitMix;
use crate::{evidence, Detection, Detector, Dump, GrayCanvas};
use shared_types::invalid_reason;

/// The wall's geometric model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WallModel {
    /// An arc of radius `r_px`, centre on the far side of the net.
    Arc {
        /// Net radius, px.
        r_px: f64,
    },
    /// A straight line.
    Line,
}

/// Parameters of [`fit_wall`] (px and radians; see `detector.wall_*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallParams {
    /// The model.
    pub model: WallModel,
    /// Half-width of the band holding the wall's returns, px.
    pub band_px: f64,
    /// RANSAC hypotheses.
    pub iterations: u32,
    /// Least bearing span of the returns, rad.
    pub min_span_rad: f64,
    /// Least share of the bearing bins within the span holding returns.
    pub min_fill: f64,
    /// Least chord between the extreme returns, px.
    pub min_length_px: f64,
    /// While tracking (a prior given), a wall whose returns span less than
    /// `min_span_rad` of bearing is still one when its chord is at least
    /// this long, px: a net turned towards the line of sight covers few
    /// bearings but many metres. Never on acquisition: a tether or another
    /// long thin return seen end-on looks the same.
    pub oblique_length_px: f64,
    /// While tracking, the share of `min_span_rad`, `min_fill` and
    /// `min_length_px` a stretch of net needs where it lies on the tracked
    /// one (within `band_px` of its distance, a third of the bearing gate
    /// of its normal): a hole in the net leaves a stretch of the band
    /// beside it.
    pub track_support_share: f64,
}

/// The previous wall while tracking: hypotheses farther from it than the
/// gates are not considered (a school of fish swimming along the net, or a
/// second structure, cannot take the track over in one ping).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallPrior {
    /// Distance from the sonar, px.
    pub distance_px: f64,
    /// Bearing of the normal, rad.
    pub bearing_rad: f64,
    /// Largest change of the distance, px.
    pub gate_px: f64,
    /// Largest change of the normal's bearing, rad.
    pub gate_rad: f64,
}

/// A fitted wall.
#[derive(Debug, Clone, PartialEq)]
pub struct WallFit {
    /// Unit normal from the sonar towards the net (canvas axes).
    pub normal: [f64; 2],
    /// Distance from the sonar to the model along the normal, px.
    pub distance_px: f64,
    /// The model's point nearest the sonar, px.
    pub foot_px: [f64; 2],
    /// The arc's centre, px (None for a line).
    pub center_px: Option<[f64; 2]>,
    /// The returns within the band of the refined model, px.
    pub inliers: Vec<[f64; 2]>,
    /// Bearing span of the inliers seen from the sonar, rad.
    pub span_rad: f64,
    /// Share of the 1° bearing bins in which the model is in view that
    /// hold inliers.
    pub fill: f64,
    /// Chord between the extreme inliers, px.
    pub length_px: f64,
    /// Mean residual of the middle third of the inliers (by bearing) minus
    /// that of the outer thirds, px: a model bent against the returns (a
    /// range ring taken for the net) bows; a net does not.
    pub bow_px: f64,
    /// Mean squared distance of the inliers to the model, px².
    pub mse_px2: f64,
}

/// Why no wall was accepted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WallReject {
    /// Fewer than 2 returns, or no pair that determines a model.
    TooFewPoints,
    /// The refinement failed (LM did not converge, or a degenerate line).
    FitFailed,
    /// The best model's returns do not look like a net across the fan.
    NoSupport {
        /// Bearing span of its returns, rad.
        span_rad: f64,
        /// Share of the bins where the model is in view holding returns.
        fill: f64,
        /// Chord between the extreme returns, px.
        length_px: f64,
        /// Bow of the returns against the model, px.
        bow_px: f64,
    },
}

/// Bearing bin width, rad.
const BIN_RAD: f64 = std::f64::consts::PI / 180.0;
/// Bins over the half-plane in front of the sonar.
const N_BINS: usize = 180;

/// A model hypothesis: the arc's centre, or the line's unit normal and
/// offset (n·q = c).
#[derive(Debug, Clone, Copy)]
enum Hyp {
    Arc { c: [f64; 2], r: f64 },
    Line { n: [f64; 2], c: f64 },
}

impl Hyp {
    /// Distance from the sonar and bearing of the normal.
    fn geometry(&self, sonar: [f64; 2]) -> (f64, f64) {
        match *self {
            Hyp::Arc { c, r } => {
                let (dx, dy) = (c[0] - sonar[0], c[1] - sonar[1]);
                (dx.hypot(dy) - r, dx.atan2(-dy))
            }
            Hyp::Line { n, c } => (c - (n[0] * sonar[0] + n[1] * sonar[1]), n[0].atan2(-n[1])),
        }
    }

    fn residual(&self, q: [f64; 2]) -> f64 {
        match *self {
            Hyp::Arc { c, r } => (q[0] - c[0]).hypot(q[1] - c[1]) - r,
            Hyp::Line { n, c } => n[0] * q[0] + n[1] * q[1] - c,
        }
    }

    /// The test `residual(q).abs() <= band_px`, decided as it decides it
    /// (issue 35: for the arc, libm's `hypot` only near the band's edges,
    /// [`crate::evidence::Band`]; RANSAC scores every return against every
    /// hypothesis).
    fn in_band(&self, band_px: f64) -> InBand {
        match *self {
            Hyp::Arc { c, r } => InBand::Arc {
                c,
                band: crate::evidence::Band::new(r, band_px),
            },
            Hyp::Line { .. } => InBand::Line { h: *self, band_px },
        }
    }
}

/// [`Hyp::in_band`].
#[derive(Debug, Clone, Copy)]
enum InBand {
    Arc {
        c: [f64; 2],
        band: crate::evidence::Band,
    },
    Line {
        h: Hyp,
        band_px: f64,
    },
}

impl InBand {
    #[inline]
    fn holds(&self, q: [f64; 2]) -> bool {
        match self {
            InBand::Arc { c, band } => band.holds(q[0] - c[0], q[1] - c[1]),
            InBand::Line { h, band_px } => h.residual(q).abs() <= *band_px,
        }
    }
}

/// Bearing of `q` seen from the sonar, rad, positive to starboard (canvas
/// +x), 0 straight ahead (canvas −y).
fn bearing(sonar: [f64; 2], q: [f64; 2]) -> f64 {
    (q[0] - sonar[0]).atan2(sonar[1] - q[1])
}

fn bin_of(sonar: [f64; 2], q: [f64; 2]) -> usize {
    let b = ((bearing(sonar, q) + std::f64::consts::FRAC_PI_2) / BIN_RAD).floor();
    (b.max(0.0) as usize).min(N_BINS - 1)
}

/// The model through `p` and `q`; for the arc the centre on the far side
/// from the sonar (of the two circles of radius r through both).
fn hypothesis(model: WallModel, sonar: [f64; 2], p: [f64; 2], q: [f64; 2]) -> Option<Hyp> {
    let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
    let chord = dx.hypot(dy);
    if chord < 1e-9 {
        return None;
    }
    // Unit perpendicular to the chord.
    let perp = [-dy / chord, dx / chord];
    let mid = [(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0];
    // Orient it away from the sonar.
    let away = (mid[0] - sonar[0]) * perp[0] + (mid[1] - sonar[1]) * perp[1];
    let n = if away >= 0.0 {
        perp
    } else {
        [-perp[0], -perp[1]]
    };
    match model {
        WallModel::Arc { r_px } => {
            let h = chord / 2.0;
            if h >= r_px {
                return None;
            }
            let s = (r_px * r_px - h * h).sqrt();
            Some(Hyp::Arc {
                c: [mid[0] + s * n[0], mid[1] + s * n[1]],
                r: r_px,
            })
        }
        WallModel::Line => Some(Hyp::Line {
            n,
            c: n[0] * p[0] + n[1] * p[1],
        }),
    }
}

/// Position along the model from the model's point nearest the sonar, px
/// of arc length (signed): the model's own part, computed once for all the
/// returns a score measures (issue 35: the arc's reference angle was an
/// `atan2` per return).
struct Along {
    h: Hyp,
    sonar: [f64; 2],
    /// Arc: the angle of the sonar seen from the centre, rad.
    phi0: f64,
}

impl Along {
    fn of(h: &Hyp, sonar: [f64; 2]) -> Along {
        let phi0 = match *h {
            Hyp::Line { .. } => 0.0,
            Hyp::Arc { c, .. } => (sonar[1] - c[1]).atan2(sonar[0] - c[0]),
        };
        Along { h: *h, sonar, phi0 }
    }

    /// Position of `q` along the model, px.
    fn at(&self, q: [f64; 2]) -> f64 {
        let sonar = self.sonar;
        match self.h {
            Hyp::Line { n, .. } => -n[1] * (q[0] - sonar[0]) + n[0] * (q[1] - sonar[1]),
            Hyp::Arc { c, r } => {
                let phi = (q[1] - c[1]).atan2(q[0] - c[0]);
                let mut d = phi - self.phi0;
                if d > std::f64::consts::PI {
                    d -= std::f64::consts::TAU;
                } else if d < -std::f64::consts::PI {
                    d += std::f64::consts::TAU;
                }
                r * d
            }
        }
    }
}

/// The RANSAC score of `h` over the returns within `band` of it: the
/// length cells of the model its returns explain (how many metres of wall:
/// a fish close to the sonar covers many bearings but little length) times
/// the share of the bearings where the model is in view that hold returns
/// (a row of fish along the net explains length but leaves gaps); then the
/// returns.
fn score(
    h: &Hyp,
    points: &[[f64; 2]],
    bins: &[usize],
    sonar: [f64; 2],
    band: f64,
    in_view: &dyn Fn([f64; 2]) -> bool,
) -> (f64, u32) {
    /// Length cell of the RANSAC score, px.
    const ALONG_CELL_PX: f64 = 2.0;
    /// Length cells: 1024 of 2 px, ±1024 px of the model around its point
    /// nearest the sonar, cover any chord of the 512 × 598 canvas.
    const ALONG_CELLS: usize = 1024;
    let mut cells = [0u64; ALONG_CELLS / 64];
    let mut seen = [false; N_BINS];
    let (mut filled, mut n) = (0u32, 0u32);
    let along = Along::of(h, sonar);
    let in_band = h.in_band(band);
    for (q, &b) in points.iter().zip(bins) {
        if in_band.holds(*q) {
            n += 1;
            seen[b] = true;
            let t = along.at(*q) / ALONG_CELL_PX + (ALONG_CELLS / 2) as f64;
            if t >= 0.0 && t < ALONG_CELLS as f64 {
                let k = t as usize;
                let (w, bit) = (k / 64, 1u64 << (k % 64));
                if cells[w] & bit == 0 {
                    cells[w] |= bit;
                    filled += 1;
                }
            }
        }
    }
    if filled == 0 {
        return (0.0, n);
    }
    (f64::from(filled) * bin_fill(h, &seen, sonar, in_view), n)
}

/// Share of the bearing bins where the model is in view that are `seen`
/// (bins seen where the model's point is just off the fan count as in view).
fn bin_fill(
    h: &Hyp,
    seen: &[bool; N_BINS],
    sonar: [f64; 2],
    in_view: &dyn Fn([f64; 2]) -> bool,
) -> f64 {
    let (mut visible, mut filled) = (0u32, 0u32);
    for (k, s) in seen.iter().enumerate() {
        let centre = (k as f64 + 0.5) * BIN_RAD - std::f64::consts::FRAC_PI_2;
        if *s || on_ray(h, sonar, centre).is_some_and(in_view) {
            visible += 1;
            filled += u32::from(*s);
        }
    }
    if visible > 0 {
        f64::from(filled) / f64::from(visible)
    } else {
        0.0
    }
}

/// Total least squares line through `points`: unit normal (towards +away
/// from the sonar) and offset.
fn fit_line(points: &[[f64; 2]], sonar: [f64; 2]) -> Option<Hyp> {
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), q| (a + q[0] / n, b + q[1] / n));
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for q in points {
        let (x, y) = (q[0] - mx, q[1] - my);
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
    }
    // The normal is the eigenvector of the smaller eigenvalue of the scatter.
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy); // direction of the line
    let (s, c) = theta.sin_cos();
    let mut nrm = [-s, c];
    if (mx - sonar[0]) * nrm[0] + (my - sonar[1]) * nrm[1] < 0.0 {
        nrm = [-nrm[0], -nrm[1]];
    }
    let off = nrm[0] * mx + nrm[1] * my;
    (off.is_finite() && nrm.iter().all(|v| v.is_finite())).then_some(Hyp::Line { n: nrm, c: off })
}

/// The point of the model on the ray from the sonar at `bearing_rad`
/// nearest the sonar, if the ray meets it.
fn on_ray(h: &Hyp, sonar: [f64; 2], bearing_rad: f64) -> Option<[f64; 2]> {
    let u = [bearing_rad.sin(), -bearing_rad.cos()];
    let t = match *h {
        Hyp::Line { n, c } => {
            let nu = n[0] * u[0] + n[1] * u[1];
            if nu <= 1e-9 {
                return None;
            }
            (c - (n[0] * sonar[0] + n[1] * sonar[1])) / nu
        }
        Hyp::Arc { c, r } => {
            // |s + t u − c|² = r²: t² − 2 t (u·(c − s)) + |c − s|² − r² = 0.
            let (wx, wy) = (c[0] - sonar[0], c[1] - sonar[1]);
            let b = u[0] * wx + u[1] * wy;
            let disc = b * b - (wx * wx + wy * wy - r * r);
            if disc < 0.0 {
                return None;
            }
            b - disc.sqrt()
        }
    };
    (t > 0.0).then(|| [sonar[0] + t * u[0], sonar[1] + t * u[1]])
}

/// Span, fill (over the bins where the model is in view), chord and bow of
/// `inliers` of the model `h`.
fn extent(
    h: &Hyp,
    inliers: &[[f64; 2]],
    sonar: [f64; 2],
    in_view: &dyn Fn([f64; 2]) -> bool,
) -> (f64, f64, f64, f64) {
    if inliers.is_empty() {
        return (0.0, 0.0, 0.0, 0.0);
    }
    let mut seen = [false; N_BINS];
    let (mut qlo, mut qhi) = ([0.0; 2], [0.0; 2]);
    let (mut blo, mut bhi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &q in inliers {
        seen[bin_of(sonar, q)] = true;
        let a = bearing(sonar, q);
        if a < blo {
            blo = a;
            qlo = q;
        }
        if a > bhi {
            bhi = a;
            qhi = q;
        }
    }
    let span = (bhi - blo).max(0.0);
    let third = span / 3.0;
    let (mut sum, mut cnt) = ([0.0f64; 3], [0u32; 3]);
    for &q in inliers {
        let k = if third > 0.0 {
            (((bearing(sonar, q) - blo) / third).floor() as usize).min(2)
        } else {
            1
        };
        sum[k] += h.residual(q);
        cnt[k] += 1;
    }
    let mean = |k: usize| {
        if cnt[k] > 0 {
            sum[k] / f64::from(cnt[k])
        } else {
            0.0
        }
    };
    let bow = if cnt.iter().all(|c| *c > 0) {
        mean(1) - 0.5 * (mean(0) + mean(2))
    } else {
        0.0
    };
    let fill = bin_fill(h, &seen, sonar, in_view);
    (span, fill, (qhi[0] - qlo[0]).hypot(qhi[1] - qlo[1]), bow)
}

/// Fits the wall to `points` (the thresholded returns, px) seen from the
/// sonar at `sonar` (px); `in_view` says whether a canvas point lies in the
/// sonar's fan. Deterministic: the RANSAC's pairs come from a fixed-seed
/// generator, so a frame gives the same wall every time.
pub fn fit_wall(
    points: &[[f64; 2]],
    sonar: [f64; 2],
    in_view: &dyn Fn([f64; 2]) -> bool,
    prior: Option<&WallPrior>,
    p: &WallParams,
) -> Result<WallFit, WallReject> {
    /// Least bearing separation of a RANSAC pair, bins: a pair closer in
    /// bearing determines the model's direction poorly.
    const MIN_PAIR_BINS: usize = 3;
    /// Largest bow of the returns against the model, as a share of the band's
    /// half-width: returns that fill the band's width from its middle to its
    /// edges bend the other way from the model.
    const MAX_BOW_OF_BAND: f64 = 0.5;
    if points.len() < 2 {
        return Err(WallReject::TooFewPoints);
    }
    let bins: Vec<usize> = points.iter().map(|q| bin_of(sonar, *q)).collect();
    let mut rng = SplitMix::new(0x5741_4c4c ^ points.len() as u64);
    let mut best: Option<(Hyp, (f64, u32))> = None;
    let n = points.len() as u64;
    for _ in 0..p.iterations {
        let i = (rng.next_u64() % n) as usize;
        let j = (rng.next_u64() % n) as usize;
        if bins[i].abs_diff(bins[j]) < MIN_PAIR_BINS {
            continue;
        }
        let Some(h) = hypothesis(p.model, sonar, points[i], points[j]) else {
            continue;
        };
        if let Some(w) = prior {
            let (d, a) = h.geometry(sonar);
            let da = shared_types::angle::wrap_pi(a - w.bearing_rad);
            if (d - w.distance_px).abs() > w.gate_px || da.abs() > w.gate_rad {
                continue;
            }
        }
        let s = score(&h, points, &bins, sonar, p.band_px, in_view);
        if best
            .as_ref()
            .is_none_or(|(_, b)| s.0 > b.0 || (s.0 == b.0 && s.1 > b.1))
        {
            best = Some((h, s));
        }
    }
    let Some((mut h, _)) = best else {
        return Err(WallReject::TooFewPoints);
    };
    // Refine on the returns in the band, twice (the band moves with the
    // model).
    let mut inliers: Vec<[f64; 2]> = Vec::new();
    for _ in 0..2 {
        let in_band = h.in_band(p.band_px);
        inliers = points
            .iter()
            .copied()
            .filter(|q| in_band.holds(*q))
            .collect();
        h = match h {
            Hyp::Arc { c, r } => {
                let f = fit_circle(&inliers, r, c);
                if !f.converged {
                    return Err(WallReject::FitFailed);
                }
                Hyp::Arc { c: f.center, r }
            }
            Hyp::Line { .. } => fit_line(&inliers, sonar).ok_or(WallReject::FitFailed)?,
        };
    }
    let in_band = h.in_band(p.band_px);
    inliers.retain(|q| in_band.holds(*q));
    let (span_rad, fill, length_px, bow_px) = extent(&h, &inliers, sonar, in_view);
    let oblique = prior.is_some() && length_px >= p.oblique_length_px;
    let supported = (span_rad >= p.min_span_rad || oblique)
        && fill >= p.min_fill
        && length_px >= p.min_length_px;
    // While tracking, a stretch of net beside a hole with
    // `track_support_share` of the support is the net when it lies where
    // the tracked one did: within the band of its distance and a third of
    // the bearing gate of its normal.
    let share = p.track_support_share;
    let stretch = span_rad >= p.min_span_rad * share
        && fill >= p.min_fill * share
        && length_px >= p.min_length_px * share;
    let on_track = prior.is_some_and(|w| {
        let (d, a) = h.geometry(sonar);
        (d - w.distance_px).abs() <= p.band_px
            && shared_types::angle::wrap_pi(a - w.bearing_rad).abs() <= w.gate_rad / 3.0
    });
    if !(supported || (on_track && stretch)) || bow_px.abs() > p.band_px * MAX_BOW_OF_BAND {
        return Err(WallReject::NoSupport {
            span_rad,
            fill,
            length_px,
            bow_px,
        });
    }
    let mse_px2 =
        inliers.iter().map(|q| h.residual(*q).powi(2)).sum::<f64>() / inliers.len().max(1) as f64;
    let (normal, distance_px, center_px) = match h {
        Hyp::Arc { c, r } => {
            let (dx, dy) = (c[0] - sonar[0], c[1] - sonar[1]);
            let dc = dx.hypot(dy);
            if dc <= r || dc < 1e-9 {
                // The sonar inside the pen: not this model's geometry.
                return Err(WallReject::FitFailed);
            }
            ([dx / dc, dy / dc], dc - r, Some(c))
        }
        Hyp::Line { n, c } => {
            let d = c - (n[0] * sonar[0] + n[1] * sonar[1]);
            if d <= 0.0 {
                return Err(WallReject::FitFailed);
            }
            (n, d, None)
        }
    };
    Ok(WallFit {
        normal,
        distance_px,
        foot_px: [
            sonar[0] + normal[0] * distance_px,
            sonar[1] + normal[1] * distance_px,
        ],
        center_px,
        inliers,
        span_rad,
        fill,
        length_px,
        bow_px,
        mse_px2,
    })
}

/// Rays a leading edge needs before it moves the model's distance.
const LEADING_EDGE_MIN_RAYS: usize = 5;

/// How far in front of the model's crossing the profile reaches, in bands:
/// a long tail in a log display puts the band's middle many bands behind
/// its onset (a 6-bin tail 40 dB over the water: 28 bins, 4.7 bands on
/// pen50's canvas).
const LEADING_EDGE_LOOK_BANDS: f64 = 20.0;

/// Range from the leading edge (issue 36 item 2): how far the net's
/// return peaks from the fitted model, along the model's normal, px
/// (negative: nearer the sonar). The model runs through the middle of the
/// thresholded band; a pulse with a sharp rise and a long tail puts that
/// middle behind the net, where the tail ends. Along each ray from the
/// sonar at `bearings_rad` (one per bearing bin holding the fit's
/// returns): the grey profile of `canvas` (bilinear) about the model's
/// crossing, sampled in steps of distance along the model's normal, from
/// [`LEADING_EDGE_LOOK_BANDS`] `band_px` in front of it (or as far as the
/// ray stays in front of the sonar) to `band_px` behind, used where its
/// peak stands at least 8 grey above the water in front of it; the
/// profiles of those rays averaged, and the mean profile's peak
/// ([`profile_peak`]: the band's brightest, then back along its return to
/// the onset). None with fewer than [`LEADING_EDGE_MIN_RAYS`] usable rays.
/// The peak, not the point half way up the rise: a pulse with a sharp
/// rise peaks at its onset, a symmetric one at its middle, and both are
/// the net's range; the peak is where it is under any monotone display
/// law (log or linear, any gain or gamma), the half-way point is not, and
/// it reads a symmetric pulse half its rise short (0.099 m on pen50).
pub fn leading_edge_shift_px(
    canvas: &GrayCanvas,
    sonar: [f64; 2],
    fit: &WallFit,
    bearings_rad: &[f64],
    band_px: f64,
) -> Option<f64> {
    const STEP_PX: f64 = 0.5;
    let h = match fit.center_px {
        Some(c) => Hyp::Arc {
            c,
            r: (c[0] - fit.foot_px[0]).hypot(c[1] - fit.foot_px[1]),
        },
        None => Hyp::Line {
            n: fit.normal,
            c: fit.distance_px + fit.normal[0] * sonar[0] + fit.normal[1] * sonar[1],
        },
    };
    let (w, hgt) = (canvas.width() as f64, canvas.height() as f64);
    // Bilinear between pixels (a peak between samples moves smoothly with
    // the net). Pixel (x, y) is the canvas point (x, y), the sonar at
    // (w / 2, h), as the scan conversion samples it (scan.rs): no half
    // pixel (read from the pixel centres at +0.5, the profile stood half
    // a pixel nearer, pen50's wall 0.9 cm short in every look).
    let grey = |q: [f64; 2]| -> Option<f64> {
        let (x, y) = (q[0], q[1]);
        if !(x >= 0.0 && y >= 0.0 && x < w - 1.0 && y < hgt - 1.0) {
            return None;
        }
        let (x0, y0) = (x as usize, y as usize);
        let (tx, ty) = (x - x0 as f64, y - y0 as f64);
        let g = |a: usize, b: usize| f64::from(canvas.get(a, b));
        Some(
            (1.0 - ty) * ((1.0 - tx) * g(x0, y0) + tx * g(x0 + 1, y0))
                + ty * ((1.0 - tx) * g(x0, y0 + 1) + tx * g(x0 + 1, y0 + 1)),
        )
    };
    let (mut sum, mut rays): (Vec<f64>, usize) = (Vec::new(), 0);
    // Samples in front of the profile's first, towards the sonar.
    let ext_k = (((LEADING_EDGE_LOOK_BANDS - 3.0) * band_px) / STEP_PX).ceil() as i64;
    let mut ext_sum = vec![0.0; ext_k.max(0) as usize];
    let mut ext_reach = ext_sum.len();
    for &b in bearings_rad {
        let u = [b.sin(), -b.cos()];
        let Some(x) = on_ray(&h, sonar, b) else {
            continue;
        };
        let t_cross = (x[0] - sonar[0]) * u[0] + (x[1] - sonar[1]) * u[1];
        // The model's normal at the crossing, towards the sonar's side.
        let n = match h {
            Hyp::Line { n, .. } => n,
            Hyp::Arc { c, r } => [(c[0] - x[0]) / r, (c[1] - x[1]) / r],
        };
        let cos_inc = (n[0] * u[0] + n[1] * u[1]).abs();
        if cos_inc < 0.2 {
            continue;
        }
        let k0 = ((3.0 * band_px) / STEP_PX).ceil() as i64;
        let k1 = (band_px / STEP_PX).ceil() as i64;
        // Sampled in steps of the distance along the model's normal (a ray
        // at incidence i crosses the band 1 / cos i times as long), so
        // that the rays' profiles line up: averaged along the ray, an
        // onset 40 px in front of the model spreads over 2.6 px between
        // 0 and 20 degrees.
        let at = |k: i64| {
            let t = t_cross + k as f64 * STEP_PX / cos_inc;
            grey([sonar[0] + t * u[0], sonar[1] + t * u[1]]).map(|g| (t, g))
        };
        let samples: Option<Vec<(f64, f64)>> = (-k0..=k1).map(at).collect();
        let Some(samples) = samples else {
            continue;
        };
        // Further towards the sonar, as far as the ray stays on the
        // canvas in front of the sonar's own pixel (nearest last).
        let ext: Vec<f64> = (1..=ext_k)
            .map_while(|j| at(-k0 - j).filter(|s| s.0 >= 1.0))
            .map(|s| s.1)
            .collect();
        // A return on the ray: from the water in front of it, its peak
        // (from the far end of the look to `band_px` behind the crossing)
        // rises at least 8 grey. A long tail's band has no water in front
        // of its middle, only the tail's brighter start.
        let profile = || ext.iter().rev().copied().chain(samples.iter().map(|s| s.1));
        let Some((ip, peak)) = profile()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
        else {
            continue;
        };
        let water = profile().take(ip + 1).fold(f64::INFINITY, f64::min);
        if peak - water < 8.0 {
            continue;
        }
        // The rays' profiles about their crossings, summed.
        if sum.is_empty() {
            sum = vec![0.0; samples.len()];
        }
        for (acc, s) in sum.iter_mut().zip(&samples) {
            *acc += s.1;
        }
        for (acc, g) in ext_sum.iter_mut().zip(&ext) {
            *acc += g;
        }
        ext_reach = ext_reach.min(ext.len());
        rays += 1;
    }
    if rays < LEADING_EDGE_MIN_RAYS {
        return None;
    }
    // The mean profile (the speckle of one ray moves its own peak by a
    // pixel either way), extended towards the sonar as far as every ray
    // reached, and its peak.
    let k0 = ((3.0 * band_px) / STEP_PX).ceil() as i64;
    let n = rays as f64;
    let mean: Vec<(f64, f64)> = (0..ext_reach)
        .rev()
        .map(|j| ((-k0 - 1 - j as i64) as f64 * STEP_PX, ext_sum[j] / n))
        .chain(
            sum.iter()
                .enumerate()
                .map(|(i, g)| ((i as i64 - k0) as f64 * STEP_PX, g / n)),
        )
        .collect();
    let t = profile_peak(&mean, band_px)?;
    Some(t)
}

/// The peak of `profile` ((offset px, grey), in order of offset): first
/// the maximum from 2 `band_px` before offset 0 to `band_px` behind it,
/// then, towards the sonar, the return it belongs to as long as the profile
/// stays above half way between the water in front of it and the highest
/// sample so far (in a log display a long tail puts the band's middle many
/// bands behind the onset: a 6-bin tail 40 dB over the water, 28 bins); the
/// peak of that stretch by [`crate::profile::peak_in`].
fn profile_peak(profile: &[(f64, f64)], band_px: f64) -> Option<f64> {
    let in_band = |t: f64| (-2.0 * band_px..=band_px).contains(&t);
    let lo = profile.iter().position(|s| in_band(s.0))?;
    let hi = profile.iter().rposition(|s| in_band(s.0))?;
    let (i0, g0, water) = crate::profile::top_and_water(profile, lo, hi)?;
    let (mut j, mut top) = (i0, g0);
    while j > 0 && profile[j - 1].1 >= water + 0.5 * (top - water) {
        j -= 1;
        top = top.max(profile[j].1);
    }
    crate::profile::peak_in(profile, lo.min(j), hi)
}

impl Detector {
    /// Net following: the wall from the last valid one's gates while
    /// tracking (a valid wall within `reacquire_after_invalid` pings), else
    /// from the whole image; the wall kept for the next ping.
    pub(crate) fn follow_wall(
        &mut self,
        canvas: &GrayCanvas,
        blobs: &[Blob],
        sonar: [f64; 2],
        wp: &WallParams,
        dump: Option<&mut Dump>,
    ) -> Detection {
        let tracking = self.misses < self.cfg.reacquire_after_invalid;
        let prior = self
            .previous_wall
            .filter(|_| tracking)
            .map(|(d, a)| WallPrior {
                distance_px: d,
                bearing_rad: a,
                gate_px: self.cfg.wall_gate_m / self.m_per_px,
                gate_rad: self.cfg.wall_gate_deg.to_radians(),
            });
        let det = self.wall_stage(canvas, blobs, sonar, wp, prior.as_ref(), dump);
        self.previous_wall = if det.valid {
            Some((
                (det.distance_m - self.mount.forward_m()) / self.m_per_px,
                det.alpha_rad,
            ))
        } else {
            self.previous_wall.filter(|_| tracking)
        };
        det
    }

    /// Net following (issue 17, wall.rs): the net band in front of the
    /// vehicle, fitted to every blob's pixels without a prior. The
    /// measurement is the post-circle one with the wall's geometry: the
    /// centre is the arc's (for a line, the point a pen radius beyond the
    /// net along its normal), so α (Eq. 5.26) is the bearing of the net's
    /// normal; the distance is the model's, along that normal.
    fn wall_stage(
        &self,
        canvas: &GrayCanvas,
        blobs: &[Blob],
        sonar: [f64; 2],
        wp: &WallParams,
        prior: Option<&WallPrior>,
        dump: Option<&mut Dump>,
    ) -> Detection {
        let cfg = &self.cfg;
        let mut det = Detection::invalid(invalid_reason::NO_BLOBS);
        det.n_blobs = blobs.len() as u32;
        let Some(nearest) = blobs
            .iter()
            .min_by(|a, b| a.centroid_dist(sonar).total_cmp(&b.centroid_dist(sonar)))
        else {
            return det;
        };
        // The thesis's distance (Eq. 4.24) for comparison.
        self.set_distance(&mut det, nearest, sonar);
        det.thesis_distance_m = det.distance_m;
        let n_px: usize = blobs.iter().map(|b| b.area as usize).sum();
        let stride = n_px.div_ceil(cfg.max_fit_points.max(1) as usize).max(1);
        let points: Vec<[f64; 2]> = blobs
            .iter()
            .flat_map(|b| b.pixels())
            .step_by(stride)
            .collect();
        det.n_points = points.len() as u32;
        if points.len() < cfg.min_points.max(3) as usize {
            det.reason = invalid_reason::TOO_FEW_POINTS;
            return det;
        }
        let (w, h) = (canvas.width() as f64, canvas.height() as f64);
        let in_view = |q: [f64; 2]| {
            q[0] >= 0.0
                && q[1] >= 0.0
                && q[0] < w
                && q[1] < h
                && canvas.get(q[0] as usize, q[1] as usize) > 0
        };
        let f = match fit_wall(&points, sonar, &in_view, prior, wp) {
            Ok(f) => f,
            Err(e) => {
                det.reason = match e {
                    WallReject::TooFewPoints => invalid_reason::TOO_FEW_POINTS,
                    WallReject::FitFailed => invalid_reason::FIT_FAILED,
                    WallReject::NoSupport { span_rad, .. } => {
                        det.support_deg = span_rad.to_degrees();
                        invalid_reason::NO_SUPPORT
                    }
                };
                return det;
            }
        };
        // The model's distance is the sonar's; the vehicle centre's (Eq.
        // 6.11, guidance's d_desired) is the mount's forward offset more.
        // From the leading edge of the net's return (issue 36 item 2), not
        // the middle of its band: the model moved along its normal by the
        // edge's shift, its centre with it (a long pulse tail fills the
        // band's front with the return, and the contrast is measured in
        // front of the onset).
        let mut bearings: Vec<f64> = f.inliers.iter().map(|q| bearing(sonar, *q)).collect();
        bearings.sort_by(f64::total_cmp);
        bearings.dedup_by(|a, b| (*a - *b).abs() < BIN_RAD);
        let edge_px = if cfg.wall_leading_edge {
            leading_edge_shift_px(canvas, sonar, &f, &bearings, wp.band_px).unwrap_or(0.0)
        } else {
            0.0
        };
        let center = f.center_px.unwrap_or([
            f.foot_px[0] + f.normal[0] * self.r_px,
            f.foot_px[1] + f.normal[1] * self.r_px,
        ]);
        let center = [
            center[0] + f.normal[0] * edge_px,
            center[1] + f.normal[1] * edge_px,
        ];
        det.center_px = center;
        det.center_m = px_to_m(center, self.m_per_px);
        // Eq. 5.26.
        det.alpha_rad = (-(sonar[0] - center[0])).atan2(sonar[1] - center[1]);
        det.distance_m = (f.distance_px + edge_px) * self.m_per_px + self.mount.forward_m();
        // Eq. 6.13's f(γ) corrects the nearest blob's distance; the model's
        // needs none.
        det.distance_corrected_m = det.distance_m;
        det.nearest_blob_px = f.foot_px;
        // Eq. 6.12 at the model's nearest point.
        det.gamma_rad = (sonar[0] - f.foot_px[0]).atan2(sonar[1] - f.foot_px[1]);
        det.mse_px2 = f.mse_px2;
        det.n_points = f.inliers.len() as u32;
        det.support_deg = f.span_rad.to_degrees();
        if let WallModel::Arc { r_px } = wp.model {
            let band = cfg.wall_band_m / self.m_per_px;
            let s = evidence::circle_support(
                canvas,
                &self.binary,
                center,
                r_px,
                band,
                0.1 / self.m_per_px,
                0.3 / self.m_per_px,
            );
            det.contrast_grey = s.contrast();
        }
        if let Some(d) = dump {
            d.blobs = blobs.iter().map(|b| (b.centroid, b.area)).collect();
            d.points = f.inliers;
            d.radius_px = match wp.model {
                WallModel::Arc { r_px } => r_px,
                WallModel::Line => self.r_px,
            };
            d.prior_px = center;
        }
        if cfg.min_contrast_grey > 0.0
            && matches!(wp.model, WallModel::Arc { .. })
            && det.contrast_grey < cfg.min_contrast_grey
        {
            det.reason = invalid_reason::LOW_CONTRAST;
            return det;
        }
        det.valid = true;
        det.reason = invalid_reason::NONE;
        det
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight net `d_px` ahead of the sonar across the whole canvas,
    /// its return `pulse(range − d_px)` over water of grey 20 (pixel (x,
    /// y) at the canvas point (x, y), as the scan conversion samples it:
    /// its range along the normal, straight ahead, is h − y).
    fn wall_canvas(d_px: f64, pulse: impl Fn(f64) -> f64) -> (GrayCanvas, [f64; 2]) {
        let mut c = GrayCanvas::thesis();
        let sonar = [c.width() as f64 / 2.0, c.height() as f64];
        for y in 0..c.height() {
            let range = sonar[1] - y as f64;
            let g = (20.0 + pulse(range - d_px)).clamp(0.0, 255.0);
            for x in 0..c.width() {
                c.set(x, y, g.round() as u8);
            }
        }
        (c, sonar)
    }

    /// A fit of that net through `d_px + offset` (where the band's middle
    /// put it).
    fn fit_at(sonar: [f64; 2], d_px: f64) -> WallFit {
        WallFit {
            normal: [0.0, -1.0],
            distance_px: d_px,
            foot_px: [sonar[0], sonar[1] - d_px],
            center_px: None,
            inliers: vec![],
            span_rad: 1.0,
            fill: 1.0,
            length_px: 100.0,
            bow_px: 0.0,
            mse_px2: 0.0,
        }
    }

    /// Issue 36 item 2: a pulse with a sharp rise and a long tail (the
    /// band's middle 6 px behind the net): the leading edge gives the net's
    /// distance within 0.6 px, 1 cm at the 10 m canvas (0.0167 m/px); a
    /// pulse symmetric about the net within 0.15 px.
    #[test]
    fn the_leading_edge_of_an_asymmetric_pulse_is_the_nets_distance() {
        let d = 240.0;
        let bearings: Vec<f64> = (-20..=20).map(|k| f64::from(k).to_radians()).collect();
        // A rise of 1.5 px (sigma) and an 8 px tail behind it.
        let tail = |tau: f64| {
            if tau < 0.0 {
                200.0 * (-0.5 * (tau / 1.5).powi(2)).exp()
            } else {
                200.0 * (-tau / 8.0).exp()
            }
        };
        let (c, sonar) = wall_canvas(d, tail);
        let fit = fit_at(sonar, d + 6.0);
        let shift = leading_edge_shift_px(&c, sonar, &fit, &bearings, 12.0).unwrap();
        let got = fit.distance_px + shift;
        assert!((got - d).abs() <= 0.6, "{got} vs {d}");
        // Symmetric (Gaussian, sigma 1.5 px: HWHM 1.77 px) centred on the net.
        let gauss = |tau: f64| 200.0 * (-0.5 * (tau / 1.5).powi(2)).exp();
        let (c, sonar) = wall_canvas(d, gauss);
        let fit = fit_at(sonar, d);
        let got =
            fit.distance_px + leading_edge_shift_px(&c, sonar, &fit, &bearings, 12.0).unwrap();
        // Within a sixth of a pixel: read at the pixel centres (+0.5 px),
        // as it was until 2026-12-25, it stood 0.5 px short.
        assert!((got - d).abs() <= 0.15, "{got} vs {d}");
        // Too few rays: no shift.
        assert!(leading_edge_shift_px(&c, sonar, &fit, &bearings[..3], 12.0).is_none());
    }

    /// Issue 36 item 2, a log display (55 dB): a sharp rise and a 12 px
    /// exponential tail whose top saturates (3 dB over full scale), the
    /// tail visible for 80 px, so the band's middle lies 40 px (3.3 bands)
    /// behind the net, beyond the band's own reach: the profile reaches
    /// back to the onset, and the flat top is read where its flanks' lines
    /// meet, 1.2 px in front of the net (the clip hides the rise's last
    /// 3 dB; 2 cm at 0.0167 m/px), where the band's middle reads 40 px
    /// (0.67 m) behind it.
    #[test]
    fn a_long_saturated_tail_in_a_log_display_is_read_at_the_net() {
        let d = 240.0;
        let bearings: Vec<f64> = (-20..=20).map(|k| f64::from(k).to_radians()).collect();
        let db = |tau: f64| {
            if tau < 0.0 {
                3.0 - 8.686 * 0.5 * (tau / 1.5).powi(2)
            } else {
                3.0 - 8.686 * tau / 12.0
            }
        };
        let log_display = |tau: f64| (235.0 + 255.0 / 55.0 * db(tau)).max(0.0);
        let (c, sonar) = wall_canvas(d, log_display);
        let fit = fit_at(sonar, d + 40.0);
        let got = fit.distance_px
            + leading_edge_shift_px(&c, sonar, &fit, &bearings, 12.0).expect("usable rays");
        assert!((got - d).abs() <= 1.25, "{got} vs {d}");
    }

    const SONAR: [f64; 2] = [256.0, 598.0];

    /// The thesis canvas's 60° fan to 598 px.
    fn fan(q: [f64; 2]) -> bool {
        bearing(SONAR, q).abs() <= 30f64.to_radians()
            && (q[0] - SONAR[0]).hypot(q[1] - SONAR[1]) <= 598.0
    }

    fn params(model: WallModel) -> WallParams {
        WallParams {
            model,
            band_px: 6.0,
            iterations: 200,
            min_span_rad: 30f64.to_radians(),
            min_fill: 0.5,
            min_length_px: 32.0,
            oblique_length_px: 160.0,
            track_support_share: 0.5,
        }
    }

    /// Points along the arc of centre `c`, radius `r`, within the 60° fan.
    fn arc_points(c: [f64; 2], r: f64, jitter: f64, seed: u64) -> Vec<[f64; 2]> {
        let mut rng = SplitMix::new(seed);
        let mut out = Vec::new();
        for k in 0..20_000 {
            let th = std::f64::consts::TAU * f64::from(k) / 20_000.0;
            let rr = r + jitter * (rng.uniform() - 0.5) * 2.0;
            let q = [c[0] + rr * th.cos(), c[1] + rr * th.sin()];
            if bearing(SONAR, q).abs() <= 30f64.to_radians() && q[1] >= 0.0 && q[1] <= SONAR[1] {
                out.push(q);
            }
        }
        out
    }

    /// Fish: compact clusters of returns in front of the net.
    fn fish(out: &mut Vec<[f64; 2]>, at: [f64; 2], n: usize, seed: u64) {
        let mut rng = SplitMix::new(seed);
        for _ in 0..n {
            out.push([
                at[0] + (rng.uniform() - 0.5) * 20.0,
                at[1] + (rng.uniform() - 0.5) * 6.0,
            ]);
        }
    }

    #[test]
    fn an_arc_of_the_pen_radius_is_found_behind_fish() {
        // The pen's net 1000 px (25 m at 0.025 m/px) in radius, 60 px (1.5 m)
        // ahead and turned 10° to starboard.
        let r = 1000.0;
        let a = 10f64.to_radians();
        let d = 60.0;
        let c = [SONAR[0] + (d + r) * a.sin(), SONAR[1] - (d + r) * a.cos()];
        let mut pts = arc_points(c, r, 2.0, 1);
        let net = pts.len();
        // Two fish between the vehicle and the net, bigger than the net's share
        // of a few bins.
        fish(&mut pts, [250.0, 570.0], net / 2, 2);
        fish(&mut pts, [275.0, 565.0], net / 2, 3);
        let f = fit_wall(&pts, SONAR, &fan, None, &params(WallModel::Arc { r_px: r })).unwrap();
        assert!((f.distance_px - d).abs() < 1.0, "{}", f.distance_px);
        let got_a = f.normal[0].atan2(-f.normal[1]);
        assert!(
            (got_a - a).abs() < 0.5f64.to_radians(),
            "{}",
            got_a.to_degrees()
        );
        let cc = f.center_px.unwrap();
        assert!((cc[0] - c[0]).hypot(cc[1] - c[1]) < 10.0, "{cc:?} vs {c:?}");
        assert!(f.fill > 0.9 && f.span_rad > 50f64.to_radians(), "{f:?}");
    }

    #[test]
    fn a_straight_net_is_found_by_the_line_model() {
        // A line 200 px (5 m) ahead, its normal 20° to port.
        let a = -20f64.to_radians();
        let n = [a.sin(), -a.cos()];
        let d = 200.0;
        let mut pts = Vec::new();
        let mut rng = SplitMix::new(7);
        for k in -3000..3000 {
            let t = f64::from(k) * 0.2;
            let j = (rng.uniform() - 0.5) * 4.0;
            let q = [
                SONAR[0] + n[0] * (d + j) - n[1] * t,
                SONAR[1] + n[1] * (d + j) + n[0] * t,
            ];
            if bearing(SONAR, q).abs() <= 30f64.to_radians() && q[1] >= 0.0 {
                pts.push(q);
            }
        }
        fish(&mut pts, [300.0, 500.0], 400, 8);
        let f = fit_wall(&pts, SONAR, &fan, None, &params(WallModel::Line)).unwrap();
        assert!((f.distance_px - d).abs() < 0.5, "{}", f.distance_px);
        assert!((f.normal[0] - n[0]).abs() < 0.005 && (f.normal[1] - n[1]).abs() < 0.005);
        assert!(f.center_px.is_none());
    }

    /// Points of a straight net at distance `d` px with normal bearing `a`
    /// (from the sonar's axis), kept with probability `keep(t)` along it
    /// (`t` px from the foot of the normal, positive to starboard).
    fn line_points(d: f64, a: f64, keep: impl Fn(f64) -> f64, seed: u64) -> Vec<[f64; 2]> {
        let n = [a.sin(), -a.cos()];
        let mut rng = SplitMix::new(seed);
        let mut pts = Vec::new();
        for k in -6000..6000 {
            let t = f64::from(k) * 0.2;
            let j = (rng.uniform() - 0.5) * 4.0;
            let q = [
                SONAR[0] + n[0] * (d + j) - n[1] * t,
                SONAR[1] + n[1] * (d + j) + n[0] * t,
            ];
            if fan(q) && q[1] >= 0.0 && rng.uniform() < keep(t) {
                pts.push(q);
            }
        }
        pts
    }

    /// Issue 33 item 6: a net seen obliquely (its normal 40° to starboard)
    /// whose far half returns faintly and broken (a fifth of the returns,
    /// in 40 px pieces with 40 px gaps): the line model finds its
    /// distance within 1 px and its normal within 1°.
    #[test]
    fn an_oblique_net_with_a_faint_broken_far_half_is_found() {
        let a = 40f64.to_radians();
        let d = 150.0;
        let pts = line_points(
            d,
            a,
            |t| {
                // t < 0 runs away from the sonar (the far half).
                if t >= 0.0 {
                    1.0
                } else if (t / 40.0).floor() as i64 % 2 == 0 {
                    0.2
                } else {
                    0.0
                }
            },
            11,
        );
        let f = fit_wall(&pts, SONAR, &fan, None, &params(WallModel::Line)).unwrap();
        assert!((f.distance_px - d).abs() < 1.0, "{}", f.distance_px);
        let got_a = f.normal[0].atan2(-f.normal[1]);
        assert!(
            (got_a - a).abs() < 1f64.to_radians(),
            "{}",
            got_a.to_degrees()
        );
    }

    /// Issue 33 item 6: a net running nearly along the line of sight (its
    /// normal 75° to port, so it crosses the fan's port edge at a slant)
    /// beside a fish school (a dense cluster, 3 m across, 5 m ahead, with
    /// as many returns as the net): the wall is the net, not the school.
    #[test]
    fn a_net_along_the_line_of_sight_beside_a_school_is_the_net() {
        let a = -75f64.to_radians();
        let d = 120.0;
        let mut pts = line_points(d, a, |_| 1.0, 12);
        let net = pts.len();
        let mut rng = SplitMix::new(13);
        while pts.len() < 2 * net {
            let q = [
                300.0 + (rng.uniform() - 0.5) * 120.0,
                398.0 + (rng.uniform() - 0.5) * 60.0,
            ];
            if fan(q) {
                pts.push(q);
            }
        }
        let f = fit_wall(&pts, SONAR, &fan, None, &params(WallModel::Line)).unwrap();
        assert!((f.distance_px - d).abs() < 1.5, "{}", f.distance_px);
        let got_a = f.normal[0].atan2(-f.normal[1]);
        assert!(
            (got_a - a).abs() < 1.5f64.to_radians(),
            "{}",
            got_a.to_degrees()
        );
    }

    /// Issue 36: a 1 m hole in the net 1.5 m ahead leaves a stretch of the
    /// band on one side of the fan (18° of bearing, 22 px of chord): no
    /// wall on acquisition, the wall while tracking where the tracked one
    /// lay, and no wall where the tracked one lay more than a band away.
    #[test]
    fn the_net_beside_a_hole_is_the_tracked_wall() {
        let d = 60.0;
        let pts = line_points(
            d,
            0.0,
            |t| {
                if (-34.0..=-12.0).contains(&t) {
                    1.0
                } else {
                    0.0
                }
            },
            21,
        );
        let p = params(WallModel::Line);
        let r = fit_wall(&pts, SONAR, &fan, None, &p);
        assert!(matches!(r, Err(WallReject::NoSupport { .. })), "{r:?}");
        let tracked = |distance_px: f64| WallPrior {
            distance_px,
            bearing_rad: 0.0,
            gate_px: 20.0,
            gate_rad: 15f64.to_radians(),
        };
        let f = fit_wall(&pts, SONAR, &fan, Some(&tracked(d + 2.0)), &p).unwrap();
        assert!((f.distance_px - d).abs() < 1.0, "{}", f.distance_px);
        let r = fit_wall(&pts, SONAR, &fan, Some(&tracked(d + 10.0)), &p);
        assert!(matches!(r, Err(WallReject::NoSupport { .. })), "{r:?}");
    }

    #[test]
    fn fish_alone_are_no_wall() {
        let mut pts = Vec::new();
        fish(&mut pts, [250.0, 450.0], 300, 4);
        fish(&mut pts, [200.0, 300.0], 300, 5);
        fish(&mut pts, [330.0, 350.0], 300, 6);
        let r = fit_wall(
            &pts,
            SONAR,
            &fan,
            None,
            &params(WallModel::Arc { r_px: 1000.0 }),
        );
        assert!(
            matches!(r, Err(WallReject::NoSupport { .. })),
            "three fish taken for a net: {r:?}"
        );
    }

    #[test]
    fn a_range_ring_is_no_wall() {
        // Arcs centred on the sonar (a constant-range return: the surface,
        // the collar through the side lobes) across the whole fan, at 2.5,
        // 5 and 10 m.
        for range_px in [100.0, 200.0, 400.0] {
            let mut pts = Vec::new();
            for k in -600..=600 {
                let th = f64::from(k) * 0.05f64.to_radians();
                pts.push([
                    SONAR[0] + range_px * th.sin(),
                    SONAR[1] - range_px * th.cos(),
                ]);
            }
            for model in [WallModel::Arc { r_px: 1000.0 }, WallModel::Line] {
                let r = fit_wall(&pts, SONAR, &fan, None, &params(model));
                assert!(
                    matches!(r, Err(WallReject::NoSupport { .. })),
                    "{range_px} px, {model:?}: {r:?}"
                );
            }
        }
    }

    #[test]
    fn too_few_returns_are_reported() {
        let p = params(WallModel::Line);
        assert_eq!(
            fit_wall(&[], SONAR, &fan, None, &p),
            Err(WallReject::TooFewPoints)
        );
        assert_eq!(
            fit_wall(&[[1.0, 2.0]], SONAR, &fan, None, &p),
            Err(WallReject::TooFewPoints)
        );
    }
}
