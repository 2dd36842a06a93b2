//! Messages exchanged between the netinspect processes over iceoryx2.
//!
//! Every type here is `#[repr(C)]` with explicit padding, so that its layout is a
//! stable C ABI (documented field by field in `shared_types/ABI.md` and mirrored
//! in `tools/python/netinspect_abi.py`). A producer written in C, C++ or Python
//! can publish them. This crate holds no logic beyond constructors of empty
//! messages, name tables and named accessors of the array fields (e.g.
//! [`SonarFrame::pose_yaw_rad`] for `pose_ned[5]`), plus the pure helpers
//! every process shares: [`angle`] wrapping, [`time`] conversions and the
//! coordinate [`frames`] (the sonar mount and the {M}/{B}/{U} transforms).
//! With the feature `serde`, the messages are `Serialize` and `Deserialize`
//! as their JSON views (names for codes, booleans for flags, text for byte
//! strings: `serde_views`), those of the recording and of `--json`.
//!
//! Conventions: SI units, radians, NED world frame {U}, body {B} (x fore,
//! y starboard, z down), sonar {M} (same axes as {B}, translated).

pub mod angle;
pub mod frames;
#[cfg(feature = "serde")]
pub mod serde_views;
pub mod time;

#[cfg(feature = "serde")]
use serde_views as sv;

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Frame capacity of the thesis's simulated sonar (Table 4.2, Section 6.1.1).
pub const MAX_BEAMS: usize = 512;
/// Range bins of the thesis's simulated sonar: 15 m / 598 = 2.508 cm per bin.
pub const MAX_BINS: usize = 598;
/// Bytes of intensity data a frame can carry.
pub const FRAME_DATA_LEN: usize = MAX_BEAMS * MAX_BINS;
/// Width of the Cartesian canvas of the thesis (pixels).
pub const CANVAS_WIDTH_PX: usize = 512;
/// Height of the Cartesian canvas of the thesis (pixels); one pixel per range bin.
pub const CANVAS_HEIGHT_PX: usize = 598;

/// Identity of the process that published a message (`Header::source`).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ProcessId {
    /// Vehicle dynamics and simulation clock.
    Plant = 0,
    /// Forward-looking sonar producer.
    Sonar = 1,
    /// Net detector.
    Detector = 2,
    /// Outer loop.
    Guidance = 3,
    /// Inner loops.
    Control = 4,
    /// The launcher / recorder inside the `netinspect` CLI.
    Launcher = 5,
    /// A producer outside the project (C, C++, Python, a real sonar driver).
    External = 6,
}

impl ProcessId {
    /// All processes of the stack in launch order.
    pub const STACK: [ProcessId; 5] = [
        ProcessId::Plant,
        ProcessId::Sonar,
        ProcessId::Detector,
        ProcessId::Guidance,
        ProcessId::Control,
    ];

    /// Lower-case name used in logs, config keys and binary names.
    pub const fn name(self) -> &'static str {
        match self {
            ProcessId::Plant => "plant",
            ProcessId::Sonar => "sonar",
            ProcessId::Detector => "detector",
            ProcessId::Guidance => "guidance",
            ProcessId::Control => "control",
            ProcessId::Launcher => "launcher",
            ProcessId::External => "external",
        }
    }

    /// Inverse of `as u32`.
    pub const fn from_u32(v: u32) -> Option<ProcessId> {
        match v {
            0 => Some(ProcessId::Plant),
            1 => Some(ProcessId::Sonar),
            2 => Some(ProcessId::Detector),
            3 => Some(ProcessId::Guidance),
            4 => Some(ProcessId::Control),
            5 => Some(ProcessId::Launcher),
            6 => Some(ProcessId::External),
            _ => None,
        }
    }

    /// Inverse of [`ProcessId::name`].
    pub fn from_name(name: &str) -> Option<ProcessId> {
        [
            ProcessId::Plant,
            ProcessId::Sonar,
            ProcessId::Detector,
            ProcessId::Guidance,
            ProcessId::Control,
            ProcessId::Launcher,
            ProcessId::External,
        ]
        .into_iter()
        .find(|p| p.name() == name)
    }
}

/// Common header of every message.
///
/// `stamp_ns` is the time the data is valid for on the run's clock (simulated
/// time in lockstep, `CLOCK_MONOTONIC` in realtime). `publish_ns` is the run's
/// clock when the message was published: in lockstep a consumer at tick `t`
/// only uses messages with `publish_ns < t`, which makes the data flow
/// independent of OS scheduling. `sent_mono_ns` is `CLOCK_MONOTONIC` at publish
/// in both modes, for latency measurement.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("netinspect::Header")]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default))]
pub struct Header {
    /// Per-publisher sequence number, starting at 0.
    pub seq: u64,
    /// Validity time on the run's clock, ns.
    pub stamp_ns: u64,
    /// Run clock at publish, ns.
    pub publish_ns: u64,
    /// `CLOCK_MONOTONIC` at publish, ns.
    pub sent_mono_ns: u64,
    /// [`ProcessId`] of the publisher, as `u32`.
    #[cfg_attr(feature = "serde", serde(with = "sv::process"))]
    pub source: u32,
    /// OS process id of the publisher.
    pub pid: u32,
}

/// Flags of [`Tick::flags`].
pub mod tick_flags {
    /// The mission ends: consumers finish and exit 0.
    pub const STOP: u32 = 1;
    /// The stack runs in realtime: stamps are `CLOCK_MONOTONIC` ns and
    /// nobody waits for the answers (observers tell the mode by it).
    pub const REALTIME: u32 = 2;
}

