//! The clock owner's side of the barrier: the process that owns the run
//! clock (plant in simulation; a vehicle bridge in its place) implements
//! [`ClockNode`] with its own work only, and the [`Clock`] harness runs it.
//!
//! In lockstep, at every instant t of the barrier period the harness
//!
//! 1. admits the processes that announced themselves (READY) during the
//!    previous barrier;
//! 2. lets the node publish its state of t ([`ClockNode::publish_state`]:
//!    what every participant may use at t, `Latest::new_plant_state`);
//! 3. publishes `Tick{t}` with the participant mask and `STOP` when a stop
//!    was asked for or t reached the end;
//! 4. waits until every expected participant answered t (a
//!    `participant_left` event removes one; an answer with `STOP_REQUEST`
//!    is remembered), failing after the tick timeout with the names of the
//!    missing processes;
//! 5. on a STOP tick ends; otherwise lets the node take in what was
//!    published at t and advance to t + period ([`ClockNode::step`]), timed
//!    by the loop's monitor (waiting for the barrier is not the node's
//!    work).
//!
//! In realtime the same loop runs on `CLOCK_MONOTONIC`: no waiting for
//! answers, the run clock is absolute (the harness's start instant is its
//! origin), and each barrier starts at its instant on the wall clock.
//! [`crate::driver::Driver`] is the other side, the participant's.

use crate::error::RuntimeError;
use crate::monitor::LoopMonitor;
use crate::node::LoopSpec;
use crate::ports::{Pub, Sub};
use crate::run::RunContext;
use crate::shutdown;
use crate::time::{mono_ns, ns, Activation, Mode};
use shared_types::{
    ack_flags, event_code, tick_flags, topic, MissionEvent, ProcessId, Tick, TickAck,
    TICK_ACK_READY,
};
use std::collections::BTreeSet;
use std::time::Duration;

/// One barrier instant, on both of the run's time scales.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunInstant {
    /// Time since the run started, ns (simulated time in lockstep).
    pub elapsed_ns: u64,
    /// The run clock, ns: what stamps carry (= `elapsed_ns` in lockstep;
    /// `CLOCK_MONOTONIC` in realtime, the same timeline in every process).
    pub run_ns: u64,
}

/// The per-barrier work of the run clock's owner.
pub trait ClockNode {
    /// The node's error; runtime failures convert into it.
    type Error: From<RuntimeError>;

    /// Publishes the node's state of `at`, before the tick of `at`: every
    /// participant may use it at that tick.
    fn publish_state(&mut self, at: RunInstant) -> Result<(), Self::Error>;

    /// After every participant answered `at` (not called at the STOP
    /// tick): takes in what they published at `at` and advances to
    /// `at + period_ns`.
    fn step(
        &mut self,
        at: RunInstant,
        period_ns: u64,
        monitor: &mut LoopMonitor,
    ) -> Result<(), Self::Error>;

    /// After the last barrier, at its instant.
    fn finish(&mut self, end: RunInstant, monitor: &mut LoopMonitor) -> Result<(), Self::Error> {
        let _ = (end, monitor);
        Ok(())
    }
}

/// What the run clock's loop is.
#[derive(Debug, Clone)]
pub struct ClockSpec {
    /// The loop (`period_s` is the barrier period, the deadline bounds the
    /// node's own work at each barrier).
    pub spec: LoopSpec,
    /// The processes waited for from the start (READY, then every tick).
    pub participants: Vec<ProcessId>,
    /// The run ends at the first barrier at or after this time since the
    /// start, ns (`u64::MAX`: never by time).
    pub end_ns: u64,
    /// Lockstep: while this process is not in the barrier, simulated time
    /// runs no faster than the wall clock (an outside producer started by
    /// hand finds the stack holding, not finished); once it joins, full
    /// speed and deterministic again.
    pub pace_while_absent: Option<ProcessId>,
    /// Lockstep: how long the first tick waits for the paced process
    /// (`pace_while_absent`) to announce itself. One that joins within it
    /// is in the barrier from the first tick, so the run is the same every
    /// time (`sonar.external_wait_s`); zero: the run starts at once.
    pub absent_wait: Duration,
}

