//! Coordinate frames and the sonar's mount: the one place the transforms
//! between the sonar {M}, the vehicle body {B} and the world {U} (NED) are
//! written (thesis Section 3.1 and Eq. 4.16–4.18).
//!
//! - {U}: north, east, down; the world frame of the plant, the map and the
//!   track.
//! - {B}: x forward, y starboard, z down, origin at the vehicle's reference
//!   point (the CG of the model); yaw ψ turns {U} into {B} about z.
//! - {M}: the sonar: body axes translated by the mount position
//!   ([`Mount`], `sonar.mount_position_body_m`); no rotation (the thesis's
//!   sonar looks along the body's x axis, untilted).
//!
//! Only x and y enter the planar transforms; z of the mount is added to the
//! depth where a 3-D position is asked for. The order of the floating-point
//! operations is part of the contract: the stack's ground truth is pinned
//! bit for bit (`tests/golden/`), so each function keeps the order its
//! callers had.

/// R_z(ψ) applied to a body vector: its components in {U}
/// (`[c·x − s·y, s·x + c·y]`).
pub fn rotate_body_to_ned(body: [f64; 2], yaw_rad: f64) -> [f64; 2] {
    let (s, c) = yaw_rad.sin_cos();
    [c * body[0] - s * body[1], s * body[0] + c * body[1]]
}

/// R_z(ψ)ᵀ applied to a world vector: its components in {B}
/// (`[c·n + s·e, −s·n + c·e]`).
pub fn rotate_ned_to_body(ned: [f64; 2], yaw_rad: f64) -> [f64; 2] {
    let (s, c) = yaw_rad.sin_cos();
    [c * ned[0] + s * ned[1], -s * ned[0] + c * ned[1]]
}

/// A point given in the body frame of a vehicle at `origin_ned` (yaw ψ),
/// in {U}: ^U p = ^U P + R_z(ψ) ^B p (summed left to right).
pub fn body_to_ned(origin_ned: [f64; 2], yaw_rad: f64, body: [f64; 2]) -> [f64; 2] {
    let (s, c) = yaw_rad.sin_cos();
    [
        origin_ned[0] + c * body[0] - s * body[1],
        origin_ned[1] + s * body[0] + c * body[1],
    ]
}

/// A world point in the body frame of a vehicle at `origin_ned` (yaw ψ):
/// ^B p = R_z(ψ)ᵀ (^U p − ^U P) (Eq. 4.16).
pub fn ned_to_body(origin_ned: [f64; 2], yaw_rad: f64, point_ned: [f64; 2]) -> [f64; 2] {
    rotate_ned_to_body(
        [point_ned[0] - origin_ned[0], point_ned[1] - origin_ned[1]],
        yaw_rad,
    )
}

/// Where the sonar sits on the vehicle: {M} is {B} translated by
/// `position_body_m` (x forward, y starboard, z down, metres), not rotated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    /// The sonar's position in {B}, m (`sonar.mount_position_body_m`).
    pub position_body_m: [f64; 3],
}

impl Mount {
    /// A mount at `position_body_m` in {B}.
    pub const fn new(position_body_m: [f64; 3]) -> Mount {
        Mount { position_body_m }
    }

    /// The mount's planar offset in {B}, m.
    pub fn offset_body_m(&self) -> [f64; 2] {
        [self.position_body_m[0], self.position_body_m[1]]
    }

    /// How far ahead of the vehicle's reference point the sonar is, m: a
    /// range measured from the sonar straight ahead is this much shorter
    /// than the same distance from the vehicle (Eq. 6.11's d is the
    /// vehicle's).
    pub fn forward_m(&self) -> f64 {
        self.position_body_m[0]
    }

    /// {M} → {B}: a point seen by the sonar, in the body frame.
    pub fn sonar_to_body(&self, sonar_m: [f64; 2]) -> [f64; 2] {
        [
            sonar_m[0] + self.position_body_m[0],
            sonar_m[1] + self.position_body_m[1],
        ]
    }

