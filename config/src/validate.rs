//! Range checks of every numeric parameter. Each error names the dotted key,
//! the value and the allowed range.

use crate::{
    CameraConfig, ClutterConfig, Config, ConfigError, ControlConfig, DetectorConfig,
    EnvironmentConfig, FaultsConfig, GuidanceConfig, MissionConfig, MonitorConfig, NavConfig,
    PenConfig, PidConfig, RecordingConfig, SceneConfig, SonarConfig, SupervisionConfig,
    ThrusterConfig, TimeConfig, VehicleConfig,
};

/// Range checks of one section's fields, in the order written. Each key is
/// the section's prefix and the field's name (and index):
/// `checks!(k, "nav.", n; yaw_noise_deg: f(0.0, 45.0), drift[1]: pos(1.0))`
/// is `k.f("nav.yaw_noise_deg", n.yaw_noise_deg, 0.0, 45.0);`
/// `k.pos("nav.drift[1]", n.drift[1], 1.0);`.
macro_rules! checks {
    ($k:ident, $prefix:literal, $s:ident;
        $($field:ident $([$i:literal])?: $check:ident($($arg:expr),+)),+ $(,)?
    ) => {
        $($k.$check(
            concat!($prefix, stringify!($field) $(, "[", $i, "]")?),
            $s.$field $([$i])?,
            $($arg),+
        );)+
    };
}

fn live(k: &mut Checker, l: &crate::LiveConfig) {
    if !l.bind.is_empty() && l.bind.parse::<std::net::SocketAddr>().is_err() {
        k.bad(
            "live.bind",
            &l.bind,
            "ADDR:PORT with a numeric address, e.g. 127.0.0.1:8765 or 0.0.0.0:8765 (empty = off)",
        );
    }
    checks!(k, "live.", l;
        max_frame_hz: pos(100.0),
        max_channel_hz: pos(1000.0),
        client_queue: u(1, 100_000),
        max_clients: u(1, 64),
    );
}

fn tether(k: &mut Checker, t: &crate::TetherConfig) {
    for (key, list) in [("tether.connect", &t.connect), ("tether.listen", &t.listen)] {
        for e in list {
            let ok = e.split_once('/').is_some_and(|(proto, addr)| {
                matches!(proto, "tcp" | "tls")
                    && addr
                        .rsplit_once(':')
                        .is_some_and(|(_, p)| p.parse::<u16>().is_ok())
            });
            if !ok {
                k.bad(key, e, "Zenoh endpoints PROTO/HOST:PORT with PROTO tcp or tls, e.g. [\"tcp/192.168.2.1:7447\"]");
            }
        }
    }
    let name_ok = t.vehicle.len() <= 40
        && !t.vehicle.starts_with('_')
        && t.vehicle
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if !name_ok {
        k.bad(
            "tether.vehicle",
            &t.vehicle,
            "1–40 characters of [A-Za-z0-9_-], not starting with _ (empty = the run name)",
        );
    }
    checks!(k, "tether.", t;
        max_frame_hz: pos(100.0),
        max_channel_hz: pos(1000.0),
        frame_max_kb: f(1.0, 10_000.0),
        budget_kb_per_s: f(1.0, 1_000_000.0),
        buffer_mb: f(0.0, 100_000.0),
        queue: u(1, 1_000_000),
        zstd_level: u(1, 19),
        flush_timeout_s: f(0.0, 600.0),
        hold_after_s: f(0.0, 3600.0),
    );
    if !matches!(t.on_loss.as_str(), "carry_on" | "hold") {
        k.bad("tether.on_loss", &t.on_loss, "carry_on or hold");
    }
    if t.frame_max_kb > t.budget_kb_per_s {
        k.bad(
            "tether.frame_max_kb",
            &t.frame_max_kb.to_string(),
            "at most tether.budget_kb_per_s (a frame larger than one second's budget never goes)",
        );
    }
}