impl ClockSpec {
    /// The run clock of its owner (plant, or a vehicle bridge in its
    /// place): the barrier at `time.control_period_s`, the participants
    /// the launcher passes (`--participants`), the mission's time limit.
    pub fn of_run(
        args: &crate::args::ProcessArgs,
        cfg: &netinspect_config::Config,
        pace_while_absent: Option<ProcessId>,
    ) -> Result<ClockSpec, RuntimeError> {
        let mut participants = Vec::new();
        for p in &args.participants {
            participants.push(
                ProcessId::from_name(p)
                    .ok_or_else(|| RuntimeError::Barrier(format!("unknown participant `{p}`")))?,
            );
        }
        Ok(ClockSpec {
            spec: LoopSpec::periodic(ProcessId::Plant, cfg.time.control_period_s, cfg),
            participants,
            end_ns: if cfg.mission.endless {
                u64::MAX
            } else {
                ns(cfg.mission.max_duration_s)
            },
            pace_while_absent,
            absent_wait: if pace_while_absent.is_some() {
                Duration::from_secs_f64(cfg.sonar.external_wait_s)
            } else {
                Duration::ZERO
            },
        })
    }
}

/// The answers to the ticks: who is waited for, who is joining.
struct Answers {
    acks: Sub<TickAck>,
    events: Sub<MissionEvent>,
    expected: BTreeSet<u32>,
    /// Processes that announced themselves during the run (a restarted
    /// process, an outside producer): they join at the next tick.
    joining: BTreeSet<u32>,
    timeout: Duration,
}

fn name_of(p: u32) -> &'static str {
    ProcessId::from_u32(p).map(|p| p.name()).unwrap_or("?")
}

impl Answers {
    /// Waits for an answer to `seq` from every participant; returns whether
    /// any asked to stop.
    fn wait(&mut self, seq: u64) -> Result<bool, RuntimeError> {
        let mut got = BTreeSet::new();
        let mut stop = false;
        let start = mono_ns();
        loop {
            while let Some(e) = self.events.take()? {
                if e.code == event_code::PARTICIPANT_LEFT && self.expected.remove(&e.process) {
                    tracing::warn!("clock: {} left the lockstep barrier", name_of(e.process));
                }
            }
            while let Some(a) = self.acks.take()? {
                if a.tick_seq == TICK_ACK_READY && !self.expected.contains(&a.process) {
                    // Not (or no longer) a participant: joins at the next tick.
                    self.joining.insert(a.process);
                } else if a.tick_seq == seq {
                    got.insert(a.process);
                    stop |= a.flags & ack_flags::STOP_REQUEST != 0;
                }
            }
            if self.expected.is_subset(&got) {
                return Ok(stop);
            }
            if shutdown::requested() {
                return Err(RuntimeError::Shutdown);
            }
            let waited = Duration::from_nanos(mono_ns() - start);
            if waited > self.timeout {
                let missing: Vec<&str> = self
                    .expected
                    .difference(&got)
                    .map(|p| name_of(*p))
                    .collect();
                let what = if seq == TICK_ACK_READY {
                    "start".to_string()
                } else {
                    format!("tick {seq}")
                };
                return Err(RuntimeError::Barrier(format!(
                    "{} did not answer {what} within {:.1} s",
                    missing.join(", "),
                    waited.as_secs_f64()
                )));
            }
            self.acks.wait(Duration::from_millis(100))?;
        }
    }

