//! Typed errors of the detector.

use std::path::PathBuf;

/// Everything that can go wrong in the detector library. None of these panic
/// paths: every public function returns one of them instead.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    /// The frame header is inconsistent (over capacity, empty, non-finite).
    #[error("bad sonar frame: {0}")]
    BadFrame(String),
    /// A parameter is out of its domain.
    #[error("bad parameter {name}: {message}")]
    BadParameter {
        /// Parameter name.
        name: &'static str,
        /// What is wrong.
        message: String,
    },
    /// Two images that must have the same size do not.
    #[error("image size mismatch: expected {expected_w}x{expected_h}, got {got_w}x{got_h}")]
    SizeMismatch {
        /// Expected width, px.
        expected_w: usize,
        /// Expected height, px.
        expected_h: usize,
        /// Actual width, px.
        got_w: usize,
        /// Actual height, px.
        got_h: usize,
    },
    /// Reading or writing a PNG failed.
    #[error("image {path}: {message}")]
    Image {
        /// File.
        path: PathBuf,
        /// Cause.
        message: String,
    },
    /// A least-squares problem has too few or degenerate samples.
    #[error("least squares: {0}")]
    Degenerate(String),
}
