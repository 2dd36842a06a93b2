//! The topside's side of the tether: every vehicle on the network, its own
//! recording of each, one live view of them all.
//!
//! Zenoh callbacks turn what arrives (the vehicles' messages, replies to
//! replays and schema queries, liveliness) into [`In`]s on one bounded
//! queue; one thread takes them in order. Per vehicle and uplink stream it
//! writes `<out>/<vehicle>/<stream>.mcap` (the vehicle's channels, with the
//! schemas the vehicle gives for them), tracks the sequence numbers, asks
//! the vehicle for every gap (`_replay?from=a;to=b`: again after
//! `replay_retry` while it stays open) and acknowledges, every
//! `ack_period`, the next number it waits for (`_ack`). A message the
//! vehicle no longer keeps is answered `_lost` and counted.

use crate::wire::{self, Header, Key};
use crate::{unix_ns, zerr, Endpoints, TetherError};
use crossbeam_channel::{Receiver, Sender};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use zenoh::Wait as _;

/// The topside's settings.
#[derive(Debug, Clone)]
pub struct TopsideOptions {
    /// The session's endpoints (the topside usually listens).
    pub endpoints: Endpoints,
    /// Folder of the recordings and `topside.json`.
    pub out: PathBuf,
    /// The live view (Foxglove WebSocket and page) of every vehicle; `None`
    /// = off.
    pub live: Option<netinspect_live::Options>,
    /// How often each vehicle is told what the topside holds.
    pub ack_period: Duration,
    /// How long an open gap waits before it is asked for again.
    pub replay_retry: Duration,
    /// Bytes one message may unpack to at most.
    pub max_message_bytes: usize,
    /// Messages queued from the network before the newest is dropped
    /// (a drop is a gap, asked for again).
    pub queue: usize,
}

impl Default for TopsideOptions {
    fn default() -> Self {
        Self {
            endpoints: Endpoints::default(),
            out: PathBuf::from("runs/topside"),
            live: None,
            ack_period: Duration::from_millis(200),
            replay_retry: Duration::from_secs(2),
            max_message_bytes: 16 << 20,
            queue: 4096,
        }
    }
}

/// What arrived.
#[derive(Debug)]
enum In {
    Data {
        vehicle: String,
        topic: String,
        header: Header,
        payload: Vec<u8>,
        recv_unix_ns: u64,
    },
    Alive {
        vehicle: String,
        up: bool,
    },
    Schema {
        vehicle: String,
        topic: String,
        name: String,
        schema: Vec<u8>,
    },
    Lost {
        vehicle: String,
        stream: u32,
        from: u64,
        to: u64,
    },
    /// How far a vehicle's stream goes (`_head`).
    Head {
        vehicle: String,
        stream: u32,
        sent: u64,
    },
    /// A message that did not read.
    Malformed,
}

/// Takes a received sample apart (`None`: not one of ours).
fn incoming(s: &zenoh::sample::Sample) -> Option<In> {
    let key = s.key_expr().as_str();
    match wire::parse_key(key)? {
        Key::Data { vehicle, topic } => {
            let Some(Ok(header)) = s.attachment().map(|a| Header::decode(&a.to_bytes())) else {
                return Some(In::Malformed);
            };
            Some(In::Data {
                vehicle: vehicle.into(),
                topic: topic.into(),
                header,
                payload: s.payload().to_bytes().into_owned(),
                recv_unix_ns: unix_ns(),
            })
        }
        Key::Control { vehicle, name } => {
            if name == "_lost" {
                let b = s.payload().to_bytes();
                if b.len() != 20 {
                    return Some(In::Malformed);
                }
                let u = |i: usize| {
                    let mut w = [0u8; 8];
                    w.copy_from_slice(&b[i..i + 8]);
                    u64::from_le_bytes(w)
                };
                return Some(In::Lost {
                    vehicle: vehicle.into(),
                    stream: u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                    from: u(4),
                    to: u(12),
                });
            }
            if name == "_head" {
                let (stream, sent) = wire::decode_ack(&s.payload().to_bytes())?;
                return Some(In::Head {
                    vehicle: vehicle.into(),
                    stream,
                    sent,
                });
            }
            let topic = name.strip_prefix("_schema/")?;
            let v: serde_json::Value = serde_json::from_slice(&s.payload().to_bytes()).ok()?;
            Some(In::Schema {
                vehicle: vehicle.into(),
                topic: topic.into(),
                name: v.get("schema_name")?.as_str()?.into(),
                schema: v.get("schema")?.as_str()?.as_bytes().to_vec(),
            })
        }
    }
}

