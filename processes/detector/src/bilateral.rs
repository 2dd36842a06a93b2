//! OpenCV-exact bilateral filter (Eq. 4.5–4.7) and a fused, pruned
//! bilateral + binary threshold (Eq. 4.8).
//!
//! Semantics are those of `cv2.bilateralFilter(src, d, sigmaColor,
//! sigmaSpace)` on 8-bit single-channel images, generic (non-IPP) path of
//! `modules/imgproc/src/bilateral_filter.*`: σ ≤ 0 → 1; radius = d/2, or
//! cvRound(1.5·σs) when d ≤ 0, at least 1; the neighbourhood is the disk
//! `sqrt(i²+j²) ≤ radius` enumerated row by row; space weight
//! `(float)exp(r²·(−0.5/σs²))`, colour weight LUT `(float)exp(Δ²·(−0.5/σc²))`,
//! Δ = 0..255; BORDER_REFLECT_101; per pixel `wsum += w; sum += val·w` in f32
//! in that order (fused multiply-add where OpenCV's AVX2 dispatch uses
//! `v_muladd`), result `cvRound(sum/wsum)` (round half to even).
//! OpenCV special-cases the orders of radius 1 and 2 (maxk 5 and 13): only
//! their f32 rounding can differ, by at most one grey level at exact ties.

use crate::{DetectError, GrayCanvas};

/// How the `sum += val·w` accumulation is rounded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accumulation {
    /// Fused multiply-add when the CPU has FMA (what OpenCV's AVX2/AVX-512
    /// dispatch computes on such a CPU), separate otherwise.
    Auto,
    /// Always fused (`f32::mul_add`; slow without hardware FMA).
    Fused,
    /// Always a rounded product then a rounded sum (OpenCV's SSE path).
    Separate,
}

/// A prepared bilateral filter: kernel tables and scratch buffers.
#[derive(Debug, Clone)]
pub struct Bilateral {
    radius: usize,
    /// (dy, dx) of each kernel tap, OpenCV order.
    taps: Vec<(isize, isize)>,
    space_w: Vec<f32>,
    color_w: [f32; 256],
    fused: bool,
    tap_ofs: Vec<isize>,
    padded: Vec<u8>,
    pw: usize,
    ph: usize,
    sum: Vec<f32>,
    wsum: Vec<f32>,
    /// Threads of [`Bilateral::filter_threshold_map`] (bands of rows; the
    /// same result for any count).
    threads: usize,
    /// Pixels computed exactly by the last [`Bilateral::filter_threshold`].
    pub last_evaluated: usize,
}

/// OpenCV `borderInterpolate` for BORDER_REFLECT_101.
fn reflect101(p: isize, len: usize) -> usize {
    let len = len as isize;
    if len <= 1 {
        return 0;
    }
    let mut p = p;
    while p < 0 || p >= len {
        if p < 0 {
            p = -p;
        } else {
            p = 2 * (len - 1) - p;
        }
    }
    p as usize
}

/// cvRound of a double: round half to even.
fn cv_round(x: f64) -> i64 {
    x.round_ties_even() as i64
}

fn fma_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

impl Bilateral {
    /// Prepares `cv2.bilateralFilter(_, d, sigma_color, sigma_space)`.
    pub fn new(
        d: i32,
        sigma_color: f64,
        sigma_space: f64,
        accumulation: Accumulation,
    ) -> Result<Self, DetectError> {
        if !sigma_color.is_finite() || !sigma_space.is_finite() {
            return Err(DetectError::BadParameter {
                name: "bilateral sigma",
                message: format!("sigma_color {sigma_color}, sigma_space {sigma_space}"),
            });
        }
        let sc = if sigma_color <= 0.0 { 1.0 } else { sigma_color };
        let ss = if sigma_space <= 0.0 { 1.0 } else { sigma_space };
        let gc = -0.5 / (sc * sc);
        let gs = -0.5 / (ss * ss);
        let radius = if d <= 0 {
            cv_round(ss * 1.5)
        } else {
            i64::from(d / 2)
        }
        .max(1);
        if radius > 64 {
            return Err(DetectError::BadParameter {
                name: "bilateral d",
                message: format!("radius {radius} > 64"),
            });
        }
        let radius = radius as usize;
        let mut color_w = [0f32; 256];
        for (i, c) in color_w.iter_mut().enumerate() {
            *c = ((i * i) as f64 * gc).exp() as f32;
        }
        let mut taps = Vec::new();
        let mut space_w = Vec::new();
        let ri = radius as isize;
        for i in -ri..=ri {
            for j in -ri..=ri {
                let r = ((i * i + j * j) as f64).sqrt();
                if r > radius as f64 {
                    continue;
                }
                space_w.push((r * r * gs).exp() as f32);
                taps.push((i, j));
            }
        }
        let fused = match accumulation {
            Accumulation::Auto => fma_available(),
            Accumulation::Fused => true,
            Accumulation::Separate => false,
        };
        Ok(Self {
            radius,
            taps,
            space_w,
            color_w,
            fused,
            tap_ofs: Vec::new(),
            padded: Vec::new(),
            pw: 0,
            ph: 0,
            sum: Vec::new(),
            wsum: Vec::new(),
            threads: 1,
            last_evaluated: 0,
        })
    }

