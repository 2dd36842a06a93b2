//! One MAVLink link on one endpoint.

use crate::endpoint::Endpoint;
use crate::framing::{encode, DecodeStats, Framer};
use crate::Msg;
use mavlink::MavHeader;
use std::io::Read;
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

/// A link failure (the endpoint could not be opened, or the OS refused I/O).
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// Opening the endpoint failed.
    #[error("opening {endpoint}: {source}")]
    Open {
        /// The endpoint.
        endpoint: String,
        /// Why.
        source: std::io::Error,
    },
    /// A send or receive failed.
    #[error("{what} on {endpoint}: {source}")]
    Io {
        /// Send or receive.
        what: &'static str,
        /// The endpoint.
        endpoint: String,
        /// Why.
        source: std::io::Error,
    },
    /// A baud rate the serial driver has no constant for.
    #[error("serial baud rate {0} is not one of 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600")]
    Baud(u32),
}

enum Io {
    Udp {
        sock: UdpSocket,
        /// Where frames go: fixed for udpout, the last sender for udpin.
        peer: Option<SocketAddr>,
        fixed: bool,
    },
    Serial(std::fs::File),
}

/// A MAVLink 2 link: frames out with this side's system and component id,
/// messages in with their drops counted.
pub struct Link {
    io: Io,
    framer: Framer,
    /// What the receive side decoded and dropped.
    pub stats: DecodeStats,
    /// Frames sent.
    pub sent: u64,
    sysid: u8,
    compid: u8,
    seq: u8,
    name: String,
    buf: Vec<u8>,
}

impl Link {
    /// Opens `ep`; frames go out as `sysid`/`compid`.
    pub fn open(ep: &Endpoint, sysid: u8, compid: u8) -> Result<Self, LinkError> {
        let name = ep.to_string();
        let open_err = |source| LinkError::Open {
            endpoint: name.clone(),
            source,
        };
        let io = match ep {
            Endpoint::UdpIn(a) => Io::Udp {
                sock: UdpSocket::bind(a).map_err(open_err)?,
                peer: None,
                fixed: false,
            },
            Endpoint::UdpOut(a) => {
                let local: SocketAddr = if a.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" }
                    .parse()
                    .map_err(|_| open_err(std::io::Error::other("no local address")))?;
                Io::Udp {
                    sock: UdpSocket::bind(local).map_err(open_err)?,
                    peer: Some(*a),
                    fixed: true,
                }
            }
            Endpoint::Serial { path, baud } => Io::Serial(open_serial(path, *baud, &name)?),
        };
        Ok(Self {
            io,
            framer: Framer::new(),
            stats: DecodeStats::default(),
            sent: 0,
            sysid,
            compid,
            seq: 0,
            name,
            buf: vec![0; 65536],
        })
    }

    /// The endpoint, as given.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The local address of a UDP link.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.io {
            Io::Udp { sock, .. } => sock.local_addr().ok(),
            Io::Serial(_) => None,
        }
    }

    /// True once frames have somewhere to go (a udpin link learns its peer
    /// from the first datagram it receives).
    pub fn has_peer(&self) -> bool {
        match &self.io {
            Io::Udp { peer, .. } => peer.is_some(),
            Io::Serial(_) => true,
        }
    }

    /// Sends `msg`; false when a udpin link has no peer yet.
    pub fn send(&mut self, msg: &Msg) -> Result<bool, LinkError> {
        let bytes = encode(self.seq, self.sysid, self.compid, msg);
        let sent = self.send_bytes(&bytes)?;
        if sent {
            self.seq = self.seq.wrapping_add(1);
        }
        Ok(sent)
    }

    /// Sends raw bytes (a frame made elsewhere, or garbage in a test).
    pub fn send_bytes(&mut self, bytes: &[u8]) -> Result<bool, LinkError> {
        let res = match &mut self.io {
            Io::Udp { sock, peer, .. } => match peer {
                Some(p) => sock.send_to(bytes, *p).map(|_| ()),
                None => return Ok(false),
            },
            Io::Serial(f) => std::io::Write::write_all(f, bytes),
        };
        match res {
            Ok(()) => {
                self.sent += 1;
                Ok(true)
            }
            // A full socket buffer loses the frame as a radio would.
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(false),
            Err(source) => Err(LinkError::Io {
                what: "send",
                endpoint: self.name.clone(),
                source,
            }),
        }
    }

    /// The next message, waiting up to `timeout` for bytes (0: what is
    /// there already).
    pub fn recv(&mut self, timeout: Duration) -> Result<Option<(MavHeader, Msg)>, LinkError> {
        if let Some(m) = self.framer.next(&mut self.stats) {
            return Ok(Some(m));
        }
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let n = self.read_some(left)?;
            if n > 0 {
                let (framer, stats, buf) = (&mut self.framer, &mut self.stats, &self.buf);
                framer.push(&buf[..n], stats);
                if let Some(m) = self.framer.next(&mut self.stats) {
                    return Ok(Some(m));
                }
            }
            if std::time::Instant::now() >= deadline {
                return Ok(None);
            }
        }
    }

    fn read_some(&mut self, timeout: Duration) -> Result<usize, LinkError> {
        let name = &self.name;
        let io_err = |source| LinkError::Io {
            what: "receive",
            endpoint: name.clone(),
            source,
        };
        match &mut self.io {
            Io::Udp { sock, peer, fixed } => {
                if timeout.is_zero() {
                    sock.set_nonblocking(true).map_err(io_err)?;
                } else {
                    sock.set_nonblocking(false).map_err(io_err)?;
                    sock.set_read_timeout(Some(timeout)).map_err(io_err)?;
                }
                match sock.recv_from(&mut self.buf) {
                    Ok((n, from)) => {
                        if !*fixed {
                            *peer = Some(from);
                        }
                        // A datagram is whole frames: leftovers of the
                        // last one cannot continue into it.
                        self.framer.clear();
                        Ok(n)
                    }
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock
                                | std::io::ErrorKind::TimedOut
                                | std::io::ErrorKind::Interrupted
                                | std::io::ErrorKind::ConnectionRefused
                        ) =>
                    {
                        Ok(0)
                    }
                    Err(e) => Err(io_err(e)),
                }
            }
            Io::Serial(f) => {
                use std::os::fd::AsRawFd;
                let mut pfd = libc::pollfd {
                    fd: f.as_raw_fd(),
                    events: libc::POLLIN,
                    revents: 0,
                };
                let ms = timeout.as_millis().min(i32::MAX as u128) as i32;
                // SAFETY: one valid pollfd for the duration of the call.
                let r = unsafe { libc::poll(&mut pfd, 1, ms) };
                if r <= 0 {
                    return Ok(0);
                }
                match f.read(&mut self.buf) {
                    Ok(n) => Ok(n),
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(0),
                    Err(e) => Err(io_err(e)),
                }
            }
        }
    }
}