/// Per vehicle, what the topside received (`topside.json`).
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct VehicleReport {
    /// The vehicle.
    pub vehicle: String,
    /// Its recordings (one per uplink stream), relative to the out folder.
    pub recordings: Vec<String>,
    /// Messages recorded (each sequence number once).
    pub recorded: u64,
    /// Of them, received again after a gap (replays).
    pub repaired: u64,
    /// Messages received twice (dropped).
    pub duplicates: u64,
    /// Messages the vehicle no longer had when asked.
    pub lost: u64,
    /// Gaps asked for (a retry counts again).
    pub replays_asked: u64,
    /// Messages per topic.
    pub per_topic: BTreeMap<String, u64>,
    /// Wire bytes received (payload and header).
    pub bytes: u64,
    /// Wire bytes per second between the first and the last message.
    pub bytes_per_s: f64,
    /// The next sequence number the topside waits for (its last
    /// acknowledgement) in the current stream.
    pub next_seq: u64,
    /// Times the vehicle's liveliness token appeared.
    pub attached: u64,
    /// Times it went away (a lost link or the end of the uplink).
    pub detached: u64,
    /// Measurement latency, vehicle send → topside receive (wall clocks;
    /// one host or synchronised clocks), ms: p50 and p99, in-order only
    /// (replays excluded).
    pub measurement_latency_ms_p50: f64,
    /// p99 of the same.
    pub measurement_latency_ms_p99: f64,
    /// Messages whose latency was measured.
    pub latency_samples: u64,
}

/// What the topside did.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct TopsideReport {
    /// Per vehicle, by name.
    pub vehicles: Vec<VehicleReport>,
    /// Messages dropped because the queue from the network was full.
    pub dropped_queue: u64,
    /// Messages that did not read (no or a bad header, a bad payload, a
    /// bad `_lost`).
    pub malformed: u64,
    /// Wall seconds it ran.
    pub wall_s: f64,
    /// Every operator's command sent and what the vehicle answered.
    pub commands: Vec<wire::CommandAnswer>,
}

/// One uplink stream of one vehicle being recorded.
struct Stream {
    id: u32,
    path: PathBuf,
    writer: ::mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<String, u16>,
    mcap_seq: u32,
    next: u64,
    above: BTreeSet<u64>,
    /// The last replay asked: when it was asked or last brought a
    /// message, and its range.
    asked: Option<(Instant, u64, u64)>,
    /// How far the vehicle said the stream went, one `_head` ago (the
    /// gap at the end of the stream is asked for up to there).
    head: u64,
    /// The last `_head`.
    head_now: u64,
}

/// A vehicle the topside knows.
struct Vehicle {
    name: String,
    streams_done: Vec<String>,
    /// The ids of the streams finished (a newer one began).
    done_streams: BTreeSet<u32>,
    cur: Option<Stream>,
    schemas: BTreeMap<String, (String, Vec<u8>)>,
    schema_asked: Option<Instant>,
    pending: Vec<(String, Header, Vec<u8>)>,
    live_ids: BTreeMap<String, u32>,
    /// Measurement latencies, µs (the first `LATENCY_KEPT`).
    latency_us: Vec<u64>,
    first_recv: Option<u64>,
    last_recv: u64,
    report: VehicleReport,
}

/// Messages asked for in one replay at most (about 1.2 MB: ten seconds of
/// the default budget).
const REPLAY_CHUNK: u64 = 1000;

/// Latencies kept per vehicle for the percentiles.
const LATENCY_KEPT: usize = 1 << 20;

/// Messages held for want of their schema, per vehicle, at most.
const PENDING_MAX: usize = 4096;

