//! `netinspect-sitl`: the plant's dynamics behind a MAVLink endpoint that
//! behaves as the subset of ArduSub the vehicle bridge relies on, for tests
//! and for users without a vehicle (issue 32). Each behaviour follows
//! ArduSub's source (ArduPilot `master`):
//!
//! - HEARTBEAT at 1 Hz: type SUBMARINE, autopilot ARDUPILOTMEGA, base mode
//!   0x51 (+ 0x80 armed), the mode number as `custom_mode`, system status
//!   STANDBY / ACTIVE / CRITICAL in a failsafe (`GCS_Mavlink.cpp`).
//! - MANUAL_CONTROL obeyed only from system `SYSID_MYGCS` with `target` =
//!   this vehicle, else dropped silently (`GCS_Mavlink.cpp`,
//!   `handle_message` MAVLINK_MSG_ID_MANUAL_CONTROL); through
//!   `transform_manual_control_to_rc_override`, MANUAL mode and the
//!   vectored-6DOF mixer to PWM (crate `netinspect-ardusub`), through the
//!   T200 curve to each thruster's force, into the plant's dynamics.
//!   Disarmed, or in a mode other than MANUAL, the motors idle at 1500 µs.
//! - Pilot-input failsafe (`failsafe.cpp`, `failsafe_pilot_input_check`):
//!   no accepted MANUAL_CONTROL for `FS_PILOT_TIMEOUT` (3 s) → CRITICAL
//!   "Lost manual control", neutral input, and with `FS_PILOT_INPUT` = 2
//!   (the default) disarm. (ArduSub's own SITL build compiles this check
//!   out; the vehicle has it, so this simulator keeps it.)
//! - COMMAND_LONG: ARM_DISARM (400), DO_SET_MODE (176), SET_MESSAGE_INTERVAL
//!   (511, per message, µs; −1 stops it, 0 the default) answered with
//!   COMMAND_ACK; SET_MODE (11); PARAM_REQUEST_READ → PARAM_VALUE for the
//!   parameters of [`netinspect_ardusub::params`].
//! - Telemetry at the requested intervals: ATTITUDE, LOCAL_POSITION_NED (as
//!   an EKF with a DVL would give it), SCALED_PRESSURE2 (the Bar30), SYS_STATUS,
//!   NAMED_VALUE_FLOAT "PilotGain" with the heartbeat.
//!
//! Not ArduSub: in lockstep (no `--realtime`) simulated time advances only
//! when the bridge asks, with COMMAND_LONG `MAV_CMD_USER_1` (31010), param1
//! and param2 the target `time_boot_ms` as `hi · 65536 + lo` (param3 = 1
//! while the bridge connects: telemetry of the present only); the simulator
//! steps there, sends what fell due, then SYSTEM_TIME with that
//! `time_boot_ms` as the step's end and the request's number (param4) as
//! `time_unix_usec`. A real autopilot never sees it (the
//! bridge sends it only to `--vehicle sitl` in lockstep). Ground truth goes
//! to the stack over iceoryx2 as the plant's does (truth is the
//! simulation's, never the vehicle link's).
//!
//! Link faults (`autopilot.sitl_loss_share`, `sitl_latency_s`, the cut) act
//! on the vehicle's traffic both ways, decided from the message and its
//! time (a repeated step cannot draw a different fate); the lockstep clock
//! messages are exempt.

use crate::{Plant, PlantError};
use netinspect_ardusub::inverse::Model;
use netinspect_ardusub::params::{Params, NAMES};
use netinspect_ardusub::t200::Curve;
use netinspect_ardusub::{mix, mode, PilotInput};
use netinspect_config::Config;
use netinspect_mavlink::dialect::*;
use netinspect_mavlink::{endpoint_at, system_id, Link, LinkError, MavHeader, Message, Msg};
use netinspect_runtime::args::ProcessArgs;
use netinspect_runtime::ports::Pub;
use netinspect_runtime::time::ns;
use netinspect_runtime::{mono_ns, shutdown, Mode, RunContext, RuntimeError};
use shared_types::{topic, GroundTruth, ProcessId, N_THRUSTERS};
use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;

