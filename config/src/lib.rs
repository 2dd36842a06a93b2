//! Typed configuration of netinspect.
//!
//! `config/default.toml` holds every parameter, at the thesis's values
//! where it gives them (the beyond-thesis switches are commented there); a
//! scenario file (`config/scenarios/T1.toml` …) is merged over it, then
//! `--set key=value` overrides. Unknown keys and out-of-range values are
//! rejected before any process starts, with the dotted key, the value and the
//! allowed range in the message.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `[(name, value); N]` of fields of one struct, each named `prefix` + the
/// field's name (the dotted key of a config value, for error messages):
/// `named_fields!("scene.", scene; post_reflectivity, net_reflectivity)` is
/// `[("scene.post_reflectivity", scene.post_reflectivity),
/// ("scene.net_reflectivity", scene.net_reflectivity)]`.
#[macro_export]
macro_rules! named_fields {
    ($prefix:literal, $s:expr; $($field:ident),+ $(,)?) => {
        [$((concat!($prefix, stringify!($field)), $s.$field)),+]
    };
}

mod camera;
mod choice;
mod validate;
mod world;
pub use camera::CameraConfig;
pub use choice::{
    Acquisition, ChoiceError, ClutterLevel, FitEstimator, MissionKind, NetModel, NetShape,
    OculusEmuFault, SensorFaultKind, SonarProducer, SwayMode, VehicleKind, WallShape,
};
pub use validate::validate;
pub use world::{ClutterConfig, ClutterParams, PenConfig};

/// The default configuration, compiled in so the binaries never depend on the
/// current directory.
pub const DEFAULT_TOML: &str = include_str!("../default.toml");

/// Scenario files shipped with the project, by name.
pub const SCENARIOS: &[(&str, &str)] = &[
    ("T1", include_str!("../scenarios/T1.toml")),
    ("T2", include_str!("../scenarios/T2.toml")),
    ("T3", include_str!("../scenarios/T3.toml")),
    ("T4", include_str!("../scenarios/T4.toml")),
    ("T5", include_str!("../scenarios/T5.toml")),
    ("T6", include_str!("../scenarios/T6.toml")),
    ("T7", include_str!("../scenarios/T7.toml")),
    ("T8", include_str!("../scenarios/T8.toml")),
    ("T9", include_str!("../scenarios/T9.toml")),
    ("R1", include_str!("../scenarios/R1.toml")),
    ("R2", include_str!("../scenarios/R2.toml")),
    ("R3", include_str!("../scenarios/R3.toml")),
    ("pen50", include_str!("../scenarios/pen50.toml")),
    ("steps", include_str!("../scenarios/steps.toml")),
    ("smoke", include_str!("../scenarios/smoke.toml")),
];

/// Errors of loading and validating a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// TOML syntax error.
    #[error("{origin}: invalid TOML: {message}")]
    Syntax {
        /// File or override the text came from.
        origin: String,
        /// Parser message.
        message: String,
    },
    /// A key that no section defines.
    #[error("{origin}: unknown key `{key}`")]
    UnknownKey {
        /// Where it came from.
        origin: String,
        /// Dotted key.
        key: String,
    },
    /// A value of the wrong type.
    #[error("key `{key}`: {message}")]
    BadValue {
        /// Dotted key (best effort).
        key: String,
        /// What serde said.
        message: String,
    },
    /// A numeric value outside its allowed range.
    #[error("key `{key}` = {value} is out of range: allowed {allowed}")]
    OutOfRange {
        /// Dotted key.
        key: String,
        /// The value given.
        value: String,
        /// Allowed range, in words.
        allowed: String,
    },
    /// A scenario name that is neither shipped nor a file.
    #[error("unknown scenario `{0}`: not a shipped scenario ({1}) and not a readable file")]
    UnknownScenario(String, String),
    /// A `--set` argument without `=`.
    #[error("override `{0}` must look like key=value")]
    BadOverride(String),
}

/// Whole configuration of a run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Scenario metadata and mission length.
    pub mission: MissionConfig,
    /// Clock and loop rates.
    pub time: TimeConfig,
    /// Vehicle parameters (Table 3.2).
    pub vehicle: VehicleConfig,
    /// Thrusters (Eq. 3.16–3.17).
    pub thrusters: ThrusterConfig,
    /// Environment: current and initial state.
    pub environment: EnvironmentConfig,
    /// Navigation output.
    pub nav: NavConfig,
    /// The net cage (Table 4.1).
    pub scene: SceneConfig,
    /// The pen as it is beyond the thesis's model: net shape, mesh texture,
    /// fouling, deformation in current, floating collar (all off by default).
    #[serde(default)]
    pub pen: PenConfig,
    /// What else is in the water: fish, particles, bubbles, the tether
    /// (`clutter.level`; "none" by default).
    #[serde(default)]
    pub clutter: ClutterConfig,
    /// The sonar (Table 4.2) and its simulator.
    pub sonar: SonarConfig,
    /// The detector (Chapter 4).
    pub detector: DetectorConfig,
    /// The outer loop (Chapter 5.2–5.4, 6.1.3–6.1.4).
    pub guidance: GuidanceConfig,
    /// The inspection camera: its coverage of the net (issue 17).
    pub camera: CameraConfig,
    /// The recording's segments and disk bound (issue 18).
    #[serde(default)]
    pub recording: RecordingConfig,
    /// The live operator view (issue 18): a Foxglove WebSocket server and a
    /// web page, fed by the recorder.
    #[serde(default)]
    pub live: LiveConfig,
    /// The vehicle beyond its host (issue 34): the recorder's channels to a
    /// topside over Zenoh (off while `connect` and `listen` are empty).
    #[serde(default)]
    pub tether: TetherConfig,
    /// The cage track between detector and guidance (issue 16 item 5).
    #[serde(default)]
    pub track: TrackConfig,
    /// The inner loops (Chapter 5.1, Tables 6.2/6.3).
    pub control: ControlConfig,
    /// Deadline monitoring and failsafes.
    pub monitor: MonitorConfig,
    /// Supervision policy of the launcher.
    pub supervision: SupervisionConfig,
    /// Faults injected into topics (`--fault drop:…`, `--fault corrupt:…`)
    /// and into the sonar's frames (`--fault saturate:frames@…`, …).
    #[serde(default)]
    pub faults: FaultsConfig,
    /// The vehicle behind the stack: the plant, or ArduSub over MAVLink
    /// through the vehicle bridge (issue 32).
    #[serde(default)]
    pub autopilot: AutopilotConfig,
}

/// The vehicle bridge and the ArduSub-like simulator (issue 32).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AutopilotConfig {
    /// What stands behind the stack.
    pub vehicle: VehicleKind,
    /// The bridge's end of the link (`udpin:HOST:PORT`, `udpout:HOST:PORT`,
    /// `serial:DEVICE:BAUD`).
    pub endpoint: String,
    /// `sitl`: the simulator's end. `auto`: the launcher picks a free
    /// loopback port and points `endpoint` at it; anything else is used as
    /// given, with `endpoint` (a router such as MAVProxy stands between).
    pub sitl_endpoint: String,
    /// The bridge's MAVLink system id. ArduSub takes MANUAL_CONTROL only
    /// from `SYSID_MYGCS` (255 by default); the bridge checks it.
    pub sysid: u32,
    /// The bridge's component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER).
    pub compid: u32,
    /// The autopilot's system id.
    pub autopilot_sysid: u32,
    /// The ArduSub mode the stack flies in (its pilot input goes straight to
    /// the mixer only in MANUAL).
    pub engage_mode: String,
    /// No telemetry for this long: the link is lost (neutral, hold), s.
    pub link_timeout_s: f64,
    /// Companion heartbeat period, s.
    pub heartbeat_period_s: f64,
    /// ATTITUDE / LOCAL_POSITION_NED asked for at this rate, Hz.
    pub telemetry_rate_hz: f64,
    /// Waiting for the autopilot's heartbeat and parameters at start, s.
    pub connect_timeout_s: f64,
    /// Lockstep with `sitl`: a step not confirmed after this long (wall
    /// clock) is asked for again, s.
    pub step_resend_s: f64,
    /// Lockstep with `sitl`: no confirmation after this long fails the run, s.
    pub step_timeout_s: f64,
    /// `sitl`: the simulated pilot arms and selects `engage_mode` at the
    /// start (the bridge never arms by itself).
    pub sitl_pilot_arms: bool,
    /// The bridge arms the vehicle (in `engage_mode`) once connected: set by
    /// `--arm` after the operator confirmed it (a prompt, or `--yes`).
    pub arm: bool,
    /// `sitl`: share of the link's frames lost, each way (0–0.5).
    pub sitl_loss_share: f64,
    /// `sitl`: one-way latency of the link, s.
    pub sitl_latency_s: f64,
    /// `sitl`: the link is cut both ways from this run time, s…
    pub sitl_cut_at_s: f64,
    /// …for this long, s (0 = never).
    pub sitl_cut_for_s: f64,
    /// `sitl`: ArduSub parameters other than the defaults, `NAME=VALUE`
    /// (e.g. `FS_PILOT_TIMEOUT=0.5`).
    pub sitl_params: Vec<String>,
    /// `sitl`: the autopilot reports a leak from this run time on, s (0 = never).
    pub sitl_leak_at_s: f64,
    /// What the bridge asks of ArduSub when the flight must end (a leak,
    /// a low battery, the navigation filter lost, the keep-out radius):
    /// `hold` (ALT_HOLD: depth and heading held) or `surface` (SURFACE).
    pub abort_action: String,
    /// Abort below this battery voltage, V (0 = off).
    pub min_battery_v: f64,
    /// Abort below this battery share, % (0 = off).
    pub min_battery_pct: f64,
    /// Abort closer than this to the map's circle of posts, m (0 = off).
    pub keep_out_m: f64,
}