/// The topside's state and its thread's loop.
pub struct Topside {
    opts: TopsideOptions,
    session: zenoh::Session,
    tx: Sender<In>,
    rx: Receiver<In>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
    _alive: zenoh::pubsub::Subscriber<()>,
    vehicles: BTreeMap<String, Vehicle>,
    live: Option<netinspect_live::Server>,
    dropped: std::sync::Arc<std::sync::atomic::AtomicU64>,
    malformed: u64,
    started: Instant,
    /// Posted commands (from the live server's `POST /command`).
    command_rx: Option<Receiver<netinspect_live::CommandRequest>>,
    next_command_id: u64,
    /// Answers to log: filled by the queries' callbacks.
    answers_tx: Sender<wire::CommandAnswer>,
    answers_rx: Receiver<wire::CommandAnswer>,
    commands: Vec<wire::CommandAnswer>,
}

/// Answers a posted command once: with the vehicle's reply, or (when the
/// query ends without one) with a refusal that says so.
struct AnswerOnce {
    reply: Sender<String>,
    log: Sender<wire::CommandAnswer>,
    sent: std::sync::atomic::AtomicBool,
    id: u64,
    vehicle: String,
}

impl AnswerOnce {
    fn send(&self, a: wire::CommandAnswer) {
        if !self.sent.swap(true, std::sync::atomic::Ordering::SeqCst) {
            let _ = self
                .reply
                .try_send(serde_json::to_string(&a).unwrap_or_default());
            let _ = self.log.try_send(a);
        }
    }
}

impl Drop for AnswerOnce {
    fn drop(&mut self) {
        self.send(wire::CommandAnswer {
            id: self.id,
            vehicle: self.vehicle.clone(),
            accepted: false,
            text: "no answer: the vehicle is not on the tether, or takes no commands from this topside"
                .into(),
        });
    }
}

impl Topside {
    /// Opens the session, the subscribers and the live view.
    pub fn start(opts: TopsideOptions) -> Result<Self, TetherError> {
        std::fs::create_dir_all(&opts.out).map_err(|e| TetherError::Io {
            path: opts.out.display().to_string(),
            source: e,
        })?;
        let live = match &opts.live {
            Some(l) => Some(netinspect_live::Server::start(l.clone())?),
            None => None,
        };
        let session = opts.endpoints.open()?;
        let (tx, rx) = crossbeam_channel::bounded::<In>(opts.queue.max(16));
        let dropped = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let (t, d) = (tx.clone(), dropped.clone());
        let data = session
            .declare_subscriber(format!("{}/*/**", wire::ROOT))
            .callback(move |s| {
                if let Some(i @ (In::Data { .. } | In::Head { .. } | In::Malformed)) = incoming(&s)
                {
                    if t.try_send(i).is_err() {
                        d.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    }
                }
            })
            .wait()
            .map_err(zerr)?;
        let t = tx.clone();
        let alive = session
            .liveliness()
            .declare_subscriber(format!("{}/*/_alive", wire::ROOT))
            .history(true)
            .callback(move |s| {
                if let Some(Key::Control { vehicle, .. }) = wire::parse_key(s.key_expr().as_str()) {
                    let up = s.kind() == zenoh::sample::SampleKind::Put;
                    let _ = t.try_send(In::Alive {
                        vehicle: vehicle.into(),
                        up,
                    });
                }
            })
            .wait()
            .map_err(zerr)?;
        let command_rx = live.as_ref().map(|l| l.commands());
        let (answers_tx, answers_rx) = crossbeam_channel::bounded(256);
        Ok(Self {
            command_rx,
            next_command_id: 1,
            answers_tx,
            answers_rx,
            commands: Vec::new(),
            opts,
            session,
            tx,
            rx,
            _subs: vec![data],
            _alive: alive,
            vehicles: BTreeMap::new(),
            live,
            dropped,
            malformed: 0,
            started: Instant::now(),
        })
    }

    /// The live view's address, when it is on.
    pub fn live_addr(&self) -> Option<std::net::SocketAddr> {
        self.live.as_ref().map(|l| l.local_addr())
    }

