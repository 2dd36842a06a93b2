//! Faults (`--fault KIND:TARGET@T[+D]`): parsing, the topic and sensor
//! faults written into the run's config (the publishers inject them; the
//! sonar applies and reports the sensor faults), and the process faults the
//! launcher injects itself (kill, stall).

use crate::supervise::{event, on_exit, Spawner, Supervised};
use anyhow::{anyhow, bail, Result};
use netinspect_config::{Config, SensorFaultKind};
use netinspect_runtime::ports::{Pub, Sub};
use netinspect_runtime::RunContext;
use shared_types::{event_code, MissionEvent, ProcessId, TickAck};
use std::time::{Duration, Instant};

/// What a fault does.
#[derive(Debug, Clone, PartialEq)]
pub enum FaultKind {
    /// `kill:PROCESS@T`: SIGKILL; supervision restarts it.
    Kill,
    /// `stall:PROCESS@T+D`: SIGSTOP for D seconds, then SIGCONT. In lockstep
    /// the stalled process leaves the barrier (the rest of the stack goes
    /// on without it) and rejoins when it resumes.
    Stall {
        /// Seconds stopped.
        duration_s: f64,
    },
    /// `drop:TOPIC@T+D`: the publisher of TOPIC sends nothing for D seconds.
    Drop {
        /// Short topic name.
        topic: String,
        /// Seconds.
        duration_s: f64,
    },
    /// `corrupt:frames@T`: the first frame at or after T is corrupted.
    Corrupt {
        /// Short topic name.
        topic: String,
    },
    /// `slow:PROCESS@T+D`: every activation of PROCESS's loop in [T, T + D)
    /// works `faults.slow_extra_exec_s` longer (its monitor spins), as on an
    /// overloaded computer; the monitor reports the overruns.
    Slow {
        /// Seconds.
        duration_s: f64,
    },
    /// `saturate|blank|beams|interference:frames@T+D`: the sonar applies a
    /// sensor fault to every frame it renders in [T, T + D).
    Sensor {
        /// What the fault does to a frame.
        kind: SensorFaultKind,
        /// Seconds.
        duration_s: f64,
    },
}

/// A fault to inject (`--fault KIND:TARGET@T[+D]`).
#[derive(Debug, Clone)]
pub struct Fault {
    /// What it does.
    pub kind: FaultKind,
    /// The process (kill, stall); None for topic faults.
    pub process: Option<ProcessId>,
    /// Run-clock time, s.
    pub at_s: f64,
    /// Already injected.
    pub done: bool,
    /// Its end (stall, drop) already handled.
    pub end_done: bool,
    /// The pid a stall stopped (its end continues only that process).
    pub stalled_pid: Option<u32>,
}

impl Fault {
    /// When a fault with a duration ends, s (None: a kill or a corruption).
    pub fn end_s(&self) -> Option<f64> {
        match &self.kind {
            FaultKind::Stall { duration_s }
            | FaultKind::Slow { duration_s }
            | FaultKind::Drop { duration_s, .. }
            | FaultKind::Sensor { duration_s, .. } => Some(self.at_s + duration_s),
            _ => None,
        }
    }

    /// One line naming the fault (`fault: stall sonar 5 s`).
    pub fn describe(&self) -> String {
        let target = self
            .process
            .map(|p| p.name().to_string())
            .unwrap_or_default();
        match &self.kind {
            FaultKind::Kill => format!("fault: kill {target}"),
            FaultKind::Stall { duration_s } => format!("fault: stall {target} {duration_s} s"),
            FaultKind::Slow { duration_s } => format!("fault: slow {target} {duration_s} s"),
            FaultKind::Drop { topic, duration_s } => format!("fault: drop {topic} {duration_s} s"),
            FaultKind::Corrupt { topic } => format!("fault: corrupt {topic}"),
            FaultKind::Sensor { kind, duration_s } => {
                format!("fault: {kind} frames {duration_s} s")
            }
        }
    }
}

const FAULT_SYNTAX: &str =
    "kill:PROCESS@Ts, stall:PROCESS@Ts+Ds, slow:LOOP@Ts+Ds, drop:TOPIC@Ts+Ds, corrupt:frames@Ts \
or SENSOR:frames@Ts+Ds (PROCESS: sonar, detector, guidance, control; LOOP: plant or a PROCESS; \
TOPIC: frames, measurements, references, forces, nav; SENSOR: saturate, blank, beams, interference)";

