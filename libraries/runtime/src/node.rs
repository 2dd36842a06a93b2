//! The node harness: the one way a netinspect process runs its loop.
//!
//! A process implements [`PeriodicNode`] (sonar, guidance, control: woken by
//! the clock) or [`EventNode`] (detector: woken by its input, answering the
//! clock in lockstep) with its per-activation logic only. The harness owns
//! the rest, the same in every process and in both time modes: the
//! [`Driver`] (lockstep barrier membership or realtime timer), the
//! [`LoopMonitor`] (begin/end of each activation, Health), the stop and
//! shutdown handling, and the answer to every tick.
//!
//! [`Periodic::run_once`] and [`Reactive::run_once`] run one activation; a
//! unit test drives them over the in-memory bus with
//! [`crate::testing::TestClock`], so a node's logic is tested without shared
//! memory, through the same code path as in the stack. See ARCHITECTURE.md,
//! "Node harness".

use crate::args::ProcessArgs;
use crate::barrier::{Clock, ClockNode, ClockSpec};
use crate::driver::Driver;
use crate::error::{ipc_err, RuntimeError};
use crate::monitor::LoopMonitor;
use crate::run::RunContext;
use crate::shutdown;
use crate::time::{mono_ns, ns, Activation};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{ipc, CallbackProgression, SignalHandlingMode, WaitSetBuilder};
use netinspect_config::Config;
use shared_types::time::ns_to_s;
use shared_types::ProcessId;
use std::time::Duration;

/// What a node's loop is: its name, rates and deadline.
#[derive(Debug, Clone, Copy)]
pub struct LoopSpec {
    /// Who runs it.
    pub process: ProcessId,
    /// Loop name in Health and DeadlineMiss (≤ 16 bytes).
    pub name: &'static str,
    /// Period of the node's work, s (realtime timer; lockstep: the rate the
    /// node is due at).
    pub period_s: f64,
    /// Deadline of one activation's execution, s.
    pub deadline_s: f64,
    /// Period of the Health message, s.
    pub health_period_s: f64,
    /// Wall-clock limit on waiting for a lockstep tick, s.
    pub tick_timeout_s: f64,
}

impl LoopSpec {
    /// A loop of `process` at `period_s` with the deadline and Health rate
    /// of the `[monitor]` config (deadline = `deadline_fraction` × period).
    pub fn periodic(process: ProcessId, period_s: f64, cfg: &Config) -> Self {
        Self {
            process,
            name: process.name(),
            period_s,
            deadline_s: period_s * cfg.monitor.deadline_fraction,
            health_period_s: cfg.monitor.health_period_s,
            tick_timeout_s: cfg.supervision.tick_timeout_s,
        }
    }

    /// The monitor of this loop.
    pub fn monitor(&self, ctx: &RunContext) -> Result<LoopMonitor, RuntimeError> {
        LoopMonitor::new(
            ctx,
            self.process,
            self.name,
            ns(self.period_s),
            ns(self.deadline_s),
            ns(self.health_period_s),
        )
    }
}

/// How an activation ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Go on.
    Continue,
    /// The node has finished the mission: ask plant to stop (lockstep), or
    /// stop (realtime).
    RequestStop,
}

/// The accessors of both harnesses: the node and its monitor.
macro_rules! node_and_monitor {
    () => {
        /// The node (tests look at its state).
        pub fn node(&self) -> &N {
            &self.node
        }

        /// The loop's monitor.
        pub fn monitor(&self) -> &LoopMonitor {
            &self.monitor
        }
    };
}

/// A node woken by the clock.
pub trait PeriodicNode {
    /// The node's error; runtime failures convert into it.
    type Error: From<RuntimeError>;

    /// At every activation, also those the node is not due at: take in what
    /// became visible at `act.now_ns` (lockstep drains its queues at every
    /// barrier). The harness decides what is due from the loop's period
    /// ([`LoopSpec::period_s`]): in lockstep, ticks come at the barrier's
    /// rate and the node works at those on its own period's grid; in
    /// realtime its timer runs at its period, so every activation is due.
    fn observe(&mut self, act: &Activation) -> Result<(), Self::Error> {
        let _ = act;
        Ok(())
    }

    /// The node's work at a due activation, timed by the monitor.
    fn step(&mut self, act: &Activation, monitor: &mut LoopMonitor) -> Result<Flow, Self::Error>;

