//! The adapters' error type.

/// Errors of the adapters; each names what was wrong with the input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AdapterError {
    /// More beams than a [`SonarFrame`](shared_types::SonarFrame) carries.
    #[error("beam table has {beams} beams, at most {max} allowed")]
    TooManyBeams {
        /// Beams in the input.
        beams: usize,
        /// [`MAX_BEAMS`](shared_types::MAX_BEAMS).
        max: usize,
    },
    /// Fewer than 2 beams (the detector needs two to span a fan).
    #[error("beam table has {beams} beams, at least 2 required")]
    TooFewBeams {
        /// Beams in the input.
        beams: usize,
    },
    /// A beam count the device does not produce.
    #[error("{sonar}: {beams} beams is not a beam count of this sonar (one of {supported:?})")]
    UnsupportedBeamCount {
        /// Device family.
        sonar: &'static str,
        /// Beams in the input.
        beams: usize,
        /// Beam counts the device produces.
        supported: &'static [usize],
    },
    /// A per-beam table whose length differs from the beam count.
    #[error("{table} has {found} entries, expected {expected} (one per beam)")]
    BeamTableLength {
        /// Which table.
        table: &'static str,
        /// Entries in the table.
        found: usize,
        /// Beam count.
        expected: usize,
    },
    /// The intensity buffer does not have the size its header announces.
    #[error("intensity buffer has {found} bytes, expected {layout} = {expected}")]
    DataLength {
        /// Bytes in the buffer.
        found: usize,
        /// Bytes the header announces.
        expected: usize,
        /// How `expected` is made up, e.g. "beams × samples × 1 byte".
        layout: String,
    },
    /// A beam angle is NaN or infinite.
    #[error("beam {beam}: angle {value} is not finite")]
    NonFiniteAngle {
        /// Beam index in the input's own order.
        beam: usize,
        /// The offending value (in the input's unit).
        value: f64,
    },
    /// A beam azimuth outside the forward half-plane.
    #[error("beam {beam}: azimuth {azimuth_deg:.3} deg is outside (-90, 90) deg")]
    AzimuthOutOfRange {
        /// Beam index in the input's own order.
        beam: usize,
        /// Azimuth, degrees, positive to starboard.
        azimuth_deg: f64,
    },
    /// Beam azimuths that are not strictly monotonic in the input's order.
    #[error(
        "beam angles are not strictly monotonic: beam {beam} at {azimuth_deg:.4} deg after beam {prev_beam} at {prev_azimuth_deg:.4} deg (the table runs {direction})"
    )]
    NonMonotonicAngles {
        /// Beam index in the input's own order.
        beam: usize,
        /// Its azimuth, degrees, positive to starboard.
        azimuth_deg: f64,
        /// The beam before it.
        prev_beam: usize,
        /// Azimuth of the beam before, degrees.
        prev_azimuth_deg: f64,
        /// "ascending" or "descending", from the first two beams.
        direction: &'static str,
    },
    /// A `ProjectedSonarImage` beam direction with no component in the fan plane.
    #[error("beam {beam}: direction ({x}, {y}, {z}) is not finite or has no component in the fan (Y-Z) plane")]
    BadBeamDirection {
        /// Beam index.
        beam: usize,
        /// x component.
        x: f64,
        /// y component.
        y: f64,
        /// z component.
        z: f64,
    },
    /// A range resolution (or window length) that is zero, negative or not finite.
    #[error("{name} = {value} m: range resolution must be finite and > 0")]
    BadRangeResolution {
        /// Field name.
        name: &'static str,
        /// Value, m.
        value: f64,
    },
    /// A first range that is negative or not finite.
    #[error("{name} = {value} m: range start must be finite and >= 0")]
    BadRangeStart {
        /// Field name.
        name: &'static str,
        /// Value, m.
        value: f64,
    },
    /// Too few range samples.
    #[error("{found} range samples, at least {min} required")]
    TooFewBins {
        /// Samples in the input.
        found: usize,
        /// Samples needed.
        min: usize,
    },
    /// More range bins than a [`SonarFrame`](shared_types::SonarFrame) carries.
    #[error(
        "{bins} range bins ({samples} samples kept after the max_range_m crop, bin_decimation {decimation}), at most {max} fit a SonarFrame: set ConvertOptions::max_range_m or bin_decimation"
    )]
    TooManyBins {
        /// Output bins.
        bins: usize,
        /// Input samples kept after the range crop.
        samples: usize,
        /// Decimation factor.
        decimation: usize,
        /// [`MAX_BINS`](shared_types::MAX_BINS).
        max: usize,
    },
    /// Nothing left after the range crop and decimation.
    #[error("no range bin left: {samples} samples kept after the max_range_m crop, bin_decimation {decimation}")]
    NoBinsLeft {
        /// Input samples kept after the range crop.
        samples: usize,
        /// Decimation factor.
        decimation: usize,
    },
    /// A per-sample range table that is not uniformly spaced.
    #[error(
        "ranges are not uniform: ranges[{index}] - ranges[{prev}] = {step_m} m, expected {expected_m} m (tolerance {tolerance_m:.3e} m)"
    )]
    NonUniformRanges {
        /// Index of the sample.
        index: usize,
        /// Index of the sample before.
        prev: usize,
        /// The step found, m.
        step_m: f64,
        /// The mean step, m.
        expected_m: f64,
        /// Allowed deviation, m.
        tolerance_m: f64,
    },
    /// A range value that is not finite.
    #[error("ranges[{index}] = {value} is not finite")]
    NonFiniteRange {
        /// Index.
        index: usize,
        /// Value.
        value: f64,
    },
    /// The image beam count differs from the number of beam directions.
    #[error("image.beam_count = {beam_count} but there are {directions} beam_directions")]
    BeamCountMismatch {
        /// `image.beam_count`.
        beam_count: u64,
        /// `beam_directions.len()`.
        directions: usize,
    },
    /// A `SonarImageData` dtype the adapter does not convert.
    #[error("image dtype {dtype} ({name}) is not supported (uint8, uint16, uint32, float32 are)")]
    UnsupportedDtype {
        /// `SonarImageData::dtype`.
        dtype: u32,
        /// Its name.
        name: &'static str,
    },
    /// Live ARIS data that has not been reordered yet.
    #[error(
        "ARIS frame is not reordered (FrameHeader.ReorderedSamples = 0): reorder the samples with the ARIS Integration SDK's Reordering code first"
    )]
    ArisNotReordered,
    /// A conversion option out of its domain.
    #[error("option {name} = {value}: {reason}")]
    BadOption {
        /// Option name.
        name: &'static str,
        /// Its value, as text.
        value: String,
        /// What is required.
        reason: &'static str,
    },
    /// A metadata value that is NaN, infinite or negative.
    #[error("metadata {name} = {value} must be finite (and >= 0 for physical quantities)")]
    BadMeta {
        /// Field name.
        name: &'static str,
        /// Value.
        value: f64,
    },
}
