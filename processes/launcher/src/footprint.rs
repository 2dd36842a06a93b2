//! CPU and memory footprint of the stack's processes, sampled from `/proc`
//! while a run goes on (Linux).
//!
//! - CPU: `utime + stime` of `/proc/<pid>/stat`, as a percentage of one core
//!   over the wall time the process was observed.
//! - Memory: `Rss` and `Pss` of `/proc/<pid>/smaps_rollup`. PSS charges each
//!   shared page (the iceoryx2 segments, the binaries' text) to the processes
//!   mapping it in equal parts, so the sum of PSS over the stack counts
//!   shared memory once; the sum of RSS counts it once per process.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;

/// The footprint of a run (`footprint` in metrics.json).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FootprintSummary {
    /// Samples taken (one a second of wall time).
    pub samples: u64,
    /// Per process name (restarted processes under their one name).
    pub processes: BTreeMap<String, ProcessFootprint>,
    /// Sum over the processes of their CPU share, % of one core.
    pub total_cpu_pct_of_one_core: f64,
    /// Largest per-sample sum of PSS over the processes, MB.
    pub total_pss_max_mb: f64,
    /// Mean per-sample sum of PSS, MB.
    pub total_pss_mean_mb: f64,
    /// Mean summed PSS over the first minute after a 30 s warm-up
    /// (samples 30–89), MB: the baseline of the growth.
    pub total_pss_early_mb: f64,
    /// Mean summed PSS over the last minute (last 60 samples), MB.
    pub total_pss_late_mb: f64,
    /// `total_pss_late_mb − total_pss_early_mb`, MB (issue 18: ≤ 5 MB over an hour).
    pub total_pss_growth_mb: f64,
}

/// The footprint of one process.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProcessFootprint {
    /// CPU time over the wall time it was observed, % of one core.
    pub cpu_pct_of_one_core: f64,
    /// CPU time (user + system), s.
    pub cpu_s: f64,
    /// Largest RSS, MB.
    pub rss_max_mb: f64,
    /// Largest PSS, MB.
    pub pss_max_mb: f64,
    /// Mean PSS, MB.
    pub pss_mean_mb: f64,
}

#[derive(Debug, Default, Clone)]
struct PerProcess {
    cpu_s: f64,
    observed_s: f64,
    rss_max_kib: u64,
    pss_max_kib: u64,
    pss_sum_kib: f64,
    samples: u64,
    /// pid → (cpu seconds, wall instant) at the previous sample.
    last: BTreeMap<u32, (f64, Instant)>,
}

/// Samples the processes of a run.
#[derive(Debug)]
pub struct Footprint {
    procs: BTreeMap<String, PerProcess>,
    clk_tck: f64,
    /// Per-sample totals of PSS, KiB.
    total_pss_max_kib: u64,
    total_pss_sum_kib: f64,
    total_samples: u64,
    started: Instant,
    /// Summed PSS of the samples of the early window, KiB, and their count.
    early_sum_kib: f64,
    early_n: u64,
    /// Summed PSS of the last `LATE_WINDOW` samples, KiB.
    late: std::collections::VecDeque<u64>,
}

/// Samples (seconds) skipped before the early window, and its length.
const WARMUP_SAMPLES: u64 = 30;
const EARLY_WINDOW: u64 = 60;
/// Samples in the late window.
const LATE_WINDOW: usize = 60;

impl Default for Footprint {
    fn default() -> Self {
        Self::new()
    }
}

/// CPU seconds (user + system) of a process.
fn cpu_seconds(pid: u32, clk_tck: f64) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after "(comm) ": state is field 3; utime 14, stime 15.
    let rest = stat.rsplit_once(") ")?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / clk_tck)
}

/// (Rss, Pss) in KiB.
fn rss_pss_kib(pid: u32) -> Option<(u64, u64)> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
    let field = |name: &str| {
        s.lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
    };
    Some((field("Rss:")?, field("Pss:")?))
}

impl Footprint {
    /// An empty sampler.
    pub fn new() -> Self {
        // SAFETY: sysconf only reads a system constant.
        let tck = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
        Self {
            procs: BTreeMap::new(),
            clk_tck: if tck > 0 { tck as f64 } else { 100.0 },
            total_pss_max_kib: 0,
            total_pss_sum_kib: 0.0,
            total_samples: 0,
            started: Instant::now(),
            early_sum_kib: 0.0,
            early_n: 0,
            late: Default::default(),
        }
    }

