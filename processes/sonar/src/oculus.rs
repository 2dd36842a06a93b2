//! The Oculus producer (`sonar.producer = "oculus:HOST[:PORT]"` or `"oculus:auto"`): a
//! Blueprint Subsea Oculus M-series sonar over its TCP data port (52100),
//! through the protocol of `netinspect-oculus` (Blueprint's `Oculus.h`).
//!
//! At each ping instant the node sends a Simple Fire (v2) built from
//! `[sonar]` and takes the first Simple Ping Result that follows it, which
//! `netinspect-sonar-adapters` turns into a `SonarFrame` in the loaned
//! shared-memory sample. The fire is the sonar's configuration, and the
//! next ping after it is the first one made with it. A real sonar pings
//! continuously at the fire's rate (up to 40 Hz, ~300 KB a ping, against
//! the stack's ping every 0.8 s): a reader thread per connection keeps the
//! socket drained and holds only the newest ping (a one-slot mailbox, so
//! nothing queues in the kernel or here), and the node takes the first ping
//! that arrived after its fire; the pings in between are counted as stale.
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
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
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
    /// `oculus:auto`: no status broadcast heard.
    #[error(
        "oculus:auto: no Oculus status broadcast on UDP port {port} within {wait_s:.1} s \
         (is the sonar powered and on this network? sonar.oculus_status_port)"
    )]
    NotFound {
        /// `sonar.oculus_status_port`.
        port: u16,
        /// How long it listened.
        wait_s: f64,
    },
    /// `oculus:auto`: the status port cannot be listened on.
    #[error(
        "oculus:auto: listening on UDP port {port}: {source} (another Oculus viewer holding it?)"
    )]
    Listen {
        /// `sonar.oculus_status_port`.
        port: u16,
        /// Cause.
        source: std::io::Error,
    },
    /// `sonar.oculus_log`: the log file cannot be created.
    #[error("sonar.oculus_log: {path}: {reason}")]
    Log {
        /// The file.
        path: std::path::PathBuf,
        /// Cause.
        reason: String,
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

/// The Oculus log's name in the run directory (`sonar.oculus_log`).
pub const LOG_FILE_NAME: &str = "sonar.oculus";

/// `sonar.oculus_log`: every message the sonar sent, in the Oculus
/// viewer's log format (`netinspect_oculus::LogWriter`, one `rt_oculusSonar`
/// record per network message, header included).
///
/// Item times: in realtime the wall clock when the message was read (as the
/// viewer stamps its records); in lockstep the file's creation time plus the
/// ping's run-clock instant, so a replay (`--sonar replay:FILE.oculus`)
/// finds each ping at the instant it was used.
pub struct LinkLog {
    path: std::path::PathBuf,
    w: Option<netinspect_oculus::LogWriter<std::io::BufWriter<std::fs::File>>>,
    /// Lockstep: creation time, s since the Unix epoch; realtime: `None`.
    base_s: Option<f64>,
}

/// Now, seconds since the Unix epoch.
fn epoch_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

impl LinkLog {
    /// Creates `path` (the file header written at once). `lockstep`: item
    /// times from the run clock.
    pub fn create(path: &std::path::Path, lockstep: bool) -> Result<Self, OculusLinkError> {
        let bad = |e: String| OculusLinkError::Log {
            path: path.to_path_buf(),
            reason: e,
        };
        let f = std::fs::File::create(path).map_err(|e| bad(e.to_string()))?;
        let now = epoch_now_s();
        let w = netinspect_oculus::LogWriter::new(std::io::BufWriter::new(f), now)
            .map_err(|e| bad(e.to_string()))?;
        Ok(Self {
            path: path.to_path_buf(),
            w: Some(w),
            base_s: lockstep.then_some(now),
        })
    }

    /// Appends one message read at run time `now_ns`. A write that fails
    /// stops the log (once, with a warning): the mission goes on.
    fn write(&mut self, now_ns: u64, h: &MessageHeader, payload: &[u8]) {
        let Some(w) = self.w.as_mut() else {
            return;
        };
        let t = match self.base_s {
            Some(b) => b + shared_types::time::ns_to_s(now_ns),
            None => epoch_now_s(),
        };
        let mut msg = Vec::with_capacity(MessageHeader::SIZE + payload.len());
        msg.extend_from_slice(&h.to_bytes());
        msg.extend_from_slice(payload);
        if let Err(e) = w.write_message(t, &msg) {
            tracing::warn!(
                "sonar: oculus log {}: {e}; logging stops here",
                self.path.display()
            );
            self.w = None;
        }
    }

    /// Flushes the records written so far (after each ping, so a crash
    /// loses at most the ping in flight).
    fn flush(&mut self) {
        if let Some(Err(e)) = self.w.as_mut().map(|w| w.flush()) {
            tracing::warn!(
                "sonar: oculus log {}: {e}; logging stops here",
                self.path.display()
            );
            self.w = None;
        }
    }
}

/// Counters of the link (logged at the end).
#[derive(Debug, Clone, Copy, Default)]
pub struct LinkStats {
    /// Frames made from pings.
    pub frames: u64,
    /// Pings no fire took, of the connections closed so far (see
    /// [`OculusLink::stale_pings`] for the open one too).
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
    /// The connection and its reader thread.
    conn: Option<Conn>,
    /// `oculus:auto`: the status port the device is discovered on.
    discover_port: Option<u16>,
    /// The device's address is known (always, but with `auto` before its
    /// first broadcast is heard).
    found: bool,
    /// `sonar.oculus_log` (written by the reader thread).
    log: Arc<Mutex<Option<LinkLog>>>,
    /// Counters.
    pub stats: LinkStats,
}

/// What the reader thread hands over: the newest ping, how many came, how
/// the reading ended.
#[derive(Default)]
struct Slot {
    /// Pings received on this connection.
    seq: u64,
    /// The newest one.
    newest: Option<(MessageHeader, Vec<u8>)>,
    /// Pings replaced before the node took them.
    stale: u64,
    /// Messages the reassembler refused.
    bad: u64,
    /// The read that ended the connection (`None` with the socket closed by
    /// the peer).
    ended: Option<Option<std::io::Error>>,
}

/// State shared with the reader thread.
struct Shared {
    slot: Mutex<Slot>,
    cv: Condvar,
    /// Run time of the ping in progress (the log's lockstep item time).
    now_ns: AtomicU64,
    stop: AtomicBool,
}

/// One connection: the stream the fires go out on and its reader thread.
struct Conn {
    stream: TcpStream,
    shared: Arc<Shared>,
    reader: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Conn {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
        if let Some(h) = self.reader.take() {
            let _ = h.join();
        }
    }
}

/// The slot, whatever a panicking holder left (it holds plain data).
fn lock_slot(sh: &Shared) -> std::sync::MutexGuard<'_, Slot> {
    sh.slot.lock().unwrap_or_else(|p| p.into_inner())
}