/// Lockstep clock tick published by `plant` at every barrier instant.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("netinspect::Tick")]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Tick {
    /// Common header; `stamp_ns` equals `sim_time_ns`.
    pub header: Header,
    /// Barrier number, 0 for the first.
    pub tick_seq: u64,
    /// Simulated time of this barrier, ns.
    pub sim_time_ns: u64,
    /// Bit set of [`tick_flags`].
    pub flags: u32,
    /// The participants plant waits for at this tick: bit `1 << ProcessId`.
    /// A process that finds its bit clear (it was stalled or restarted and
    /// dropped out of the barrier) announces itself again with READY.
    pub participants: u32,
}

/// `TickAck::tick_seq` value a participant sends once its ports exist.
pub const TICK_ACK_READY: u64 = u64::MAX;

/// Answer of one participant to one [`Tick`]: it has published everything it
/// produces at that instant.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("netinspect::TickAck")]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TickAck {
    /// Common header.
    pub header: Header,
    /// The tick answered, or [`TICK_ACK_READY`].
    pub tick_seq: u64,
    /// [`ProcessId`] of the participant.
    #[cfg_attr(feature = "serde", serde(with = "sv::process"))]
    pub process: u32,
    /// Bit set of [`ack_flags`].
    pub flags: u32,
}

/// Flags of [`TickAck::flags`].
pub mod ack_flags {
    /// The participant asks plant to end the mission (e.g. all laps done).
    pub const STOP_REQUEST: u32 = 1;
}

/// Navigation state as a navigation filter would give it (10 Hz).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("netinspect::NavState")]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct NavState {
    /// Common header.
    pub header: Header,
    /// Position of {B} in {U} (NED), m.
    pub position_ned_m: [f64; 3],
    /// Roll, pitch (held at 0) and yaw; yaw wrapped to [0, 2π) as FAROL does (Section 6.1.5).
    pub roll_pitch_yaw_rad: [f64; 3],
    /// Body velocities u, v, w, m/s.
    pub body_velocity_mps: [f64; 3],
    /// Body angular rates p, q, r, rad/s.
    pub body_rate_radps: [f64; 3],
    /// Depth (= z in NED), m.
    pub depth_m: f64,
}

/// `yaw_rad()` and `yaw_rate_radps()` of a state message with
/// `roll_pitch_yaw_rad` and `body_rate_radps`.
macro_rules! yaw_accessors {
    ($t:ty, $yaw_doc:literal) => {
        impl $t {
            #[doc = $yaw_doc]
            #[inline]
            pub fn yaw_rad(&self) -> f64 {
                self.roll_pitch_yaw_rad[2]
            }

            /// Yaw rate r, rad/s (`body_rate_radps[2]`).
            #[inline]
            pub fn yaw_rate_radps(&self) -> f64 {
                self.body_rate_radps[2]
            }
        }
    };
}

yaw_accessors!(
    NavState,
    "Yaw ψ, rad, in [0, 2π) (`roll_pitch_yaw_rad[2]`)."
);

/// Number of thrusters of the BlueROV2 Heavy.
pub const N_THRUSTERS: usize = 8;

/// Ground truth of the simulation at the integration rate.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("netinspect::GroundTruth")]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GroundTruth {
    /// Common header.
    pub header: Header,
    /// Position of {B} in {U} (NED), m.
    pub position_ned_m: [f64; 3],
    /// Roll, pitch, yaw; yaw continuous (not wrapped), rad.
    pub roll_pitch_yaw_rad: [f64; 3],
    /// Body velocities over ground u, v, w, m/s.
    pub body_velocity_mps: [f64; 3],
    /// Body angular rates p, q, r, rad/s.
    pub body_rate_radps: [f64; 3],
    /// Velocity relative to the water in {B}: u_r, v_r, w_r (Eq. 3.14), m/s.
    pub body_velocity_rel_water_mps: [f64; 3],
    /// Current in {B}: u_c, v_c (Eq. 6.15), m/s.
    pub current_body_mps: [f64; 2],
    /// Current in {U}: north, east, m/s.
    pub current_ned_mps: [f64; 2],
    /// Commanded generalised force τ_u, τ_v, τ_w (N), τ_r (N m).
    pub tau_commanded: [f64; 4],
    /// Generalised force achieved after allocation and saturation (what the dynamics receive).
    pub tau_achieved: [f64; 4],
    /// Force of each thruster, N (Eq. 3.17 order, see plant docs).
    pub thruster_force_n: [f64; N_THRUSTERS],
    /// RPM-equivalent command of each thruster (signed).
    pub thruster_rpm: [f64; N_THRUSTERS],
    /// Bit i set: thruster i saturated at this step.
    pub thruster_saturated_mask: u32,
    /// Count of force commands rejected as non-finite so far.
    pub rejected_commands: u32,
}

yaw_accessors!(
    GroundTruth,
    "Yaw ψ, rad, continuous (`roll_pitch_yaw_rad[2]`)."
);

/// Generalised force command of the inner loops (10 Hz).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("netinspect::ForceCommand")]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ForceCommand {
    /// Common header.
    pub header: Header,
    /// Surge force τ_u, N.
    pub tau_surge_n: f64,
    /// Sway force τ_v, N.
    pub tau_sway_n: f64,
    /// Heave force τ_w, N (positive down).
    pub tau_heave_n: f64,
    /// Yaw moment τ_r, N m.
    pub tau_yaw_nm: f64,
    /// Age of the references used, ns (run clock).
    pub references_age_ns: u64,
    /// Bit set: 1 surge, 2 sway, 4 heave, 8 yaw saturated.
    pub saturated_mask: u32,
    /// 1 when control is in safe hold (stale references).
    pub safe_hold: u32,
}

