//! The track on synthetic measurements with known answers.
use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const CENTRE: [f64; 2] = [30.0, 0.0];
const R_M: f64 = 6.4;
const MOUNT: Mount = Mount::new([0.2, 0.0, 0.0]);

fn tracker() -> Tracker {
    Tracker::new(&TrackConfig::default(), R_M, MOUNT).unwrap()
}

/// The vehicle on a circle of radius `radius` around the cage, at angle
/// `theta` (from north), facing the centre.
fn pose_on_circle(theta: f64, radius: f64) -> NavPose {
    NavPose {
        ned_m: [
            CENTRE[0] + radius * theta.cos(),
            CENTRE[1] + radius * theta.sin(),
        ],
        yaw_rad: wrap_pi(theta + std::f64::consts::PI),
        body_velocity_mps: [0.0, 0.0],
        yaw_rate_radps: 0.0,
    }
}

/// The exact measurement of the cage centred at `centre` from `nav`,
/// plus `centre_err` (NED) on the fitted centre and `dist_err` on d'.
fn measure(
    t: f64,
    nav: &NavPose,
    centre: [f64; 2],
    centre_err: [f64; 2],
    dist_err: f64,
) -> PingMeasurement {
    let (s, c) = nav.yaw_rad.sin_cos();
    let sonar = MOUNT.sonar_ned(nav.ned_m, nav.yaw_rad);
    let dn = centre[0] + centre_err[0] - sonar[0];
    let de = centre[1] + centre_err[1] - sonar[1];
    let dist =
        ((centre[0] - nav.ned_m[0]).powi(2) + (centre[1] - nav.ned_m[1]).powi(2)).sqrt() - R_M;
    PingMeasurement {
        stamp_s: t,
        sonar_ned_m: sonar,
        yaw_rad: nav.yaw_rad,
        centre_sonar_m: [c * dn + s * de, -s * dn + c * de],
        distance_m: dist + dist_err,
    }
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller.
    let u1: f64 = rng.gen_range(1e-12..1.0);
    let u2: f64 = rng.gen_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[test]
fn a_perfect_measurement_is_read_back_at_its_ping() {
    let mut t = tracker();
    let nav = pose_on_circle(0.3, 8.9);
    let m = measure(0.0, &nav, CENTRE, [0.0, 0.0], 0.0);
    assert_eq!(t.update(&m), Outcome::Started);
    let e = t.estimate_at_ping(&m).unwrap();
    assert!((e.distance_m - 2.5).abs() < 1e-9, "{}", e.distance_m);
    assert!(e.alpha_rad.abs() < 1e-9, "{}", e.alpha_rad);
    assert!((e.centre_ned_m[0] - 30.0).abs() < 1e-9);
    // The distance pins the radial direction: var d ≪ σ_c².
    assert!(
        e.cov_d_alpha[0] < 0.05f64.powi(2) + 1e-12,
        "{:?}",
        e.cov_d_alpha
    );
    assert!(e.cov_d_alpha[2] > 0.0);
}

#[test]
fn noisy_measurements_while_circling_converge_below_their_noise() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut t = tracker();
    let (mut sq_meas, mut sq_track, mut sq_d) = (0.0, 0.0, 0.0);
    let n = 400;
    let mut rejected = 0;
    for k in 0..n {
        let ts = 0.8 * k as f64;
        let nav = pose_on_circle(0.01 * k as f64, 8.9);
        // Noise as configured (σ_c 0.1 m, σ_d below 0.05 m): the 99 %
        // gate rejects about 1 %.
        let err = [0.1 * gauss(&mut rng), 0.1 * gauss(&mut rng)];
        let m = measure(ts, &nav, CENTRE, err, 0.03 * gauss(&mut rng));
        rejected += u32::from(!t.update(&m).taken());
        let e = t.estimate_at_ping(&m).unwrap();
        if k >= 20 {
            sq_meas += err[0] * err[0] + err[1] * err[1];
            sq_track +=
                (e.centre_ned_m[0] - CENTRE[0]).powi(2) + (e.centre_ned_m[1] - CENTRE[1]).powi(2);
            sq_d += (e.distance_m - 2.5).powi(2);
        }
    }
    assert!(rejected <= 8, "{rejected} of {n} rejected");
    let k = f64::from(n - 20);
    let (rm, rt, rd) = (
        (sq_meas / k).sqrt(),
        (sq_track / k).sqrt(),
        (sq_d / k).sqrt(),
    );
    assert!(rt < 0.5 * rm, "track centre rms {rt} vs measured {rm}");
    assert!(rd < 0.03, "distance rms {rd}");
}

#[test]
fn a_fish_pulling_the_fit_is_gated_and_the_track_holds() {
    let mut t = tracker();
    for k in 0..10 {
        let nav = pose_on_circle(0.02 * f64::from(k), 8.9);
        assert!(t
            .update(&measure(0.8 * f64::from(k), &nav, CENTRE, [0.0, 0.0], 0.0))
            .taken());
    }
    let nav = pose_on_circle(0.2, 8.9);
    // A fit 1.5 m toward the vehicle (a fish in front of the net) with the
    // distance of the fish.
    let m = measure(8.0, &nav, CENTRE, [-1.5, 0.0], -1.5);
    let o = t.update(&m);
    assert!(matches!(o, Outcome::Rejected(d2) if d2 > 16.27), "{o:?}");
    let e = t.estimate_at_ping(&m).unwrap();
    assert!((e.distance_m - 2.5).abs() < 0.05, "{}", e.distance_m);
    // The next good one is taken.
    let nav = pose_on_circle(0.22, 8.9);
    assert!(matches!(
        t.update(&measure(8.8, &nav, CENTRE, [0.0, 0.0], 0.0)),
        Outcome::Accepted(_)
    ));
    assert_eq!(t.rejected_total(), 1);
}