impl Default for AutopilotConfig {
    fn default() -> Self {
        Self {
            vehicle: VehicleKind::Plant,
            endpoint: "udpin:0.0.0.0:14770".into(),
            sitl_endpoint: "auto".into(),
            sysid: 255,
            compid: 191,
            autopilot_sysid: 1,
            engage_mode: "MANUAL".into(),
            link_timeout_s: 0.5,
            heartbeat_period_s: 1.0,
            telemetry_rate_hz: 50.0,
            connect_timeout_s: 10.0,
            step_resend_s: 0.3,
            step_timeout_s: 30.0,
            sitl_pilot_arms: true,
            arm: false,
            sitl_loss_share: 0.0,
            sitl_latency_s: 0.0,
            sitl_cut_at_s: 0.0,
            sitl_cut_for_s: 0.0,
            sitl_params: vec!["JS_GAIN_DEFAULT=1.0".into()],
            sitl_leak_at_s: 0.0,
            abort_action: "hold".into(),
            min_battery_v: 13.2,
            min_battery_pct: 15.0,
            keep_out_m: 1.0,
        }
    }
}

/// Topic and sensor faults of a run, written by the launcher from `--fault`
/// so that the resolved config reproduces the run. Times are run-clock
/// seconds (simulated in lockstep; since `origin_mono_ns` in realtime).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FaultsConfig {
    /// Messages of a topic not published during a window.
    pub drop: Vec<DropFault>,
    /// One message of a topic published corrupted.
    pub corrupt: Vec<CorruptFault>,
    /// Sonar sensor faults applied to every frame rendered in a window.
    pub sensor: Vec<SensorFault>,
    /// Loops made slow: every activation of the process in a window works
    /// `slow_extra_exec_s` longer (wall clock), as an overloaded computer
    /// would make it (`--fault slow:PROCESS@Ts+Ds`).
    pub slow: Vec<SlowFault>,
    /// `slow`: extra execution time of each activation, s.
    pub slow_extra_exec_s: f64,
    /// Share of the rendered frames (0–1) hit by a random sensor fault of a
    /// random kind, both drawn from `mission.seed` and the ping number
    /// (0 = off).
    pub sensor_random_share: f64,
    /// `saturate`: gain spike, dB (raises every grey value by
    /// 255 · gain / `sonar.dynamic_range_db`).
    pub saturate_gain_db: f64,
    /// `beams`: width of one block of missing beams, beams.
    pub beams_block_width: u32,
    /// `beams`: number of blocks of missing beams per frame.
    pub beams_block_count: u32,
    /// `interference`: constant-range arcs across all beams per frame.
    pub interference_arcs: u32,
    /// `interference`: diagonal streaks per frame.
    pub interference_streaks: u32,
    /// Realtime: CLOCK_MONOTONIC (ns) of time 0 for the fault times.
    pub origin_mono_ns: u64,
}

impl Default for FaultsConfig {
    /// No fault; the sensor-fault parameters at the values of `default.toml`.
    fn default() -> Self {
        Self {
            drop: Vec::new(),
            corrupt: Vec::new(),
            sensor: Vec::new(),
            slow: Vec::new(),
            slow_extra_exec_s: 0.07,
            sensor_random_share: 0.0,
            saturate_gain_db: 50.0,
            beams_block_width: 64,
            beams_block_count: 1,
            interference_arcs: 3,
            interference_streaks: 2,
            origin_mono_ns: 0,
        }
    }
}

impl FaultsConfig {
    /// True when no sensor fault can hit a frame (no window, no random share).
    pub fn sensor_faults_off(&self) -> bool {
        self.sensor.is_empty() && self.sensor_random_share <= 0.0
    }
}

/// `saturate|blank|beams|interference:frames@Ts+Ds`: a sonar sensor fault
/// on every frame rendered with its ping in [start, start + duration).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorFault {
    /// What it does to the frame.
    pub kind: SensorFaultKind,
    /// Start, s.
    pub start_s: f64,
    /// Length, s.
    pub duration_s: f64,
}

/// `slow:PROCESS@Ts+Ds`: every activation of PROCESS's loop whose run time
/// is in [start, start + duration) takes `faults.slow_extra_exec_s` longer.
/// The loop's monitor applies it, so it acts in every process alike.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SlowFault {
    /// The process (`FAULT_PROCESSES`).
    pub process: String,
    /// Start, s.
    pub start_s: f64,
    /// Length, s.
    pub duration_s: f64,
}

/// The processes a `slow` fault may name.
pub const FAULT_PROCESSES: [&str; 5] = ["plant", "sonar", "detector", "guidance", "control"];

/// `drop:TOPIC@Ts+Ds`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DropFault {
    /// Short topic name: frames, measurements, references, forces, nav.
    pub topic: String,
    /// Start, s.
    pub start_s: f64,
    /// Length, s.
    pub duration_s: f64,
}

/// `corrupt:TOPIC@Ts`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CorruptFault {
    /// Short topic name (only `frames`).
    pub topic: String,
    /// The first message at or after this time is corrupted, s.
    pub at_s: f64,
}

/// Short topic names of `--fault drop:`/`corrupt:` and their services.
pub const FAULT_TOPICS: [(&str, &str); 5] = [
    ("frames", "sonar/frame"),
    ("measurements", "detector/measurement"),
    ("references", "guidance/references"),
    ("forces", "control/force"),
    ("nav", "plant/nav_state"),
];

/// Scenario metadata.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MissionConfig {
    /// Scenario name (T1 … T9, steps).
    pub name: String,
    /// Text shown in reports.
    pub description: String,
    /// Simulated time after which the mission ends even if not done, s.
    pub max_duration_s: f64,
    /// Seed of every random generator of the run (speckle, nav noise).
    pub seed: u64,
    /// `inspection` (detect → encircle) or `steps` (Section 6.2.1).
    pub kind: MissionKind,
    /// Run until SIGTERM/SIGINT (`netinspect up`): `max_duration_s` and the
    /// end of the laps do not end the run.
    pub endless: bool,
}

/// Clock and loop rates.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TimeConfig {
    /// Integration step of the plant, s (100 Hz or finer).
    pub plant_step_s: f64,
    /// Period of the inner loops, s (10 Hz, Section 6.1.2).
    pub control_period_s: f64,
    /// Period of the outer loop, s.
    pub guidance_period_s: f64,
    /// Ping period of the sonar, s (~0.8 s, Section 6.1.1).
    pub sonar_period_s: f64,
    /// Period of NavState, s.
    pub nav_period_s: f64,
    /// Modelled processing delay from ping to measurement, s. The thesis notes
    /// a delay from rendering, filtering and fitting (Section 6.1.3) without a
    /// number; this is an assumption.
    pub detector_latency_s: f64,
}

/// Table 3.2 and Section 3.4.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    /// m, kg.
    pub mass_kg: f64,
    /// I_z, kg m².
    pub inertia_z_kgm2: f64,
    /// X_u̇, kg.
    pub x_udot_kg: f64,
    /// Y_v̇, kg.
    pub y_vdot_kg: f64,
    /// Z_ẇ, kg.
    pub z_wdot_kg: f64,
    /// N_ṙ, kg m².
    pub n_rdot_kgm2: f64,
    /// X_u, kg/s.
    pub x_u_kgps: f64,
    /// Y_v, kg/s.
    pub y_v_kgps: f64,
    /// Z_w, kg/s.
    pub z_w_kgps: f64,
    /// N_r, kg m/s.
    pub n_r_kgmps: f64,
    /// X_|u|u, kg/m.
    pub x_uu_kgpm: f64,
    /// Y_|v|v, kg/m.
    pub y_vv_kgpm: f64,
    /// Z_|w|w, kg/m.
    pub z_ww_kgpm: f64,
    /// N_|r|r, kg m.
    pub n_rr_kgm: f64,
}

/// BlueROV2 Heavy thrusters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ThrusterConfig {
    /// Maximum forward thrust of one thruster, N.
    pub max_forward_n: f64,
    /// Maximum reverse thrust of one thruster (positive number), N.
    pub max_reverse_n: f64,
    /// RPM at maximum forward thrust, for the RPM-equivalent (F ∝ rpm·|rpm|).
    pub max_rpm: f64,
    /// Horizontal thrusters' |x| and |y| moment arms in {B}, m.
    pub horizontal_arm_m: [f64; 2],
    /// Vertical thrusters' |x| and |y| moment arms in {B}, m.
    pub vertical_arm_m: [f64; 2],
    /// Thruster watchdog: a force command older than this is replaced by
    /// zero thrust, s.
    pub command_timeout_s: f64,
}

/// Environment of the run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentConfig {
    /// Constant irrotational current in {U}: north, east, m/s (Section 6.2.2).
    pub current_ned_mps: [f64; 2],
    /// Initial position, NED, m (Section 6.2.2: (15, 0)).
    pub initial_position_ned_m: [f64; 3],
    /// Initial yaw, degrees.
    pub initial_yaw_deg: f64,
}

/// Navigation output.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NavConfig {
    /// Standard deviation of white position noise, m (0 = off).
    pub position_noise_m: f64,
    /// Standard deviation of white yaw noise, degrees (0 = off).
    pub yaw_noise_deg: f64,
    /// Standard deviation of white velocity noise, m/s (0 = off).
    pub velocity_noise_mps: f64,
    /// Random-walk drift of the horizontal position (north and east, each),
    /// m/√s: the bias grows as σ·√t (0 = off, no random draw).
    #[serde(default)]
    pub position_drift_m_per_sqrt_s: f64,
    /// Random-walk drift of the yaw, degrees/√s (0 = off, no random draw).
    #[serde(default)]
    pub yaw_drift_deg_per_sqrt_s: f64,
}