    /// After the activation was answered, before the next is waited for:
    /// work whose result nobody needs at this instant (issue 35: in
    /// lockstep it runs beside the rest of the barrier instead of holding
    /// it). Not timed by the monitor; not called at the STOP tick.
    fn after_answer(&mut self, act: &Activation) -> Result<(), Self::Error> {
        let _ = act;
        Ok(())
    }

    /// After the last activation (STOP, shutdown).
    fn finish(&mut self, monitor: &mut LoopMonitor) -> Result<(), Self::Error> {
        let _ = monitor;
        Ok(())
    }
}

/// What [`Periodic::run_once`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Turn {
    /// An activation ran (or was not due) and was answered.
    Ran(Flow),
    /// The mission ended (STOP tick answered, or shutdown).
    Stopped,
}

/// A node's harness, [`Periodic`] or [`Reactive`]: built around the node on
/// its process's context, then run to the end ([`run_node`]).
pub trait Harness: Sized {
    /// The node it runs.
    type Node;
    /// The node's error; runtime failures convert into it.
    type Error: From<RuntimeError>;

    /// Wraps `node` (whose ports already exist) and announces it.
    fn new(ctx: &RunContext, spec: &LoopSpec, node: Self::Node) -> Result<Self, Self::Error>;

    /// Runs until the mission ends or a signal arrives; returns the node.
    fn run(self) -> Result<Self::Node, Self::Error>;
}

/// A periodic node with its driver and monitor.
pub struct Periodic<N: PeriodicNode> {
    node: N,
    driver: Driver,
    monitor: LoopMonitor,
    realtime: bool,
    /// The node's period, ns: in lockstep it works at the ticks on this
    /// grid of the run clock.
    period_ns: u64,
}

impl<N: PeriodicNode> Periodic<N> {
    /// Waits for the next activation and runs it.
    pub fn run_once(&mut self) -> Result<Turn, N::Error> {
        let act = match self.driver.wait_next() {
            Ok(a) => a,
            Err(RuntimeError::Shutdown) => return Ok(Turn::Stopped),
            Err(e) => return Err(e.into()),
        };
        if act.stop {
            self.driver.done()?;
            return Ok(Turn::Stopped);
        }
        self.node.observe(&act)?;
        if !self.is_due(&act) {
            self.driver.done()?;
            self.node.after_answer(&act)?;
            return Ok(Turn::Ran(Flow::Continue));
        }
        self.monitor.begin(&act, self.realtime)?;
        let flow = self.node.step(&act, &mut self.monitor)?;
        self.monitor.end(act.now_ns)?;
        match flow {
            Flow::Continue => self.driver.done()?,
            Flow::RequestStop => self.driver.done_requesting_stop()?,
        }
        self.node.after_answer(&act)?;
        Ok(Turn::Ran(flow))
    }

    /// Whether the node works at `act`: always in realtime (its own timer);
    /// in lockstep at the ticks on the grid of its period.
    fn is_due(&self, act: &Activation) -> bool {
        self.realtime || act.now_ns.is_multiple_of(self.period_ns)
    }

    node_and_monitor!();
}

impl<N: PeriodicNode> Harness for Periodic<N> {
    type Node = N;
    type Error = N::Error;

    /// Wraps `node` (whose ports already exist) and announces it: READY to
    /// plant in lockstep.
    fn new(ctx: &RunContext, spec: &LoopSpec, node: N) -> Result<Self, N::Error> {
        let monitor = spec.monitor(ctx)?;
        let mut driver = Driver::for_mode(
            ctx,
            spec.process,
            spec.period_s,
            Duration::from_secs_f64(spec.tick_timeout_s),
        )?;
        driver.ready()?;
        let realtime = !driver.is_lockstep();
        Ok(Self {
            node,
            driver,
            monitor,
            realtime,
            period_ns: ns(spec.period_s).max(1),
        })
    }

    /// Runs until the mission ends or a signal arrives; returns the node.
    fn run(mut self) -> Result<N, N::Error> {
        loop {
            match self.run_once()? {
                Turn::Stopped => break,
                Turn::Ran(Flow::RequestStop) if self.realtime => break,
                Turn::Ran(_) => {}
            }
        }
        self.node.finish(&mut self.monitor)?;
        Ok(self.node)
    }
}

/// A node woken by its input (the detector by frames). In lockstep it also
/// answers every tick, publishing what is due at that instant.
pub trait EventNode {
    /// The node's error; runtime failures convert into it.
    type Error: From<RuntimeError>;

