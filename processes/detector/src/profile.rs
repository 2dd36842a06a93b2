//! A return's range profile (grey against range along the sonar's line of
//! sight) and its peak (issue 36 item 2): the net wall's range from the
//! mean profile of the rays through its band (wall.rs), a post's from the
//! profile of its blob ([`blob_peak_shift_px`]). A pulse with a sharp rise
//! and a long tail peaks at its onset, a symmetric one at its middle: both
//! are the target's range, under any monotone display law, where the middle
//! of a thresholded return is not (a tail puts it behind the target).

use crate::blobs::Blob;
use crate::GrayCanvas;

/// The peak of a return's range profile ((offset px, grey), in order of
/// offset, the sonar's side first) within the samples `lo..=hi`: the first
/// maximum, refined by the parabola through it and its neighbours. A flat
/// top (a saturated return, or a top flattened by the display: the samples
/// that follow the maximum within 2 % of its height over the water in
/// front of it, at least half a grey) is read neither at its middle, which
/// a pulse with a sharp rise and a long tail puts in the tail, nor at its
/// first sample, which reads a symmetric flat top short by half its width:
/// each flank is a straight line through its crossings of 50 % and 90 % of
/// the height, and the peak is where the two lines meet (a symmetric top
/// at its middle, a sharp rise near its onset); where the tail does not
/// fall to half within the profile, where the rise's line reaches the top.
pub fn peak_in(profile: &[(f64, f64)], lo: usize, hi: usize) -> Option<f64> {
    let hi = hi.min(profile.len().checked_sub(1)?);
    let (ip, peak, base) = top_and_water(profile, lo, hi)?;
    let height = peak - base;
    let tol = (0.02 * height).max(0.5);
    let plateau_end = (ip..=hi)
        .take_while(|&j| profile[j].1 >= peak - tol)
        .last()
        .unwrap_or(ip);
    if plateau_end > ip {
        let level = |share: f64| base + share * height;
        let rise =
            crossing(profile, ip, false, level(0.5)).zip(crossing(profile, ip, false, level(0.9)));
        let fall = crossing(profile, plateau_end, true, level(0.5)).zip(crossing(
            profile,
            plateau_end,
            true,
            level(0.9),
        ));
        // Slopes in heights per px.
        let k = |a: f64, b: f64| 0.4 / (b - a).abs().max(1e-9);
        return Some(match (rise, fall) {
            (Some((r50, r90)), Some((f50, f90))) => {
                let (kr, kf) = (k(r50, r90), k(f90, f50));
                (kr * r50 + kf * f50) / (kr + kf)
            }
            (Some((r50, r90)), None) => r50 + 0.5 / k(r50, r90),
            _ => 0.5 * (profile[ip].0 + profile[plateau_end].0),
        });
    }
    let step = match (profile.get(ip.wrapping_sub(1)), profile.get(ip + 1)) {
        (Some(a), Some(b)) => Some((a.1, b.1, profile[ip + 1].0 - profile[ip].0)),
        _ => None,
    };
    Some(match step {
        Some((ga, gb, dt)) => {
            let den = ga - 2.0 * peak + gb;
            let off = if den < -1e-9 {
                (0.5 * (ga - gb) / den).clamp(-0.5, 0.5)
            } else {
                0.0
            };
            profile[ip].0 + off * dt
        }
        None => profile[ip].0,
    })
}

/// The first maximum of `profile` within `lo..=hi` (its index and grey)
/// and the least grey in front of it (the water's).
pub fn top_and_water(profile: &[(f64, f64)], lo: usize, hi: usize) -> Option<(usize, f64, f64)> {
    let (ip, peak) = (lo..=hi)
        .filter_map(|i| profile.get(i).map(|s| (i, s.1)))
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))?;
    let water = profile[..=ip]
        .iter()
        .map(|s| s.1)
        .fold(f64::INFINITY, f64::min);
    Some((ip, peak, water))
}