impl NavConfig {
    /// True when navigation drifts (a random-walk bias is integrated).
    pub fn drift_on(&self) -> bool {
        self.position_drift_m_per_sqrt_s > 0.0 || self.yaw_drift_deg_per_sqrt_s > 0.0
    }
}

/// The net cage of Table 4.1 and the open assumptions of its model.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneConfig {
    /// Centre of the cage in {U} on the map, m (Section 6.2.2): the
    /// detector's prior and guidance's knowledge. The simulated cage is at
    /// [`SceneConfig::true_cage_center_ned_m`].
    pub cage_center_ned_m: [f64; 2],
    /// Error of the map: the true cage centre is `cage_center_ned_m` plus
    /// this, north and east, m (0 = the map is exact).
    #[serde(default)]
    pub map_error_ned_m: [f64; 2],
    /// Error of the map's post layout: the true posts stand at the map's
    /// bearings (post i at 2π i / n from north) plus this, about the true
    /// centre, degrees (0 = the map's layout is exact).
    #[serde(default)]
    pub map_post_rotation_deg: f64,
    /// Diameter of the circle of posts, m (Table 4.1).
    pub post_circle_diameter_m: f64,
    /// Number of posts (Section 4.1).
    pub post_count: u32,
    /// Height of the posts from the surface, m (Table 4.1).
    pub post_height_m: f64,
    /// Post diameter, m. Assumption: not given by the thesis.
    pub post_diameter_m: f64,
    /// Height of the net spheroid, m (Table 4.1).
    pub net_height_m: f64,
    /// Depth of the net's widest section, m. Assumption from "pole and net
    /// merge at 4 m depth" (Fig. 4.12).
    pub net_equator_depth_m: f64,
    /// Horizontal radius of the net at its equator, m. Assumption.
    pub net_equator_radius_m: f64,
    /// Post reflectivity (0–1). Assumption.
    pub post_reflectivity: f64,
    /// Net reflectivity (0–1). Assumption.
    pub net_reflectivity: f64,
    /// Water-surface reflectivity used for multipath lines (0–1). Assumption.
    pub surface_reflectivity: f64,
    /// Seabed depth, m; 0 disables the seabed.
    pub seabed_depth_m: f64,
    /// Seabed reflectivity (0–1).
    pub seabed_reflectivity: f64,
    /// Amplitude transmitted through the net mesh per crossing (0–1). Assumption:
    /// the net is a permeable mesh that echoes weakly and lets most sound through.
    pub net_transmission: f64,
}

impl SceneConfig {
    /// Where the cage really is (what the simulator renders and the ground
    /// truth metrics measure against): the map's centre plus the map error.
    pub fn true_cage_center_ned_m(&self) -> [f64; 2] {
        if self.map_error_ned_m == [0.0, 0.0] {
            // Exactly the map's (the sign of a zero centre kept).
            return self.cage_center_ned_m;
        }
        [
            self.cage_center_ned_m[0] + self.map_error_ned_m[0],
            self.cage_center_ned_m[1] + self.map_error_ned_m[1],
        ]
    }
    /// Radius of the circle of posts r_m, m.
    pub fn post_radius_m(&self) -> f64 {
        self.post_circle_diameter_m / 2.0
    }
    /// The post centres around a cage centre `centre_ned_m` (the map's, the
    /// true one or a tracked one), NED, m: post i at bearing 2π i / n from
    /// north on the circle of radius r_m (Table 4.1's layout). The one
    /// placement the world, the overlays, the metrics and guidance's
    /// clearance use.
    pub fn post_positions_ned_m(&self, centre_ned_m: [f64; 2]) -> Vec<[f64; 2]> {
        self.post_positions_at_phase_ned_m(centre_ned_m, 0.0)
    }
    /// The posts as they really stand around `centre_ned_m`: the map's
    /// layout turned by `map_post_rotation_deg` (what the world renders and
    /// the ground-truth clearance measures).
    pub fn true_post_positions_ned_m(&self, centre_ned_m: [f64; 2]) -> Vec<[f64; 2]> {
        self.post_positions_at_phase_ned_m(centre_ned_m, self.map_post_rotation_deg.to_radians())
    }
    /// The posts around `centre_ned_m` with post 0 at bearing `phase_rad`
    /// from north and post i at `phase_rad` + 2π i / n (a lattice phase
    /// tracked from the sonar's returns, or the map's 0).
    pub fn post_positions_at_phase_ned_m(
        &self,
        centre_ned_m: [f64; 2],
        phase_rad: f64,
    ) -> Vec<[f64; 2]> {
        let n = self.post_count as usize;
        let rm = self.post_radius_m();
        (0..n)
            .map(|i| {
                let a = phase_rad + std::f64::consts::TAU * i as f64 / n as f64;
                [
                    centre_ned_m[0] + rm * a.cos(),
                    centre_ned_m[1] + rm * a.sin(),
                ]
            })
            .collect()
    }
    /// Distance between neighbouring posts d_pole, m (chord).
    pub fn post_spacing_m(&self) -> f64 {
        let n = f64::from(self.post_count.max(1));
        2.0 * self.post_radius_m() * (std::f64::consts::PI / n).sin()
    }
}

/// Sensor (Table 4.2) and simulator parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SonarConfig {
    /// `sim`, `replay:FILE` or `external`.
    pub producer: SonarProducer,
    /// `producer = "external"` in lockstep: how long the first tick waits
    /// for the outside producer to join, s (0: start at once and hold).
    #[serde(default = "external_wait_s")]
    pub external_wait_s: f64,
    /// `producer = "oculus:…"`: the fire's gain, percent.
    #[serde(default = "oculus_gain_percent")]
    pub oculus_gain_percent: f64,
    /// The fire's gamma correction (0–255; 127 ≈ 0.5).
    #[serde(default = "oculus_gamma")]
    pub oculus_gamma: u8,
    /// The fire's salinity, ppt (35 sea water, 0 fresh).
    #[serde(default = "oculus_salinity_ppt")]
    pub oculus_salinity_ppt: f64,
    /// How long a fire waits for its ping (and a connection, and with
    /// `oculus:auto` a status broadcast), s.
    #[serde(default = "oculus_timeout_s")]
    pub oculus_timeout_s: f64,
    /// `oculus:auto`: the UDP port of the sonar's status broadcast.
    #[serde(default = "oculus_status_port")]
    pub oculus_status_port: u16,
    /// `producer = "oculus:…"`: write every message the sonar sent to
    /// `sonar.oculus` in the run directory, in the Oculus viewer's log
    /// format (replayable with `--sonar replay:FILE.oculus`).
    #[serde(default)]
    pub oculus_log: bool,
    /// The emulator restarts (drops the link) at this run time, s (0: never).
    #[serde(default)]
    pub oculus_emu_restart_at_s: f64,
    /// ... and refuses connections for this long, s.
    #[serde(default = "oculus_emu_restart_for_s")]
    pub oculus_emu_restart_for_s: f64,
    /// The emulator's link fault, on every `oculus_emu_fault_every`-th ping.
    #[serde(default = "oculus_emu_fault")]
    pub oculus_emu_fault: OculusEmuFault,
    /// ... every this many pings (0: never).
    #[serde(default)]
    pub oculus_emu_fault_every: u32,
    /// `slow`: how long the ping takes to arrive, s.
    #[serde(default = "oculus_emu_slow_s")]
    pub oculus_emu_slow_s: f64,
    /// Operating frequency, Hz.
    pub frequency_hz: f64,
    /// Horizontal field of view, degrees.
    pub horizontal_fov_deg: f64,
    /// Vertical field of view, degrees.
    pub vertical_fov_deg: f64,
    /// Number of beams.
    pub n_beams: u32,
    /// Number of range bins.
    pub n_bins: u32,
    /// Maximum range R, m.
    pub range_max_m: f64,
    /// Signal bandwidth, Hz (Δr = c / 2B).
    pub bandwidth_hz: f64,
    /// Speed of sound, m/s.
    pub sound_speed_mps: f64,
    /// Sonar position in {B}, m.
    pub mount_position_body_m: [f64; 3],
    /// Rays over each beam's vertical aperture.
    pub rays_per_beam: u32,
    /// Absorption, dB/m (two-way applied).
    pub absorption_db_per_m: f64,
    /// Background noise amplitude relative to a unit echo at 1 m.
    pub noise_level: f64,
    /// Gain applied before log compression, dB.
    pub gain_db: f64,
    /// Log compression: dB mapped onto the 0–255 range.
    pub dynamic_range_db: f64,
    /// Amplitude of the sinc coupling to neighbouring beams (0–1).
    pub beam_coupling: f64,
    /// Draw surface multipath lines.
    pub surface_multipath: bool,
    /// Gaussian range spread of the band-limited pulse, in range bins (σ).
    pub pulse_sigma_bins: f64,
    /// Amplitude of the first sonar–surface–sonar reverberation line relative
    /// to a unit echo at 1 m (0 = none); later orders fall off by the surface
    /// reflectivity.
    pub surface_reverb_level: f64,
    /// Floor of the vertical beam pattern (amplitude) for echoes arriving from
    /// outside the vertical aperture, e.g. surface-multipath ghosts.
    pub vertical_sidelobe_level: f64,
    /// The receiver's time-varied gain off the echo's loss, dB per metre of
    /// range about mid-range (0 = none): the water's grey rises along range
    /// (> 0) or falls (< 0), as a real sonar's TVG that over- or
    /// under-compensates spreading and absorption makes it.
    #[serde(default)]
    pub tvg_slope_db_per_m: f64,
    /// Threads of the simulator's data-parallel render stages (the echoes
    /// laid into the field, speckle and compression, each in a band of
    /// range bins): the same frame for any count, 1 = the caller's thread.
    #[serde(default = "one_thread")]
    pub render_threads: u32,
    /// LOOK (issue 36: images made another way; none of these is on by
    /// default). The display law of the 8-bit image: "log" (grey ∝ dB over
    /// `dynamic_range_db`) or "linear" (grey ∝ amplitude, full scale at 0 dB
    /// after `gain_db`).
    #[serde(default = "display_law_log")]
    pub display_law: String,
    /// Gamma applied to the normalised grey (grey = 255 · x^γ; 1 = none).
    #[serde(default = "unit_gamma")]
    pub display_gamma: f64,
    /// The pulse's exponential tail behind a sharp rise, bins (e-folding;
    /// 0 = the symmetric Gaussian of `pulse_sigma_bins`).
    #[serde(default)]
    pub pulse_tail_bins: f64,
    /// Correlation of the background noise along range, bins (a moving
    /// average of this many cells; 0 or 1 = white, as by default).
    #[serde(default)]
    pub noise_corr_bins: f64,
    /// ... and across beams, beams.
    #[serde(default)]
    pub noise_corr_beams: f64,
    /// Volume reverberation (plankton, bubbles, a turbid layer): a diffuse
    /// complex Gaussian return in every cell, this rms amplitude relative to
    /// a unit echo at 1 m (0 = none).
    #[serde(default)]
    pub volume_reverb_level: f64,
    /// Size of its patches, m (along range; across at mid-range).
    #[serde(default = "reverb_patch_m")]
    pub volume_reverb_patch_m: f64,
    /// Patchiness: the standard deviation of the patches' log-amplitude,
    /// nepers (0 = uniform; 1 = patches ~e times the mean and ~1/e).
    #[serde(default)]
    pub volume_reverb_patchiness: f64,
}