/// The lockstep step command (not ArduSub's: see the module docs).
pub const STEP_COMMAND: MavCmd = MavCmd::MAV_CMD_USER_1;

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SitlError {
    /// Runtime / IPC failure.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// Model failure.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// The MAVLink link.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// A config value the simulator cannot use.
    #[error("{0}")]
    Config(String),
}

/// ArduSub's default message intervals for the bridge's stream, µs (the
/// bridge asks for its own with SET_MESSAGE_INTERVAL).
fn default_intervals() -> BTreeMap<u32, i64> {
    BTreeMap::from([(1, 1_000_000), (30, 250_000), (32, 250_000), (137, 250_000)])
}

/// A 64-bit mix of the inputs (splitmix64), for the link's loss draws.
fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The simulated vehicle and its autopilot.
pub struct Sitl {
    plant: Plant,
    link: Link,
    gt_pub: Pub<GroundTruth>,
    params: Params,
    gain: f64,
    model: Model,
    mode_lockstep: bool,
    sysid: u8,
    armed: bool,
    flight_mode: u32,
    pilot_arms: bool,
    pilot: PilotInput,
    /// Pilot inputs received, each effective from its time (latency).
    pending_pilot: VecDeque<(u64, PilotInput)>,
    last_pilot_ns: u64,
    failsafe_pilot: bool,
    intervals_us: BTreeMap<u32, i64>,
    last_sent_ns: BTreeMap<u32, u64>,
    outbox: VecDeque<(u64, Msg)>,
    /// Elapsed simulated time, ns.
    t_ns: u64,
    dt_s: f64,
    dt_ns: u64,
    origin_mono_ns: u64,
    seed: u64,
    loss_share: f64,
    latency_ns: u64,
    cut: Option<(u64, u64)>,
    /// Frames the link faults dropped (out, in).
    pub dropped: (u64, u64),
    /// The cut's start and the first instant after it with neutral motors
    /// (neutral input or disarmed), ns.
    cut_neutral: Option<(u64, Option<u64>)>,
    /// Elapsed time of the last ground truth published, ns.
    gt_at_ns: Option<u64>,
    /// `autopilot.sitl_leak_at_s`, ns, and when the leak was last announced.
    leak_at_ns: Option<u64>,
    leak_said_ns: Option<u64>,
    /// ALT_HOLD's target depth, m (set on entering the mode).
    hold_depth_m: Option<f64>,
}