    /// Takes what arrives until `stop()` says so; then finishes every
    /// recording and writes `topside.json`.
    pub fn run(mut self, stop: impl Fn() -> bool) -> Result<TopsideReport, TetherError> {
        let mut last_ack = Instant::now();
        let mut last_report = Instant::now();
        while !stop() {
            match self.rx.recv_timeout(Duration::from_millis(20)) {
                Ok(i) => self.take(i)?,
                Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
                Err(crossbeam_channel::RecvTimeoutError::Disconnected) => break,
            }
            self.send_commands();
            if last_ack.elapsed() >= self.opts.ack_period {
                last_ack = Instant::now();
                self.ack_and_repair();
            }
            if last_report.elapsed() >= Duration::from_secs(1) {
                last_report = Instant::now();
                self.write_report()?;
            }
        }
        // What is already queued is recorded too.
        while let Ok(i) = self.rx.try_recv() {
            self.take(i)?;
        }
        for v in self.vehicles.values_mut() {
            v.close_stream()?;
        }
        self.write_report()
    }

    /// Sends the posted commands to their vehicles; logs the answers.
    fn send_commands(&mut self) {
        while let Ok(a) = self.answers_rx.try_recv() {
            tracing::info!(
                vehicle = a.vehicle,
                id = a.id,
                accepted = a.accepted,
                "command: {}",
                a.text
            );
            self.commands.push(a);
        }
        let Some(rx) = &self.command_rx else {
            return;
        };
        while let Ok(req) = rx.try_recv() {
            let id = self.next_command_id;
            self.next_command_id += 1;
            let vehicle = req
                .query
                .split('&')
                .find_map(|kv| kv.strip_prefix("vehicle="))
                .unwrap_or("")
                .to_string();
            let once = std::sync::Arc::new(AnswerOnce {
                reply: req.reply,
                log: self.answers_tx.clone(),
                sent: std::sync::atomic::AtomicBool::new(false),
                id,
                vehicle: vehicle.clone(),
            });
            let refuse = |text: String| {
                once.send(wire::CommandAnswer {
                    id,
                    vehicle: vehicle.clone(),
                    accepted: false,
                    text,
                })
            };
            if let Err(e) = wire::check_vehicle(&vehicle) {
                refuse(format!("refused: {e}"));
                continue;
            }
            let c = match wire::Command::parse(&req.query) {
                Ok(c) => wire::Command {
                    id,
                    from: "topside".into(),
                    ..c
                },
                Err(e) => {
                    refuse(format!("refused: {e}"));
                    continue;
                }
            };
            tracing::info!(vehicle, id, kind = c.kind, "command sent");
            let o = once.clone();
            let sel = format!("{}?{}", wire::command_key(&vehicle), c.params());
            let sent = self
                .session
                .get(sel)
                .congestion_control(zenoh::qos::CongestionControl::Drop)
                .timeout(Duration::from_secs(15))
                .callback(move |r| {
                    let Ok(s) = r.result() else {
                        return;
                    };
                    if let Ok(a) =
                        serde_json::from_slice::<wire::CommandAnswer>(&s.payload().to_bytes())
                    {
                        o.send(a);
                    }
                })
                .wait();
            if let Err(e) = sent {
                refuse(format!("refused: {e}"));
            }
        }
    }

    fn write_report(&mut self) -> Result<TopsideReport, TetherError> {
        let r = TopsideReport {
            commands: self.commands.clone(),
            vehicles: self.vehicles.values().map(Vehicle::report).collect(),
            dropped_queue: self.dropped.load(std::sync::atomic::Ordering::Relaxed),
            malformed: self.malformed,
            wall_s: self.started.elapsed().as_secs_f64(),
        };
        let p = self.opts.out.join("topside.json");
        let text = serde_json::to_string_pretty(&r).unwrap_or_default();
        std::fs::write(&p, text).map_err(|e| TetherError::Io {
            path: p.display().to_string(),
            source: e,
        })?;
        Ok(r)
    }

    fn vehicle(&mut self, name: &str) -> &mut Vehicle {
        self.vehicles
            .entry(name.to_string())
            .or_insert_with(|| Vehicle::new(name))
    }