fn reacquire_confirm_pings() -> u32 {
    5
}

fn map_gate_m() -> f64 {
    4.0
}

fn display_law_log() -> String {
    "log".into()
}

fn unit_gamma() -> f64 {
    1.0
}

fn reverb_patch_m() -> f64 {
    2.0
}

fn one_thread() -> u32 {
    1
}

fn external_wait_s() -> f64 {
    10.0
}

fn oculus_gain_percent() -> f64 {
    50.0
}

fn oculus_gamma() -> u8 {
    127
}

fn oculus_salinity_ppt() -> f64 {
    35.0
}

fn oculus_timeout_s() -> f64 {
    2.0
}

/// liboculus `StatusBroadcastPort`.
fn oculus_status_port() -> u16 {
    52102
}

fn oculus_emu_restart_for_s() -> f64 {
    1.0
}

fn wall_oblique_length_m() -> f64 {
    4.0
}

fn wall_track_support_share() -> f64 {
    0.5
}

fn oculus_emu_fault() -> OculusEmuFault {
    OculusEmuFault::None
}

fn oculus_emu_slow_s() -> f64 {
    0.5
}

impl SonarConfig {
    /// The sonar's mount on the vehicle: {M} is {B} translated by
    /// `mount_position_body_m`.
    pub fn mount(&self) -> shared_types::frames::Mount {
        shared_types::frames::Mount::new(self.mount_position_body_m)
    }
}

fn one_ring() -> u32 {
    1
}

/// Detector parameters (Sections 4.3–4.5, 6.1.8).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DetectorConfig {
    /// OpenCV `bilateralFilter` diameter d, px. Assumption.
    pub bilateral_d: i32,
    /// OpenCV sigmaColor (σ_r of Eq. 4.5), grey levels. Assumption.
    pub bilateral_sigma_color: f64,
    /// OpenCV sigmaSpace (σ_s of Eq. 4.5), px. Assumption.
    pub bilateral_sigma_space: f64,
    /// Binary threshold ξ (Eq. 4.8), grey level. Assumption.
    pub threshold: u8,
    /// When positive, ξ is this many grey levels above the median grey of the fan's
    /// nonzero pixels of each frame instead of `threshold` (a threshold on
    /// the returns' level over the water's, which a sonar's gain moves with
    /// the returns). 0 = the fixed ξ.
    #[serde(default)]
    pub threshold_above_median_grey: f64,
    /// The water's level for `threshold_above_median_grey`: this quantile
    /// of the fan's grey (0.5 = the median).
    pub threshold_level_quantile: f64,
    /// When positive, ξ is the grey that this share of the fan's water
    /// exceeds, read from a Weibull distribution fitted to the fan's grey
    /// at its quartiles each frame (a CFAR's false-alarm rate); it takes
    /// precedence over `threshold_above_median_grey`. 0 = off.
    #[serde(default)]
    pub threshold_false_alarm: f64,
    /// The CFAR along range: `threshold_false_alarm`'s fit is made on this
    /// many annuli of the fan about the sonar, ξ interpolated between them
    /// (1 = one fit for the whole fan).
    #[serde(default = "one_ring")]
    pub threshold_range_rings: u32,
    /// With the CFAR, ξ stands at least this far above the water's median
    /// grey (of the flattened fan), grey; 0 = no floor.
    #[serde(default)]
    pub threshold_floor_above_median_grey: f64,
    /// Only blobs at most this elongated count as posts on the lattice
    /// (0 = any blob).
    #[serde(default)]
    pub post_max_elongation: f64,
    /// Pole detection applies below this distance, m (Section 6.2.2: 2.9).
    pub d_critical_m: f64,
    /// Minimum blob area for the pole, px (Section 6.2.2: 100).
    pub a_min_px: u32,
    /// Maximum distance from the pole to a blob behind it, px. Assumption.
    pub d_max_px: f64,
    /// Tolerance around d_pole when looking for further poles, px. Assumption.
    pub d_pole_tolerance_px: f64,
    /// MSE threshold ε of the inner-point filter, px² (Section 6.2.2: 0.5).
    pub mse_threshold_px2: f64,
    /// Maximum rounds of the inner-point filter.
    pub max_filter_rounds: u32,
    /// Minimum points for a circle fit.
    pub min_points: u32,
    /// Blobs smaller than this are ignored as speckle, px. Assumption.
    pub min_blob_area_px: u32,
    /// Distance correction f(γ) = c0 + c1 γ + c2 γ² (Eq. 6.13), γ in rad, m.
    pub distance_correction: [f64; 3],
    /// Range-proportional part of the correction, m per m of raw distance
    /// beyond 2.5 m (improvement over Eq. 6.13; 0 = thesis).
    #[serde(default)]
    pub distance_correction_per_m: f64,
    /// Maximum jump of the centre between two detections, m, before the
    /// estimate is flagged implausible. Assumption.
    pub max_center_jump_m: f64,
    /// At most this many blob pixels go into one circle fit; more are
    /// subsampled with a fixed stride (deterministic). Assumption.
    pub max_fit_points: u32,
    /// Eq. 4.24 distance to the nearest blob's centroid (the thesis) instead
    /// of to its nearest pixel (the default: robust to pole/net merging).
    pub distance_to_centroid: bool,
    /// IMPROVEMENT (not in the thesis): when an initial condition is known,
    /// only blob pixels within this radial distance of the prior circle
    /// (|f(tᵢ; β₀) − r| ≤ gate) enter the fit — a validation gate that keeps
    /// the net band well inside the posts and speckle out of the fit. m;
    /// 0 = off (the thesis).
    #[serde(default)]
    pub fit_gate_m: f64,
    /// IMPROVEMENT (not in the thesis): the inner-point filter (Fig. 4.8)
    /// stops before it would keep fewer than this fraction of the points it
    /// started with (with ε = 0.5 px² it otherwise peels a thick band down to
    /// a handful of pixels). 0 = only `min_points` (the thesis).
    #[serde(default)]
    pub inner_filter_min_keep: f64,
    /// Validity from evidence: a frame with fewer than this share of its fan
    /// above 0 is blank (0 = off).
    pub blank_share: f64,
    /// A frame with more than this share of its fan at full scale is
    /// saturated (0 = off).
    pub saturated_share: f64,
    /// A frame whose thresholded fan is white over more than this share is
    /// cluttered (0 = off).
    pub max_white_share: f64,
    /// Half-width of the band around the fitted circle that must hold its
    /// returns, m.
    pub evidence_band_m: f64,
    /// Smallest angular span of the circle supported by returns in the band,
    /// degrees (0 = off).
    pub min_support_deg: f64,
    /// Smallest grey contrast of the band against the water just outside
    /// it (0 = off).
    pub min_contrast_grey: f64,
    /// The distance is to the nearest blob whose nearest pixel lies within
    /// this band of the fitted circle, m (0 = the thesis: any blob).
    pub model_band_m: f64,
    /// The pole adjustment (Eq. 4.21–4.23) only for a pole within this of
    /// the fitted circle, m (0 = always, the thesis).
    pub pole_adjust_max_m: f64,
    /// With an initial condition, only a blob whose centroid lies within
    /// this of the prior circle is taken for the pole (Section 4.4.3), m
    /// (0 = the nearest blob, the thesis).
    pub pole_gate_m: f64,
    /// A circle must explain at least this share of the lattice sites
    /// (posts) in the sonar's fan (0 = off).
    pub min_visible_share: f64,
    /// The circle may slide along the sonar's line of sight by up to this
    /// much to the centre whose post lattice explains the most posts, m
    /// (0 = off).
    pub lattice_search_m: f64,
    /// The initial condition when not tracking (issue 16 item 4).
    pub acquisition: Acquisition,
    /// The circle fit's estimator.
    pub fit_estimator: FitEstimator,
    /// With `fit_estimator = "tukey"`: the biweight's final scale c, m.
    pub tukey_c_m: f64,
    /// Invalid pings in a row after which the track is dropped and the
    /// detector acquires again.
    pub reacquire_after_invalid: u32,
    /// Hough accumulator cell of the acquisition search, m.
    pub acquire_cell_m: f64,
    /// Hypotheses (accumulator peaks) refined per acquisition.
    pub acquire_candidates: u32,
    /// Hypotheses refined per check of a track (`acquire_check_every`).
    pub check_candidates: u32,
    /// Least evidence for an acquired circle: separate returns on it.
    pub acquire_min_returns: f64,
    /// While tracking, search again every this many pings (0 = never).
    pub acquire_check_every: u32,
    /// Threads of the data-parallel stages (the acquisition's hypotheses);
    /// the result is the same for any count, 1 = all on the caller's thread.
    pub threads: u32,
    /// With `acquisition = "search"`, least returns on a tracked circle.
    pub track_min_returns: f64,
    /// A new track is published valid after this many valid pings in a
    /// row within `confirm_gate_m` of each other in NED (1 = at once).
    pub confirm_pings: u32,
    /// Largest move in NED between two confirming detections, m.
    pub confirm_gate_m: f64,
    /// The net wall's distance from the leading edge of its return (the
    /// onset along each beam), not the middle of its band.
    pub wall_leading_edge: bool,
    /// The post circle fitted to each blob's pixels moved so the blob is
    /// centred on the peak of its return along the line of sight, not on
    /// its middle; and the distance (Eq. 4.24) read at the peak of the
    /// nearest post's front, not at its nearest pixel (`distance_correction`
    /// is calibrated for it: c0 −0.316 m on, −0.458 m off).
    pub post_leading_edge: bool,
    /// After a confirmed track was lost, a detection farther than this from
    /// its last centre in NED is confirmed over `reacquire_confirm_pings`
    /// pings in a row, m (0 = off).
    pub reacquire_gate_m: f64,
    /// Pings in a row at the same place in NED that confirm such a
    /// re-acquisition away from the lost track, without a map.
    #[serde(default = "reacquire_confirm_pings")]
    pub reacquire_confirm_pings: u32,
    /// With a map: a re-acquisition away from the lost track whose centre
    /// in NED is also farther than this from the map's is never trusted
    /// (both contradict it), m (0 = off).
    #[serde(default = "map_gate_m")]
    pub map_gate_m: f64,
    /// Post sites with no blob count as returns where they stand this many
    /// robust sd over the water around them (`evidence::local_returns`);
    /// 0 = off.
    #[serde(default)]
    pub local_return_z: f64,
    /// The sonar's horizontal −3 dB beam width, deg: a far post's local
    /// return may be longer across the beams by its widening there
    /// (`evidence::Beam`); 0 = no widening.
    #[serde(default)]
    pub beam_width_deg: f64,
    /// A blob's elongation (`post_max_elongation`) from its brighter half
    /// (`Blob::measure_core`) rather than all its pixels.
    #[serde(default)]
    pub post_core_elongation: bool,
    /// A new track whose circle explains fewer posts than this on the
    /// lattice (`returns`, counted with the search) needs at least two
    /// confirming pings whatever `confirm_pings` says (0 = off).
    pub confirm_strong_returns: f64,
    /// What the detector fits: the post circle or the net wall (issue 17).
    pub model: NetModel,
    /// The wall's model: an arc of the pen's net radius or a line.
    pub wall_shape: WallShape,
    /// Half-width of the band of the wall model that holds its returns, m.
    pub wall_band_m: f64,
    /// RANSAC hypotheses (pairs of returns) per frame.
    pub wall_ransac_iterations: u32,
    /// Least bearing span (seen from the sonar) of the wall's returns, deg.
    pub wall_min_span_deg: f64,
    /// Least share of the 1° bearing bins within that span holding returns.
    pub wall_min_fill: f64,
    /// Least length of the visible wall (chord of its extreme returns), m.
    pub wall_min_length_m: f64,
    /// While tracking, a wall spanning less than `wall_min_span_deg` is
    /// still one when its chord is at least this long, m (a net turned
    /// towards the line of sight).
    #[serde(default = "wall_oblique_length_m")]
    pub wall_oblique_length_m: f64,
    /// While tracking, the share of `wall_min_span_deg`, `wall_min_fill`
    /// and `wall_min_length_m` a stretch of net needs where it lies on the
    /// tracked one (the net beside a hole).
    #[serde(default = "wall_track_support_share")]
    pub wall_track_support_share: f64,
    /// While tracking a wall, largest change of its distance per ping, m.
    pub wall_gate_m: f64,
    /// While tracking a wall, largest change of its normal's bearing per
    /// ping, degrees.
    pub wall_gate_deg: f64,
}

