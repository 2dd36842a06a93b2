//! The Oculus producer (`sonar.producer = "oculus:HOST[:PORT]"`): a
//! Blueprint Subsea Oculus M-series sonar over its TCP data port (52100),
//! through the protocol of `netinspect-oculus` (Blueprint's `Oculus.h`).
//!
//! At each ping instant the node sends a Simple Fire (v2) built from
//! `[sonar]` and takes the first Simple Ping Result that follows it, which
//! `netinspect-sonar-adapters` turns into a `SonarFrame` in the loaned
//! shared-memory sample. The fire is the sonar's configuration, and the
//! next ping after it is the first one made with it. A real sonar pings
//! continuously at the fire's rate: every ping already queued before the
//! fire is read and dropped, so the frame is the newest the sonar made.
//! A lost link (refused, reset, silent for `sonar.oculus_timeout_s`) gives
//! no frame for that ping and a named event (the node's "no frame" path);
//! the next ping reconnects.

use netinspect_config::Config;
use netinspect_oculus::fire::{flags, master_mode, ping_rate};
use netinspect_oculus::{
    msg_id, DataSize, MessageHeader, Reassembler, SimpleFire2, SimplePingResult, DATA_TCP_PORT,
};
use netinspect_sonar_adapters::{oculus_to_frame, ConvertOptions, FrameMeta, OculusPing};
use shared_types::SonarFrame;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

/// Errors of the Oculus link; each names the device and what went wrong.
#[derive(Debug, thiserror::Error)]
pub enum OculusLinkError {
    /// The target is no `HOST[:PORT]` that resolves.
    #[error("sonar.producer oculus:{target}: {reason}")]
    Target {
        /// As configured.
        target: String,
        /// Why it is not an address.
        reason: String,
    },
    /// Connecting, sending or receiving failed.
    #[error("oculus {addr}: {what}: {source}")]
    Io {
        /// The device.
        addr: SocketAddr,
        /// The step.
        what: &'static str,
        /// Cause.
        source: std::io::Error,
    },
    /// No ping within the timeout after the fire.
    #[error("oculus {addr}: no ping within {timeout_s:.1} s of the fire")]
    Timeout {
        /// The device.
        addr: SocketAddr,
        /// `sonar.oculus_timeout_s`.
        timeout_s: f64,
    },
    /// The device closed the connection.
    #[error("oculus {addr}: the device closed the connection")]
    Closed {
        /// The device.
        addr: SocketAddr,
    },
    /// A ping that cannot become a frame.
    #[error("oculus {addr}: ping {ping_id}: {reason}")]
    BadPing {
        /// The device.
        addr: SocketAddr,
        /// Its ping id.
        ping_id: u32,
        /// What was wrong.
        reason: String,
    },
}

/// Counters of the link (logged at the end).
#[derive(Debug, Clone, Copy, Default)]
pub struct LinkStats {
    /// Frames made from pings.
    pub frames: u64,
    /// Pings read and dropped (older than the newest at a ping instant).
    pub stale_pings: u64,
    /// Connections made (the first included).
    pub connects: u64,
    /// Messages the reassembler refused (bad header, oversized).
    pub bad_messages: u64,
}

/// `HOST[:PORT]` → the device's data address (port 52100 by default).
pub fn data_addr(target: &str) -> Result<SocketAddr, OculusLinkError> {
    let bad = |reason: String| OculusLinkError::Target {
        target: target.to_string(),
        reason,
    };
    let with_port = if target.contains(':') {
        target.to_string()
    } else {
        format!("{target}:{DATA_TCP_PORT}")
    };
    with_port
        .to_socket_addrs()
        .map_err(|e| bad(format!("not HOST[:PORT] ({e})")))?
        .next()
        .ok_or_else(|| bad("resolves to no address".into()))
}