fn parse_seconds(s: &str, whole: &str) -> Result<f64> {
    let v: f64 = s
        .trim_end_matches('s')
        .parse()
        .map_err(|_| anyhow!("--fault `{whole}`: `{s}` is not a time in seconds"))?;
    if !(v.is_finite() && v >= 0.0) {
        bail!("--fault `{whole}`: time `{s}` must be >= 0");
    }
    Ok(v)
}

/// Parses `kill:detector@120s`, `stall:sonar@60s+5s`, `drop:frames@200s+10s`,
/// `corrupt:frames@300s`, `saturate:frames@100s+5s` (and `blank`, `beams`,
/// `interference`).
pub fn parse_fault(s: &str) -> Result<Fault> {
    let (kind, rest) = s
        .split_once(':')
        .ok_or_else(|| anyhow!("--fault `{s}`: expected {FAULT_SYNTAX}"))?;
    let (target, when) = rest
        .split_once('@')
        .ok_or_else(|| anyhow!("--fault `{s}`: missing @TIME; expected {FAULT_SYNTAX}"))?;
    let (at, dur) = match when.split_once('+') {
        Some((a, d)) => (a, Some(d)),
        None => (when, None),
    };
    let at_s = parse_seconds(at, s)?;
    let duration = |d: Option<&str>| -> Result<f64> {
        let d = d.ok_or_else(|| {
            anyhow!("--fault `{s}`: missing +DURATION, e.g. {kind}:{target}@{at}+5s")
        })?;
        let v = parse_seconds(d, s)?;
        if v <= 0.0 {
            bail!("--fault `{s}`: duration must be > 0");
        }
        Ok(v)
    };
    let process = || {
        ProcessId::from_name(target)
            .filter(|p| ProcessId::STACK.contains(p) && *p != ProcessId::Plant)
            .ok_or_else(|| {
                anyhow!(
                    "--fault `{s}`: `{target}` is not one of sonar, detector, guidance, control"
                )
            })
    };
    let topic = || {
        if netinspect_config::FAULT_TOPICS
            .iter()
            .any(|(n, _)| *n == target)
        {
            Ok(target.to_string())
        } else {
            Err(anyhow!(
                "--fault `{s}`: `{target}` is not one of frames, measurements, references, forces, nav"
            ))
        }
    };
    let (kind, process) = match kind {
        "kill" => {
            if dur.is_some() {
                bail!("--fault `{s}`: kill takes no duration");
            }
            (FaultKind::Kill, Some(process()?))
        }
        "stall" => (
            FaultKind::Stall {
                duration_s: duration(dur)?,
            },
            Some(process()?),
        ),
        "slow" => {
            let p = ProcessId::from_name(target)
                .filter(|p| netinspect_config::FAULT_PROCESSES.contains(&p.name()))
                .ok_or_else(|| {
                    anyhow!(
                        "--fault `{s}`: `{target}` is not one of plant, sonar, detector, \
                         guidance, control"
                    )
                })?;
            (
                FaultKind::Slow {
                    duration_s: duration(dur)?,
                },
                Some(p),
            )
        }
        "drop" => (
            FaultKind::Drop {
                topic: topic()?,
                duration_s: duration(dur)?,
            },
            None,
        ),
        "corrupt" => {
            if target != "frames" {
                bail!("--fault `{s}`: only frames have a corruption model (corrupt:frames@Ts)");
            }
            (FaultKind::Corrupt { topic: topic()? }, None)
        }
        _ => match kind.parse::<SensorFaultKind>() {
            Ok(sensor) => {
                if target != "frames" {
                    bail!(
                        "--fault `{s}`: a sensor fault acts on the sonar's frames \
                         ({kind}:frames@Ts+Ds), not on `{target}`"
                    );
                }
                (
                    FaultKind::Sensor {
                        kind: sensor,
                        duration_s: duration(dur)?,
                    },
                    None,
                )
            }
            Err(_) => bail!("--fault `{s}`: unknown kind `{kind}`; expected {FAULT_SYNTAX}"),
        },
    };
    Ok(Fault {
        kind,
        process,
        at_s,
        done: false,
        end_done: false,
        stalled_pid: None,
    })
}

