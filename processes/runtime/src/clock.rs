//! Clocks. In lockstep, `plant` owns simulated time and publishes a
//! [`shared_types::Tick`] at every barrier; every participant answers with a
//! [`shared_types::TickAck`] once it has published what it produces at that
//! instant, and plant advances only when all have answered. In realtime the
//! same processes are activated by a periodic timer on `CLOCK_MONOTONIC`.

use crate::ports::{Pub, Sub};
use crate::run::RunContext;
use crate::{shutdown, RuntimeError};
use shared_types::{topic, ProcessId, Tick, TickAck, TICK_ACK_READY};
use std::time::Duration;

/// `CLOCK_MONOTONIC` in nanoseconds.
pub fn mono_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC is always
    // available on Linux, so the call cannot fail.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

/// Seconds to nanoseconds, rounded (config periods to clock units).
pub fn ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

/// Time mode of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Simulated time, advanced by plant after every participant answered.
    Lockstep,
    /// Wall clock.
    Realtime,
}

/// One activation of a periodic process.
#[derive(Debug, Clone, Copy)]
pub struct Activation {
    /// Run-clock time of this activation, ns.
    pub now_ns: u64,
    /// Tick number (lockstep) or activation count (realtime).
    pub seq: u64,
    /// Lateness of the activation against its schedule (wall clock), ns.
    pub lateness_ns: u64,
    /// The mission is ending: finish and exit.
    pub stop: bool,
}

/// What one look at the tick queue found.
enum Poll {
    Activation(Activation),
    LeftOut,
    Nothing,
}

/// Drives a participant: waits for the next activation and acknowledges it.
// One driver per process: the size difference between variants is irrelevant.
#[allow(clippy::large_enum_variant)]
pub enum Driver {
    /// Lockstep participant.
    Lockstep {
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
        /// A first tick arrived (until then READY is repeated, since plant
        /// may subscribe after we announced ourselves).
        started: bool,
        /// Last READY sent (mono ns).
        last_ready_ns: u64,
        /// Consecutive ticks that left us out of the barrier.
        left_out_ticks: u64,
    },
    /// Realtime: periodic activations on `CLOCK_MONOTONIC`.
    Realtime {
        /// Period.
        period_ns: u64,
        /// Run clock origin (mono ns at start).
        origin_ns: u64,
        /// Next scheduled activation (mono ns).
        next_ns: u64,
        /// Activations so far.
        seq: u64,
    },
}

impl Driver {
    /// A lockstep participant: opens the tick and ack services and tells plant
    /// it is ready (its other ports must already exist, so no message it must
    /// see is published before it subscribed).
    pub fn lockstep(
        ctx: &RunContext,
        process: ProcessId,
        timeout: Duration,
    ) -> Result<Driver, RuntimeError> {
        let ticks = Sub::<Tick>::open(ctx, topic::TICK)?;
        let acks = Pub::<TickAck>::open(ctx, topic::TICK_ACK, process)?;
        Ok(Driver::Lockstep {
            ticks,
            acks,
            process,
            timeout,
            pending: None,
            started: false,
            last_ready_ns: 0,
            left_out_ticks: 0,
        })
    }

    /// Sends the ready answer (lockstep); no-op in realtime.
    pub fn ready(&mut self) -> Result<(), RuntimeError> {
        if let Driver::Lockstep {
            acks,
            process,
            last_ready_ns,
            ..
        } = self
        {
            let p = *process as u32;
            acks.publish_with(0, 0, |a| {
                a.tick_seq = TICK_ACK_READY;
                a.process = p;
            })?;
            *last_ready_ns = mono_ns();
        }
        Ok(())
    }

    /// Repeats READY every 100 ms until the first tick arrives.
    fn repeat_ready(&mut self) -> Result<(), RuntimeError> {
        if let Driver::Lockstep {
            started,
            last_ready_ns,
            ..
        } = self
        {
            if !*started && mono_ns().saturating_sub(*last_ready_ns) > 100_000_000 {
                return self.ready();
            }
        }
        Ok(())
    }

    /// A realtime driver with the given period.
    pub fn realtime(period_s: f64, origin_ns: u64) -> Driver {
        let period_ns = (period_s * 1e9).round().max(1.0) as u64;
        Driver::Realtime {
            period_ns,
            origin_ns,
            next_ns: mono_ns() + period_ns,
            seq: 0,
        }
    }