/// The reader thread: reassembles what the socket brings, logs every
/// message, keeps the newest Simple Ping Result in the slot, and ends at
/// the first failed read (or when told to stop).
fn read_loop(mut s: TcpStream, shared: Arc<Shared>, log: Arc<Mutex<Option<LinkLog>>>) {
    let mut rx = Reassembler::new();
    let mut buf = vec![0u8; 1 << 16];
    // A short timeout so a stop is seen within 100 ms.
    let _ = s.set_read_timeout(Some(Duration::from_millis(100)));
    let lock = lock_slot;
    loop {
        if shared.stop.load(Ordering::Relaxed) {
            return;
        }
        let n = match s.read(&mut buf) {
            Ok(0) => {
                lock(&shared).ended = Some(None);
                shared.cv.notify_all();
                return;
            }
            Ok(n) => n,
            Err(e) if no_data_yet(&e) => continue,
            Err(e) => {
                lock(&shared).ended = Some(Some(e));
                shared.cv.notify_all();
                return;
            }
        };
        rx.push(&buf[..n]);
        while let Some(m) = rx.next_message() {
            match m {
                Ok((h, p)) => {
                    if let Some(l) = log.lock().unwrap_or_else(|p| p.into_inner()).as_mut() {
                        l.write(shared.now_ns.load(Ordering::Relaxed), &h, &p);
                    }
                    if h.msg_id == msg_id::SIMPLE_PING_RESULT {
                        let mut slot = lock(&shared);
                        slot.seq += 1;
                        if slot.newest.replace((h, p)).is_some() {
                            slot.stale += 1;
                        }
                        drop(slot);
                        shared.cv.notify_all();
                    }
                }
                Err(e) => {
                    lock(&shared).bad += 1;
                    tracing::debug!("sonar: oculus: {e}");
                }
            }
        }
    }
}