fn autopilot(k: &mut Checker, a: &crate::AutopilotConfig) {
    for (key, v) in [
        ("autopilot.endpoint", &a.endpoint),
        ("autopilot.sitl_endpoint", &a.sitl_endpoint),
    ] {
        if key == "autopilot.sitl_endpoint" && v == "auto" {
            continue;
        }
        let ok = match v.split_once(':') {
            Some(("udpin" | "udp" | "udpout", hp)) => hp
                .rsplit_once(':')
                .is_some_and(|(_, p)| p.parse::<u16>().is_ok()),
            Some(("serial", rest)) => rest
                .rsplit_once(':')
                .is_some_and(|(d, b)| !d.is_empty() && b.parse::<u32>().is_ok()),
            _ => false,
        };
        if !ok {
            k.bad(
                key,
                v,
                "udpin:HOST:PORT, udpout:HOST:PORT or serial:DEVICE:BAUD",
            );
        }
    }
    checks!(k, "autopilot.", a;
        sysid: u(1, 255),
        compid: u(1, 255),
        autopilot_sysid: u(1, 255),
    );
    const MODES: [&str; 4] = ["MANUAL", "STABILIZE", "ALT_HOLD", "ACRO"];
    if !MODES.iter().any(|m| m.eq_ignore_ascii_case(&a.engage_mode)) {
        k.bad(
            "autopilot.engage_mode",
            &a.engage_mode,
            "MANUAL (the force mapping holds in MANUAL only; STABILIZE, ALT_HOLD, ACRO are accepted but add ArduSub's own loops)",
        );
    }
    checks!(k, "autopilot.", a;
        link_timeout_s: pos(60.0),
        heartbeat_period_s: pos(10.0),
        telemetry_rate_hz: pos(100.0),
        connect_timeout_s: pos(600.0),
        step_resend_s: pos(60.0),
        step_timeout_s: pos(3600.0),
        sitl_loss_share: f(0.0, 0.5),
        sitl_latency_s: f(0.0, 2.0),
        sitl_cut_at_s: f(0.0, 1e7),
        sitl_cut_for_s: f(0.0, 3600.0),
        sitl_leak_at_s: f(0.0, 1e7),
    );
    if !["hold", "surface"].contains(&a.abort_action.as_str()) {
        k.bad(
            "autopilot.abort_action",
            &a.abort_action,
            "hold (ALT_HOLD) or surface (SURFACE)",
        );
    }
    checks!(k, "autopilot.", a;
        min_battery_v: f(0.0, 60.0),
        min_battery_pct: f(0.0, 100.0),
        keep_out_m: f(0.0, 100.0),
    );
    for p in &a.sitl_params {
        let ok = p.split_once('=').is_some_and(|(n, v)| {
            !n.is_empty() && v.trim().parse::<f64>().is_ok_and(f64::is_finite)
        });
        if !ok {
            k.bad(
                "autopilot.sitl_params",
                p,
                "NAME=VALUE entries with a finite number, e.g. FS_PILOT_TIMEOUT=0.5",
            );
        }
    }
}

fn track(k: &mut Checker, t: &crate::TrackConfig) {
    checks!(k, "track.", t;
        centre_sigma_m: pos(10.0),
        distance_sigma_m: pos(10.0),
        process_noise_m_per_sqrt_s: f(0.0, 10.0),
        gate_chi2: f(1.0, 1000.0),
        reset_after_rejects: u(1, 1000),
        restart_offset_m: f(0.0, 100.0),
        lost_after_s: pos(3600.0),
    );
}

struct Checker {
    first: Option<ConfigError>,
}