    /// The topics whose messages wake the node.
    fn wake_topics(&self) -> Vec<&'static str>;

    /// Handles what arrived. `now_ns` is the run clock in realtime and, in
    /// lockstep, the time of the current tick (between ticks: of the last).
    fn on_input(&mut self, now_ns: u64, monitor: &mut LoopMonitor) -> Result<(), Self::Error>;

    /// Lockstep: the tick `act`, after [`EventNode::on_input`] at its time
    /// (whatever is due at the tick was published before plant sent it).
    fn on_tick(&mut self, act: &Activation, monitor: &mut LoopMonitor) -> Result<(), Self::Error>;

    /// After the last activation.
    fn finish(&mut self, monitor: &mut LoopMonitor) -> Result<(), Self::Error> {
        let _ = monitor;
        Ok(())
    }
}

/// An event-driven node with its driver (lockstep), WaitSet and monitor.
pub struct Reactive<N: EventNode> {
    node: N,
    driver: Option<Driver>,
    monitor: LoopMonitor,
    tick_timeout_ns: u64,
    last_tick_mono_ns: u64,
    /// Lockstep: run-clock time of the last tick (what input handled
    /// between ticks is stamped with).
    last_tick_ns: u64,
    /// Listeners of the wake topics and (lockstep) of the tick service,
    /// for the WaitSet of [`Reactive::run`]; empty on the in-memory bus.
    listeners: Vec<Listener<ipc::Service>>,
    shared_memory: bool,
}

impl<N: EventNode> Harness for Reactive<N> {
    type Node = N;
    type Error = N::Error;

    /// Wraps `node` (whose ports already exist) and announces it.
    fn new(ctx: &RunContext, spec: &LoopSpec, node: N) -> Result<Self, N::Error> {
        let monitor = spec.monitor(ctx)?;
        let timeout = Duration::from_secs_f64(spec.tick_timeout_s);
        let mut listeners = Vec::new();
        if ctx.is_shared_memory() {
            let mut topics = node.wake_topics();
            if ctx.mode == crate::time::Mode::Lockstep {
                topics.push(shared_types::topic::TICK);
            }
            for t in topics {
                listeners.push(crate::ports::listener(ctx, t)?);
            }
        }
        let driver = match ctx.mode {
            crate::time::Mode::Lockstep => {
                let mut d = Driver::lockstep(ctx, spec.process, timeout)?;
                d.ready()?;
                Some(d)
            }
            crate::time::Mode::Realtime => None,
        };
        Ok(Self {
            node,
            driver,
            monitor,
            tick_timeout_ns: timeout.as_nanos() as u64,
            last_tick_mono_ns: mono_ns(),
            last_tick_ns: 0,
            listeners,
            shared_memory: ctx.is_shared_memory(),
        })
    }

    /// Runs until the mission ends or a signal arrives; returns the node.
    /// Sleeps on a WaitSet over the node's inputs and the tick service.
    fn run(mut self) -> Result<N, N::Error> {
        if !self.shared_memory {
            return Err(RuntimeError::Ipc {
                what: "event node".into(),
                detail: "`run` needs shared memory; drive an in-memory node with run_once".into(),
            }
            .into());
        }
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(ipc_err("waitset"))?;
        let listeners = std::mem::take(&mut self.listeners);
        let mut guards = Vec::new();
        for l in &listeners {
            guards.push(
                waitset
                    .attach_notification(l)
                    .map_err(ipc_err("waitset attach"))?,
            );
        }
        loop {
            if shutdown::requested() {
                break;
            }
            waitset
                .wait_and_process_once_with_timeout(
                    |_| CallbackProgression::Continue,
                    Duration::from_millis(100),
                )
                .map_err(ipc_err("waitset wait"))?;
            for l in &listeners {
                l.try_wait(|_| {})
                    .map_err(ipc_err("clear wake-up notifications"))?;
            }
            if self.run_once()? == Turn::Stopped {
                break;
            }
        }
        drop(guards);
        self.node.finish(&mut self.monitor)?;
        Ok(self.node)
    }
}