impl OculusLink {
    /// The link to `target` (`HOST[:PORT]`, or `auto`: the first sonar
    /// heard on the status port), configured from `cfg`; it connects (and
    /// with `auto` discovers) at the first ping.
    pub fn new(target: &str, cfg: &Config) -> Result<Self, OculusLinkError> {
        let auto = target.eq_ignore_ascii_case("auto");
        Ok(Self {
            addr: if auto {
                SocketAddr::from(([0, 0, 0, 0], DATA_TCP_PORT))
            } else {
                data_addr(target)?
            },
            discover_port: auto.then_some(cfg.sonar.oculus_status_port),
            found: !auto,
            fire: fire_of(cfg),
            timeout: Duration::from_secs_f64(cfg.sonar.oculus_timeout_s),
            conn: None,
            log: Arc::new(Mutex::new(None)),
            stats: LinkStats::default(),
        })
    }

    /// Writes every message the sonar sends to `log` (`sonar.oculus_log`).
    pub fn with_log(self, log: LinkLog) -> Self {
        tracing::info!(
            "sonar: logging the Oculus's messages to {}",
            log.path.display()
        );
        *self.log.lock().unwrap_or_else(|p| p.into_inner()) = Some(log);
        self
    }

    /// The device's address (with `auto`, once found).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Where the frames come from, for the log.
    pub fn describe(&self) -> String {
        match (self.discover_port, self.found) {
            (Some(port), false) => {
                format!("the first Oculus heard on its status broadcast (UDP port {port})")
            }
            _ => format!("the Oculus at {}", self.addr),
        }
    }

    fn io(&self, what: &'static str) -> impl Fn(std::io::Error) -> OculusLinkError {
        let addr = self.addr;
        move |source| OculusLinkError::Io { addr, what, source }
    }

