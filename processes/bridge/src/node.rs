//! The bridge as the run clock's node, and its process.
//!
//! At each barrier instant t it publishes the NavState of the newest
//! telemetry ([`ClockNode::publish_state`]); after every participant
//! answered, it takes control's ForceCommand of t, sends it as pilot input
//! (when engaged), and advances: in realtime by the wall clock; in lockstep
//! with `--vehicle sitl` by asking the simulator to step to t + period
//! (`MAV_CMD_USER_1`, see `netinspect_plant::sitl`) and waiting for its
//! SYSTEM_TIME.

use crate::{Engagement, State, Telemetry};
use netinspect_ardusub::inverse::Model;
use netinspect_ardusub::params::{ParamError, Params, NAMES};
use netinspect_ardusub::t200::Curve;
use netinspect_ardusub::{mode, PilotInput};
use netinspect_config::{Config, VehicleKind};
use netinspect_mavlink::dialect::*;
use netinspect_mavlink::{text_of, Endpoint, Link, LinkError, MavHeader, Msg};
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::ports::{Latest, Pub, Sub};
use netinspect_runtime::time::ns;
use netinspect_runtime::{
    ClockNode, ClockSpec, LoopMonitor, LoopSpec, Mode, RunContext, RunInstant, RuntimeError,
};
use shared_types::{event_code, fixed_str, topic, ForceCommand, MissionEvent, NavState, ProcessId};
use std::time::{Duration, Instant};

/// Errors of the bridge.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// Runtime / IPC failure.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// The MAVLink link.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The autopilot cannot be flown with (named reason).
    #[error("vehicle: {0}")]
    Vehicle(String),
    /// The autopilot's parameters do not allow the force mapping.
    #[error("vehicle parameters: {0}")]
    Params(#[from] ParamError),
    /// Bad arguments or config.
    #[error("{0}")]
    Config(String),
}

/// What the autopilot said of itself at connection.
#[derive(Debug, Clone)]
pub struct VehicleInfo {
    /// Its system id.
    pub sysid: u8,
    /// Armed at the last heartbeat.
    pub armed: bool,
    /// Its mode at the last heartbeat.
    pub mode: u32,
    /// The parameters read.
    pub params: Params,
    /// The pilot gain in effect (PilotGain, else JS_GAIN_DEFAULT).
    pub gain: f64,
    /// A position estimate (LOCAL_POSITION_NED) arrived.
    pub has_position: bool,
    /// Battery voltage, V, and remaining, %, from SYS_STATUS.
    pub battery: Option<(f64, i8)>,
    /// STATUSTEXTs seen while connecting.
    pub texts: Vec<String>,
    /// The newest attitude and position estimate seen while connecting.
    pub attitude: Option<ATTITUDE_DATA>,
    /// See `attitude`.
    pub position: Option<LOCAL_POSITION_NED_DATA>,
}

fn companion_heartbeat() -> Msg {
    Msg::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn command(target: u8, cmd: MavCmd, p: [f32; 7]) -> Msg {
    Msg::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command: cmd,
        target_system: target,
        target_component: 1,
        confirmation: 0,
    })
}

