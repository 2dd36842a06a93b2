//! The vehicle's tether: a neutrally buoyant cable leaving the stern and
//! streaming with the water flowing past the vehicle, meandering slowly
//! sideways. Its shape is a pure function of the vehicle's pose, its
//! velocity relative to the water and the time, so any ping can be
//! rendered alone.
//!
//! Along its length s the cable's direction turns from the stern's −x to
//! the drag direction −v_rel (the water's velocity relative to the vehicle)
//! over a few metres, the faster the more it is dragged; at rest it hangs
//! back and rises slowly. So it trails behind in an approach, to the side
//! while the vehicle sways, downstream in current, and ahead of the vehicle,
//! in the sonar's view, whenever the vehicle backs up or faces downstream.

/// The tether model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tether {
    /// Modelled length, m.
    pub length_m: f64,
    /// Diameter, m.
    pub diameter_m: f64,
    /// √reflectivity.
    pub sqrt_refl: f64,
    /// Lateral meander amplitude at the far end, m.
    pub meander_m: f64,
    /// Meander phase, rad (seeded).
    pub phase: f64,
}

/// Segment length of the polyline, m.
const SEGMENT_M: f64 = 0.5;
/// Stern of the vehicle in {B}, m.
const STERN_BODY_M: [f64; 3] = [-0.25, 0.0, 0.0];
/// Water speed past the vehicle at which the cable streams fully, m/s.
const FULL_DRAG_MPS: f64 = 0.15;
/// Meander period, s, and wavelength along the cable, m.
const MEANDER_PERIOD_S: f64 = 45.0;
const MEANDER_WAVELENGTH_M: f64 = 12.0;

impl Tether {
    /// The cable's polyline in NED, from the stern outwards, into `out`.
    /// `position_ned_m`, `yaw_rad`: the vehicle; `vel_rel_water_body_mps`:
    /// its velocity relative to the water in {B}.
    pub fn shape(
        &self,
        position_ned_m: [f64; 3],
        yaw_rad: f64,
        vel_rel_water_body_mps: [f64; 3],
        t_s: f64,
        out: &mut Vec<[f64; 3]>,
    ) {
        out.clear();
        let n = (self.length_m / SEGMENT_M).ceil().max(1.0) as usize;
        let ds = self.length_m / n as f64;
        let v = vel_rel_water_body_mps;
        let vh = v[0].hypot(v[1]);
        let drag = (vh / FULL_DRAG_MPS).min(1.0);
        let w = if vh > 1e-6 {
            [-v[0] / vh, -v[1] / vh]
        } else {
            [-1.0, 0.0]
        };
        // Body frame polyline, then to NED.
        let mut p = STERN_BODY_M;
        let (sy, cy) = yaw_rad.sin_cos();
        let to_ned = |b: [f64; 3]| {
            [
                position_ned_m[0] + cy * b[0] - sy * b[1],
                position_ned_m[1] + sy * b[0] + cy * b[1],
                (position_ned_m[2] + b[2]).max(0.2),
            ]
        };
        out.push(to_ned(p));
        for i in 1..=n {
            let s = i as f64 * ds;
            let beta = drag * (1.0 - (-s / 2.5).exp());
            let mut dx = -(1.0 - beta) + beta * w[0];
            let mut dy = beta * w[1];
            let nh = dx.hypot(dy).max(1e-9);
            dx /= nh;
            dy /= nh;
            // Meander: lateral, growing with s², travelling along the cable.
            let m = self.meander_m
                * (s / self.length_m).powi(2)
                * (std::f64::consts::TAU * (t_s / MEANDER_PERIOD_S + s / MEANDER_WAVELENGTH_M)
                    + self.phase)
                    .sin();
            let m_prev = self.meander_m
                * ((s - ds) / self.length_m).powi(2)
                * (std::f64::consts::TAU
                    * (t_s / MEANDER_PERIOD_S + (s - ds) / MEANDER_WAVELENGTH_M)
                    + self.phase)
                    .sin();
            let dm = m - m_prev;
            p = [
                p[0] + ds * dx - dy * dm,
                p[1] + ds * dy + dx * dm,
                p[2] - 0.03 * ds * (1.0 - drag),
            ];
            out.push(to_ned(p));
        }
    }
}