/// Outer loop parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GuidanceConfig {
    /// Desired distance to the net d_desired, m (Table 6.1).
    pub desired_distance_m: f64,
    /// Nominal sway v_n, m/s (Table 6.1); positive = to starboard.
    pub nominal_sway_mps: f64,
    /// Inspection depths, m; one lap at each (T7: 1.5, 2.5, 4, 5.5).
    pub depths_m: Vec<f64>,
    /// `[from, to]`: plan the depths instead, from `from` to `to` m, spaced
    /// by the camera's footprint at `desired_distance_m`
    /// ([`CameraConfig::plan_depths`]; `depths_m` is replaced); `[]` = off.
    #[serde(default)]
    pub depth_plan_m: Vec<f64>,
    /// Distance PI K_P (Table 6.2).
    pub distance_kp: f64,
    /// Distance PI K_I (Table 6.2).
    pub distance_ki: f64,
    /// Saturation of the surge reference, m/s (Section 6.2.2: 0.3).
    pub surge_ref_max_mps: f64,
    /// `on_condition` (T1–T5: v_n once at the desired condition) or `bump` (T6, Eq. 5.32–5.34).
    pub sway_mode: SwayMode,
    /// c_d of Eq. 5.32 (T6: 1.0), 1/m².
    pub bump_c_d: f64,
    /// c_ψ of Eq. 5.32 (T6: 0.0044), 1/deg².
    pub bump_c_psi: f64,
    /// Desired condition: |e_d| below this, m. Assumption.
    pub condition_distance_tol_m: f64,
    /// Desired condition: |ψ − ψ_d| below this, degrees. Assumption.
    pub condition_yaw_tol_deg: f64,
    /// Alignment done when |α| below this, degrees. Assumption.
    pub align_tol_deg: f64,
    /// Depth reached when |z − z_d| below this, m (T7). Assumption.
    pub depth_tol_m: f64,
    /// Apply the yaw correction of Eq. 6.3–6.6.
    pub yaw_correction: bool,
    /// Apply the linear smoothing of Eq. 6.7.
    pub yaw_smoothing: bool,
    /// Limit on the rate at which the sway reference grows, m/s² (0 = the
    /// thesis's step from 0 to v_n). Decreases (laps, holds) stay immediate.
    pub sway_accel_limit_mps2: f64,
    /// Beyond the thesis: cruise speed of the approach profile, m/s (phase
    /// approach only; 0 = the thesis's distance PI capped at
    /// `surge_ref_max_mps` in the approach too).
    pub approach_speed_max_mps: f64,
    /// Approach profile: linear gain near the desired distance, 1/s.
    pub approach_gain_per_s: f64,
    /// Approach profile: braking deceleration of its square-root part, m/s².
    pub approach_brake_mps2: f64,
    /// Back-calculation gain K_a of the distance PI's anti-windup, 1/s
    /// (0 → 10 /s, the thesis's 1/Δt).
    pub distance_anti_windup_ka: f64,
    /// Limit on the rate at which |u_d| grows, m/s² (0 = steps). Decreases
    /// stay immediate.
    pub surge_accel_limit_mps2: f64,
    /// Propagate e_d between measurements with ė_d = −(u cos α + v sin α)
    /// (Eq. 5.29, sign as implemented, along the line of sight) from the ping
    /// time on, instead of holding it.
    pub distance_prediction: bool,
    /// Hold when no valid measurement arrived for this many sonar periods.
    pub stale_measurement_periods: f64,
    /// Lost-track recovery (issue 36): seconds in a stale hold before it
    /// starts (0 = never: the thesis's hold, until data returns).
    pub recovery_after_s: f64,
    /// Recovery: sway travel along the circle the track predicts, m.
    pub recovery_coast_m: f64,
    /// Recovery: half-width of the yaw sweep about the heading, deg.
    pub recovery_sweep_deg: f64,
    /// Recovery: duration of the sweep (one full period), s.
    pub recovery_sweep_s: f64,
    /// Recovery: stand-off added by backing away from the net, m.
    pub recovery_backoff_m: f64,
    /// Recovery: the back-off's speed, m/s.
    pub recovery_backoff_mps: f64,
    /// Clearance kept from every post remembered around the tracked centre,
    /// m (0 = off; needs the cage track).
    pub post_clearance_m: f64,
    /// Back-off speed per metre of clearance missing, 1/s.
    pub clearance_gain_per_s: f64,
    /// Largest back-off speed, m/s.
    pub clearance_speed_max_mps: f64,
    /// What an operator's abort from the topside does (issue 34): `hold`
    /// (stop where it is, for good) or `surface` (stop and rise to 0 m).
    #[serde(default = "default_operator_abort")]
    pub operator_abort: String,
    /// What guidance does after the last lap of the plan (issue 34): `stay`
    /// (phase done where the last lap ended, the thesis's end) or `return`
    /// (a return to start, as the operator's `return` command, then done).
    #[serde(default = "default_on_plan_done")]
    pub on_plan_done: String,
    /// A return to start ends its arc around the cage when the vehicle's
    /// bearing from the centre is within this of the start's, deg.
    #[serde(default = "default_return_bearing_tol_deg")]
    pub return_bearing_tol_deg: f64,
}