    /// Waits up to `max` for a READY of `p` (not expected yet): it then
    /// joins at the first tick. Returns whether it announced itself.
    fn await_joining(&mut self, p: ProcessId, max: Duration) -> Result<bool, RuntimeError> {
        let start = mono_ns();
        let p = p as u32;
        loop {
            while let Some(a) = self.acks.take()? {
                if a.tick_seq == TICK_ACK_READY && !self.expected.contains(&a.process) {
                    self.joining.insert(a.process);
                }
            }
            if self.joining.contains(&p) {
                return Ok(true);
            }
            if shutdown::requested() {
                return Err(RuntimeError::Shutdown);
            }
            let waited = Duration::from_nanos(mono_ns() - start);
            if waited >= max {
                return Ok(false);
            }
            self.acks
                .wait((max - waited).min(Duration::from_millis(100)))?;
        }
    }

    /// The participants joining now are waited for from this tick on.
    fn admit(&mut self) {
        for p in std::mem::take(&mut self.joining) {
            tracing::info!("clock: {} joins the lockstep barrier", name_of(p));
            self.expected.insert(p);
        }
    }

    /// Bit `1 << ProcessId` of every expected participant.
    fn mask(&self) -> u32 {
        self.expected
            .iter()
            .filter(|p| **p < 32)
            .fold(0u32, |m, p| m | (1 << p))
    }
}

/// The run clock's harness around a [`ClockNode`].
pub struct Clock<N: ClockNode> {
    node: N,
    lockstep: bool,
    process: ProcessId,
    ticks: Pub<Tick>,
    answers: Answers,
    monitor: LoopMonitor,
    period_ns: u64,
    end_ns: u64,
    pace_while_absent: Option<ProcessId>,
    absent_wait: Duration,
}

impl<N: ClockNode> Clock<N> {
    /// Wraps `node` (whose ports already exist) on `ctx`: opens the tick
    /// publisher and the answers' subscribers.
    pub fn new(ctx: &RunContext, spec: &ClockSpec, node: N) -> Result<Self, N::Error> {
        let process = spec.spec.process;
        let answers = Answers {
            acks: Sub::<TickAck>::open_waitable(ctx, topic::TICK_ACK)?,
            events: Sub::<MissionEvent>::open(ctx, topic::EVENTS)?,
            expected: spec.participants.iter().map(|p| *p as u32).collect(),
            joining: BTreeSet::new(),
            timeout: Duration::from_secs_f64(spec.spec.tick_timeout_s),
        };
        Ok(Self {
            ticks: Pub::<Tick>::open(ctx, topic::TICK, process)?,
            monitor: spec.spec.monitor(ctx)?,
            node,
            lockstep: ctx.mode == Mode::Lockstep,
            process,
            answers,
            period_ns: ns(spec.spec.period_s).max(1),
            end_ns: spec.end_ns,
            pace_while_absent: spec.pace_while_absent,
            absent_wait: spec.absent_wait,
        })
    }