/// Where `profile`, walked from sample `from` towards the sonar (`ahead`
/// false) or away from it, first falls below `level`: the offset between
/// the last sample at or above it and the first below, linearly
/// interpolated; None if it never does.
fn crossing(profile: &[(f64, f64)], from: usize, ahead: bool, level: f64) -> Option<f64> {
    let mut prev = *profile.get(from)?;
    let mut j = from;
    loop {
        j = if ahead { j + 1 } else { j.checked_sub(1)? };
        let s = *profile.get(j)?;
        if s.1 < level {
            let f = (prev.1 - level) / (prev.1 - s.1).max(1e-12);
            return Some(prev.0 + f * (s.0 - prev.0));
        }
        prev = s;
    }
}

/// The range profile of `pixels` on `canvas` about `sonar`: the pixels
/// binned into rings of 1 px from the nearest of them (`r_min`), each
/// ring's (mean range, mean grey), nearest first; empty rings left out.
/// None for fewer than 3 rings (the empty ones counted).
fn ring_profile(
    canvas: &GrayCanvas,
    pixels: impl Iterator<Item = [f64; 2]>,
    sonar: [f64; 2],
    r_min: f64,
) -> Option<Vec<(f64, f64)>> {
    // Per ring: grey, range and pixels summed.
    let mut sum: Vec<(f64, f64, f64)> = Vec::new();
    for q in pixels {
        let r = (q[0] - sonar[0]).hypot(q[1] - sonar[1]);
        let i = (r - r_min).max(0.0) as usize;
        if sum.len() <= i {
            sum.resize(i + 1, (0.0, 0.0, 0.0));
        }
        sum[i].0 += f64::from(canvas.get(q[0] as usize, q[1] as usize));
        sum[i].1 += r;
        sum[i].2 += 1.0;
    }
    (sum.len() >= 3).then(|| {
        sum.iter()
            .filter(|s| s.2 > 0.0)
            .map(|s| (s.1 / s.2, s.0 / s.2))
            .collect()
    })
}

