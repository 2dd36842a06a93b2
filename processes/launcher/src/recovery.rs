//! Did the stack recover from each fault it was given (issue 18's soak)?
//! A fault is recovered when, after its end (a kill: its instant), the
//! recorder has seen a valid measurement, references and a force command
//! stamped later: the whole chain sonar → detector → guidance → control
//! works again. `metrics.json` lists each fault with the seconds it took.

use crate::faults::{Fault, FaultKind};
use serde::{Deserialize, Serialize};
use shared_types::time::{ns_to_s, s_to_ns};

/// One fault and its recovery (`faults` in metrics.json).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FaultRecovery {
    /// What was done (`fault: kill detector`, …).
    pub fault: String,
    /// When it began and ended, s from the start of the run.
    pub at_s: f64,
    /// End (a kill: the same instant).
    pub end_s: f64,
    /// Seconds from the end until the chain worked again; None: not within the run.
    pub recovered_after_s: Option<f64>,
}

#[derive(Debug)]
struct Watched {
    out: FaultRecovery,
    end_ns: u64,
    meas_ns: Option<u64>,
    refs_ns: Option<u64>,
    force_ns: Option<u64>,
}

/// Watches the messages after each fault.
#[derive(Debug, Default)]
pub struct RecoveryWatch {
    items: Vec<Watched>,
}

impl RecoveryWatch {
    /// The faults of a run; their times are seconds from `origin_ns` (the
    /// run's clock: 0 in lockstep, CLOCK_MONOTONIC at launch in realtime).
    pub fn new(faults: &[Fault], origin_ns: u64) -> Self {
        let items = faults
            .iter()
            .filter(|f| !matches!(f.kind, FaultKind::Corrupt { .. }))
            .map(|f| {
                let end_s = f.end_s().unwrap_or(f.at_s);
                Watched {
                    out: FaultRecovery {
                        fault: f.describe(),
                        at_s: f.at_s,
                        end_s,
                        recovered_after_s: None,
                    },
                    end_ns: origin_ns.saturating_add(s_to_ns(end_s)),
                    meas_ns: None,
                    refs_ns: None,
                    force_ns: None,
                }
            })
            .collect();
        Self { items }
    }

    fn note(&mut self, stamp_ns: u64, pick: impl Fn(&mut Watched) -> &mut Option<u64>) {
        for w in &mut self.items {
            if stamp_ns > w.end_ns {
                pick(w).get_or_insert(stamp_ns);
            }
        }
    }

    /// A measurement (its ping time); only valid ones count.
    pub fn on_measurement(&mut self, stamp_ns: u64, valid: bool) {
        if valid {
            self.note(stamp_ns, |w| &mut w.meas_ns);
        }
    }

    /// References (their publish time).
    pub fn on_references(&mut self, publish_ns: u64) {
        self.note(publish_ns, |w| &mut w.refs_ns);
    }

    /// A force command (its publish time).
    pub fn on_force(&mut self, publish_ns: u64) {
        self.note(publish_ns, |w| &mut w.force_ns);
    }

    /// Every fault and its recovery.
    pub fn summary(&self) -> Vec<FaultRecovery> {
        self.items
            .iter()
            .map(|w| {
                let mut o = w.out.clone();
                if let (Some(a), Some(b), Some(c)) = (w.meas_ns, w.refs_ns, w.force_ns) {
                    let t = a.max(b).max(c);
                    o.recovered_after_s = Some((ns_to_s(t - w.end_ns) * 1000.0).round() / 1000.0);
                }
                o
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fault_is_recovered_when_the_whole_chain_works_after_its_end() {
        let f = crate::parse_fault("stall:sonar@10s+5s").unwrap();
        let mut w = RecoveryWatch::new(&[f], 1_000_000_000);
        // Before the end (1 s + 15 s = 16 s): does not count.
        w.on_measurement(15_000_000_000, true);
        w.on_references(15_500_000_000);
        w.on_force(15_600_000_000);
        assert_eq!(w.summary()[0].recovered_after_s, None);
        // After: an invalid measurement does not count, a valid one does.
        w.on_references(16_100_000_000);
        w.on_force(16_200_000_000);
        w.on_measurement(16_500_000_000, false);
        assert_eq!(w.summary()[0].recovered_after_s, None);
        w.on_measurement(17_000_000_000, true);
        let s = &w.summary()[0];
        assert_eq!(s.recovered_after_s, Some(1.0));
        assert_eq!((s.at_s, s.end_s), (10.0, 15.0));
        assert!(s.fault.contains("stall sonar"), "{}", s.fault);
    }
}
