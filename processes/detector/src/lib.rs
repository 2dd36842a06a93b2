//! netinspect-detector: the net detection pipeline of the thesis
//! (Sections 4.2.1–4.5 and 6.1.8) as plain functions.
//!
//! Pipeline per frame: [`ScanConverter`] (polar → 512 × 598 canvas,
//! Eq. 4.2–4.4/4.19) → [`Bilateral`] (OpenCV-exact, Eq. 4.5–4.7) fused with
//! the threshold of Eq. 4.8 → [`label_blobs`] (8-connected) → nearest blob,
//! distance (Eq. 4.24, 6.12–6.13) → pole detection (Section 4.4.3) → circle
//! fit of known radius by Levenberg–Marquardt with the inner-point filter
//! (Eq. 4.9–4.20, Fig. 4.8) → centre adjustment (Eq. 4.21–4.23) → bearing
//! (Eq. 5.26) and plausibility. [`Detector`] (detector.rs) runs the stages,
//! one file each (segment.rs, wall.rs, acquire.rs, circle.rs, posts.rs,
//! distance.rs), and keeps the previous estimate as the next initial
//! condition (Section 4.4.1); [`PriorTracker`] (prior.rs) carries it between
//! pings through the vehicle's motion; process.rs is the process's node.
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
mod circle;
mod detection;
mod detector;
mod distance;
mod error;
pub mod evidence;
pub mod fit;
mod par;
mod posts;
pub mod prior;
pub mod process;
pub mod profile;
mod scan;
mod segment;
pub mod synth;
pub mod wall;

pub use bilateral::{
    bilateral_filter, bilateral_threshold_fast, threshold, Accumulation, Bilateral,
};
pub use blobs::{label_blobs, Blob, Run};
pub use canvas::{canvas_m_per_px, frame_canvas_range_m, m_to_px, px_to_m, GrayCanvas};
pub use detection::{Detection, Dump};
pub use detector::Detector;
pub use distance::{fit_distance_correction, fit_distance_correction_with_range};
pub use error::DetectError;
pub use fit::{fit_circle, fit_with_inner_filter, CircleFit};
pub use prior::{prior_from_pose, PriorTracker};
pub use scan::{validate_frame, ScanConverter};

#[cfg(test)]
mod tests;