impl Checker {
    fn f(&mut self, key: &str, v: f64, lo: f64, hi: f64) {
        if self.first.is_some() {
            return;
        }
        if !v.is_finite() || v < lo || v > hi {
            self.first = Some(ConfigError::OutOfRange {
                key: key.to_string(),
                value: format!("{v}"),
                allowed: format!("[{lo}, {hi}]"),
            });
        }
    }
    fn pos(&mut self, key: &str, v: f64, hi: f64) {
        if self.first.is_some() {
            return;
        }
        if !v.is_finite() || v <= 0.0 || v > hi {
            self.first = Some(ConfigError::OutOfRange {
                key: key.to_string(),
                value: format!("{v}"),
                allowed: format!("(0, {hi}]"),
            });
        }
    }
    fn bad(&mut self, key: &str, value: &str, allowed: &str) {
        if self.first.is_none() {
            self.first = Some(ConfigError::OutOfRange {
                key: key.to_string(),
                value: value.to_string(),
                allowed: allowed.to_string(),
            });
        }
    }
    fn u(&mut self, key: &str, v: impl Into<u64>, lo: u64, hi: u64) {
        if self.first.is_some() {
            return;
        }
        let v: u64 = v.into();
        if v < lo || v > hi {
            self.first = Some(ConfigError::OutOfRange {
                key: key.to_string(),
                value: format!("{v}"),
                allowed: format!("[{lo}, {hi}]"),
            });
        }
    }
    /// A density key: −1 (the level's value) or a value in [0, hi].
    fn level_or(&mut self, key: &str, v: f64, hi: f64) {
        if v != -1.0 {
            self.f(key, v, 0.0, hi);
        }
    }
    /// A range [lo, hi] with lo <= hi, both within [min, max].
    fn span(&mut self, key: &str, v: [f64; 2], min: f64, max: f64) {
        self.f(&format!("{key}[0]"), v[0], min, max);
        self.f(&format!("{key}[1]"), v[1], v[0], max);
    }
    /// Each element of a list within [lo, hi], keyed `key[i]`.
    fn elements(&mut self, key: &str, v: &[f64], lo: f64, hi: f64) {
        for (i, x) in v.iter().enumerate() {
            self.f(&format!("{key}[{i}]"), *x, lo, hi);
        }
    }
    fn pid(&mut self, key: &str, p: &PidConfig) {
        self.f(&format!("{key}.kp"), p.kp, 0.0, 1e4);
        self.f(&format!("{key}.ki"), p.ki, 0.0, 1e4);
        self.f(&format!("{key}.kd"), p.kd, 0.0, 1e4);
        self.pos(&format!("{key}.output_limit"), p.output_limit, 1e4);
    }
}

