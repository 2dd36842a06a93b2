//! The vehicle's side of the tether: a thread that owns the Zenoh session.
//!
//! The recorder calls [`Uplink::offer`] with a message it has recorded (the
//! same JSON bytes, already decimated); `offer` is a `try_send` into a
//! bounded queue and never waits. The thread:
//! - reduces a sonar frame until it fits `frame_max_bytes`, compresses the
//!   rest where that pays;
//! - spends the byte budget: a message the bucket cannot pay for is dropped
//!   (counted) and gets no sequence number, except events and deadline
//!   misses, which always go;
//! - numbers what it sends in one stream and keeps the last `buffer_bytes`
//!   of it, so a topside that reports a gap (`_replay?from=a;to=b`) gets it
//!   again, paced by what the budget leaves; what is no longer kept is
//!   answered `_lost`;
//! - answers `_schema/<topic>` with the topic's schema, holds the vehicle's
//!   liveliness token, and reads the topsides' acknowledgements (`_ack`).
//!
//! [`Uplink::finish`] closes the queue; the thread sends what is left, then
//! waits up to `flush_timeout` for a topside to acknowledge the last message
//! (none that acknowledged anything and none attached: it does not wait) and
//! returns its [`UplinkReport`].

use crate::wire::{self, Budget, Header};
use crate::{unix_ns, zerr, Endpoints, TetherError};
use crossbeam_channel::{Receiver, Sender, TrySendError};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
pub use wire::Command;
use zenoh::Wait as _;

/// The uplink's settings (`[tether]`).
#[derive(Debug, Clone)]
pub struct UplinkOptions {
    /// The vehicle's name on the network.
    pub vehicle: String,
    /// The session's endpoints.
    pub endpoints: Endpoints,
    /// Bytes per second on the wire at most (payload and header).
    pub budget_bytes_per_s: f64,
    /// Bytes of sent messages kept for a topside's gaps.
    pub buffer_bytes: usize,
    /// Messages the recorder may queue before the newest is dropped.
    pub queue: usize,
    /// Wire bytes of one sonar frame at most (it is reduced until it fits).
    pub frame_max_bytes: usize,
    /// zstd level of the payloads.
    pub zstd_level: i32,
    /// How long [`Uplink::finish`] waits for the last acknowledgement.
    pub flush_timeout: Duration,
    /// Topics that always go, whatever the budget; the last quarter of the
    /// queue ([`reserved_slots`]) is kept for them, so frames and telemetry
    /// that fill the queue do not crowd out an event (guidance's answers
    /// to the operator among them); only a reserve full of them drops one.
    pub always: Vec<String>,
    /// The topic whose messages are sonar frames (`foxglove.RawImage`).
    pub frame_topic: String,
    /// Where an operator's commands go (the launcher, which publishes them
    /// to guidance); `None`: every command is refused.
    pub commands: Option<Sender<wire::Command>>,
    /// The topic of the events that carry guidance's answers.
    pub events_topic: String,
    /// `Some(d)`: when no topside has been attached for `d` (after one
    /// was), the uplink pauses the inspection itself (a `pause` from
    /// "tether lost") and resumes it when a topside is back (guidance
    /// refuses that resume without a valid track; the operator then
    /// resumes). `None`: the vehicle carries on.
    pub hold_on_loss_after: Option<Duration>,
}

/// The uplink's own commands (the hold on a lost tether) are numbered from
/// here (a topside's from 1; both below 2^53, as the answer's f64 carries them).
const INTERNAL_COMMAND_IDS: u64 = 1 << 50;

/// How often the uplink looks whether a topside is attached.
const LINK_CHECK: Duration = Duration::from_millis(500);

/// The tether's state as the hold on a lost tether sees it.
struct LinkWatch {
    attached: bool,
    /// A topside was attached at least once.
    ever: bool,
    /// Since when `attached` is what it is.
    since: Instant,
    checked: Instant,
    /// The uplink's pause waiting for guidance's answer.
    pause_id: Option<u64>,
    /// Guidance took the uplink's pause: resume when a topside is back.
    paused: bool,
    /// The pause of this outage was sent.
    held_this_outage: bool,
    next_id: u64,
}