/// Mission phases of guidance (Section 1.2).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Waiting for the first valid detection.
    Detect = 0,
    /// Turning to face the centre.
    Align = 1,
    /// Closing to the desired distance.
    Approach = 2,
    /// Circling the cage sideways.
    Encircle = 3,
    /// Changing depth between laps, sway stopped (T7).
    ChangeDepth = 4,
    /// Safe hold: measurements stale or rate separation violated.
    Hold = 5,
    /// All laps done.
    Done = 6,
    /// Open-loop step scenario (Section 6.2.1).
    Steps = 7,
    /// Going back to where the cage was first acquired (issue 34): the
    /// operator's `return`, or `guidance.on_plan_done = "return"`.
    Return = 8,
}

impl Phase {
    /// Inverse of `as u32`.
    pub const fn from_u32(v: u32) -> Option<Phase> {
        match v {
            0 => Some(Phase::Detect),
            1 => Some(Phase::Align),
            2 => Some(Phase::Approach),
            3 => Some(Phase::Encircle),
            4 => Some(Phase::ChangeDepth),
            5 => Some(Phase::Hold),
            6 => Some(Phase::Done),
            7 => Some(Phase::Steps),
            8 => Some(Phase::Return),
            _ => None,
        }
    }
    /// Lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            Phase::Detect => "detect",
            Phase::Align => "align",
            Phase::Approach => "approach",
            Phase::Encircle => "encircle",
            Phase::ChangeDepth => "change_depth",
            Phase::Hold => "hold",
            Phase::Done => "done",
            Phase::Steps => "steps",
            Phase::Return => "return",
        }
    }
}

/// References from the outer loop to the inner loops.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("netinspect::References")]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct References {
    /// Common header.
    pub header: Header,
    /// Surge reference u_d, m/s (Eq. 5.30).
    pub surge_mps: f64,
    /// Sway reference v_d, m/s (Eq. 5.34).
    pub sway_mps: f64,
    /// Desired yaw ψ_d, rad, in [0, 2π) (Eq. 6.7).
    pub yaw_rad: f64,
    /// Depth reference z_d, m.
    pub depth_m: f64,
    /// Yaw reference of the last detection ψ_ref (Eq. 5.25 + 6.6), rad.
    pub yaw_ref_rad: f64,
    /// Distance error e_d used (Eq. 5.27), m.
    pub distance_error_m: f64,
    /// Heading turned since encircling started, rad (lap counting).
    pub heading_travelled_rad: f64,
    /// [`Phase`] as u32.
    #[cfg_attr(feature = "serde", serde(with = "sv::phase"))]
    pub phase: u32,
    /// Completed laps.
    pub laps: u32,
    /// Measured inner/outer rate ratio (inner loop Hz / new measurements per second).
    pub rate_ratio: f64,
    /// ψ̇_d over the interval that ends at this reference, rad/s: the slope
    /// of the smoothed yaw reference (Eq. 6.7); 0 when ψ_d is held or steps.
    pub yaw_rate_radps: f64,
    /// u̇_d over the interval that ends at this reference, m/s²: the approach
    /// profile's ramp or braking (phase approach only); 0 for a step.
    pub surge_accel_mps2: f64,
    /// v̇_d over the interval that ends at this reference, m/s²: the sway
    /// ramp (`guidance.sway_accel_limit_mps2`); 0 for a step or a decrease.
    pub sway_accel_mps2: f64,
    /// The cage track at this step (crate `netinspect-track`; NaN without a
    /// track): distance from the vehicle centre to the post circle, m.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub track_distance_m: f64,
    /// The track's bearing α to the centre from the sonar, rad, positive to
    /// starboard.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub track_alpha_rad: f64,
    /// ḋ of the track, m/s.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub track_distance_rate_mps: f64,
    /// α̇ of the track, rad/s.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub track_alpha_rate_radps: f64,
    /// Covariance of (d, α): var d (m²), cov (m·rad), var α (rad²).
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub track_cov_d_alpha: [f64; 3],
    /// The tracked cage centre, NED (north, east), m.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub track_centre_ned_m: [f64; 2],
    /// `frame_seq` of the last measurement the track took in (0: none).
    pub track_frame_seq: u64,
    /// [`track_state`] of the track.
    pub track_state: u32,
    /// Measurements the track's gate rejected so far.
    pub track_rejected: u32,
    /// The remembered posts' phase (issue 16 item 6): the bearing from
    /// north about the tracked centre of one post, in [0, 2π / posts), rad;
    /// the map's layout (0) until the sonar has seen the lattice; NaN with
    /// tracking off.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub track_post_phase_rad: f64,
}

/// `References.track_state` values.
pub mod track_state {
    /// Tracking off (`track.enabled = false`).
    pub const OFF: u32 = 0;
    /// No track yet, or the track was lost (`track.lost_after_s`).
    pub const NONE: u32 = 1;
    /// Tracking: the track fields hold its read-out.
    pub const TRACKING: u32 = 2;
}

/// The references the inner loops track: what guidance computes each step
/// and control takes in ([`References`] without its header and guidance's
/// bookkeeping).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefInput {
    /// u_d, m/s.
    pub surge_mps: f64,
    /// v_d, m/s (positive to starboard).
    pub sway_mps: f64,
    /// ψ_d, rad, in [0, 2π).
    pub yaw_rad: f64,
    /// z_d, m.
    pub depth_m: f64,
    /// ψ̇_d over the step that ends here, rad/s (the slope of Eq. 6.7 while
    /// smoothing; 0 while ψ_d is held or when it steps): control's yaw D
    /// term damps ψ̇ − ψ̇_d (`control.yaw_rate_feedforward`); 0 = none.
    pub yaw_rate_radps: f64,
    /// u̇_d over the step that ends here, m/s², in phase approach only
    /// (guidance's `surge_accel`); 0 otherwise. Control feeds m_u·u̇_d
    /// forward (`control.surge_accel_feedforward`).
    pub surge_accel_mps2: f64,
    /// v̇_d over the step that ends here, m/s²: the sway ramp's growth of
    /// |v_d| (at most `sway_accel_limit_mps2`); 0 for a step or a decrease.
    /// Control feeds m_v·v̇_d forward (`control.sway_accel_feedforward`).
    pub sway_accel_mps2: f64,
}