/// The range of the peak of the front of `blob`'s return, px from
/// `sonar` (issue 36 item 2, the distance of Eq. 4.24 from the leading
/// edge): the canvas's pixels within `half_width_px` across the line of
/// sight of the blob's nearest pixel, from [`FRONT_WATER_PX`] in front of
/// it (the water the return rises from: a saturated blob holds no rise of
/// its own) to `depth_px` behind it (the post's face and the pulse's
/// length, with its fall), their ring
/// profile ([`ring_profile`]) and its peak behind the nearest pixel by
/// [`peak_in`]. The nearest pixel above the threshold moves with the gain and the pulse's energy (a
/// brighter display grows the blob towards the sonar, a tail or a long
/// pulse lowers the rise); the peak does not. None for fewer than 3 rings.
pub fn blob_front_peak_px(
    canvas: &GrayCanvas,
    blob: &Blob,
    sonar: [f64; 2],
    half_width_px: f64,
    depth_px: f64,
) -> Option<f64> {
    let r0 = blob.nearest_dist_px;
    if !r0.is_finite() || r0 < 1.0 {
        return None;
    }
    // The unit vector along the line of sight of the nearest pixel.
    let (ux, uy) = (
        (blob.nearest_px[0] - sonar[0]) / r0,
        (blob.nearest_px[1] - sonar[1]) / r0,
    );
    let (near, far) = ((r0 - FRONT_WATER_PX).max(0.0), r0 + depth_px);
    // The sector's bounding box on the canvas.
    let corners = [near, far].map(|r| {
        [-half_width_px, half_width_px]
            .map(|c| [sonar[0] + r * ux + c * uy, sonar[1] + r * uy - c * ux])
    });
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in corners.iter().flatten() {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    let clip = |v: f64, n: usize| v.clamp(0.0, n.saturating_sub(1) as f64) as usize;
    let (x0, x1) = (
        clip(x0.floor(), canvas.width()),
        clip(x1.ceil(), canvas.width()),
    );
    let (y0, y1) = (
        clip(y0.floor(), canvas.height()),
        clip(y1.ceil(), canvas.height()),
    );
    let sector = (y0..=y1)
        .flat_map(|y| (x0..=x1).map(move |x| [x as f64, y as f64]))
        .filter(|q| {
            let (dx, dy) = (q[0] - sonar[0], q[1] - sonar[1]);
            let along = dx * ux + dy * uy;
            let across = (dx * uy - dy * ux).abs();
            across <= half_width_px && (near..=far).contains(&along)
        });
    let profile = ring_profile(canvas, sector, sonar, near)?;
    // The peak is the blob's (a speckle in the water in front is not); the
    // water in front only gives the rise its foot.
    let lo = profile.iter().position(|s| s.0 >= r0 - 0.5)?;
    peak_in(&profile, lo, profile.len().saturating_sub(1))
}

/// How far in front of a blob's nearest pixel its front profile starts
/// ([`blob_front_peak_px`]), px: the water the return rises from, beyond
/// the threshold's and the filter's spread.
pub const FRONT_WATER_PX: f64 = 6.0;

/// How far the peak of `blob`'s return lies in front of the mean range of
/// its pixels, px (negative: nearer the sonar at `sonar`): the blob's
/// pixels binned into rings of 1 px about the sonar, each ring's mean grey
/// on `canvas` (the grey image, unfiltered) at the ring's mean range, and the peak of that profile
/// by [`peak_in`], against the pixels' mean range. The thesis fits the
/// circle to every pixel of a post's blob, whose middle a pulse tail puts
/// behind the post's face (+7.8 cm on T1 with a 6-bin tail). None for a
/// blob of fewer than 3 rings, and for one wider across the line of sight
/// than `max_width_px` (not a post: a stretch of net, whose rings cut
/// across its curve).
pub fn blob_peak_shift_px(
    canvas: &GrayCanvas,
    blob: &Blob,
    sonar: [f64; 2],
    max_width_px: f64,
) -> Option<f64> {
    let range = |q: [f64; 2]| (q[0] - sonar[0]).hypot(q[1] - sonar[1]);
    let bearing = |q: [f64; 2]| (q[0] - sonar[0]).atan2(sonar[1] - q[1]);
    let (mut r_min, mut r_sum, mut n) = (f64::INFINITY, 0.0, 0.0);
    let (mut b_min, mut b_max) = (f64::INFINITY, f64::NEG_INFINITY);
    for q in blob.pixels() {
        let r = range(q);
        r_min = r_min.min(r);
        r_sum += r;
        n += 1.0;
        let b = bearing(q);
        b_min = b_min.min(b);
        b_max = b_max.max(b);
    }
    if n < 1.0 || (b_max - b_min) * r_sum / n > max_width_px {
        return None;
    }
    let profile = ring_profile(canvas, blob.pixels(), sonar, r_min)?;
    peak_in(&profile, 0, profile.len().saturating_sub(1)).map(|r_peak| r_peak - r_sum / n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blobs::label_blobs;

    /// A flat top (saturated) read where its flanks meet: a symmetric one
    /// at its middle, one with a sharp rise and a slow fall near its onset
    /// (its middle 2 px behind the peak).
    #[test]
    fn a_flat_top_is_read_where_its_flanks_meet() {
        let symmetric = [
            (0.0, 100.0),
            (1.0, 255.0),
            (2.0, 255.0),
            (3.0, 255.0),
            (4.0, 100.0),
        ];
        let t = peak_in(&symmetric, 0, 4).unwrap();
        assert!((t - 2.0).abs() < 1e-9, "{t}");
        // Rise 155 grey in 1 px, fall 15 grey per px.
        let tail: Vec<(f64, f64)> = std::iter::once((0.0, 100.0))
            .chain((1..=5).map(|i| (f64::from(i), 255.0)))
            .chain((6..12).map(|i| (f64::from(i), 255.0 - 15.0 * f64::from(i - 5))))
            .collect();
        let t = peak_in(&tail, 0, tail.len() - 1).unwrap();
        assert!((1.0..1.5).contains(&t), "{t}");
        // A single peak: the parabola's vertex.
        let p = [(0.0, 10.0), (1.0, 30.0), (2.0, 30.0 - 1e-3), (3.0, 10.0)];
        let t = peak_in(&p, 0, 3).unwrap();
        assert!((t - 1.5).abs() < 0.01, "{t}");
        assert!(peak_in(&[], 0, 0).is_none());
    }

    /// A post's blob 6 px deep whose return peaks 2 px behind its front
    /// pixel and fades over the next 4 (a tail): its peak lies 1.5 px in
    /// front of the mean range of its pixels. A blob wider than the bound
    /// (the net band) has no lead.
    #[test]
    fn a_tailed_post_blob_leads_by_its_peak() {
        let mut c = GrayCanvas::thesis();
        let mut bin = GrayCanvas::thesis();
        let sonar = [256.0, 598.0];
        // Rows 400..406 (range 198..192 from the sonar's row), columns
        // 250..262; the peak on row 404 (range 194), the tail above it.
        for y in 400..406 {
            let g = [120, 150, 180, 210, 255, 200][y - 400];
            for x in 250..262 {
                c.set(x, y, g);
                bin.set(x, y, 255);
            }
        }
        let blobs = label_blobs(&bin, 10, sonar);
        assert_eq!(blobs.len(), 1);
        let lead = blob_peak_shift_px(&c, &blobs[0], sonar, 40.0).unwrap();
        // Mean range ~195.5 (rows 400..405 at 198..193, about the column
        // 256); peak on the row at range 194: -1.5 px, within the rings'
        // obliquity across 12 columns.
        assert!((lead + 1.5).abs() < 0.15, "{lead}");
        assert!(blob_peak_shift_px(&c, &blobs[0], sonar, 8.0).is_none());
    }

    /// A post's return in a log display, a Gaussian in range about the
    /// post's face at 200 px (sigma 6 px) over 12 columns, shown at two
    /// gains 6 dB apart (+15 grey): thresholded at the same grey, the
    /// nearest pixel moves towards the sonar by a pixel or more, the
    /// front's peak stays within 0.1 px of the face.
    #[test]
    fn the_front_of_a_post_is_read_at_its_face_at_any_gain() {
        let sonar = [256.0, 598.0];
        let face = 200.0;
        let read = |gain_grey: f64| {
            let mut c = GrayCanvas::thesis();
            let mut bin = GrayCanvas::thesis();
            for y in 370..420 {
                for x in 250..263 {
                    let r = (f64::from(x) - sonar[0]).hypot(f64::from(y) - sonar[1]);
                    // 40 dB over 255 grey; the peak 30 dB over the water.
                    let db = 30.0 * (-0.5 * ((r - face) / 6.0).powi(2)).exp();
                    let g = (40.0 + gain_grey + db * 255.0 / 40.0).clamp(0.0, 255.0);
                    c.set(x as usize, y as usize, g as u8);
                    if g >= 80.0 {
                        bin.set(x as usize, y as usize, 255);
                    }
                }
            }
            let blobs = label_blobs(&bin, 4, sonar);
            assert_eq!(blobs.len(), 1);
            let b = &blobs[0];
            (
                b.nearest_dist_px,
                blob_front_peak_px(&c, b, sonar, 3.0, 24.0).unwrap(),
            )
        };
        let (near_dim, front_dim) = read(0.0);
        let (near_bright, front_bright) = read(15.0);
        assert!(near_dim - near_bright >= 1.0, "{near_dim} {near_bright}");
        assert!((front_dim - face).abs() < 0.1, "{front_dim}");
        assert!((front_bright - face).abs() < 0.1, "{front_bright}");
    }
}
