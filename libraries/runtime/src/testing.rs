//! Unit-test support: the in-memory stand-in for plant's clock, so a node
//! runs tick by tick on a [`MemBus`] through the real harness and driver
//! (READY, participant set, answers), with no shared memory.
//!
//! ```text
//! let bus = MemBus::new();
//! let ctx = RunContext::in_memory(&bus, "t", Mode::Lockstep);
//! let mut node = Periodic::new(&ctx, &spec, MyNode::new(&ctx, &cfg)?)?;
//! let mut clock = TestClock::new(&bus)?;
//! let mut out = Sub::<References>::open(&clock.ctx, topic::REFERENCES)?;
//! clock.tick(0)?;
//! node.run_once()?;
//! assert_eq!(clock.answers()?, vec![0]);
//! ```

use crate::error::RuntimeError;
use crate::mem::MemBus;
use crate::node::{EventNode, Flow, Harness, LoopSpec, Periodic, PeriodicNode, Reactive, Turn};
use crate::ports::{Message, Pub, Sub};
use crate::run::RunContext;
use crate::time::Mode;
use shared_types::{tick_flags, topic, ProcessId, Tick, TickAck, TICK_ACK_READY};

/// One millisecond in run-clock nanoseconds (tick times in tests).
pub const MS: u64 = 1_000_000;

/// Plays plant's clock on an in-memory bus.
pub struct TestClock {
    /// The test's context on the bus (open more ports on it to feed a node
    /// and read its outputs).
    pub ctx: RunContext,
    bus: MemBus,
    ticks: Pub<Tick>,
    acks: Sub<TickAck>,
    seq: u64,
    /// Bit set of the participants plant waits for (default: everyone).
    pub participants: u32,
}

/// One answer seen by the clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Answer {
    /// Who answered.
    pub process: u32,
    /// The tick answered, or None for READY.
    pub tick_seq: Option<u64>,
    /// `ack_flags`.
    pub flags: u32,
}

impl TestClock {
    /// A clock on `bus`.
    pub fn new(bus: &MemBus) -> Result<Self, RuntimeError> {
        let ctx = RunContext::in_memory(bus, "test", Mode::Lockstep);
        let ticks = Pub::<Tick>::open(&ctx, topic::TICK, ProcessId::Plant)?;
        let acks = Sub::<TickAck>::open(&ctx, topic::TICK_ACK)?;
        Ok(Self {
            ctx,
            bus: bus.clone(),
            ticks,
            acks,
            seq: 0,
            participants: u32::MAX,
        })
    }

    /// A lockstep context on the same bus for the node under test.
    pub fn node_ctx(&self) -> RunContext {
        RunContext::in_memory(&self.bus, "node", Mode::Lockstep)
    }

    /// The periodic node under test, built by `new` on [`TestClock::node_ctx`].
    pub fn periodic<N: PeriodicNode>(
        &self,
        spec: &LoopSpec,
        new: impl FnOnce(&RunContext) -> Result<N, N::Error>,
    ) -> Result<Periodic<N>, N::Error> {
        let ctx = self.node_ctx();
        let node = new(&ctx)?;
        Periodic::new(&ctx, spec, node)
    }

    /// The event-driven node under test, built by `new` on [`TestClock::node_ctx`].
    pub fn reactive<N: EventNode>(
        &self,
        spec: &LoopSpec,
        new: impl FnOnce(&RunContext) -> Result<N, N::Error>,
    ) -> Result<Reactive<N>, N::Error> {
        self.reactive_on(&self.node_ctx(), spec, new)
    }

    /// As [`TestClock::reactive`], on a given context (e.g. with faults).
    pub fn reactive_on<N: EventNode>(
        &self,
        ctx: &RunContext,
        spec: &LoopSpec,
        new: impl FnOnce(&RunContext) -> Result<N, N::Error>,
    ) -> Result<Reactive<N>, N::Error> {
        let node = new(ctx)?;
        Reactive::new(ctx, spec, node)
    }

    /// Publishes the tick of `now_ns` and runs the node's turn at it.
    pub fn run_tick<N: PeriodicNode>(
        &mut self,
        node: &mut Periodic<N>,
        now_ns: u64,
    ) -> Result<Turn, N::Error> {
        self.tick(now_ns)?;
        node.run_once()
    }

    /// [`TestClock::run_tick`] of a node that goes on: panics unless the
    /// node's turn ran and asks to continue.
    pub fn run_tick_continue<N: PeriodicNode>(
        &mut self,
        node: &mut Periodic<N>,
        now_ns: u64,
    ) -> Result<(), N::Error> {
        let turn = self.run_tick(node, now_ns)?;
        assert_eq!(turn, Turn::Ran(Flow::Continue), "tick at {now_ns} ns");
        Ok(())
    }

    /// A publisher on the bus, as `source` (the process the test plays).
    pub fn publisher<T: Message>(
        &self,
        topic: &str,
        source: ProcessId,
    ) -> Result<Pub<T>, RuntimeError> {
        Pub::open(&self.ctx, topic, source)
    }

    /// A subscriber on the bus (to read the node's outputs).
    pub fn subscriber<T: Message>(&self, topic: &str) -> Result<Sub<T>, RuntimeError> {
        Sub::open(&self.ctx, topic)
    }

    fn send(&mut self, now_ns: u64, flags: u32) -> Result<u64, RuntimeError> {
        let seq = self.seq;
        let participants = self.participants;
        self.ticks.publish_with(now_ns, now_ns, |k| {
            k.tick_seq = seq;
            k.sim_time_ns = now_ns;
            k.flags = flags;
            k.participants = participants;
        })?;
        self.seq += 1;
        Ok(seq)
    }

    /// Publishes the tick of `now_ns`; returns its sequence number.
    pub fn tick(&mut self, now_ns: u64) -> Result<u64, RuntimeError> {
        self.send(now_ns, 0)
    }

    /// Publishes the last tick (STOP).
    pub fn stop(&mut self, now_ns: u64) -> Result<u64, RuntimeError> {
        self.send(now_ns, tick_flags::STOP)
    }

    /// Every answer received since the last call.
    pub fn answers(&mut self) -> Result<Vec<Answer>, RuntimeError> {
        let mut out = Vec::new();
        while let Some(a) = self.acks.take()? {
            out.push(Answer {
                process: a.process,
                tick_seq: (a.tick_seq != TICK_ACK_READY).then_some(a.tick_seq),
                flags: a.flags,
            });
        }
        Ok(out)
    }

    /// The tick answers received since the last call; READY answers are
    /// left out (a driver repeats READY every 100 ms of wall time until its
    /// first tick, so their count depends on the machine's load).
    pub fn tick_answers(&mut self) -> Result<Vec<Answer>, RuntimeError> {
        Ok(self
            .answers()?
            .into_iter()
            .filter(|a| a.tick_seq.is_some())
            .collect())
    }
}