/// Replay requests waiting at most (the oldest is dropped beyond).
const MAX_REPLAYS: usize = 8;

/// How often the uplink says how far its stream goes (`_head`), so that a
/// topside sees a gap at the end of the stream too.
const HEAD_PERIOD: Duration = Duration::from_millis(500);

/// How long a command waits for guidance's answer.
const COMMAND_TIMEOUT: Duration = Duration::from_secs(10);

/// One message from the recorder.
#[derive(Debug, Clone)]
pub struct Offer {
    /// Topic (the recording's channel without its `/`).
    pub topic: String,
    /// The schema's name (`netinspect.NetMeasurement`, `foxglove.RawImage`).
    pub schema_name: String,
    /// The channel's JSON schema, with the topic's first message (later
    /// ones: `None`).
    pub schema: Option<Vec<u8>>,
    /// The recording's JSON bytes.
    pub data: Vec<u8>,
    /// The recording's publish and log time.
    pub stamp_ns: u64,
    /// The recording's log time.
    pub log_ns: u64,
}

/// What the uplink did, for `tether.json`.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct UplinkReport {
    /// The vehicle's name.
    pub vehicle: String,
    /// Messages the recorder offered.
    pub offered: u64,
    /// Messages dropped because the queue was full (the thread was behind).
    pub dropped_queue: u64,
    /// Messages dropped because the budget could not pay for them.
    pub dropped_budget: u64,
    /// Sonar frames that did not fit `frame_max_bytes` even reduced by 8.
    pub dropped_frame_size: u64,
    /// Messages sent (each with a sequence number: 0 … sent − 1).
    pub sent: u64,
    /// Their bytes on the wire (payload and header).
    pub sent_bytes: u64,
    /// Of them, sonar frames, and those reduced to fit.
    pub frames_sent: u64,
    /// Frames sent reduced.
    pub frames_reduced: u64,
    /// Messages sent again for a topside's gap, and their bytes.
    pub replayed: u64,
    /// Their bytes on the wire.
    pub replayed_bytes: u64,
    /// Messages a topside asked for that were no longer kept.
    pub lost_answered: u64,
    /// Messages pushed out of the buffer by newer ones.
    pub evicted: u64,
    /// Sent while the budget was below zero (events, deadline misses).
    pub forced: u64,
    /// The highest acknowledgement (the next sequence number a topside
    /// waits for); `sent` when the topside has everything.
    pub acked: u64,
    /// Times the uplink paused the inspection because no topside was
    /// attached (`tether.on_loss = "hold"`), and resumed it on return.
    pub loss_holds: u64,
    /// Resumes sent when a topside came back.
    pub loss_resumes: u64,
    /// Seconds from the start to the end of the flush.
    pub wall_s: f64,
    /// Wire bytes per second over `wall_s` (sent and replayed).
    pub bytes_per_s: f64,
    /// The budget, for comparison.
    pub budget_bytes_per_s: f64,
}

/// Queue slots kept for the `always` topics, at most.
pub const RESERVED_SLOTS: usize = 64;

/// The slots of a queue of `queue` kept for the `always` topics: a
/// quarter, at least 1 and at most [`RESERVED_SLOTS`], never the whole
/// queue; none without such topics.
pub fn reserved_slots(queue: usize, any_always: bool) -> usize {
    if any_always {
        (queue / 4)
            .clamp(1, RESERVED_SLOTS)
            .min(queue.saturating_sub(1))
    } else {
        0
    }
}

/// Whether an offer may take one of `free` slots: an `always` topic any,
/// another only beyond the `reserved`.
pub fn may_queue(free: usize, reserved: usize, always: bool) -> bool {
    free > 0 && (always || free > reserved)
}

/// The running uplink.
pub struct Uplink {
    tx: Option<Sender<Offer>>,
    always: Vec<String>,
    /// Slots of the queue only the `always` topics may take.
    reserved: usize,
    thread: Option<JoinHandle<Result<UplinkReport, TetherError>>>,
    offered: u64,
    dropped_queue: u64,
}

