//! Real sonar adapters: the beam tables and intensity layouts of common
//! forward-looking sonars, converted into a [`SonarFrame`](shared_types::SonarFrame) the detector
//! consumes (`ADAPTERS.md` next to this crate's `Cargo.toml` explains every
//! conversion on paper).
//!
//! Five inputs, each a plain struct that an I/O driver fills from the
//! device's own packets (no device I/O here):
//!
//! * [`ArisPing`]: Sound Metrics ARIS (48/64/96/128 beams, beam 0 at the
//!   RIGHT edge, beam angles from the lens's `BeamWidths_*.h` table, positive
//!   to port), sample-major `data[sample * beams + beam]`;
//! * [`OculusPing`]: Blueprint Subsea Oculus M-series `SimplePingResult`
//!   (v2): bearing table in 1/100°, positive to starboard, row `i` at range
//!   `(i + 0.5) · range_resolution`, range-major image with an optional
//!   4-byte gain at the start of every row, 8- or 16-bit samples;
//! * [`ProjectedSonarImage`]: the ROS message
//!   `marine_acoustic_msgs/ProjectedSonarImage` (beam direction vectors,
//!   per-sample ranges, `SonarImageData` sample-major).
//! * [`PolarImage`] and [`FanImage`]: an image of any size exported by
//!   another sonar's software or a dataset, polar (columns = beams, rows =
//!   range) or a Cartesian fan display (apex pixel, metres per pixel).
//!
//! Every adapter writes beams in ascending azimuth, port to starboard (the
//! order of the simulator; the detector's scan conversion sorts the beams
//! itself and accepts any order and non-uniform spacing, but requires
//! distinct azimuths with |az| < 90°, at least 2 beams, 1..=598 bins,
//! `range_start_m >= 0` and `range_step_m > 0`, all of which the adapters
//! check). On error the output frame is left unchanged.

mod aris;
mod error;
mod image;
mod oculus;
mod polar;
mod projected;

pub use aris::{aris_to_frame, ArisPing, ARIS_BEAM_COUNTS};
pub use error::AdapterError;
pub use image::{
    fan_image_to_frame, polar_image_to_frame, FanImage, PolarImage, FAN_IMAGE_PRODUCER,
    POLAR_IMAGE_PRODUCER,
};
pub use oculus::{oculus_to_frame, OculusPing, OculusSampleSize};
pub use projected::{
    projected_sonar_image_to_frame, sonar_image_dtype, BeamDirectionConvention,
    ProjectedSonarImage, RANGE_UNIFORMITY_TOLERANCE,
};

/// Producer name of frames converted from an ARIS ping.
pub const ARIS_PRODUCER: &str = "aris";
/// Producer name of frames converted from an Oculus ping.
pub const OCULUS_PRODUCER: &str = "oculus";
/// Producer name of frames converted from a `ProjectedSonarImage` message.
pub const PROJECTED_SONAR_IMAGE_PRODUCER: &str = "projected_sonar_image";

/// Per-ping metadata that is not part of the beam/intensity tables.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameMeta {
    /// `header.seq` (the publisher overwrites it with its own count when it
    /// publishes through `netinspect-runtime`).
    pub seq: u64,
    /// `header.stamp_ns`: ping (transmit) time on the run clock, ns.
    pub stamp_ns: u64,
    /// Speed of sound the device used, m/s (0 = unknown).
    pub sound_speed_mps: f64,
    /// Operating frequency, Hz (0 = unknown).
    pub frequency_hz: f64,
    /// Vertical aperture, rad (0 = unknown).
    pub vertical_fov_rad: f64,
    /// Sonar pose at ping time when known: x, y, z (NED, m), roll, pitch, yaw
    /// (rad); `None` → `pose_valid = 0`.
    pub pose_ned: Option<[f64; 6]>,
}

/// How the native range samples become at most [`MAX_BINS`](shared_types::MAX_BINS) frame bins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvertOptions {
    /// Drop the samples whose range is beyond this, m (`None`: keep all).
    pub max_range_m: Option<f64>,
    /// Output bin `j` is the MAXIMUM of input samples `j·k .. j·k + k − 1`
    /// (k = `bin_decimation` ≥ 1; the max keeps thin bright echoes such as
    /// net twine). Its range is the centre of those samples; a trailing
    /// partial group is dropped.
    pub bin_decimation: usize,
}

impl Default for ConvertOptions {
    fn default() -> Self {
        Self {
            max_range_m: None,
            bin_decimation: 1,
        }
    }
}

#[cfg(test)]
mod tests;
