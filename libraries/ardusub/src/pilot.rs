//! MANUAL_CONTROL → RC channels → normalised inputs, as ArduSub does it.
//!
//! `ArduSub/joystick.cpp`, `Sub::transform_manual_control_to_rc_override`:
//!
//! ```text
//! float rpyScale = 0.4*gain;              // -1000..1000 -> -400..400 with gain
//! float throttleScale = 0.8*gain*g.throttle_gain;   // 0..1000 -> 0..800
//! int16_t rpyCenter = 1500;
//! int16_t throttleBase = 1500-500*throttleScale;
//! channels[2] = constrain_int16((z+zTrim)*throttleScale+throttleBase,1100,1900); // throttle
//! channels[3] = constrain_int16(r*rpyScale+rpyCenter,1100,1900);                 // yaw
//! channels[4] = constrain_int16((x+xTrim)*rpyScale+rpyCenter,1100,1900);         // forward
//! channels[5] = constrain_int16((y+yTrim)*rpyScale+rpyCenter,1100,1900);         // lateral
//! ```
//!
//! The float → `int16_t` conversion truncates toward zero (all values here
//! are positive, so it is a floor). Trims are 0 (no trim buttons pressed);
//! `JS_THR_GAIN` (`g.throttle_gain`) is 1 by default. `RC_Channel::norm_input`
//! with the default RC range 1100…1900 and trim 1500 is
//! `(pwm − 1500) / 400`, clamped to ±1 (no dead zone: MANUAL mode reads
//! `norm_input`, not `norm_input_dz`).

use crate::{DofInput, PilotInput};

/// RC centre (trim), µs.
pub const RC_TRIM_US: i32 = 1500;
/// RC range, µs.
pub const RC_MIN_US: i32 = 1100;
/// RC range, µs.
pub const RC_MAX_US: i32 = 1900;

/// The four RC channels MANUAL mode reads, µs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RcChannels {
    /// Channel 5 (forward).
    pub forward_us: i32,
    /// Channel 6 (lateral).
    pub lateral_us: i32,
    /// Channel 3 (throttle).
    pub throttle_us: i32,
    /// Channel 4 (yaw).
    pub yaw_us: i32,
}

fn to_channel(v: f64) -> i32 {
    // constrain_int16(float, 1100, 1900): truncation toward zero, then clamp.
    (v.trunc() as i32).clamp(RC_MIN_US, RC_MAX_US)
}

/// RC channels of a pilot input at the pilot gain `gain` (0…1) and
/// `JS_THR_GAIN` `throttle_gain`.
pub fn rc_from_pilot(p: PilotInput, gain: f64, throttle_gain: f64) -> RcChannels {
    let rpy = 0.4 * gain;
    let thr = 0.8 * gain * throttle_gain;
    let thr_base = (1500.0 - 500.0 * thr).trunc();
    RcChannels {
        forward_us: to_channel(f64::from(p.x) * rpy + 1500.0),
        lateral_us: to_channel(f64::from(p.y) * rpy + 1500.0),
        throttle_us: to_channel(f64::from(p.z) * thr + thr_base),
        yaw_us: to_channel(f64::from(p.r) * rpy + 1500.0),
    }
}

/// `RC_Channel::norm_input` for the default range: −1…1.
pub fn norm_input(pwm_us: i32) -> f64 {
    let d = f64::from(pwm_us - RC_TRIM_US);
    let span = if pwm_us < RC_TRIM_US {
        f64::from(RC_TRIM_US - RC_MIN_US)
    } else {
        f64::from(RC_MAX_US - RC_TRIM_US)
    };
    (d / span).clamp(-1.0, 1.0)
}

/// What MANUAL mode hands to the motors (`ArduSub/mode_manual.cpp`):
/// forward, lateral and throttle as read; yaw times `ACRO_YAW_P / 4.5`
/// (`g.acro_yaw_p / ACRO_YAW_P`, 4.5 being ArduSub's default).
pub fn dof_from_rc(rc: RcChannels, acro_yaw_p: f64) -> DofInput {
    DofInput {
        forward: norm_input(rc.forward_us),
        lateral: norm_input(rc.lateral_us),
        throttle: norm_input(rc.throttle_us),
        yaw: norm_input(rc.yaw_us) * acro_yaw_p / 4.5,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neutral_is_the_rc_centre_and_full_stick_is_the_gain() {
        let rc = rc_from_pilot(PilotInput::NEUTRAL, 0.5, 1.0);
        assert_eq!(
            rc,
            RcChannels {
                forward_us: 1500,
                lateral_us: 1500,
                throttle_us: 1500,
                yaw_us: 1500
            }
        );
        let full = PilotInput {
            x: 1000,
            y: -1000,
            z: 1000,
            r: 1000,
        };
        let rc = rc_from_pilot(full, 0.5, 1.0);
        assert_eq!(rc.forward_us, 1700);
        assert_eq!(rc.lateral_us, 1300);
        assert_eq!(rc.throttle_us, 1700);
        let d = dof_from_rc(rc, 4.5);
        assert!((d.forward - 0.5).abs() < 1e-12);
        assert!((d.lateral + 0.5).abs() < 1e-12);
        assert!((d.throttle - 0.5).abs() < 1e-12);
        // Gain 1: the whole RC range.
        let rc = rc_from_pilot(full, 1.0, 1.0);
        assert_eq!((rc.forward_us, rc.throttle_us), (1900, 1900));
    }

    #[test]
    fn channels_truncate_like_the_int16_conversion() {
        // 1500 + 3 · 0.2 = 1500.6 → 1500; −3 · 0.2 → 1499.4 → 1499.
        let rc = rc_from_pilot(
            PilotInput {
                x: 3,
                y: -3,
                z: 500,
                r: 0,
            },
            0.5,
            1.0,
        );
        assert_eq!((rc.forward_us, rc.lateral_us), (1500, 1499));
    }
}