impl Uplink {
    /// Opens the session, declares the token and queryables and starts the
    /// thread.
    pub fn start(opts: UplinkOptions) -> Result<Self, TetherError> {
        wire::check_vehicle(&opts.vehicle)?;
        let session = opts.endpoints.open()?;
        let (tx, rx) = crossbeam_channel::bounded(opts.queue.max(1));
        let always = opts.always.clone();
        let reserved = reserved_slots(opts.queue, !always.is_empty());
        let state = State::declare(session, opts)?;
        let thread = std::thread::Builder::new()
            .name("tether-uplink".into())
            .spawn(move || state.run(rx))
            .map_err(TetherError::Thread)?;
        Ok(Self {
            tx: Some(tx),
            always,
            reserved,
            thread: Some(thread),
            offered: 0,
            dropped_queue: 0,
        })
    }

    /// Hands a message to the thread; never waits (a full queue drops it,
    /// counted).
    /// Whether it was queued.
    pub fn offer(&mut self, o: Offer) -> bool {
        self.offered += 1;
        let room = |tx: &Sender<Offer>| {
            let free = tx.capacity().unwrap_or(usize::MAX).saturating_sub(tx.len());
            may_queue(free, self.reserved, self.always.contains(&o.topic))
        };
        let tx = self.tx.as_ref().filter(|tx| room(tx));
        let queued = tx.is_some_and(|tx| match tx.try_send(o) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => false,
        });
        if !queued {
            self.dropped_queue += 1;
        }
        queued
    }

    /// Closes the queue, lets the thread flush and returns its report.
    pub fn finish(mut self) -> Result<UplinkReport, TetherError> {
        self.tx = None;
        let Some(t) = self.thread.take() else {
            return Err(TetherError::Wire("uplink already finished".into()));
        };
        let mut r = t
            .join()
            .map_err(|_| TetherError::Wire("the uplink thread panicked".into()))??;
        r.offered = self.offered;
        r.dropped_queue = self.dropped_queue;
        Ok(r)
    }
}