impl Sitl {
    /// The simulator on its endpoint (`autopilot.sitl_endpoint`).
    pub fn new(ctx: &RunContext, cfg: &Config, lockstep: bool) -> Result<Self, SitlError> {
        let a = &cfg.autopilot;
        if a.sitl_endpoint == "auto" {
            return Err(SitlError::Config(
                "autopilot.sitl_endpoint = \"auto\": the launcher sets the port; started by hand, give udpin:HOST:PORT".into(),
            ));
        }
        let ep =
            endpoint_at("autopilot.sitl_endpoint", &a.sitl_endpoint).map_err(SitlError::Config)?;
        let sysid =
            system_id("autopilot.autopilot_sysid", a.autopilot_sysid).map_err(SitlError::Config)?;
        let link = Link::open(&ep, sysid, 1)?;
        let mut params = Params::default();
        for p in &a.sitl_params {
            let (name, v) = p
                .split_once('=')
                .ok_or_else(|| SitlError::Config(format!("autopilot.sitl_params `{p}`")))?;
            let i = Params::index(name.trim()).ok_or_else(|| {
                SitlError::Config(format!(
                    "autopilot.sitl_params: `{name}` is not one of {}",
                    NAMES.join(", ")
                ))
            })?;
            let v: f64 = v
                .trim()
                .parse()
                .map_err(|_| SitlError::Config(format!("autopilot.sitl_params `{p}`")))?;
            params.set(i, v);
        }
        let gain = params.js_gain_default;
        let model = Model::new(
            &params,
            gain,
            Curve::t200(cfg.thrusters.max_forward_n, cfg.thrusters.max_reverse_n),
            cfg.thrusters.horizontal_arm_m,
        );
        let t = &cfg.time;
        let substeps = ((t.control_period_s / t.plant_step_s).round() as u64).max(1);
        let dt_s = t.control_period_s / substeps as f64;
        let cut = (a.sitl_cut_for_s > 0.0)
            .then(|| (ns(a.sitl_cut_at_s), ns(a.sitl_cut_at_s + a.sitl_cut_for_s)));
        tracing::info!(
            "sitl: ArduSub-like autopilot (sysid {sysid}) on {}, {} µs steps, {}",
            link.name(),
            (dt_s * 1e6).round(),
            if lockstep { "lockstep" } else { "realtime" }
        );
        Ok(Self {
            plant: Plant::new(&cfg.vehicle, &cfg.thrusters, &cfg.environment)?,
            link,
            gt_pub: Pub::<GroundTruth>::open(ctx, topic::GROUND_TRUTH, ProcessId::Plant)?,
            params,
            gain,
            model,
            mode_lockstep: lockstep,
            sysid,
            armed: false,
            flight_mode: mode::MANUAL,
            pilot_arms: a.sitl_pilot_arms,
            pilot: PilotInput::NEUTRAL,
            pending_pilot: VecDeque::new(),
            last_pilot_ns: 0,
            failsafe_pilot: false,
            intervals_us: default_intervals(),
            last_sent_ns: BTreeMap::new(),
            outbox: VecDeque::new(),
            t_ns: 0,
            dt_s,
            dt_ns: ns(dt_s),
            origin_mono_ns: mono_ns(),
            seed: cfg.mission.seed ^ 0x7369_746c,
            loss_share: a.sitl_loss_share,
            latency_ns: ns(a.sitl_latency_s),
            cut,
            dropped: (0, 0),
            cut_neutral: None,
            gt_at_ns: None,
            leak_at_ns: (a.sitl_leak_at_s > 0.0).then(|| ns(a.sitl_leak_at_s)),
            leak_said_ns: None,
            hold_depth_m: None,
        })
    }

    fn run_ns(&self) -> u64 {
        if self.mode_lockstep {
            self.t_ns
        } else {
            self.origin_mono_ns + self.t_ns
        }
    }

    fn time_boot_ms(&self) -> u32 {
        (self.t_ns / 1_000_000) as u32
    }

    fn link_down(&self) -> bool {
        self.cut
            .is_some_and(|(a, b)| self.t_ns >= a && self.t_ns < b)
    }

    /// Whether the link's faults lose this message, drawn from its id and
    /// its time (the same message at the same time has the same fate).
    fn lost(&self, dir: u64, id: u32, key: u64) -> bool {
        // At t = 0 the vehicle sits connected on the deck: the faults
        // start with the mission's clock.
        if self.t_ns == 0 {
            return false;
        }
        if self.link_down() {
            return true;
        }
        if self.loss_share <= 0.0 {
            return false;
        }
        let h = mix64(self.seed ^ mix64(dir ^ (u64::from(id) << 8) ^ mix64(key)));
        (h >> 11) as f64 / (1u64 << 53) as f64 <= self.loss_share
    }

    /// Queues a vehicle message (latency, loss).
    fn emit(&mut self, msg: Msg) {
        let id = msg.message_id();
        if self.lost(1, id, self.t_ns) {
            self.dropped.0 += 1;
            return;
        }
        let delay = if self.t_ns == 0 { 0 } else { self.latency_ns };
        self.outbox.push_back((self.t_ns + delay, msg));
    }

    fn flush(&mut self) -> Result<(), SitlError> {
        while let Some((due, _)) = self.outbox.front() {
            if *due > self.t_ns {
                break;
            }
            if let Some((_, m)) = self.outbox.pop_front() {
                self.link.send(&m)?;
            }
        }
        Ok(())
    }

