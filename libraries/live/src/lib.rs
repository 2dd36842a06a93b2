//! The live operator view (issue 18): a server of the Foxglove WebSocket
//! protocol v1 (subprotocol `foxglove.websocket.v1`) and, on the same port,
//! a small self-contained web page (`GET /`) that speaks the same protocol.
//!
//! The recorder is its only producer: it calls [`Server::channel`] once per
//! topic and [`Server::publish`] per message. `publish` never blocks on a
//! socket: each client has its own thread and a bounded queue that drops its
//! oldest message when the client reads slower than the stack publishes
//! (counted in [`Stats::dropped`]). Messages of channels nobody subscribed
//! to are not copied at all, and the caller can skip serialising them
//! ([`Server::subscribed`]).
//!
//! Protocol (<https://github.com/foxglove/ws-protocol>, docs/spec.md): on
//! connection the server sends `serverInfo` and `advertise` (every channel
//! known so far; later channels are advertised as they appear); a client
//! sends `subscribe` / `unsubscribe`; data goes as binary frames: opcode
//! `0x01`, subscription id (u32 LE), log time (u64 LE, ns), payload (the
//! channel's JSON message, the same bytes as in the MCAP recording).

mod client;
mod http;
pub mod probe;

use crossbeam_channel::{Receiver, Sender, TrySendError};
use std::collections::HashMap;
use std::net::{SocketAddr, TcpListener};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

/// The subprotocol of the Foxglove WebSocket protocol this server speaks.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The operator's web page of one vehicle, served at `GET /`.
pub const PAGE_HTML: &str = include_str!("page.html");

/// The topside's page of every vehicle (channels `/<vehicle>/<topic>`),
/// served at `GET /farm`, and at `GET /` when [`Options::farm`] is set.
pub const FARM_HTML: &str = include_str!("farm.html");

/// Errors of the live server.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The address could not be parsed or bound.
    #[error("live view: cannot listen on `{addr}`: {source} (live.bind is ADDR:PORT, e.g. 127.0.0.1:8765)")]
    Bind {
        /// The address asked for.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// A thread of the server could not be started.
    #[error("live view: cannot start a thread: {0}")]
    Thread(std::io::Error),
}

/// Options of the server.
#[derive(Debug, Clone)]
pub struct Options {
    /// `ADDR:PORT` to listen on (port 0: any free port, see [`Server::local_addr`]).
    pub bind: String,
    /// Clients served at once; more are answered 503.
    pub max_clients: usize,
    /// Messages queued per client before the oldest is dropped.
    pub client_queue: usize,
    /// Name in `serverInfo`.
    pub name: String,
    /// The topside's server: `GET /` serves the farm page ([`FARM_HTML`])
    /// instead of the vehicle's, and `POST /command?…` hands the query to
    /// [`Server::commands`] and answers what its reply says.
    pub farm: bool,
}

/// An operator's command posted to `POST /command?QUERY` (the topside):
/// the query string as posted, and where its answer (JSON) goes.
#[derive(Debug)]
pub struct CommandRequest {
    /// The request's query string (`vehicle=v1&kind=pause`).
    pub query: String,
    /// The answer, one JSON text.
    pub reply: Sender<String>,
}

/// Counters of the server.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Clients connected now.
    pub clients: usize,
    /// Data messages written to sockets.
    pub sent: u64,
    /// Data messages dropped (oldest first) for slow clients.
    pub dropped: u64,
}

/// One advertised channel.
#[derive(Debug)]
struct Channel {
    id: u32,
    topic: String,
    schema_name: String,
    /// The JSON schema as a string (schemaEncoding `jsonschema`).
    schema: String,
    /// Subscriptions to it, over all clients.
    subscribers: AtomicUsize,
}

impl Channel {
    fn advert(&self) -> serde_json::Value {
        serde_json::json!({
            "id": self.id, "topic": self.topic, "encoding": "json",
            "schemaName": self.schema_name, "schema": self.schema,
            "schemaEncoding": "jsonschema",
        })
    }
}

