//! Deadline monitor carried by every periodic loop (ARCHITECTURE.md §6
//! "Deadline monitoring"): activation jitter, execution time, input age, miss counters,
//! `Health` at a fixed period and `DeadlineMiss` at once.
//!
//! In lockstep, input ages are measured on the simulated clock
//! (deterministic); execution times are wall time and are reported, not acted
//! on. In realtime everything is wall time.

use crate::error::RuntimeError;
use crate::ports::Pub;
use crate::run::RunContext;
use crate::time::{mono_ns, Activation};
use hdrhistogram::Histogram;
use shared_types::{
    fixed_str, health_state, miss_kind, str_of, topic, DeadlineMiss, Health, ProcessId,
};

/// Statistics of one loop, also returned for summaries and recorded from
/// its last Health (`loops` in metrics.json).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct LoopStats {
    /// Activations.
    pub activations: u64,
    /// All misses (execution + activation + stale inputs).
    pub misses: u64,
    /// p99 activation lateness, ns.
    pub jitter_p99_ns: u64,
    /// p99 execution, ns.
    pub exec_p99_ns: u64,
    /// Max execution, ns.
    pub exec_max_ns: u64,
}

/// Monitor of one periodic loop.
pub struct LoopMonitor {
    name: [u8; 16],
    process: ProcessId,
    period_ns: u64,
    deadline_ns: u64,
    health_period_ns: u64,
    activations: u64,
    misses: u64,
    jitter: Histogram<u64>,
    exec: Histogram<u64>,
    exec_max_ns: u64,
    input_age_max_ns: u64,
    next_health_ns: u64,
    started_mono: u64,
    stale: Vec<(String, bool)>,
    health: Pub<Health>,
    miss: Pub<DeadlineMiss>,
    /// `--fault slow:` windows of this process (run clock, ns) and the
    /// extra execution time of an activation in one, ns.
    slow: Vec<(u64, u64)>,
    slow_extra_ns: u64,
    /// Extra state reported in Health (degraded, rate ratio).
    pub state: u32,
    /// Rate ratio reported in Health (guidance).
    pub rate_ratio: f64,
}

fn hist() -> Result<Histogram<u64>, RuntimeError> {
    // 1 ns .. 100 s, 3 significant digits.
    Histogram::new_with_bounds(1, 100_000_000_000, 3).map_err(crate::error::ipc_err("histogram"))
}

impl LoopMonitor {
    /// A monitor for loop `name` with period and deadline (ns).
    pub fn new(
        ctx: &RunContext,
        process: ProcessId,
        name: &str,
        period_ns: u64,
        deadline_ns: u64,
        health_period_ns: u64,
    ) -> Result<Self, RuntimeError> {
        Ok(Self {
            name: fixed_str(name),
            process,
            period_ns,
            deadline_ns,
            health_period_ns: health_period_ns.max(1),
            activations: 0,
            misses: 0,
            jitter: hist()?,
            exec: hist()?,
            exec_max_ns: 0,
            input_age_max_ns: 0,
            next_health_ns: 0,
            started_mono: 0,
            stale: Vec::new(),
            health: Pub::open(ctx, topic::HEALTH, process)?,
            miss: Pub::open(ctx, topic::DEADLINE_MISS, process)?,
            slow: ctx
                .faults
                .slow
                .iter()
                .filter(|(p, _, _)| p == process.name())
                .map(|(_, a, b)| (*a, *b))
                .collect(),
            slow_extra_ns: ctx.faults.slow_extra_ns,
            state: health_state::OK,
            rate_ratio: 0.0,
        })
    }

    fn report_miss(
        &mut self,
        now_ns: u64,
        name: [u8; 16],
        kind: u32,
        bound_ns: u64,
        measured_ns: u64,
    ) -> Result<(), RuntimeError> {
        self.misses += 1;
        let process = self.process as u32;
        self.miss.publish_with(now_ns, now_ns, |m| {
            m.name = name;
            m.kind = kind;
            m.bound_ns = bound_ns;
            m.measured_ns = measured_ns;
            m.process = process;
        })?;
        tracing::warn!(
            "deadline miss: {} {} measured {:.3} ms > bound {:.3} ms",
            str_of(&name),
            miss_kind::name(kind),
            measured_ns as f64 / 1e6,
            bound_ns as f64 / 1e6
        );
        Ok(())
    }