impl Drop for Uplink {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// One sent message, kept for replays.
struct Kept {
    header: Header,
    key: String,
    payload: Arc<Vec<u8>>,
}

/// A topside's request for a range, served as the budget allows.
struct Replay {
    query: zenoh::query::Query,
    next: u64,
    to: u64,
}

/// What a queryable was asked.
enum Asked {
    Schema(zenoh::query::Query),
    Replay(zenoh::query::Query),
    Command(zenoh::query::Query),
}

/// The thread's state.
struct State {
    opts: UplinkOptions,
    session: zenoh::Session,
    _token: zenoh::liveliness::LivelinessToken,
    _queryables: Vec<zenoh::query::Queryable<()>>,
    _ack_sub: zenoh::pubsub::Subscriber<()>,
    asked: Receiver<Asked>,
    acked: Arc<AtomicU64>,
    publishers: HashMap<String, zenoh::pubsub::Publisher<'static>>,
    schemas: BTreeMap<String, (String, Vec<u8>)>,
    kept: VecDeque<Kept>,
    kept_bytes: usize,
    replays: VecDeque<Replay>,
    /// Commands handed on, waiting for guidance's answer: our id, the
    /// topside's, the query, the deadline.
    commands: Vec<(u64, u64, zenoh::query::Query, Instant)>,
    /// The next id of a topside's command on its way to guidance.
    next_command_id: u64,
    /// When `_head` was last put.
    head_at: Instant,
    /// Whether a topside is attached, as last looked at.
    link: LinkWatch,
    budget: Budget,
    report: UplinkReport,
    started: Instant,
    /// This run's stream ([`Header::stream`]).
    stream: u32,
}

impl State {
    fn declare(session: zenoh::Session, opts: UplinkOptions) -> Result<Self, TetherError> {
        let v = opts.vehicle.clone();
        let token = session
            .liveliness()
            .declare_token(wire::alive_key(&v))
            .wait()
            .map_err(zerr)?;
        let (atx, arx) = crossbeam_channel::bounded::<Asked>(256);
        let t1 = atx.clone();
        let schema_q = session
            .declare_queryable(wire::schemas_key(&v))
            .callback(move |q| {
                let _ = t1.try_send(Asked::Schema(q));
            })
            .wait()
            .map_err(zerr)?;
        let t2 = atx.clone();
        let replay_q = session
            .declare_queryable(wire::replay_key(&v))
            .callback(move |q| {
                let _ = t2.try_send(Asked::Replay(q));
            })
            .wait()
            .map_err(zerr)?;
        let command_q = session
            .declare_queryable(wire::command_key(&v))
            .callback(move |q| {
                let _ = atx.try_send(Asked::Command(q));
            })
            .wait()
            .map_err(zerr)?;
        let stream = ((unix_ns() / 1000) as u32) ^ std::process::id().rotate_left(16);
        let acked = Arc::new(AtomicU64::new(0));
        let a = acked.clone();
        let ack_sub = session
            .declare_subscriber(wire::ack_key(&v))
            .callback(move |s| {
                // Only this stream's (a topside may still hold an earlier
                // run of the same vehicle).
                if let Some((st, next)) = wire::decode_ack(&s.payload().to_bytes()) {
                    if st == stream {
                        a.fetch_max(next, Ordering::Relaxed);
                    }
                }
            })
            .wait()
            .map_err(zerr)?;
        let now = Instant::now();
        Ok(Self {
            budget: Budget::new(opts.budget_bytes_per_s, now),
            report: UplinkReport {
                vehicle: v,
                budget_bytes_per_s: opts.budget_bytes_per_s,
                ..Default::default()
            },
            opts,
            session,
            _token: token,
            _queryables: vec![schema_q, replay_q, command_q],
            _ack_sub: ack_sub,
            asked: arx,
            acked,
            publishers: HashMap::new(),
            schemas: BTreeMap::new(),
            kept: VecDeque::new(),
            kept_bytes: 0,
            replays: VecDeque::new(),
            commands: Vec::new(),
            next_command_id: 1,
            head_at: now,
            link: LinkWatch {
                attached: false,
                ever: false,
                since: now,
                checked: now,
                pause_id: None,
                paused: false,
                held_this_outage: false,
                next_id: INTERNAL_COMMAND_IDS,
            },
            started: now,
            stream,
        })
    }

    fn run(mut self, rx: Receiver<Offer>) -> Result<UplinkReport, TetherError> {
        loop {
            match rx.recv_timeout(Duration::from_millis(5)) {
                Ok(o) => self.send(o)?,
                Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
                Err(crossbeam_channel::RecvTimeoutError::Disconnected) => break,
            }
            self.serve()?;
        }
        // Flush: keep answering until a topside holds everything, or the
        // timeout (a topside that never attached is not waited for).
        let deadline = Instant::now() + self.opts.flush_timeout;
        while Instant::now() < deadline {
            let acked = self.acked.load(Ordering::Relaxed);
            if acked >= self.report.sent && self.replays.is_empty() {
                break;
            }
            if acked == 0 && self.report.sent > 0 && !self.topside_attached() {
                break;
            }
            self.serve()?;
            std::thread::sleep(Duration::from_millis(5));
        }
        self.report.acked = self.acked.load(Ordering::Relaxed);
        self.report.wall_s = self.started.elapsed().as_secs_f64();
        self.report.bytes_per_s = (self.report.sent_bytes + self.report.replayed_bytes) as f64
            / self.report.wall_s.max(1e-9);
        Ok(self.report)
    }

    /// Whether any topside subscribes to the vehicle's keys now.
    fn topside_attached(&self) -> bool {
        self.publishers
            .values()
            .any(|p| p.matching_status().wait().is_ok_and(|m| m.matching()))
    }