fn default_operator_abort() -> String {
    "hold".into()
}

fn default_on_plan_done() -> String {
    "stay".into()
}

fn default_return_bearing_tol_deg() -> f64 {
    1.0
}

/// One PID loop with output saturation.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PidConfig {
    /// K_P.
    pub kp: f64,
    /// K_I.
    pub ki: f64,
    /// K_D (0 for PI loops).
    pub kd: f64,
    /// Output saturation ±, N or N m (Eq. 6.1).
    pub output_limit: f64,
}

/// Inner loops (Tables 6.2 / 6.3).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    /// Surge PI with feed-forward (Eq. 5.10).
    pub surge: PidConfig,
    /// Sway PI with feed-forward (Eq. 5.16).
    pub sway: PidConfig,
    /// Yaw PID (Eq. 5.5), error in degrees as FAROL does.
    pub yaw: PidConfig,
    /// Depth PID (Eq. 5.23).
    pub depth: PidConfig,
    /// Back-calculation gain K_a = 1/δt, 1/s (Eq. 6.2); 0 = use 1/control period.
    pub anti_windup_ka: f64,
    /// References older than this put control in safe hold, s.
    pub references_timeout_s: f64,
    /// Feed the rate of ψ_d forward into the yaw derivative term (improvement
    /// over Eq. 5.5, which lags a ramping reference by K_D·ψ̇_d/K_P).
    pub yaw_rate_feedforward: bool,
    /// Feed m_v·v̇_d (rate of the sway reference) forward into the sway law.
    pub sway_accel_feedforward: bool,
    /// Beyond Eq. 5.10: add m_u·u̇_d while the surge reference ramps or
    /// follows the approach profile's braking curve (phase approach only).
    pub surge_accel_feedforward: bool,
    /// Water-current estimator feeding the surge and sway feed-forward
    /// (beyond the thesis, whose Eq. 5.10/5.16 feed forward the damping of
    /// the over-ground velocity and leave a current to the small K_I).
    pub current_observer: CurrentObserverConfig,
}

/// Estimator of a constant, irrotational water current (Eq. 3.14 with
/// ν_r = ν − ν_c, the current constant in NED as in Eq. 6.15).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CurrentObserverConfig {
    /// False = the thesis's feed-forward of the over-ground velocity.
    pub enabled: bool,
    /// Gain L of the body-velocity innovation of the observer, 1/s.
    pub velocity_gain_per_s: f64,
    /// Gain k with which the innovation, rotated to NED, moves the current
    /// estimate, 1/s (estimate rate per m/s of innovation).
    pub current_gain_per_s: f64,
    /// Bound on the magnitude of the current estimate, m/s.
    pub max_current_mps: f64,
}

/// Deadline monitoring (ARCHITECTURE.md §6 "Deadline monitoring").
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MonitorConfig {
    /// Deadline of a loop as a fraction of its period.
    pub deadline_fraction: f64,
    /// Minimum inner/outer rate ratio (Section 5.3: 5–10×).
    pub min_rate_ratio: f64,
    /// Health publication period, s.
    pub health_period_s: f64,
}

/// The recording (`recording.mcap`) of long runs: rotation into segments
/// and a bound on their disk use. All off (0) by default: one file.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RecordingConfig {
    /// A new segment after this many MB of messages (0 = never).
    pub rotate_mb: f64,
    /// A new segment after this many seconds of the run's clock (0 = never).
    pub rotate_s: f64,
    /// Finished segments beyond this many MB on disk are deleted, oldest
    /// first, each with an event (0 = keep all).
    pub max_total_mb: f64,
    /// Seconds of the series (control samples, measurements) the recorder
    /// keeps in memory for the metrics (0 = all); the CSV files get every
    /// row as it comes.
    pub series_memory_s: f64,
}

/// The cage track (crate `netinspect-track`): an EKF on the cage centre in
/// NED that guidance feeds with every valid measurement and reads at 10 Hz.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TrackConfig {
    /// false = guidance takes each valid measurement as it comes (the thesis).
    pub enabled: bool,
    /// Standard deviation of a measured centre, each axis, m.
    pub centre_sigma_m: f64,
    /// Standard deviation of a measured distance to the post circle, m.
    pub distance_sigma_m: f64,
    /// Random walk of the centre in NED (navigation drift, net motion), m/√s.
    pub process_noise_m_per_sqrt_s: f64,
    /// Mahalanobis gate on the innovation of (α, d) (χ², 2 dof).
    pub gate_chi2: f64,
    /// Rejected measurements in a row, each with its centre farther than
    /// `restart_offset_m` from the track, after which the track restarts
    /// from the last of them (the detector has re-acquired elsewhere).
    pub reset_after_rejects: u32,
    /// See `reset_after_rejects`, m.
    pub restart_offset_m: f64,
    /// A track without an accepted measurement for this long is dropped, s.
    pub lost_after_s: f64,
}

impl Default for TrackConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            centre_sigma_m: 0.1,
            distance_sigma_m: 0.05,
            process_noise_m_per_sqrt_s: 0.03,
            gate_chi2: 9.21,
            reset_after_rejects: 3,
            restart_offset_m: 1.0,
            lost_after_s: 8.0,
        }
    }
}

/// The live operator view (`--live ADDR:PORT` sets `bind`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LiveConfig {
    /// `ADDR:PORT` the recorder serves the live view on; empty = off.
    pub bind: String,
    /// Sonar frames (with their metadata and annotations) sent per wall
    /// second at most; the others are not sent live (all are recorded).
    pub max_frame_hz: f64,
    /// Messages of any other periodic channel sent per wall second at most
    /// (events and deadline misses always go).
    pub max_channel_hz: f64,
    /// Messages queued per client before its oldest is dropped.
    pub client_queue: u32,
    /// Clients served at once.
    pub max_clients: u32,
}

impl Default for LiveConfig {
    fn default() -> Self {
        Self {
            bind: String::new(),
            max_frame_hz: 2.0,
            max_channel_hz: 20.0,
            client_queue: 64,
            max_clients: 4,
        }
    }
}

/// The uplink to the topside over Zenoh (issue 34). What goes is what the
/// recorder records, decimated in run time (deterministic: the same
/// messages for the same scenario and seed), then paid from a byte budget
/// in wall time.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TetherConfig {
    /// Zenoh endpoints to connect to (`tcp/HOST:PORT`, `tls/HOST:PORT`).
    pub connect: Vec<String>,
    /// Zenoh endpoints to listen on (a topside connects to the vehicle).
    pub listen: Vec<String>,
    /// A Zenoh config file (json5) the session starts from: TLS
    /// certificates, access control; empty = Zenoh's defaults.
    pub zenoh_config: String,
    /// The vehicle's name on the network (`netinspect/<vehicle>/…`); empty
    /// = the run name.
    pub vehicle: String,
    /// Sonar frames (with their metadata and annotations) per run second at
    /// most.
    pub max_frame_hz: f64,
    /// Messages of any other periodic channel per run second at most
    /// (events and deadline misses always go).
    pub max_channel_hz: f64,
    /// Wire size of one frame at most, kB: it is reduced by 2, 4, 8 (block
    /// maximum) until it fits, else not sent.
    pub frame_max_kb: f64,
    /// Bytes on the wire per wall second at most, kB/s (1 kB = 1000 B).
    pub budget_kb_per_s: f64,
    /// Sent messages kept for a topside's gaps, MB.
    pub buffer_mb: f64,
    /// Messages the recorder may queue for the uplink thread.
    pub queue: u32,
    /// zstd level of the payloads.
    pub zstd_level: u32,
    /// Wall seconds the end of a run waits for the topside to acknowledge
    /// everything (not at all when no topside is attached).
    pub flush_timeout_s: f64,
    /// When no topside is attached any more: `carry_on`, or `hold` (the
    /// uplink pauses the inspection after `hold_after_s` and resumes it
    /// when a topside is back).
    pub on_loss: String,
    /// Wall seconds without a topside before the hold; Zenoh notices a
    /// severed link after its lease (10 s), so the hold starts about
    /// 10 s + this after the cut.
    pub hold_after_s: f64,
}

impl TetherConfig {
    /// Whether the uplink runs.
    pub fn enabled(&self) -> bool {
        !self.connect.is_empty() || !self.listen.is_empty()
    }
}

impl Default for TetherConfig {
    fn default() -> Self {
        Self {
            connect: Vec::new(),
            listen: Vec::new(),
            zenoh_config: String::new(),
            vehicle: String::new(),
            max_frame_hz: 0.5,
            max_channel_hz: 2.0,
            frame_max_kb: 60.0,
            budget_kb_per_s: 250.0,
            buffer_mb: 64.0,
            queue: 1024,
            zstd_level: 3,
            flush_timeout_s: 3.0,
            on_loss: "carry_on".into(),
            hold_after_s: 5.0,
        }
    }
}

/// Supervision of the launcher.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SupervisionConfig {
    /// Restarts allowed per process; 0 = a crash ends the mission.
    pub max_restarts: u32,
    /// Seconds (wall) the plant waits for an answer to a tick before it reports the participant as missing.
    pub tick_timeout_s: f64,
    /// Simulated seconds between a crash and the restart (lockstep; in
    /// realtime the restart is immediate and takes what it takes).
    pub restart_delay_s: f64,
}