impl RefInput {
    /// u_d, v_d, ψ_d and z_d are all finite.
    pub fn is_finite(&self) -> bool {
        self.surge_mps.is_finite()
            && self.sway_mps.is_finite()
            && self.yaw_rad.is_finite()
            && self.depth_m.is_finite()
    }
}

/// Reasons a [`NetMeasurement`] is invalid.
pub mod invalid_reason {
    /// Valid measurement.
    pub const NONE: u32 = 0;
    /// The frame header is inconsistent (beams/bins over capacity, NaN geometry).
    pub const BAD_FRAME: u32 = 1;
    /// No pixel above the threshold.
    pub const NO_BLOBS: u32 = 2;
    /// Too few points for the circle fit.
    pub const TOO_FEW_POINTS: u32 = 3;
    /// The LM fit failed or diverged.
    pub const FIT_FAILED: u32 = 4;
    /// The estimate is not plausible (centre behind the sonar or too far).
    pub const IMPLAUSIBLE: u32 = 5;
    /// Most of the fan at full scale (a gain spike): no image to detect in.
    pub const SATURATED: u32 = 6;
    /// Almost nothing in the fan above 0 (the sonar out of the water).
    pub const BLANK: u32 = 7;
    /// The thresholded fan is largely white (noise, clutter): no sparse
    /// structure to fit.
    pub const CLUTTERED: u32 = 8;
    /// Too little of the fitted circle is supported by returns within its band.
    pub const NO_SUPPORT: u32 = 9;
    /// The circle's band is not brighter than the water outside it.
    pub const LOW_CONTRAST: u32 = 10;
    /// A new circle not yet confirmed by `detector.confirm_pings` pings in a
    /// row at the same place in NED (two at least for a circle explaining
    /// fewer than `detector.confirm_strong_returns` posts).
    pub const TENTATIVE: u32 = 11;
    /// Text of a reason code.
    pub const fn name(code: u32) -> &'static str {
        match code {
            NONE => "ok",
            BAD_FRAME => "bad_frame",
            NO_BLOBS => "no_blobs",
            TOO_FEW_POINTS => "too_few_points",
            FIT_FAILED => "fit_failed",
            IMPLAUSIBLE => "implausible",
            SATURATED => "saturated",
            BLANK => "blank",
            CLUTTERED => "cluttered",
            NO_SUPPORT => "no_support",
            LOW_CONTRAST => "low_contrast",
            TENTATIVE => "tentative",
            _ => "unknown",
        }
    }
}

/// Indices of [`NetMeasurement::stage_ns`].
pub mod stage {
    /// Polar → Cartesian canvas.
    pub const SCAN_CONVERSION: usize = 0;
    /// Bilateral filter (Eq. 4.5–4.7).
    pub const BILATERAL: usize = 1;
    /// Threshold (Eq. 4.8).
    pub const THRESHOLD: usize = 2;
    /// Connected components.
    pub const BLOBS: usize = 3;
    /// Circle fit, inner-point filter, pole detection and adjustment.
    pub const FIT: usize = 4;
    /// Whole pipeline.
    pub const TOTAL: usize = 5;
    /// Number of entries.
    pub const COUNT: usize = 8;
    /// Names, in index order.
    pub const NAMES: [&str; 6] = [
        "scan_conversion",
        "bilateral",
        "threshold",
        "blobs",
        "fit",
        "total",
    ];
}

/// Output of the detector for one sonar frame.
///
/// With the net-wall model (`detector.model`, ARCHITECTURE.md §14) the
/// "centre" is the centre of the arc fitted to the net (for a line, the
/// point a pen radius beyond the net along its normal): `alpha_rad` is then
/// the bearing of the net's normal and `distance_m` the model's distance
/// along it, from the vehicle centre.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("netinspect::NetMeasurement")]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct NetMeasurement {
    /// Common header; `stamp_ns` is the ping time of the frame.
    pub header: Header,
    /// `seq` of the frame measured.
    pub frame_seq: u64,
    /// Centre (a, b) on the 512 × 598 canvas of the circle fitted to the
    /// returns (the posts' faces towards the sonar), px.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub center_px: [f64; 2],
    /// The cage's centre (the posts' axes) in {M}: x forward, y starboard,
    /// m; `center_px` moved one post radius away from the sonar.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub center_m: [f64; 2],
    /// Bearing α to the centre (Eq. 5.26), rad, positive to starboard.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub alpha_rad: f64,
    /// Distance to the nearest blob on the fitted circle (Eq. 4.24 over the
    /// blobs the model explains), m.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub distance_m: f64,
    /// Distance from the vehicle centre to the post circle, m:
    /// `distance_m` corrected with f(γ) (Eq. 6.13), or the model's own
    /// distance (from `center_m`) where the two disagree by more than
    /// `detector.evidence_band_m`.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub distance_corrected_m: f64,
    /// Angle γ of the nearest blob (Eq. 6.12), rad.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub gamma_rad: f64,
    /// Centroid of the nearest blob, px.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub nearest_blob_px: [f64; 2],
    /// Mean squared error of the final fit (Eq. 4.20), px².
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub mse_px2: f64,
    /// Sonar pose at ping time carried by the frame: x, y, z (NED, m), yaw (rad).
    pub ping_pose: [f64; 4],
    /// Time per stage, ns (indices in [`stage`]).
    #[cfg_attr(feature = "serde", serde(with = "sv::stages"))]
    pub stage_ns: [u64; stage::COUNT],
    /// 1 when the estimate may be used.
    #[cfg_attr(feature = "serde", serde(with = "sv::flag"))]
    pub valid: u32,
    /// Code from [`invalid_reason`].
    #[cfg_attr(feature = "serde", serde(with = "sv::reason"))]
    pub reason: u32,
    /// Points used in the final fit.
    pub n_points: u32,
    /// Blobs found.
    pub n_blobs: u32,
    /// 1 when the pole detection of Section 4.4.3 ran and found the nearest pole.
    #[cfg_attr(feature = "serde", serde(with = "sv::flag"))]
    pub pole_detected: u32,
    /// Blobs excluded as poles.
    pub n_poles: u32,
    /// LM iterations of the final fit.
    pub lm_iterations: u32,
    /// 1 when the frame carried a valid pose.
    #[cfg_attr(feature = "serde", serde(with = "sv::flag"))]
    pub ping_pose_valid: u32,
    /// The thesis's distance (Eq. 4.24), uncorrected: to the nearest blob of
    /// any kind, m. Kept for comparison: `distance_m` is to the nearest blob
    /// on the fitted circle (a fish in front of the net does not shorten it).
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub thesis_distance_m: f64,
    /// Phase of the post lattice the fitted circle explains (issue 16 item
    /// 6), in {M}: the angle about the cage's centre, from x (forward)
    /// towards y (starboard), of one post, in [0, 2π / posts), rad; the
    /// posts stand at this angle plus multiples of 2π / posts. NaN when
    /// invalid, without posts, or with fewer than two posts on the lattice.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub post_phase_rad: f64,
}

