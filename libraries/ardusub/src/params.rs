//! The ArduSub parameters the bridge's force mapping depends on: read back
//! with PARAM_REQUEST_READ at start, checked before the stack may engage.

/// The parameters, with ArduSub's defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// `FRAME_CONFIG`: 2 = vectored 6DOF (the BlueROV2 Heavy).
    pub frame_config: f64,
    /// `JS_GAIN_DEFAULT`: the pilot gain at boot (0.5).
    pub js_gain_default: f64,
    /// `JS_GAIN_MIN` (0.25).
    pub js_gain_min: f64,
    /// `JS_GAIN_MAX` (1.0).
    pub js_gain_max: f64,
    /// `JS_THR_GAIN`: throttle gain (1.0).
    pub js_thr_gain: f64,
    /// `ACRO_YAW_P` (4.5): MANUAL mode's yaw is scaled by it / 4.5.
    pub acro_yaw_p: f64,
    /// `SYSID_MYGCS` (255): ArduSub takes MANUAL_CONTROL only from it.
    pub sysid_mygcs: f64,
    /// `FS_PILOT_INPUT`: 0 off, 1 warn (neutral), 2 disarm (the default).
    pub fs_pilot_input: f64,
    /// `FS_PILOT_TIMEOUT`, s (3.0).
    pub fs_pilot_timeout_s: f64,
    /// `MOT_PWM_MIN` / `MOT_PWM_MAX`, µs (1100 / 1900).
    pub mot_pwm_min: f64,
    /// See `mot_pwm_min`.
    pub mot_pwm_max: f64,
    /// `MOT_1_DIRECTION` … `MOT_8_DIRECTION` (±1).
    pub mot_direction: [f64; 8],
}

impl Default for Params {
    fn default() -> Self {
        Self {
            frame_config: 2.0,
            js_gain_default: 0.5,
            js_gain_min: 0.25,
            js_gain_max: 1.0,
            js_thr_gain: 1.0,
            acro_yaw_p: 4.5,
            sysid_mygcs: 255.0,
            fs_pilot_input: 2.0,
            fs_pilot_timeout_s: 3.0,
            mot_pwm_min: 1100.0,
            mot_pwm_max: 1900.0,
            mot_direction: [1.0; 8],
        }
    }
}

/// The names, in the order [`Params::get`] / [`Params::set`] index them.
pub const NAMES: [&str; 19] = [
    "FRAME_CONFIG",
    "JS_GAIN_DEFAULT",
    "JS_GAIN_MIN",
    "JS_GAIN_MAX",
    "JS_THR_GAIN",
    "ACRO_YAW_P",
    "SYSID_MYGCS",
    "FS_PILOT_INPUT",
    "FS_PILOT_TIMEOUT",
    "MOT_PWM_MIN",
    "MOT_PWM_MAX",
    "MOT_1_DIRECTION",
    "MOT_2_DIRECTION",
    "MOT_3_DIRECTION",
    "MOT_4_DIRECTION",
    "MOT_5_DIRECTION",
    "MOT_6_DIRECTION",
    "MOT_7_DIRECTION",
    "MOT_8_DIRECTION",
];

/// Why the autopilot's parameters do not allow the force mapping.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A parameter with a value the mapping does not support.
    #[error("{name} = {value}: {why}")]
    Unsupported {
        /// The parameter.
        name: &'static str,
        /// Its value on the autopilot.
        value: f64,
        /// What the mapping needs.
        why: &'static str,
    },
}

impl Params {
    /// The value of `NAMES[i]`.
    pub fn get(&self, i: usize) -> Option<f64> {
        Some(match i {
            0 => self.frame_config,
            1 => self.js_gain_default,
            2 => self.js_gain_min,
            3 => self.js_gain_max,
            4 => self.js_thr_gain,
            5 => self.acro_yaw_p,
            6 => self.sysid_mygcs,
            7 => self.fs_pilot_input,
            8 => self.fs_pilot_timeout_s,
            9 => self.mot_pwm_min,
            10 => self.mot_pwm_max,
            11..=18 => self.mot_direction[i - 11],
            _ => return None,
        })
    }

    /// Sets `NAMES[i]`.
    pub fn set(&mut self, i: usize, v: f64) {
        match i {
            0 => self.frame_config = v,
            1 => self.js_gain_default = v,
            2 => self.js_gain_min = v,
            3 => self.js_gain_max = v,
            4 => self.js_thr_gain = v,
            5 => self.acro_yaw_p = v,
            6 => self.sysid_mygcs = v,
            7 => self.fs_pilot_input = v,
            8 => self.fs_pilot_timeout_s = v,
            9 => self.mot_pwm_min = v,
            10 => self.mot_pwm_max = v,
            11..=18 => self.mot_direction[i - 11] = v,
            _ => {}
        }
    }

    /// Index of a parameter name.
    pub fn index(name: &str) -> Option<usize> {
        NAMES.iter().position(|n| *n == name)
    }

    /// The mapping MANUAL_CONTROL → force holds for these values only.
    pub fn check(&self) -> Result<(), ParamError> {
        let bad = |name, value, why| Err(ParamError::Unsupported { name, value, why });
        if self.frame_config != 2.0 {
            return bad(
                "FRAME_CONFIG",
                self.frame_config,
                "the bridge maps forces for the vectored 6DOF frame (2, BlueROV2 Heavy) only",
            );
        }
        if self.mot_pwm_min != 1100.0 || self.mot_pwm_max != 1900.0 {
            return bad(
                "MOT_PWM_MIN/MAX",
                if self.mot_pwm_min != 1100.0 {
                    self.mot_pwm_min
                } else {
                    self.mot_pwm_max
                },
                "the T200 curve is for 1100…1900 µs",
            );
        }
        for (k, d) in self.mot_direction.iter().enumerate() {
            if d.abs() != 1.0 {
                return bad(NAMES[11 + k], *d, "a motor direction is +1 or -1");
            }
        }
        if self.js_thr_gain.is_nan() || self.js_thr_gain <= 0.0 {
            return bad("JS_THR_GAIN", self.js_thr_gain, "must be > 0");
        }
        if self.acro_yaw_p.is_nan() || self.acro_yaw_p <= 0.0 {
            return bad("ACRO_YAW_P", self.acro_yaw_p, "must be > 0");
        }
        if !(self.js_gain_default > 0.0 && self.js_gain_default <= 1.0) {
            return bad("JS_GAIN_DEFAULT", self.js_gain_default, "must be in (0, 1]");
        }
        Ok(())
    }
}
