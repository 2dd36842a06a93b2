//! The detector's initial condition between pings (Section 4.4.1 and
//! Eq. 4.16–4.18): the known cage centre seen from the frame's pose
//! ([`prior_from_pose`]) for the first detection, afterwards the previous
//! estimate carried in NED through the vehicle's motion between the two
//! pings (from the poses in the frames, i.e. the navigation solution; the
//! thesis used the previous estimate as is), and the confirmation of a new
//! track ([`PriorTracker`]). Used by the detector process and the tools
//! (`accuracy`).

use netinspect_config::Config;
use shared_types::frames::Mount;
use shared_types::{invalid_reason, SonarFrame};

use crate::canvas::{canvas_m_per_px, frame_canvas_range_m, m_to_px};
use crate::Detection;

/// Eq. 4.16–4.18: the cage centre on the canvas from the vehicle pose:
/// {U} → {B} → {M} through `mount` ([`Mount::ned_to_sonar`]), then the
/// canvas (the thesis's 512 × 598 with the sonar at (256, 598)).
pub fn prior_from_pose(
    cage_center_ned: [f64; 2],
    vehicle_xy: [f64; 2],
    yaw_rad: f64,
    mount: &Mount,
    m_per_px: f64,
) -> [f64; 2] {
    m_to_px(
        mount.ned_to_sonar(vehicle_xy, yaw_rad, cage_center_ned),
        m_per_px,
    )
}

/// Carries the detector's estimate from one ping to the next, and confirms
/// a new track before it is published (`detector.confirm_pings`).
pub struct PriorTracker {
    cage_center_ned: [f64; 2],
    /// The sonar on the vehicle ({M} ↔ {B}).
    mount: Mount,
    /// The sonar's configured range (`sonar.range_max_m`): the canvas
    /// scale is [`canvas_m_per_px`] of [`frame_canvas_range_m`], as the
    /// detector's.
    range_max_m: f64,
    /// Last valid centre in {U} (NED) as seen through the navigation solution.
    last_world: Option<[f64; 2]>,
    /// The centre of the last confirmed track in NED, kept through its
    /// loss: what a re-acquisition must agree with to be trusted at once.
    anchor: Option<[f64; 2]>,
    reacquire_gate_m: f64,
    reacquire_confirm_pings: u32,
    map_gate_m: f64,
    confirm_pings: u32,
    confirm_gate_m: f64,
    confirm_strong_returns: f64,
    acquire_min_returns: f64,
    reacquire_after_invalid: u32,
    /// Valid pings in a row agreeing in NED.
    streak: u32,
    /// Invalid pings in a row.
    misses: u32,
    /// The track is confirmed (published valid).
    confirmed: bool,
    /// The configured cage position is a prior (false: no map, the first
    /// prior is the first valid estimate).
    map: bool,
}

impl PriorTracker {
    /// A tracker that starts from the known cage position.
    pub fn new(cfg: &Config) -> Self {
        Self {
            cage_center_ned: cfg.scene.cage_center_ned_m,
            mount: Mount::new(cfg.sonar.mount_position_body_m),
            range_max_m: cfg.sonar.range_max_m,
            last_world: None,
            anchor: None,
            reacquire_gate_m: cfg.detector.reacquire_gate_m,
            reacquire_confirm_pings: cfg.detector.reacquire_confirm_pings,
            map_gate_m: cfg.detector.map_gate_m,
            confirm_pings: cfg.detector.confirm_pings,
            confirm_gate_m: cfg.detector.confirm_gate_m,
            confirm_strong_returns: cfg.detector.confirm_strong_returns,
            acquire_min_returns: cfg.detector.acquire_min_returns,
            reacquire_after_invalid: cfg.detector.reacquire_after_invalid,
            streak: 0,
            misses: 0,
            confirmed: false,
            map: true,
        }
    }

    /// A tracker with no map: no prior until the detector has found the
    /// cage in the image (`detector.acquisition = "search"`).
    pub fn without_map(cfg: &Config) -> Self {
        Self {
            map: false,
            ..Self::new(cfg)
        }
    }

    /// Vehicle x, y and yaw from a frame's sonar pose.
    fn vehicle_pose(&self, f: &SonarFrame) -> Option<([f64; 2], f64)> {
        if f.pose_valid != 1 || f.pose_ned.iter().any(|x| !x.is_finite()) {
            return None;
        }
        let yaw = f.pose_yaw_rad();
        let [px, py, _] = f.pose_position_ned_m();
        Some((self.mount.vehicle_ned([px, py], yaw), yaw))
    }

