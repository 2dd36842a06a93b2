//! Per-stage latency of a running stack, from the headers' `sent_mono_ns`
//! (`CLOCK_MONOTONIC` at publish, one timeline for every process):
//! ping → frame published, frame → measurement, measurement → references,
//! references → force, and ping → force end to end; plus each loop's period
//! jitter and misses from `Health`.
//!
//! [`Analyzer`] is a plain state machine fed with headers: `netinspect
//! latency` feeds it live as an observer (never a lockstep participant, so it
//! cannot slow the stack), the recorder feeds it during a mission so the
//! report carries the same table.

use anyhow::{bail, Result};
use hdrhistogram::Histogram;
use netinspect_runtime::ports::Sub;
use netinspect_runtime::{mono_ns, shutdown, Mode, RunContext};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use shared_types::*;
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::time::Duration;

/// Stage names, in pipeline order.
pub const STAGES: [&str; 6] = [
    "ping_to_frame",
    "frame_to_measurement",
    "detector_processing",
    "measurement_to_references",
    "references_to_force",
    "ping_to_force",
];

struct Chain {
    ping_stamp_ns: u64,
    ping_mono_ns: u64,
    frame_mono_ns: u64,
    frame_pid: u32,
    meas_mono_ns: Option<u64>,
    meas_publish_ns: u64,
    refs: Option<(u64, u64, u32)>,
}

/// The latency summary (`latency` in metrics.json; `netinspect latency
/// --json` adds the run name).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LatencySummary {
    /// Per stage (the names of [`STAGES`]).
    pub stages: BTreeMap<String, StageLatency>,
    /// The last Health of every loop, by `process/loop`.
    pub loops: BTreeMap<String, LoopLatency>,
    /// Lockstep: the wall time of the barrier rounds, by where their tick
    /// falls in the sonar's period (empty in realtime and for an observer):
    /// where a ping's wall time goes (issue 35).
    pub rounds: Vec<RoundLatency>,
}

/// The barrier rounds that start at one offset into the sonar's period
/// (tick to next tick, `CLOCK_MONOTONIC`): the round at offset 0 holds the
/// render, the next the detection.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RoundLatency {
    /// The offset of the round's tick into the sonar period, s.
    pub offset_s: f64,
    /// Median wall time, ns.
    pub p50_ns: u64,
    /// Mean wall time, ns.
    pub mean_ns: u64,
    /// Rounds measured.
    pub n: u64,
}

/// The wall time of each lockstep barrier round, by offset into the ping
/// period.
struct Rounds {
    period_ns: u64,
    barrier_ns: u64,
    by_offset: Vec<Vec<u64>>,
    last: Option<(u64, u64)>,
}

impl Rounds {
    fn on_tick(&mut self, sim_ns: u64, mono_ns: u64) {
        if let Some((s0, m0)) = self.last {
            // Only a round from one tick to the next (a tick the recorder
            // missed, or a stall over several barriers, is not one round).
            if sim_ns == s0 + self.barrier_ns && mono_ns >= m0 && !self.by_offset.is_empty() {
                let last = self.by_offset.len() - 1;
                let k = ((s0 % self.period_ns) / self.barrier_ns) as usize;
                self.by_offset[k.min(last)].push(mono_ns - m0);
            }
        }
        self.last = Some((sim_ns, mono_ns));
    }

    fn summary(&self) -> Vec<RoundLatency> {
        // Every offset, measured or not (n = 0), so the k-th entry is the
        // round k barriers after the ping.
        self.by_offset
            .iter()
            .enumerate()
            .map(|(k, v)| {
                let mut sorted = v.clone();
                sorted.sort_unstable();
                RoundLatency {
                    offset_s: (k as u64 * self.barrier_ns) as f64 * 1e-9,
                    p50_ns: sorted
                        .get(sorted.len().saturating_sub(1) / 2)
                        .copied()
                        .unwrap_or(0),
                    mean_ns: v.iter().sum::<u64>() / (v.len() as u64).max(1),
                    n: v.len() as u64,
                }
            })
            .collect()
    }
}

