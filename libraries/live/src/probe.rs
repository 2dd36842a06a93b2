//! A minimal client of the Foxglove WebSocket protocol: what the tests use
//! to check a live server, and a way to check a tether link by hand.

use crate::SUBPROTOCOL;
use std::collections::HashMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::client::ClientRequestBuilder;
use tungstenite::{Message, WebSocket};

/// Errors of the probe.
#[derive(Debug, thiserror::Error)]
pub enum ProbeError {
    /// TCP connection failed.
    #[error("cannot connect to {addr}: {source}")]
    Connect {
        /// Address.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// The WebSocket handshake failed.
    #[error("WebSocket handshake with {addr} failed: {why}")]
    Handshake {
        /// Address.
        addr: String,
        /// Why.
        why: String,
    },
    /// The server did not select `foxglove.websocket.v1`.
    #[error("the server did not select the subprotocol {SUBPROTOCOL}")]
    Subprotocol,
    /// The connection broke.
    #[error("connection: {0}")]
    Socket(#[from] tungstenite::Error),
    /// A message of the server was not what the protocol says.
    #[error("protocol: {0}")]
    Protocol(String),
}

/// An advertised channel, as the client sees it.
#[derive(Debug, Clone)]
pub struct ChannelInfo {
    /// Channel id.
    pub id: u32,
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema_name: String,
    /// Message encoding.
    pub encoding: String,
    /// The schema text.
    pub schema: String,
}

/// A data message received.
#[derive(Debug, Clone)]
pub struct Received {
    /// Topic of the subscription.
    pub topic: String,
    /// Log time, ns.
    pub log_ns: u64,
    /// The payload (JSON).
    pub payload: Vec<u8>,
}

/// A connected client.
#[derive(Debug)]
pub struct Probe {
    ws: WebSocket<TcpStream>,
    /// The `serverInfo` message.
    pub server_info: serde_json::Value,
    /// Channels advertised so far, by topic.
    pub channels: HashMap<String, ChannelInfo>,
    /// Subscription id → topic.
    subs: HashMap<u32, String>,
    next_sub: u32,
    /// `status` messages received.
    pub statuses: Vec<serde_json::Value>,
}

impl Probe {
    /// Connects to `host:port` and reads the greeting (serverInfo, advertise).
    pub fn connect(addr: &str) -> Result<Probe, ProbeError> {
        let stream = TcpStream::connect(addr).map_err(|source| ProbeError::Connect {
            addr: addr.into(),
            source,
        })?;
        let uri: tungstenite::http::Uri =
            format!("ws://{addr}/")
                .parse()
                .map_err(
                    |e: tungstenite::http::uri::InvalidUri| ProbeError::Handshake {
                        addr: addr.into(),
                        why: e.to_string(),
                    },
                )?;
        let req = ClientRequestBuilder::new(uri).with_sub_protocol(SUBPROTOCOL);
        let (ws, resp) = tungstenite::client(req, stream).map_err(|e| ProbeError::Handshake {
            addr: addr.into(),
            why: e.to_string(),
        })?;
        let chosen = resp
            .headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok());
        if chosen != Some(SUBPROTOCOL) {
            return Err(ProbeError::Subprotocol);
        }
        let mut p = Probe {
            ws,
            server_info: serde_json::Value::Null,
            channels: HashMap::new(),
            subs: HashMap::new(),
            next_sub: 0,
            statuses: Vec::new(),
        };
        p.ws.get_mut()
            .set_read_timeout(Some(Duration::from_millis(50)))
            .map_err(tungstenite::Error::Io)?;
        let start = Instant::now();
        while p.server_info.is_null() && start.elapsed() < Duration::from_secs(5) {
            p.poll()?;
        }
        if p.server_info.is_null() {
            return Err(ProbeError::Protocol("no serverInfo within 5 s".into()));
        }
        Ok(p)
    }

    /// Reads one message (waits up to 50 ms); data messages are returned.
    pub fn poll(&mut self) -> Result<Option<Received>, ProbeError> {
        let m = match self.ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return Ok(None)
            }
            Err(e) => return Err(e.into()),
        };
        match m {
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str())
                    .map_err(|e| ProbeError::Protocol(format!("text message not JSON: {e}")))?;
                match v["op"].as_str() {
                    Some("serverInfo") => self.server_info = v,
                    Some("advertise") => {
                        for c in v["channels"].as_array().into_iter().flatten() {
                            let info = ChannelInfo {
                                id: c["id"].as_u64().ok_or_else(|| {
                                    ProbeError::Protocol(format!("channel without id: {c}"))
                                })? as u32,
                                topic: c["topic"].as_str().unwrap_or_default().into(),
                                schema_name: c["schemaName"].as_str().unwrap_or_default().into(),
                                encoding: c["encoding"].as_str().unwrap_or_default().into(),
                                schema: c["schema"].as_str().unwrap_or_default().into(),
                            };
                            self.channels.insert(info.topic.clone(), info);
                        }
                    }
                    Some("status") => self.statuses.push(v),
                    _ => {}
                }
                Ok(None)
            }
            Message::Binary(b) => {
                if b.len() < 13 || b[0] != 0x01 {
                    return Err(ProbeError::Protocol(format!(
                        "binary message of {} bytes, opcode {:?}",
                        b.len(),
                        b.first()
                    )));
                }
                let sub = u32::from_le_bytes([b[1], b[2], b[3], b[4]]);
                let mut t = [0u8; 8];
                t.copy_from_slice(&b[5..13]);
                let topic = self.subs.get(&sub).cloned().ok_or_else(|| {
                    ProbeError::Protocol(format!("data of unknown subscription {sub}"))
                })?;
                Ok(Some(Received {
                    topic,
                    log_ns: u64::from_le_bytes(t),
                    payload: b[13..].to_vec(),
                }))
            }
            _ => Ok(None),
        }
    }

    /// Subscribes to `topics` (those advertised); returns the topics subscribed.
    pub fn subscribe(&mut self, topics: &[&str]) -> Result<Vec<String>, ProbeError> {
        let mut list = Vec::new();
        let mut done = Vec::new();
        for t in topics {
            if let Some(c) = self.channels.get(*t) {
                self.next_sub += 1;
                self.subs.insert(self.next_sub, c.topic.clone());
                list.push(serde_json::json!({"id": self.next_sub, "channelId": c.id}));
                done.push(c.topic.clone());
            }
        }
        let req = serde_json::json!({"op": "subscribe", "subscriptions": list});
        self.ws.send(Message::text(req.to_string()))?;
        Ok(done)
    }

    /// Sends a text message as it is (e.g. a request of the protocol).
    pub fn send_text(&mut self, text: &str) -> Result<(), ProbeError> {
        self.ws.send(Message::text(text.to_string()))?;
        Ok(())
    }

    /// Unsubscribes from everything.
    pub fn unsubscribe_all(&mut self) -> Result<(), ProbeError> {
        let ids: Vec<u32> = self.subs.keys().copied().collect();
        let req = serde_json::json!({"op": "unsubscribe", "subscriptionIds": ids});
        self.ws.send(Message::text(req.to_string()))?;
        Ok(())
    }

    /// Reads until `until` returns true or `timeout` passes; data messages go to `on_data`.
    pub fn run_for(
        &mut self,
        timeout: Duration,
        mut on_data: impl FnMut(&Received),
        mut until: impl FnMut(&Probe) -> bool,
    ) -> Result<(), ProbeError> {
        let start = Instant::now();
        while start.elapsed() < timeout && !until(self) {
            if let Some(r) = self.poll()? {
                on_data(&r);
            }
        }
        Ok(())
    }
}
