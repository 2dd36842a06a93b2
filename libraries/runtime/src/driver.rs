//! A participant's side of the clock. In lockstep the clock owner (plant,
//! [`crate::barrier`]) publishes a [`shared_types::Tick`] at every barrier;
//! every participant answers with a [`shared_types::TickAck`] once it has
//! published what it produces at that instant, and the owner advances only
//! when all have answered. In realtime the same processes are activated by a
//! periodic timer on `CLOCK_MONOTONIC`.

use crate::error::RuntimeError;
use crate::ports::{Pub, Sub};
use crate::run::RunContext;
use crate::shutdown;
use crate::time::{mono_ns, ns, Activation, Mode};
use shared_types::{topic, ProcessId, Tick, TickAck, TICK_ACK_READY};
use std::time::Duration;

/// How often READY is repeated until the first tick, ns. A READY sent
/// before plant subscribed reaches it only with the publisher's next
/// sample (iceoryx2 delivers the history when a publisher next updates its
/// connections), so every repeat can start the run sooner: at 100 ms the
/// first tick could come up to 0.1 s after every process was ready
/// (issue 35).
const READY_REPEAT_NS: u64 = 10_000_000;

/// What one look at the tick queue found.
enum Poll {
    Activation(Activation),
    LeftOut,
    Nothing,
}

/// A lockstep participant's side of the barrier.
struct LockstepState {
    /// Ticks from plant.
    ticks: Sub<Tick>,
    /// Answers to plant.
    acks: Pub<TickAck>,
    /// Who we are.
    process: ProcessId,
    /// Wall-clock limit on waiting for a tick.
    timeout: Duration,
    /// The tick being processed.
    pending: Option<Tick>,
    /// A first tick arrived (until then READY is repeated, since plant may
    /// subscribe after we announced ourselves).
    started: bool,
    /// Last READY sent (mono ns).
    last_ready_ns: u64,
    /// Consecutive ticks that left us out of the barrier.
    left_out_ticks: u64,
}

/// Realtime: periodic activations on `CLOCK_MONOTONIC`.
struct RealtimeState {
    period_ns: u64,
    /// Run clock origin (mono ns at start).
    origin_ns: u64,
    /// Next scheduled activation (mono ns).
    next_ns: u64,
    /// Activations so far.
    seq: u64,
}

// One driver per process: the size difference between variants is irrelevant.
#[allow(clippy::large_enum_variant)]
enum Kind {
    Lockstep(LockstepState),
    Realtime(RealtimeState),
}

/// Drives a participant: waits for the next activation and acknowledges it.
/// In lockstep it owns the membership rules of the barrier (READY until the
/// first tick, sitting out ticks whose participant set leaves it out, one
/// answer per tick); in realtime it is a periodic timer.
pub struct Driver {
    kind: Kind,
}

impl LockstepState {
    fn send_ready(&mut self) -> Result<(), RuntimeError> {
        let p = self.process as u32;
        self.acks.publish_with(0, 0, |a| {
            a.tick_seq = TICK_ACK_READY;
            a.process = p;
        })?;
        self.last_ready_ns = mono_ns();
        Ok(())
    }

    fn poll(&mut self) -> Result<Poll, RuntimeError> {
        // Repeat READY until the first tick arrives.
        if !self.started && mono_ns().saturating_sub(self.last_ready_ns) > READY_REPEAT_NS {
            self.send_ready()?;
        }
        // Normally at most one tick is queued (plant waits for us). After a
        // stall several may be: only the newest is the present.
        let mut newest = None;
        while let Some(t) = self.ticks.take()? {
            newest = Some(t);
        }
        let Some(t) = newest else {
            return Ok(Poll::Nothing);
        };
        self.started = true;
        let p = self.process as u32;
        let stop = t.flags & shared_types::tick_flags::STOP != 0;
        // Dropped out of the barrier (stalled, restarted, or plant saw us
        // leave): announce ourselves and sit this tick out. Plant does not
        // wait for us at this tick, so outputs published now would race with
        // its use of them; from the next tick on it waits for us and the run
        // stays deterministic. READY again every 10 left-out ticks (simulated
        // time, not wall time).
        let left_out = p < 32 && t.participants & (1 << p) == 0;
        if left_out && !stop {
            if self.left_out_ticks.is_multiple_of(10) {
                self.send_ready()?;
            }
            self.left_out_ticks += 1;
            self.pending = None;
            return Ok(Poll::LeftOut);
        }
        self.left_out_ticks = 0;
        self.pending = Some(t);
        Ok(Poll::Activation(Activation {
            now_ns: t.sim_time_ns,
            seq: t.tick_seq,
            lateness_ns: mono_ns().saturating_sub(t.header.sent_mono_ns),
            stop,
        }))
    }

    fn wait_next(&mut self) -> Result<Activation, RuntimeError> {
        let mut start = mono_ns();
        loop {
            match self.poll()? {
                Poll::Activation(a) => return Ok(a),
                // Ticks are flowing; we are waiting to be let back in.
                Poll::LeftOut => start = mono_ns(),
                Poll::Nothing => {}
            }
            if shutdown::requested() {
                return Err(RuntimeError::Shutdown);
            }
            let waited = Duration::from_nanos(mono_ns() - start);
            if waited > self.timeout {
                return Err(RuntimeError::ClockTimeout(waited.as_secs_f64()));
            }
            self.ticks.wait(if self.started {
                Duration::from_millis(100)
            } else {
                Duration::from_nanos(READY_REPEAT_NS)
            })?;
        }
    }