impl NetMeasurement {
    /// Sonar position at ping time, NED, m (`ping_pose[0..3]`).
    #[inline]
    pub fn ping_position_ned_m(&self) -> [f64; 3] {
        [self.ping_pose[0], self.ping_pose[1], self.ping_pose[2]]
    }

    /// Vehicle (and sonar) yaw at ping time, rad (`ping_pose[3]`).
    #[inline]
    pub fn ping_yaw_rad(&self) -> f64 {
        self.ping_pose[3]
    }

    /// Stores the sonar pose at ping time (`ping_pose_valid` is left alone).
    #[inline]
    pub fn set_ping_pose(&mut self, position_ned_m: [f64; 3], yaw_rad: f64) {
        let [x, y, z] = position_ned_m;
        self.ping_pose = [x, y, z, yaw_rad];
    }
}

/// Maximum length of a producer name in [`SonarFrame::producer`].
pub const PRODUCER_LEN: usize = 32;

/// One ping of a forward-looking multibeam sonar, in polar form.
///
/// `data[bin * n_beams + beam]` (range-major) is the 8-bit intensity of range
/// bin `bin` (range `range_start_m + bin * range_step_m`) and beam `beam`
/// (azimuth `beam_azimuth_rad[beam]`, positive to starboard). Only the first
/// `n_beams * n_bins` bytes of `data` are meaningful.
#[repr(C)]
#[derive(ZeroCopySend)]
#[type_name("netinspect::SonarFrame")]
pub struct SonarFrame {
    /// Common header; `stamp_ns` is the ping time.
    pub header: Header,
    /// Producer identity, NUL-padded UTF-8.
    pub producer: [u8; PRODUCER_LEN],
    /// Beams in this frame, ≤ [`MAX_BEAMS`].
    pub n_beams: u32,
    /// Range bins in this frame, ≤ [`MAX_BINS`].
    pub n_bins: u32,
    /// Range of bin 0, m.
    pub range_start_m: f64,
    /// Range step between bins, m.
    pub range_step_m: f64,
    /// Speed of sound used by the producer, m/s.
    pub sound_speed_mps: f64,
    /// Operating frequency, Hz.
    pub frequency_hz: f64,
    /// Vertical aperture, rad.
    pub vertical_fov_rad: f64,
    /// Sonar pose at ping time when known: x, y, z in {U} (NED, m), roll, pitch, yaw (rad).
    pub pose_ned: [f64; 6],
    /// 1 when `pose_ned` is valid.
    pub pose_valid: u32,
    /// Explicit padding.
    pub _pad: u32,
    /// Azimuth of each beam, rad, positive to starboard; only `n_beams` used.
    pub beam_azimuth_rad: [f32; MAX_BEAMS],
    /// Intensities, range-major.
    pub data: [u8; FRAME_DATA_LEN],
}

impl core::fmt::Debug for SonarFrame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SonarFrame")
            .field("header", &self.header)
            .field("producer", &self.producer_name())
            .field("n_beams", &self.n_beams)
            .field("n_bins", &self.n_bins)
            .field("range_start_m", &self.range_start_m)
            .field("range_step_m", &self.range_step_m)
            .field("pose_ned", &self.pose_ned)
            .field("pose_valid", &self.pose_valid)
            .finish_non_exhaustive()
    }
}

impl SonarFrame {
    /// A zeroed frame on the heap (for offline tools and tests; processes
    /// write frames in place in shared memory instead).
    pub fn new_boxed() -> Box<SonarFrame> {
        let layout = std::alloc::Layout::new::<SonarFrame>();
        // SAFETY: SonarFrame is plain old data (integers, floats and arrays of
        // them), so the all-zero bit pattern is a valid value; the layout is
        // non-zero-sized; the pointer comes from the global allocator with the
        // layout of SonarFrame, as Box requires.
        unsafe {
            let ptr = std::alloc::alloc_zeroed(layout) as *mut SonarFrame;
            if ptr.is_null() {
                std::alloc::handle_alloc_error(layout);
            }
            Box::from_raw(ptr)
        }
    }

    /// Zeroes a frame in place, e.g. a loaned, uninitialised shared-memory sample.
    ///
    /// # Safety
    /// `ptr` must be valid for writes of one `SonarFrame` and properly aligned.
    pub unsafe fn zero_in_place(ptr: *mut SonarFrame) {
        // SAFETY: guaranteed by the caller; all-zero is a valid SonarFrame.
        unsafe { core::ptr::write_bytes(ptr, 0, 1) };
    }