/// The Simple Fire (v2) of `[sonar]`: range in metres, 8-bit samples, the
/// simple ping result, the frequency band of `sonar.frequency_hz` (the
/// M-series' high band is 1.2 MHz, the low 750 kHz), the slowest ping rate
/// at least as fast as the stack's ping period.
pub fn fire_of(cfg: &Config) -> SimpleFire2 {
    let so = &cfg.sonar;
    let period_s = cfg.time.sonar_period_s;
    // ping_rate codes and their rates (Oculus.h: normal 10 Hz, high 15,
    // highest 40, low 5, lowest 2).
    let rate = [
        (ping_rate::LOWEST, 2.0),
        (ping_rate::LOW, 5.0),
        (ping_rate::NORMAL, 10.0),
        (ping_rate::HIGH, 15.0),
        (ping_rate::HIGHEST, 40.0),
    ]
    .iter()
    .find(|(_, hz)| hz * period_s >= 1.0)
    .map_or(ping_rate::HIGHEST, |(code, _)| *code);
    SimpleFire2 {
        master_mode: if so.frequency_hz >= 1.0e6 {
            master_mode::HIGH_FREQUENCY
        } else {
            master_mode::LOW_FREQUENCY
        },
        ping_rate: rate,
        network_speed: 0xff,
        gamma_correction: so.oculus_gamma,
        flags: flags::RANGE_AS_METERS | flags::SIMPLE_RETURN,
        range_m: so.range_max_m,
        gain_percent: so.oculus_gain_percent,
        speed_of_sound_mps: so.sound_speed_mps,
        salinity_ppt: so.oculus_salinity_ppt,
        ext_flags: 0,
        reserved: [0; 8],
    }
}

/// One Oculus sonar over TCP.
pub struct OculusLink {
    addr: SocketAddr,
    fire: SimpleFire2,
    timeout: Duration,
    stream: Option<TcpStream>,
    rx: Reassembler,
    buf: Vec<u8>,
    /// Counters.
    pub stats: LinkStats,
}

impl OculusLink {
    /// The link to `target` (`HOST[:PORT]`), configured from `cfg`; it
    /// connects at the first ping.
    pub fn new(target: &str, cfg: &Config) -> Result<Self, OculusLinkError> {
        Ok(Self {
            addr: data_addr(target)?,
            fire: fire_of(cfg),
            timeout: Duration::from_secs_f64(cfg.sonar.oculus_timeout_s),
            stream: None,
            rx: Reassembler::new(),
            buf: vec![0; 1 << 16],
            stats: LinkStats::default(),
        })
    }