    /// {B} → {M}: a body-frame point as the sonar sees it.
    pub fn body_to_sonar(&self, body_m: [f64; 2]) -> [f64; 2] {
        [
            body_m[0] - self.position_body_m[0],
            body_m[1] - self.position_body_m[1],
        ]
    }

    /// The lever arm from the vehicle to the sonar in {U} for yaw ψ.
    pub fn offset_ned_m(&self, yaw_rad: f64) -> [f64; 2] {
        rotate_body_to_ned(self.offset_body_m(), yaw_rad)
    }

    /// The sonar's position in {U} for a vehicle at `vehicle_ned` (yaw ψ):
    /// ^U P + (R_z(ψ) ^B m).
    pub fn sonar_ned(&self, vehicle_ned: [f64; 2], yaw_rad: f64) -> [f64; 2] {
        let o = self.offset_ned_m(yaw_rad);
        [vehicle_ned[0] + o[0], vehicle_ned[1] + o[1]]
    }

    /// The vehicle's position in {U} from the sonar's (yaw ψ):
    /// ^U S − (R_z(ψ) ^B m).
    pub fn vehicle_ned(&self, sonar_ned: [f64; 2], yaw_rad: f64) -> [f64; 2] {
        let o = self.offset_ned_m(yaw_rad);
        [sonar_ned[0] - o[0], sonar_ned[1] - o[1]]
    }

    /// The sonar's 3-D position in {U} for a vehicle at `vehicle_ned` (yaw
    /// ψ, depth down), as the simulator renders from it:
    /// ^U P + R_z(ψ) ^B m summed left to right, depth + the mount's z.
    pub fn sonar_position_ned(&self, vehicle_ned: [f64; 3], yaw_rad: f64) -> [f64; 3] {
        let [x, y] = body_to_ned(
            [vehicle_ned[0], vehicle_ned[1]],
            yaw_rad,
            self.offset_body_m(),
        );
        [x, y, vehicle_ned[2] + self.position_body_m[2]]
    }

    /// A point seen by the sonar ({M}) in {U}, for a vehicle at
    /// `vehicle_ned` (yaw ψ): {M} → {B} → {U}.
    pub fn sonar_to_ned(&self, vehicle_ned: [f64; 2], yaw_rad: f64, sonar_m: [f64; 2]) -> [f64; 2] {
        body_to_ned(vehicle_ned, yaw_rad, self.sonar_to_body(sonar_m))
    }

    /// A world point as the sonar of a vehicle at `vehicle_ned` (yaw ψ)
    /// sees it: {U} → {B} → {M} (Eq. 4.16–4.17).
    pub fn ned_to_sonar(
        &self,
        vehicle_ned: [f64; 2],
        yaw_rad: f64,
        point_ned: [f64; 2],
    ) -> [f64; 2] {
        self.body_to_sonar(ned_to_body(vehicle_ned, yaw_rad, point_ned))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 2], b: [f64; 2]) -> bool {
        (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12
    }

    #[test]
    fn sonar_and_vehicle_positions_are_inverse() {
        let m = Mount::new([0.2, -0.1, 0.05]);
        for yaw in [0.0, 0.7, -2.5, 3.1] {
            let v = [3.0, -4.0];
            let s = m.sonar_ned(v, yaw);
            assert!(close(m.vehicle_ned(s, yaw), v));
            let p3 = m.sonar_position_ned([v[0], v[1], 2.0], yaw);
            assert!(close([p3[0], p3[1]], s));
            assert!((p3[2] - 2.05).abs() < 1e-12);
        }
    }

    #[test]
    fn a_point_goes_to_ned_and_back() {
        let m = Mount::new([0.2, 0.0, 0.0]);
        let v = [10.0, 5.0];
        let yaw = 1.2;
        let p = [2.5, -0.5];
        let n = m.sonar_to_ned(v, yaw, p);
        assert!(close(m.ned_to_sonar(v, yaw, n), p));
        // Straight ahead of a north-facing vehicle: north of it by the
        // range plus the mount.
        let ahead = m.sonar_to_ned([0.0, 0.0], 0.0, [1.0, 0.0]);
        assert!(close(ahead, [1.2, 0.0]));
        assert!((m.forward_m() - 0.2).abs() < 1e-15);
    }
}