impl<N: EventNode> Reactive<N> {
    /// Handles what is queued now: inputs, then (lockstep) every queued tick.
    /// Returns `Turn::Stopped` after answering a STOP tick.
    pub fn run_once(&mut self) -> Result<Turn, N::Error> {
        let now_rt = mono_ns();
        let now_run = if self.driver.is_some() {
            self.last_tick_ns
        } else {
            now_rt
        };
        self.node.on_input(now_run, &mut self.monitor)?;
        let Some(drv) = self.driver.as_mut() else {
            return Ok(Turn::Ran(Flow::Continue));
        };
        let mut got_tick = false;
        while let Some(act) = drv.try_next()? {
            got_tick = true;
            self.last_tick_ns = act.now_ns;
            self.node.on_input(act.now_ns, &mut self.monitor)?;
            self.node.on_tick(&act, &mut self.monitor)?;
            drv.done()?;
            if act.stop {
                return Ok(Turn::Stopped);
            }
        }
        if got_tick {
            self.last_tick_mono_ns = now_rt;
        } else if now_rt.saturating_sub(self.last_tick_mono_ns) > self.tick_timeout_ns {
            return Err(RuntimeError::ClockTimeout(ns_to_s(self.tick_timeout_ns)).into());
        }
        Ok(Turn::Ran(Flow::Continue))
    }

    node_and_monitor!();
}

/// The error of a process: its node's own, or the runtime's.
#[derive(Debug, thiserror::Error)]
pub enum NodeError<E: std::error::Error + 'static> {
    /// Runtime / IPC failure.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// The node's own failure (set-up, model, files).
    #[error(transparent)]
    Node(E),
}

/// `impl From<E> for NodeError<E>`, for a node's error type `E` (one
/// generic impl would overlap the `From<RuntimeError>` one).
#[macro_export]
macro_rules! node_error_from {
    ($e:ty) => {
        impl From<$e> for $crate::NodeError<$e> {
            fn from(e: $e) -> Self {
                $crate::NodeError::Node(e)
            }
        }
    };
}

/// Runs the process `spec.process` of the run `args.run`: the node built by
/// `new` on its context, in the harness `H` ([`Periodic`] or [`Reactive`]),
/// until the mission ends or a signal arrives.
pub fn run_node<H: Harness>(
    args: &ProcessArgs,
    cfg: &Config,
    spec: &LoopSpec,
    new: impl FnOnce(&RunContext) -> Result<H::Node, H::Error>,
) -> Result<(), H::Error> {
    let ctx = RunContext::new(&args.run, spec.process.name(), args.mode)?.with_faults(&cfg.faults);
    let node = new(&ctx)?;
    H::new(&ctx, spec, node)?.run().map(drop)
}

/// Runs the run clock's owner `spec.spec.process` (plant, or a vehicle
/// bridge in its place) of the run `args.run`: the node built by `new` on
/// its context, in the [`Clock`] harness, until the run ends or a signal
/// arrives.
pub fn run_clock<N: ClockNode>(
    args: &ProcessArgs,
    cfg: &Config,
    spec: &ClockSpec,
    new: impl FnOnce(&RunContext) -> Result<N, N::Error>,
) -> Result<(), N::Error> {
    let ctx =
        RunContext::new(&args.run, spec.spec.process.name(), args.mode)?.with_faults(&cfg.faults);
    let node = new(&ctx)?;
    Clock::new(&ctx, spec, node)?.run().map(drop)
}