/// Writes the topic, sensor and slow-loop faults into the run's config (the publishers
/// and the sonar inject them; the resolved config reproduces the run).
pub fn add_topic_faults(cfg: &mut Config, faults: &[Fault]) {
    for f in faults {
        match &f.kind {
            FaultKind::Drop { topic, duration_s } => {
                cfg.faults.drop.push(netinspect_config::DropFault {
                    topic: topic.clone(),
                    start_s: f.at_s,
                    duration_s: *duration_s,
                })
            }
            FaultKind::Corrupt { topic } => {
                cfg.faults.corrupt.push(netinspect_config::CorruptFault {
                    topic: topic.clone(),
                    at_s: f.at_s,
                })
            }
            FaultKind::Sensor { kind, duration_s } => {
                cfg.faults.sensor.push(netinspect_config::SensorFault {
                    kind: *kind,
                    start_s: f.at_s,
                    duration_s: *duration_s,
                })
            }
            FaultKind::Slow { duration_s } => {
                if let Some(p) = f.process {
                    cfg.faults.slow.push(netinspect_config::SlowFault {
                        process: p.name().to_string(),
                        start_s: f.at_s,
                        duration_s: *duration_s,
                    })
                }
            }
            _ => {}
        }
    }
}

/// Injects the process faults due at run time `sim_s` (and ends the stalls
/// whose time is up); `tick` (lockstep) is the answer service, the tick's
/// sequence and the tick timeout.
#[allow(clippy::too_many_arguments)]
pub(crate) fn inject_faults(
    faults: &mut [Fault],
    sim_s: f64,
    children: &mut [Supervised],
    events: &mut Pub<MissionEvent>,
    ctx: &RunContext,
    now_ns: u64,
    sp: &Spawner,
    tick: Option<(&Sub<TickAck>, u64, Duration)>,
) -> Result<()> {
    for f in faults.iter_mut() {
        if matches!(f.kind, FaultKind::Sensor { .. }) {
            // The sonar applies them and reports the frames it faulted.
            continue;
        }
        let target = f.process.unwrap_or(ProcessId::Launcher);
        if !f.done && sim_s >= f.at_s {
            f.done = true;
            tracing::warn!("{} at {sim_s:.1} s", f.describe());
            event(events, now_ns, event_code::FAULT, target, &f.describe())?;
            let child = f
                .process
                .and_then(|p| children.iter_mut().find(|c| c.process == p));
            match (&f.kind, child) {
                (FaultKind::Kill, Some(c)) => {
                    let _ = c.child.kill();
                    // Reap it now, so the outage starts at this instant on any machine.
                    if let Ok(status) = c.child.wait() {
                        if c.restart_at_ns.is_none() {
                            on_exit(c, status, events, ctx, now_ns, sp)?;
                        }
                    }
                }
                (FaultKind::Stall { .. }, Some(c)) if c.restart_at_ns.is_none() => {
                    // Lockstep: let it finish this tick first, so what it
                    // published before the stall is the same on any machine.
                    if let Some((acks, seq, timeout)) = tick {
                        let start = Instant::now();
                        'ack: while start.elapsed() < timeout {
                            while let Some(a) = acks.take()? {
                                if a.tick_seq == seq && a.process == c.process as u32 {
                                    break 'ack;
                                }
                            }
                            acks.wait(Duration::from_millis(5))?;
                        }
                    }
                    // SAFETY: signalling a child we spawned and have not reaped.
                    unsafe { libc::kill(c.child.id() as libc::pid_t, libc::SIGSTOP) };
                    f.stalled_pid = Some(c.child.id());
                    if !sp.realtime {
                        // The rest of the stack goes on without it.
                        event(
                            events,
                            now_ns,
                            event_code::PARTICIPANT_LEFT,
                            c.process,
                            "participant left (stalled)",
                        )?;
                    }
                }
                _ => {}
            }
        }
        if f.done && !f.end_done && f.end_s().is_some_and(|e| sim_s >= e) {
            f.end_done = true;
            let text = format!("fault end: {}", f.describe().trim_start_matches("fault: "));
            tracing::warn!("{text} at {sim_s:.1} s");
            event(events, now_ns, event_code::FAULT, target, &text)?;
            if let (FaultKind::Stall { .. }, Some(p)) = (&f.kind, f.process) {
                // Only the process the stall stopped: one killed and restarted
                // meanwhile is already running (and back in the barrier).
                if let Some(c) = children.iter_mut().find(|c| {
                    c.process == p
                        && c.restart_at_ns.is_none()
                        && f.stalled_pid == Some(c.child.id())
                }) {
                    // SAFETY: as above.
                    unsafe { libc::kill(c.child.id() as libc::pid_t, libc::SIGCONT) };
                    // Lockstep: hold this tick until it has announced itself.
                    c.awaiting_ready = !sp.realtime;
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_faults_parse() {
        for (text, kind, at, dur) in [
            (
                "saturate:frames@100s+5s",
                SensorFaultKind::Saturate,
                100.0,
                5.0,
            ),
            ("blank:frames@50s+2s", SensorFaultKind::Blank, 50.0, 2.0),
            ("beams:frames@10+30", SensorFaultKind::Beams, 10.0, 30.0),
            (
                "interference:frames@0.8s+1.6s",
                SensorFaultKind::Interference,
                0.8,
                1.6,
            ),
        ] {
            let f = parse_fault(text).unwrap();
            assert_eq!(
                f.kind,
                FaultKind::Sensor {
                    kind,
                    duration_s: dur
                },
                "{text}"
            );
            assert_eq!(f.at_s, at);
            assert_eq!(f.process, None);
        }
    }

    #[test]
    fn bad_faults_are_clear_errors() {
        for (text, expect) in [
            ("melt:frames@3s+1s", "saturate, blank, beams, interference"),
            ("melt:frames@3s+1s", "unknown kind `melt`"),
            ("saturate:frames@3s", "missing +DURATION"),
            ("blank:frames@3s+0s", "duration must be > 0"),
            ("beams:nav@3s+1s", "acts on the sonar's frames"),
            ("interference:frames@-1s+1s", "must be >= 0"),
            ("blank:frames@xs+1s", "is not a time"),
            ("blank:frames", "missing @TIME"),
            ("blank", "expected"),
        ] {
            let e = parse_fault(text).unwrap_err().to_string();
            assert!(e.contains(text), "{e}");
            assert!(e.contains(expect), "{text}: {e}");
        }
        // The existing kinds still parse.
        assert!(parse_fault("kill:detector@60s").is_ok());
        assert!(parse_fault("drop:frames@60s+5s").is_ok());
        assert!(parse_fault("corrupt:frames@60s").is_ok());
    }

    #[test]
    fn resolved_config_reproduces_the_faults() {
        let faults: Vec<Fault> = [
            "saturate:frames@100s+5s",
            "blank:frames@50s+2s",
            "drop:nav@20s+1s",
            "corrupt:frames@30s",
            "kill:detector@60s",
        ]
        .iter()
        .map(|f| parse_fault(f).unwrap())
        .collect();
        let mut cfg = Config::for_scenario(
            "T4",
            &[
                "faults.sensor_random_share=0.01".into(),
                "nav.position_drift_m_per_sqrt_s=0.02".into(),
                "nav.yaw_drift_deg_per_sqrt_s=0.1".into(),
                "scene.map_error_ned_m=[1.5, -0.5]".into(),
            ],
        )
        .unwrap();
        add_topic_faults(&mut cfg, &faults);
        netinspect_config::validate(&cfg).unwrap();
        assert_eq!(
            cfg.faults.sensor,
            vec![
                netinspect_config::SensorFault {
                    kind: SensorFaultKind::Saturate,
                    start_s: 100.0,
                    duration_s: 5.0
                },
                netinspect_config::SensorFault {
                    kind: SensorFaultKind::Blank,
                    start_s: 50.0,
                    duration_s: 2.0
                },
            ]
        );
        let text = cfg.to_toml();
        assert!(text.contains("kind = \"saturate\""), "{text}");
        let dir = std::env::temp_dir().join(format!("netinspect-faults-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("config.resolved.toml");
        std::fs::write(&p, &text).unwrap();
        let back = Config::from_resolved_file(&p).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(back, cfg);
        assert_eq!(back.faults.sensor_random_share, 0.01);
        assert_eq!(back.scene.true_cage_center_ned_m(), [31.5, -0.5]);
        assert_eq!(back.scene.cage_center_ned_m, [30.0, 0.0]);
    }
}