/// Where the text of a config layer came from.
#[derive(Debug, Clone)]
pub enum Source {
    /// Built-in defaults.
    Default,
    /// A shipped scenario, by name.
    Scenario(String),
    /// A file.
    File(PathBuf),
}

impl Source {
    fn label(&self) -> String {
        match self {
            Source::Default => "default.toml".into(),
            Source::Scenario(n) => format!("scenario {n}"),
            Source::File(p) => p.display().to_string(),
        }
    }
}

fn parse_table(text: &str, origin: &str) -> Result<toml::Table, ConfigError> {
    text.parse::<toml::Table>()
        .map_err(|e| ConfigError::Syntax {
            origin: origin.to_string(),
            message: e.to_string(),
        })
}

/// Checks that every key of `layer` exists in `reference`, reporting the
/// first unknown one with its dotted path.
fn check_keys(
    layer: &toml::Table,
    reference: &toml::Table,
    prefix: &str,
    origin: &str,
) -> Result<(), ConfigError> {
    for (k, v) in layer {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match (reference.get(k), v) {
            (None, _) => {
                return Err(ConfigError::UnknownKey {
                    origin: origin.to_string(),
                    key,
                })
            }
            (Some(toml::Value::Table(r)), toml::Value::Table(t)) => check_keys(t, r, &key, origin)?,
            _ => {}
        }
    }
    Ok(())
}

fn merge(base: &mut toml::Table, layer: toml::Table) {
    for (k, v) in layer {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(t)) => merge(b, t),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Parses the string at the dotted `key` of `table` as a `T`, so that an
/// unknown value is reported with the key and the allowed values (serde's own
/// error knows neither). A missing key or a non-string is left to serde.
fn check_choice<T: std::str::FromStr<Err = ChoiceError>>(
    table: &toml::Table,
    key: &str,
) -> Result<(), ConfigError> {
    let mut parts = key.split('.');
    let mut value = parts.next().and_then(|p| table.get(p));
    for p in parts {
        value = value.and_then(|v| v.get(p));
    }
    match value {
        Some(toml::Value::String(s)) => match s.parse::<T>() {
            Ok(_) => Ok(()),
            Err(e) => Err(ConfigError::OutOfRange {
                key: key.to_string(),
                value: format!("\"{s}\""),
                allowed: e.allowed,
            }),
        },
        _ => Ok(()),
    }
}

/// Checks `faults.sensor[i].kind` like [`check_choice`] (an array of tables
/// has no dotted path of its own).
fn check_sensor_fault_kinds(table: &toml::Table) -> Result<(), ConfigError> {
    let Some(toml::Value::Array(list)) = table.get("faults").and_then(|f| f.get("sensor")) else {
        return Ok(());
    };
    for (i, item) in list.iter().enumerate() {
        if let Some(toml::Value::String(s)) = item.get("kind") {
            if let Err(e) = s.parse::<SensorFaultKind>() {
                return Err(ConfigError::OutOfRange {
                    key: format!("faults.sensor[{i}].kind"),
                    value: format!("\"{s}\""),
                    allowed: e.allowed,
                });
            }
        }
    }
    Ok(())
}

/// Builds a configuration in layers: defaults, then the scenario (a shipped
/// name or a file path), then `key=value` overrides.
#[derive(Debug, Clone)]
pub struct Loader {
    table: toml::Table,
    reference: toml::Table,
}

impl Loader {
    /// Starts from the built-in defaults.
    pub fn new() -> Result<Self, ConfigError> {
        let table = parse_table(DEFAULT_TOML, "default.toml")?;
        Ok(Self {
            reference: table.clone(),
            table,
        })
    }

    /// Merges a layer of TOML text.
    pub fn layer(&mut self, text: &str, source: &Source) -> Result<&mut Self, ConfigError> {
        let origin = source.label();
        let t = parse_table(text, &origin)?;
        check_keys(&t, &self.reference, "", &origin)?;
        merge(&mut self.table, t);
        Ok(self)
    }

    /// Merges a shipped scenario by name, or a file if `name` is a path.
    pub fn scenario(&mut self, name: &str) -> Result<&mut Self, ConfigError> {
        if let Some((_, text)) = SCENARIOS.iter().find(|(n, _)| n.eq_ignore_ascii_case(name)) {
            return self.layer(text, &Source::Scenario(name.to_string()));
        }
        let path = Path::new(name);
        if path.is_file() {
            return self.file(path);
        }
        let names: Vec<&str> = SCENARIOS.iter().map(|(n, _)| *n).collect();
        Err(ConfigError::UnknownScenario(
            name.to_string(),
            names.join(", "),
        ))
    }

    /// Merges a file.
    pub fn file(&mut self, path: &Path) -> Result<&mut Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        self.layer(&text, &Source::File(path.to_path_buf()))
    }

    /// Applies `key=value`; the value is parsed as TOML, else taken as a string.
    pub fn set(&mut self, assignment: &str) -> Result<&mut Self, ConfigError> {
        let (key, raw) = assignment
            .split_once('=')
            .ok_or_else(|| ConfigError::BadOverride(assignment.to_string()))?;
        let key = key.trim();
        let raw = raw.trim();
        let value: toml::Value = format!("v = {raw}")
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(raw.to_string()));
        let mut layer = toml::Table::new();
        let parts: Vec<&str> = key.split('.').collect();
        let mut cursor = &mut layer;
        for (i, p) in parts.iter().enumerate() {
            if i + 1 == parts.len() {
                cursor.insert((*p).to_string(), value.clone());
            } else {
                cursor = match cursor
                    .entry((*p).to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                {
                    toml::Value::Table(t) => t,
                    _ => return Err(ConfigError::BadOverride(assignment.to_string())),
                };
            }
        }
        let origin = format!("--set {assignment}");
        check_keys(&layer, &self.reference, "", &origin)?;
        // A value of another kind than the key's own (a string for an
        // array, say) names the key and the form it takes.
        let mut reference = Some(&self.reference);
        for p in &parts[..parts.len() - 1] {
            reference = reference.and_then(|t| t.get(*p)).and_then(|v| v.as_table());
        }
        if let Some(expected) = reference.and_then(|t| t.get(parts[parts.len() - 1])) {
            let number = |v: &toml::Value| v.is_integer() || v.is_float();
            let same =
                expected.type_str() == value.type_str() || (number(expected) && number(&value));
            if !same {
                return Err(ConfigError::BadValue {
                    key: key.to_string(),
                    message: format!(
                        "expected {} like `{key}={expected}`, got `{raw}`",
                        expected.type_str()
                    ),
                });
            }
        }
        merge(&mut self.table, layer);
        Ok(self)
    }

    /// Deserialises and validates. The string-valued keys are checked first
    /// (as serde checks types), then every range in [`validate`].
    pub fn build(&self) -> Result<Config, ConfigError> {
        check_choice::<MissionKind>(&self.table, "mission.kind")?;
        check_choice::<VehicleKind>(&self.table, "autopilot.vehicle")?;
        check_choice::<SonarProducer>(&self.table, "sonar.producer")?;
        check_choice::<SwayMode>(&self.table, "guidance.sway_mode")?;
        check_choice::<ClutterLevel>(&self.table, "clutter.level")?;
        check_choice::<NetShape>(&self.table, "pen.net_shape")?;
        check_choice::<Acquisition>(&self.table, "detector.acquisition")?;
        check_choice::<NetModel>(&self.table, "detector.model")?;
        check_choice::<FitEstimator>(&self.table, "detector.fit_estimator")?;
        check_choice::<WallShape>(&self.table, "detector.wall_shape")?;
        check_sensor_fault_kinds(&self.table)?;
        let mut cfg: Config =
            toml::Value::Table(self.table.clone())
                .try_into()
                .map_err(|e: toml::de::Error| ConfigError::BadValue {
                    key: String::new(),
                    message: e.message().to_string(),
                })?;
        // The desired distance is resolved once, here, so that guidance
        // flies and the metrics and the report score the same value.
        if let Some(d_min) = cfg.min_desired_distance_m() {
            if cfg.guidance.desired_distance_m < d_min {
                tracing::warn!(
                    "guidance.desired_distance_m = {} would pass the posts closer than \
                     guidance.post_clearance_m = {}: keeping {d_min:.2} m",
                    cfg.guidance.desired_distance_m,
                    cfg.guidance.post_clearance_m
                );
                cfg.guidance.desired_distance_m = d_min;
            }
        }
        if let [from, to] = cfg.guidance.depth_plan_m[..] {
            if from.is_finite() && to.is_finite() && from <= to {
                cfg.guidance.depths_m =
                    cfg.camera
                        .plan_depths(from, to, cfg.guidance.desired_distance_m);
            }
        }
        validate(&cfg)?;
        Ok(cfg)
    }
}

impl Config {
    /// The closest the desired distance may be, m, where guidance keeps
    /// clear of the posts (the cage track on, a post model, a clearance
    /// above 0): circling at d from the post circle passes each post at
    /// d − its radius, so a desired distance below
    /// `guidance.post_clearance_m` + the post's radius would fight the
    /// clearance. None where no such bound applies.
    pub fn min_desired_distance_m(&self) -> Option<f64> {
        let tracked = self.track.enabled && !self.detector.model.fits_wall(self.scene.post_count);
        (tracked && self.guidance.post_clearance_m > 0.0 && self.scene.post_count > 0)
            .then(|| self.guidance.post_clearance_m + self.scene.post_diameter_m / 2.0)
    }