/// The latency of one stage, ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct StageLatency {
    /// Median.
    pub p50_ns: u64,
    /// 90th percentile.
    pub p90_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// Largest.
    pub max_ns: u64,
    /// Chains measured.
    pub n: u64,
}

/// One loop's period jitter, execution time and misses, from its Health.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LoopLatency {
    /// p99 of the period jitter, ns.
    pub jitter_p99_ns: u64,
    /// Deadline misses.
    pub misses: u64,
    /// Activations.
    pub activations: u64,
    /// p99 of the execution time, ns.
    pub exec_p99_ns: u64,
    /// Longest execution, ns.
    pub exec_max_ns: u64,
    /// Period, ns.
    pub period_ns: u64,
}

/// Trace event (Chrome / Perfetto "X" event).
#[derive(Debug, Clone)]
pub struct TraceEvent {
    /// Stage.
    pub name: &'static str,
    /// Start, `CLOCK_MONOTONIC` ns.
    pub start_ns: u64,
    /// Duration, ns.
    pub dur_ns: u64,
    /// OS pid of the process doing the stage.
    pub pid: u32,
}

/// Latency analyser fed with message headers.
pub struct Analyzer {
    hist: BTreeMap<&'static str, Histogram<u64>>,
    tick_mono: VecDeque<(u64, u64)>,
    frames: BTreeMap<u64, Chain>,
    loops: BTreeMap<String, LoopLatency>,
    trace: Vec<TraceEvent>,
    keep_trace: bool,
    lockstep: bool,
    rounds: Option<Rounds>,
}

impl Analyzer {
    /// A new analyser; `lockstep` tells how to find the mono time of a ping.
    pub fn new(lockstep: bool, keep_trace: bool) -> Result<Self> {
        let mut hist = BTreeMap::new();
        for s in STAGES {
            hist.insert(
                s,
                Histogram::<u64>::new_with_bounds(1, 1_000_000_000_000, 3)?,
            );
        }
        Ok(Self {
            hist,
            tick_mono: VecDeque::new(),
            frames: BTreeMap::new(),
            loops: BTreeMap::new(),
            trace: Vec::new(),
            keep_trace,
            lockstep,
            rounds: None,
        })
    }

    /// Lockstep: also times every barrier round, by its offset into the
    /// sonar's period (`sonar_period_ns`, barriers every `barrier_ns`).
    pub fn with_rounds(mut self, sonar_period_ns: u64, barrier_ns: u64) -> Self {
        if self.lockstep && sonar_period_ns > 0 && barrier_ns > 0 {
            self.rounds = Some(Rounds {
                period_ns: sonar_period_ns,
                barrier_ns,
                by_offset: vec![Vec::new(); sonar_period_ns.div_ceil(barrier_ns) as usize],
                last: None,
            });
        }
        self
    }

    fn rec(&mut self, stage: &'static str, start: u64, end: u64, pid: u32) {
        if end < start {
            return;
        }
        let d = (end - start).max(1);
        if let Some(h) = self.hist.get_mut(stage) {
            let _ = h.record(d);
        }
        if self.keep_trace {
            self.trace.push(TraceEvent {
                name: stage,
                start_ns: start,
                dur_ns: d,
                pid,
            });
        }
    }

    /// A lockstep tick (gives the mono time of each simulated instant).
    pub fn on_tick(&mut self, t: &Tick) {
        if let Some(r) = self.rounds.as_mut() {
            r.on_tick(t.sim_time_ns, t.header.sent_mono_ns);
        }
        self.tick_mono
            .push_back((t.sim_time_ns, t.header.sent_mono_ns));
        if self.tick_mono.len() > 4096 {
            self.tick_mono.pop_front();
        }
    }

    fn ping_mono(&self, stamp_ns: u64) -> Option<u64> {
        if self.lockstep {
            self.tick_mono
                .iter()
                .rev()
                .find(|(s, _)| *s == stamp_ns)
                .map(|(_, m)| *m)
        } else {
            Some(stamp_ns)
        }
    }