    fn heartbeat(&self) -> Msg {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        Msg::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.flight_mode,
            mavtype: MavType::MAV_TYPE_SUBMARINE,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: base,
            system_status: if self.failsafe_pilot {
                MavState::MAV_STATE_CRITICAL
            } else if self.armed {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    fn statustext(&mut self, severity: MavSeverity, text: &str) {
        tracing::info!("sitl: {text}");
        self.emit(Msg::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: text.into(),
        }));
    }

    fn ack(&mut self, command: MavCmd, result: MavResult) {
        self.emit(Msg::COMMAND_ACK(COMMAND_ACK_DATA { command, result }));
    }

    fn telemetry(&mut self, id: u32) -> Option<Msg> {
        let st = self.plant.state();
        let ms = self.time_boot_ms();
        let (s, c) = st.yaw_rad.sin_cos();
        Some(match id {
            0 => self.heartbeat(),
            1 => Msg::SYS_STATUS(SYS_STATUS_DATA {
                voltage_battery: 16000,
                current_battery: -1,
                battery_remaining: 80,
                ..Default::default()
            }),
            30 => Msg::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: ms,
                roll: 0.0,
                pitch: 0.0,
                yaw: shared_types::angle::wrap_pi(st.yaw_rad) as f32,
                rollspeed: 0.0,
                pitchspeed: 0.0,
                yawspeed: st.r_radps as f32,
            }),
            32 => Msg::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: ms,
                x: st.x_m as f32,
                y: st.y_m as f32,
                z: st.z_m as f32,
                vx: (st.u_mps * c - st.v_mps * s) as f32,
                vy: (st.u_mps * s + st.v_mps * c) as f32,
                vz: st.w_mps as f32,
            }),
            137 => Msg::SCALED_PRESSURE2(SCALED_PRESSURE2_DATA {
                time_boot_ms: ms,
                // Fresh water at 9800 Pa/m (ArduSub: depth = Δp / (9800 · BARO_SPEC_GRAV)).
                press_abs: (1013.25 + 98.0 * st.z_m) as f32,
                press_diff: 0.0,
                temperature: 1200,
            }),
            _ => return None,
        })
    }

    /// Sends the messages whose interval has run out at the current time.
    fn send_due(&mut self) {
        let now = self.t_ns;
        // The heartbeat and the pilot gain at 1 Hz, always.
        let hb_due = self
            .last_sent_ns
            .get(&0)
            .is_none_or(|t| now >= t + 1_000_000_000);
        if hb_due {
            self.last_sent_ns.insert(0, now);
            let hb = self.heartbeat();
            self.emit(hb);
            let ms = self.time_boot_ms();
            let g = self.gain as f32;
            self.emit(Msg::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                time_boot_ms: ms,
                value: g,
                name: "PilotGain".into(),
            }));
            // An EKF with a DVL: attitude, velocity and position good.
            self.emit(Msg::EKF_STATUS_REPORT(EKF_STATUS_REPORT_DATA {
                flags: EkfStatusFlags::from_bits_truncate(0x1f),
                ..Default::default()
            }));
        }
        let due: Vec<u32> = self
            .intervals_us
            .iter()
            .filter(|(id, us)| {
                **us > 0
                    && self
                        .last_sent_ns
                        .get(id)
                        .is_none_or(|t| now + 500 >= t + (**us as u64) * 1000)
            })
            .map(|(id, _)| *id)
            .collect();
        for id in due {
            if let Some(m) = self.telemetry(id) {
                self.last_sent_ns.insert(id, now);
                self.emit(m);
            }
        }
    }

    /// One integration step of `dt_s` with the motors as ArduSub drives them.
    fn substep(&mut self) -> Result<(), SitlError> {
        while let Some((t, p)) = self.pending_pilot.front() {
            if *t > self.t_ns {
                break;
            }
            self.pilot = *p;
            self.last_pilot_ns = *t;
            self.pending_pilot.pop_front();
            if self.failsafe_pilot {
                self.failsafe_pilot = false;
            }
        }
        // failsafe_pilot_input_check: only while armed matters here.
        let timeout_ns = ns(self.params.fs_pilot_timeout_s);
        if self.armed
            && !self.failsafe_pilot
            && self.params.fs_pilot_input > 0.0
            && self.t_ns > self.last_pilot_ns + timeout_ns
        {
            self.failsafe_pilot = true;
            self.pilot = PilotInput::NEUTRAL;
            self.statustext(MavSeverity::MAV_SEVERITY_CRITICAL, "Lost manual control");
            if self.params.fs_pilot_input == 2.0 {
                self.armed = false;
                self.statustext(MavSeverity::MAV_SEVERITY_INFO, "Disarming motors");
            }
        }
        if self.link_down() && self.cut_neutral.is_none() {
            self.cut_neutral = Some((self.t_ns, None));
        }
        let neutral = !self.armed || self.pilot.is_neutral();
        if let Some((_, n @ None)) = self.cut_neutral.as_mut() {
            if neutral {
                *n = Some(self.t_ns);
            }
        }
        // The leak detector: CRITICAL "Leak Detected" every 20 s
        // (ArduSub/failsafe.cpp, `failsafe_leak_check`).
        if self.leak_at_ns.is_some_and(|t| self.t_ns >= t)
            && self
                .leak_said_ns
                .is_none_or(|t| self.t_ns >= t + 20_000_000_000)
        {
            self.leak_said_ns = Some(self.t_ns);
            self.statustext(MavSeverity::MAV_SEVERITY_CRITICAL, "Leak Detected");
        }
        let pwm = if !self.armed {
            [1500; mix::MOTORS]
        } else {
            match self.flight_mode {
                mode::MANUAL => self.model.motor_pwm(self.pilot),
                mode::SURFACE | mode::ALT_HOLD => self.depth_mode_pwm(),
                _ => [1500; mix::MOTORS],
            }
        };
        if self.flight_mode != mode::ALT_HOLD {
            self.hold_depth_m = None;
        }
        let along = self.model.motor_forces_n(&pwm);
        let mut f = [0.0; N_THRUSTERS];
        for (i, (j, sign)) in mix::PLANT_THRUSTER_OF_MOTOR.iter().enumerate() {
            f[*j] = sign * along[i];
        }
        self.plant.set_thruster_forces(f)?;
        self.plant.step(self.dt_s)?;
        self.t_ns += self.dt_ns;
        self.publish_gt()?;
        self.send_due();
        self.flush()
    }

    /// SURFACE and ALT_HOLD, simplified (not ArduSub's position
    /// controller): no horizontal thrust; the throttle from a PD law on
    /// depth, towards the surface at 0.5 m/s (SURFACE, slowing within 1 m
    /// of it) or holding the depth the mode was entered at (ALT_HOLD).
    fn depth_mode_pwm(&mut self) -> [i32; mix::MOTORS] {
        let st = self.plant.state();
        // Throttle > 0 is up (z in NED is down, w positive sinking).
        let throttle = if self.flight_mode == mode::SURFACE {
            // Rise at 0.5 m/s, slowing within 1 m of the surface (the
            // plant has no surface: it would fly out of the water).
            let rise_mps = (0.5 * st.z_m).clamp(-0.5, 0.5);
            (st.w_mps + rise_mps) * 2.0
        } else {
            let target = *self.hold_depth_m.get_or_insert(st.z_m);
            (st.z_m - target) * 0.8 + st.w_mps * 1.5
        }
        .clamp(-0.6, 0.6);
        let z = (500.0 + throttle * 500.0 / self.gain.max(0.01))
            .round()
            .clamp(0.0, 1000.0) as i16;
        self.model.motor_pwm(PilotInput {
            x: 0,
            y: 0,
            z,
            r: 0,
        })
    }

    fn publish_gt(&mut self) -> Result<(), SitlError> {
        let stamp = self.run_ns();
        self.gt_pub
            .publish(self.plant.ground_truth(), stamp, stamp)?;
        self.gt_at_ns = Some(self.t_ns);
        Ok(())
    }

    fn step_to(&mut self, target_ns: u64) -> Result<(), SitlError> {
        while self.t_ns + self.dt_ns / 2 < target_ns {
            self.substep()?;
        }
        Ok(())
    }

    fn handle(&mut self, h: MavHeader, m: Msg) -> Result<(), SitlError> {
        let from_gcs = h.system_id as f64 == self.params.sysid_mygcs;
        match m {
            // The simulated pilot, seeing the companion connected, selects
            // MANUAL and arms (the bridge never does).
            Msg::HEARTBEAT(_)
                if from_gcs && self.pilot_arms && !self.armed && !self.failsafe_pilot =>
            {
                self.pilot_arms = false;
                self.flight_mode = mode::MANUAL;
                self.armed = true;
                self.last_pilot_ns = self.t_ns;
                self.statustext(MavSeverity::MAV_SEVERITY_INFO, "pilot: MANUAL, armed");
            }
            Msg::MANUAL_CONTROL(d) => {
                if !from_gcs || d.target != self.sysid {
                    return Ok(());
                }
                let key = (u64::from(d.x as u16) << 48)
                    ^ (u64::from(d.y as u16) << 32)
                    ^ (u64::from(d.z as u16) << 16)
                    ^ u64::from(d.r as u16)
                    ^ self.t_ns;
                if self.lost(2, 69, key) {
                    self.dropped.1 += 1;
                    return Ok(());
                }
                let p = PilotInput {
                    x: d.x.clamp(-1000, 1000),
                    y: d.y.clamp(-1000, 1000),
                    z: d.z.clamp(-1000, 1000),
                    r: d.r.clamp(-1000, 1000),
                };
                self.pending_pilot
                    .push_back((self.t_ns + self.latency_ns, p));
            }
            // Superseded by DO_SET_MODE, still what MAVProxy and QGC send
            // and ArduSub obeys.
            #[allow(deprecated)]
            Msg::SET_MODE(d) if d.target_system == self.sysid => {
                self.flight_mode = d.custom_mode;
            }
            Msg::PARAM_REQUEST_READ(d) if d.target_system == self.sysid => {
                let name = netinspect_mavlink::text_of(&d.param_id[..]);
                let idx = if d.param_index >= 0 {
                    Some(d.param_index as usize)
                } else {
                    Params::index(&name)
                };
                if let Some((i, v)) = idx.and_then(|i| self.params.get(i).map(|v| (i, v))) {
                    self.emit(Msg::PARAM_VALUE(PARAM_VALUE_DATA {
                        param_value: v as f32,
                        param_count: NAMES.len() as u16,
                        param_index: i as u16,
                        param_id: NAMES[i].into(),
                        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
                    }));
                }
            }
            Msg::COMMAND_LONG(d) if d.target_system == self.sysid => self.command(&d)?,
            _ => {}
        }
        Ok(())
    }

    fn command(&mut self, d: &COMMAND_LONG_DATA) -> Result<(), SitlError> {
        match d.command {
            STEP_COMMAND if self.mode_lockstep => {
                let target_ms = u64::from(d.param1 as u32) * 65536 + u64::from(d.param2 as u32);
                let target_ns = target_ms * 1_000_000;
                // param3 = 1: the bridge connecting (telemetry only). A
                // step to the present is the clock's first barrier: the
                // stack's subscribers exist, so the present's ground truth
                // goes out, once.
                if d.param3 == 0.0 && target_ns <= self.t_ns && self.gt_at_ns != Some(self.t_ns) {
                    self.publish_gt()?;
                }
                self.step_to(target_ns)?;
                // What is due now (at t = 0: everything), then the step's
                // end: always sent, never lost (the clock).
                self.send_due();
                let ms = self.time_boot_ms();
                self.flush()?;
                // time_unix_usec echoes the request's number (param4): the
                // bridge takes the end of the step it asked for, not a late
                // answer to an earlier one.
                self.link.send(&Msg::SYSTEM_TIME(SYSTEM_TIME_DATA {
                    time_unix_usec: d.param4 as u64,
                    time_boot_ms: ms,
                }))?;
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                self.armed = d.param1 == 1.0;
                if self.armed {
                    self.last_pilot_ns = self.t_ns;
                    self.failsafe_pilot = false;
                }
                let text = if self.armed {
                    "Arming motors"
                } else {
                    "Disarming motors"
                };
                self.statustext(MavSeverity::MAV_SEVERITY_INFO, text);
                self.ack(d.command, MavResult::MAV_RESULT_ACCEPTED);
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE if d.param1 == 148.0 => {
                self.ack(d.command, MavResult::MAV_RESULT_ACCEPTED);
                // ArduSub 4.5.0, official release (FIRMWARE_VERSION_TYPE 255).
                self.emit(Msg::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
                    flight_sw_version: (4 << 24) | (5 << 16) | 255,
                    ..Default::default()
                }));
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                self.flight_mode = d.param2 as u32;
                self.ack(d.command, MavResult::MAV_RESULT_ACCEPTED);
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let id = d.param1 as u32;
                let us = d.param2 as i64;
                if us == 0 {
                    match default_intervals().get(&id) {
                        Some(v) => self.intervals_us.insert(id, *v),
                        None => self.intervals_us.remove(&id),
                    };
                } else {
                    self.intervals_us.insert(id, us);
                }
                self.ack(d.command, MavResult::MAV_RESULT_ACCEPTED);
            }
            _ => self.ack(d.command, MavResult::MAV_RESULT_UNSUPPORTED),
        }
        Ok(())
    }

    /// Runs until SIGTERM/SIGINT, or until the launcher that started it is
    /// gone (this process re-parented: outside the barrier, it would
    /// otherwise run for ever).
    pub fn run(&mut self) -> Result<(), SitlError> {
        let parent = std::os::unix::process::parent_id();
        let orphan = || std::os::unix::process::parent_id() != parent;
        if self.mode_lockstep {
            while !shutdown::requested() && !orphan() {
                if let Some((h, m)) = self.link.recv(Duration::from_millis(50))? {
                    self.handle(h, m)?;
                }
            }
        } else {
            self.origin_mono_ns = mono_ns();
            self.publish_gt()?;
            while !shutdown::requested() && !orphan() {
                let next = self.origin_mono_ns + self.t_ns + self.dt_ns;
                let now = mono_ns();
                if now >= next {
                    self.substep()?;
                    continue;
                }
                let wait = Duration::from_nanos((next - now).min(20_000_000));
                if let Some((h, m)) = self.link.recv(wait)? {
                    self.handle(h, m)?;
                }
            }
        }
        if let Some((cut, neutral)) = self.cut_neutral {
            match neutral {
                Some(n) => tracing::info!(
                    "sitl: link cut at {:.2} s: motors neutral after {:.2} s",
                    cut as f64 / 1e9,
                    n.saturating_sub(cut) as f64 / 1e9
                ),
                None => tracing::warn!(
                    "sitl: link cut at {:.2} s: motors never neutral",
                    cut as f64 / 1e9
                ),
            }
        }
        let s = self.link.stats;
        tracing::info!(
            "sitl: {} frames in ({} bad CRC, {} unknown, {} malformed), {} sent; link faults dropped {} out, {} in",
            s.frames,
            s.bad_crc,
            s.unknown_id,
            s.malformed,
            self.link.sent,
            self.dropped.0,
            self.dropped.1
        );
        Ok(())
    }
}

/// The simulator process.
pub fn run(args: &ProcessArgs, cfg: &Config) -> Result<(), SitlError> {
    let ctx = RunContext::new(&args.run, "sitl", args.mode)?;
    Sitl::new(&ctx, cfg, args.mode == Mode::Lockstep)?.run()
}