    /// Connects (and with `auto` discovers) unless connected; `now_ns`: the
    /// ping instant the reader logs the first messages at.
    fn connect(&mut self, now_ns: u64) -> Result<(), OculusLinkError> {
        // A device that closed the link since the last ping: reconnect now,
        // not after a fire into the dead socket.
        if self
            .conn
            .as_ref()
            .is_some_and(|c| lock_slot(&c.shared).ended.is_some())
        {
            self.disconnect();
        }
        if self.conn.is_some() {
            return Ok(());
        }
        if let (Some(port), false) = (self.discover_port, self.found) {
            let (addr, st) = discover(port, self.timeout)?;
            tracing::info!(
                "sonar: oculus:auto: found an Oculus (device id {}, part {}, it says {}) at {addr}",
                st.device_id,
                st.part_number,
                st.ip_addr
            );
            self.addr = addr;
            self.found = true;
        }
        let s = match TcpStream::connect_timeout(&self.addr, self.timeout) {
            Ok(s) => s,
            Err(e) => {
                // A device that moved (a new address by DHCP) is looked for
                // again at the next ping.
                self.found = self.discover_port.is_none();
                return Err(self.io("connect")(e));
            }
        };
        s.set_nodelay(true).map_err(self.io("set TCP_NODELAY"))?;
        let r = s
            .try_clone()
            .map_err(self.io("clone the socket for reading"))?;
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot::default()),
            cv: Condvar::new(),
            now_ns: AtomicU64::new(now_ns),
            stop: AtomicBool::new(false),
        });
        let (sh, log) = (shared.clone(), self.log.clone());
        let reader = std::thread::Builder::new()
            .name("oculus-rx".into())
            .spawn(move || read_loop(r, sh, log))
            .map_err(self.io("start the reader thread"))?;
        self.stats.connects += 1;
        tracing::info!("sonar: connected to the Oculus at {}", self.addr);
        self.conn = Some(Conn {
            stream: s,
            shared,
            reader: Some(reader),
        });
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
        if let Some(l) = self.log.lock().unwrap_or_else(|p| p.into_inner()).as_mut() {
            l.flush();
        }
        if matches!(
            r,
            Err(OculusLinkError::Io { .. }
                | OculusLinkError::Timeout { .. }
                | OculusLinkError::Closed { .. })
        ) {
            self.disconnect();
        }
        r
    }

    /// Pings the sonar sent that no fire took (replaced by a newer one
    /// before the node asked, or made before its fire), all connections.
    pub fn stale_pings(&self) -> u64 {
        self.stats.stale_pings + self.conn.as_ref().map_or(0, |c| lock_slot(&c.shared).stale)
    }

    /// Drops the connection (its reader thread joined), keeping its counts.
    fn disconnect(&mut self) {
        if let Some(c) = self.conn.take() {
            let (stale, bad) = {
                let slot = lock_slot(&c.shared);
                (slot.stale, slot.bad)
            };
            self.stats.stale_pings += stale;
            self.stats.bad_messages += bad;
        }
    }

    fn try_ping_into(
        &mut self,
        meta: &FrameMeta,
        out: &mut SonarFrame,
    ) -> Result<u32, OculusLinkError> {
        self.connect(meta.stamp_ns)?;
        let (addr, timeout) = (self.addr, self.timeout);
        let io = self.io("send the fire");
        let Some(conn) = self.conn.as_mut() else {
            return Err(OculusLinkError::Closed { addr });
        };
        conn.shared.now_ns.store(meta.stamp_ns, Ordering::Relaxed);
        let lock = lock_slot;
        // The pings completed before this fire are not the answer to it
        // (one in flight as the fire goes out may be: with the same
        // configuration every fire, it is as good as the next one).
        let before = lock(&conn.shared).seq;
        let msg = self.fire.encode(0, 0);
        conn.stream.write_all(&msg).map_err(io)?;
        let deadline = Instant::now() + timeout;
        let (h, payload) = {
            let mut slot = lock(&conn.shared);
            loop {
                if slot.seq > before {
                    if let Some(p) = slot.newest.take() {
                        // Pings the reader logs from now on belong to the
                        // next fire's ping instant, not this one: one µs
                        // later, so a replay's newest ping due at this
                        // instant is the one taken here.
                        conn.shared
                            .now_ns
                            .store(meta.stamp_ns.saturating_add(1_000), Ordering::Relaxed);
                        break p;
                    }
                }
                if let Some(end) = slot.ended.take() {
                    return Err(match end {
                        None => OculusLinkError::Closed { addr },
                        Some(source) => OculusLinkError::Io {
                            addr,
                            what: "receive",
                            source,
                        },
                    });
                }
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    return Err(OculusLinkError::Timeout {
                        addr,
                        timeout_s: timeout.as_secs_f64(),
                    });
                }
                slot = conn
                    .shared
                    .cv
                    .wait_timeout(slot, left)
                    .map(|(g, _)| g)
                    .unwrap_or_else(|p| p.into_inner().0);
            }
        };
        self.convert(&h, &payload, meta, out)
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

/// A read that found nothing yet (a timeout, a non-blocking socket with
/// nothing in it, a signal): not a failure of the link.
pub(crate) fn no_data_yet(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock
            | std::io::ErrorKind::TimedOut
            | std::io::ErrorKind::Interrupted
    )
}