    /// A frame header.
    pub fn on_frame(&mut self, h: &Header) {
        let Some(ping) = self.ping_mono(h.stamp_ns) else {
            return;
        };
        self.rec("ping_to_frame", ping, h.sent_mono_ns, h.pid);
        self.frames.insert(
            h.seq,
            Chain {
                ping_stamp_ns: h.stamp_ns,
                ping_mono_ns: ping,
                frame_mono_ns: h.sent_mono_ns,
                frame_pid: h.pid,
                meas_mono_ns: None,
                meas_publish_ns: 0,
                refs: None,
            },
        );
        while self.frames.len() > 64 {
            self.frames.pop_first();
        }
    }

    /// A measurement.
    pub fn on_measurement(&mut self, m: &NetMeasurement) {
        let total = m.stage_ns[stage::TOTAL];
        if let Some(c) = self.frames.get_mut(&m.frame_seq) {
            if c.ping_stamp_ns == m.header.stamp_ns && c.meas_mono_ns.is_none() {
                c.meas_mono_ns = Some(m.header.sent_mono_ns);
                c.meas_publish_ns = m.header.publish_ns;
                let (f, p) = (c.frame_mono_ns, m.header.pid);
                self.rec("frame_to_measurement", f, m.header.sent_mono_ns, p);
                self.rec("detector_processing", f, f + total, p);
            }
        }
    }

    /// References: the first published after a measurement closes its stage.
    pub fn on_references(&mut self, r: &References) {
        let mut recs = Vec::new();
        for c in self.frames.values_mut() {
            if let (Some(mm), None) = (c.meas_mono_ns, c.refs) {
                // Lockstep: published at a later instant of the run's clock;
                // realtime: sent later on CLOCK_MONOTONIC (the processes'
                // publish times are not one clock there).
                let after = if self.lockstep {
                    r.header.publish_ns > c.meas_publish_ns
                } else {
                    r.header.sent_mono_ns > mm
                };
                if after {
                    c.refs = Some((r.header.sent_mono_ns, r.header.publish_ns, r.header.pid));
                    recs.push((
                        "measurement_to_references",
                        mm,
                        r.header.sent_mono_ns,
                        r.header.pid,
                    ));
                }
            }
        }
        for (s, a, b, p) in recs {
            self.rec(s, a, b, p);
        }
    }

    /// Force: the first published after the references closes the chain.
    pub fn on_force(&mut self, f: &ForceCommand) {
        let mut done = Vec::new();
        let mut recs = Vec::new();
        for (seq, c) in &self.frames {
            if let Some((rm, rp, _)) = c.refs {
                let after = if self.lockstep {
                    f.header.publish_ns > rp
                } else {
                    f.header.sent_mono_ns > rm
                };
                if after {
                    recs.push((
                        "references_to_force",
                        rm,
                        f.header.sent_mono_ns,
                        f.header.pid,
                    ));
                    recs.push((
                        "ping_to_force",
                        c.ping_mono_ns,
                        f.header.sent_mono_ns,
                        c.frame_pid,
                    ));
                    done.push(*seq);
                }
            }
        }
        for (s, a, b, p) in recs {
            self.rec(s, a, b, p);
        }
        for s in done {
            self.frames.remove(&s);
        }
    }

    /// Loop health.
    pub fn on_health(&mut self, h: &Health) {
        self.loops.insert(
            loop_key(h),
            LoopLatency {
                jitter_p99_ns: h.jitter_p99_ns,
                misses: h.misses,
                activations: h.activations,
                exec_p99_ns: h.exec_p99_ns,
                exec_max_ns: h.exec_max_ns,
                period_ns: h.period_ns,
            },
        );
    }