    /// Sonar position at ping time, NED, m (`pose_ned[0..3]`).
    #[inline]
    pub fn pose_position_ned_m(&self) -> [f64; 3] {
        [self.pose_ned[0], self.pose_ned[1], self.pose_ned[2]]
    }

    /// Sonar yaw at ping time, rad (`pose_ned[5]`).
    #[inline]
    pub fn pose_yaw_rad(&self) -> f64 {
        self.pose_ned[5]
    }

    /// Stores a sonar pose with roll and pitch 0 and marks it valid.
    #[inline]
    pub fn set_pose(&mut self, position_ned_m: [f64; 3], yaw_rad: f64) {
        let [x, y, z] = position_ned_m;
        self.pose_ned = [x, y, z, 0.0, 0.0, yaw_rad];
        self.pose_valid = 1;
    }

    /// The producer name as text (up to the first NUL).
    pub fn producer_name(&self) -> &str {
        let end = self
            .producer
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(PRODUCER_LEN);
        core::str::from_utf8(&self.producer[..end]).unwrap_or("<invalid utf-8>")
    }

    /// Stores `name` (truncated to [`PRODUCER_LEN`] bytes) in `producer`.
    pub fn set_producer_name(&mut self, name: &str) {
        self.producer = [0; PRODUCER_LEN];
        let n = name.len().min(PRODUCER_LEN);
        self.producer[..n].copy_from_slice(&name.as_bytes()[..n]);
    }
}

/// Loop health states of [`Health::state`].
pub mod health_state {
    /// Running normally.
    pub const OK: u32 = 0;
    /// In a safe hold or degraded mode.
    pub const DEGRADED: u32 = 1;
}

/// Health of one periodic loop, published at 1 Hz.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("netinspect::Health")]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Health {
    /// Common header.
    pub header: Header,
    /// Loop name, NUL-padded.
    #[cfg_attr(feature = "serde", serde(with = "sv::text"))]
    pub loop_name: [u8; 16],
    /// Configured period, ns.
    pub period_ns: u64,
    /// Configured deadline, ns.
    pub deadline_ns: u64,
    /// Activations so far.
    pub activations: u64,
    /// Deadline misses so far.
    pub misses: u64,
    /// p99 activation jitter over the run, ns.
    pub jitter_p99_ns: u64,
    /// p99 execution time (wall clock) over the run, ns.
    pub exec_p99_ns: u64,
    /// Maximum execution time, ns.
    pub exec_max_ns: u64,
    /// Maximum input age seen in the last second, ns (run clock).
    pub input_age_max_ns: u64,
    /// Measured rate ratio (guidance only, else 0).
    pub rate_ratio: f64,
    /// [`health_state`].
    pub state: u32,
    /// [`ProcessId`].
    #[cfg_attr(feature = "serde", serde(with = "sv::process"))]
    pub process: u32,
}

/// Kinds of [`DeadlineMiss::kind`].
pub mod miss_kind {
    /// The loop's execution exceeded its deadline.
    pub const EXECUTION: u32 = 0;
    /// The loop was activated late (jitter over the deadline).
    pub const ACTIVATION: u32 = 1;
    /// An input was older than its freshness bound.
    pub const STALE_INPUT: u32 = 2;
    /// Inner/outer rate separation below the configured minimum (Section 5.3).
    pub const RATE_SEPARATION: u32 = 3;
    /// Text of a kind code.
    pub const fn name(code: u32) -> &'static str {
        match code {
            EXECUTION => "execution",
            ACTIVATION => "activation",
            STALE_INPUT => "stale_input",
            RATE_SEPARATION => "rate_separation",
            _ => "unknown",
        }
    }
}

/// Published at once when a loop or an input misses its deadline.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("netinspect::DeadlineMiss")]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DeadlineMiss {
    /// Common header.
    pub header: Header,
    /// Loop or input name, NUL-padded.
    #[cfg_attr(feature = "serde", serde(with = "sv::text"))]
    pub name: [u8; 16],
    /// Bound that was missed, ns.
    pub bound_ns: u64,
    /// Measured value, ns.
    pub measured_ns: u64,
    /// [`miss_kind`].
    #[cfg_attr(feature = "serde", serde(with = "sv::miss_kind"))]
    pub kind: u32,
    /// [`ProcessId`].
    #[cfg_attr(feature = "serde", serde(with = "sv::process"))]
    pub process: u32,
}

/// An operator's command to guidance (issue 34): from a topside over the
/// tether, published by the launcher, taken in by guidance at its next step;
/// guidance answers each with an [`event_code::OPERATOR`] event whose
/// `value` is the command's `id` and whose text says `accepted: …` or
/// `refused: …`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("netinspect::OperatorCommand")]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct OperatorCommand {
    /// Common header.
    pub header: Header,
    /// The command's number, given by the topside (echoed in the answer).
    pub id: u64,
    /// [`operator_command::SET_DEPTHS`]: the new depth plan from the
    /// current lap on, m (the first `n_depths`).
    pub depths_m: [f64; 8],
    /// [`operator_command`].
    pub kind: u32,
    /// Depths used of `depths_m`.
    pub n_depths: u32,
    /// Who sent it (the topside's name), NUL-padded UTF-8.
    #[cfg_attr(feature = "serde", serde(with = "sv::text"))]
    pub from: [u8; 32],
}

impl Default for OperatorCommand {
    fn default() -> Self {
        Self {
            header: Header::default(),
            id: 0,
            depths_m: [0.0; 8],
            kind: 0,
            n_depths: 0,
            from: [0; 32],
        }
    }
}

