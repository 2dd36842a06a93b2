//! The vectored-6DOF mixer (`FRAME_CONFIG` = 2, the BlueROV2 Heavy) and the
//! frame's geometry.
//!
//! `libraries/AP_Motors/AP_Motors6DOF.cpp`, `setup_motors`,
//! `SUB_FRAME_VECTORED_6DOF` (roll, pitch, yaw, throttle, forward, lateral):
//!
//! ```text
//! MOT_1:  0,  0,  1,  0, -1,  1
//! MOT_2:  0,  0, -1,  0, -1, -1
//! MOT_3:  0,  0, -1,  0,  1,  1
//! MOT_4:  0,  0,  1,  0,  1, -1
//! MOT_5:  1, -1,  0, -1,  0,  0
//! MOT_6: -1, -1,  0, -1,  0,  0
//! MOT_7:  1,  1,  0, -1,  0,  0
//! MOT_8: -1,  1,  0, -1,  0,  0
//! ```
//!
//! `output_armed_stabilizing_vectored_6dof`: the roll/pitch/throttle part
//! (vertical thrusters) and the yaw/forward/lateral part (horizontal ones)
//! are each divided by their largest magnitude when that exceeds 1, then
//! `thrust_i = constrain(direction_i · (rpt_i / rpt_max + yfl_i / yfl_max), −1, 1)`
//! with `direction_i` = `MOT_i_DIRECTION` (±1). `output_to_motors`:
//! `pwm = 1500 + 400 · thrust` (`calc_thrust_to_pwm`, `MOT_PWM_MIN/MAX` =
//! 1100/1900, truncated to an integer µs).
//!
//! Geometry implied by the table (the signs decide it; ArduSub's yaw and
//! the NED body frame are both clockwise-positive): motor 1 front right
//! pushing back-right `(−1, +1)/√2`, 2 front left `(−1, −1)/√2`, 3 rear
//! right `(+1, +1)/√2`, 4 rear left `(+1, −1)/√2`; 5–8 vertical, a
//! positive thrust pushing down (throttle up gives them −1), 5 and 7 on
//! the right (roll +1). The moment arms come from the vehicle's config.

// Small fixed-size linear algebra reads best with indices.
#![allow(clippy::needless_range_loop)]

use crate::DofInput;
use std::f64::consts::FRAC_1_SQRT_2;

/// Number of motors of the frame.
pub const MOTORS: usize = 8;

/// (roll, pitch, yaw, throttle, forward, lateral) per motor.
pub const FACTORS: [[f64; 6]; MOTORS] = [
    [0.0, 0.0, 1.0, 0.0, -1.0, 1.0],
    [0.0, 0.0, -1.0, 0.0, -1.0, -1.0],
    [0.0, 0.0, -1.0, 0.0, 1.0, 1.0],
    [0.0, 0.0, 1.0, 0.0, 1.0, -1.0],
    [1.0, -1.0, 0.0, -1.0, 0.0, 0.0],
    [-1.0, -1.0, 0.0, -1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0, -1.0, 0.0, 0.0],
    [-1.0, 1.0, 0.0, -1.0, 0.0, 0.0],
];

/// Motor thrusts −1…1 (before PWM) for MANUAL mode's inputs (roll and
/// pitch 0), with `MOT_n_DIRECTION` `directions`.
pub fn thrusts(d: DofInput, directions: &[f64; MOTORS]) -> [f64; MOTORS] {
    let mut rpt = [0.0; MOTORS];
    let mut yfl = [0.0; MOTORS];
    let (mut rpt_max, mut yfl_max) = (1.0f64, 1.0f64);
    for i in 0..MOTORS {
        let f = FACTORS[i];
        rpt[i] = d.throttle * f[3];
        yfl[i] = d.yaw * f[2] + d.forward * f[4] + d.lateral * f[5];
        rpt_max = rpt_max.max(rpt[i].abs());
        yfl_max = yfl_max.max(yfl[i].abs());
    }
    let mut out = [0.0; MOTORS];
    for i in 0..MOTORS {
        out[i] = (directions[i] * (rpt[i] / rpt_max + yfl[i] / yfl_max)).clamp(-1.0, 1.0);
    }
    out
}