    /// The summary (`stages`, `loops`).
    pub fn summary(&self) -> LatencySummary {
        let mut stages = BTreeMap::new();
        for s in STAGES {
            if let Some(h) = self.hist.get(s) {
                stages.insert(
                    s.to_string(),
                    StageLatency {
                        p50_ns: h.value_at_quantile(0.5),
                        p90_ns: h.value_at_quantile(0.9),
                        p99_ns: h.value_at_quantile(0.99),
                        max_ns: h.max(),
                        n: h.len(),
                    },
                );
            }
        }
        LatencySummary {
            stages,
            loops: self.loops.clone(),
            rounds: self
                .rounds
                .as_ref()
                .map(Rounds::summary)
                .unwrap_or_default(),
        }
    }

    /// Chrome / Perfetto trace JSON of the recorded stages.
    pub fn trace_json(&self) -> Value {
        let ev: Vec<Value> = self
            .trace
            .iter()
            .map(|e| {
                json!({"name": e.name, "ph": "X", "ts": e.start_ns as f64 / 1e3, "dur": e.dur_ns as f64 / 1e3,
                       "pid": e.pid, "tid": e.pid, "cat": "netinspect"})
            })
            .collect();
        json!({"traceEvents": ev, "displayTimeUnit": "ms"})
    }
}

/// Human table of a latency summary.
pub fn summary_table(v: &Value) -> String {
    let mut s = format!(
        "{:<28} {:>10} {:>10} {:>10} {:>10} {:>6}\n",
        "stage", "p50 ms", "p90 ms", "p99 ms", "max ms", "n"
    );
    for st in STAGES {
        let r = &v["stages"][st];
        let ms = |k: &str| r[k].as_f64().unwrap_or(f64::NAN) / 1e6;
        s.push_str(&format!(
            "{st:<28} {:>10.3} {:>10.3} {:>10.3} {:>10.3} {:>6}\n",
            ms("p50_ns"),
            ms("p90_ns"),
            ms("p99_ns"),
            ms("max_ns"),
            r["n"]
        ));
    }
    if let Some(o) = v["loops"].as_object() {
        s.push_str(&format!(
            "{:<28} {:>14} {:>8}\n",
            "loop", "jitter p99 ms", "misses"
        ));
        for (k, l) in o {
            s.push_str(&format!(
                "{k:<28} {:>14.3} {:>8}\n",
                l["jitter_p99_ns"].as_f64().unwrap_or(f64::NAN) / 1e6,
                l["misses"]
            ));
        }
    }
    s
}

/// The single running stack of the registry ([`crate::registry`]) when
/// `--run` is not given; stale entries of dead launchers are dropped.
fn find_run() -> Result<String> {
    let dir = crate::registry::dir();
    let runs = crate::registry::list(&dir);
    match runs.as_slice() {
        [one] => Ok(one.run.clone()),
        [] => bail!(
            "no running netinspect stack in the registry {}; pass --run NAME",
            dir.display()
        ),
        many => {
            let names: Vec<String> = many
                .iter()
                .map(|r| {
                    format!(
                        "{} ({}, {}, launcher pid {})",
                        r.run, r.scenario, r.mode, r.launcher_pid
                    )
                })
                .collect();
            bail!(
                "{} stacks are running: {}; pass --run NAME",
                many.len(),
                names.join(", ")
            )
        }
    }
}