    fn take(&mut self, i: In) -> Result<(), TetherError> {
        match i {
            In::Alive { vehicle, up } => {
                let v = self.vehicle(&vehicle);
                if up {
                    v.report.attached += 1;
                    tracing::info!(vehicle, "vehicle attached");
                    // Its schemas, before its first message needs them.
                    v.schema_asked = None;
                    self.ask_schemas(&vehicle);
                } else {
                    v.report.detached += 1;
                    tracing::info!(vehicle, "vehicle detached");
                }
            }
            In::Schema {
                vehicle,
                topic,
                name,
                schema,
            } => {
                let v = self.vehicle(&vehicle);
                v.schemas.entry(topic).or_insert((name, schema));
                let pending = std::mem::take(&mut v.pending);
                for (topic, h, data) in pending {
                    self.record(&vehicle, &topic, h, data)?;
                }
            }
            In::Malformed => self.malformed += 1,
            In::Head {
                vehicle,
                stream,
                sent,
            } => {
                let v = self.vehicle(&vehicle);
                if let Some(s) = &mut v.cur {
                    if s.id == stream {
                        // One announcement late: what was sent half a
                        // second ago has had the time to arrive (a newer
                        // one may still be on its way behind the others).
                        s.head = s.head.max(s.head_now);
                        s.head_now = s.head_now.max(sent);
                    }
                }
                self.repair(&vehicle);
            }
            In::Lost {
                vehicle,
                stream,
                from,
                to,
            } => {
                let v = self.vehicle(&vehicle);
                if let Some(s) = &mut v.cur {
                    if s.id == stream && from <= s.next && to >= s.next {
                        v.report.lost += to + 1 - s.next;
                        s.next = to + 1;
                        s.settle();
                    }
                }
            }
            In::Data {
                vehicle,
                topic,
                header,
                payload,
                recv_unix_ns,
            } => {
                let data = match wire::unpack(&payload, header.flags, self.opts.max_message_bytes) {
                    Ok(d) => d,
                    Err(_) => {
                        self.malformed += 1;
                        return Ok(());
                    }
                };
                let out = self.opts.out.clone();
                let v = self.vehicle(&vehicle);
                // A new stream (the vehicle's uplink started again): the
                // current recording is finished, the new one begins.
                if v.done_streams.contains(&header.stream) {
                    // A late reply of a stream already finished.
                    v.report.duplicates += 1;
                    return Ok(());
                }
                if v.cur.as_ref().is_none_or(|s| s.id != header.stream) {
                    v.close_stream()?;
                    v.cur = Some(Stream::create(&out, &vehicle, header.stream)?);
                }
                let Some(s) = &mut v.cur else {
                    return Ok(());
                };
                if header.seq < s.next || s.above.contains(&header.seq) {
                    v.report.duplicates += 1;
                    return Ok(());
                }
                let in_order = s.above.last().is_none_or(|l| header.seq > *l);
                let filled_gap = !in_order;
                s.above.insert(header.seq);
                s.settle();
                let wire_bytes = payload.len() + wire::HEADER_LEN;
                v.report.bytes += wire_bytes as u64;
                v.first_recv.get_or_insert(recv_unix_ns);
                v.last_recv = v.last_recv.max(recv_unix_ns);
                if filled_gap {
                    v.report.repaired += 1;
                    // Progress of the request being served.
                    if let Some(a) = &mut s.asked {
                        a.0 = Instant::now();
                    }
                } else if topic == shared_topic::NET_MEASUREMENT {
                    let us = recv_unix_ns.saturating_sub(header.sent_unix_ns) / 1000;
                    if v.latency_us.len() < LATENCY_KEPT {
                        v.latency_us.push(us);
                    }
                }
                *v.report.per_topic.entry(topic.clone()).or_default() += 1;
                v.report.recorded += 1;
                self.record(&vehicle, &topic, header, data)?;
                // A gap now open is asked for at once.
                self.repair(&vehicle);
            }
        }
        Ok(())
    }