/// A message for one client.
#[derive(Debug, Clone)]
enum Out {
    /// A text (JSON) message of the protocol.
    Text(String),
    /// A data message of a channel.
    Data {
        channel: u32,
        log_ns: u64,
        payload: Arc<[u8]>,
    },
}

/// The server's side of one client.
#[derive(Debug)]
struct ClientSlot {
    /// Channel id → the client's subscription id.
    subs: Mutex<HashMap<u32, u32>>,
    /// Data queue (bounded; the receiver clone lets the producer drop the oldest).
    tx: Sender<Out>,
    rx: Receiver<Out>,
    /// Protocol messages (advertise): bounded, never dropped silently.
    ctrl_tx: Sender<Out>,
    ctrl_rx: Receiver<Out>,
    alive: AtomicBool,
}

#[derive(Debug)]
struct Shared {
    opts: Options,
    stop: AtomicBool,
    channels: Mutex<Vec<Arc<Channel>>>,
    by_topic: Mutex<HashMap<String, u32>>,
    clients: Mutex<Vec<Arc<ClientSlot>>>,
    sent: AtomicU64,
    dropped: AtomicU64,
    session: String,
    /// Posted commands (`farm` servers only).
    commands: (Sender<CommandRequest>, Receiver<CommandRequest>),
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A client thread that panicked cannot leave the maps half-written
    // (every critical section is one insert or remove): use them anyway.
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Shared {
    fn channel(&self, id: u32) -> Option<Arc<Channel>> {
        lock(&self.channels)
            .get((id as usize).wrapping_sub(1))
            .cloned()
    }

    fn server_info(&self) -> String {
        serde_json::json!({
            "op": "serverInfo", "name": self.opts.name, "capabilities": [],
            "supportedEncodings": [], "metadata": {}, "sessionId": self.session,
        })
        .to_string()
    }

    fn advertise_all(&self) -> String {
        let chans: Vec<_> = lock(&self.channels).iter().map(|c| c.advert()).collect();
        serde_json::json!({"op": "advertise", "channels": chans}).to_string()
    }
}

/// The live server. Dropping it stops the server and its client threads.
#[derive(Debug)]
pub struct Server {
    shared: Arc<Shared>,
    local: SocketAddr,
    accept: Option<JoinHandle<()>>,
}

impl Server {
    /// Binds `opts.bind` and starts serving.
    pub fn start(opts: Options) -> Result<Server, LiveError> {
        let listener = TcpListener::bind(&opts.bind).map_err(|source| LiveError::Bind {
            addr: opts.bind.clone(),
            source,
        })?;
        let local = listener.local_addr().map_err(|source| LiveError::Bind {
            addr: opts.bind.clone(),
            source,
        })?;
        listener
            .set_nonblocking(true)
            .map_err(|source| LiveError::Bind {
                addr: opts.bind.clone(),
                source,
            })?;
        let session = format!(
            "{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_millis())
        );
        let shared = Arc::new(Shared {
            opts,
            stop: AtomicBool::new(false),
            channels: Mutex::new(Vec::new()),
            by_topic: Mutex::new(HashMap::new()),
            clients: Mutex::new(Vec::new()),
            sent: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            session,
            commands: crossbeam_channel::bounded(16),
        });
        let s2 = Arc::clone(&shared);
        let accept = std::thread::Builder::new()
            .name("live-accept".into())
            .spawn(move || accept_loop(&listener, &s2))
            .map_err(LiveError::Thread)?;
        tracing::info!(
            "live view: ws://{local}/ (Foxglove WebSocket) and http://{local}/ (web page)"
        );
        Ok(Server {
            shared,
            local,
            accept: Some(accept),
        })
    }

    /// The operator's posted commands (a farm server's; others never get
    /// any).
    pub fn commands(&self) -> Receiver<CommandRequest> {
        self.shared.commands.1.clone()
    }

