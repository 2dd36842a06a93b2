//! Publishers and subscribers paired with an event service, with deliberate
//! sizing per topic.
//!
//! Every publish is `send` + `notify`; a subscriber that a process blocks on
//! (or attaches to a WaitSet) makes its listener at the first wait, one that
//! is only drained has none. Nothing busy-polls.

use crate::error::{ipc_err, ipc_err_on, RuntimeError};
use crate::mem::{self, MemBus};
use crate::run::{RunContext, Transport};
use crate::time::{mono_ns, Mode};
use core::fmt::Debug;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use shared_types::{topic, Header, ProcessId};
use shared_types::{DeadlineMiss, ForceCommand, GroundTruth, Health, MissionEvent, NavState};
use shared_types::{NetMeasurement, OperatorCommand, References, SonarFrame, Tick, TickAck};
use std::sync::Arc;
use std::time::Duration;

/// Access to the common header of every message.
pub trait Message: Debug + ZeroCopySend + Send + Sync + 'static {
    /// The header.
    fn header(&self) -> &Header;
    /// The header, mutable.
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! message {
    ($($t:ty),*) => {$(
        impl Message for $t {
            fn header(&self) -> &Header { &self.header }
            fn header_mut(&mut self) -> &mut Header { &mut self.header }
        }
    )*};
}
message!(
    Tick,
    TickAck,
    NavState,
    GroundTruth,
    ForceCommand,
    References,
    NetMeasurement,
    SonarFrame,
    Health,
    DeadlineMiss,
    MissionEvent,
    OperatorCommand
);

/// Sizing of one service.
#[derive(Debug, Clone, Copy)]
pub struct Qos {
    /// Publishers (a restarted process needs a free slot while its dead
    /// predecessor is being cleaned, so there is headroom).
    pub max_publishers: usize,
    /// Subscribers: the consumers, the recorder, a latency tool, a spare.
    pub max_subscribers: usize,
    /// Samples queued per subscriber between two drains.
    pub buffer: usize,
    /// Late joiners get this many past samples.
    pub history: usize,
    /// Samples a subscriber may hold at once.
    pub borrowed: usize,
    /// Samples a publisher may loan at once.
    pub loans: usize,
}

/// Sizing per topic. In lockstep every consumer drains its queues at every
/// barrier (0.1 s), so `buffer` covers one barrier's worth with margin.
pub fn qos(topic: &str) -> Qos {
    let small = Qos {
        max_publishers: 4,
        max_subscribers: 8,
        buffer: 16,
        history: 1,
        borrowed: 2,
        loans: 2,
    };
    match topic {
        topic::TICK => Qos {
            max_publishers: 2,
            history: 0,
            buffer: 8,
            ..small
        },
        // History 1: a plant that subscribes after a participant announced
        // itself still gets the READY answer.
        topic::TICK_ACK => Qos {
            max_publishers: 16,
            // plant, the launcher (waits for a restarted process), a spare.
            max_subscribers: 3,
            buffer: 64,
            history: 1,
            ..small
        },
        // 100 Hz: 10 samples per barrier.
        topic::GROUND_TRUTH => Qos {
            buffer: 64,
            ..small
        },
        // 306 KB each: detector + recorder + one spare (latency tool or an
        // external consumer). Preallocated per publisher:
        // 3 × (2 + 2) + 0 + 1 = 13 frames ≈ 4 MB.
        topic::SONAR_FRAME => Qos {
            max_publishers: 3,
            max_subscribers: 3,
            buffer: 2,
            history: 0,
            borrowed: 2,
            loans: 1,
        },
        topic::HEALTH | topic::DEADLINE_MISS | topic::EVENTS => Qos {
            max_publishers: 16,
            max_subscribers: 4,
            buffer: 128,
            history: 0,
            ..small
        },
        // No history: a restarted guidance must not take an old command again.
        topic::OPERATOR_COMMAND => Qos {
            history: 0,
            ..small
        },
        _ => small,
    }
}