    fn answer(&mut self, flags: u32) -> Result<(), RuntimeError> {
        if let Some(t) = self.pending.take() {
            let p = self.process as u32;
            self.acks.publish_with(t.sim_time_ns, t.sim_time_ns, |a| {
                a.tick_seq = t.tick_seq;
                a.process = p;
                a.flags = flags;
            })?;
        }
        Ok(())
    }
}

impl RealtimeState {
    fn wait_next(&mut self) -> Result<Activation, RuntimeError> {
        loop {
            if shutdown::requested() {
                return Err(RuntimeError::Shutdown);
            }
            let now = mono_ns();
            if now >= self.next_ns {
                break;
            }
            let left = (self.next_ns - now).min(100_000_000);
            std::thread::sleep(Duration::from_nanos(left));
        }
        let now = mono_ns();
        let lateness = now - self.next_ns;
        let scheduled = self.next_ns;
        self.next_ns += self.period_ns;
        // A loop that fell behind by more than a period skips the lost
        // activations instead of bursting (they count as misses).
        if now > self.next_ns {
            let behind = (now - self.next_ns) / self.period_ns + 1;
            self.next_ns += behind * self.period_ns;
        }
        self.seq += 1;
        Ok(Activation {
            now_ns: scheduled - self.origin_ns,
            seq: self.seq,
            lateness_ns: lateness,
            stop: false,
        })
    }
}

impl Driver {
    /// A lockstep participant: opens the tick and ack services (its other
    /// ports must already exist before [`Driver::ready`], so no message it
    /// must see is published before it subscribed).
    pub fn lockstep(
        ctx: &RunContext,
        process: ProcessId,
        timeout: Duration,
    ) -> Result<Driver, RuntimeError> {
        Ok(Driver {
            kind: Kind::Lockstep(LockstepState {
                ticks: Sub::<Tick>::open_waitable(ctx, topic::TICK)?,
                acks: Pub::<TickAck>::open(ctx, topic::TICK_ACK, process)?,
                process,
                timeout,
                pending: None,
                started: false,
                last_ready_ns: 0,
                left_out_ticks: 0,
            }),
        })
    }

    /// A realtime driver with the given period.
    pub fn realtime(period_s: f64, origin_ns: u64) -> Driver {
        let period_ns = ns(period_s).max(1);
        Driver {
            kind: Kind::Realtime(RealtimeState {
                period_ns,
                origin_ns,
                next_ns: mono_ns() + period_ns,
                seq: 0,
            }),
        }
    }

    /// The driver of the context's mode: lockstep (ticks from plant, waited
    /// for at most `tick_timeout`) or realtime (period `period_s`).
    pub fn for_mode(
        ctx: &RunContext,
        process: ProcessId,
        period_s: f64,
        tick_timeout: Duration,
    ) -> Result<Driver, RuntimeError> {
        match ctx.mode {
            Mode::Lockstep => Driver::lockstep(ctx, process, tick_timeout),
            Mode::Realtime => Ok(Driver::realtime(period_s, 0)),
        }
    }

    /// Sends the ready answer (lockstep); no-op in realtime.
    pub fn ready(&mut self) -> Result<(), RuntimeError> {
        match &mut self.kind {
            Kind::Lockstep(l) => l.send_ready(),
            Kind::Realtime(_) => Ok(()),
        }
    }

    /// Blocks until the next activation. Returns `Err(Shutdown)` on SIGINT/SIGTERM.
    pub fn wait_next(&mut self) -> Result<Activation, RuntimeError> {
        match &mut self.kind {
            Kind::Lockstep(l) => l.wait_next(),
            Kind::Realtime(r) => r.wait_next(),
        }
    }

    /// Lockstep: the next tick if one is queued, without blocking (realtime:
    /// always None).
    pub fn try_next(&mut self) -> Result<Option<Activation>, RuntimeError> {
        Ok(match &mut self.kind {
            Kind::Lockstep(l) => match l.poll()? {
                Poll::Activation(a) => Some(a),
                Poll::LeftOut | Poll::Nothing => None,
            },
            Kind::Realtime(_) => None,
        })
    }

    /// Lockstep: waits up to `timeout` for plant to notify a tick (no-op in
    /// realtime).
    pub fn wait_for_tick(&self, timeout: Duration) -> Result<(), RuntimeError> {
        match &self.kind {
            Kind::Lockstep(l) => l.ticks.wait(timeout),
            Kind::Realtime(_) => Ok(()),
        }
    }

    /// Acknowledges the current activation (lockstep); no-op in realtime.
    pub fn done(&mut self) -> Result<(), RuntimeError> {
        self.answer(0)
    }

    /// Acknowledges the current activation asking plant to end the mission
    /// (lockstep; in realtime the caller stops by itself).
    pub fn done_requesting_stop(&mut self) -> Result<(), RuntimeError> {
        self.answer(shared_types::ack_flags::STOP_REQUEST)
    }

    fn answer(&mut self, flags: u32) -> Result<(), RuntimeError> {
        match &mut self.kind {
            Kind::Lockstep(l) => l.answer(flags),
            Kind::Realtime(_) => Ok(()),
        }
    }

    /// True in lockstep.
    pub fn is_lockstep(&self) -> bool {
        matches!(self.kind, Kind::Lockstep(_))
    }
}