    /// The address the server listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// The channel of `topic` (created and advertised on first use); the
    /// schema is the JSON schema of its messages.
    pub fn channel(&self, topic: &str, schema_name: &str, schema: &serde_json::Value) -> u32 {
        if let Some(id) = lock(&self.shared.by_topic).get(topic) {
            return *id;
        }
        let ch = {
            let mut chans = lock(&self.shared.channels);
            let ch = Arc::new(Channel {
                id: chans.len() as u32 + 1,
                topic: topic.to_string(),
                schema_name: schema_name.to_string(),
                schema: schema.to_string(),
                subscribers: AtomicUsize::new(0),
            });
            chans.push(Arc::clone(&ch));
            lock(&self.shared.by_topic).insert(topic.to_string(), ch.id);
            ch
        };
        let advert = serde_json::json!({"op": "advertise", "channels": [ch.advert()]}).to_string();
        for c in lock(&self.shared.clients).iter() {
            // A client whose protocol queue is full is stuck: it is closed.
            if c.ctrl_tx.try_send(Out::Text(advert.clone())).is_err() {
                c.alive.store(false, Ordering::Relaxed);
            }
        }
        ch.id
    }

    /// True when some client subscribed to channel `id`.
    pub fn subscribed(&self, id: u32) -> bool {
        self.shared
            .channel(id)
            .is_some_and(|c| c.subscribers.load(Ordering::Relaxed) > 0)
    }

    /// Queues a message of channel `id` for every client subscribed to it.
    /// Never blocks: a full client queue drops its oldest message.
    pub fn publish(&self, id: u32, log_ns: u64, payload: &[u8]) {
        if !self.subscribed(id) {
            return;
        }
        let payload: Arc<[u8]> = Arc::from(payload);
        for c in lock(&self.shared.clients).iter() {
            if !lock(&c.subs).contains_key(&id) {
                continue;
            }
            let mut m = Out::Data {
                channel: id,
                log_ns,
                payload: Arc::clone(&payload),
            };
            loop {
                match c.tx.try_send(m) {
                    Ok(()) => break,
                    Err(TrySendError::Full(back)) => {
                        if c.rx.try_recv().is_ok() {
                            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                        }
                        m = back;
                    }
                    Err(TrySendError::Disconnected(_)) => break,
                }
            }
        }
    }

    /// Counters.
    pub fn stats(&self) -> Stats {
        Stats {
            clients: lock(&self.shared.clients).len(),
            sent: self.shared.sent.load(Ordering::Relaxed),
            dropped: self.shared.dropped.load(Ordering::Relaxed),
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.accept.take() {
            let _ = h.join();
        }
    }
}

/// Connections beyond the clients (page loads, handshakes) served at once.
const MAX_PENDING: usize = 8;

fn accept_loop(listener: &TcpListener, shared: &Arc<Shared>) {
    let mut threads: Vec<JoinHandle<()>> = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, peer)) => {
                threads.retain(|h| !h.is_finished());
                // Connections in progress (page loads, handshakes) are
                // bounded too: beyond the clients plus a few, refused.
                if threads.len() >= shared.opts.max_clients + MAX_PENDING {
                    let _ = stream.set_nonblocking(false);
                    http::refuse(stream, "503 Service Unavailable", "too many connections");
                    continue;
                }
                let s2 = Arc::clone(shared);
                match std::thread::Builder::new()
                    .name("live-client".into())
                    .spawn(move || client::serve(stream, peer, &s2))
                {
                    Ok(h) => threads.push(h),
                    Err(e) => tracing::warn!("live view: no thread for {peer}: {e}"),
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => {
                tracing::warn!("live view: accept failed: {e}");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        threads.retain(|h| !h.is_finished());
    }
    for h in threads {
        let _ = h.join();
    }
}

#[cfg(test)]
mod tests;