/// Kinds of [`OperatorCommand::kind`].
pub mod operator_command {
    /// Hold where it is (guidance's hold) until resumed.
    pub const PAUSE: u32 = 1;
    /// Leave an operator's pause; refused without a valid track.
    pub const RESUME: u32 = 2;
    /// End the inspection for good, by `guidance.operator_abort`.
    pub const ABORT: u32 = 3;
    /// Replace the depth plan from the current lap on.
    pub const SET_DEPTHS: u32 = 4;
    /// Go back to where the cage was first acquired, then hold there
    /// (phase done); refused without a valid track.
    pub const RETURN: u32 = 5;
    /// Text of a kind.
    pub const fn name(kind: u32) -> &'static str {
        match kind {
            PAUSE => "pause",
            RESUME => "resume",
            ABORT => "abort",
            SET_DEPTHS => "set_depths",
            RETURN => "return",
            _ => "unknown",
        }
    }
    /// The kind of a name.
    pub fn parse(name: &str) -> Option<u32> {
        [PAUSE, RESUME, ABORT, SET_DEPTHS, RETURN]
            .into_iter()
            .find(|k| self::name(*k) == name)
    }
}

/// Codes of [`MissionEvent::code`].
pub mod event_code {
    /// Guidance changed phase; `value` = new [`crate::Phase`].
    pub const PHASE: u32 = 0;
    /// A process entered a safe hold; `value` = reason code of that process.
    pub const FAILSAFE_ENTER: u32 = 1;
    /// A process left its safe hold.
    pub const FAILSAFE_EXIT: u32 = 2;
    /// A lap was completed; `value` = laps.
    pub const LAP: u32 = 3;
    /// A fault was injected by the launcher, or a sensor fault hit a frame
    /// (published by the sonar; `value` = ping number).
    pub const FAULT: u32 = 4;
    /// A process was restarted by the launcher.
    pub const RESTART: u32 = 5;
    /// A force command was rejected (non-finite).
    pub const REJECTED_COMMAND: u32 = 6;
    /// A lockstep participant is gone (crashed or killed): plant stops
    /// waiting for it; `process` names it. It rejoins by announcing READY.
    pub const PARTICIPANT_LEFT: u32 = 7;
    /// The launcher removed the shared memory of another run, every node of
    /// which was dead (a stack killed outright); `text` names the run,
    /// `value` = files removed.
    pub const STALE_RUN_REMOVED: u32 = 8;
    /// Guidance's lost-track recovery took a step (issue 36); `value` =
    /// the step (0 coast, 1 sweep, 2 back-off, 3 retrace, 4 give up).
    pub const RECOVERY: u32 = 9;
    /// The vehicle bridge's state with the autopilot changed (issue 32);
    /// `value` = the new state (0 waiting, 1 engaged, 2 yielded to the
    /// pilot, 3 link lost, 4 aborted), `text` says why.
    pub const VEHICLE: u32 = 10;
    /// Guidance's answer to an [`crate::OperatorCommand`] (issue 34);
    /// `value` = the command's id, `text` = `accepted: …` or `refused: …`.
    pub const OPERATOR: u32 = 11;
    /// A return to start took a leg (issue 34); `value` = the leg (0 arc
    /// around the cage, 1 out to the start's distance, 2 to the start's
    /// depth, 3 arrived).
    pub const RETURN: u32 = 12;
    /// Text of a code.
    pub const fn name(code: u32) -> &'static str {
        match code {
            PHASE => "phase",
            FAILSAFE_ENTER => "failsafe_enter",
            FAILSAFE_EXIT => "failsafe_exit",
            LAP => "lap",
            FAULT => "fault",
            RESTART => "restart",
            REJECTED_COMMAND => "rejected_command",
            PARTICIPANT_LEFT => "participant_left",
            STALE_RUN_REMOVED => "stale_run_removed",
            RECOVERY => "recovery",
            VEHICLE => "vehicle",
            OPERATOR => "operator",
            RETURN => "return",
            _ => "unknown",
        }
    }
}

/// A discrete mission event (phase change, failsafe transition, fault, restart).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("netinspect::MissionEvent")]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MissionEvent {
    /// Common header.
    pub header: Header,
    /// Free text, NUL-padded UTF-8.
    #[cfg_attr(feature = "serde", serde(with = "sv::text"))]
    pub text: [u8; 64],
    /// Numeric payload.
    #[cfg_attr(feature = "serde", serde(with = "sv::nan_null"))]
    pub value: f64,
    /// [`event_code`].
    #[cfg_attr(feature = "serde", serde(with = "sv::event_code"))]
    pub code: u32,
    /// [`ProcessId`].
    #[cfg_attr(feature = "serde", serde(with = "sv::process"))]
    pub process: u32,
}

impl Default for MissionEvent {
    fn default() -> Self {
        Self {
            header: Header::default(),
            text: [0; 64],
            value: 0.0,
            code: 0,
            process: 0,
        }
    }
}

/// Copies `s` into a fixed NUL-padded buffer, truncating.
pub fn fixed_str<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let n = s.len().min(N);
    out[..n].copy_from_slice(&s.as_bytes()[..n]);
    out
}

/// Text of a fixed NUL-padded buffer.
pub fn str_of(buf: &[u8]) -> &str {
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    core::str::from_utf8(&buf[..end]).unwrap_or("<invalid utf-8>")
}

