//! The `guidance` process: the outer loop. At every activation it takes the
//! navigation state of that instant and the detector outputs published before
//! it, runs [`Guidance`], and publishes the references. It also measures the
//! rate separation of Section 5.3 (inner-loop activations per new
//! measurement) and holds when it falls below `monitor.min_rate_ratio`.

use crate::{step_references, Guidance, GuidanceError, GuidanceEvent, MeasurementInput, NavInput};
use netinspect_config::Config;
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::clock::ns;
use netinspect_runtime::clock::Driver;
use netinspect_runtime::monitor::LoopMonitor;
use netinspect_runtime::ports::{Latest, Pub, Sub};
use netinspect_runtime::{Mode, RunContext, RuntimeError};
use shared_types::*;
use std::collections::VecDeque;
use std::time::Duration;

/// Errors of the guidance process.
#[derive(Debug, thiserror::Error)]
pub enum GuidanceProcessError {
    /// Runtime / IPC failure.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// Guidance law failure.
    #[error(transparent)]
    Guidance(#[from] GuidanceError),
}

/// Measured rate separation: inner-loop activations per second over new
/// measurements per second, over a sliding window.
pub struct RateSeparation {
    window_ns: u64,
    inner: VecDeque<u64>,
    outer: VecDeque<u64>,
}

impl RateSeparation {
    /// A window of `window_s` seconds.
    pub fn new(window_s: f64) -> Self {
        Self {
            window_ns: ns(window_s),
            inner: VecDeque::new(),
            outer: VecDeque::new(),
        }
    }
    fn trim(q: &mut VecDeque<u64>, now: u64, w: u64) {
        while q.front().is_some_and(|t| now.saturating_sub(*t) > w) {
            q.pop_front();
        }
    }
    /// Records inner-loop activations and new measurements seen at `now`.
    pub fn record(&mut self, now_ns: u64, inner: usize, outer: usize) {
        for _ in 0..inner {
            self.inner.push_back(now_ns);
        }
        for _ in 0..outer {
            self.outer.push_back(now_ns);
        }
        Self::trim(&mut self.inner, now_ns, self.window_ns);
        Self::trim(&mut self.outer, now_ns, self.window_ns);
    }
    /// The ratio, or None while there are no measurements in the window.
    pub fn ratio(&self) -> Option<f64> {
        if self.outer.is_empty() {
            None
        } else {
            Some(self.inner.len() as f64 / self.outer.len() as f64)
        }
    }
}

/// Runs the guidance process until the mission ends or a signal arrives.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), GuidanceProcessError> {
    let ctx = RunContext::new(&args.run, "guidance", args.mode)?.with_faults(&cfg.faults);
    let lockstep = args.mode == Mode::Lockstep;
    let period_s = cfg.time.guidance_period_s;
    let mut nav = Latest::new_plant_state(Sub::<NavState>::open(&ctx, topic::NAV_STATE)?);
    let mut meas = Latest::new(Sub::<NetMeasurement>::open(&ctx, topic::NET_MEASUREMENT)?);
    let mut force = Latest::new(Sub::<ForceCommand>::open(&ctx, topic::FORCE_COMMAND)?);
    let mut refs_pub = Pub::<References>::open(&ctx, topic::REFERENCES, ProcessId::Guidance)?;
    let mut ev_pub = Pub::<MissionEvent>::open(&ctx, topic::EVENTS, ProcessId::Guidance)?;
    let mut monitor = LoopMonitor::new(
        &ctx,
        ProcessId::Guidance,
        "guidance",
        ns(period_s),
        ns(period_s * cfg.monitor.deadline_fraction),
        ns(cfg.monitor.health_period_s),
    )?;
    let mut g = Guidance::new(
        &cfg.guidance,
        &cfg.control,
        cfg.scene.post_radius_m(),
        cfg.time.sonar_period_s,
    )?;
    let steps = cfg.mission.kind == "steps";
    let mut driver = if lockstep {
        Driver::lockstep(
            &ctx,
            ProcessId::Guidance,
            Duration::from_secs_f64(cfg.supervision.tick_timeout_s),
        )?
    } else {
        Driver::realtime(period_s, 0)
    };
    driver.ready()?;
    // Rate separation over 5 sonar periods.
    let mut rates = RateSeparation::new(5.0 * cfg.time.sonar_period_s);
    let mut rate_hold = false;
    let stale_ns = ns(cfg.guidance.stale_measurement_periods * cfg.time.sonar_period_s);
    let every = ((cfg.time.guidance_period_s / cfg.time.control_period_s).round() as u64).max(1);
    let mut ratio = 0.0;
    // Run-clock time of the first activation (realtime clocks do not start at 0).
    let mut start_ns: Option<u64> = None;
    loop {
        let act = match driver.wait_next() {
            Ok(a) => a,
            Err(RuntimeError::Shutdown) => break,
            Err(e) => return Err(e.into()),
        };
        if act.stop {
            driver.done()?;
            break;
        }
        let now = act.now_ns;
        let since_start_ns = now.saturating_sub(*start_ns.get_or_insert(now));
        nav.update(now, lockstep)?;
        let new_meas = meas.update(now, lockstep)?;
        let new_force = force.update(now, lockstep)?;
        if lockstep && !act.seq.is_multiple_of(every) {
            driver.done()?;
            continue;
        }
        monitor.begin(&act, !lockstep)?;
        rates.record(now, new_force.len(), new_meas.len());
        if let Some(r) = rates.ratio() {
            ratio = r;
            // Only judge once the window is full of inner-loop activations.
            let violated = since_start_ns > ns(5.0 * cfg.time.sonar_period_s)
                && r < cfg.monitor.min_rate_ratio;
            if violated && !rate_hold {
                monitor.rate_separation_violated(now, r, cfg.monitor.min_rate_ratio)?;
                g.force_hold("rate separation below minimum");
                rate_hold = true;
            } else if !violated && rate_hold {
                g.release_hold();
                rate_hold = false;
            }
        }
        monitor.rate_ratio = ratio;
        if let Some(m) = meas.get() {
            monitor.input_age(
                now,
                "measurement",
                now.saturating_sub(m.header.stamp_ns),
                stale_ns,
            )?;
        }
        let Some(n) = nav.get().copied() else {
            monitor.end(now)?;
            driver.done()?;
            continue;
        };
        let t_s = now as f64 * 1e-9;
        // Velocities older than 1.5 guidance periods (a stopped nav stream)
        // are not integrated into e_d.
        let nav_fresh = now.saturating_sub(n.header.stamp_ns) as f64 * 1e-9 <= 1.5 * period_s;
        let vel = |x: f64| if nav_fresh { x } else { f64::NAN };
        let nav_in = NavInput {
            yaw_rad: n.roll_pitch_yaw_rad[2],
            z_m: n.depth_m,
            u_mps: vel(n.body_velocity_mps[0]),
            v_mps: vel(n.body_velocity_mps[1]),
        };
        if steps {
            let r = step_references(t_s);
            refs_pub.publish_with(now, now, |x| {
                x.surge_mps = r.surge_mps;
                x.sway_mps = r.sway_mps;
                x.yaw_rad = r.yaw_rad;
                x.depth_m = r.depth_m;
                x.yaw_ref_rad = r.yaw_rad;
                x.phase = if t_s >= crate::STEPS_DURATION_S {
                    Phase::Done
                } else {
                    Phase::Steps
                } as u32;
            })?;
        } else {
            let m_in = new_meas.last().map(|m| MeasurementInput {
                stamp_s: m.header.stamp_ns as f64 * 1e-9,
                valid: m.valid == 1,
                alpha_rad: m.alpha_rad,
                distance_m: m.distance_corrected_m,
                ping_yaw_rad: if m.ping_pose_valid == 1 {
                    m.ping_pose[3]
                } else {
                    f64::NAN
                },
            });
            let out = g.step(t_s, &nav_in, m_in.as_ref());
            refs_pub.publish_with(now, now, |x| {
                x.surge_mps = out.refs.surge_mps;
                x.sway_mps = out.refs.sway_mps;
                x.yaw_rad = out.refs.yaw_rad;
                x.depth_m = out.refs.depth_m;
                x.yaw_ref_rad = out.yaw_ref_rad;
                x.distance_error_m = out.distance_error_m;
                x.heading_travelled_rad = out.heading_travelled_rad;
                x.phase = out.phase as u32;
                x.laps = out.laps;
                x.rate_ratio = ratio;
            })?;
            monitor.state = if g.in_hold() {
                health_state::DEGRADED
            } else {
                health_state::OK
            };
            for e in &out.events {
                let (code, value, text) = match e {
                    GuidanceEvent::PhaseChanged { from, to } => (
                        event_code::PHASE,
                        f64::from(*to as u32),
                        format!("guidance: {} -> {}", from.name(), to.name()),
                    ),
                    GuidanceEvent::LapCompleted { laps, depth_m } => (
                        event_code::LAP,
                        f64::from(*laps),
                        format!("guidance: lap {laps} done at {depth_m:.1} m"),
                    ),
                    GuidanceEvent::HoldEntered(r) => (
                        event_code::FAILSAFE_ENTER,
                        0.0,
                        format!("guidance: hold ({r:?})"),
                    ),
                    GuidanceEvent::HoldExited(r) => (
                        event_code::FAILSAFE_EXIT,
                        0.0,
                        format!("guidance: hold released ({r:?})"),
                    ),
                };
                tracing::info!("{text} at {t_s:.1} s");
                ev_pub.publish_with(now, now, |x| {
                    x.code = code;
                    x.value = value;
                    x.process = ProcessId::Guidance as u32;
                    x.text = fixed_str(&text);
                })?;
            }
        }
        monitor.end(now)?;
        driver.done()?;
    }
    Ok(())
}