#[test]
fn a_cage_that_is_elsewhere_restarts_the_track_after_three_pings() {
    let mut t = tracker();
    for k in 0..5 {
        let nav = pose_on_circle(0.0, 8.9);
        t.update(&measure(0.8 * f64::from(k), &nav, CENTRE, [0.0, 0.0], 0.0));
    }
    // The detector re-acquires the real cage 3 m away.
    let real = [CENTRE[0] + 1.0, CENTRE[1] + 3.0];
    let nav = pose_on_circle(0.0, 8.9);
    let mut outcomes = vec![];
    for k in 5..9 {
        outcomes.push(t.update(&measure(0.8 * f64::from(k), &nav, real, [0.0, 0.0], 0.0)));
    }
    assert!(matches!(outcomes[0], Outcome::Rejected(_)), "{outcomes:?}");
    assert!(matches!(outcomes[1], Outcome::Rejected(_)), "{outcomes:?}");
    assert!(matches!(outcomes[2], Outcome::Restarted(_)), "{outcomes:?}");
    assert!(matches!(outcomes[3], Outcome::Accepted(_)), "{outcomes:?}");
    let (c, _) = t.centre().unwrap();
    assert!(
        (c[0] - real[0]).abs() < 0.05 && (c[1] - real[1]).abs() < 0.05,
        "{c:?}"
    );
}

#[test]
fn rates_are_the_derivatives_of_the_read_out() {
    let mut t = tracker();
    let nav0 = pose_on_circle(0.4, 8.9);
    t.update(&measure(0.0, &nav0, CENTRE, [0.0, 0.0], 0.0));
    // Moving: surge 0.3, sway 0.2, turning 0.05 rad/s, not facing the centre.
    let mut nav = nav0;
    nav.yaw_rad += 0.3;
    nav.body_velocity_mps = [0.3, 0.2];
    nav.yaw_rate_radps = 0.05;
    let h = 1e-4;
    let e0 = t.estimate(1.0, &nav).unwrap();
    let (s, c) = nav.yaw_rad.sin_cos();
    let [u, v] = nav.body_velocity_mps;
    let mut nav1 = nav;
    nav1.ned_m[0] += h * (c * u - s * v);
    nav1.ned_m[1] += h * (s * u + c * v);
    nav1.yaw_rad += h * nav.yaw_rate_radps;
    let e1 = t.estimate(1.0 + h, &nav1).unwrap();
    let dd = (e1.distance_m - e0.distance_m) / h;
    let da = wrap_pi(e1.alpha_rad - e0.alpha_rad) / h;
    assert!(
        (dd - e0.distance_rate_mps).abs() < 1e-4,
        "{dd} vs {}",
        e0.distance_rate_mps
    );
    assert!(
        (da - e0.alpha_rate_radps).abs() < 1e-4,
        "{da} vs {}",
        e0.alpha_rate_radps
    );
}

#[test]
fn uncertainty_grows_without_measurements_and_the_track_is_lost() {
    let mut t = tracker();
    let nav = pose_on_circle(0.0, 8.9);
    t.update(&measure(0.0, &nav, CENTRE, [0.0, 0.0], 0.0));
    let e1 = t.estimate(1.0, &nav).unwrap();
    let e5 = t.estimate(5.0, &nav).unwrap();
    assert!(e5.cov_d_alpha[0] > e1.cov_d_alpha[0]);
    assert!(e5.cov_d_alpha[2] > e1.cov_d_alpha[2]);
    assert!((e5.age_s - 5.0).abs() < 1e-12);
    assert!(t.estimate(8.5, &nav).is_none(), "lost after 8 s");
    // A later measurement starts a new track.
    assert_eq!(
        t.update(&measure(9.0, &nav, CENTRE, [0.0, 0.0], 0.0)),
        Outcome::Started
    );
}

#[test]
fn non_finite_measurements_are_rejected_and_bad_parameters_named() {
    let mut t = tracker();
    let nav = pose_on_circle(0.0, 8.9);
    let mut m = measure(0.0, &nav, CENTRE, [0.0, 0.0], 0.0);
    m.distance_m = f64::NAN;
    assert!(!t.update(&m).taken());
    assert!(t.centre().is_none());
    let cfg = TrackConfig {
        centre_sigma_m: 0.0,
        ..TrackConfig::default()
    };
    let e = Tracker::new(&cfg, R_M, MOUNT).unwrap_err();
    assert!(e.to_string().contains("centre_sigma_m"), "{e}");
    assert!(Tracker::new(&TrackConfig::default(), -1.0, MOUNT).is_err());
}

#[test]
fn a_biased_run_of_fits_near_the_track_is_rejected_without_a_restart() {
    let mut t = tracker();
    let nav = pose_on_circle(0.0, 8.9);
    for k in 0..5 {
        t.update(&measure(0.8 * f64::from(k), &nav, CENTRE, [0.0, 0.0], 0.0));
    }
    // Six pings whose fits sit 0.7 m to the side (the distance right): a
    // bias of the detector, not a cage elsewhere.
    for k in 5..11 {
        let o = t.update(&measure(0.8 * f64::from(k), &nav, CENTRE, [0.0, 0.7], 0.0));
        assert!(matches!(o, Outcome::Rejected(_)), "ping {k}: {o:?}");
    }
    let (c, _) = t.centre().unwrap();
    assert!((c[1] - CENTRE[1]).abs() < 0.05, "{c:?}");
    assert!(matches!(
        t.update(&measure(8.8, &nav, CENTRE, [0.0, 0.0], 0.0)),
        Outcome::Accepted(_)
    ));
}