    /// Runs until the run ends (its end time, a stop request, a STOP the
    /// launcher asked for) or a signal arrives; returns the node.
    pub fn run(mut self) -> Result<N, N::Error> {
        if self.lockstep {
            match self.answers.wait(TICK_ACK_READY) {
                Err(RuntimeError::Shutdown) => return Ok(self.node),
                other => {
                    other?;
                }
            }
            if let Some(p) = self.pace_while_absent {
                if !self.absent_wait.is_zero() {
                    tracing::info!(
                        "clock: waiting up to {:.1} s for {} (an outside producer) before the first tick",
                        self.absent_wait.as_secs_f64(),
                        p.name()
                    );
                    match self.answers.await_joining(p, self.absent_wait) {
                        Err(RuntimeError::Shutdown) => return Ok(self.node),
                        Ok(true) => {
                            tracing::info!("clock: {} is in the barrier from the first tick", p.name())
                        }
                        Ok(false) => tracing::warn!(
                            "clock: no {} within {:.1} s: the run starts without it (paced at the wall clock until it joins)",
                            p.name(),
                            self.absent_wait.as_secs_f64()
                        ),
                        Err(e) => return Err(e.into()),
                    }
                }
            }
        }
        let who = self.process.name();
        tracing::info!(
            "{who}: run clock in {} mode, barrier {:.3} s, participants {:?}",
            if self.lockstep {
                "lockstep"
            } else {
                "realtime"
            },
            self.period_ns as f64 * 1e-9,
            self.answers
                .expected
                .iter()
                .map(|p| name_of(*p))
                .collect::<Vec<_>>()
        );
        let origin = mono_ns();
        // Run clock: simulated time in lockstep; CLOCK_MONOTONIC in realtime
        // (the same timeline in every process).
        let base = if self.lockstep { 0 } else { origin };
        let mut now = 0u64;
        let mut seq = 0u64;
        let mut stop_requested = false;
        let mut pace_anchor: Option<(u64, u64)> = None;
        loop {
            if shutdown::requested() {
                break;
            }
            self.pace(now, &mut pace_anchor);
            self.answers.admit();
            let act_start = mono_ns();
            let at = RunInstant {
                elapsed_ns: now,
                run_ns: base + now,
            };
            self.node.publish_state(at)?;
            let stop = stop_requested || now >= self.end_ns;
            let flags = if stop { tick_flags::STOP } else { 0 }
                | if self.lockstep {
                    0
                } else {
                    tick_flags::REALTIME
                };
            let mask = self.answers.mask();
            self.ticks.publish_with(base + now, base + now, |k| {
                k.tick_seq = seq;
                k.sim_time_ns = now;
                k.flags = flags;
                k.participants = mask;
            })?;
            // The monitor stamps Health and misses on the run clock.
            let act = Activation {
                now_ns: base + now,
                seq,
                lateness_ns: if self.lockstep {
                    0
                } else {
                    act_start.saturating_sub(origin + now)
                },
                stop,
            };
            if self.lockstep {
                match self.answers.wait(seq) {
                    Ok(s) => stop_requested |= s,
                    Err(RuntimeError::Shutdown) => break,
                    Err(e) => return Err(e.into()),
                }
            }
            // The node's own work (inputs, integration) is what its deadline
            // bounds; waiting for the barrier is not.
            self.monitor.begin(&act, !self.lockstep)?;
            if stop {
                self.monitor.end(base + now)?;
                break;
            }
            self.node.step(at, self.period_ns, &mut self.monitor)?;
            self.monitor.end(base + now)?;
            now += self.period_ns;
            seq += 1;
            if !self.lockstep {
                // Realtime: the next barrier instant on the wall clock.
                let due = origin + now;
                loop {
                    let m = mono_ns();
                    if m >= due || shutdown::requested() {
                        break;
                    }
                    std::thread::sleep(Duration::from_nanos((due - m).min(50_000_000)));
                }
            }
        }
        let s = self.monitor.stats();
        tracing::info!(
            "{who}: done at {:.1} s of run time, {seq} barriers, exec p99 {:.3} ms",
            now as f64 * 1e-9,
            s.exec_p99_ns as f64 / 1e6
        );
        let end = RunInstant {
            elapsed_ns: now,
            run_ns: base + now,
        };
        self.node.finish(end, &mut self.monitor)?;
        self.monitor.publish_health(base + now)?;
        Ok(self.node)
    }

    /// Lockstep without the paced process in the barrier: sleeps until the
    /// wall clock has caught up with simulated time since it left.
    fn pace(&self, now: u64, anchor: &mut Option<(u64, u64)>) {
        let absent = match self.pace_while_absent {
            Some(p) if self.lockstep => !self.answers.expected.contains(&(p as u32)),
            _ => false,
        };
        if !absent {
            *anchor = None;
            return;
        }
        let (wall0, sim0) = *anchor.get_or_insert((mono_ns(), now));
        let target = wall0 + (now - sim0);
        while mono_ns() < target && !shutdown::requested() {
            std::thread::sleep(Duration::from_nanos(
                target.saturating_sub(mono_ns()).min(20_000_000),
            ));
        }
    }
}
