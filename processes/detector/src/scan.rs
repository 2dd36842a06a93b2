//! Polar sonar frame → Cartesian canvas (Eq. 4.2–4.4, 4.19).
//!
//! Canvas pixel (x, y) is the point of {M} with
//! `M_x = (h − y)·m_per_px` (forward) and `M_y = (x − w/2)·m_per_px`
//! (starboard), i.e. the inverse of `x = M_y·h/R + w/2`, `y = −M_x·h/R + h`.
//! Its range and azimuth pick the frame's samples by bilinear interpolation
//! in (beam, bin), using the frame's own azimuth table and range fields, so a
//! 128-beam, right-to-left or non-uniform sonar converts as well as the
//! simulator's 512 uniform beams. Pixels outside the fan (half a beam spacing
//! beyond the outermost beams, half a bin beyond the first and last bins) are 0.

use shared_types::{SonarFrame, MAX_BEAMS, MAX_BINS};

use crate::{DetectError, GrayCanvas};

/// Fixed-point bits of the interpolation weights.
const WBITS: u32 = 8;
const WONE: u32 = 1 << WBITS;

#[derive(Debug, Clone, Copy)]
struct Entry {
    /// Canvas pixel index.
    pix: u32,
    /// Data index of (bin m, beam of sorted index s).
    i0: u32,
    /// Data offset to the beam of sorted index s + 1 (0 at the fan edge).
    db: i32,
    /// Data offset to bin m + 1 (0 at the last bin).
    dr: u32,
    /// Weight of the second beam, /256.
    wb: u16,
    /// Weight of the second bin, /256.
    wr: u16,
}

#[derive(Debug, Clone, PartialEq)]
struct Geometry {
    n_beams: u32,
    n_bins: u32,
    range_start_bits: u64,
    range_step_bits: u64,
    azimuth_bits: Vec<u32>,
    m_per_px_bits: u64,
    width: usize,
    height: usize,
}

/// Scan converter with a lookup table cached per frame geometry; the table is
/// rebuilt only when the beam table, range fields, size or scale change.
#[derive(Debug, Clone)]
pub struct ScanConverter {
    m_per_px: f64,
    width: usize,
    height: usize,
    geometry: Option<Geometry>,
    lut: Vec<Entry>,
    rebuilds: u64,
    /// Threads of [`ScanConverter::convert`] (bands of canvas pixels).
    threads: usize,
}

/// Checks a frame header; returns the beam order sorted by azimuth.
pub fn validate_frame(frame: &SonarFrame) -> Result<Vec<usize>, DetectError> {
    let nb = frame.n_beams as usize;
    let nr = frame.n_bins as usize;
    let bad = |m: String| Err(DetectError::BadFrame(m));
    if !(2..=MAX_BEAMS).contains(&nb) {
        return bad(format!("n_beams = {nb}, must be in 2..={MAX_BEAMS}"));
    }
    if !(1..=MAX_BINS).contains(&nr) {
        return bad(format!("n_bins = {nr}, must be in 1..={MAX_BINS}"));
    }
    if !frame.range_start_m.is_finite() || frame.range_start_m < 0.0 {
        return bad(format!("range_start_m = {}", frame.range_start_m));
    }
    if !frame.range_step_m.is_finite() || frame.range_step_m <= 0.0 {
        return bad(format!("range_step_m = {}", frame.range_step_m));
    }
    let az = &frame.beam_azimuth_rad[..nb];
    let half_pi = std::f32::consts::FRAC_PI_2;
    if let Some((i, a)) = az
        .iter()
        .enumerate()
        .find(|(_, a)| !a.is_finite() || a.abs() >= half_pi)
    {
        return bad(format!(
            "beam_azimuth_rad[{i}] = {a} (finite, |az| < pi/2 required)"
        ));
    }
    let mut order: Vec<usize> = (0..nb).collect();
    order.sort_by(|&a, &b| az[a].total_cmp(&az[b]));
    if let Some(w) = order.windows(2).find(|w| az[w[1]] <= az[w[0]]) {
        return bad(format!(
            "beams {} and {} share azimuth {}",
            w[0], w[1], az[w[0]]
        ));
    }
    Ok(order)
}