    /// Takes one sample of every `(name, pid)`.
    pub fn sample(&mut self, pids: &[(&str, u32)]) {
        let now = Instant::now();
        let mut total_pss = 0u64;
        for (name, pid) in pids {
            let p = self.procs.entry((*name).to_string()).or_default();
            if let Some(cpu) = cpu_seconds(*pid, self.clk_tck) {
                if let Some((c0, t0)) = p.last.get(pid) {
                    p.cpu_s += (cpu - c0).max(0.0);
                    p.observed_s += now.duration_since(*t0).as_secs_f64();
                }
                p.last.insert(*pid, (cpu, now));
            }
            if let Some((rss, pss)) = rss_pss_kib(*pid) {
                p.rss_max_kib = p.rss_max_kib.max(rss);
                p.pss_max_kib = p.pss_max_kib.max(pss);
                p.pss_sum_kib += pss as f64;
                p.samples += 1;
                total_pss += pss;
            }
        }
        self.total_pss_max_kib = self.total_pss_max_kib.max(total_pss);
        self.total_pss_sum_kib += total_pss as f64;
        if (WARMUP_SAMPLES..WARMUP_SAMPLES + EARLY_WINDOW).contains(&self.total_samples) {
            self.early_sum_kib += total_pss as f64;
            self.early_n += 1;
        }
        if self.late.len() >= LATE_WINDOW {
            self.late.pop_front();
        }
        self.late.push_back(total_pss);
        self.total_samples += 1;
    }

    /// The summary (`footprint` in metrics.json).
    pub fn summary(&self) -> FootprintSummary {
        let mut per = BTreeMap::new();
        let mut cpu_total = 0.0;
        for (name, p) in &self.procs {
            // Several pids of one name (restarts) are observed in parallel
            // slots; the wall time is that of the longest-lived one.
            let cpu_pct = if p.observed_s > 0.0 {
                100.0 * p.cpu_s / p.observed_s.min(self.started.elapsed().as_secs_f64())
            } else {
                0.0
            };
            cpu_total += cpu_pct;
            per.insert(
                name.clone(),
                ProcessFootprint {
                    cpu_pct_of_one_core: round2(cpu_pct),
                    cpu_s: round2(p.cpu_s),
                    rss_max_mb: round2(p.rss_max_kib as f64 / 1024.0),
                    pss_max_mb: round2(p.pss_max_kib as f64 / 1024.0),
                    pss_mean_mb: round2(if p.samples > 0 {
                        p.pss_sum_kib / p.samples as f64 / 1024.0
                    } else {
                        0.0
                    }),
                },
            );
        }
        let mb = |kib: f64| kib / 1024.0;
        let early = if self.early_n > 0 {
            mb(self.early_sum_kib / self.early_n as f64)
        } else {
            0.0
        };
        let late = if self.late.is_empty() {
            0.0
        } else {
            mb(self.late.iter().sum::<u64>() as f64 / self.late.len() as f64)
        };
        FootprintSummary {
            total_pss_early_mb: round2(early),
            total_pss_late_mb: round2(late),
            total_pss_growth_mb: if self.early_n > 0 {
                round2(late - early)
            } else {
                0.0
            },
            samples: self.total_samples,
            processes: per,
            total_cpu_pct_of_one_core: round2(cpu_total),
            total_pss_max_mb: round2(self.total_pss_max_kib as f64 / 1024.0),
            total_pss_mean_mb: round2(if self.total_samples > 0 {
                self.total_pss_sum_kib / self.total_samples as f64 / 1024.0
            } else {
                0.0
            }),
        }
    }
}

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_this_process() {
        let mut f = Footprint::new();
        let me = std::process::id();
        f.sample(&[("me", me)]);
        // Burn a little CPU so the second sample sees some.
        let mut x = 0u64;
        for i in 0..20_000_000u64 {
            x = x.wrapping_add(i * i);
        }
        assert!(x > 0);
        f.sample(&[("me", me)]);
        let s = f.summary();
        let p = &s.processes["me"];
        assert!(p.rss_max_mb > 0.5, "{s:?}");
        assert!(p.pss_max_mb > 0.1, "{s:?}");
        assert!(p.cpu_s >= 0.0, "{s:?}");
        assert_eq!(s.samples, 2);
    }

    #[test]
    fn a_vanished_pid_is_skipped() {
        let mut f = Footprint::new();
        f.sample(&[("gone", u32::MAX - 1)]);
        assert_eq!(f.summary().processes["gone"].rss_max_mb, 0.0);
    }
}
