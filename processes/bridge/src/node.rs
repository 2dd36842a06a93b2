//! The bridge as the run clock's node, and its process.
//!
//! At each barrier instant t it publishes the NavState of the newest
//! telemetry ([`ClockNode::publish_state`]); after every participant
//! answered, it takes control's ForceCommand of t, sends it as pilot input
//! (when engaged), and advances: in realtime by the wall clock; in lockstep
//! with `--vehicle sitl` by asking the simulator to step to t + period
//! (`MAV_CMD_USER_1`, see `netinspect_plant::sitl`) and waiting for its
//! SYSTEM_TIME.

use crate::vehicle::{advisories, check, command, companion_heartbeat, connect};
use crate::{Engagement, Limits, State, Telemetry};
use netinspect_ardusub::inverse::Model;
use netinspect_ardusub::t200::Curve;
use netinspect_ardusub::{mode, PilotInput};
use netinspect_config::{Config, VehicleKind};
use netinspect_mavlink::dialect::*;
use netinspect_mavlink::{endpoint_at, system_id, text_of, Link, MavHeader, Msg};
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::ports::{Latest, Pub, Sub};
use netinspect_runtime::time::ns;
use netinspect_runtime::{
    ClockNode, ClockSpec, LoopMonitor, Mode, RunContext, RunInstant, RuntimeError,
};
use shared_types::{
    event_code, fixed_str, topic, ForceCommand, MissionEvent, NavState, NetMeasurement, ProcessId,
    References,
};
use std::time::{Duration, Instant};

pub use crate::vehicle::BridgeError;

/// The vehicle behind a MAVLink link as the run clock's node.
pub struct BridgeNode {
    link: Link,
    lockstep_sitl: bool,
    target: u8,
    nav_pub: Pub<NavState>,
    ev_pub: Pub<MissionEvent>,
    force: Latest<ForceCommand>,
    /// What the pilot's GCS is shown: the detector's distance and angle,
    /// guidance's phase and lap, the stack's events.
    measurements: Latest<NetMeasurement>,
    references: Latest<References>,
    events: Latest<MissionEvent>,
    last_status_ns: Option<u64>,
    telemetry: Telemetry,
    engagement: Engagement,
    limits: Limits,
    abort_mode: u32,
    /// Aborted while flying: neutral input goes on (ArduSub's SURFACE and
    /// ALT_HOLD read the sticks, and its pilot-input failsafe would disarm
    /// after FS_PILOT_TIMEOUT), until the pilot's own input is seen.
    abort_neutral: bool,
    /// Set once connected (at the first barrier, after the clock's ports
    /// exist: the participants' READY is not missed while connecting).
    model: Option<Model>,
    cfg: Config,
    own_sysid: u32,
    own_compid: u8,
    nav_every_ns: u64,
    force_timeout_ns: u64,
    link_timeout_ns: u64,
    heartbeat_ns: u64,
    last_heartbeat_ns: Option<u64>,
    step_resend: Duration,
    step_timeout: Duration,
    now_ns: u64,
    sent_inputs: u64,
    last_input: PilotInput,
    step_seq: u32,
    other_systems: u64,
}