/// Connects: the autopilot's heartbeat (an ArduSub submarine), its
/// parameters, the telemetry rates. Fails with the reason when the vehicle
/// cannot be flown with.
/// `lockstep_sitl`: the simulator's clock stands until asked, so the
/// telemetry of t = 0 is asked for with a step to 0.
pub fn connect(
    link: &mut Link,
    cfg: &Config,
    timeout: Duration,
    lockstep_sitl: bool,
) -> Result<VehicleInfo, BridgeError> {
    let a = &cfg.autopilot;
    let target = u8::try_from(a.autopilot_sysid)
        .map_err(|_| BridgeError::Config("autopilot.autopilot_sysid > 255".into()))?;
    let start = Instant::now();
    let mut last_hb: Option<Instant> = None;
    let mut hb: Option<HEARTBEAT_DATA> = None;
    let mut params = Params::default();
    let mut got = [false; NAMES.len()];
    let mut last_req: Option<Instant> = None;
    let mut gain: Option<f64> = None;
    let mut has_position = false;
    let mut attitude = None;
    let mut position = None;
    let mut battery = None;
    let mut texts = Vec::new();
    let rate_us = (1e6 / a.telemetry_rate_hz) as f32;
    while start.elapsed() < timeout {
        if last_hb.is_none_or(|t| t.elapsed() >= Duration::from_millis(500)) {
            link.send(&companion_heartbeat())?;
            if lockstep_sitl {
                // The simulator's clock stands: its state of t = 0.
                link.send(&command(
                    target,
                    MavCmd::MAV_CMD_USER_1,
                    [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
                ))?;
            }
            last_hb = Some(Instant::now());
        }
        if hb.is_some() && last_req.is_none_or(|t| t.elapsed() >= Duration::from_millis(300)) {
            for (i, name) in NAMES.iter().enumerate() {
                if !got[i] {
                    link.send(&Msg::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                        param_index: -1,
                        target_system: target,
                        target_component: 1,
                        param_id: (*name).into(),
                    }))?;
                }
            }
            for id in [30u32, 32] {
                link.send(&command(
                    target,
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    [id as f32, rate_us, 0.0, 0.0, 0.0, 0.0, 0.0],
                ))?;
            }
            link.send(&command(
                target,
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [1.0, 1e6, 0.0, 0.0, 0.0, 0.0, 0.0],
            ))?;
            last_req = Some(Instant::now());
        }
        let Some((h, m)) = link.recv(Duration::from_millis(50))? else {
            continue;
        };
        if h.system_id != u32::from(target) {
            continue;
        }
        match m {
            Msg::HEARTBEAT(d) if h.component_id == 1 => {
                if d.autopilot != MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
                    || d.mavtype != MavType::MAV_TYPE_SUBMARINE
                {
                    return Err(BridgeError::Vehicle(format!(
                        "system {target} is {:?} / {:?}, not an ArduSub submarine",
                        d.mavtype, d.autopilot
                    )));
                }
                hb = Some(d);
            }
            Msg::PARAM_VALUE(d) => {
                let name = text_of(&d.param_id[..]);
                if let Some(i) = Params::index(&name) {
                    params.set(i, f64::from(d.param_value));
                    got[i] = true;
                }
            }
            Msg::NAMED_VALUE_FLOAT(d) if text_of(&d.name[..]) == "PilotGain" => {
                gain = Some(f64::from(d.value));
            }
            Msg::LOCAL_POSITION_NED(d) => {
                has_position = true;
                position = Some(d);
            }
            Msg::ATTITUDE(d) => attitude = Some(d),
            Msg::SYS_STATUS(d) => {
                battery = Some((f64::from(d.voltage_battery) / 1000.0, d.battery_remaining))
            }
            Msg::STATUSTEXT(d) => texts.push(text_of(&d.text[..])),
            _ => {}
        }
        if hb.is_some() && got.iter().all(|g| *g) && has_position {
            break;
        }
    }
    let Some(hb) = hb else {
        return Err(BridgeError::Vehicle(format!(
            "no heartbeat from system {target} on {} within {:.0} s",
            link.name(),
            timeout.as_secs_f64()
        )));
    };
    let missing: Vec<&str> = NAMES
        .iter()
        .zip(got)
        .filter(|(_, g)| !g)
        .map(|(n, _)| *n)
        .collect();
    if !missing.is_empty() {
        return Err(BridgeError::Vehicle(format!(
            "parameters not read back: {}",
            missing.join(", ")
        )));
    }
    Ok(VehicleInfo {
        sysid: target,
        armed: hb
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
        mode: hb.custom_mode,
        gain: gain.unwrap_or(params.js_gain_default),
        params,
        has_position,
        battery,
        texts,
        attitude,
        position,
    })
}