/// `oculus:auto`: listens on UDP `port` (the Oculus status broadcast,
/// 52102) for up to `wait` and returns the data address (the sender's IP,
/// port 52100) of the first datagram that parses as a status message, with
/// the message; other datagrams are skipped.
pub fn discover(
    port: u16,
    wait: Duration,
) -> Result<(SocketAddr, netinspect_oculus::StatusMessage), OculusLinkError> {
    let sock = std::net::UdpSocket::bind(("0.0.0.0", port))
        .map_err(|source| OculusLinkError::Listen { port, source })?;
    let deadline = Instant::now() + wait;
    let mut buf = [0u8; 2048];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(OculusLinkError::NotFound {
                port,
                wait_s: wait.as_secs_f64(),
            });
        }
        sock.set_read_timeout(Some(left.max(Duration::from_millis(1))))
            .map_err(|source| OculusLinkError::Listen { port, source })?;
        match sock.recv_from(&mut buf) {
            Ok((n, from)) => {
                if let Ok(st) = netinspect_oculus::StatusMessage::parse(&buf[..n]) {
                    return Ok((SocketAddr::new(from.ip(), DATA_TCP_PORT), st));
                }
                tracing::debug!("sonar: oculus:auto: {n} bytes from {from} are no status");
            }
            Err(e) if no_data_yet(&e) => {}
            Err(source) => return Err(OculusLinkError::Listen { port, source }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::UdpSocket;

    /// A free UDP port on this machine (bound, read, released).
    fn free_udp_port() -> u16 {
        UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port()
    }

    /// A small frame (8 beams over ±0.3 rad, 10 bins of 0.1 m) for a test
    /// device to send as pings.
    fn tiny_frame() -> Box<SonarFrame> {
        let mut f = SonarFrame::new_boxed();
        f.n_beams = 8;
        f.n_bins = 10;
        for b in 0..8 {
            f.beam_azimuth_rad[b] = -0.3 + 0.6 * b as f32 / 7.0;
        }
        f.range_step_m = 0.1;
        f.sound_speed_mps = 1500.0;
        f.frequency_hz = 1.2e6;
        f
    }

    /// Ping `id` of frame `f`, as a test device sends it.
    fn ping_message(f: &SonarFrame, id: u32) -> Vec<u8> {
        crate::oculus_emu::frame_to_ping_message(f, Default::default(), id, 1.0, 0.0, 0.0)
    }

    /// A test device's data listener on a free local port, and the port.
    fn device_listener() -> (std::net::TcpListener, u16) {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        (listener, port)
    }

    /// A link (T1's settings) to the test device on local `port`.
    fn link_to(port: u16) -> OculusLink {
        let cfg = Config::for_scenario("T1", &[]).unwrap();
        OculusLink::new(&format!("127.0.0.1:{port}"), &cfg).unwrap()
    }

    /// A sonar that pings continuously at 50 Hz while the node fires every
    /// 150 ms: every frame is the ping in flight at its fire or a later one
    /// (never one queued before it), the pings in between are counted
    /// stale, and nothing piles up.
    #[test]
    fn a_streaming_sonar_gives_the_first_ping_after_each_fire() {
        use std::sync::atomic::AtomicU32;
        let (listener, port) = device_listener();
        let sent = Arc::new(AtomicU32::new(0));
        let at_fire = Arc::new(AtomicU32::new(0));
        let (sent2, at_fire2) = (sent.clone(), at_fire.clone());
        let server = std::thread::spawn(move || {
            let (mut s, _) = listener.accept().unwrap();
            s.set_nonblocking(true).unwrap();
            let f = tiny_frame();
            let mut buf = [0u8; 4096];
            for id in 1..=120u32 {
                // A fire seen: remember the last ping sent before it.
                match s.read(&mut buf) {
                    Ok(0) => break,
                    Ok(_) => at_fire2.store(id - 1, Ordering::SeqCst),
                    Err(_) => {}
                }
                let msg = ping_message(&f, id);
                if s.write_all(&msg).is_err() {
                    break;
                }
                sent2.store(id, Ordering::SeqCst);
                std::thread::sleep(Duration::from_millis(20));
            }
        });
        let mut link = link_to(port);
        let mut out = SonarFrame::new_boxed();
        let mut ids = Vec::new();
        for _ in 0..5 {
            let id = link.ping_into(&FrameMeta::default(), &mut out).unwrap();
            // The server saw the fire after ping `at_fire` went out: the
            // frame is that one (in flight as the fire went) or a later one
            // (2 pings of slack for a starved reader on a loaded machine),
            // never one of the pings queued since the last fire.
            let seen = at_fire.load(Ordering::SeqCst);
            assert!(id + 2 >= seen, "ping {id}, fire seen after ping {seen}");
            ids.push(id);
            std::thread::sleep(Duration::from_millis(150));
        }
        assert!(ids.windows(2).all(|w| w[1] >= w[0] + 5), "{ids:?}");
        assert!(link.stale_pings() >= 20, "{} stale", link.stale_pings());
        assert_eq!((out.n_beams, out.n_bins), (8, 10));
        drop(link);
        server.join().unwrap();
        assert!(sent.load(Ordering::SeqCst) > 30);
    }

    /// A device that closes the link between two pings (a restart, a cable
    /// pulled and put back): the next ping reconnects before it fires and
    /// loses nothing.
    #[test]
    fn a_link_closed_between_pings_costs_no_ping() {
        let (listener, port) = device_listener();
        let server = std::thread::spawn(move || {
            let f = tiny_frame();
            for id in [1u32, 2] {
                // One client, one fire, one ping, then the link closes.
                let (mut s, _) = listener.accept().unwrap();
                let mut buf = [0u8; 256];
                let _ = s.read(&mut buf).unwrap();
                let msg = ping_message(&f, id);
                s.write_all(&msg).unwrap();
                s.shutdown(std::net::Shutdown::Both).unwrap();
            }
        });
        let mut link = link_to(port);
        let mut out = SonarFrame::new_boxed();
        assert_eq!(link.ping_into(&FrameMeta::default(), &mut out).unwrap(), 1);
        // Let the reader see the close before the next ping.
        std::thread::sleep(Duration::from_millis(300));
        assert_eq!(link.ping_into(&FrameMeta::default(), &mut out).unwrap(), 2);
        assert_eq!(link.stats.connects, 2);
        server.join().unwrap();
    }

    /// `oculus:auto`: the first status datagram names the device (its
    /// sender, data port 52100); junk before it is skipped; nothing heard
    /// within the wait is an error that names the port; a port already
    /// held is named too.
    #[test]
    fn auto_finds_the_sonar_by_its_status_broadcast() {
        let port = free_udp_port();
        let sender = std::thread::spawn(move || {
            let s = UdpSocket::bind("127.0.0.1:0").unwrap();
            let status = netinspect_oculus::StatusMessage {
                device_id: 4242,
                part_number: 1042,
                ip_addr: std::net::Ipv4Addr::new(169, 254, 37, 93),
                ..Default::default()
            }
            .encode();
            // The listener may not be bound yet: send for a while.
            for _ in 0..40 {
                let _ = s.send_to(b"not a status message", ("127.0.0.1", port));
                let _ = s.send_to(&status, ("127.0.0.1", port));
                std::thread::sleep(Duration::from_millis(50));
            }
        });
        let (addr, st) = discover(port, Duration::from_secs(5)).unwrap();
        assert_eq!(addr, SocketAddr::from(([127, 0, 0, 1], DATA_TCP_PORT)));
        assert_eq!((st.device_id, st.part_number), (4242, 1042));
        sender.join().unwrap();
        let quiet = free_udp_port();
        let e = discover(quiet, Duration::from_millis(200)).unwrap_err();
        assert!(
            matches!(e, OculusLinkError::NotFound { port, .. } if port == quiet),
            "{e}"
        );
        assert!(e.to_string().contains(&quiet.to_string()), "{e}");
        let held = UdpSocket::bind(("0.0.0.0", 0)).unwrap();
        let held_port = held.local_addr().unwrap().port();
        let e = discover(held_port, Duration::from_millis(200)).unwrap_err();
        assert!(matches!(e, OculusLinkError::Listen { .. }), "{e}");
    }
}