/// Service topic names; the full name is `netinspect/<run>/<topic>`.
pub mod topic {
    /// Lockstep ticks (plant → all).
    pub const TICK: &str = "clock/tick";
    /// Lockstep answers (all → plant).
    pub const TICK_ACK: &str = "clock/ack";
    /// Ground truth.
    pub const GROUND_TRUTH: &str = "plant/ground_truth";
    /// Navigation state.
    pub const NAV_STATE: &str = "plant/nav_state";
    /// Sonar frames.
    pub const SONAR_FRAME: &str = "sonar/frame";
    /// Detector output.
    pub const NET_MEASUREMENT: &str = "detector/measurement";
    /// Guidance output.
    pub const REFERENCES: &str = "guidance/references";
    /// Control output.
    pub const FORCE_COMMAND: &str = "control/force";
    /// Health of every loop.
    pub const HEALTH: &str = "monitor/health";
    /// Deadline misses.
    pub const DEADLINE_MISS: &str = "monitor/deadline_miss";
    /// Mission events.
    pub const EVENTS: &str = "monitor/events";
    /// Operator's commands (launcher → guidance, issue 34).
    pub const OPERATOR_COMMAND: &str = "operator/command";
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{offset_of, size_of};

    #[test]
    fn header_layout() {
        assert_eq!(size_of::<Header>(), 40);
        assert_eq!(offset_of!(Header, stamp_ns), 8);
        assert_eq!(offset_of!(Header, publish_ns), 16);
        assert_eq!(offset_of!(Header, sent_mono_ns), 24);
        assert_eq!(offset_of!(Header, source), 32);
        assert_eq!(offset_of!(Header, pid), 36);
    }

    #[test]
    fn sonar_frame_layout() {
        assert_eq!(offset_of!(SonarFrame, producer), 40);
        assert_eq!(offset_of!(SonarFrame, n_beams), 72);
        assert_eq!(offset_of!(SonarFrame, n_bins), 76);
        assert_eq!(offset_of!(SonarFrame, range_start_m), 80);
        assert_eq!(offset_of!(SonarFrame, pose_ned), 120);
        assert_eq!(offset_of!(SonarFrame, pose_valid), 168);
        assert_eq!(offset_of!(SonarFrame, beam_azimuth_rad), 176);
        assert_eq!(offset_of!(SonarFrame, data), 176 + 4 * MAX_BEAMS);
        assert_eq!(
            size_of::<SonarFrame>(),
            176 + 4 * MAX_BEAMS + FRAME_DATA_LEN
        );
        assert_eq!(core::mem::align_of::<SonarFrame>(), 8);
    }

    #[test]
    fn small_message_sizes_have_no_hidden_padding() {
        assert_eq!(size_of::<Tick>(), 40 + 24);
        assert_eq!(size_of::<TickAck>(), 40 + 16);
        assert_eq!(size_of::<NavState>(), 40 + 13 * 8);
        assert_eq!(
            size_of::<GroundTruth>(),
            40 + (3 * 5 + 2 + 2 + 4 + 4 + 16) * 8 + 8
        );
        assert_eq!(size_of::<ForceCommand>(), 40 + 5 * 8 + 8);
        assert_eq!(
            size_of::<References>(),
            40 + 7 * 8 + 8 + 8 + 3 * 8 + 9 * 8 + 8 + 8 + 8
        );
        assert_eq!(
            size_of::<NetMeasurement>(),
            40 + 8 + 15 * 8 + 8 * 8 + 8 * 4 + 8 + 8
        );
        assert_eq!(size_of::<Health>(), 40 + 16 + 9 * 8 + 8);
        assert_eq!(size_of::<DeadlineMiss>(), 40 + 16 + 16 + 8);
        assert_eq!(size_of::<MissionEvent>(), 40 + 64 + 8 + 8);
        assert_eq!(size_of::<OperatorCommand>(), 40 + 8 + 64 + 8 + 32);
        assert_eq!(offset_of!(OperatorCommand, kind), 112);
        assert_eq!(offset_of!(OperatorCommand, from), 120);
    }

    #[test]
    fn pose_accessors_name_the_array_positions() {
        let mut f = SonarFrame::new_boxed();
        f.set_pose([1.0, 2.0, 3.0], 0.5);
        assert_eq!(f.pose_ned, [1.0, 2.0, 3.0, 0.0, 0.0, 0.5]);
        assert_eq!(f.pose_valid, 1);
        assert_eq!(f.pose_position_ned_m(), [1.0, 2.0, 3.0]);
        assert_eq!(f.pose_yaw_rad(), 0.5);
        let mut m = NetMeasurement::default();
        m.set_ping_pose(f.pose_position_ned_m(), f.pose_yaw_rad());
        assert_eq!(m.ping_pose, [1.0, 2.0, 3.0, 0.5]);
        assert_eq!(m.ping_position_ned_m(), [1.0, 2.0, 3.0]);
        assert_eq!(m.ping_yaw_rad(), 0.5);
        let n = NavState {
            roll_pitch_yaw_rad: [0.0, 0.0, 1.5],
            body_rate_radps: [0.0, 0.0, 0.25],
            ..NavState::default()
        };
        assert_eq!((n.yaw_rad(), n.yaw_rate_radps()), (1.5, 0.25));
        let g = GroundTruth {
            roll_pitch_yaw_rad: [0.0, 0.0, -7.0],
            body_rate_radps: [0.0, 0.0, -0.5],
            ..GroundTruth::default()
        };
        assert_eq!((g.yaw_rad(), g.yaw_rate_radps()), (-7.0, -0.5));
    }

    #[test]
    fn names_round_trip() {
        for p in ProcessId::STACK {
            assert_eq!(ProcessId::from_name(p.name()), Some(p));
            assert_eq!(ProcessId::from_u32(p as u32), Some(p));
        }
        for v in 0..9 {
            let p = Phase::from_u32(v).map(|p| p as u32);
            assert_eq!(p, Some(v));
        }
        let s: [u8; 16] = fixed_str("control");
        assert_eq!(str_of(&s), "control");
    }

    #[test]
    fn type_names_are_stable() {
        // SAFETY: type_name is an unsafe trait fn only because it must not be
        // overridden inconsistently; calling it has no preconditions.
        let n = unsafe { <SonarFrame as ZeroCopySend>::type_name() };
        assert_eq!(n, "netinspect::SonarFrame");
    }
}
