//! netinspect-mavlink: one MAVLink 2 link.
//!
//! - [`endpoint`]: the endpoints as BlueOS, mavlink-router and MAVProxy
//!   write them (`udpin:0.0.0.0:14770`, `udpout:192.168.2.1:14550`,
//!   `serial:/dev/ttyACM0:115200`).
//! - [`framing`]: MAVLink 1 and 2 frames out of a byte stream, every frame
//!   dropped for a wrong CRC, an unknown id or a bad payload counted
//!   ([`DecodeStats`]), never a panic; messages of the `ardupilotmega`
//!   dialect (the `mavlink` crate's) in and out.
//! - [`link`]: a [`Link`] on one endpoint: send, receive with a timeout.

pub mod endpoint;
pub mod framing;
pub mod link;

pub use endpoint::{Endpoint, EndpointError};
pub use framing::{encode, DecodeStats, Framer};
pub use link::{Link, LinkError};
pub use mavlink::dialects::ardupilotmega as dialect;
pub use mavlink::{MavHeader, Message};

/// A message of the dialect.
pub type Msg = dialect::MavMessage;

/// A system or component id from the configuration as MAVLink carries it
/// (one byte); the error names `key`.
pub fn system_id(key: &str, id: u32) -> Result<u8, String> {
    u8::try_from(id).map_err(|_| format!("{key} > 255"))
}

/// An endpoint from the configuration; the error names `key`.
pub fn endpoint_at(key: &str, value: &str) -> Result<Endpoint, String> {
    value.parse().map_err(|e| format!("{key}: {e}"))
}

/// Text of a MAVLink char array (up to its first NUL), lossy.
pub fn text_of(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// A MANUAL_CONTROL (#69) to `target`: x, y, r in −1000…1000, z in
/// 0…1000 (500 neutral), no buttons.
pub fn manual_control(target: u8, x: i16, y: i16, z: i16, r: i16) -> Msg {
    Msg::MANUAL_CONTROL(dialect::MANUAL_CONTROL_DATA {
        target,
        x,
        y,
        z,
        r,
        buttons: 0,
    })
}
