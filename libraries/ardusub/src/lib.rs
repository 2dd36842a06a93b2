//! netinspect-ardusub: what netinspect assumes of ArduSub and the BlueROV2
//! Heavy, written down once. The vehicle bridge inverts it (the force the
//! controllers ask for → the pilot input that makes the thrusters produce
//! it); the ArduSub-like simulator runs it forward. Pure functions, no I/O.
//!
//! The path of one MANUAL_CONTROL (#69) through ArduSub, as its source has it
//! (ArduPilot `master`, 2025–2026; each module cites its file):
//!
//! 1. [`pilot`] — `Sub::transform_manual_control_to_rc_override`
//!    (`ArduSub/joystick.cpp`) turns x, y, z, r and the pilot gain into RC
//!    channel PWM (forward = channel 5, lateral = 6, throttle = 3, yaw = 4);
//! 2. `RC_Channel::norm_input` turns a channel into −1…1 around its trim;
//!    MANUAL mode (`ArduSub/mode_manual.cpp`) hands forward, lateral,
//!    throttle and yaw (times `ACRO_YAW_P / 4.5`) to the motors;
//! 3. [`mix`] — `AP_Motors6DOF::output_armed_stabilizing_vectored_6dof` mixes
//!    them with the vectored-6DOF factor table into eight thrusts in −1…1
//!    and each into PWM (`1500 + 400 · thrust`);
//! 4. [`t200`] — the Blue Robotics T200 turns PWM into force.
//!
//! [`inverse`] solves that chain backwards for a wanted [surge, sway, heave,
//! yaw] force.

pub mod inverse;
pub mod mix;
pub mod params;
pub mod pilot;
pub mod t200;

/// One MANUAL_CONTROL (#69): x forward, y lateral, r yaw in −1000…1000;
/// z throttle in 0…1000 with 500 neutral (ArduSub's convention).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PilotInput {
    /// Forward, −1000…1000.
    pub x: i16,
    /// Lateral (right positive), −1000…1000.
    pub y: i16,
    /// Throttle, 0…1000, 500 = neutral (up above 500).
    pub z: i16,
    /// Yaw (clockwise from above positive), −1000…1000.
    pub r: i16,
}

impl PilotInput {
    /// Sticks centred: no thrust.
    pub const NEUTRAL: PilotInput = PilotInput {
        x: 0,
        y: 0,
        z: 500,
        r: 0,
    };

    /// True for the neutral input.
    pub fn is_neutral(&self) -> bool {
        *self == Self::NEUTRAL
    }
}

/// The four inputs MANUAL mode hands to the motors, each in −1…1.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DofInput {
    /// Forward thrust demand.
    pub forward: f64,
    /// Lateral thrust demand (right positive).
    pub lateral: f64,
    /// Throttle, bidirectional: up positive.
    pub throttle: f64,
    /// Yaw demand (clockwise from above positive).
    pub yaw: f64,
}

/// ArduSub's flight modes (`custom_mode` of its HEARTBEAT; `ArduSub/defines.h`
/// `enum class Mode::Number`).
pub mod mode {
    /// STABILIZE.
    pub const STABILIZE: u32 = 0;
    /// ACRO.
    pub const ACRO: u32 = 1;
    /// ALT_HOLD (depth hold).
    pub const ALT_HOLD: u32 = 2;
    /// AUTO.
    pub const AUTO: u32 = 3;
    /// GUIDED.
    pub const GUIDED: u32 = 4;
    /// CIRCLE.
    pub const CIRCLE: u32 = 7;
    /// SURFACE.
    pub const SURFACE: u32 = 9;
    /// POSHOLD.
    pub const POSHOLD: u32 = 16;
    /// MANUAL: pilot input straight to the mixer, no stabilisation.
    pub const MANUAL: u32 = 19;
    /// MOTOR_DETECT.
    pub const MOTOR_DETECT: u32 = 20;
    /// SURFTRAK.
    pub const SURFTRAK: u32 = 21;

    /// The mode's name, as QGroundControl shows it.
    pub fn name(m: u32) -> &'static str {
        match m {
            STABILIZE => "STABILIZE",
            ACRO => "ACRO",
            ALT_HOLD => "ALT_HOLD",
            AUTO => "AUTO",
            GUIDED => "GUIDED",
            CIRCLE => "CIRCLE",
            SURFACE => "SURFACE",
            POSHOLD => "POSHOLD",
            MANUAL => "MANUAL",
            MOTOR_DETECT => "MOTOR_DETECT",
            SURFTRAK => "SURFTRAK",
            _ => "UNKNOWN",
        }
    }

    /// Inverse of [`name`] (case-insensitive).
    pub fn from_name(s: &str) -> Option<u32> {
        [
            STABILIZE,
            ACRO,
            ALT_HOLD,
            AUTO,
            GUIDED,
            CIRCLE,
            SURFACE,
            POSHOLD,
            MANUAL,
            MOTOR_DETECT,
            SURFTRAK,
        ]
        .into_iter()
        .find(|m| name(*m).eq_ignore_ascii_case(s))
    }
}