/// Checks what the force mapping needs; the reason when the vehicle cannot
/// be flown by the stack.
pub fn check(info: &VehicleInfo, cfg: &Config) -> Result<(), BridgeError> {
    info.params.check()?;
    if info.params.sysid_mygcs != f64::from(cfg.autopilot.sysid) {
        return Err(BridgeError::Vehicle(format!(
            "SYSID_MYGCS = {}: ArduSub obeys MANUAL_CONTROL from that system only, the bridge sends as {} (autopilot.sysid)",
            info.params.sysid_mygcs, cfg.autopilot.sysid
        )));
    }
    if !info.has_position {
        return Err(BridgeError::Vehicle(
            "no LOCAL_POSITION_NED: no position or velocity estimate (a DVL), the surge and sway loops cannot run on attitude alone".into(),
        ));
    }
    Ok(())
}

/// What is allowed but costs the stack something (printed by the bridge
/// at connection and by `netinspect vehicle check`).
pub fn advisories(info: &VehicleInfo, cfg: &Config) -> Vec<String> {
    let mut v = Vec::new();
    if info.gain < 1.0 {
        v.push(format!(
            "pilot gain {:.0} %: the stack reaches only that share of each thruster's PWM range (set JS_GAIN_DEFAULT = 1 or raise the gain before engaging)",
            info.gain * 100.0
        ));
    }
    let p = &info.params;
    if p.fs_pilot_timeout_s > cfg.autopilot.link_timeout_s {
        v.push(format!(
            "FS_PILOT_TIMEOUT = {} s: with the uplink cut, ArduSub keeps the last pilot input that long (the bridge's link timeout is {} s)",
            p.fs_pilot_timeout_s, cfg.autopilot.link_timeout_s
        ));
    }
    if p.fs_pilot_input == 2.0 {
        v.push("FS_PILOT_INPUT = 2: a lost link disarms the vehicle (the pilot re-arms to resume); 1 holds neutral and lets the stack resume".into());
    }
    v
}

/// The vehicle behind a MAVLink link as the run clock's node.
pub struct BridgeNode {
    link: Link,
    lockstep_sitl: bool,
    target: u8,
    nav_pub: Pub<NavState>,
    ev_pub: Pub<MissionEvent>,
    force: Latest<ForceCommand>,
    telemetry: Telemetry,
    engagement: Engagement,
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
}

impl BridgeNode {
    /// Opens the link, connects, checks the vehicle.
    pub fn new(ctx: &RunContext, cfg: &Config, mode_: Mode) -> Result<Self, BridgeError> {
        let a = &cfg.autopilot;
        let ep: Endpoint = a
            .endpoint
            .parse()
            .map_err(|e| BridgeError::Config(format!("autopilot.endpoint: {e}")))?;
        let sysid = u8::try_from(a.sysid)
            .map_err(|_| BridgeError::Config("autopilot.sysid > 255".into()))?;
        let compid = u8::try_from(a.compid)
            .map_err(|_| BridgeError::Config("autopilot.compid > 255".into()))?;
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
        let target = u8::try_from(a.autopilot_sysid)
            .map_err(|_| BridgeError::Config("autopilot.autopilot_sysid > 255".into()))?;
        Ok(Self {
            link,
            lockstep_sitl,
            target,
            nav_pub: Pub::<NavState>::open(ctx, topic::NAV_STATE, ProcessId::Plant)?,
            ev_pub: Pub::<MissionEvent>::open(ctx, topic::EVENTS, ProcessId::Plant)?,
            force: Latest::new_plant_state(Sub::<ForceCommand>::open(ctx, topic::FORCE_COMMAND)?),
            telemetry: Telemetry::default(),
            engagement: Engagement::new(engage_mode),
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
        })
    }