fn baud_const(baud: u32) -> Option<libc::speed_t> {
    Some(match baud {
        9600 => libc::B9600,
        19200 => libc::B19200,
        38400 => libc::B38400,
        57600 => libc::B57600,
        115200 => libc::B115200,
        230400 => libc::B230400,
        460800 => libc::B460800,
        500000 => libc::B500000,
        921600 => libc::B921600,
        _ => return None,
    })
}

fn open_serial(path: &std::path::Path, baud: u32, name: &str) -> Result<std::fs::File, LinkError> {
    use std::os::fd::AsRawFd;
    use std::os::unix::fs::OpenOptionsExt;
    let speed = baud_const(baud).ok_or(LinkError::Baud(baud))?;
    let open_err = |source| LinkError::Open {
        endpoint: name.to_string(),
        source,
    };
    let f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(path)
        .map_err(open_err)?;
    let fd = f.as_raw_fd();
    // SAFETY: termios is plain old data; tcgetattr fills it for a valid fd.
    let mut t: libc::termios = unsafe { std::mem::zeroed() };
    // SAFETY: fd is open for the lifetime of `f`; `t` is a valid termios.
    let ok = unsafe {
        libc::tcgetattr(fd, &mut t) == 0
            && {
                libc::cfmakeraw(&mut t);
                libc::cfsetspeed(&mut t, speed) == 0
            }
            && libc::tcsetattr(fd, libc::TCSANOW, &t) == 0
    };
    if !ok {
        return Err(open_err(std::io::Error::last_os_error()));
    }
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::*;

    fn hb() -> Msg {
        Msg::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 19,
            mavtype: MavType::MAV_TYPE_SUBMARINE,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    }

    #[test]
    fn udpout_talks_to_udpin_and_udpin_answers_its_sender() {
        let mut server = Link::open(&"udpin:127.0.0.1:0".parse().unwrap(), 1, 1).unwrap();
        let port = server.local_addr().unwrap().port();
        let mut client = Link::open(
            &format!("udpout:127.0.0.1:{port}").parse().unwrap(),
            255,
            191,
        )
        .unwrap();
        assert!(!server.has_peer());
        assert!(!server.send(&hb()).unwrap());
        assert!(client.send(&hb()).unwrap());
        let (h, m) = server.recv(Duration::from_secs(2)).unwrap().unwrap();
        assert_eq!((h.system_id, h.component_id), (255, 191));
        assert_eq!(m, hb());
        assert!(server.send(&hb()).unwrap());
        let (h, _) = client.recv(Duration::from_secs(2)).unwrap().unwrap();
        assert_eq!(h.system_id, 1);
        assert!(client.recv(Duration::ZERO).unwrap().is_none());
    }

    #[test]
    fn a_missing_serial_device_is_named() {
        let e = Link::open(&"serial:/dev/does-not-exist:115200".parse().unwrap(), 1, 1)
            .err()
            .unwrap();
        assert!(e.to_string().contains("/dev/does-not-exist"), "{e}");
        let e = Link::open(&"serial:/dev/null:12345".parse().unwrap(), 1, 1)
            .err()
            .unwrap();
        assert!(e.to_string().contains("12345"), "{e}");
    }
}