    /// Kernel radius, px.
    pub fn radius(&self) -> usize {
        self.radius
    }

    /// Number of kernel taps (OpenCV's `maxk`).
    pub fn taps(&self) -> usize {
        self.taps.len()
    }

    /// Whether sums are accumulated with fused multiply-add.
    pub fn fused(&self) -> bool {
        self.fused
    }

    fn pad(&mut self, src: &GrayCanvas) {
        let (w, h, r) = (src.width(), src.height(), self.radius);
        self.pw = w + 2 * r;
        self.ph = h + 2 * r;
        self.padded.resize(self.pw * self.ph, 0);
        let pw = self.pw as isize;
        self.tap_ofs = self.taps.iter().map(|&(dy, dx)| dy * pw + dx).collect();
        let s = src.data();
        let xmap: Vec<usize> = (0..self.pw)
            .map(|x| reflect101(x as isize - r as isize, w))
            .collect();
        for py in 0..self.ph {
            let sy = reflect101(py as isize - r as isize, h);
            let srow = &s[sy * w..sy * w + w];
            let drow = &mut self.padded[py * self.pw..(py + 1) * self.pw];
            drow[r..r + w].copy_from_slice(srow);
            for x in (0..r).chain(r + w..self.pw) {
                drow[x] = srow[xmap[x]];
            }
        }
    }