impl ScanConverter {
    /// A converter to a `width` × `height` canvas at `m_per_px` metres per
    /// pixel (the thesis: 512 × 598 at 15 m / 598).
    pub fn new(width: usize, height: usize, m_per_px: f64) -> Result<Self, DetectError> {
        if !(m_per_px.is_finite() && m_per_px > 0.0) {
            return Err(DetectError::BadParameter {
                name: "m_per_px",
                message: format!("{m_per_px}"),
            });
        }
        if width == 0 || height == 0 || width * height > u32::MAX as usize {
            return Err(DetectError::BadParameter {
                name: "canvas size",
                message: format!("{width}x{height}"),
            });
        }
        Ok(Self {
            m_per_px,
            width,
            height,
            geometry: None,
            lut: Vec::new(),
            rebuilds: 0,
            threads: 1,
        })
    }

    /// Converts in bands of canvas pixels on up to `threads` threads (the
    /// caller's among them): every pixel is computed on its own, so the
    /// canvas is the same for any count.
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = threads.max(1);
        self
    }

    /// The thesis canvas (512 × 598) for a sonar of maximum range `range_max_m`.
    pub fn thesis(range_max_m: f64) -> Result<Self, DetectError> {
        Self::new(
            shared_types::CANVAS_WIDTH_PX,
            shared_types::CANVAS_HEIGHT_PX,
            crate::canvas::canvas_m_per_px(range_max_m),
        )
    }

    /// Metres per pixel.
    pub fn m_per_px(&self) -> f64 {
        self.m_per_px
    }

    /// How many times the lookup table was built.
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    /// Pixels inside the fan of the last geometry.
    pub fn fan_pixels(&self) -> usize {
        self.lut.len()
    }

    /// The canvas indices of the fan's pixels of the last geometry.
    pub fn fan_pixel_indices(&self) -> impl Iterator<Item = usize> + '_ {
        self.lut.iter().map(|e| e.pix as usize)
    }

    fn geometry_of(&self, frame: &SonarFrame) -> Geometry {
        let nb = (frame.n_beams as usize).min(MAX_BEAMS);
        Geometry {
            n_beams: frame.n_beams,
            n_bins: frame.n_bins,
            range_start_bits: frame.range_start_m.to_bits(),
            range_step_bits: frame.range_step_m.to_bits(),
            azimuth_bits: frame.beam_azimuth_rad[..nb]
                .iter()
                .map(|a| a.to_bits())
                .collect(),
            m_per_px_bits: self.m_per_px.to_bits(),
            width: self.width,
            height: self.height,
        }
    }

    fn geometry_matches(&self, frame: &SonarFrame) -> bool {
        let Some(g) = &self.geometry else {
            return false;
        };
        let nb = frame.n_beams as usize;
        g.n_beams == frame.n_beams
            && g.n_bins == frame.n_bins
            && g.range_start_bits == frame.range_start_m.to_bits()
            && g.range_step_bits == frame.range_step_m.to_bits()
            && nb <= MAX_BEAMS
            && g.azimuth_bits.len() == nb
            && g.azimuth_bits
                .iter()
                .zip(&frame.beam_azimuth_rad[..nb])
                .all(|(b, a)| *b == a.to_bits())
    }

    /// Builds the table of `frame`'s geometry: the rows in bands on the
    /// converter's threads, joined in row order (the table is the same for
    /// any thread count; issue 35: ≈ 50 ms of `atan2` and square roots on one
    /// thread, at the first frame of every run).
    fn build(&mut self, frame: &SonarFrame, order: &[usize]) {
        let nb = frame.n_beams as usize;
        let nr = frame.n_bins as usize;
        let az: Vec<f64> = order
            .iter()
            .map(|&i| f64::from(frame.beam_azimuth_rad[i]))
            .collect();
        let lo = az[0] - 0.5 * (az[1] - az[0]);
        let hi = az[nb - 1] + 0.5 * (az[nb - 1] - az[nb - 2]);
        let (r0, dr) = (frame.range_start_m, frame.range_step_m);
        let (w, h) = (self.width, self.height);
        let half_w = w as f64 / 2.0;
        let m_per_px = self.m_per_px;
        let threads = self.threads.max(1);
        let bands: Vec<std::ops::Range<usize>> = (0..threads)
            .map(|b| b * h / threads..(b + 1) * h / threads)
            .collect();
        let row_entries = |ys: &std::ops::Range<usize>| {
            let mut lut = Vec::new();
            for y in ys.clone() {
                let mx = (h - y) as f64 * m_per_px;
                for x in 0..w {
                    let my = (x as f64 - half_w) * m_per_px;
                    let theta = my.atan2(mx);
                    if theta < lo || theta > hi {
                        continue;
                    }
                    let rho = ((mx * mx + my * my).sqrt() - r0) / dr;
                    if !(-0.5..=nr as f64 - 0.5).contains(&rho) {
                        continue;
                    }
                    let rho = rho.clamp(0.0, (nr - 1) as f64);
                    let m = (rho.floor() as usize).min(nr - 1);
                    let (dr_off, wr) = if m + 1 < nr {
                        (nb as u32, rho - m as f64)
                    } else {
                        (0, 0.0)
                    };
                    // Sorted index s with az[s] <= theta < az[s+1].
                    let s_hi = az.partition_point(|&a| a <= theta);
                    let (s, db, wb) = if s_hi == 0 {
                        (0, 0, 0.0)
                    } else if s_hi >= nb {
                        (nb - 1, 0, 0.0)
                    } else {
                        let s = s_hi - 1;
                        let f = (theta - az[s]) / (az[s + 1] - az[s]);
                        (s, order[s + 1] as i32 - order[s] as i32, f)
                    };
                    let q = |f: f64| ((f * f64::from(WONE)).round() as u32).min(WONE) as u16;
                    lut.push(Entry {
                        pix: (y * w + x) as u32,
                        i0: (m * nb + order[s]) as u32,
                        db,
                        dr: dr_off,
                        wb: q(wb),
                        wr: q(wr),
                    });
                }
            }
            lut
        };
        let parts = crate::par::map_in_order(threads, &bands, |_, ys| row_entries(ys));
        self.lut.clear();
        for part in parts {
            self.lut.extend_from_slice(&part);
        }
        self.geometry = Some(self.geometry_of(frame));
        self.rebuilds += 1;
    }

    /// Converts `frame` into `out` (resized to the converter's canvas if needed).
    pub fn convert(&mut self, frame: &SonarFrame, out: &mut GrayCanvas) -> Result<(), DetectError> {
        if !self.geometry_matches(frame) {
            let order = validate_frame(frame)?;
            self.build(frame, &order);
        }
        out.ensure_size(self.width, self.height);
        let dst = out.data_mut();
        dst.fill(0);
        let data = &frame.data[..frame.n_beams as usize * frame.n_bins as usize];
        // Bands of the table (ascending pixels), each with its own part of
        // the canvas.
        let per = self
            .lut
            .len()
            .div_ceil(self.threads.clamp(1, self.lut.len().max(1)))
            .max(1);
        let mut rest = dst;
        let mut base = 0usize;
        let mut bands = Vec::with_capacity(self.threads);
        for part in self.lut.chunks(per) {
            let end = part.last().map_or(base, |e| e.pix as usize + 1);
            let (mine, tail) = std::mem::take(&mut rest).split_at_mut(end - base);
            bands.push((part, base, mine));
            rest = tail;
            base = end;
        }
        let mut bands = bands.into_iter();
        let first = bands.next();
        std::thread::scope(|sc| {
            for (part, base, mine) in bands {
                sc.spawn(move || convert_band(part, data, base, mine));
            }
            if let Some((part, base, mine)) = first {
                convert_band(part, data, base, mine);
            }
        });
        Ok(())
    }
}

/// The pixels of table entries `lut` into `dst`, the canvas from pixel
/// `base` on.
fn convert_band(lut: &[Entry], data: &[u8], base: usize, dst: &mut [u8]) {
    for e in lut {
        let i0 = e.i0 as usize;
        let i1 = (e.i0 as i64 + i64::from(e.db)) as usize;
        let dr = e.dr as usize;
        let (wb, wr) = (u32::from(e.wb), u32::from(e.wr));
        let (v00, v01) = (u32::from(data[i0]), u32::from(data[i1]));
        let (v10, v11) = (u32::from(data[i0 + dr]), u32::from(data[i1 + dr]));
        let top = v00 * (WONE - wb) + v01 * wb;
        let bot = v10 * (WONE - wb) + v11 * wb;
        let v = (top * (WONE - wr) + bot * wr + (1 << (2 * WBITS - 1))) >> (2 * WBITS);
        dst[e.pix as usize - base] = v.min(255) as u8;
    }
}
