//! The vehicle beyond its host (issue 34), over Zenoh.
//!
//! - [`uplink`]: on the vehicle, a thread beside the recorder that puts
//!   the recording's channels (the same JSON messages, decimated; sonar
//!   frames reduced to a size) on `netinspect/<vehicle>/<topic>`, numbers
//!   them in one stream, keeps the last `buffer_mb` of them and sends again
//!   what a topside reports missing. The recorder hands it messages through
//!   a bounded queue and never waits on it; nothing of the control path
//!   touches the network.
//! - [`topside`]: on the topside computer, finds the vehicles by their
//!   liveliness tokens, asks each for what its sequence numbers say is
//!   missing, acknowledges what it holds, and keeps its own recording of
//!   each vehicle and a live view of them all.
//! - [`wire`]: the keys, the 40-byte header each message carries as its
//!   attachment, compression and the byte budget.
//!
//! Zenoh is the engine (not a network layer of our own): peer mode, no
//! multicast scouting, the endpoints named in config; TLS and access control
//! come from a Zenoh config file (`tether.zenoh_config`).

pub mod topside;
pub mod uplink;
pub mod wire;

/// Errors of the tether.
#[derive(Debug, thiserror::Error)]
pub enum TetherError {
    /// Zenoh refused a config key, a session or a declaration.
    #[error("tether: zenoh: {0}")]
    Zenoh(String),
    /// A vehicle name that cannot be a key chunk.
    #[error("tether: vehicle name `{0}` must be 1–40 characters of [A-Za-z0-9_-], not starting with `_`")]
    Vehicle(String),
    /// Bytes from the tether that do not read.
    #[error("tether: {0}")]
    Wire(String),
    /// A file of the topside's recording or the uplink's config.
    #[error("tether: {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The MCAP writer refused a record.
    #[error("tether: recording {path}: {message}")]
    Mcap {
        /// The file.
        path: String,
        /// What the writer said.
        message: String,
    },
    /// A thread could not be started.
    #[error("tether: cannot start a thread: {0}")]
    Thread(std::io::Error),
    /// The live view could not start.
    #[error(transparent)]
    Live(#[from] netinspect_live::LiveError),
}

fn zerr(e: impl std::fmt::Display) -> TetherError {
    TetherError::Zenoh(e.to_string())
}

/// Where a Zenoh session connects and listens, and the file it starts from.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Endpoints {
    /// Endpoints to connect to (`tcp/192.168.2.1:7447`, `tls/…`).
    pub connect: Vec<String>,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// A Zenoh config file (json5) to start from (TLS, access control);
    /// empty: Zenoh's defaults.
    pub zenoh_config: String,
}

impl Endpoints {
    /// The session's config: the file's (or the defaults), peer mode unless
    /// the file says otherwise, multicast scouting off (the tether is a
    /// point-to-point link: the endpoints are named), these endpoints.
    pub fn config(&self) -> Result<zenoh::Config, TetherError> {
        let mut c = if self.zenoh_config.is_empty() {
            let mut c = zenoh::Config::default();
            c.insert_json5("mode", "\"peer\"").map_err(zerr)?;
            c
        } else {
            zenoh::Config::from_file(&self.zenoh_config).map_err(|e| {
                TetherError::Zenoh(format!("tether.zenoh_config `{}`: {e}", self.zenoh_config))
            })?
        };
        c.insert_json5("scouting/multicast/enabled", "false")
            .map_err(zerr)?;
        let list = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
        if !self.connect.is_empty() {
            c.insert_json5("connect/endpoints", &list(&self.connect))
                .map_err(|e| {
                    TetherError::Zenoh(format!("tether.connect {:?}: {e}", self.connect))
                })?;
        }
        // Listen only where told: a peer's default is every interface on a
        // random port, which a vehicle must not open.
        if !self.listen.is_empty() || self.zenoh_config.is_empty() {
            c.insert_json5("listen/endpoints", &list(&self.listen))
                .map_err(|e| TetherError::Zenoh(format!("tether.listen {:?}: {e}", self.listen)))?;
        }
        Ok(c)
    }

    /// Opens the session.
    pub fn open(&self) -> Result<zenoh::Session, TetherError> {
        use zenoh::Wait as _;
        zenoh::open(self.config()?).wait().map_err(zerr)
    }
}

/// The wall clock as Unix nanoseconds (0 before 1970).
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