/// `netinspect latency`: attaches to a running stack for `duration`.
pub fn attach(run: Option<&str>, duration: Duration, trace: Option<&Path>) -> Result<Value> {
    let run = match run {
        Some(r) => r.to_string(),
        None => find_run()?,
    };
    shutdown::install();
    let ctx = RunContext::new(&run, "latency", Mode::Lockstep)?;
    let ticks = Sub::<Tick>::open_waitable(&ctx, topic::TICK)?;
    let frames = Sub::<SonarFrame>::open(&ctx, topic::SONAR_FRAME)?;
    let meas = Sub::<NetMeasurement>::open(&ctx, topic::NET_MEASUREMENT)?;
    let refs = Sub::<References>::open(&ctx, topic::REFERENCES)?;
    let force = Sub::<ForceCommand>::open_waitable(&ctx, topic::FORCE_COMMAND)?;
    let health = Sub::<Health>::open(&ctx, topic::HEALTH)?;
    // The mode is told by the first tick's flags (or by no tick in 2 s).
    let mut an: Option<Analyzer> = None;
    let start = mono_ns();
    let mut seen_any = false;
    let mut last_traffic = mono_ns();
    while mono_ns() - start < duration.as_nanos() as u64 && !shutdown::requested() {
        // The stack ended: stop early once it has been quiet for 2 s.
        if seen_any && mono_ns() - last_traffic > 2_000_000_000 {
            break;
        }
        let mut tick_batch = Vec::new();
        ticks.drain(&mut tick_batch)?;
        if an.is_none() && (!tick_batch.is_empty() || mono_ns() - start > 2_000_000_000) {
            // Plant ticks in both modes; a realtime tick says so (its stamps
            // are CLOCK_MONOTONIC, no barrier waits).
            let lockstep = tick_batch
                .first()
                .is_some_and(|t| t.flags & tick_flags::REALTIME == 0);
            an = Some(Analyzer::new(lockstep, trace.is_some())?);
        }
        let Some(a) = an.as_mut() else {
            ticks.wait(Duration::from_millis(20))?;
            continue;
        };
        for t in &tick_batch {
            a.on_tick(t);
        }
        while let Some(s) = frames.receive()? {
            a.on_frame(&s.payload().header);
            seen_any = true;
            last_traffic = mono_ns();
        }
        while let Some(m) = meas.take()? {
            a.on_measurement(&m);
        }
        while let Some(r) = refs.take()? {
            a.on_references(&r);
        }
        while let Some(f) = force.take()? {
            a.on_force(&f);
            seen_any = true;
            last_traffic = mono_ns();
        }
        while let Some(h) = health.take()? {
            a.on_health(&h);
        }
        force.wait(Duration::from_millis(5))?;
    }
    // Our node goes; the last one out of the run removes its files.
    drop((ticks, frames, meas, refs, force, health, ctx));
    netinspect_runtime::run::leave_run(&run);
    let Some(a) = an else {
        bail!(
            "run `{run}`: no traffic seen in {:.1} s",
            duration.as_secs_f64()
        );
    };
    if !seen_any {
        bail!("run `{run}`: no frames or force commands seen; is the stack running?");
    }
    if let Some(p) = trace {
        std::fs::write(p, serde_json::to_vec(&a.trace_json())?)?;
    }
    let mut v = serde_json::to_value(a.summary())?;
    v["run"] = json!(run);
    Ok(v)
}

