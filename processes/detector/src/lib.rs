//! netinspect-detector: the net detection pipeline of the thesis
//! (Sections 4.2.1–4.5 and 6.1.8) as plain functions.
//!
//! Pipeline per frame: [`ScanConverter`] (polar → 512 × 598 canvas,
//! Eq. 4.2–4.4/4.19) → [`Bilateral`] (OpenCV-exact, Eq. 4.5–4.7) fused with
//! the threshold of Eq. 4.8 → [`label_blobs`] (8-connected) → nearest blob,
//! distance (Eq. 4.24, 6.12–6.13) → pole detection (Section 4.4.3) → circle
//! fit of known radius by Levenberg–Marquardt with the inner-point filter
//! (Eq. 4.9–4.20, Fig. 4.8) → centre adjustment (Eq. 4.21–4.23) → bearing
//! (Eq. 5.26) and plausibility. [`Detector`] wires them and keeps the previous
//! estimate as the next initial condition (Section 4.4.1).
//!
//! Departures (config `[detector]`, 0 = the thesis): `fit_gate_m` fits only
//! the pixels near the prior circle (validation gate), `inner_filter_min_keep`
//! stops the inner-point filter before it keeps too few points.
//!
//! Image convention: pixel indices are image coordinates, the sonar is at
//! (w/2, h) = (256, 598), and {M} ↔ image is Eq. 4.18/4.19.

pub mod acquire;
pub mod bilateral;
pub mod blobs;
mod canvas;
pub mod cfar;
mod detector;
mod error;
pub mod evidence;
pub mod fit;
pub mod process;
mod scan;
pub mod synth;
pub mod wall;

pub use bilateral::{
    bilateral_filter, bilateral_threshold_fast, threshold, Accumulation, Bilateral,
};
pub use blobs::{label_blobs, Blob, Run};
pub use canvas::GrayCanvas;
pub use detector::{
    fit_distance_correction, m_to_px, prior_from_pose, px_to_m, Detection, Detector, Dump,
};
pub use error::DetectError;
pub use fit::{fit_circle, fit_with_inner_filter, CircleFit};
pub use scan::{validate_frame, ScanConverter};

#[cfg(test)]
mod tests;