    /// The hold on a lost tether (`hold_on_loss_after`): a pause once no
    /// topside has been attached for that long, a resume when one is back.
    fn watch_link(&mut self, now: Instant) {
        let Some(after) = self.opts.hold_on_loss_after else {
            return;
        };
        if now.duration_since(self.link.checked) < LINK_CHECK {
            return;
        }
        self.link.checked = now;
        let attached = self.topside_attached();
        if attached != self.link.attached {
            self.link.attached = attached;
            self.link.since = now;
            self.link.ever |= attached;
            if attached {
                self.link.held_this_outage = false;
            }
        }
        let internal = |kind: &str, from: &str, link: &mut LinkWatch| {
            let id = link.next_id;
            link.next_id += 1;
            let c = wire::Command {
                id,
                kind: kind.into(),
                depths_m: Vec::new(),
                from: from.into(),
            };
            let sent = self
                .opts
                .commands
                .as_ref()
                .is_some_and(|tx| tx.try_send(c).is_ok());
            sent.then_some(id)
        };
        let lost_for = now.duration_since(self.link.since);
        if self.link.ever && !attached && lost_for >= after && !self.link.held_this_outage {
            // Once per outage: a pause guidance refused (the operator's
            // own pause, an abort) is not sent again.
            self.link.held_this_outage = true;
            tracing::warn!(
                "tether: no topside for {:.0} s: pausing the inspection",
                lost_for.as_secs_f64()
            );
            self.link.pause_id = internal("pause", "tether lost", &mut self.link);
            if self.link.pause_id.is_some() {
                self.report.loss_holds += 1;
            }
        } else if attached && self.link.paused {
            tracing::info!("tether: a topside is back: resuming the inspection");
            if internal("resume", "tether back", &mut self.link).is_some() {
                self.link.paused = false;
                self.report.loss_resumes += 1;
            }
        }
    }

    /// Answers a command's query.
    fn answer(&self, q: &zenoh::query::Query, id: u64, accepted: bool, text: String) {
        let a = wire::CommandAnswer {
            id,
            vehicle: self.opts.vehicle.clone(),
            accepted,
            text,
        };
        let body = serde_json::to_string(&a).unwrap_or_default();
        let _ = q.reply(wire::command_key(&self.opts.vehicle), body).wait();
    }

    /// A command from a topside: handed on, or refused at once.
    fn take_command(&mut self, q: zenoh::query::Query) {
        // Only a query on the command key itself: a wildcard that reaches
        // this queryable (`netinspect/<v>/*`) is not a command, whatever
        // its parameters (and an access control's deny on the key would
        // not cover it).
        if q.key_expr().as_str() != wire::command_key(&self.opts.vehicle) {
            tracing::warn!(key = %q.key_expr(), "tether: a query on a wildcard of the command key, not taken");
            return;
        }
        let c = match wire::Command::parse(q.parameters().as_str()) {
            Ok(c) => c,
            Err(e) => return self.answer(&q, 0, false, format!("refused: {e}")),
        };
        tracing::info!(
            id = c.id,
            kind = c.kind,
            from = c.from,
            "tether: operator command"
        );
        let Some(tx) = &self.opts.commands else {
            return self.answer(
                &q,
                c.id,
                false,
                "refused: this vehicle takes no commands".into(),
            );
        };
        // Numbered here for the hop to guidance: topsides number theirs
        // each from 1.
        let (theirs, ours) = (c.id, self.next_command_id);
        match tx.try_send(wire::Command { id: ours, ..c }) {
            Ok(()) => {
                self.next_command_id += 1;
                self.commands
                    .push((ours, theirs, q, Instant::now() + COMMAND_TIMEOUT))
            }
            Err(_) => self.answer(&q, theirs, false, "refused: commands are queued up".into()),
        }
    }