/// `process/loop` of a loop's health (`control/control`): the key of the
/// loop tables.
pub(crate) fn loop_key(h: &Health) -> String {
    format!(
        "{}/{}",
        ProcessId::from_u32(h.process)
            .map(|p| p.name())
            .unwrap_or("unknown"),
        str_of(&h.loop_name)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn barrier_rounds_are_timed_by_their_offset_into_the_ping_period() {
        // Pings every 0.4 s, barriers every 0.1 s: the round at the ping
        // takes 3 ms of wall time, the next 5 ms, the other two 1 ms each.
        let mut a = Analyzer::new(true, false)
            .expect("analyser")
            .with_rounds(400_000_000, 100_000_000);
        let wall_ms = [3, 5, 1, 1];
        let mut mono = 1_000_000_000u64;
        for k in 0..41u64 {
            let t = Tick {
                header: Header {
                    sent_mono_ns: mono,
                    ..Default::default()
                },
                tick_seq: k,
                sim_time_ns: k * 100_000_000,
                ..Default::default()
            };
            a.on_tick(&t);
            mono += wall_ms[(k % 4) as usize] * 1_000_000;
        }
        let r = a.summary().rounds;
        assert_eq!(r.len(), 4);
        for (k, round) in r.iter().enumerate() {
            assert!((round.offset_s - 0.1 * k as f64).abs() < 1e-9, "{round:?}");
            assert_eq!(round.n, 10);
            assert_eq!(round.p50_ns, wall_ms[k] * 1_000_000);
            assert_eq!(round.mean_ns, wall_ms[k] * 1_000_000);
        }
        // An observer (no rounds asked for) and realtime have none.
        assert!(Analyzer::new(false, false)
            .expect("analyser")
            .with_rounds(400_000_000, 100_000_000)
            .summary()
            .rounds
            .is_empty());
    }

    fn hdr(seq: u64, stamp: u64, publish: u64, mono: u64, pid: u32) -> Header {
        Header {
            seq,
            stamp_ns: stamp,
            publish_ns: publish,
            sent_mono_ns: mono,
            source: 0,
            pid,
        }
    }

    fn meas(header: Header, frame_seq: u64, total_ns: u64) -> NetMeasurement {
        let mut m = NetMeasurement {
            header,
            frame_seq,
            ..Default::default()
        };
        m.stage_ns[stage::TOTAL] = total_ns;
        m
    }

    fn refs(header: Header) -> References {
        References {
            header,
            ..Default::default()
        }
    }

    fn force(header: Header) -> ForceCommand {
        ForceCommand {
            header,
            ..Default::default()
        }
    }

    #[test]
    fn chain_of_one_ping() {
        let mut a = Analyzer::new(true, true).unwrap();
        a.on_tick(&Tick {
            header: hdr(0, 800, 800, 1_000, 1),
            sim_time_ns: 800,
            ..Default::default()
        });
        a.on_frame(&hdr(5, 800, 800, 3_000, 2));
        a.on_measurement(&meas(hdr(0, 800, 1000, 10_000, 3), 5, 4_000));
        a.on_references(&refs(hdr(0, 1100, 1100, 12_000, 4)));
        a.on_force(&force(hdr(0, 1200, 1200, 15_000, 5)));
        let s = a.summary();
        // HdrHistogram with 3 significant digits: within 0.1 %.
        let p50 = |k: &str| s.stages[k].p50_ns as f64;
        for (k, want) in [
            ("ping_to_frame", 2_000.0),
            ("frame_to_measurement", 7_000.0),
            ("detector_processing", 4_000.0),
            ("measurement_to_references", 2_000.0),
            ("references_to_force", 3_000.0),
            ("ping_to_force", 14_000.0),
        ] {
            assert!(
                (p50(k) - want).abs() <= want * 1e-3,
                "{k}: {} vs {want}",
                p50(k)
            );
        }
        assert_eq!(a.trace_json()["traceEvents"].as_array().unwrap().len(), 6);
    }

    /// Realtime: a stage closes at the first message *sent* after it on
    /// CLOCK_MONOTONIC, whatever the processes' publish times say (they are
    /// not one clock in realtime).
    #[test]
    fn realtime_chains_follow_the_monotonic_clock() {
        let mut a = Analyzer::new(false, false).unwrap();
        a.on_frame(&hdr(5, 1_000, 1_000, 3_000, 2));
        a.on_measurement(&meas(hdr(0, 1_000, 900_000, 10_000, 3), 5, 4_000));
        // Sent before the measurement, though "published" after it.
        a.on_references(&refs(hdr(0, 0, 2_000_000, 9_000, 4)));
        a.on_references(&refs(hdr(1, 0, 10, 12_000, 4)));
        a.on_force(&force(hdr(0, 0, 5, 11_000, 5)));
        a.on_force(&force(hdr(1, 0, 6, 15_000, 5)));
        let s = a.summary();
        let p50 = |k: &str| s.stages[k].p50_ns as f64;
        assert!(
            (p50("measurement_to_references") - 2_000.0).abs() <= 2.0,
            "{s:?}"
        );
        assert!((p50("references_to_force") - 3_000.0).abs() <= 3.0, "{s:?}");
        assert_eq!(s.stages["ping_to_force"].n, 1);
    }
}
