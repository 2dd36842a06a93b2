//! The `control` process: the inner loops at 10 Hz. At every activation it
//! takes the navigation state of that instant and the references guidance
//! published before it, runs [`InnerLoops`], and publishes the force command.
//! References older than `control.references_timeout_s` put it in safe hold.

use crate::{surge_accel_ff, ControlError, HoldTransition, InnerLoops, NavInput, RefInput};
use netinspect_config::Config;
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::clock::ns;
use netinspect_runtime::clock::Driver;
use netinspect_runtime::monitor::LoopMonitor;
use netinspect_runtime::ports::{Latest, Pub, Sub};
use netinspect_runtime::{mono_ns, Mode, RunContext, RuntimeError};
use shared_types::*;
use std::time::Duration;

/// Errors of the control process.
#[derive(Debug, thiserror::Error)]
pub enum ControlProcessError {
    /// Runtime / IPC failure.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// Control law failure.
    #[error(transparent)]
    Control(#[from] ControlError),
}

/// Runs the control process until the mission ends or a signal arrives.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), ControlProcessError> {
    let ctx = RunContext::new(&args.run, "control", args.mode)?.with_faults(&cfg.faults);
    let lockstep = args.mode == Mode::Lockstep;
    let period_s = cfg.time.control_period_s;
    let mut nav = Latest::new_plant_state(Sub::<NavState>::open(&ctx, topic::NAV_STATE)?);
    let mut refs = Latest::new(Sub::<References>::open(&ctx, topic::REFERENCES)?);
    let mut force_pub = Pub::<ForceCommand>::open(&ctx, topic::FORCE_COMMAND, ProcessId::Control)?;
    let mut ev_pub = Pub::<MissionEvent>::open(&ctx, topic::EVENTS, ProcessId::Control)?;
    let mut monitor = LoopMonitor::new(
        &ctx,
        ProcessId::Control,
        "control",
        ns(period_s),
        ns(period_s * cfg.monitor.deadline_fraction),
        ns(cfg.monitor.health_period_s),
    )?;
    let mut loops = InnerLoops::new(&cfg.control, &cfg.vehicle, period_s)?;
    loops.set_planar_force_limit(
        4.0 * std::f64::consts::FRAC_1_SQRT_2
            * cfg.thrusters.max_forward_n.min(cfg.thrusters.max_reverse_n),
    );
    let mut driver = if lockstep {
        Driver::lockstep(
            &ctx,
            ProcessId::Control,
            Duration::from_secs_f64(cfg.supervision.tick_timeout_s),
        )?
    } else {
        Driver::realtime(period_s, 0)
    };
    driver.ready()?;
    let timeout_ns = ns(cfg.control.references_timeout_s);
    let extra = Duration::from_secs_f64(cfg.monitor.control_extra_exec_s);
    let mut hold_reported = false;
    let mut last_ref: Option<References> = None;
    let mut prev_ref: Option<References> = None;
    // Run-clock time of the first activation (realtime clocks do not start at 0).
    let mut start_ns: Option<u64> = None;
    let mut current_ned_mps = [0.0_f64; 2];
    let mut last_nav_stamp_ns: Option<u64> = None;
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
        monitor.begin(&act, !lockstep)?;
        let now = act.now_ns;
        let since_start_ns = now.saturating_sub(*start_ns.get_or_insert(now));
        // The current observer compares consecutive navigation samples one
        // control period apart; anything else (no new sample, a gap after a
        // stall or a dropped topic) restarts it instead.
        let mut nav_step_ok = false;
        if let Some(n) = nav.update(now, lockstep)?.last() {
            let stamp = n.header.stamp_ns;
            nav_step_ok = last_nav_stamp_ns.is_some_and(|s: u64| {
                let gap = stamp.saturating_sub(s) as f64 * 1e-9;
                gap > 0.5 * period_s && gap < 1.5 * period_s
            });
            last_nav_stamp_ns = Some(stamp);
        }
        loops.set_nav_step_ok(nav_step_ok);
        let mut new_ref = false;
        for fresh in refs.update(now, lockstep)? {
            prev_ref = last_ref;
            last_ref = Some(fresh);
            new_ref = true;
        }
        let r = refs.get().copied();
        let age_ns = r
            .map(|r| now.saturating_sub(r.header.stamp_ns))
            .unwrap_or(u64::MAX);
        // Before guidance's first references can have arrived (start-up),
        // missing references are expected, not a failure.
        let startup = r.is_none() && since_start_ns < timeout_ns;
        if !startup {
            monitor.input_age(now, "references", age_ns.min(u64::MAX / 2), timeout_ns)?;
        }
        if let Some(n) = nav.get().copied() {
            let input = NavInput {
                yaw_rad: n.roll_pitch_yaw_rad[2],
                r_radps: n.body_rate_radps[2],
                u_mps: n.body_velocity_mps[0],
                v_mps: n.body_velocity_mps[1],
                w_mps: n.body_velocity_mps[2],
                z_m: n.depth_m,
            };
            let ref_in = r.map(|r| RefInput {
                surge_mps: r.surge_mps,
                sway_mps: r.sway_mps,
                yaw_rad: r.yaw_rad,
                depth_m: r.depth_m,
            });
            let age_s = if r.is_some() {
                age_ns as f64 * 1e-9
            } else {
                f64::INFINITY
            };
            // The two newest references, when they are a usable interval
            // apart: rates of ψ_d (piecewise linear, Eq. 6.7) and of v_d
            // (guidance ramps it up) for the feed-forward terms.
            let pair = match (last_ref, prev_ref) {
                (Some(cur), Some(prev)) => {
                    let dt = cur.header.stamp_ns.saturating_sub(prev.header.stamp_ns) as f64 * 1e-9;
                    (dt > 0.0 && dt < 1.0).then_some((cur, prev, dt))
                }
                _ => None,
            };
            let rate = match pair {
                Some((cur, prev, dt)) if cfg.control.yaw_rate_feedforward => {
                    let d = (cur.yaw_rad - prev.yaw_rad + std::f64::consts::PI)
                        .rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                    d / dt
                }
                _ => 0.0,
            };
            loops.set_yaw_rate_ff(rate);
            // v̇_d bounded by the ramp limit; the steps down (laps, holds)
            // are not accelerations to feed forward.
            let a_max = cfg.guidance.sway_accel_limit_mps2;
            // Accelerations only at the step their reference arrived.
            let accel = match pair {
                Some((cur, prev, dt))
                    if new_ref
                        && cfg.control.sway_accel_feedforward
                        && cur.sway_mps.abs() > prev.sway_mps.abs() =>
                {
                    ((cur.sway_mps - prev.sway_mps) / dt).clamp(-a_max, a_max)
                }
                _ => 0.0,
            };
            loops.set_sway_accel_ff(accel);
            let g = &cfg.guidance;
            let accel_u = match pair {
                Some((cur, prev, dt)) if new_ref && cfg.control.surge_accel_feedforward => {
                    surge_accel_ff(
                        prev.surge_mps,
                        cur.surge_mps,
                        dt,
                        cur.phase == Phase::Approach as u32 && prev.phase == Phase::Approach as u32,
                        g.surge_accel_limit_mps2,
                        2.0 * g.approach_brake_mps2,
                    )
                }
                _ => 0.0,
            };
            loops.set_surge_accel_ff(accel_u);
            let out = loops.step(&input, ref_in.as_ref(), age_s, period_s)?;
            if !extra.is_zero() {
                // Test hook: an artificially slow loop (deadline monitor tests).
                let until = mono_ns() + extra.as_nanos() as u64;
                while mono_ns() < until {
                    std::hint::spin_loop();
                }
            }
            force_pub.publish_with(now, now, |f| {
                f.tau_surge_n = out.tau[0];
                f.tau_sway_n = out.tau[1];
                f.tau_heave_n = out.tau[2];
                f.tau_yaw_nm = out.tau[3];
                f.references_age_ns = age_ns.min(u64::MAX / 2);
                f.saturated_mask = out.saturated_mask;
                f.safe_hold = u32::from(out.safe_hold);
            })?;
            let report = match out.transition {
                Some(HoldTransition::Entered) if startup => None,
                Some(HoldTransition::Entered) => {
                    hold_reported = true;
                    out.transition
                }
                Some(HoldTransition::Exited) if hold_reported => {
                    hold_reported = false;
                    out.transition
                }
                _ => None,
            };
            if let Some(tr) = report {
                let (code, text) = match tr {
                    HoldTransition::Entered => (
                        event_code::FAILSAFE_ENTER,
                        "control: references stale, holding depth and heading",
                    ),
                    HoldTransition::Exited => {
                        (event_code::FAILSAFE_EXIT, "control: references fresh again")
                    }
                };
                tracing::info!("{text} at {:.1} s", now as f64 * 1e-9);
                ev_pub.publish_with(now, now, |e| {
                    e.code = code;
                    e.process = ProcessId::Control as u32;
                    e.value = age_ns.min(u64::MAX / 2) as f64 * 1e-9;
                    e.text = fixed_str(text);
                })?;
            }
            current_ned_mps = out.current_ned_mps;
            monitor.state = if out.safe_hold {
                health_state::DEGRADED
            } else {
                health_state::OK
            };
        }
        monitor.end(now)?;
        driver.done()?;
    }
    if cfg.control.current_observer.enabled {
        tracing::info!(
            "control: current estimate at exit V_N {:.3} m/s, V_E {:.3} m/s",
            current_ned_mps[0],
            current_ned_mps[1]
        );
    }
    Ok(())
}