    fn connect_now(&mut self) -> Result<(), BridgeError> {
        let a = &self.cfg.autopilot;
        let info = connect(
            &mut self.link,
            &self.cfg,
            Duration::from_secs_f64(a.connect_timeout_s),
            self.lockstep_sitl,
        )?;
        check(&info, &self.cfg)?;
        let now = self.now_ns;
        if let Some(a) = info.attitude.clone() {
            self.telemetry.attitude(a, now);
        }
        if let Some(p) = info.position.clone() {
            self.telemetry.position(p, now);
        }
        // The pilot's state as connect read it (the next heartbeat may be
        // a second away).
        let c = self.engagement.heartbeat(info.armed, info.mode, now);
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

    fn changed(&mut self, c: Option<(State, String)>) -> Result<(), BridgeError> {
        if let Some((s, why)) = c {
            self.event(s, &why)?;
        }
        Ok(())
    }

    /// Takes one message in; a SYSTEM_TIME returns its time_boot_ms.
    fn take(&mut self, h: MavHeader, m: Msg) -> Result<Option<u32>, BridgeError> {
        let now = self.now_ns;
        if h.system_id == self.own_sysid && h.component_id != self.own_compid {
            if let Msg::MANUAL_CONTROL(_) = m {
                let c = self.engagement.foreign_input(now);
                self.changed(c)?;
            }
            return Ok(None);
        }
        if h.system_id != u32::from(self.target) {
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
            }
            Msg::SYSTEM_TIME(d) => return Ok(Some(d.time_boot_ms)),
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
        let up = self
            .telemetry
            .oldest_ns()
            .is_some_and(|t| self.now_ns <= t + self.link_timeout_ns);
        let c = self.engagement.link(up, self.now_ns);
        self.changed(c)
    }

    fn send_input(&mut self, p: PilotInput) -> Result<(), BridgeError> {
        self.link.send(&Msg::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
            target: self.target,
            x: p.x,
            y: p.y,
            z: p.z,
            r: p.r,
            buttons: 0,
        }))?;
        self.sent_inputs += 1;
        self.last_input = p;
        Ok(())
    }

    /// Lockstep with the simulator: step to `target_ns` and wait for its end.
    fn step_sitl(&mut self, target_ns: u64) -> Result<(), BridgeError> {
        let ms = (target_ns / 1_000_000) as u32;
        let ask = command(
            self.target,
            netinspect_mavlink::dialect::MavCmd::MAV_CMD_USER_1,
            [
                (ms >> 16) as f32,
                (ms & 0xffff) as f32,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            ],
        );
        let start = Instant::now();
        let mut asked = Instant::now();
        self.link.send(&ask)?;
        loop {
            if netinspect_runtime::shutdown::requested() {
                return Err(BridgeError::Runtime(RuntimeError::Shutdown));
            }
            if let Some((h, m)) = self.link.recv(Duration::from_millis(20))? {
                if let Some(t) = self.take(h, m)? {
                    if t >= ms {
                        return Ok(());
                    }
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
            State::Waiting | State::Yielded => {}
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
            "bridge: {} pilot inputs sent; {} frames in ({} bad CRC, {} unknown, {} malformed, {} bytes skipped); {} telemetry values refused",
            self.sent_inputs,
            s.frames,
            s.bad_crc,
            s.unknown_id,
            s.malformed,
            s.bytes_skipped,
            self.telemetry.rejected
        );
        Ok(())
    }
}

/// The bridge's run clock: as plant's (the barrier at
/// `time.control_period_s`, the participants the launcher passes).
pub fn clock_spec(args: &ProcessArgs, cfg: &Config) -> Result<ClockSpec, BridgeError> {
    let mut participants = Vec::new();
    for p in &args.participants {
        participants.push(
            ProcessId::from_name(p)
                .ok_or_else(|| BridgeError::Config(format!("unknown participant `{p}`")))?,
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
        pace_while_absent: None,
    })
}

/// Runs the bridge until the mission ends or a signal arrives.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), BridgeError> {
    let spec = clock_spec(args, cfg)?;
    netinspect_runtime::run_clock(args, cfg, &spec, |ctx| BridgeNode::new(ctx, cfg, args.mode))
}