    /// Threads of the thresholded filter (at least 1): bands of rows
    /// filtered side by side, bit for bit what one thread gives.
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = threads.max(1);
        self
    }

    /// Exact filter of the pixels `x0..x1` of row `y` into `out[x0..x1]`.
    fn span(&mut self, y: usize, x0: usize, x1: usize, out: &mut [u8]) {
        let (mut sum, mut wsum) = (
            std::mem::take(&mut self.sum),
            std::mem::take(&mut self.wsum),
        );
        self.span_with(y, x0, x1, out, &mut sum, &mut wsum);
        (self.sum, self.wsum) = (sum, wsum);
    }

    /// [`Bilateral::span`] with the caller's accumulators.
    fn span_with(
        &self,
        y: usize,
        x0: usize,
        x1: usize,
        out: &mut [u8],
        sum: &mut Vec<f32>,
        wsum: &mut Vec<f32>,
    ) {
        let n = x1 - x0;
        sum.clear();
        sum.resize(n, 0.0);
        wsum.clear();
        wsum.resize(n, 0.0);
        let args = SpanArgs {
            padded: &self.padded,
            pw: self.pw,
            r: self.radius,
            taps: &self.taps,
            tap_ofs: &self.tap_ofs,
            space_w: &self.space_w,
            color_w: &self.color_w,
            y,
            x0,
        };
        #[cfg(target_arch = "x86_64")]
        if self.fused && avx2_fma_available() {
            // SAFETY: the CPU supports AVX2 and FMA (checked at runtime just
            // above), the only requirement of `span_avx2`'s target features.
            unsafe { span_avx2(&args, sum, wsum) };
            finish(sum, wsum, &mut out[x0..x1]);
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if self.fused && fma_available() {
            // SAFETY: the CPU supports FMA (checked at runtime just above),
            // which is the only requirement of `span_fma`'s target feature.
            unsafe { span_fma(&args, sum, wsum) };
            finish(sum, wsum, &mut out[x0..x1]);
            return;
        }
        if self.fused {
            span_generic::<true>(&args, sum, wsum);
        } else {
            span_generic::<false>(&args, sum, wsum);
        }
        finish(sum, wsum, &mut out[x0..x1]);
    }

    /// Full filter of `src` into `dst` (resized as needed).
    pub fn filter(&mut self, src: &GrayCanvas, dst: &mut GrayCanvas) {
        dst.ensure_size(src.width(), src.height());
        if src.width() == 0 || src.height() == 0 {
            return;
        }
        self.pad(src);
        let w = src.width();
        for y in 0..src.height() {
            let row = &mut dst.data_mut()[y * w..(y + 1) * w];
            self.span(y, 0, w, row);
        }
        self.last_evaluated = w * src.height();
    }

    /// `threshold(filter(src), xi)` computed without filtering the pixels
    /// whose result is decided by the neighbourhood's range: a bilateral
    /// output is a convex combination of the neighbourhood's values, so it is
    /// < ξ where the maximum over the (2r+1)² square ⊇ disk is < ξ and ≥ ξ
    /// where the minimum is ≥ ξ. The remaining pixels are filtered exactly, so
    /// the result is bit-identical to thresholding [`Bilateral::filter`].
    pub fn filter_threshold(&mut self, src: &GrayCanvas, xi: u8, dst: &mut GrayCanvas) {
        self.filter_threshold_by(src, |_| xi, dst);
    }

    /// [`Bilateral::filter_threshold`] with a ξ per pixel (`xi_map`, the
    /// canvas's size; a CFAR along range, `cfar::RangeCfar`): the same
    /// bounds decide each pixel against its own ξ. A map of another size
    /// thresholds every pixel at 255.
    pub fn filter_threshold_map(&mut self, src: &GrayCanvas, xi_map: &[u8], dst: &mut GrayCanvas) {
        if xi_map.len() == src.data().len() {
            self.filter_threshold_by(src, |i| xi_map[i], dst);
        } else {
            self.filter_threshold_by(src, |_| 255, dst);
        }
    }

    fn filter_threshold_by(
        &mut self,
        src: &GrayCanvas,
        xi_at: impl Fn(usize) -> u8 + Sync,
        dst: &mut GrayCanvas,
    ) {
        let (w, h) = (src.width(), src.height());
        dst.ensure_size(w, h);
        if w == 0 || h == 0 {
            return;
        }
        self.pad(src);
        // Bands of rows, each written by one thread into its own rows of
        // `dst`: every pixel is decided or filtered as by one thread.
        let threads = self.threads.clamp(1, h);
        let band = h.div_ceil(threads);
        let this = &*self;
        let xi_at = &xi_at;
        let evaluated: usize = if threads == 1 {
            this.threshold_rows(0, dst.data_mut(), xi_at)
        } else {
            std::thread::scope(|s| {
                let mut bands = dst.data_mut().chunks_mut(band * w).enumerate();
                let first = bands.next();
                let handles: Vec<_> = bands
                    .map(|(k, rows)| s.spawn(move || this.threshold_rows(k * band, rows, xi_at)))
                    .collect();
                let mut n = first.map_or(0, |(_, rows)| this.threshold_rows(0, rows, xi_at));
                for hd in handles {
                    match hd.join() {
                        Ok(k) => n += k,
                        Err(p) => std::panic::resume_unwind(p),
                    }
                }
                n
            })
        };
        self.last_evaluated = evaluated;
    }

    /// The thresholded filter of the rows `y0..` that `rows` holds (whole
    /// rows of the output); returns the pixels filtered exactly.
    fn threshold_rows(&self, y0: usize, rows: &mut [u8], xi_at: &impl Fn(usize) -> u8) -> usize {
        let w = self.pw - 2 * self.radius;
        let (mut sum, mut wsum) = (Vec::new(), Vec::new());
        let mut evaluated = 0;
        let mut row = vec![0u8; w];
        // The bounds of this band's rows, on this band's thread (issue 35:
        // computed for the whole image up front, they were the filter's
        // largest single-threaded part).
        let (nmax, nmin) = square_range(
            &self.padded,
            self.pw,
            self.radius,
            y0,
            y0 + rows.len() / w.max(1),
        );
        let base = y0 * w;
        for (dy, out) in rows.chunks_mut(w).enumerate() {
            let y = y0 + dy;
            let mut x = 0;
            while x < w {
                let i = y * w + x;
                let xi = xi_at(i);
                if nmax[i - base] < xi {
                    row[x] = 0;
                    x += 1;
                } else if nmin[i - base] >= xi {
                    row[x] = 255;
                    x += 1;
                } else {
                    // A run of undecided pixels, merged with runs less than
                    // 16 px further and widened to whole 16-px blocks: the
                    // extra pixels are filtered exactly too, so thresholding
                    // them gives the value the bounds would have given.
                    let undecided = |x: usize| {
                        let i = y * w + x;
                        let xi = xi_at(i);
                        nmax[i - base] >= xi && nmin[i - base] < xi
                    };
                    let mut x0 = x;
                    let mut last = x;
                    while x < w && x - last < 16 {
                        if undecided(x) {
                            last = x;
                        }
                        x += 1;
                    }
                    x = last + 1;
                    let len = (x - x0).div_ceil(16) * 16;
                    if len <= w {
                        if x0 + len <= w {
                            x = x0 + len;
                        } else {
                            x = w;
                            x0 = w - len;
                        }
                    }
                    self.span_with(y, x0, x, &mut row, &mut sum, &mut wsum);
                    for (j, v) in row[x0..x].iter_mut().enumerate() {
                        *v = if *v >= xi_at(y * w + x0 + j) { 255 } else { 0 };
                    }
                    evaluated += x - x0;
                }
            }
            out.copy_from_slice(&row);
        }
        evaluated
    }
}