    /// The prior (px) for this frame, or None to let the detector use its own.
    pub fn prior_px(&self, f: &SonarFrame) -> Option<[f64; 2]> {
        let (xy, yaw) = self.vehicle_pose(f)?;
        let target = self
            .last_world
            .or(self.map.then_some(self.cage_center_ned))?;
        let m_per_px = canvas_m_per_px(frame_canvas_range_m(self.range_max_m, f));
        Some(prior_from_pose(target, xy, yaw, &self.mount, m_per_px))
    }

    /// Remembers a valid estimate, and confirms a new track: a detection
    /// of a track not yet confirmed is turned `tentative` (invalid) until
    /// `confirm_pings` valid pings in a row (an invalid ping breaks the
    /// streak) agree within `confirm_gate_m` in NED (at least two where the
    /// circle explains fewer than `confirm_strong_returns` posts, each of
    /// them `acquire_min_returns`). A confirmed track stays confirmed until
    /// `reacquire_after_invalid` invalid pings in a row.
    pub fn update(&mut self, f: &SonarFrame, d: &mut Detection) {
        if !d.valid {
            self.misses = self.misses.saturating_add(1);
            // Confirming pings are in a row: a ping with nothing breaks
            // the streak (a fish school that holds still for a few pings
            // is found on some of them only).
            if !self.confirmed {
                self.streak = 0;
            }
            if self.misses >= self.reacquire_after_invalid {
                self.confirmed = false;
                self.streak = 0;
            }
            return;
        }
        self.misses = 0;
        let Some(([x, y], yaw)) = self.vehicle_pose(f) else {
            return;
        };
        // {M} → {B} → {U}.
        let w = self.mount.sonar_to_ned([x, y], yaw, d.center_m);
        if !self.confirmed {
            let agrees = self.streak > 0
                && self
                    .last_world
                    .is_some_and(|p| (p[0] - w[0]).hypot(p[1] - w[1]) <= self.confirm_gate_m);
            // A confirming ping meets the acquisition's standard itself
            // (`acquire_min_returns`): the prior a tentative circle hands
            // the next ping needs only `track_min_returns`, which a school
            // that holds still meets again.
            let counts = self.confirm_strong_returns <= 0.0
                || d.returns <= 0.0
                || d.returns >= self.acquire_min_returns;
            self.streak = match (counts, agrees) {
                (false, _) => 0,
                (true, true) => self.streak.saturating_add(1),
                (true, false) => 1,
            };
            // A circle that explains few posts (a school of fish lines up
            // with four sites of the lattice by chance in heavy clutter)
            // must hold still in NED for a second ping; one that explains
            // many is published at once. Detections without a post count
            // (returns 0: the thesis's acquisition, the net wall) follow
            // `confirm_pings` alone.
            let weak = d.returns > 0.0 && d.returns < self.confirm_strong_returns;
            // After a loss (issue 36 item 4): a hypothesis away from the
            // lost track (a fish taken for the net, a wall whose normal
            // jumped) earns trust over `reacquire_confirm_pings` pings in a
            // row before guidance acts on it; one where the track was is
            // trusted as the first was.
            let elsewhere = self.reacquire_gate_m > 0.0
                && self
                    .anchor
                    .is_some_and(|p| (p[0] - w[0]).hypot(p[1] - w[1]) > self.reacquire_gate_m);
            // Away from the lost track the net would have moved. With a
            // map, one that also lies off the map (`map_gate_m`) is never
            // trusted: a school of salmon circling behind the net lines up
            // as an arc (pen50 in heavy clutter: 5.8 m behind the net,
            // still in NED for 8 pings; the vehicle drove through the net
            // to it); one on the map waits a second ping. Without a map it
            // must hold still over `reacquire_confirm_pings` in a row.
            let off_map = self.map
                && self.map_gate_m > 0.0
                && (self.cage_center_ned[0] - w[0]).hypot(self.cage_center_ned[1] - w[1])
                    > self.map_gate_m;
            let need = if elsewhere && off_map {
                u32::MAX
            } else if elsewhere && !self.map {
                self.confirm_pings.max(self.reacquire_confirm_pings).max(2)
            } else if weak || elsewhere {
                self.confirm_pings.max(2)
            } else {
                self.confirm_pings
            };
            self.confirmed = self.streak >= need;
        }
        self.last_world = Some(w);
        if self.confirmed {
            self.anchor = Some(w);
        }
        if !self.confirmed {
            d.valid = false;
            d.reason = invalid_reason::TENTATIVE;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `detector.confirm_pings`: a new track is `tentative` until it holds
    /// still in NED; a confirmed one stays valid until the track is lost.
    #[test]
    fn a_new_track_is_tentative_until_confirmed_in_ned() {
        let mut cfg = Config::default_config().unwrap();
        cfg.detector.confirm_pings = 2;
        cfg.sonar.mount_position_body_m = [0.0; 3];
        let mut t = PriorTracker::new(&cfg);
        let mut f = SonarFrame::new_boxed();
        f.pose_valid = 1;
        let seen = |center_m: [f64; 2]| Detection {
            valid: true,
            center_m,
            ..Detection::default()
        };
        // Facing north from the origin: {M} x is north.
        f.set_pose([0.0, 0.0, 2.0], 0.0);
        let mut d = seen([9.0, 0.0]);
        t.update(&f, &mut d);
        assert!(!d.valid && d.reason == invalid_reason::TENTATIVE);
        // 1 m further north, the centre 1 m nearer: the same place in NED.
        f.set_pose([1.0, 0.0, 2.0], 0.0);
        let mut d = seen([8.0, 0.1]);
        t.update(&f, &mut d);
        assert!(d.valid, "{d:?}");
        // Confirmed: it stays valid where the estimate moves.
        let mut d = seen([6.0, 2.0]);
        t.update(&f, &mut d);
        assert!(d.valid);
        // Lost, then a circle elsewhere each ping: never confirmed.
        for _ in 0..cfg.detector.reacquire_after_invalid {
            t.update(&f, &mut Detection::default());
        }
        for k in 0..4 {
            let mut d = seen([8.0, 3.0 * f64::from(k)]);
            t.update(&f, &mut d);
            assert!(!d.valid && d.reason == invalid_reason::TENTATIVE, "{k}");
        }
    }

    /// A configuration with `confirm_pings` and `confirm_strong_returns`,
    /// the sonar at the vehicle's centre, and a frame posed at the origin
    /// facing north.
    fn confirming(pings: u32, strong: f64) -> (Config, Box<SonarFrame>) {
        let mut cfg = Config::default_config().unwrap();
        cfg.detector.confirm_pings = pings;
        cfg.detector.confirm_strong_returns = strong;
        cfg.sonar.mount_position_body_m = [0.0; 3];
        let mut f = SonarFrame::new_boxed();
        f.pose_valid = 1;
        f.set_pose([0.0, 0.0, 2.0], 0.0);
        (cfg, f)
    }

    /// Issue 36 item 4 (`detector.reacquire_gate_m`): after a confirmed
    /// track was lost, a detection where it was is trusted at once. One
    /// elsewhere: with a map, on the map after a second ping, off it
    /// (`detector.map_gate_m`) never; without a map after
    /// `reacquire_confirm_pings` pings in a row (a ping with nothing
    /// starts the count again).
    #[test]
    fn after_a_loss_a_detection_elsewhere_waits_a_ping_one_where_the_track_was_does_not() {
        let (mut cfg, f) = confirming(1, 0.0);
        let gate = cfg.detector.reacquire_gate_m;
        let map_gate = cfg.detector.map_gate_m;
        assert!(gate > 0.0 && map_gate > gate);
        // Facing north from the origin: {M} is NED; the map's centre.
        let c = cfg.scene.cage_center_ned_m;
        let seen = |dx: f64, dy: f64| Detection {
            valid: true,
            center_m: [c[0] + dx, c[1] + dy],
            ..Detection::default()
        };
        let lose = |t: &mut PriorTracker| {
            for _ in 0..cfg.detector.reacquire_after_invalid {
                t.update(&f, &mut Detection::default());
            }
        };
        let mut t = PriorTracker::new(&cfg);
        // The first acquisition: published at once (confirm_pings = 1).
        let mut d = seen(0.0, 0.0);
        t.update(&f, &mut d);
        assert!(d.valid);
        // Lost; found again within the gate of where it was: at once.
        lose(&mut t);
        let mut d = seen(0.0, 0.5 * gate);
        t.update(&f, &mut d);
        assert!(d.valid, "{d:?}");
        // Lost (the track at +0.5 gate); found elsewhere, 1.5 gates the
        // other way, but on the map: after a second ping.
        lose(&mut t);
        let mut d = seen(0.0, -gate);
        t.update(&f, &mut d);
        assert!(!d.valid && d.reason == invalid_reason::TENTATIVE, "{d:?}");
        let mut d = seen(0.0, -gate - 0.05);
        t.update(&f, &mut d);
        assert!(d.valid, "{d:?}");
        // Lost; found elsewhere and off the map (fish behind the net):
        // never, however long it holds still.
        lose(&mut t);
        for k in 0..20 {
            let mut d = seen(0.0, 3.0 * map_gate + 0.01 * f64::from(k));
            t.update(&f, &mut d);
            assert!(
                !d.valid && d.reason == invalid_reason::TENTATIVE,
                "{k}: {d:?}"
            );
        }
        // Without a map: reacquire_confirm_pings in a row.
        let mut t = PriorTracker::without_map(&cfg);
        t.update(&f, &mut seen(0.0, 0.0));
        lose(&mut t);
        let n = cfg.detector.reacquire_confirm_pings;
        assert!(n >= 3);
        for k in 0..n - 1 {
            let mut d = seen(0.0, 5.0 * gate + 0.01 * f64::from(k));
            t.update(&f, &mut d);
            assert!(
                !d.valid && d.reason == invalid_reason::TENTATIVE,
                "{k}: {d:?}"
            );
        }
        t.update(&f, &mut Detection::default());
        for k in 0..n {
            let mut d = seen(0.0, 5.0 * gate + 0.01 * f64::from(k));
            t.update(&f, &mut d);
            assert_eq!(d.valid, k == n - 1, "{k}: {d:?}");
        }
        // Off (0): the detection elsewhere is published at once.
        cfg.detector.reacquire_gate_m = 0.0;
        let mut t = PriorTracker::new(&cfg);
        t.update(&f, &mut seen(0.0, 0.0));
        lose(&mut t);
        let mut d = seen(0.0, 5.0 * gate);
        t.update(&f, &mut d);
        assert!(d.valid);
    }

    /// `detector.confirm_strong_returns`: with `confirm_pings` = 1, a new
    /// track from a circle that explains few posts waits one ping in NED;
    /// one that explains many, or whose posts were not counted, is
    /// published at once.
    #[test]
    fn a_weak_new_track_waits_a_ping_a_strong_one_does_not() {
        let (mut cfg, f) = confirming(1, 5.0);
        let seen = |center_m: [f64; 2], returns: f64| Detection {
            valid: true,
            center_m,
            returns,
            ..Detection::default()
        };
        let mut t = PriorTracker::new(&cfg);
        let mut d = seen([9.0, 0.0], 4.0);
        t.update(&f, &mut d);
        assert!(!d.valid && d.reason == invalid_reason::TENTATIVE);
        // A weak circle elsewhere: tentative again, not confirmed.
        let mut d = seen([9.0, 3.0], 4.0);
        t.update(&f, &mut d);
        assert!(!d.valid && d.reason == invalid_reason::TENTATIVE);
        // A ping with nothing between two at the same place: the streak
        // is broken, the second is tentative again.
        t.update(&f, &mut Detection::default());
        let mut d = seen([9.0, 3.1], 4.0);
        t.update(&f, &mut d);
        assert!(!d.valid && d.reason == invalid_reason::TENTATIVE);
        // The same place on the next ping: confirmed.
        let mut d = seen([9.0, 3.2], 4.0);
        t.update(&f, &mut d);
        assert!(d.valid, "{d:?}");
        for (returns, what) in [(5.0, "strong"), (0.0, "not counted")] {
            let mut t = PriorTracker::new(&cfg);
            let mut d = seen([9.0, 0.0], returns);
            t.update(&f, &mut d);
            assert!(d.valid, "{what}: {d:?}");
        }
        // A confirming ping explains acquire_min_returns posts itself: the
        // tentative circle's prior explaining only 3 does not confirm it.
        let mut t = PriorTracker::new(&cfg);
        let min = cfg.detector.acquire_min_returns;
        for (returns, valid) in [(min, false), (min - 1.0, false), (min, false), (min, true)] {
            let mut d = seen([9.0, 0.0], returns);
            t.update(&f, &mut d);
            assert_eq!(d.valid, valid, "{returns}: {d:?}");
        }
        // Off: a weak circle is published at once.
        cfg.detector.confirm_strong_returns = 0.0;
        let mut t = PriorTracker::new(&cfg);
        let mut d = seen([9.0, 0.0], 3.0);
        t.update(&f, &mut d);
        assert!(d.valid);
    }

    #[test]
    fn without_a_map_the_first_prior_is_the_first_estimate() {
        let mut cfg = Config::default_config().unwrap();
        cfg.sonar.mount_position_body_m = [0.0; 3];
        let mut f = SonarFrame::new_boxed();
        f.pose_valid = 1;
        f.set_pose([0.0, 0.0, 2.0], 0.0);
        assert!(PriorTracker::new(&cfg).prior_px(&f).is_some());
        let mut t = PriorTracker::without_map(&cfg);
        assert_eq!(t.prior_px(&f), None);
        t.update(&f, &mut Detection::default());
        assert_eq!(t.prior_px(&f), None);
        let mut d = Detection {
            valid: true,
            center_m: [9.0, 0.0],
            ..Detection::default()
        };
        t.update(&f, &mut d);
        let p = t.prior_px(&f).unwrap();
        let m_per_px = canvas_m_per_px(cfg.sonar.range_max_m);
        let q = crate::px_to_m(p, m_per_px);
        assert!((q[0] - 9.0).abs() < 1e-9 && q[1].abs() < 1e-9, "{q:?}");
    }
}