    /// Guidance's answer among the events (`operator`, value = the id).
    fn command_answered(&mut self, data: &[u8]) {
        let Ok(v) = serde_json::from_slice::<serde_json::Value>(data) else {
            return;
        };
        if v["code"] != "operator" {
            return;
        }
        let (Some(id), Some(text)) = (v["value"].as_f64(), v["text"].as_str()) else {
            return;
        };
        if self.link.pause_id == Some(id as u64) {
            self.link.pause_id = None;
            self.link.paused = text.starts_with("accepted");
            tracing::info!("tether: the hold on a lost tether: {text}");
        }
        if let Some(i) = self.commands.iter().position(|c| c.0 == id as u64) {
            let (_, theirs, q, _) = self.commands.remove(i);
            self.answer(&q, theirs, text.starts_with("accepted"), text.to_string());
        }
    }

    fn send(&mut self, o: Offer) -> Result<(), TetherError> {
        if o.topic == self.opts.events_topic
            && (!self.commands.is_empty() || self.link.pause_id.is_some())
        {
            self.command_answered(&o.data);
        }
        if let Some(s) = o.schema {
            self.schemas
                .insert(o.topic.clone(), (o.schema_name.clone(), s));
        }
        let now = Instant::now();
        let (payload, flags) = if o.topic == self.opts.frame_topic {
            match wire::fit_frame(&o.data, self.opts.frame_max_bytes, self.opts.zstd_level) {
                Ok(Some((p, f, k))) => {
                    self.report.frames_sent += 1;
                    if k > 1 {
                        self.report.frames_reduced += 1;
                    }
                    (p, f)
                }
                Ok(None) | Err(_) => {
                    self.report.dropped_frame_size += 1;
                    return Ok(());
                }
            }
        } else {
            wire::pack(&o.data, self.opts.zstd_level)
        };
        let wire_bytes = payload.len() + wire::HEADER_LEN;
        if self.opts.always.contains(&o.topic) {
            if self.budget.fill(now) * self.opts.budget_bytes_per_s < wire_bytes as f64 {
                self.report.forced += 1;
            }
            self.budget.force(wire_bytes, now);
        } else if !self.budget.take(wire_bytes, now) {
            self.report.dropped_budget += 1;
            return Ok(());
        }
        let header = Header {
            flags,
            stream: self.stream,
            seq: self.report.sent,
            stamp_ns: o.stamp_ns,
            log_ns: o.log_ns,
            sent_unix_ns: unix_ns(),
        };
        let key = wire::data_key(&self.opts.vehicle, &o.topic);
        let payload = Arc::new(payload);
        if !self.publishers.contains_key(&o.topic) {
            let p = self
                .session
                .declare_publisher(key.clone())
                .congestion_control(zenoh::qos::CongestionControl::Drop)
                .wait()
                .map_err(zerr)?;
            self.publishers.insert(o.topic.clone(), p);
        }
        if let Some(p) = self.publishers.get(&o.topic) {
            // A put that fails (no route now) is not an error: the topside
            // asks for it again by its sequence number.
            let _ = p
                .put(payload.as_slice().to_vec())
                .attachment(header.encode().to_vec())
                .wait();
        }
        self.report.sent += 1;
        self.report.sent_bytes += wire_bytes as u64;
        self.keep(Kept {
            header,
            key,
            payload,
        });
        Ok(())
    }

    fn keep(&mut self, k: Kept) {
        self.kept_bytes += k.payload.len() + wire::HEADER_LEN;
        self.kept.push_back(k);
        while self.kept_bytes > self.opts.buffer_bytes && self.kept.len() > 1 {
            if let Some(old) = self.kept.pop_front() {
                self.kept_bytes -= old.payload.len() + wire::HEADER_LEN;
                self.report.evicted += 1;
            }
        }
    }