    /// Start of an activation.
    pub fn begin(&mut self, act: &Activation, realtime: bool) -> Result<(), RuntimeError> {
        self.activations += 1;
        self.started_mono = mono_ns();
        let _ = self.jitter.record(act.lateness_ns.max(1));
        if realtime && act.lateness_ns > self.deadline_ns {
            let name = self.name;
            self.report_miss(
                act.now_ns,
                name,
                miss_kind::ACTIVATION,
                self.deadline_ns,
                act.lateness_ns,
            )?;
        }
        Ok(())
    }

    /// End of an activation: execution time against the deadline, Health when due.
    pub fn end(&mut self, now_ns: u64) -> Result<(), RuntimeError> {
        if self.slow.iter().any(|(a, b)| (*a..*b).contains(&now_ns)) {
            // `--fault slow:`: the activation works longer, as on an
            // overloaded computer.
            let until = mono_ns() + self.slow_extra_ns;
            while mono_ns() < until {
                std::hint::spin_loop();
            }
        }
        let exec = mono_ns().saturating_sub(self.started_mono);
        let _ = self.exec.record(exec.max(1));
        self.exec_max_ns = self.exec_max_ns.max(exec);
        if exec > self.deadline_ns {
            let name = self.name;
            self.report_miss(now_ns, name, miss_kind::EXECUTION, self.deadline_ns, exec)?;
        }
        if now_ns >= self.next_health_ns {
            self.publish_health(now_ns)?;
            self.next_health_ns = now_ns + self.health_period_ns;
        }
        Ok(())
    }

    /// Records the age of an input against its freshness bound; a miss is
    /// reported when the input becomes stale (once per stale episode).
    /// Returns true when the input is fresh.
    pub fn input_age(
        &mut self,
        now_ns: u64,
        input: &str,
        age_ns: u64,
        bound_ns: u64,
    ) -> Result<bool, RuntimeError> {
        self.input_age_max_ns = self.input_age_max_ns.max(age_ns);
        let stale = age_ns > bound_ns;
        let idx = match self.stale.iter().position(|(n, _)| n == input) {
            Some(i) => i,
            None => {
                self.stale.push((input.to_string(), false));
                self.stale.len() - 1
            }
        };
        if stale && !self.stale[idx].1 {
            self.report_miss(
                now_ns,
                fixed_str(input),
                miss_kind::STALE_INPUT,
                bound_ns,
                age_ns,
            )?;
        }
        self.stale[idx].1 = stale;
        Ok(!stale)
    }

    /// Reports a violated rate separation (Section 5.3).
    pub fn rate_separation_violated(
        &mut self,
        now_ns: u64,
        ratio: f64,
        min_ratio: f64,
    ) -> Result<(), RuntimeError> {
        self.report_miss(
            now_ns,
            fixed_str("rate_separation"),
            miss_kind::RATE_SEPARATION,
            (min_ratio * 1000.0) as u64,
            (ratio * 1000.0) as u64,
        )
    }

    /// Publishes `Health` now.
    pub fn publish_health(&mut self, now_ns: u64) -> Result<(), RuntimeError> {
        let s = self.stats();
        let name = self.name;
        let (period, deadline, age, state, ratio, process) = (
            self.period_ns,
            self.deadline_ns,
            self.input_age_max_ns,
            self.state,
            self.rate_ratio,
            self.process as u32,
        );
        self.health.publish_with(now_ns, now_ns, |h| {
            h.loop_name = name;
            h.period_ns = period;
            h.deadline_ns = deadline;
            h.activations = s.activations;
            h.misses = s.misses;
            h.jitter_p99_ns = s.jitter_p99_ns;
            h.exec_p99_ns = s.exec_p99_ns;
            h.exec_max_ns = s.exec_max_ns;
            h.input_age_max_ns = age;
            h.rate_ratio = ratio;
            h.state = state;
            h.process = process;
        })?;
        self.input_age_max_ns = 0;
        Ok(())
    }

    /// Current statistics.
    pub fn stats(&self) -> LoopStats {
        LoopStats {
            activations: self.activations,
            misses: self.misses,
            jitter_p99_ns: self.jitter.value_at_quantile(0.99),
            exec_p99_ns: self.exec.value_at_quantile(0.99),
            exec_max_ns: self.exec_max_ns,
        }
    }
}
