//! Link endpoints in MAVProxy's and BlueOS's notation.

use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;
use std::str::FromStr;

/// One end of a MAVLink link.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// `udpin:HOST:PORT` (MAVProxy's `udp:` too): listen there, answer the
    /// last sender.
    UdpIn(SocketAddr),
    /// `udpout:HOST:PORT`: send there from an ephemeral port (the other side
    /// listens and answers).
    UdpOut(SocketAddr),
    /// `serial:DEVICE:BAUD` (`/dev/ttyACM0:115200`).
    Serial {
        /// The device.
        path: PathBuf,
        /// Baud rate.
        baud: u32,
    },
}

/// A bad endpoint string.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "endpoint `{given}`: {why} (expected udpin:HOST:PORT, udpout:HOST:PORT or serial:DEVICE:BAUD)"
)]
pub struct EndpointError {
    /// What was given.
    pub given: String,
    /// What is wrong with it.
    pub why: String,
}

fn addr(given: &str, hostport: &str) -> Result<SocketAddr, EndpointError> {
    let err = |why: String| EndpointError {
        given: given.to_string(),
        why,
    };
    hostport
        .to_socket_addrs()
        .map_err(|e| err(format!("address `{hostport}`: {e}")))?
        .next()
        .ok_or_else(|| err(format!("address `{hostport}` resolves to nothing")))
}

impl FromStr for Endpoint {
    type Err = EndpointError;

    fn from_str(s: &str) -> Result<Self, EndpointError> {
        let err = |why: &str| EndpointError {
            given: s.to_string(),
            why: why.to_string(),
        };
        let (kind, rest) = s.split_once(':').ok_or_else(|| err("no kind"))?;
        match kind {
            "udpin" | "udp" => Ok(Endpoint::UdpIn(addr(s, rest)?)),
            "udpout" => Ok(Endpoint::UdpOut(addr(s, rest)?)),
            "serial" => {
                let (path, baud) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| err("a serial endpoint needs DEVICE:BAUD"))?;
                let baud: u32 = baud
                    .parse()
                    .map_err(|_| err("the baud rate is not a number"))?;
                if path.is_empty() {
                    return Err(err("no device"));
                }
                Ok(Endpoint::Serial {
                    path: PathBuf::from(path),
                    baud,
                })
            }
            "tcp" | "tcpin" => Err(err("TCP endpoints are not supported; use udpin/udpout")),
            _ => Err(err("unknown kind")),
        }
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Endpoint::UdpIn(a) => write!(f, "udpin:{a}"),
            Endpoint::UdpOut(a) => write!(f, "udpout:{a}"),
            Endpoint::Serial { path, baud } => write!(f, "serial:{}:{baud}", path.display()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blueos_and_mavproxy_endpoints_parse() {
        assert_eq!(
            "udpin:0.0.0.0:14770".parse::<Endpoint>().unwrap(),
            Endpoint::UdpIn("0.0.0.0:14770".parse().unwrap())
        );
        assert_eq!(
            "udpout:127.0.0.1:14550".parse::<Endpoint>().unwrap(),
            Endpoint::UdpOut("127.0.0.1:14550".parse().unwrap())
        );
        assert_eq!(
            "serial:/dev/ttyACM0:115200".parse::<Endpoint>().unwrap(),
            Endpoint::Serial {
                path: "/dev/ttyACM0".into(),
                baud: 115200
            }
        );
        for bad in [
            "",
            "udpin",
            "udpin:nohost",
            "serial:/dev/x",
            "tcp:1.2.3.4:5",
            "x:1",
        ] {
            let e = bad.parse::<Endpoint>().unwrap_err();
            assert!(e.to_string().contains("expected udpin"), "{e}");
        }
    }
}