/// Validates every parameter; returns the first problem found (the
/// sections in file order, each section's keys in declaration order).
pub fn validate(c: &Config) -> Result<(), ConfigError> {
    let mut k = Checker { first: None };
    mission(&mut k, &c.mission);
    time(&mut k, &c.time);
    vehicle(&mut k, &c.vehicle);
    thrusters(&mut k, &c.thrusters);
    environment(&mut k, &c.environment);
    nav(&mut k, &c.nav);
    scene(&mut k, &c.scene);
    pen(&mut k, &c.pen);
    clutter(&mut k, &c.clutter);
    sonar(&mut k, &c.sonar);
    detector(&mut k, &c.detector);
    guidance(&mut k, &c.guidance);
    camera(&mut k, &c.camera);
    track(&mut k, &c.track);
    recording(&mut k, &c.recording);
    live(&mut k, &c.live);
    tether(&mut k, &c.tether);
    control(&mut k, &c.control);
    monitor(&mut k, &c.monitor);
    supervision(&mut k, &c.supervision);
    // The participants wait `tick_timeout_s` for their first tick, which
    // comes after plant's wait for an outside producer.
    let half = c.supervision.tick_timeout_s / 2.0;
    if c.sonar.external_wait_s > half {
        k.bad(
            "sonar.external_wait_s",
            &c.sonar.external_wait_s.to_string(),
            &format!("at most half of supervision.tick_timeout_s ({half} s)"),
        );
    }
    faults(&mut k, &c.faults);
    autopilot(&mut k, &c.autopilot);
    match k.first {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// `[recording]`.
fn recording(k: &mut Checker, r: &RecordingConfig) {
    checks!(k, "recording.", r;
        rotate_mb: f(0.0, 1e6),
        rotate_s: f(0.0, 1e7),
        max_total_mb: f(0.0, 1e9),
        series_memory_s: f(0.0, 1e9),
    );
}

/// `[mission]`.
fn mission(k: &mut Checker, mi: &MissionConfig) {
    k.pos("mission.max_duration_s", mi.max_duration_s, 86_400.0);
}

/// `[time]`: the loop periods, each a whole multiple of the lockstep barrier's.
fn time(k: &mut Checker, t: &TimeConfig) {
    checks!(k, "time.", t;
        plant_step_s: f(1e-4, 0.01),
        control_period_s: f(0.01, 1.0),
        guidance_period_s: f(0.01, 1.0),
        sonar_period_s: f(0.05, 10.0),
        nav_period_s: f(0.01, 1.0),
        detector_latency_s: f(0.0, 5.0),
    );
    // The lockstep barrier runs at the control period; every other period must
    // be a whole multiple of it and of the plant step.
    for (key, p, base) in [
        ("time.control_period_s", t.control_period_s, t.plant_step_s),
        (
            "time.guidance_period_s",
            t.guidance_period_s,
            t.control_period_s,
        ),
        ("time.sonar_period_s", t.sonar_period_s, t.control_period_s),
        ("time.nav_period_s", t.nav_period_s, t.control_period_s),
        (
            "time.detector_latency_s",
            t.detector_latency_s,
            t.control_period_s,
        ),
    ] {
        let ratio = p / base;
        if k.first.is_none() && (ratio - ratio.round()).abs() > 1e-6 {
            k.first = Some(ConfigError::OutOfRange {
                key: key.to_string(),
                value: format!("{p}"),
                allowed: format!("a whole multiple of {base} s"),
            });
        }
    }
}

/// `[vehicle]`: mass, inertia and the (non-positive) hydrodynamic derivatives.
fn vehicle(k: &mut Checker, v: &VehicleConfig) {
    checks!(k, "vehicle.", v;
        mass_kg: pos(1e4),
        inertia_z_kgm2: pos(1e4),
    );
    let derivatives = crate::named_fields!("vehicle.", v;
        x_udot_kg, y_vdot_kg, z_wdot_kg, n_rdot_kgm2,
        x_u_kgps, y_v_kgps, z_w_kgps, n_r_kgmps,
        x_uu_kgpm, y_vv_kgpm, z_ww_kgpm, n_rr_kgm);
    for (key, x) in derivatives {
        // SNAME hydrodynamic derivatives are non-positive.
        k.f(key, x, -1e4, 0.0);
    }
}

/// `[thrusters]`.
fn thrusters(k: &mut Checker, th: &ThrusterConfig) {
    checks!(k, "thrusters.", th;
        max_forward_n: pos(1e3),
        max_reverse_n: pos(1e3),
        max_rpm: pos(1e5),
        horizontal_arm_m[0]: pos(5.0),
        horizontal_arm_m[1]: pos(5.0),
        vertical_arm_m[0]: pos(5.0),
        vertical_arm_m[1]: pos(5.0),
        command_timeout_s: pos(60.0),
    );
}

/// `[environment]`: current and initial state.
fn environment(k: &mut Checker, e: &EnvironmentConfig) {
    checks!(k, "environment.", e;
        current_ned_mps[0]: f(-3.0, 3.0),
        current_ned_mps[1]: f(-3.0, 3.0),
    );
    k.elements(
        "environment.initial_position_ned_m",
        &e.initial_position_ned_m,
        -1e4,
        1e4,
    );
    checks!(k, "environment.", e;
        initial_yaw_deg: f(-360.0, 360.0),
    );
}

/// `[nav]`: navigation noise.
fn nav(k: &mut Checker, n: &NavConfig) {
    checks!(k, "nav.", n;
        position_noise_m: f(0.0, 10.0),
        yaw_noise_deg: f(0.0, 45.0),
        velocity_noise_mps: f(0.0, 1.0),
        position_drift_m_per_sqrt_s: f(0.0, 1.0),
        yaw_drift_deg_per_sqrt_s: f(0.0, 10.0),
    );
}

/// `[scene]`: the net cage.
fn scene(k: &mut Checker, s: &SceneConfig) {
    checks!(k, "scene.", s;
        cage_center_ned_m[0]: f(-1e4, 1e4),
        cage_center_ned_m[1]: f(-1e4, 1e4),
        map_error_ned_m[0]: f(-100.0, 100.0),
        map_error_ned_m[1]: f(-100.0, 100.0),
        map_post_rotation_deg: f(-180.0, 180.0),
        post_circle_diameter_m: f(1.0, 200.0),
    );
    // 0: a pen without posts (a commercial pen's net hangs from its collar).
    if s.post_count != 0 {
        k.u("scene.post_count", s.post_count, 3, 200);
    }
    checks!(k, "scene.", s;
        post_height_m: f(0.5, 100.0),
        post_diameter_m: f(0.01, 2.0),
        net_height_m: f(0.1, 100.0),
        net_equator_depth_m: f(0.0, 100.0),
        net_equator_radius_m: f(0.1, s.post_circle_diameter_m / 2.0),
        post_reflectivity: f(0.0, 1.0),
        net_reflectivity: f(0.0, 1.0),
        surface_reflectivity: f(0.0, 1.0),
        seabed_depth_m: f(0.0, 1e4),
        seabed_reflectivity: f(0.0, 1.0),
        net_transmission: f(0.0, 1.0),
    );
}

/// `[pen]`: the net as it is.
fn pen(k: &mut Checker, p: &PenConfig) {
    checks!(k, "pen.", p;
        wall_depth_m: pos(200.0),
        cone_depth_m: f(0.0, 200.0),
        mesh_size_m: f(0.0, 1.0),
        mesh_contrast: f(0.0, 1.0),
        fouling_share: f(0.0, 1.0),
        fouling_gain: f(1.0, 100.0),
        fouling_patch_m: pos(100.0),
        drift_m_per_mps2: f(0.0, 100.0),
        lift_per_mps2: f(0.0, 10.0),
        collar_pipe_diameter_m: f(0.0, 2.0),
        collar_offset_m: f(0.0, 10.0),
        collar_depth_m: f(-1.0, 2.0),
        collar_reflectivity: f(0.0, 1.0),
    );
    k.elements("pen.dim_azimuth_deg", &p.dim_azimuth_deg, -360.0, 360.0);
    k.elements("pen.dim_depth_m", &p.dim_depth_m, 0.0, 200.0);
    checks!(k, "pen.", p;
        dim_db: f(0.0, 60.0),
        hole_share: f(0.0, 1.0),
        hole_size_m: pos(50.0),
    );
}

/// `[clutter]`.
fn clutter(k: &mut Checker, c: &ClutterConfig) {
    checks!(k, "clutter.", c;
        fish_schools_per_1000m3: level_or(1000.0),
    );
    if c.fish_per_school != -1 {
        k.u(
            "clutter.fish_per_school",
            u64::try_from(c.fish_per_school).unwrap_or(u64::MAX),
            0,
            500,
        );
    }
    checks!(k, "clutter.", c;
        fish_outside_per_100m: level_or(1000.0),
        particles_per_m3: level_or(1000.0),
        bubbles_per_m3: level_or(1000.0),
        bubble_layer_m: level_or(20.0),
        tether_length_m: level_or(500.0),
        school_radius_m: pos(50.0),
        fish_length_m: span(0.05, 5.0),
        fish_reflectivity: span(0.0, 1.0),
        fish_speed_mps: span(0.0, 5.0),
        particle_range_m: pos(100.0),
        particle_amplitude: f(0.0, 10.0),
        bubble_amplitude: f(0.0, 10.0),
        tether_diameter_m: pos(0.5),
        tether_reflectivity: f(0.0, 1.0),
        tether_meander_m: f(0.0, 50.0),
    );
}

/// `[sonar]`: the simulator (the producer is typed, [`crate::SonarProducer`]).
fn sonar(k: &mut Checker, so: &SonarConfig) {
    checks!(k, "sonar.", so;
        frequency_hz: f(1e4, 1e7),
        horizontal_fov_deg: f(1.0, 170.0),
        vertical_fov_deg: f(0.1, 90.0),
        n_beams: u(2, shared_max_beams()),
        n_bins: u(2, shared_max_bins()),
        range_max_m: f(0.5, 200.0),
        bandwidth_hz: f(100.0, 1e7),
        sound_speed_mps: f(1300.0, 1700.0),
    );
    k.elements(
        "sonar.mount_position_body_m",
        &so.mount_position_body_m,
        -2.0,
        2.0,
    );
    checks!(k, "sonar.", so;
        rays_per_beam: u(1, 64),
        render_threads: u(1, 16),
    );
    if !matches!(so.display_law.as_str(), "log" | "linear") {
        k.bad(
            "sonar.display_law",
            &so.display_law,
            "\"log\" or \"linear\"",
        );
    }
    checks!(k, "sonar.", so;
        display_gamma: f(0.1, 10.0),
        pulse_tail_bins: f(0.0, 50.0),
        noise_corr_bins: f(0.0, 32.0),
        noise_corr_beams: f(0.0, 32.0),
        volume_reverb_level: f(0.0, 10.0),
        volume_reverb_patch_m: f(0.05, 100.0),
        volume_reverb_patchiness: f(0.0, 3.0),
        external_wait_s: f(0.0, 3600.0),
        oculus_status_port: u(1, 65535),
        oculus_gain_percent: f(0.0, 100.0),
        oculus_salinity_ppt: f(0.0, 50.0),
        oculus_timeout_s: f(0.05, 60.0),
        oculus_emu_restart_at_s: f(0.0, 1e6),
        oculus_emu_restart_for_s: f(0.0, 600.0),
        oculus_emu_fault_every: u(0, 1_000_000),
        oculus_emu_slow_s: f(0.0, 60.0),
        absorption_db_per_m: f(0.0, 10.0),
        noise_level: f(0.0, 10.0),
        gain_db: f(-100.0, 100.0),
        tvg_slope_db_per_m: f(-10.0, 10.0),
        dynamic_range_db: f(1.0, 200.0),
        beam_coupling: f(0.0, 1.0),
        pulse_sigma_bins: f(0.1, 20.0),
        surface_reverb_level: f(0.0, 10.0),
        vertical_sidelobe_level: f(0.0, 1.0),
    );
}

/// `[detector]`.
fn detector(k: &mut Checker, d: &DetectorConfig) {
    checks!(k, "detector.", d;
        post_max_elongation: f(0.0, 100.0),
        threshold_above_median_grey: f(0.0, 254.0),
    );
    k.u("detector.bilateral_d", d.bilateral_d.max(0) as u64, 1, 31);
    checks!(k, "detector.", d;
        bilateral_sigma_color: f(0.1, 1000.0),
        bilateral_sigma_space: f(0.1, 1000.0),
        threshold: u(1, 255),
        d_critical_m: f(0.0, 50.0),
        a_min_px: u(1, 100_000),
        d_max_px: f(1.0, 600.0),
        d_pole_tolerance_px: f(0.0, 300.0),
        mse_threshold_px2: pos(1e6),
        max_filter_rounds: u(1, 100),
        min_points: u(3, 100_000),
        min_blob_area_px: u(1, 100_000),
    );
    k.elements(
        "detector.distance_correction",
        &d.distance_correction,
        -10.0,
        10.0,
    );
    checks!(k, "detector.", d;
        max_center_jump_m: pos(1000.0),
        blank_share: f(0.0, 1.0),
        saturated_share: f(0.0, 1.0),
        max_white_share: f(0.0, 1.0),
        evidence_band_m: pos(5.0),
        min_support_deg: f(0.0, 360.0),
        min_contrast_grey: f(0.0, 255.0),
        model_band_m: f(0.0, 10.0),
        pole_adjust_max_m: f(0.0, 10.0),
        pole_gate_m: f(0.0, 10.0),
        min_visible_share: f(0.0, 1.0),
        lattice_search_m: f(0.0, 2.0),
        reacquire_after_invalid: u(1, 1000),
        acquire_cell_m: f(0.02, 1.0),
        acquire_min_returns: f(0.0, 100.0),
        track_min_returns: f(0.0, 100.0),
        confirm_pings: u(1, 100),
        confirm_gate_m: f(0.01, 100.0),
        tukey_c_m: f(0.01, 5.0),
        threshold_false_alarm: f(0.0, 0.2),
        threshold_floor_above_median_grey: f(0.0, 255.0),
        threshold_range_rings: u(1, 32),
        threshold_level_quantile: f(0.01, 0.999),
        confirm_strong_returns: f(0.0, 1000.0),
        threads: u(1, 16),
        reacquire_gate_m: f(0.0, 100.0),
        map_gate_m: f(0.0, 1000.0),
        local_return_z: f(0.0, 100.0),
        beam_width_deg: f(0.0, 30.0),
        reacquire_confirm_pings: u(1, 100),
        acquire_check_every: u(0, 100_000),
        acquire_candidates: u(1, 16),
        check_candidates: u(1, 16),
        distance_correction_per_m: f(-1.0, 1.0),
        wall_band_m: f(0.01, 2.0),
        wall_ransac_iterations: u(1, 100_000),
        wall_min_span_deg: f(0.0, 180.0),
        wall_min_fill: f(0.0, 1.0),
        wall_min_length_m: f(0.0, 100.0),
        wall_oblique_length_m: f(0.0, 1000.0),
        wall_track_support_share: f(0.0, 1.0),
        wall_gate_m: f(0.01, 100.0),
        wall_gate_deg: f(0.1, 180.0),
        max_fit_points: u(3, 1_000_000),
    );
}

/// `[camera]`.
fn camera(k: &mut Checker, c: &CameraConfig) {
    checks!(k, "camera.", c;
        horizontal_fov_deg: f(1.0, 180.0),
        vertical_fov_deg: f(1.0, 180.0),
        max_range_m: f(0.1, 100.0),
        max_incidence_deg: f(1.0, 89.0),
        depth_overlap: f(0.0, 0.9),
        coverage_azimuth_cell_deg: f(0.1, 45.0),
        coverage_depth_cell_m: f(0.05, 5.0),
    );
}

/// `[guidance]`.
fn guidance(k: &mut Checker, g: &GuidanceConfig) {
    if !matches!(g.operator_abort.as_str(), "hold" | "surface") {
        k.bad(
            "guidance.operator_abort",
            &g.operator_abort,
            "hold or surface",
        );
    }
    if !matches!(g.on_plan_done.as_str(), "stay" | "return") {
        k.bad("guidance.on_plan_done", &g.on_plan_done, "stay or return");
    }
    checks!(k, "guidance.", g;
        desired_distance_m: f(1.0, 12.0),
        nominal_sway_mps: f(-1.0, 1.0),
        return_bearing_tol_deg: f(0.1, 30.0),
    );
    if k.first.is_none() && g.depths_m.is_empty() {
        k.first = Some(ConfigError::OutOfRange {
            key: "guidance.depths_m".into(),
            value: "[]".into(),
            allowed: "at least one depth".into(),
        });
    }
    k.elements("guidance.depths_m", &g.depths_m, 0.2, 100.0);
    if !g.depth_plan_m.is_empty() {
        let ok = matches!(g.depth_plan_m[..], [a, b] if a <= b);
        if k.first.is_none() && !ok {
            k.first = Some(ConfigError::OutOfRange {
                key: "guidance.depth_plan_m".into(),
                value: format!("{:?}", g.depth_plan_m),
                allowed: "[] or [from, to] with from <= to".into(),
            });
        }
        k.elements("guidance.depth_plan_m", &g.depth_plan_m, 0.2, 100.0);
    }
    checks!(k, "guidance.", g;
        distance_kp: f(0.0, 10.0),
        distance_ki: f(0.0, 10.0),
        surge_ref_max_mps: pos(2.0),
        bump_c_d: f(0.0, 1e3),
        bump_c_psi: f(0.0, 1e3),
        condition_distance_tol_m: pos(5.0),
        condition_yaw_tol_deg: pos(90.0),
        align_tol_deg: pos(90.0),
        depth_tol_m: pos(5.0),
        sway_accel_limit_mps2: f(0.0, 10.0),
        approach_speed_max_mps: f(0.0, 2.0),
        approach_gain_per_s: f(0.01, 5.0),
        approach_brake_mps2: f(0.001, 2.0),
        distance_anti_windup_ka: f(0.0, 1e4),
        surge_accel_limit_mps2: f(0.0, 10.0),
        stale_measurement_periods: f(1.0, 100.0),
        recovery_after_s: f(0.0, 3600.0),
        recovery_coast_m: f(0.0, 100.0),
        recovery_sweep_deg: f(0.0, 90.0),
        recovery_sweep_s: f(1.0, 600.0),
        recovery_backoff_m: f(0.0, 20.0),
        recovery_backoff_mps: f(0.01, 1.0),
        post_clearance_m: f(0.0, 20.0),
        clearance_gain_per_s: pos(100.0),
        clearance_speed_max_mps: pos(5.0),
    );
}

/// `[control]` and `[control.current_observer]`.
fn control(k: &mut Checker, ct: &ControlConfig) {
    k.pid("control.surge", &ct.surge);
    k.pid("control.sway", &ct.sway);
    k.pid("control.yaw", &ct.yaw);
    k.pid("control.depth", &ct.depth);
    checks!(k, "control.", ct;
        anti_windup_ka: f(0.0, 1e4),
        references_timeout_s: f(0.05, 60.0),
    );

    let co = &ct.current_observer;
    checks!(k, "control.current_observer.", co;
        velocity_gain_per_s: f(0.01, 100.0),
        current_gain_per_s: f(0.0, 100.0),
        max_current_mps: f(0.0, 5.0),
    );
}

/// `[monitor]`.
fn monitor(k: &mut Checker, m: &MonitorConfig) {
    checks!(k, "monitor.", m;
        deadline_fraction: f(0.01, 10.0),
        min_rate_ratio: f(0.0, 100.0),
        health_period_s: f(0.1, 60.0),
    );
}

/// `[supervision]`.
fn supervision(k: &mut Checker, sv: &SupervisionConfig) {
    checks!(k, "supervision.", sv;
        max_restarts: u(0, 100),
        tick_timeout_s: f(0.1, 600.0),
        restart_delay_s: f(0.0, 60.0),
    );
}

/// The longest a fault window may start after the run's start or last, s.
const DAY_S: f64 = 86_400.0;

/// `[faults]`: topic, sensor and process faults.
fn faults(k: &mut Checker, f: &FaultsConfig) {
    for (i, d) in f.drop.iter().enumerate() {
        let key = format!("faults.drop[{i}]");
        if !crate::FAULT_TOPICS.iter().any(|(n, _)| *n == d.topic) {
            k.bad(
                &format!("{key}.topic"),
                &format!("\"{}\"", d.topic),
                "one of frames, measurements, references, forces, nav",
            );
        }
        k.f(&format!("{key}.start_s"), d.start_s, 0.0, DAY_S);
        k.f(&format!("{key}.duration_s"), d.duration_s, 0.0, DAY_S);
    }
    for (i, d) in f.corrupt.iter().enumerate() {
        if d.topic != "frames" {
            k.bad(
                &format!("faults.corrupt[{i}].topic"),
                &format!("\"{}\"", d.topic),
                "frames (the only topic with a corruption model)",
            );
        }
        k.f(&format!("faults.corrupt[{i}].at_s"), d.at_s, 0.0, DAY_S);
    }
    for (i, w) in f.sensor.iter().enumerate() {
        let key = format!("faults.sensor[{i}]");
        k.f(&format!("{key}.start_s"), w.start_s, 0.0, DAY_S);
        k.pos(&format!("{key}.duration_s"), w.duration_s, DAY_S);
    }
    for (i, w) in f.slow.iter().enumerate() {
        let key = format!("faults.slow[{i}]");
        if !crate::FAULT_PROCESSES.contains(&w.process.as_str()) {
            k.bad(
                &format!("{key}.process"),
                &format!("\"{}\"", w.process),
                "one of plant, sonar, detector, guidance, control",
            );
        }
        k.f(&format!("{key}.start_s"), w.start_s, 0.0, DAY_S);
        k.pos(&format!("{key}.duration_s"), w.duration_s, DAY_S);
    }
    checks!(k, "faults.", f;
        slow_extra_exec_s: f(0.0, 10.0),
        sensor_random_share: f(0.0, 1.0),
        saturate_gain_db: pos(200.0),
        beams_block_width: u(1, shared_max_beams()),
        beams_block_count: u(1, 64),
        interference_arcs: u(0, 64),
        interference_streaks: u(0, 64),
    );
}

const fn shared_max_beams() -> u64 {
    512
}
const fn shared_max_bins() -> u64 {
    598
}