    /// Writes one message (or holds it until its schema is known).
    fn record(
        &mut self,
        vehicle: &str,
        topic: &str,
        h: Header,
        data: Vec<u8>,
    ) -> Result<(), TetherError> {
        let live = self.live.as_ref();
        let v = self
            .vehicles
            .entry(vehicle.to_string())
            .or_insert_with(|| Vehicle::new(vehicle));
        let Some((name, schema)) = v.schemas.get(topic).cloned() else {
            if v.pending.len() < PENDING_MAX {
                v.pending.push((topic.to_string(), h, data));
            }
            if v.schema_asked
                .is_none_or(|t| t.elapsed() >= Duration::from_secs(1))
            {
                self.ask_schemas(vehicle);
            }
            return Ok(());
        };
        let Some(s) = &mut v.cur else {
            return Ok(());
        };
        let cid = match s.channels.get(topic) {
            Some(c) => *c,
            None => {
                let path = s.path.display().to_string();
                let merr = |e: ::mcap::McapError| TetherError::Mcap {
                    path: path.clone(),
                    message: e.to_string(),
                };
                let sid = s
                    .writer
                    .add_schema(&name, "jsonschema", &schema)
                    .map_err(merr)?;
                let cid = s
                    .writer
                    .add_channel(sid, &format!("/{topic}"), "json", &BTreeMap::new())
                    .map_err(merr)?;
                s.channels.insert(topic.to_string(), cid);
                cid
            }
        };
        s.mcap_seq = s.mcap_seq.wrapping_add(1);
        s.writer
            .write_to_known_channel(
                &::mcap::records::MessageHeader {
                    channel_id: cid,
                    sequence: s.mcap_seq,
                    log_time: h.log_ns,
                    publish_time: h.stamp_ns,
                },
                &data,
            )
            .map_err(|e| TetherError::Mcap {
                path: s.path.display().to_string(),
                message: e.to_string(),
            })?;
        if let Some(server) = live {
            let id = *v.live_ids.entry(topic.to_string()).or_insert_with(|| {
                let schema = serde_json::from_slice(&schema).unwrap_or(serde_json::Value::Null);
                server.channel(&format!("/{vehicle}/{topic}"), &name, &schema)
            });
            server.publish(id, h.log_ns, &data);
        }
        Ok(())
    }

    fn ask_schemas(&mut self, vehicle: &str) {
        let t = self.tx.clone();
        let key = wire::schemas_key(vehicle);
        let _ = self
            .session
            .get(key)
            .congestion_control(zenoh::qos::CongestionControl::Drop)
            .consolidation(zenoh::query::ConsolidationMode::None)
            .timeout(Duration::from_secs(10))
            .callback(move |r| {
                if let Ok(s) = r.result() {
                    if let Some(i @ In::Schema { .. }) = incoming(s) {
                        let _ = t.try_send(i);
                    }
                }
            })
            .wait();
        self.vehicle(vehicle).schema_asked = Some(Instant::now());
    }

    /// Asks the vehicle for its stream's first open gap, unless that was
    /// asked for less than `replay_retry` ago.
    fn repair(&mut self, vehicle: &str) {
        let retry = self.opts.replay_retry;
        let v = self.vehicle(vehicle);
        let Some(s) = &mut v.cur else {
            return;
        };
        // The first gap: up to the first message held beyond it, or (none
        // held) up to the end of the stream the vehicle announced.
        let end = match s.above.first() {
            Some(&a) => a,
            None if s.head > s.next => s.head,
            None => {
                s.asked = None;
                return;
            }
        };
        // In pieces the vehicle serves well within the query's timeout.
        let (from, to) = (s.next, (end - 1).min(s.next + REPLAY_CHUNK - 1));
        // A request whose range reaches this gap and whose replies still
        // arrive (the last less than `replay_retry` ago) is being served:
        // it is not asked again.
        if s.asked
            .is_some_and(|(t, a, b)| a <= from && b >= from && t.elapsed() < retry)
        {
            return;
        }
        s.asked = Some((Instant::now(), from, to));
        v.report.replays_asked += 1;
        let (t, d) = (self.tx.clone(), self.dropped.clone());
        let sel = format!("{}?from={from};to={to}", wire::replay_key(vehicle));
        let _ = self
            .session
            .get(sel)
            .accept_replies(zenoh::query::ReplyKeyExpr::Any)
            // The replies come with the query's QoS: never block on a
            // stalled link.
            .congestion_control(zenoh::qos::CongestionControl::Drop)
            // Every reply: the default consolidation keeps one per key
            // (the replies of a range share a few topics' keys).
            .consolidation(zenoh::query::ConsolidationMode::None)
            .timeout(Duration::from_secs(30))
            .callback(move |r| {
                if let Ok(s) = r.result() {
                    if let Some(i) = incoming(s) {
                        if t.try_send(i).is_err() {
                            d.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        }
                    }
                }
            })
            .wait();
    }

