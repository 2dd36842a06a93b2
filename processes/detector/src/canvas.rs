//! The Cartesian grey canvas the thesis's image-space equations run on, and
//! its geometry: the scale (m per px) and {M} ↔ canvas (Eq. 4.18/4.19).

use std::path::Path;

use shared_types::{SonarFrame, CANVAS_HEIGHT_PX, CANVAS_WIDTH_PX};

use crate::DetectError;

/// Metres per pixel of the thesis canvas for a sonar whose fan reaches
/// `range_max_m` (Eq. 4.3): the fan's far edge on the canvas's top row, the
/// sonar at its bottom. The one place the canvas scale is computed (the
/// detector, its scan converter, the prior tracker and the tools call it).
pub fn canvas_m_per_px(range_max_m: f64) -> f64 {
    range_max_m / CANVAS_HEIGHT_PX as f64
}

/// The range the canvas spans for `frame`, m, for a detector set up for a
/// sonar of `nominal_m` (`sonar.range_max_m`): the frame's far edge
/// (`range_start_m + range_step_m · n_bins`), or `nominal_m` where that
/// agrees with it to rounding (the simulator's frames: range / bins × bins;
/// an image read back at another size) or is no range at all (a corrupt
/// frame, rejected by the scan conversion). The detector and the prior
/// tracker both scale a frame by [`canvas_m_per_px`] of this range.
pub fn frame_canvas_range_m(nominal_m: f64, frame: &SonarFrame) -> f64 {
    let far = frame.range_start_m + frame.range_step_m * f64::from(frame.n_bins);
    if far.is_finite() && far > 0.0 && (far - nominal_m).abs() > 1e-9 * nominal_m {
        far
    } else {
        nominal_m
    }
}

/// {M} metres → canvas px (Eq. 4.18/4.19).
pub fn m_to_px(m: [f64; 2], m_per_px: f64) -> [f64; 2] {
    let (w, h) = canvas_dims();
    [m[1] / m_per_px + w / 2.0, -m[0] / m_per_px + h]
}

/// Canvas px → {M} metres (inverse of [`m_to_px`]).
pub fn px_to_m(p: [f64; 2], m_per_px: f64) -> [f64; 2] {
    let (w, h) = canvas_dims();
    [(h - p[1]) * m_per_px, (p[0] - w / 2.0) * m_per_px]
}

/// The thesis canvas's width and height, px.
pub(crate) fn canvas_dims() -> (f64, f64) {
    (CANVAS_WIDTH_PX as f64, CANVAS_HEIGHT_PX as f64)
}

/// A row-major 8-bit grey image. The thesis's canvas is 512 × 598 with the
/// sonar at (w/2, h); other sizes are allowed for tests and tools.
///
/// Pixel `(x, y)` (column, row) is the image point `(x, y)` of Eq. 4.4/4.18:
/// integer pixel indices are used as image coordinates throughout, so a blob
/// centroid, a fitted centre and Eq. 4.18 share one convention.
#[derive(Clone, PartialEq, Eq)]
pub struct GrayCanvas {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

impl std::fmt::Debug for GrayCanvas {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GrayCanvas")
            .field("width", &self.width)
            .field("height", &self.height)
            .finish_non_exhaustive()
    }
}

impl Default for GrayCanvas {
    fn default() -> Self {
        Self::thesis()
    }
}

impl GrayCanvas {
    /// A black canvas of the given size.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            data: vec![0; width * height],
        }
    }

    /// A black 512 × 598 canvas.
    pub fn thesis() -> Self {
        Self::new(CANVAS_WIDTH_PX, CANVAS_HEIGHT_PX)
    }

    /// Wraps existing row-major data.
    pub fn from_vec(width: usize, height: usize, data: Vec<u8>) -> Result<Self, DetectError> {
        if data.len() != width * height {
            return Err(DetectError::BadParameter {
                name: "data",
                message: format!("{} bytes for {width}x{height}", data.len()),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Width, px.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Height, px.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Row-major pixels.
    pub fn data(&self) -> &[u8] {
        &self.data
    }
    /// Row-major pixels, mutable.
    pub fn data_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }
    /// Pixel at (x, y), or 0 outside.
    pub fn get(&self, x: usize, y: usize) -> u8 {
        if x < self.width && y < self.height {
            self.data[y * self.width + x]
        } else {
            0
        }
    }
    /// Sets pixel (x, y); ignored outside.
    pub fn set(&mut self, x: usize, y: usize, v: u8) {
        if x < self.width && y < self.height {
            self.data[y * self.width + x] = v;
        }
    }
    /// Sets every pixel to `v`.
    pub fn fill(&mut self, v: u8) {
        self.data.fill(v);
    }

    pub(crate) fn ensure_size(&mut self, width: usize, height: usize) {
        if self.width != width || self.height != height {
            *self = Self::new(width, height);
        }
    }

    /// Reads a PNG of exactly 512 × 598 (any colour type). Colour images are
    /// converted to grey: a red colormap (the thesis's display, G = B ≈ 0 or
    /// monotone in R) keeps the maximum channel so intensity survives;
    /// otherwise the ITU-R 601 luma is used.
    pub fn from_png(path: &Path) -> Result<Self, DetectError> {
        Self::from_png_sized(path, CANVAS_WIDTH_PX, CANVAS_HEIGHT_PX)
    }

    /// [`GrayCanvas::from_png`] for another expected size.
    pub fn from_png_sized(path: &Path, width: usize, height: usize) -> Result<Self, DetectError> {
        let c = Self::from_png_any(path)?;
        if (c.width, c.height) != (width, height) {
            return Err(DetectError::Image {
                path: path.to_path_buf(),
                message: format!(
                    "is {}x{}, expected {width}x{height} (the detector's canvas; \
                     an image of another size or layout: `detect --layout polar|fan`)",
                    c.width, c.height
                ),
            });
        }
        Ok(c)
    }

    /// [`GrayCanvas::from_png`] for an image of any size (another sonar's
    /// polar image or fan display, converted by `netinspect-sonar-adapters`).
    pub fn from_png_any(path: &Path) -> Result<Self, DetectError> {
        let err = |message: String| DetectError::Image {
            path: path.to_path_buf(),
            message,
        };
        let img = image::open(path).map_err(|e| err(e.to_string()))?;
        let (w, h) = (img.width() as usize, img.height() as usize);
        let data = match img {
            image::DynamicImage::ImageLuma8(g) => g.into_raw(),
            other => {
                let rgb = other.to_rgb8();
                let px: Vec<[u8; 3]> = rgb.pixels().map(|p| p.0).collect();
                // A red colormap: green and blue never exceed red.
                let red_map = px.iter().all(|p| p[1] <= p[0] && p[2] <= p[0]);
                px.iter()
                    .map(|p| {
                        if red_map {
                            p[0].max(p[1]).max(p[2])
                        } else {
                            let y = 0.299 * f64::from(p[0])
                                + 0.587 * f64::from(p[1])
                                + 0.114 * f64::from(p[2]);
                            y.round().clamp(0.0, 255.0) as u8
                        }
                    })
                    .collect()
            }
        };
        Self::from_vec(w, h, data)
    }

    /// Writes an 8-bit grey PNG.
    pub fn to_png(&self, path: &Path) -> Result<(), DetectError> {
        image::save_buffer(
            path,
            &self.data,
            self.width as u32,
            self.height as u32,
            image::ExtendedColorType::L8,
        )
        .map_err(|e| DetectError::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }
}