impl BridgeNode {
    /// Opens the link, connects, checks the vehicle.
    pub fn new(ctx: &RunContext, cfg: &Config, mode_: Mode) -> Result<Self, BridgeError> {
        let a = &cfg.autopilot;
        let ep = endpoint_at("autopilot.endpoint", &a.endpoint).map_err(BridgeError::Config)?;
        let sysid = system_id("autopilot.sysid", a.sysid).map_err(BridgeError::Config)?;
        let compid = system_id("autopilot.compid", a.compid).map_err(BridgeError::Config)?;
        let link = Link::open(&ep, sysid, compid)?;
        let lockstep_sitl = mode_ == Mode::Lockstep && a.vehicle == VehicleKind::Sitl;
        if mode_ == Mode::Lockstep && !lockstep_sitl {
            return Err(BridgeError::Config(
                "a real vehicle runs in realtime only (--realtime)".into(),
            ));
        }
        let engage_mode = mode::from_name(&a.engage_mode).ok_or_else(|| {
            BridgeError::Config(format!("autopilot.engage_mode `{}`", a.engage_mode))
        })?;
        let target = system_id("autopilot.autopilot_sysid", a.autopilot_sysid)
            .map_err(BridgeError::Config)?;
        Ok(Self {
            link,
            lockstep_sitl,
            target,
            nav_pub: Pub::<NavState>::open(ctx, topic::NAV_STATE, ProcessId::Plant)?,
            ev_pub: Pub::<MissionEvent>::open(ctx, topic::EVENTS, ProcessId::Plant)?,
            force: Latest::new_plant_state(Sub::<ForceCommand>::open(ctx, topic::FORCE_COMMAND)?),
            measurements: Latest::new(Sub::<NetMeasurement>::open(ctx, topic::NET_MEASUREMENT)?),
            references: Latest::new(Sub::<References>::open(ctx, topic::REFERENCES)?),
            events: Latest::new(Sub::<MissionEvent>::open(ctx, topic::EVENTS)?),
            last_status_ns: None,
            telemetry: Telemetry::default(),
            engagement: Engagement::new(engage_mode),
            limits: Limits {
                min_battery_v: a.min_battery_v,
                min_battery_pct: a.min_battery_pct,
                cage_center_ned_m: cfg.scene.cage_center_ned_m,
                post_circle_radius_m: cfg.scene.post_circle_diameter_m / 2.0,
                keep_out_m: a.keep_out_m,
            },
            abort_neutral: false,
            abort_mode: if a.abort_action == "surface" {
                mode::SURFACE
            } else {
                mode::ALT_HOLD
            },
            model: None,
            cfg: cfg.clone(),
            own_sysid: u32::from(sysid),
            own_compid: compid,
            nav_every_ns: ns(cfg.time.nav_period_s).max(1),
            force_timeout_ns: ns(cfg.thrusters.command_timeout_s),
            link_timeout_ns: ns(a.link_timeout_s),
            heartbeat_ns: ns(a.heartbeat_period_s),
            last_heartbeat_ns: None,
            step_resend: Duration::from_secs_f64(a.step_resend_s),
            step_timeout: Duration::from_secs_f64(a.step_timeout_s),
            now_ns: 0,
            sent_inputs: 0,
            last_input: PilotInput::NEUTRAL,
            step_seq: 0,
            other_systems: 0,
        })
    }

    fn connect_now(&mut self) -> Result<(), BridgeError> {
        let a = self.cfg.autopilot.clone();
        let info = connect(
            &mut self.link,
            &self.cfg,
            Duration::from_secs_f64(a.connect_timeout_s),
            self.lockstep_sitl,
        )?;
        check(&info, &self.cfg)?;
        let now = self.link_ns();
        if let Some(a) = info.attitude.clone() {
            self.telemetry.attitude(a, now);
        }
        if let Some(p) = info.position.clone() {
            self.telemetry.position(p, now);
        }
        // The pilot's state as connect read it (the next heartbeat may be
        // a second away).
        let c = self.engagement.heartbeat(info.armed, info.mode, now);
        if a.arm && !info.armed {
            // `--arm`, confirmed by the operator: the engage mode, then arm;
            // the stack engages on the heartbeat that shows it armed.
            let engage =
                netinspect_ardusub::mode::from_name(&a.engage_mode).unwrap_or(mode::MANUAL);
            self.link.send(&command(
                self.target,
                MavCmd::MAV_CMD_DO_SET_MODE,
                &[1.0, engage as f32],
            ))?;
            self.link.send(&command(
                self.target,
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                &[1.0],
            ))?;
            self.event(
                State::Waiting,
                &format!(
                    "arming in {} (--arm, confirmed by the operator)",
                    a.engage_mode
                ),
            )?;
        }
        tracing::info!(
            "bridge: ArduSub system {} on {}: {} {}, pilot gain {:.2}; the stack engages when the pilot arms in {}",
            info.sysid,
            self.link.name(),
            mode::name(info.mode),
            if info.armed { "armed" } else { "disarmed" },
            info.gain,
            a.engage_mode
        );
        self.model = Some(Model::new(
            &info.params,
            info.gain,
            Curve::t200(
                self.cfg.thrusters.max_forward_n,
                self.cfg.thrusters.max_reverse_n,
            ),
            self.cfg.thrusters.horizontal_arm_m,
        ));
        for a in advisories(&info, &self.cfg) {
            tracing::warn!("bridge: {a}");
        }
        self.changed(c)
    }