    /// Tells every vehicle what the topside holds; asks again for gaps
    /// still open.
    fn ack_and_repair(&mut self) {
        let names: Vec<String> = self.vehicles.keys().cloned().collect();
        for n in names {
            self.repair(&n);
            if let Some(s) = &self.vehicles[&n].cur {
                let _ = self
                    .session
                    .put(wire::ack_key(&n), wire::encode_ack(s.id, s.next).to_vec())
                    .wait();
            }
        }
    }
}

/// The topic names the topside treats apart.
mod shared_topic {
    /// Measurements: their latency is measured.
    pub const NET_MEASUREMENT: &str = "detector/measurement";
}

impl Stream {
    fn create(out: &Path, vehicle: &str, id: u32) -> Result<Self, TetherError> {
        let dir = out.join(vehicle);
        std::fs::create_dir_all(&dir).map_err(|e| TetherError::Io {
            path: dir.display().to_string(),
            source: e,
        })?;
        // A topside started again over the same folder keeps what the
        // previous one wrote: the next free name.
        let mut path = dir.join(format!("{id:08x}.mcap"));
        let mut n = 1;
        while path.exists() {
            path = dir.join(format!("{id:08x}-{n}.mcap"));
            n += 1;
        }
        let f = File::create(&path).map_err(|e| TetherError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        let writer = ::mcap::WriteOptions::new()
            .compression(Some(::mcap::Compression::Zstd))
            .compression_level(1)
            .compression_threads(0)
            .profile("")
            .create(BufWriter::new(f))
            .map_err(|e| TetherError::Mcap {
                path: path.display().to_string(),
                message: e.to_string(),
            })?;
        Ok(Self {
            id,
            path,
            writer,
            channels: BTreeMap::new(),
            mcap_seq: 0,
            next: 0,
            above: BTreeSet::new(),
            asked: None,
            head: 0,
            head_now: 0,
        })
    }

    /// Moves `next` past what is held in order.
    fn settle(&mut self) {
        while let Some(&f) = self.above.first() {
            if f < self.next {
                self.above.pop_first();
            } else if f == self.next {
                self.above.pop_first();
                self.next += 1;
            } else {
                break;
            }
        }
    }
}

impl Vehicle {
    fn new(name: &str) -> Self {
        Self {
            name: name.to_string(),
            streams_done: Vec::new(),
            done_streams: BTreeSet::new(),
            cur: None,
            schemas: BTreeMap::new(),
            schema_asked: None,
            pending: Vec::new(),
            live_ids: BTreeMap::new(),
            latency_us: Vec::new(),
            first_recv: None,
            last_recv: 0,
            report: VehicleReport {
                vehicle: name.to_string(),
                ..Default::default()
            },
        }
    }

    fn close_stream(&mut self) -> Result<(), TetherError> {
        if let Some(mut s) = self.cur.take() {
            self.done_streams.insert(s.id);
            s.writer.finish().map_err(|e| TetherError::Mcap {
                path: s.path.display().to_string(),
                message: e.to_string(),
            })?;
            self.report.next_seq = s.next;
            if let Some(n) = s.path.file_name() {
                self.streams_done
                    .push(format!("{}/{}", self.name, n.to_string_lossy()));
            }
        }
        Ok(())
    }

    fn report(&self) -> VehicleReport {
        let mut r = self.report.clone();
        r.recordings = self.streams_done.clone();
        if let Some(s) = &self.cur {
            r.next_seq = s.next;
            if let Some(n) = s.path.file_name() {
                r.recordings
                    .push(format!("{}/{}", self.name, n.to_string_lossy()));
            }
        }
        let span_s = self
            .first_recv
            .map_or(0.0, |f| (self.last_recv.saturating_sub(f)) as f64 * 1e-9);
        r.bytes_per_s = if span_s > 0.0 {
            r.bytes as f64 / span_s
        } else {
            0.0
        };
        r.latency_samples = self.latency_us.len() as u64;
        let mut l = self.latency_us.clone();
        l.sort_unstable();
        let q = |p: f64| l[((l.len() - 1) as f64 * p).round() as usize] as f64 / 1000.0;
        if !l.is_empty() {
            r.measurement_latency_ms_p50 = q(0.5);
            r.measurement_latency_ms_p99 = q(0.99);
        }
        r
    }
}