fn event_service(
    node: &iceoryx2::node::Node<ipc::Service>,
    ctx: &RunContext,
    topic: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, RuntimeError> {
    let name = ServiceName::new(&format!("{}.event", ctx.service_name(topic)))
        .map_err(ipc_err("service name"))?;
    node.service_builder(&name)
        .event()
        .max_listeners(16)
        .max_notifiers(24)
        .max_nodes(40)
        .open_or_create()
        .map_err(ipc_err(format!("event service {topic}")))
}

fn pubsub_service<T: Message>(
    node: &iceoryx2::node::Node<ipc::Service>,
    ctx: &RunContext,
    topic: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    RuntimeError,
> {
    let q = qos(topic);
    let name = ServiceName::new(&ctx.service_name(topic)).map_err(ipc_err("service name"))?;
    node.service_builder(&name)
        .publish_subscribe::<T>()
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .subscriber_max_buffer_size(q.buffer)
        .subscriber_max_borrowed_samples(q.borrowed)
        .history_size(q.history)
        .max_nodes(40)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(ipc_err(format!("publish-subscribe service {topic}")))
}

/// Where a publisher sends.
// The shared-memory variant is the one every process uses; boxing it would
// add an indirection to every publish for the sake of unit tests.
#[allow(clippy::large_enum_variant)]
enum PubBackend<T: Message> {
    /// iceoryx2 shared memory, with the notifier of the paired event service.
    Shm {
        publisher: Publisher<ipc::Service, T, ()>,
        notifier: Notifier<ipc::Service>,
    },
    /// The in-memory bus of a unit test.
    Mem(MemBus),
}

/// An extra listener on a topic's event service (to attach to a WaitSet
/// while the subscriber itself is owned elsewhere). Shared memory only.
pub fn listener(ctx: &RunContext, topic: &str) -> Result<Listener<ipc::Service>, RuntimeError> {
    event_service(ctx.shm_node()?, ctx, topic)?
        .listener_builder()
        .create()
        .map_err(ipc_err(format!("listener {topic}")))
}

/// A publisher with its notifier.
pub struct Pub<T: Message> {
    backend: PubBackend<T>,
    seq: u64,
    source: u32,
    pid: u32,
    topic: String,
    /// Injected faults: windows [start, end) of dropped messages (run clock).
    drops: Vec<(u64, u64)>,
    /// Injected faults: corrupt the first message at or after each time.
    corrupt_at: Vec<u64>,
    dropped: u64,
}

impl<T: Message> Pub<T> {
    /// Opens (or creates) the topic's services and a publisher on them.
    pub fn open(ctx: &RunContext, topic: &str, source: ProcessId) -> Result<Self, RuntimeError> {
        let backend = match ctx.transport() {
            Transport::Shm(node) => {
                let q = qos(topic);
                let svc = pubsub_service::<T>(node, ctx, topic)?;
                let publisher = svc
                    .publisher_builder()
                    .max_loaned_samples(q.loans)
                    .create()
                    .map_err(ipc_err(format!("publisher {topic}")))?;
                let notifier = event_service(node, ctx, topic)?
                    .notifier_builder()
                    .create()
                    .map_err(ipc_err(format!("notifier {topic}")))?;
                PubBackend::Shm {
                    publisher,
                    notifier,
                }
            }
            Transport::Mem(bus) => PubBackend::Mem(bus.clone()),
        };
        Ok(Self {
            backend,
            seq: 0,
            source: source as u32,
            pid: ctx.pid,
            topic: topic.to_string(),
            drops: ctx
                .faults
                .drops
                .iter()
                .filter(|(t, _, _)| t == topic)
                .map(|(_, a, b)| (*a, *b))
                .collect(),
            corrupt_at: ctx
                .faults
                .corrupt
                .iter()
                .filter(|(t, _)| t == topic)
                .map(|(_, a)| *a)
                .collect(),
            dropped: 0,
        })
    }

    /// An injected `drop` fault covers `publish_ns`: the message is not sent.
    fn dropped_at(&mut self, publish_ns: u64) -> bool {
        let d = self
            .drops
            .iter()
            .any(|(a, b)| publish_ns >= *a && publish_ns < *b);
        if d {
            self.dropped += 1;
        }
        d
    }

    /// An injected `corrupt` fault is due at `publish_ns` (once each).
    fn corrupt_due(&mut self, publish_ns: u64) -> bool {
        match self.corrupt_at.iter().position(|a| publish_ns >= *a) {
            Some(i) => {
                self.corrupt_at.remove(i);
                true
            }
            None => false,
        }
    }

    /// Messages not sent because of an injected `drop` fault.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    fn stamp(&mut self, h: &mut Header, stamp_ns: u64, publish_ns: u64) {
        h.seq = self.seq;
        h.stamp_ns = stamp_ns;
        h.publish_ns = publish_ns;
        h.source = self.source;
        h.pid = self.pid;
        h.sent_mono_ns = mono_ns();
        self.seq += 1;
    }

    fn notify(notifier: &Notifier<ipc::Service>, topic: &str) -> Result<(), RuntimeError> {
        notifier
            .notify()
            .map(|_| ())
            .map_err(ipc_err_on("notify", topic))
    }
}

impl<T: Message + Copy> Pub<T> {
    /// Publishes a copy of `msg` with a fresh header.
    pub fn publish(
        &mut self,
        mut msg: T,
        stamp_ns: u64,
        publish_ns: u64,
    ) -> Result<T, RuntimeError> {
        if self.dropped_at(publish_ns) {
            return Ok(msg);
        }
        let mut h = *msg.header();
        self.stamp(&mut h, stamp_ns, publish_ns);
        *msg.header_mut() = h;
        match &self.backend {
            PubBackend::Shm {
                publisher,
                notifier,
            } => {
                publisher
                    .send_copy(msg)
                    .map_err(ipc_err_on("send", &self.topic))?;
                Self::notify(notifier, &self.topic)?;
            }
            PubBackend::Mem(bus) => {
                bus.publish(&self.topic, Arc::new(msg), qos(&self.topic).history)
            }
        }
        Ok(msg)
    }
}

impl<T: Message + Copy + Default> Pub<T> {
    /// Publishes a default message filled in by `fill`.
    pub fn publish_with(
        &mut self,
        stamp_ns: u64,
        publish_ns: u64,
        fill: impl FnOnce(&mut T),
    ) -> Result<T, RuntimeError> {
        let mut msg = T::default();
        fill(&mut msg);
        self.publish(msg, stamp_ns, publish_ns)
    }
}

impl Pub<SonarFrame> {
    /// Writes a frame in place in shared memory: the loaned sample is zeroed,
    /// `fill` writes geometry and intensities directly into it, then it is
    /// sent. No copy of the image is made. (On the in-memory bus the frame is
    /// a zeroed heap allocation shared by the subscribers.)
    pub fn publish_frame_in_place<E>(
        &mut self,
        stamp_ns: u64,
        publish_ns: u64,
        fill: impl FnOnce(&mut SonarFrame) -> Result<(), E>,
    ) -> Result<Result<u64, E>, RuntimeError> {
        if self.dropped_at(publish_ns) {
            return Ok(Ok(self.seq));
        }
        match &mut self.backend {
            PubBackend::Shm { publisher, .. } => {
                let mut sample = publisher
                    .loan_uninit()
                    .map_err(ipc_err_on("loan", &self.topic))?;
                // SAFETY: `as_mut_ptr` points to the loaned, properly aligned
                // shared-memory chunk of one SonarFrame; SonarFrame is plain
                // old data, so all-zero bytes are a valid value.
                unsafe { SonarFrame::zero_in_place(sample.payload_mut().as_mut_ptr()) };
                // SAFETY: the payload was fully initialised just above.
                let mut sample = unsafe { sample.assume_init() };
                let seq = match self.fill_frame(sample.payload_mut(), stamp_ns, publish_ns, fill) {
                    Ok(seq) => seq,
                    Err(e) => return Ok(Err(e)),
                };
                sample.send().map_err(ipc_err_on("send", &self.topic))?;
                if let PubBackend::Shm { notifier, .. } = &self.backend {
                    Self::notify(notifier, &self.topic)?;
                }
                Ok(Ok(seq))
            }
            PubBackend::Mem(_) => {
                let mut frame = Box::<SonarFrame>::new_uninit();
                // SAFETY: a fresh, aligned heap allocation of one SonarFrame;
                // all-zero bytes are a valid SonarFrame.
                unsafe { SonarFrame::zero_in_place(frame.as_mut_ptr()) };
                // SAFETY: initialised just above.
                let mut frame = unsafe { frame.assume_init() };
                let seq = match self.fill_frame(&mut frame, stamp_ns, publish_ns, fill) {
                    Ok(seq) => seq,
                    Err(e) => return Ok(Err(e)),
                };
                if let PubBackend::Mem(bus) = &self.backend {
                    let frame: Arc<SonarFrame> = Arc::from(frame);
                    bus.publish(&self.topic, frame, qos(&self.topic).history);
                }
                Ok(Ok(seq))
            }
        }
    }

    /// Fills a zeroed frame, applies an injected corruption and stamps it.
    fn fill_frame<E>(
        &mut self,
        frame: &mut SonarFrame,
        stamp_ns: u64,
        publish_ns: u64,
        fill: impl FnOnce(&mut SonarFrame) -> Result<(), E>,
    ) -> Result<u64, E> {
        fill(frame)?;
        if self.corrupt_due(publish_ns) {
            corrupt_frame(frame);
        }
        let mut h = frame.header;
        self.stamp(&mut h, stamp_ns, publish_ns);
        frame.header = h;
        Ok(h.seq)
    }
}

/// A received sample: in shared memory (zero-copy) or on the in-memory bus.
pub enum Received<T: Message> {
    /// Held in shared memory until dropped.
    Shm(Sample<ipc::Service, T, ()>),
    /// Shared with the other in-memory subscribers.
    Mem(Arc<T>),
}

impl<T: Message> Received<T> {
    /// The message.
    pub fn payload(&self) -> &T {
        match self {
            Received::Shm(s) => s.payload(),
            Received::Mem(m) => m,
        }
    }
}

/// Where a subscriber receives from.
// As for `PubBackend`: the shared-memory variant is the hot one.
#[allow(clippy::large_enum_variant)]
enum SubBackend<T: Message> {
    /// iceoryx2 shared memory, with a listener on the paired event service
    /// made at the first wait: a subscriber that is only drained (at every
    /// barrier, in lockstep) has none, so a publish does not send it a
    /// wake-up that nobody reads (every listener costs each notify a
    /// datagram, and each drain a `recvfrom`).
    Shm {
        subscriber: Subscriber<ipc::Service, T, ()>,
        listener: std::cell::OnceCell<Listener<ipc::Service>>,
        /// The paired event service, to make the listener.
        event: iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
    },
    /// A queue on the in-memory bus of a unit test.
    Mem(mem::Queue),
}

/// A subscriber with its listener.
pub struct Sub<T: Message> {
    backend: SubBackend<T>,
    topic: String,
    /// The run's time mode (from the context it was opened on): in
    /// lockstep a [`Latest`] over it applies the visibility rule.
    mode: Mode,
}

impl<T: Message> Sub<T> {
    /// Opens (or creates) the topic's services and a subscriber on them.
    pub fn open(ctx: &RunContext, topic: &str) -> Result<Self, RuntimeError> {
        let backend = match ctx.transport() {
            Transport::Shm(node) => {
                let subscriber = pubsub_service::<T>(node, ctx, topic)?
                    .subscriber_builder()
                    .create()
                    .map_err(ipc_err(format!("subscriber {topic}")))?;
                SubBackend::Shm {
                    subscriber,
                    listener: std::cell::OnceCell::new(),
                    event: event_service(node, ctx, topic)?,
                }
            }
            Transport::Mem(bus) => SubBackend::Mem(bus.subscribe(topic, qos(topic).buffer)),
        };
        Ok(Self {
            backend,
            topic: topic.to_string(),
            mode: ctx.mode,
        })
    }

    /// Opens a subscriber that a process will block on: its listener is
    /// made now, so no wake-up published after this call is missed.
    pub fn open_waitable(ctx: &RunContext, topic: &str) -> Result<Self, RuntimeError> {
        let sub = Self::open(ctx, topic)?;
        sub.listener()?;
        Ok(sub)
    }

    /// Next sample, zero-copy (the caller holds it in shared memory).
    pub fn receive(&self) -> Result<Option<Received<T>>, RuntimeError> {
        match &self.backend {
            SubBackend::Shm { subscriber, .. } => Ok(subscriber
                .receive()
                .map_err(ipc_err_on("receive", &self.topic))?
                .map(Received::Shm)),
            SubBackend::Mem(q) => {
                let Some(item) = mem::lock(q).pop_front() else {
                    return Ok(None);
                };
                // Every sample of a topic has the topic's type; anything
                // else would be a bug of the test that published it.
                item.downcast::<T>()
                    .map(|m| Some(Received::Mem(m)))
                    .map_err(|_| RuntimeError::Ipc {
                        what: format!("receive {}", self.topic),
                        detail: "a sample of another type on the in-memory bus".into(),
                    })
            }
        }
    }

    /// Blocks until the publisher notifies or `timeout` passes; consumes the
    /// pending notifications. (In memory: returns at once when a sample is
    /// queued, else after at most 1 ms, since nothing else runs meanwhile.)
    pub fn wait(&self, timeout: Duration) -> Result<(), RuntimeError> {
        match &self.backend {
            SubBackend::Shm { .. } => match self.shm_listener()?.timed_wait(|_| {}, timeout) {
                Ok(_) => Ok(()),
                // A signal interrupted the wait: the caller checks the shutdown flag.
                Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(()),
                Err(e) => Err(ipc_err_on("wait", &self.topic)(e)),
            },
            SubBackend::Mem(q) => {
                if mem::lock(q).is_empty() {
                    std::thread::sleep(timeout.min(Duration::from_millis(1)));
                }
                Ok(())
            }
        }
    }

    /// Consumes pending notifications without blocking (none to consume
    /// before the first wait: the listener does not exist yet).
    pub fn clear_notifications(&self) -> Result<(), RuntimeError> {
        match &self.backend {
            SubBackend::Shm { listener, .. } => match listener.get() {
                Some(l) => l
                    .try_wait(|_| {})
                    .map(|_| ())
                    .map_err(ipc_err_on("try_wait", &self.topic)),
                None => Ok(()),
            },
            SubBackend::Mem(_) => Ok(()),
        }
    }

    /// The listener, to attach to a WaitSet (None on the in-memory bus).
    /// Made at the first call: a wake-up published before it is not seen,
    /// so take what is queued after attaching and before waiting.
    pub fn listener(&self) -> Result<Option<&Listener<ipc::Service>>, RuntimeError> {
        match &self.backend {
            SubBackend::Shm { .. } => self.shm_listener().map(Some),
            SubBackend::Mem(_) => Ok(None),
        }
    }

    /// The shared-memory listener, made at the first call.
    fn shm_listener(&self) -> Result<&Listener<ipc::Service>, RuntimeError> {
        let SubBackend::Shm {
            listener, event, ..
        } = &self.backend
        else {
            return Err(RuntimeError::Ipc {
                what: format!("listener {}", self.topic),
                detail: "not a shared-memory subscriber".into(),
            });
        };
        if let Some(l) = listener.get() {
            return Ok(l);
        }
        let l = event
            .listener_builder()
            .create()
            .map_err(ipc_err(format!("listener {}", self.topic)))?;
        Ok(listener.get_or_init(|| l))
    }

    /// Topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

impl<T: Message + Copy> Sub<T> {
    /// Next message, copied out (small messages).
    pub fn take(&self) -> Result<Option<T>, RuntimeError> {
        Ok(self.receive()?.map(|s| *s.payload()))
    }

    /// Every queued message, copied out.
    pub fn drain(&self, out: &mut Vec<T>) -> Result<usize, RuntimeError> {
        let mut n = 0;
        while let Some(m) = self.take()? {
            out.push(m);
            n += 1;
        }
        Ok(n)
    }
}

/// The newest message with `publish_ns < t` from a stream, for the lockstep
/// rule "consumers at tick t use only what was published before t".
/// Messages published at `t` or later stay queued in `pending`.
pub struct Latest<T: Message + Copy> {
    sub: Sub<T>,
    pending: std::collections::VecDeque<T>,
    latest: Option<T>,
    cap: usize,
    same_tick: bool,
}

impl<T: Message + Copy> Latest<T> {
    /// Wraps a subscriber of a participant's output: what it publishes at
    /// tick `t` becomes visible at the next tick.
    pub fn new(sub: Sub<T>) -> Self {
        Self {
            sub,
            pending: std::collections::VecDeque::new(),
            latest: None,
            cap: 256,
            same_tick: false,
        }
    }

    /// Wraps a subscriber of plant's state, which plant publishes *before*
    /// the tick of the same instant, so it is visible at that tick.
    pub fn new_plant_state(sub: Sub<T>) -> Self {
        Self {
            same_tick: true,
            ..Self::new(sub)
        }
    }

    /// Updates from the queue; in lockstep only messages published before
    /// `now_ns` count; in realtime everything does (the mode is the run's,
    /// from the context the subscriber was opened on). Returns the messages
    /// that became current, oldest first.
    pub fn update(&mut self, now_ns: u64) -> Result<Vec<T>, RuntimeError> {
        let lockstep = self.sub.mode == Mode::Lockstep;
        while let Some(m) = self.sub.take()? {
            if self.pending.len() >= self.cap {
                self.pending.pop_front();
            }
            self.pending.push_back(m);
        }
        self.sub.clear_notifications()?;
        let mut fresh = Vec::new();
        while let Some(m) = self.pending.front() {
            let p = m.header().publish_ns;
            if lockstep && (p > now_ns || (p == now_ns && !self.same_tick)) {
                break;
            }
            let m = *m;
            self.pending.pop_front();
            self.latest = Some(m);
            fresh.push(m);
        }
        Ok(fresh)
    }

    /// The current value.
    pub fn get(&self) -> Option<&T> {
        self.latest.as_ref()
    }

    /// The subscriber.
    pub fn sub(&self) -> &Sub<T> {
        &self.sub
    }
}

/// The corruption model of `--fault corrupt:frames@T`: what a broken driver
/// or a torn write could deliver. An impossible beam count, a NaN range step,
/// a non-monotonic beam table and scrambled intensities; the consumer must
/// reject the frame with a reason and go on.
pub fn corrupt_frame(f: &mut SonarFrame) {
    f.n_beams = shared_types::MAX_BEAMS as u32 + 1;
    f.range_step_m = f64::NAN;
    f.beam_azimuth_rad.reverse();
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    for b in f.data.iter_mut() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        *b = x as u8;
    }
}