    /// The device's address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    fn io(&self, what: &'static str) -> impl Fn(std::io::Error) -> OculusLinkError {
        let addr = self.addr;
        move |source| OculusLinkError::Io { addr, what, source }
    }

    fn connect(&mut self) -> Result<(), OculusLinkError> {
        if self.stream.is_some() {
            return Ok(());
        }
        let s = TcpStream::connect_timeout(&self.addr, self.timeout).map_err(self.io("connect"))?;
        s.set_nodelay(true).map_err(self.io("set TCP_NODELAY"))?;
        self.rx.clear();
        self.stats.connects += 1;
        tracing::info!("sonar: connected to the Oculus at {}", self.addr);
        self.stream = Some(s);
        Ok(())
    }

    /// Fires, then converts the first ping that follows into `out` (with
    /// `meta`'s stamp, pose and the device's sound speed and frequency).
    /// On any link error the connection is dropped (the next call
    /// reconnects) and no frame is written.
    pub fn ping_into(
        &mut self,
        meta: &FrameMeta,
        out: &mut SonarFrame,
    ) -> Result<u32, OculusLinkError> {
        let r = self.try_ping_into(meta, out);
        if matches!(
            r,
            Err(OculusLinkError::Io { .. }
                | OculusLinkError::Timeout { .. }
                | OculusLinkError::Closed { .. })
        ) {
            self.stream = None;
        }
        r
    }

    fn try_ping_into(
        &mut self,
        meta: &FrameMeta,
        out: &mut SonarFrame,
    ) -> Result<u32, OculusLinkError> {
        self.connect()?;
        // Pings made before this fire: read and dropped.
        self.drain_queued()?;
        let msg = self.fire.encode(0, 0);
        let io = self.io("send the fire");
        if let Some(s) = self.stream.as_mut() {
            s.write_all(&msg).map_err(io)?;
        }
        let deadline = Instant::now() + self.timeout;
        loop {
            if let Some((h, payload)) = self.next_ping()? {
                return self.convert(&h, &payload, meta, out);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(OculusLinkError::Timeout {
                    addr: self.addr,
                    timeout_s: self.timeout.as_secs_f64(),
                });
            }
            self.read(Some(left))?;
        }
    }

    /// Reads what the socket holds now and drops the pings in it.
    fn drain_queued(&mut self) -> Result<(), OculusLinkError> {
        while self.read(None)? {
            while self.next_ping()?.is_some() {
                self.stats.stale_pings += 1;
            }
        }
        while self.next_ping()?.is_some() {
            self.stats.stale_pings += 1;
        }
        Ok(())
    }

    /// One read: blocking up to `wait`, or without blocking (`None`).
    /// Returns whether bytes came.
    fn read(&mut self, wait: Option<Duration>) -> Result<bool, OculusLinkError> {
        let addr = self.addr;
        let io = self.io("receive");
        let Some(s) = self.stream.as_mut() else {
            return Ok(false);
        };
        match wait {
            Some(w) => {
                s.set_nonblocking(false).map_err(&io)?;
                s.set_read_timeout(Some(w.max(Duration::from_millis(1))))
                    .map_err(&io)?;
            }
            None => s.set_nonblocking(true).map_err(&io)?,
        }
        match s.read(&mut self.buf) {
            Ok(0) => Err(OculusLinkError::Closed { addr }),
            Ok(n) => {
                self.rx.push(&self.buf[..n]);
                Ok(true)
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Ok(false)
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => Ok(false),
            Err(e) => Err(io(e)),
        }
    }

    /// The next complete Simple Ping Result in the stream (other messages
    /// and refused bytes are skipped and counted).
    fn next_ping(&mut self) -> Result<Option<(MessageHeader, Vec<u8>)>, OculusLinkError> {
        while let Some(m) = self.rx.next_message() {
            match m {
                Ok((h, p)) if h.msg_id == msg_id::SIMPLE_PING_RESULT => return Ok(Some((h, p))),
                Ok(_) => {}
                Err(e) => {
                    self.stats.bad_messages += 1;
                    tracing::debug!("sonar: oculus {}: {e}", self.addr);
                }
            }
        }
        Ok(None)
    }

    fn convert(
        &mut self,
        h: &MessageHeader,
        payload: &[u8],
        meta: &FrameMeta,
        out: &mut SonarFrame,
    ) -> Result<u32, OculusLinkError> {
        let addr = self.addr;
        let id = ping_to_frame(h, payload, meta, out).map_err(|(ping_id, reason)| {
            OculusLinkError::BadPing {
                addr,
                ping_id,
                reason,
            }
        })?;
        self.stats.frames += 1;
        Ok(id)
    }
}

/// One Simple Ping Result message (its header and payload, as on the wire
/// or in a `.oculus` log) into `out`, with the device's sound speed and
/// frequency over `meta`'s; its ping id. The error: the ping id (0 when the
/// message did not parse) and what was wrong.
pub fn ping_to_frame(
    h: &MessageHeader,
    payload: &[u8],
    meta: &FrameMeta,
    out: &mut SonarFrame,
) -> Result<u32, (u32, String)> {
    let p = SimplePingResult::parse(h, payload).map_err(|e| (0, e.to_string()))?;
    let sample_size = match p.data_size {
        DataSize::Bits8 => netinspect_sonar_adapters::OculusSampleSize::U8,
        DataSize::Bits16 => netinspect_sonar_adapters::OculusSampleSize::U16,
        other => {
            return Err((
                p.ping_id,
                format!("{other:?} samples (8 or 16 bits supported)"),
            ))
        }
    };
    let ping = OculusPing {
        n_beams: p.n_beams as usize,
        n_ranges: p.n_ranges as usize,
        bearings_centideg: &p.bearings_centideg,
        range_resolution_m: p.range_resolution_m,
        sample_size,
        has_gain: p.has_row_gain,
        image: p.image,
    };
    let meta = FrameMeta {
        sound_speed_mps: p.speed_of_sound_used_mps,
        frequency_hz: p.frequency_hz,
        ..*meta
    };
    oculus_to_frame(&ping, &meta, &ConvertOptions::default(), out)
        .map_err(|e| (p.ping_id, e.to_string()))?;
    Ok(p.ping_id)
}
