//! Stage 1, the image: evidence that the frame holds an image (issue 16,
//! evidence.rs), ξ of Eq. 4.8 (fixed, over the water's level, or the CFAR
//! along range: bilateral.rs, cfar.rs), the bilateral filter fused with the
//! threshold (Eq. 4.5–4.8) and the 8-connected blobs (blobs.rs).

use std::time::Instant;

use shared_types::stage;

use crate::bilateral::threshold;
use crate::blobs::{label_blobs, Blob};
use crate::detector::ns;
use crate::{evidence, Detection, Detector, Dump, GrayCanvas};

/// What the image stage hands the model stage.
pub(crate) struct Segmented {
    /// The blobs of the binary image (at least `min_blob_area_px`).
    pub(crate) blobs: Vec<Blob>,
    /// Share of the fan white after the threshold.
    pub(crate) white_share: f64,
    /// The lowest and highest ξ used, grey.
    pub(crate) xi_grey: [u8; 2],
    /// ns per stage so far.
    pub(crate) stage_ns: [u64; stage::COUNT],
}

impl Segmented {
    /// `det` with this image's figures (stage times, white share, ξ).
    pub(crate) fn stamp(&self, mut det: Detection) -> Detection {
        det.stage_ns = self.stage_ns;
        det.white_share = self.white_share;
        det.xi_grey = self.xi_grey;
        det
    }
}

/// The widest blob, across the line of sight, whose return is taken for a
/// post's (`detector.post_leading_edge`), in post diameters.
const POST_BLOB_MAX_WIDTH_DIAMETERS: f64 = 3.0;

impl Detector {
    /// The binary image of `canvas` (kept in `self.binary`) and its blobs;
    /// `Err`: the frame holds no image (`invalid_reason` of
    /// [`evidence::frame_reason`]).
    pub(crate) fn segment(
        &mut self,
        canvas: &GrayCanvas,
        fan_px: Option<usize>,
        sonar: [f64; 2],
        dump: Option<&mut Dump>,
    ) -> Result<Segmented, u32> {
        // Evidence (issue 16): is there an image at all?
        // The CFAR threshold reads the frame's histogram; the frame's
        // counts then come from it too (one pass).
        let t_xi = Instant::now();
        let hist = (self.cfg.threshold_false_alarm > 0.0).then(|| match &mut self.cfar {
            Some(c) => c.count(canvas),
            None => crate::bilateral::grey_histogram(canvas),
        });
        let stats = match &hist {
            Some(h) => evidence::frame_stats_of(h, fan_px),
            None => evidence::frame_stats(canvas, fan_px),
        };
        if let Some(r) = evidence::frame_reason(
            &stats,
            self.cfg.blank_share,
            self.cfg.saturated_share,
            self.cfg.threshold,
        ) {
            return Err(r);
        }
        let mut stage_ns = [0u64; stage::COUNT];

        // Bilateral + threshold (Eq. 4.5–4.8); ξ fixed, at the water's
        // false-alarm share (a Weibull CFAR) or over the water's level.
        let xi = if let Some(h) = &hist {
            crate::bilateral::weibull_threshold(
                h,
                fan_px,
                self.cfg.threshold,
                self.cfg.threshold_false_alarm,
                self.cfg.threshold_floor_above_median_grey,
            )
        } else {
            crate::bilateral::frame_threshold_at(
                canvas,
                fan_px,
                self.cfg.threshold,
                self.cfg.threshold_above_median_grey,
                self.cfg.threshold_level_quantile,
            )
        };
        // Along range: each ring's own ξ, the whole fan's where it has none.
        let xi_map = match (&mut self.cfar, &hist) {
            (Some(c), Some(_)) => Some(c.thresholds(
                xi,
                self.cfg.threshold_false_alarm,
                self.cfg.threshold_floor_above_median_grey,
            )),
            _ => None,
        };
        let xi_grey = xi_map.as_ref().map_or([xi, xi], |m| {
            [
                m.iter().copied().min().unwrap_or(xi),
                m.iter().copied().max().unwrap_or(xi),
            ]
        });
        // The threshold stage: ξ's computation (and, with a dump, the
        // thresholding of the full filter's image).
        stage_ns[stage::THRESHOLD] = ns(t_xi);
        let t = Instant::now();
        let mut binary = std::mem::take(&mut self.binary);
        if let Some(d) = dump {
            let mut bf = GrayCanvas::thesis();
            self.bilateral.filter(canvas, &mut bf);
            stage_ns[stage::BILATERAL] = ns(t);
            let t = Instant::now();
            binary = match xi_map {
                Some(m) => crate::cfar::threshold_map(&bf, m),
                None => threshold(&bf, xi),
            };
            stage_ns[stage::THRESHOLD] += ns(t);
            d.bilateral = bf;
            d.binary = binary.clone();
        } else {
            match xi_map {
                Some(m) => self.bilateral.filter_threshold_map(canvas, m, &mut binary),
                None => self.bilateral.filter_threshold(canvas, xi, &mut binary),
            }
            stage_ns[stage::BILATERAL] = ns(t);
        }

        // Blobs.
        let t = Instant::now();
        let mut blobs = label_blobs(&binary, self.cfg.min_blob_area_px, sonar);
        // The posts' shape (the net wall's fit does not use it).
        if self.cfg.post_core_elongation && self.wall.is_none() {
            for b in &mut blobs {
                b.measure_core(canvas);
            }
        }
        if self.cfg.post_leading_edge && self.wall.is_none() {
            // A post's blob spans its diameter and the beam's width; a
            // wider one is the net band (no lead).
            let max_width_px = POST_BLOB_MAX_WIDTH_DIAMETERS * 2.0 * self.face_px;
            for b in &mut blobs {
                b.lead_px = crate::profile::blob_peak_shift_px(canvas, b, sonar, max_width_px);
                // The middle of the post's face across (half a radius
                // each side: its curve recedes 0.13 radii there) and two
                // post diameters deep, enough for a long pulse's fall
                // (a long pulse read T1 -3.0 cm with one diameter, +0.4
                // with two). The net hanging 0.4 m behind the face at the
                // equator can fall inside: the peak is the profile's
                // maximum (of equal ones the nearest), the post's where it
                // is brighter than the net; a brighter net would read up
                // to 0.4 m long (Table 4.3's 2.5 m row at 4 m deep, where
                // they merge, reads -1.0 cm).
                b.front_peak_px = crate::profile::blob_front_peak_px(
                    canvas,
                    b,
                    sonar,
                    (0.5 * self.face_px).max(2.0),
                    (4.0 * self.face_px).max(8.0),
                );
            }
        }
        self.binary = binary;
        stage_ns[stage::BLOBS] = ns(t);
        let white_share = evidence::white_share(&self.binary, stats.fan_px);
        Ok(Segmented {
            blobs,
            white_share,
            xi_grey,
            stage_ns,
        })
    }
}