/// `calc_thrust_to_pwm` with MOT_PWM_MIN/MAX 1100/1900: integer µs.
pub fn thrust_to_pwm(thrust: f64) -> i32 {
    ((1500.0 + 400.0 * thrust.clamp(-1.0, 1.0)).trunc() as i32).clamp(1100, 1900)
}

/// Per motor, the body force [surge, sway, heave, yaw] one newton of its
/// positive thrust gives (N, N, N, N·m), for the horizontal moment arms
/// `(x_h, y_h)` (`thrusters.horizontal_arm_m`). Vertical thrusters give no
/// yaw; their roll and pitch moments are not modelled (the plant holds
/// roll and pitch at 0).
pub fn unit_wrenches(horizontal_arm_m: [f64; 2]) -> [[f64; 4]; MOTORS] {
    let [xh, yh] = horizontal_arm_m;
    let k = FRAC_1_SQRT_2;
    // (position x, y), direction (x, y) per horizontal motor.
    let h: [([f64; 2], [f64; 2]); 4] = [
        ([xh, yh], [-k, k]),
        ([xh, -yh], [-k, -k]),
        ([-xh, yh], [k, k]),
        ([-xh, -yh], [k, -k]),
    ];
    let mut w = [[0.0; 4]; MOTORS];
    for (i, (p, d)) in h.iter().enumerate() {
        // N = x · F_y − y · F_x
        w[i] = [d[0], d[1], 0.0, p[0] * d[1] - p[1] * d[0]];
    }
    for wi in w.iter_mut().skip(4) {
        *wi = [0.0, 0.0, 1.0, 0.0];
    }
    w
}

/// The BlueROV2 Heavy's motors in the plant's thruster order
/// (`netinspect-plant`'s table): `(plant thruster, sign)` per ArduSub motor,
/// a positive motor thrust being `sign` times the plant thruster's positive
/// force.
pub const PLANT_THRUSTER_OF_MOTOR: [(usize, f64); MOTORS] = [
    (0, -1.0),
    (1, -1.0),
    (2, 1.0),
    (3, 1.0),
    (4, 1.0),
    (5, 1.0),
    (6, 1.0),
    (7, 1.0),
];

#[cfg(test)]
mod tests {
    use super::*;

    const DIR: [f64; MOTORS] = [1.0; MOTORS];

    fn wrench(input: DofInput) -> [f64; 4] {
        let w = unit_wrenches([0.156, 0.111]);
        let t = thrusts(input, &DIR);
        let mut tau = [0.0; 4];
        for i in 0..MOTORS {
            for k in 0..4 {
                tau[k] += t[i] * w[i][k];
            }
        }
        tau
    }

    #[test]
    fn each_input_moves_the_vehicle_its_own_way_only() {
        // Each horizontal input: its own axis (surge 0, sway 1, yaw 3)
        // positive, the other two untouched.
        let z = DofInput::default();
        for (input, own, others) in [
            (DofInput { forward: 0.5, ..z }, 0, [1, 3]),
            (DofInput { lateral: 0.5, ..z }, 1, [0, 3]),
            (DofInput { yaw: 0.5, ..z }, 3, [0, 1]),
        ] {
            let w = wrench(input);
            assert!(
                w[own] > 0.0 && others.iter().all(|&k| w[k].abs() < 1e-12),
                "{input:?}: {w:?}"
            );
        }
        let up = wrench(DofInput { throttle: 0.5, ..z });
        // Up is negative heave (NED z down).
        assert!(up[2] < 0.0 && up[0].abs() < 1e-12, "{up:?}");
    }

    #[test]
    fn a_saturated_horizontal_demand_is_scaled_not_clipped() {
        let t = thrusts(
            DofInput {
                forward: 1.0,
                lateral: 1.0,
                ..Default::default()
            },
            &DIR,
        );
        // yfl = ±2 or 0 → divided by 2: the direction survives.
        assert_eq!(&t[..4], &[0.0, -1.0, 1.0, 0.0]);
        assert_eq!(thrust_to_pwm(1.0), 1900);
        assert_eq!(thrust_to_pwm(-1.0), 1100);
        assert_eq!(thrust_to_pwm(0.0), 1500);
    }
}