    /// Blocks until the next activation. Returns `Err(Shutdown)` on SIGINT/SIGTERM.
    pub fn wait_next(&mut self) -> Result<Activation, RuntimeError> {
        if self.is_lockstep() {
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
                if let Driver::Lockstep { ticks, timeout, .. } = self {
                    if waited > *timeout {
                        return Err(RuntimeError::ClockTimeout(waited.as_secs_f64()));
                    }
                    ticks.wait(Duration::from_millis(100))?;
                }
            }
        }
        let Driver::Realtime {
            period_ns,
            origin_ns,
            next_ns,
            seq,
        } = self
        else {
            return Err(RuntimeError::Shutdown);
        };
        loop {
            if shutdown::requested() {
                return Err(RuntimeError::Shutdown);
            }
            let now = mono_ns();
            if now >= *next_ns {
                break;
            }
            let left = (*next_ns - now).min(100_000_000);
            std::thread::sleep(Duration::from_nanos(left));
        }
        let now = mono_ns();
        let lateness = now - *next_ns;
        let scheduled = *next_ns;
        *next_ns += *period_ns;
        // A loop that fell behind by more than a period skips the lost
        // activations instead of bursting (they count as misses).
        if now > *next_ns {
            let behind = (now - *next_ns) / *period_ns + 1;
            *next_ns += behind * *period_ns;
        }
        *seq += 1;
        Ok(Activation {
            now_ns: scheduled - *origin_ns,
            seq: *seq,
            lateness_ns: lateness,
            stop: false,
        })
    }

    /// Lockstep: the next tick if one is queued, without blocking.
    pub fn try_next(&mut self) -> Result<Option<Activation>, RuntimeError> {
        Ok(match self.poll()? {
            Poll::Activation(a) => Some(a),
            Poll::LeftOut | Poll::Nothing => None,
        })
    }

    fn poll(&mut self) -> Result<Poll, RuntimeError> {
        self.repeat_ready()?;
        if let Driver::Lockstep {
            ticks,
            acks,
            pending,
            started,
            process,
            last_ready_ns,
            left_out_ticks,
            ..
        } = self
        {
            // Normally at most one tick is queued (plant waits for us). After a
            // stall several may be: only the newest is the present.
            let mut newest = None;
            while let Some(t) = ticks.take()? {
                newest = Some(t);
            }
            if let Some(t) = newest {
                *started = true;
                let p = *process as u32;
                let stop = t.flags & shared_types::tick_flags::STOP != 0;
                // Dropped out of the barrier (stalled, restarted, or plant saw
                // us leave): announce ourselves and sit this tick out. Plant
                // does not wait for us at this tick, so outputs published now
                // would race with its use of them; from the next tick on it
                // waits for us and the run stays deterministic. READY again
                // every 10 left-out ticks (simulated time, not wall time).
                let left_out = p < 32 && t.participants & (1 << p) == 0;
                if left_out && !stop {
                    if *left_out_ticks % 10 == 0 {
                        acks.publish_with(0, 0, |a| {
                            a.tick_seq = TICK_ACK_READY;
                            a.process = p;
                        })?;
                        *last_ready_ns = mono_ns();
                    }
                    *left_out_ticks += 1;
                    *pending = None;
                    return Ok(Poll::LeftOut);
                }
                *left_out_ticks = 0;
                *pending = Some(t);
                return Ok(Poll::Activation(Activation {
                    now_ns: t.sim_time_ns,
                    seq: t.tick_seq,
                    lateness_ns: mono_ns().saturating_sub(t.header.sent_mono_ns),
                    stop,
                }));
            }
        }
        Ok(Poll::Nothing)
    }

    /// Acknowledges the current activation (lockstep); no-op in realtime.
    pub fn done(&mut self) -> Result<(), RuntimeError> {
        if let Driver::Lockstep {
            acks,
            process,
            pending,
            ..
        } = self
        {
            if let Some(t) = pending.take() {
                let p = *process as u32;
                acks.publish_with(t.sim_time_ns, t.sim_time_ns, |a| {
                    a.tick_seq = t.tick_seq;
                    a.process = p;
                })?;
            }
        }
        Ok(())
    }

    /// True in lockstep.
    pub fn is_lockstep(&self) -> bool {
        matches!(self, Driver::Lockstep { .. })
    }

    /// The listener of the tick service, to attach to a WaitSet (lockstep).
    pub fn tick_sub(&self) -> Option<&Sub<Tick>> {
        match self {
            Driver::Lockstep { ticks, .. } => Some(ticks),
            Driver::Realtime { .. } => None,
        }
    }
}