    fn event(&mut self, s: State, why: &str) -> Result<(), BridgeError> {
        tracing::info!("bridge: {:?}: {why}", s);
        let now = self.now_ns;
        self.ev_pub.publish_with(now, now, |e| {
            e.code = event_code::VEHICLE;
            e.process = ProcessId::Plant as u32;
            e.value = s.code();
            e.text = fixed_str(why);
        })?;
        Ok(())
    }

    /// The flight must end for `why`: while the stack flies, ask ArduSub
    /// for the abort mode and tell the pilot; while the pilot has the
    /// vehicle, only never engage again (the pilot's command wins).
    fn abort(&mut self, why: Option<String>) -> Result<(), BridgeError> {
        let Some(why) = why else {
            return Ok(());
        };
        let flying = matches!(self.engagement.state, State::Engaged | State::LinkLost);
        let c = self.engagement.abort(why.clone());
        if c.is_none() {
            return Ok(());
        }
        if flying {
            self.abort_neutral = true;
            self.send_input(PilotInput::NEUTRAL)?;
            self.link.send(&command(
                self.target,
                MavCmd::MAV_CMD_DO_SET_MODE,
                &[1.0, self.abort_mode as f32],
            ))?;
        }
        let text: String = format!("NI abort: {why}").chars().take(50).collect();
        self.link.send(&Msg::STATUSTEXT(STATUSTEXT_DATA {
            severity: MavSeverity::MAV_SEVERITY_CRITICAL,
            text: text.as_str().into(),
        }))?;
        let why = if flying {
            format!("{why}: {} asked", mode::name(self.abort_mode))
        } else {
            format!("{why} (the pilot has the vehicle)")
        };
        self.event(State::Aborted, &why)
    }

    fn changed(&mut self, c: Option<(State, String)>) -> Result<(), BridgeError> {
        if let Some((s, why)) = c {
            self.event(s, &why)?;
        }
        Ok(())
    }

    /// The link's clock: the run time in lockstep, `CLOCK_MONOTONIC` in
    /// realtime (where the harness may run late barriers back to back after
    /// a stall: their instants are not when telemetry arrived).
    fn link_ns(&self) -> u64 {
        if self.lockstep_sitl {
            self.now_ns
        } else {
            netinspect_runtime::mono_ns()
        }
    }

    /// Takes one message in; a SYSTEM_TIME returns its `time_unix_usec`
    /// (the simulator's echo of a step request's number).
    fn take(&mut self, h: MavHeader, m: Msg) -> Result<Option<u64>, BridgeError> {
        let now = self.link_ns();
        if h.system_id == self.own_sysid && h.component_id != self.own_compid {
            if let Msg::MANUAL_CONTROL(_) = m {
                // The pilot's joystick: after an abort too, the pilot wins.
                self.abort_neutral = false;
                let c = self.engagement.foreign_input(now);
                self.changed(c)?;
            }
            return Ok(None);
        }
        if h.system_id != u32::from(self.target) {
            // Another system (a second autopilot, a GCS's own traffic):
            // never the vehicle's state.
            self.other_systems += 1;
            return Ok(None);
        }
        match m {
            Msg::HEARTBEAT(d) if h.component_id == 1 => {
                let armed = d
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                let c = self.engagement.heartbeat(armed, d.custom_mode, now);
                self.changed(c)?;
            }
            Msg::ATTITUDE(d) => self.telemetry.attitude(d, now),
            Msg::LOCAL_POSITION_NED(d) => self.telemetry.position(d, now),
            Msg::NAMED_VALUE_FLOAT(d) if text_of(&d.name[..]) == "PilotGain" => {
                let g = f64::from(d.value);
                if let Some(model) = self.model.as_mut() {
                    if g.is_finite() && g > 0.0 && g <= 1.0 && g != model.gain {
                        tracing::info!("bridge: pilot gain now {g:.2}");
                        model.gain = g;
                    }
                }
            }
            Msg::STATUSTEXT(d) => {
                let t = text_of(&d.text[..]);
                tracing::warn!("bridge: autopilot says: {t}");
                let why = self.limits.statustext(&t);
                self.abort(why)?;
            }
            Msg::SYS_STATUS(d) => {
                let volts =
                    (d.voltage_battery != u16::MAX).then(|| f64::from(d.voltage_battery) / 1e3);
                let pct = (d.battery_remaining >= 0).then(|| f64::from(d.battery_remaining));
                let why = self.limits.battery(volts, pct);
                self.abort(why)?;
            }
            Msg::EKF_STATUS_REPORT(d) => {
                let why = self.limits.ekf(d.flags.bits());
                self.abort(why)?;
            }
            Msg::SYSTEM_TIME(d) => return Ok(Some(d.time_unix_usec)),
            _ => {}
        }
        Ok(None)
    }