    /// Answers the queryables; serves the replays the budget allows.
    fn serve(&mut self) -> Result<(), TetherError> {
        while let Ok(a) = self.asked.try_recv() {
            match a {
                Asked::Schema(q) => self.answer_schema(&q),
                Asked::Command(q) => self.take_command(q),
                Asked::Replay(q) => {
                    let p = q.parameters();
                    let num = |k: &str| p.get(k).and_then(|v| v.parse::<u64>().ok());
                    if let (Some(from), Some(to)) = (num("from"), num("to")) {
                        if from <= to {
                            // A request again for what a queued one covers
                            // (the topside asked again): the new one
                            // replaces it. At most MAX_REPLAYS wait.
                            self.replays.retain(|r| !(r.next >= from && r.to <= to));
                            if self.replays.len() >= MAX_REPLAYS {
                                self.replays.pop_front();
                            }
                            self.replays.push_back(Replay {
                                query: q,
                                next: from,
                                to,
                            });
                        }
                    }
                }
            }
        }
        let now = Instant::now();
        self.watch_link(now);
        while let Some(i) = self.commands.iter().position(|c| c.3 <= now) {
            let (_, theirs, q, _) = self.commands.remove(i);
            self.answer(&q, theirs, false, "no answer from guidance in 10 s".into());
        }
        // How far the stream goes: a gap at its end shows too.
        if now.duration_since(self.head_at) >= HEAD_PERIOD && self.report.sent > 0 {
            self.head_at = now;
            let _ = self
                .session
                .put(
                    wire::head_key(&self.opts.vehicle),
                    wire::encode_ack(self.stream, self.report.sent).to_vec(),
                )
                .congestion_control(zenoh::qos::CongestionControl::Drop)
                .wait();
        }
        // Replays take what the live stream leaves: only while the bucket
        // is at least half full.
        while let Some(r) = self.replays.front_mut() {
            let oldest = self.kept.front().map_or(self.report.sent, |k| k.header.seq);
            if r.next < oldest {
                let lost_to = r.to.min(oldest.saturating_sub(1));
                let mut b = Vec::with_capacity(20);
                b.extend_from_slice(&self.stream.to_le_bytes());
                b.extend_from_slice(&r.next.to_le_bytes());
                b.extend_from_slice(&lost_to.to_le_bytes());
                let _ = r
                    .query
                    .reply(format!("{}/{}/_lost", wire::ROOT, self.opts.vehicle), b)
                    .wait();
                self.report.lost_answered += lost_to + 1 - r.next;
                r.next = lost_to + 1;
            }
            if r.next > r.to || r.next >= self.report.sent {
                self.replays.pop_front();
                continue;
            }
            let now = Instant::now();
            if self.budget.fill(now) < 0.5 {
                break;
            }
            let k = &self.kept[(r.next - oldest) as usize];
            let n = k.payload.len() + wire::HEADER_LEN;
            self.budget.force(n, now);
            let _ = r
                .query
                .reply(k.key.clone(), k.payload.as_slice().to_vec())
                .attachment(k.header.encode().to_vec())
                .wait();
            self.report.replayed += 1;
            self.report.replayed_bytes += n as u64;
            r.next += 1;
        }
        Ok(())
    }

    fn answer_schema(&self, q: &zenoh::query::Query) {
        let ke = q.key_expr().clone();
        for (topic, (name, schema)) in &self.schemas {
            let key = wire::schema_key(&self.opts.vehicle, topic);
            let Ok(k) = zenoh::key_expr::KeyExpr::try_from(key.as_str()) else {
                continue;
            };
            if !ke.intersects(&k) {
                continue;
            }
            let body = serde_json::json!({"schema_name": name,
                "schema": String::from_utf8_lossy(schema)});
            let _ = q.reply(key, body.to_string()).wait();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_queue_keeps_a_reserve_for_the_topics_that_always_go() {
        assert_eq!(reserved_slots(1024, true), 64);
        assert_eq!(reserved_slots(40, true), 10);
        assert_eq!(reserved_slots(3, true), 1);
        assert_eq!(reserved_slots(1, true), 0, "never the whole queue");
        assert_eq!(reserved_slots(1024, false), 0);
        // A queue of 40 filled by telemetry: it stops with 10 slots free,
        // which events may still take, down to the last.
        let reserved = reserved_slots(40, true);
        let mut used = 0;
        while may_queue(40 - used, reserved, false) {
            used += 1;
        }
        assert_eq!(used, 30);
        while may_queue(40 - used, reserved, true) {
            used += 1;
        }
        assert_eq!(used, 40);
    }
}