/// Max and min over the (2r+1)² square about each pixel of the output rows
/// `y0..y1` (separable, on the padded image's rows `y0..y1 + 2r`), row by
/// row, `pw - 2r` a row: bounds on every value the disk's filter can give,
/// for the threshold's pruning.
fn square_range(padded: &[u8], pw: usize, r: usize, y0: usize, y1: usize) -> (Vec<u8>, Vec<u8>) {
    let w = pw - 2 * r;
    let k = 2 * r + 1;
    let rows = y1.saturating_sub(y0);
    if w == 0 || rows == 0 {
        return (Vec::new(), Vec::new());
    }
    // Along the rows, then down the columns ([`widen`]).
    let mut hmax = vec![0u8; (rows + 2 * r) * w];
    let mut hmin = vec![0u8; (rows + 2 * r) * w];
    for (i, (omax, omin)) in hmax
        .chunks_exact_mut(w)
        .zip(hmin.chunks_exact_mut(w))
        .enumerate()
    {
        let py = y0 + i;
        let prow = &padded[py * pw..(py + 1) * pw];
        omax.copy_from_slice(&prow[..w]);
        omin.copy_from_slice(&prow[..w]);
        for d in 1..k {
            let s = &prow[d..d + w];
            widen(omax, omin, s, s);
        }
    }
    let mut nmax = vec![0u8; rows * w];
    let mut nmin = vec![0u8; rows * w];
    for (y, (omax, omin)) in nmax
        .chunks_exact_mut(w)
        .zip(nmin.chunks_exact_mut(w))
        .enumerate()
    {
        omax.copy_from_slice(&hmax[y * w..(y + 1) * w]);
        omin.copy_from_slice(&hmin[y * w..(y + 1) * w]);
        for d in 1..k {
            let at = (y + d) * w;
            widen(omax, omin, &hmax[at..at + w], &hmin[at..at + w]);
        }
    }
    (nmax, nmin)
}

/// `omax` and `omin` widened by `smax` and `smin`, element by element
/// (each a slice against a slice, vectorised; max and min apart).
fn widen(omax: &mut [u8], omin: &mut [u8], smax: &[u8], smin: &[u8]) {
    for (a, &v) in omax.iter_mut().zip(smax) {
        *a = (*a).max(v);
    }
    for (b, &v) in omin.iter_mut().zip(smin) {
        *b = (*b).min(v);
    }
}

#[derive(Clone, Copy)]
struct SpanArgs<'a> {
    padded: &'a [u8],
    pw: usize,
    r: usize,
    taps: &'a [(isize, isize)],
    /// Linear offset of each tap relative to the centre pixel.
    tap_ofs: &'a [isize],
    space_w: &'a [f32],
    color_w: &'a [f32; 256],
    y: usize,
    x0: usize,
}