/// The `main` of every process binary: logging, signal handling, real-time
/// set-up (`NETINSPECT_RT_PRIORITY`, `NETINSPECT_CPUS`; what the OS refuses
/// is logged once and the process runs on), the command line, the resolved
/// config, then `run`. Errors are printed with their causes; exit status 1.
pub fn process_main<E>(
    name: &str,
    run: impl FnOnce(&ProcessArgs, &Config) -> Result<(), E>,
) -> std::process::ExitCode
where
    E: std::error::Error,
{
    crate::init_logging(name);
    shutdown::install();
    let result = (|| -> Result<(), String> {
        crate::rt::setup(name).map_err(|e| chain(&e))?;
        let args = ProcessArgs::from_env().map_err(|e| chain(&e))?;
        let cfg = Config::from_resolved_file(&args.config)
            .map_err(|e| format!("loading {}: {}", args.config.display(), chain(&e)))?;
        run(&args, &cfg).map_err(|e| chain(&e))
    })();
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {name}: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// An error and its causes, `a: b: c`.
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        let t = c.to_string();
        if !s.ends_with(&t) {
            s.push_str(": ");
            s.push_str(&t);
        }
        src = c.source();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mem::MemBus;
    use crate::ports::{Pub, Sub};
    use crate::testing::{Answer, TestClock};
    use crate::time::Mode;
    use shared_types::{ack_flags, topic, NavState, References};

    /// Publishes one `References` per due activation, echoing the newest
    /// navigation depth; asks to stop at `stop_at_ns`.
    struct Echo {
        nav: crate::ports::Latest<NavState>,
        out: Pub<References>,
        observed: u32,
        stop_at_ns: u64,
    }

    impl Echo {
        /// Reading navigation and publishing references on `ctx`.
        fn new(ctx: &RunContext, stop_at_ns: u64) -> Echo {
            Echo {
                nav: crate::ports::Latest::new_plant_state(
                    Sub::open(ctx, topic::NAV_STATE).unwrap(),
                ),
                out: Pub::open(ctx, topic::REFERENCES, ProcessId::Guidance).unwrap(),
                observed: 0,
                stop_at_ns,
            }
        }
    }

    impl PeriodicNode for Echo {
        type Error = RuntimeError;
        fn observe(&mut self, act: &Activation) -> Result<(), RuntimeError> {
            self.observed += 1;
            self.nav.update(act.now_ns)?;
            Ok(())
        }
        fn step(&mut self, act: &Activation, _m: &mut LoopMonitor) -> Result<Flow, RuntimeError> {
            let depth = self.nav.get().map_or(-1.0, |n| n.depth_m);
            self.out
                .publish_with(act.now_ns, act.now_ns, |r| r.depth_m = depth)?;
            Ok(if act.now_ns >= self.stop_at_ns {
                Flow::RequestStop
            } else {
                Flow::Continue
            })
        }
    }

    fn spec(timeout_s: f64) -> LoopSpec {
        LoopSpec {
            process: ProcessId::Guidance,
            name: "echo",
            period_s: 0.1,
            deadline_s: 0.05,
            health_period_s: 1.0,
            tick_timeout_s: timeout_s,
        }
    }

    /// The echo node due every `every` ticks of 0.1 s (its period).
    fn echo(bus: &MemBus, every: u64, timeout_s: f64) -> Periodic<Echo> {
        let ctx = RunContext::in_memory(bus, "t", Mode::Lockstep);
        let node = Echo::new(&ctx, 500_000_000);
        let spec = LoopSpec {
            period_s: 0.1 * every as f64,
            ..spec(timeout_s)
        };
        Periodic::new(&ctx, &spec, node).unwrap()
    }

    /// The echo node on a fresh bus, its clock (READY taken) and its output.
    fn echo_started(every: u64, timeout_s: f64) -> (TestClock, Sub<References>, Periodic<Echo>) {
        let bus = MemBus::new();
        let mut clock = TestClock::new(&bus).unwrap();
        let refs = Sub::<References>::open(&clock.ctx, topic::REFERENCES).unwrap();
        let node = echo(&bus, every, timeout_s);
        clock.answers().unwrap();
        (clock, refs, node)
    }

    const G: u32 = ProcessId::Guidance as u32;

    /// Realtime on the in-memory bus: the same node runs on the wall-clock
    /// timer, one activation per period, each stamped with CLOCK_MONOTONIC,
    /// with no barrier to answer (a stop request is the launcher's business:
    /// it ends realtime processes with SIGTERM).
    #[test]
    fn periodic_node_runs_on_the_realtime_timer() {
        let bus = MemBus::new();
        let ctx = RunContext::in_memory(&bus, "t", Mode::Realtime);
        let refs = Sub::<References>::open(&ctx, topic::REFERENCES).unwrap();
        let node = Echo::new(&ctx, 0);
        let spec = LoopSpec {
            period_s: 0.02,
            deadline_s: 0.01,
            ..spec(5.0)
        };
        let t0 = crate::time::mono_ns();
        let mut p = Periodic::new(&ctx, &spec, node).unwrap();
        for _ in 0..5 {
            // Asked to stop at every step: realtime goes on regardless.
            assert_eq!(p.run_once().unwrap(), Turn::Ran(Flow::RequestStop));
        }
        let mut stamps = Vec::new();
        while let Some(r) = refs.take().unwrap() {
            stamps.push(r.header.stamp_ns);
        }
        assert_eq!(stamps.len(), 5, "{stamps:?}");
        assert!(stamps[0] > t0, "{stamps:?} vs {t0}");
        // One per period: increasing, and five activations span at least
        // four periods of 20 ms (the timer never fires early).
        assert!(stamps.windows(2).all(|w| w[1] > w[0]), "{stamps:?}");
        assert!(
            stamps[4] - stamps[0] >= 4 * 20_000_000 - 1_000_000,
            "{stamps:?}"
        );
        assert_eq!(p.node().observed, 5);
    }

    #[test]
    fn periodic_node_answers_every_tick_and_sees_plant_state_of_its_instant() {
        let bus = MemBus::new();
        let mut clock = TestClock::new(&bus).unwrap();
        let mut nav =
            Pub::<NavState>::open(&clock.ctx, topic::NAV_STATE, ProcessId::Plant).unwrap();
        let refs = Sub::<References>::open(&clock.ctx, topic::REFERENCES).unwrap();
        let mut node = echo(&bus, 1, 5.0);
        // READY before any tick (history keeps it for a late plant).
        assert_eq!(
            clock.answers().unwrap(),
            vec![Answer {
                process: G,
                tick_seq: None,
                flags: 0
            }]
        );
        for k in 0..3u64 {
            let t = k * 100_000_000;
            nav.publish_with(t, t, |n| n.depth_m = k as f64).unwrap();
            clock.tick(t).unwrap();
            assert_eq!(node.run_once().unwrap(), Turn::Ran(Flow::Continue));
            // Plant's state of instant t is visible at the tick of t.
            assert_eq!(refs.take().unwrap().unwrap().depth_m, k as f64);
            assert_eq!(
                clock.tick_answers().unwrap(),
                vec![Answer {
                    process: G,
                    tick_seq: Some(k),
                    flags: 0
                }]
            );
        }
        // Health at the first activation; activations counted.
        assert_eq!(node.monitor().stats().activations, 3);
    }

    #[test]
    fn slower_node_observes_every_tick_but_works_when_due() {
        let (mut clock, refs, mut node) = echo_started(4, 5.0);
        for k in 0..8u64 {
            clock.tick(k * 100_000_000).unwrap();
            node.run_once().unwrap();
        }
        let mut got = Vec::new();
        refs.drain(&mut got).unwrap();
        assert_eq!(got.len(), 2, "due at ticks 0 and 4");
        assert_eq!(node.node().observed, 8);
        assert_eq!(
            clock.tick_answers().unwrap().len(),
            8,
            "every tick answered"
        );
        assert_eq!(node.monitor().stats().activations, 2);
    }

    #[test]
    fn stop_request_and_stop_tick() {
        let (mut clock, _refs, mut node) = echo_started(1, 5.0);
        clock.tick(500_000_000).unwrap();
        assert_eq!(node.run_once().unwrap(), Turn::Ran(Flow::RequestStop));
        let a = clock.tick_answers().unwrap();
        assert_eq!(a.len(), 1);
        assert_eq!(
            a[0].flags & ack_flags::STOP_REQUEST,
            ack_flags::STOP_REQUEST
        );
        clock.stop(600_000_000).unwrap();
        assert_eq!(node.run_once().unwrap(), Turn::Stopped);
        assert_eq!(clock.tick_answers().unwrap()[0].tick_seq, Some(1));
    }

    #[test]
    fn left_out_node_sits_the_tick_out_and_announces_itself() {
        let (mut clock, refs, mut node) = echo_started(1, 0.05);
        clock.participants = !(1 << G);
        clock.tick(0).unwrap();
        // Nothing else comes: after the (short) tick timeout the driver gives up.
        assert!(matches!(
            node.run_once(),
            Err(RuntimeError::ClockTimeout(_))
        ));
        assert!(
            refs.take().unwrap().is_none(),
            "no output at a left-out tick"
        );
        let a = clock.answers().unwrap();
        assert!(
            !a.is_empty() && a.iter().all(|a| a.tick_seq.is_none() && a.process == G),
            "READY instead of an answer: {a:?}"
        );
        // Let back in: waited for from the next tick on.
        clock.participants = u32::MAX;
        clock.tick(100_000_000).unwrap();
        assert_eq!(node.run_once().unwrap(), Turn::Ran(Flow::Continue));
        assert!(refs.take().unwrap().is_some());
        assert_eq!(clock.tick_answers().unwrap()[0].tick_seq, Some(1));
    }

    #[test]
    fn error_chain_names_every_cause() {
        #[derive(Debug, thiserror::Error)]
        #[error("outer")]
        struct Outer(#[source] RuntimeError);
        let e = Outer(RuntimeError::ClockTimeout(1.0));
        assert_eq!(chain(&e), "outer: no tick from plant for 1.0 s");
    }
}