    fn drain(&mut self) -> Result<(), BridgeError> {
        while let Some((h, m)) = self.link.recv(Duration::ZERO)? {
            self.take(h, m)?;
        }
        Ok(())
    }

    fn link_check(&mut self) -> Result<(), BridgeError> {
        // Up while both estimates are fresh (lost when either is older
        // than the link timeout).
        let now = self.link_ns();
        let up = self
            .telemetry
            .oldest_ns()
            .is_none_or(|t| now <= t + self.link_timeout_ns);
        if !up {
            tracing::debug!(
                "bridge: telemetry {:?} / {:?} at {}",
                self.telemetry.attitude.as_ref().map(|a| a.1),
                self.telemetry.position.as_ref().map(|p| p.1),
                self.now_ns
            );
        }
        let c = self.engagement.link(up, now);
        self.changed(c)
    }

    fn send_input(&mut self, p: PilotInput) -> Result<(), BridgeError> {
        self.link.send(&netinspect_mavlink::manual_control(
            self.target,
            p.x,
            p.y,
            p.z,
            p.r,
        ))?;
        self.sent_inputs += 1;
        self.last_input = p;
        Ok(())
    }

    fn named(&mut self, name: &str, value: f64) -> Result<(), BridgeError> {
        self.link
            .send(&Msg::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                time_boot_ms: (self.now_ns / 1_000_000) as u32,
                value: value as f32,
                name: name.into(),
            }))?;
        Ok(())
    }

    /// The inspection in the pilot's own GCS (QGroundControl, Cockpit):
    /// NAMED_VALUE_FLOAT `NI_DIST` (m to the net), `NI_ALPHA` (deg), each
    /// measurement; `NI_PHASE`, `NI_LAP` once a second; the stack's phase
    /// changes, laps, failsafes and faults as STATUSTEXT.
    fn gcs_telemetry(&mut self, now_ns: u64) -> Result<(), BridgeError> {
        for m in self.measurements.update(now_ns)? {
            if m.valid != 0 {
                self.named("NI_DIST", m.distance_corrected_m)?;
                self.named("NI_ALPHA", m.alpha_rad.to_degrees())?;
            }
        }
        self.references.update(now_ns)?;
        if self
            .last_status_ns
            .is_none_or(|t| now_ns >= t + 1_000_000_000)
        {
            if let Some(r) = self.references.get().copied() {
                self.named("NI_PHASE", f64::from(r.phase))?;
                self.named("NI_LAP", f64::from(r.laps))?;
                self.last_status_ns = Some(now_ns);
            }
        }
        for e in self.events.update(now_ns)? {
            let severity = match e.code {
                event_code::FAILSAFE_ENTER | event_code::FAULT | event_code::RECOVERY => {
                    MavSeverity::MAV_SEVERITY_WARNING
                }
                event_code::PHASE | event_code::LAP | event_code::FAILSAFE_EXIT => {
                    MavSeverity::MAV_SEVERITY_INFO
                }
                _ => continue,
            };
            let text = shared_types::str_of(&e.text);
            let text: String = format!("NI {text}").chars().take(50).collect();
            self.link.send(&Msg::STATUSTEXT(STATUSTEXT_DATA {
                severity,
                text: text.as_str().into(),
            }))?;
        }
        Ok(())
    }

    /// Lockstep with the simulator: step to `target_ns` and wait for its end.
    fn step_sitl(&mut self, target_ns: u64) -> Result<(), BridgeError> {
        let ms = (target_ns / 1_000_000) as u32;
        // Numbered 1, 2, … (below 2^24, exact in an f32); 0 is the probe's.
        self.step_seq = self.step_seq % 16_777_215 + 1;
        let seq = self.step_seq;
        let ask = command(
            self.target,
            netinspect_mavlink::dialect::MavCmd::MAV_CMD_USER_1,
            &[(ms >> 16) as f32, (ms & 0xffff) as f32, 0.0, seq as f32],
        );
        let start = Instant::now();
        let mut asked = Instant::now();
        self.link.send(&ask)?;
        loop {
            if netinspect_runtime::shutdown::requested() {
                return Err(BridgeError::Runtime(RuntimeError::Shutdown));
            }
            if let Some((h, m)) = self.link.recv(Duration::from_millis(20))? {
                if self.take(h, m)? == Some(u64::from(seq)) {
                    return Ok(());
                }
            }
            if start.elapsed() > self.step_timeout {
                return Err(BridgeError::Vehicle(format!(
                    "the simulator did not step to {:.1} s within {:.0} s",
                    target_ns as f64 / 1e9,
                    self.step_timeout.as_secs_f64()
                )));
            }
            if asked.elapsed() > self.step_resend {
                self.link.send(&ask)?;
                asked = Instant::now();
            }
        }
    }
}