#[inline(always)]
fn span_generic<const FUSED: bool>(a: &SpanArgs<'_>, sum: &mut [f32], wsum: &mut [f32]) {
    let n = sum.len();
    let cy = a.y + a.r;
    let c0 = cy * a.pw + a.r + a.x0;
    let centre = &a.padded[c0..c0 + n];
    for (&(dy, dx), &sw) in a.taps.iter().zip(a.space_w) {
        let k0 = ((cy as isize + dy) as usize) * a.pw + ((a.r + a.x0) as isize + dx) as usize;
        let kv = &a.padded[k0..k0 + n];
        for (((s, ws), &v), &c) in sum.iter_mut().zip(wsum.iter_mut()).zip(kv).zip(centre) {
            let w = sw * a.color_w[usize::from(v.abs_diff(c))];
            *ws += w;
            let vf = f32::from(v);
            *s = if FUSED {
                vf.mul_add(w, *s)
            } else {
                *s + vf * w
            };
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma,avx2")]
unsafe fn span_fma(a: &SpanArgs<'_>, sum: &mut [f32], wsum: &mut [f32]) {
    span_generic::<true>(a, sum, wsum);
}

#[cfg(target_arch = "x86_64")]
fn avx2_fma_available() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// AVX2 version of `span_generic::<true>`: 8 pixels per step, the kernel
/// taps inner with the sums in registers. Per pixel and lane it performs the
/// same IEEE operations in the same order (w = sw·cw[|Δ|]; wsum += w;
/// sum = fma(val, w, sum)), so its results are bit-identical.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn span_avx2(a: &SpanArgs<'_>, sum: &mut [f32], wsum: &mut [f32]) {
    use std::arch::x86_64::*;
    let n = sum.len().min(wsum.len());
    let n8 = n / 8 * 8;
    let cy = a.y + a.r;
    let c0 = cy * a.pw + a.r + a.x0;
    let ofs = a.tap_ofs;
    // Every byte any tap of this span reads lies inside `padded`.
    let lo = c0 as isize + ofs.iter().copied().min().unwrap_or(0);
    let hi = c0 as isize + n as isize + ofs.iter().copied().max().unwrap_or(0);
    if lo < 0 || hi > a.padded.len() as isize {
        span_generic::<true>(a, sum, wsum);
        return;
    }
    let base = a.padded.as_ptr();
    let cw = a.color_w.as_ptr();
    let mut j = 0;
    // Two blocks of 8 per step, to overlap the gathers' latency.
    while j + 16 <= n8 {
        let c = c0 + j;
        // SAFETY: c + 16 <= c0 + n <= padded.len() (checked above via `hi`
        // with the centre tap, offset 0); each _mm_loadl_epi64 reads 8 bytes.
        let (cv0, cv1) = unsafe {
            (
                _mm256_cvtepu8_epi32(_mm_loadl_epi64(base.add(c) as *const __m128i)),
                _mm256_cvtepu8_epi32(_mm_loadl_epi64(base.add(c + 8) as *const __m128i)),
            )
        };
        let (mut vs0, mut vws0) = (_mm256_setzero_ps(), _mm256_setzero_ps());
        let (mut vs1, mut vws1) = (_mm256_setzero_ps(), _mm256_setzero_ps());
        for (&o, &sw) in ofs.iter().zip(a.space_w) {
            // SAFETY: c + o >= lo >= 0 and c + o + 16 <= hi <= padded.len()
            // (checked above); gather indices are |Δ| of two u8, in 0..=255,
            // inside the 256-entry colour table.
            unsafe {
                let p = base.offset(c as isize + o);
                let swv = _mm256_set1_ps(sw);
                let v0 = _mm256_cvtepu8_epi32(_mm_loadl_epi64(p as *const __m128i));
                let v1 = _mm256_cvtepu8_epi32(_mm_loadl_epi64(p.add(8) as *const __m128i));
                let d0 = _mm256_abs_epi32(_mm256_sub_epi32(v0, cv0));
                let d1 = _mm256_abs_epi32(_mm256_sub_epi32(v1, cv1));
                let w0 = _mm256_mul_ps(swv, _mm256_i32gather_ps::<4>(cw, d0));
                let w1 = _mm256_mul_ps(swv, _mm256_i32gather_ps::<4>(cw, d1));
                vws0 = _mm256_add_ps(vws0, w0);
                vs0 = _mm256_fmadd_ps(_mm256_cvtepi32_ps(v0), w0, vs0);
                vws1 = _mm256_add_ps(vws1, w1);
                vs1 = _mm256_fmadd_ps(_mm256_cvtepi32_ps(v1), w1, vs1);
            }
        }
        // SAFETY: j + 16 <= n8 <= n <= sum.len(), wsum.len().
        unsafe {
            _mm256_storeu_ps(sum.as_mut_ptr().add(j), vs0);
            _mm256_storeu_ps(wsum.as_mut_ptr().add(j), vws0);
            _mm256_storeu_ps(sum.as_mut_ptr().add(j + 8), vs1);
            _mm256_storeu_ps(wsum.as_mut_ptr().add(j + 8), vws1);
        }
        j += 16;
    }
    while j < n8 {
        let c = c0 + j;
        // SAFETY: c + 8 <= c0 + n <= padded.len() (checked above via `hi`
        // with the centre tap, offset 0); _mm_loadl_epi64 reads 8 bytes.
        let cv = unsafe { _mm256_cvtepu8_epi32(_mm_loadl_epi64(base.add(c) as *const __m128i)) };
        let mut vs = _mm256_setzero_ps();
        let mut vws = _mm256_setzero_ps();
        for (&o, &sw) in ofs.iter().zip(a.space_w) {
            // SAFETY: c + o >= lo >= 0 and c + o + 8 <= hi <= padded.len()
            // (checked above); the gather indices are |Δ| of two u8 values,
            // in 0..=255, inside the 256-entry colour table.
            unsafe {
                let p = base.offset(c as isize + o);
                let v = _mm256_cvtepu8_epi32(_mm_loadl_epi64(p as *const __m128i));
                let d = _mm256_abs_epi32(_mm256_sub_epi32(v, cv));
                let w = _mm256_mul_ps(_mm256_set1_ps(sw), _mm256_i32gather_ps::<4>(cw, d));
                vws = _mm256_add_ps(vws, w);
                vs = _mm256_fmadd_ps(_mm256_cvtepi32_ps(v), w, vs);
            }
        }
        // SAFETY: j + 8 <= n8 <= n <= sum.len(), wsum.len().
        unsafe {
            _mm256_storeu_ps(sum.as_mut_ptr().add(j), vs);
            _mm256_storeu_ps(wsum.as_mut_ptr().add(j), vws);
        }
        j += 8;
    }
    if n8 < n {
        let tail = SpanArgs {
            x0: a.x0 + n8,
            ..*a
        };
        span_generic::<true>(&tail, &mut sum[n8..n], &mut wsum[n8..n]);
    }
}

fn finish(sum: &[f32], wsum: &[f32], out: &mut [u8]) {
    for ((o, &s), &ws) in out.iter_mut().zip(sum).zip(wsum) {
        *o = (s / ws).round_ties_even().clamp(0.0, 255.0) as u8;
    }
}

/// `cv2.bilateralFilter(src, d, sigma_color, sigma_space)` (see the module docs).
pub fn bilateral_filter(
    src: &GrayCanvas,
    d: i32,
    sigma_color: f64,
    sigma_space: f64,
) -> Result<GrayCanvas, DetectError> {
    filtered(src, d, sigma_color, sigma_space, |f, out| {
        f.filter(src, out)
    })
}

/// `threshold(bilateral_filter(src, …), xi)`, bit-identical, computing the
/// filter only where the neighbourhood's range straddles ξ.
pub fn bilateral_threshold_fast(
    src: &GrayCanvas,
    d: i32,
    sigma_color: f64,
    sigma_space: f64,
    xi: u8,
) -> Result<GrayCanvas, DetectError> {
    filtered(src, d, sigma_color, sigma_space, |f, out| {
        f.filter_threshold(src, xi, out)
    })
}

/// A canvas of `src`'s size that `run` writes with a filter of these
/// parameters.
fn filtered(
    src: &GrayCanvas,
    d: i32,
    sigma_color: f64,
    sigma_space: f64,
    run: impl FnOnce(&mut Bilateral, &mut GrayCanvas),
) -> Result<GrayCanvas, DetectError> {
    let mut f = Bilateral::new(d, sigma_color, sigma_space, Accumulation::Auto)?;
    let mut out = GrayCanvas::new(src.width(), src.height());
    run(&mut f, &mut out);
    Ok(out)
}

/// ξ of Eq. 4.8 for `canvas`: `fixed`, or with `above_median_grey` > 0 the
/// water's level plus that much, clamped to 1–254. The water's level is the
/// median grey of the fan (returns fill a few per cent of a fan): with
/// `fan_px` (the fan's pixel count, the rest of the canvas 0) its zeros
/// count as water; without, the median of the nonzero pixels, and when
/// those are under a quarter of the canvas (a noise-gated or synthetic
/// image whose water is black) there is no level to go by and ξ stays
/// `fixed`. A log-compressed sonar image (grey ∝ dB) moves every level by
/// the same amount when the gain or the source level changes, so this ξ
/// keeps the returns it selects; the fixed one loses them in a weaker image
/// and admits speckle in a stronger one.
pub fn frame_threshold(
    canvas: &GrayCanvas,
    fan_px: Option<usize>,
    fixed: u8,
    above_median_grey: f64,
) -> u8 {
    frame_threshold_at(canvas, fan_px, fixed, above_median_grey, 0.5)
}

/// [`frame_threshold`] with the water's level at the `quantile` (0–1) of
/// the fan's grey instead of its median (0.5): a high quantile below the
/// returns' share (0.99 with returns on about 0.5 % of the fan) follows the
/// water's tail, which is what sets how much speckle a ξ admits, whatever
/// the image's compression (a CFAR detector's threshold is a quantile of
/// its noise).
pub fn frame_threshold_at(
    canvas: &GrayCanvas,
    fan_px: Option<usize>,
    fixed: u8,
    above_median_grey: f64,
    quantile: f64,
) -> u8 {
    let q = if quantile.is_finite() {
        quantile.clamp(0.0, 1.0)
    } else {
        0.5
    };
    if above_median_grey.is_nan() || above_median_grey <= 0.0 {
        return fixed;
    }
    let Some((hist, n)) = water_histogram(&grey_histogram(canvas), fan_px) else {
        return fixed;
    };
    // The water's level: the first grey at which `q` of it is reached
    // (whole greys, as the median was before the quantile; the CFAR's
    // `hist_quantile` interpolates within a grey instead).
    let mut acc = 0u64;
    let mut level = 255u8;
    let need = (q * n as f64).ceil().max(1.0) as u64;
    for (g, &c) in hist.iter().enumerate() {
        acc += c;
        if acc >= need {
            level = g as u8;
            break;
        }
    }
    (f64::from(level) + above_median_grey)
        .round()
        .clamp(1.0, 254.0) as u8
}

/// The canvas's grey histogram (bin g: pixels of grey g), counted into
/// four interleaved tallies so that runs of one grey do not serialise
/// the increments.
pub fn grey_histogram(canvas: &GrayCanvas) -> [u64; 256] {
    let mut t = [[0u32; 256]; 4];
    let chunks = canvas.data().chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        t[0][usize::from(c[0])] += 1;
        t[1][usize::from(c[1])] += 1;
        t[2][usize::from(c[2])] += 1;
        t[3][usize::from(c[3])] += 1;
    }
    for &v in rest {
        t[0][usize::from(v)] += 1;
    }
    let mut hist = [0u64; 256];
    for (g, h) in hist.iter_mut().enumerate() {
        *h = t.iter().map(|t| u64::from(t[g])).sum();
    }
    hist
}

/// The histogram of the fan's water out of the canvas's `hist`, and its
/// pixel count: with `fan_px` (the fan's pixel count, the rest of the
/// canvas 0) the fan's own zeros count as water; without, the nonzero
/// pixels, and `None` when those are under a quarter of the canvas (a
/// noise-gated or synthetic image whose water is black has no level to go
/// by) or there are none.
fn water_histogram(hist: &[u64; 256], fan_px: Option<usize>) -> Option<([u64; 256], u64)> {
    let mut hist = *hist;
    let total: u64 = hist.iter().sum();
    let n = match fan_px {
        Some(f) if f > 0 => {
            let f = (f as u64).min(total);
            hist[0] = hist[0].saturating_sub(total - f);
            hist.iter().sum::<u64>()
        }
        _ => {
            hist[0] = 0;
            let n: u64 = hist.iter().sum();
            if 4 * n < total {
                return None;
            }
            n
        }
    };
    (n > 0).then_some((hist, n))
}

/// The grey below which a share `p` (0–1) of the `n` pixels of `hist`
/// lie, each grey g spread evenly over [g − ½, g + ½) (so that an 8-bit
/// image's quantiles move smoothly with its distribution).
fn hist_quantile(hist: &[u64; 256], n: u64, p: f64) -> f64 {
    let need = p.clamp(0.0, 1.0) * n as f64;
    let mut acc = 0.0;
    for (g, &c) in hist.iter().enumerate() {
        let c = c as f64;
        if c > 0.0 && acc + c >= need {
            return g as f64 - 0.5 + (need - acc) / c;
        }
        acc += c;
    }
    255.5
}

/// The fan's quantiles that [`weibull_threshold`] fits: the lowest one
/// above the darkest grey levels (a log-compressed image clips its water's
/// low tail at 0), the highest one below the returns (returns may fill up
/// to a quarter of the fan, the net band of a close pass included).
const CFAR_QUANTILES: [f64; 3] = [0.10, 0.40, 0.75];

/// A fan whose water is at least this share black (grey 0) has no tail
/// above the clip to fit: its ξ is the floor above black ([`cfar_fit`]).
const BLACK_WATER_SHARE: f64 = 0.6;

/// ξ of Eq. 4.8 at a false-alarm share `pfa` of the water (issue 16 item 3:
/// a CFAR's threshold on Weibull clutter): a three-parameter Weibull
/// F(x) = 1 − exp(−((x − x₀)/λ)^k) through the fan's grey at its 10, 40
/// and 75 % points (`CFAR_QUANTILES`), read where 1 − F = `pfa`. With
/// L(p) = ln(−ln(1 − p)), ln(q_p − x₀) = ln λ + L(p)/k: the shift x₀ is
/// the root of (ln(q₃ − x₀) − ln(q₂ − x₀)) / (ln(q₂ − x₀) − ln(q₁ − x₀))
/// = (L₃ − L₂) / (L₂ − L₁) (bisection), then ln(ξ − x₀) = ln(q₁ − x₀) +
/// (ln(q₃ − x₀) − ln(q₁ − x₀)) · (L(1 − pfa) − L₁) / (L₃ − L₁). When the
/// water is as left-skewed as the limit x₀ → −∞ or more, the limit's
/// Gumbel (minimum) law: ξ = q₁ + (q₃ − q₁) · (L(1 − pfa) − L₁) / (L₃ − L₁).
/// The family holds a linear-amplitude sonar's Rayleigh speckle (x₀ = 0,
/// k = 2), its heavier-tailed K-distributed clutter (k < 2) and, as the
/// Gumbel limit, the logarithm of either (a log-compressed image, where a
/// gain moves every grey by the same amount): the ξ follows the water's
/// tail whatever the image's compression and gain, where a fixed ξ or a
/// fixed offset above the median suits one of them only. `fixed` when
/// there is no water to fit (see `water_histogram`), when the water's
/// first point is under 1 grey (black or clipped water: a noise-gated
/// image) and when its points are under 1 grey apart (no speckle: a
/// synthetic image). Clamped to 1–254. With `floor_grey` > 0, ξ is at
/// least that far above the water's median ([`cfar_fit`]).
pub fn weibull_threshold(
    hist: &[u64; 256],
    fan_px: Option<usize>,
    fixed: u8,
    pfa: f64,
    floor_grey: f64,
) -> u8 {
    match cfar_fit(hist, fan_px, pfa, floor_grey) {
        Some(xi) if xi.is_finite() => xi.round().clamp(1.0, 254.0) as u8,
        Some(_) => 254,
        None => fixed,
    }
}

/// The water's grey at its `CFAR_QUANTILES[0]` point (`None` where
/// [`water_histogram`] finds no water).
pub fn water_low_quantile(hist: &[u64; 256], fan_px: Option<usize>) -> Option<f64> {
    let (water, n) = water_histogram(hist, fan_px)?;
    Some(hist_quantile(&water, n, CFAR_QUANTILES[0]))
}

/// [`weibull_fit`] held at least `floor_grey` above the water's median
/// (`floor_grey` ≤ 0: no floor). The fit reads the tail of the pixels'
/// speckle, but ξ is applied to the bilateral filter's output, whose water
/// is the same whatever the speckle's grain: an image whose speckle is
/// smoothed or correlated (a display resampled from the sonar's own grid,
/// an interpolated scan conversion, a sonar of many looks) has a short
/// tail, the fit falls toward the filtered water, and the skirts of the
/// echoes pass and merge the posts into the net. The floor is a least
/// contrast in grey above the water, a return's strength over the
/// reverberation in dB on a log-compressed image (`detector.
/// threshold_floor_above_median_grey`).
pub fn cfar_fit(
    hist: &[u64; 256],
    fan_px: Option<usize>,
    pfa: f64,
    floor_grey: f64,
) -> Option<f64> {
    let Some(xi) = weibull_fit(hist, fan_px, pfa) else {
        // Black water (issue 36: a display that clips the water to 0, a
        // narrow dynamic range, a linear law): no tail to fit, and the
        // thesis's fixed ξ would lose every return dimmer than it. A
        // return is then one at least `floor_grey` above the black,
        // where the water has speckle above the clip at all.
        let (water, n) = water_histogram(hist, fan_px)?;
        let black = water[0] as f64 / n as f64;
        let speckle = water[1..].iter().sum::<u64>() > 0;
        return (floor_grey > 0.0 && black >= BLACK_WATER_SHARE && speckle && fan_px.is_some())
            .then(|| hist_quantile(&water, n, 0.5).max(0.0) + floor_grey);
    };
    if floor_grey > 0.0 && xi.is_finite() {
        if let Some((water, n)) = water_histogram(hist, fan_px) {
            return Some(xi.max(hist_quantile(&water, n, 0.5) + floor_grey));
        }
    }
    Some(xi)
}

/// [`weibull_threshold`]'s ξ, not rounded or clamped; `None` where it
/// takes the fixed ξ.
pub fn weibull_fit(hist: &[u64; 256], fan_px: Option<usize>, pfa: f64) -> Option<f64> {
    if pfa.is_nan() || pfa <= 0.0 || pfa >= 1.0 {
        return None;
    }
    let (water, n) = water_histogram(hist, fan_px)?;
    let mut levels = CFAR_QUANTILES;
    let mut q = levels.map(|p| hist_quantile(&water, n, p));
    if q[0] < 1.0 {
        // Water clipped at 0 below its 10 % point (issue 36: a darker
        // display): the clip hides only the low end, so the fit reads the
        // distribution above it (censored quantiles), if enough remains.
        let black = water[0] as f64 / n as f64;
        if black >= BLACK_WATER_SHARE {
            return None;
        }
        // Above the clip and the grey next to it: a dark display puts a
        // tenth of its water at grey 1 too (look "another sonar B": 31 %
        // at 0, 9 % at 1), whose interpolated quantile is still under 1.
        let p0 = (water[0] + water[1]) as f64 / n as f64 + 0.03;
        let p2 = CFAR_QUANTILES[2].max(p0 + 0.2).min(0.9);
        levels = [p0, 0.5 * (p0 + p2), p2];
        q = levels.map(|p| hist_quantile(&water, n, p));
    }
    if q[0] < 1.0 || q[2] - q[0] < 1.0 {
        return None;
    }
    let big_l = |p: f64| (-(1.0 - p).ln()).ln();
    let l = levels.map(big_l);
    let (l_pfa, span) = ((-pfa.ln()).ln(), q[2] - q[0]);
    let reach = (l_pfa - l[0]) / (l[2] - l[0]);
    let target = (l[2] - l[1]) / (l[1] - l[0]);
    let ratio =
        |x0: f64| ((q[2] - x0).ln() - (q[1] - x0).ln()) / ((q[1] - x0).ln() - (q[0] - x0).ln());
    let gumbel = (q[2] - q[1]) / (q[1] - q[0]).max(1e-9) <= target;
    let xi = if gumbel {
        q[0] + (q[2] - q[0]) * reach
    } else {
        // x₀ = q₁ − s · (q₃ − q₁); the ratio grows with s from 0 (x₀ at
        // q₁) to its Gumbel limit, so bisect ln s.
        let (mut lo, mut hi) = ((1e-6f64).ln(), (1e6f64).ln());
        for _ in 0..60 {
            let m = 0.5 * (lo + hi);
            if ratio(q[0] - m.exp() * span) < target {
                lo = m;
            } else {
                hi = m;
            }
        }
        let x0 = q[0] - (0.5 * (lo + hi)).exp() * span;
        x0 + ((q[0] - x0).ln() + ((q[2] - x0).ln() - (q[0] - x0).ln()) * reach).exp()
    };
    Some(xi)
}

/// Eq. 4.8: 255 where `v ≥ ξ`, else 0.
pub fn threshold(src: &GrayCanvas, xi: u8) -> GrayCanvas {
    let mut out = src.clone();
    for v in out.data_mut() {
        *v = if *v >= xi { 255 } else { 0 };
    }
    out
}
