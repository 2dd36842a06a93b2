//! The crate's one error type.

use thiserror::Error;

/// Everything that can be wrong with Oculus bytes. Every variant names what
/// was being read, what was found and what was expected.
#[derive(Debug, Error)]
pub enum OculusError {
    /// A buffer ended before a structure did.
    #[error("{what}: truncated, need {needed} bytes, found {found}")]
    Truncated {
        what: &'static str,
        needed: usize,
        found: usize,
    },
    /// The header's `oculusId` is not `OCULUS_CHECK_ID` (0x4f53).
    #[error("oculus_id: found {found:#06x}, expected {:#06x}", crate::OCULUS_ID)]
    BadOculusId { found: u16 },
    /// A decoder was handed a message with another `msgId`.
    #[error("{what}: msg_id {found:#04x}, expected {expected:#04x}")]
    WrongMessageId {
        what: &'static str,
        found: u16,
        expected: u16,
    },
    /// A `msgVersion` the decoder does not know.
    #[error("{what}: msg_version {found}, expected {expected}")]
    UnknownVersion {
        what: &'static str,
        found: u16,
        expected: &'static str,
    },
    /// A header's `payloadSize` above the configured cap.
    #[error("payload_size {found} exceeds the cap of {cap} bytes")]
    PayloadTooLarge { found: u64, cap: u64 },
    /// A field with a value outside what the protocol allows.
    #[error("{field}: invalid value {found}, expected {expected}")]
    InvalidField {
        field: &'static str,
        found: u64,
        expected: &'static str,
    },
    /// `imageOffset` points into the ping struct or its bearing table.
    #[error(
        "image_offset {offset} overlaps the ping struct and bearing table, which end at byte {min}"
    )]
    ImageOverlapsBearings { offset: u32, min: usize },
    /// `imageOffset + imageSize` lies past the end of the message.
    #[error("image (image_offset {offset}, image_size {size}) extends past the end of the {message_len}-byte message")]
    ImagePastEnd {
        offset: u32,
        size: u32,
        message_len: usize,
    },
    /// `imageSize` fits neither `nRanges * nBeams * sample` nor the same with
    /// a 4-byte gain in front of each row.
    #[error("image_size {found}: expected {without_gain} (no row gain) or {with_gain} (4-byte gain per row) for n_ranges {n_ranges}, n_beams {n_beams}, {bytes_per_sample} byte(s) per sample")]
    ImageSizeMismatch {
        found: u32,
        without_gain: u64,
        with_gain: u64,
        n_ranges: u16,
        n_beams: u16,
        bytes_per_sample: u8,
    },
    /// A `.oculus` log file or item magic number is wrong.
    #[error("{what}: magic {found:#010x}, expected {expected:#010x}")]
    BadLogMagic {
        what: &'static str,
        found: u32,
        expected: u32,
    },
    /// The `.oculus` file is encrypted (header `encryption` != 0).
    #[error("log file: encryption {found}, expected 0 (unencrypted)")]
    LogEncrypted { found: u16 },
    /// A `.oculus` record compressed other than by qCompress (1).
    #[error("log record: compression {found}, expected 0 (none) or 1 (qCompress)")]
    LogCompressed { found: u16 },
    /// A qCompress'ed record that does not inflate.
    #[error("log record: qCompress payload: {reason}")]
    LogInflate { reason: String },
    /// An I/O error from the underlying reader or writer.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
}

impl OculusError {
    /// A short name of the kind of error (for counts).
    pub fn kind(&self) -> &'static str {
        match self {
            OculusError::Truncated { .. } => "truncated",
            OculusError::BadOculusId { .. } => "bad_oculus_id",
            OculusError::WrongMessageId { .. } => "wrong_message_id",
            OculusError::UnknownVersion { .. } => "unknown_version",
            OculusError::PayloadTooLarge { .. } => "payload_too_large",
            OculusError::InvalidField { .. } => "invalid_field",
            OculusError::ImageOverlapsBearings { .. } => "image_overlaps_bearings",
            OculusError::ImagePastEnd { .. } => "image_past_end",
            OculusError::ImageSizeMismatch { .. } => "image_size_mismatch",
            OculusError::BadLogMagic { .. } => "bad_log_magic",
            OculusError::LogEncrypted { .. } => "log_encrypted",
            OculusError::LogCompressed { .. } => "log_compressed",
            OculusError::LogInflate { .. } => "log_inflate",
            OculusError::Io(_) => "io",
        }
    }
}