impl ClockNode for BridgeNode {
    type Error = BridgeError;

    fn publish_state(&mut self, at: RunInstant) -> Result<(), BridgeError> {
        self.now_ns = at.run_ns;
        if self.model.is_none() {
            self.connect_now()?;
        }
        if !self.lockstep_sitl {
            self.drain()?;
        } else if at.elapsed_ns == 0 {
            // The state of t = 0.
            self.step_sitl(0)?;
        }
        self.link_check()?;
        if self.engagement.state != State::LinkLost
            && at.elapsed_ns.is_multiple_of(self.nav_every_ns)
        {
            if let Some(nav) = self.telemetry.nav_state() {
                self.nav_pub.publish(nav, at.run_ns, at.run_ns)?;
                if self.engagement.state == State::Engaged {
                    let p = nav.position_ned_m;
                    let why = self.limits.keep_out([p[0], p[1]]);
                    self.abort(why)?;
                }
            }
        }
        Ok(())
    }

    fn step(
        &mut self,
        at: RunInstant,
        period_ns: u64,
        _monitor: &mut LoopMonitor,
    ) -> Result<(), BridgeError> {
        self.now_ns = at.run_ns;
        self.force.update(at.run_ns)?;
        self.gcs_telemetry(at.run_ns)?;
        if self
            .last_heartbeat_ns
            .is_none_or(|t| at.run_ns >= t + self.heartbeat_ns)
        {
            self.link.send(&companion_heartbeat())?;
            self.last_heartbeat_ns = Some(at.run_ns);
        }
        match self.engagement.state {
            State::Engaged => {
                let tau = match self.force.get() {
                    Some(f)
                        if at.run_ns.saturating_sub(f.header.stamp_ns) <= self.force_timeout_ns =>
                    {
                        [f.tau_surge_n, f.tau_sway_n, f.tau_heave_n, f.tau_yaw_nm]
                    }
                    _ => [0.0; 4],
                };
                let p = self
                    .model
                    .as_ref()
                    .map_or(PilotInput::NEUTRAL, |m| m.pilot_for(tau));
                self.send_input(p)?;
            }
            // Neutral while the link is down: if the uplink still works,
            // the vehicle stops at once (ArduSub would keep the last input
            // until its pilot-input failsafe).
            State::LinkLost => self.send_input(PilotInput::NEUTRAL)?,
            State::Aborted if self.abort_neutral => self.send_input(PilotInput::NEUTRAL)?,
            State::Waiting | State::Yielded | State::Aborted => {}
        }
        if self.lockstep_sitl {
            self.step_sitl(at.run_ns + period_ns)?;
        }
        Ok(())
    }

    fn finish(&mut self, _end: RunInstant, _monitor: &mut LoopMonitor) -> Result<(), BridgeError> {
        if self.engagement.state == State::Engaged {
            self.send_input(PilotInput::NEUTRAL)?;
        }
        let s = self.link.stats;
        tracing::info!(
            "bridge: {} pilot inputs sent; {} frames in ({} bad CRC, {} unknown, {} malformed, {} bytes skipped, {} from other systems); {} telemetry values refused",
            self.sent_inputs,
            s.frames,
            s.bad_crc,
            s.unknown_id,
            s.malformed,
            s.bytes_skipped,
            self.other_systems,
            self.telemetry.rejected
        );
        Ok(())
    }
}

/// Runs the bridge until the mission ends or a signal arrives.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), BridgeError> {
    // The run clock as plant's (`ClockSpec::of_run`).
    let spec = ClockSpec::of_run(args, cfg, None)?;
    netinspect_runtime::run_clock(args, cfg, &spec, |ctx| BridgeNode::new(ctx, cfg, args.mode))
}
