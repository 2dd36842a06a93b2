//! The vehicle as the bridge finds it: connecting (heartbeat, parameters,
//! rates), what the force mapping needs, and what costs the stack
//! something. Used by the bridge at its first barrier and by
//! `netinspect vehicle check`.

use netinspect_ardusub::params::{ParamError, Params, NAMES};
use netinspect_config::Config;
use netinspect_mavlink::dialect::*;
use netinspect_mavlink::{system_id, text_of, Link, LinkError, Msg};
use std::time::{Duration, Instant};

/// Errors of the bridge.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// Runtime / IPC failure.
    #[error(transparent)]
    Runtime(#[from] netinspect_runtime::RuntimeError),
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
    /// `AUTOPILOT_VERSION.flight_sw_version` as `major.minor.patch`.
    pub firmware: Option<String>,
    /// A "Leak Detected" STATUSTEXT was seen.
    pub leak: bool,
    /// The newest attitude and position estimate seen while connecting.
    pub attitude: Option<ATTITUDE_DATA>,
    /// See `attitude`.
    pub position: Option<LOCAL_POSITION_NED_DATA>,
}

pub(crate) fn companion_heartbeat() -> Msg {
    Msg::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

pub(crate) fn command(target: u8, cmd: MavCmd, given: &[f32]) -> Msg {
    let mut p = [0.0; 7];
    for (to, from) in p.iter_mut().zip(given) {
        *to = *from;
    }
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
    let target =
        system_id("autopilot.autopilot_sysid", a.autopilot_sysid).map_err(BridgeError::Config)?;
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
    let mut firmware = None;
    let mut texts = Vec::new();
    let rate_us = (1e6 / a.telemetry_rate_hz) as f32;
    while start.elapsed() < timeout {
        if last_hb.is_none_or(|t| t.elapsed() >= Duration::from_millis(500)) {
            link.send(&companion_heartbeat())?;
            if lockstep_sitl {
                // The simulator's clock stands: its state of t = 0.
                link.send(&command(target, MavCmd::MAV_CMD_USER_1, &[0.0, 0.0, 1.0]))?;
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
                    &[id as f32, rate_us],
                ))?;
            }
            link.send(&command(
                target,
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                &[1.0, 1e6],
            ))?;
            if firmware.is_none() {
                // AUTOPILOT_VERSION (148).
                link.send(&command(target, MavCmd::MAV_CMD_REQUEST_MESSAGE, &[148.0]))?;
            }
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
            Msg::AUTOPILOT_VERSION(d) => {
                let v = d.flight_sw_version;
                firmware = Some(format!(
                    "{}.{}.{}",
                    v >> 24,
                    (v >> 16) & 0xff,
                    (v >> 8) & 0xff
                ));
            }
            _ => {}
        }
        // The firmware version is worth a second more, not a failure.
        let version_done = firmware.is_some() || start.elapsed() > Duration::from_secs(2);
        if hb.is_some()
            && got.iter().all(|g| *g)
            && has_position
            && attitude.is_some()
            && version_done
        {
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
        leak: texts
            .iter()
            .any(|t| t.to_ascii_lowercase().contains("leak")),
        texts,
        firmware,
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
    if info.leak {
        return Err(BridgeError::Vehicle("the autopilot reports a leak".into()));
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

/// `netinspect vehicle check`: connects to `cfg.autopilot.endpoint` and
/// tells whether the stack can fly the vehicle: what was found, the
/// advisories, and the reason it cannot (the error).
pub fn vehicle_check(cfg: &Config) -> Result<(VehicleInfo, Result<(), BridgeError>), BridgeError> {
    let a = &cfg.autopilot;
    let ep: netinspect_mavlink::Endpoint = a
        .endpoint
        .parse()
        .map_err(|e| BridgeError::Config(format!("{e}")))?;
    let sysid = system_id("autopilot.sysid", a.sysid).map_err(BridgeError::Config)?;
    let compid = system_id("autopilot.compid", a.compid).map_err(BridgeError::Config)?;
    let mut link = Link::open(&ep, sysid, compid)?;
    let info = connect(
        &mut link,
        cfg,
        Duration::from_secs_f64(a.connect_timeout_s),
        false,
    )?;
    let verdict = check(&info, cfg);
    Ok((info, verdict))
}