    /// The defaults alone.
    pub fn default_config() -> Result<Config, ConfigError> {
        Loader::new()?.build()
    }

    /// Defaults + scenario + overrides.
    pub fn for_scenario(scenario: &str, overrides: &[String]) -> Result<Config, ConfigError> {
        let mut l = Loader::new()?;
        l.scenario(scenario)?;
        for o in overrides {
            l.set(o)?;
        }
        l.build()
    }

    /// A complete resolved file (as the launcher hands to every process).
    pub fn from_resolved_file(path: &Path) -> Result<Config, ConfigError> {
        let mut l = Loader::new()?;
        l.file(path)?;
        l.build()
    }

    /// Serialises to TOML (complete, every key).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The desired distance is resolved once, in the config: guidance, the
    /// metrics and the report all read the distance actually flown.
    #[test]
    fn a_desired_distance_inside_the_post_clearance_is_resolved_once() {
        let near = "guidance.desired_distance_m=1.0".to_string();
        let c = Config::for_scenario("T1", std::slice::from_ref(&near)).unwrap();
        assert!(
            (c.guidance.desired_distance_m - 1.65).abs() < 1e-12,
            "{}",
            c.guidance.desired_distance_m
        );
        // The resolved file keeps it (every process reads that file).
        let again: Config = toml::from_str(&c.to_toml()).unwrap();
        assert_eq!(
            again.guidance.desired_distance_m,
            c.guidance.desired_distance_m
        );
        let off = Config::for_scenario(
            "T1",
            &[near.clone(), "guidance.post_clearance_m=0".to_string()],
        )
        .unwrap();
        assert_eq!(off.guidance.desired_distance_m, 1.0);
        let no_track =
            Config::for_scenario("T1", &[near, "track.enabled=false".to_string()]).unwrap();
        assert_eq!(no_track.guidance.desired_distance_m, 1.0);
        // Outside the clearance: untouched.
        let t1 = Config::for_scenario("T1", &[]).unwrap();
        assert_eq!(t1.guidance.desired_distance_m, 2.5);
    }

    #[test]
    fn defaults_and_every_scenario_load() {
        Config::default_config().unwrap();
        for (name, _) in SCENARIOS {
            let c = Config::for_scenario(name, &[]).unwrap();
            assert_eq!(&c.mission.name, name);
        }
    }

    #[test]
    fn resolved_round_trip() {
        let c = Config::for_scenario("T8", &[]).unwrap();
        let dir = std::env::temp_dir().join(format!("netinspect-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("resolved.toml");
        std::fs::write(&p, c.to_toml()).unwrap();
        let back = Config::from_resolved_file(&p).unwrap();
        assert_eq!(c, back);
    }

    #[test]
    fn string_keys_are_typed_and_round_trip() {
        let c = Config::for_scenario("T6", &["sonar.producer=replay:/r/recording.mcap".into()])
            .unwrap();
        assert_eq!(c.guidance.sway_mode, SwayMode::Bump);
        assert_eq!(c.mission.kind, MissionKind::Inspection);
        assert_eq!(
            c.sonar.producer.replay_path(),
            Some(Path::new("/r/recording.mcap"))
        );
        let text = c.to_toml();
        assert!(
            text.contains("producer = \"replay:/r/recording.mcap\""),
            "{text}"
        );
        assert!(text.contains("sway_mode = \"bump\""), "{text}");
        let mut l = Loader::new().unwrap();
        l.layer(&text, &Source::File("resolved.toml".into()))
            .unwrap();
        assert_eq!(l.build().unwrap(), c);
        let s = Config::for_scenario("steps", &["sonar.producer=external".into()]).unwrap();
        assert_eq!(s.mission.kind, MissionKind::Steps);
        assert_eq!(s.sonar.producer, SonarProducer::External);
        assert_eq!(
            Config::default_config().unwrap().sonar.producer,
            SonarProducer::Sim
        );
    }

    #[test]
    fn unknown_key_is_named() {
        let e = Config::for_scenario("T1", &["control.yaw.kpp=1".into()]).unwrap_err();
        assert!(e.to_string().contains("control.yaw.kpp"), "{e}");
        let mut l = Loader::new().unwrap();
        let e = l
            .layer("[guidance]\nfoo = 1\n", &Source::File("x.toml".into()))
            .unwrap_err();
        assert!(e.to_string().contains("guidance.foo"), "{e}");
    }

    #[test]
    fn out_of_range_names_key_value_and_range() {
        let e = Config::for_scenario("T1", &["control.yaw.kp=-3".into()]).unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("control.yaw.kp") && s.contains("-3") && s.contains("allowed"),
            "{s}"
        );
    }

    #[test]
    fn out_of_range_messages_are_exact() {
        for (set, msg) in [
            (
                "time.sonar_period_s=0.85",
                "key `time.sonar_period_s` = 0.85 is out of range: allowed a whole multiple of 0.1 s",
            ),
            (
                "scene.post_count=2",
                "key `scene.post_count` = 2 is out of range: allowed [3, 200]",
            ),
            (
                "guidance.sway_mode=\"zigzag\"",
                "key `guidance.sway_mode` = \"zigzag\" is out of range: allowed one of [\"on_condition\", \"bump\"]",
            ),
            (
                "mission.kind=\"survey\"",
                "key `mission.kind` = \"survey\" is out of range: allowed one of [\"inspection\", \"steps\"]",
            ),
            (
                "sonar.producer=camera",
                "key `sonar.producer` = \"camera\" is out of range: allowed \"sim\", \"external\", \"replay:FILE\", \"oculus:HOST[:PORT]\", \"oculus:auto\" or \"oculus:emu\"",
            ),
            (
                "control.depth.output_limit=0",
                "key `control.depth.output_limit` = 0 is out of range: allowed (0, 10000]",
            ),
            (
                "faults.sensor=[{kind=\"melt\", start_s=1.0, duration_s=1.0}]",
                "key `faults.sensor[0].kind` = \"melt\" is out of range: allowed one of [\"saturate\", \"blank\", \"beams\", \"interference\"]",
            ),
            (
                "faults.sensor=[{kind=\"blank\", start_s=1.0, duration_s=0.0}]",
                "key `faults.sensor[0].duration_s` = 0 is out of range: allowed (0, 86400]",
            ),
            (
                "faults.sensor_random_share=1.5",
                "key `faults.sensor_random_share` = 1.5 is out of range: allowed [0, 1]",
            ),
            (
                "faults.beams_block_width=0",
                "key `faults.beams_block_width` = 0 is out of range: allowed [1, 512]",
            ),
            (
                "nav.position_drift_m_per_sqrt_s=-0.1",
                "key `nav.position_drift_m_per_sqrt_s` = -0.1 is out of range: allowed [0, 1]",
            ),
            (
                "nav.yaw_drift_deg_per_sqrt_s=11",
                "key `nav.yaw_drift_deg_per_sqrt_s` = 11 is out of range: allowed [0, 10]",
            ),
            (
                "scene.map_error_ned_m=[0.0, -150.0]",
                "key `scene.map_error_ned_m[1]` = -150 is out of range: allowed [-100, 100]",
            ),
        ] {
            let e = Config::for_scenario("T1", &[set.into()]).unwrap_err();
            assert_eq!(e.to_string(), msg, "--set {set}");
        }
    }

    #[test]
    fn new_features_are_off_by_default() {
        let c = Config::default_config().unwrap();
        assert_eq!(c.faults, FaultsConfig::default(), "Default = default.toml");
        assert!(c.faults.sensor_faults_off());
        assert!(!c.nav.drift_on());
        assert_eq!(c.scene.map_error_ned_m, [0.0, 0.0]);
        assert_eq!(c.scene.true_cage_center_ned_m(), c.scene.cage_center_ned_m);
        let m = Config::for_scenario("T1", &["scene.map_error_ned_m=[1.0, -2.0]".into()]).unwrap();
        assert_eq!(m.scene.cage_center_ned_m, [30.0, 0.0], "the map");
        assert_eq!(m.scene.true_cage_center_ned_m(), [31.0, -2.0], "the truth");
        let f = Config::for_scenario(
            "T1",
            &["faults.sensor=[{kind=\"interference\", start_s=1.0, duration_s=2.0}]".into()],
        )
        .unwrap();
        assert_eq!(f.faults.sensor[0].kind, SensorFaultKind::Interference);
        assert!(!f.faults.sensor_faults_off());
    }

    #[test]
    fn overrides_apply() {
        let c = Config::for_scenario("T1", &["guidance.nominal_sway_mps=0.3".into()]).unwrap();
        assert_eq!(c.guidance.nominal_sway_mps, 0.3);
    }

    #[test]
    fn an_override_of_the_wrong_kind_names_its_key_and_form() {
        let e = Config::for_scenario("T1", &["scene.cage_center_ned_m=10.9,0".into()]).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("`scene.cage_center_ned_m`")
                && text.contains("array")
                && text.contains("10.9,0"),
            "{text}"
        );
        let c = Config::for_scenario("T1", &["scene.cage_center_ned_m=[10.9,0]".into()]).unwrap();
        assert_eq!(c.scene.cage_center_ned_m, [10.9, 0.0]);
        assert!(Config::for_scenario("T1", &["mission.seed=7".into()]).is_ok());
    }

    #[test]
    fn missing_file_is_an_error() {
        let e = Config::for_scenario("/nonexistent/x.toml", &[]).unwrap_err();
        assert!(matches!(e, ConfigError::UnknownScenario(..)));
    }

    #[test]
    fn post_spacing_matches_table_4_1() {
        let c = Config::default_config().unwrap();
        assert!((c.scene.post_spacing_m() - 2.01).abs() < 0.03);
    }
}
