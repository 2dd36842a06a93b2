//! Range checks of every numeric parameter. Each error names the dotted key,
//! the value and the allowed range.

use crate::{
    CameraConfig, ClutterConfig, Config, ConfigError, ControlConfig, DetectorConfig,
    EnvironmentConfig, FaultsConfig, GuidanceConfig, MissionConfig, MonitorConfig, NavConfig,
    PenConfig, PidConfig, SceneConfig, SonarConfig, SupervisionConfig, ThrusterConfig, TimeConfig,
    VehicleConfig,
};

fn live(k: &mut Checker, l: &crate::LiveConfig) {
    if !l.bind.is_empty() && l.bind.parse::<std::net::SocketAddr>().is_err() {
        k.bad(
            "live.bind",
            &l.bind,
            "ADDR:PORT with a numeric address, e.g. 127.0.0.1:8765 or 0.0.0.0:8765 (empty = off)",
        );
    }
    k.pos("live.max_frame_hz", l.max_frame_hz, 100.0);
    k.pos("live.max_channel_hz", l.max_channel_hz, 1000.0);
    k.u("live.client_queue", l.client_queue, 1, 100_000);
    k.u("live.max_clients", l.max_clients, 1, 64);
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
    k.u("autopilot.sysid", a.sysid, 1, 255);
    k.u("autopilot.compid", a.compid, 1, 255);
    k.u("autopilot.autopilot_sysid", a.autopilot_sysid, 1, 255);
    const MODES: [&str; 4] = ["MANUAL", "STABILIZE", "ALT_HOLD", "ACRO"];
    if !MODES.iter().any(|m| m.eq_ignore_ascii_case(&a.engage_mode)) {
        k.bad(
            "autopilot.engage_mode",
            &a.engage_mode,
            "MANUAL (the force mapping holds in MANUAL only; STABILIZE, ALT_HOLD, ACRO are accepted but add ArduSub's own loops)",
        );
    }
    k.pos("autopilot.link_timeout_s", a.link_timeout_s, 60.0);
    k.pos("autopilot.heartbeat_period_s", a.heartbeat_period_s, 10.0);
    k.pos("autopilot.telemetry_rate_hz", a.telemetry_rate_hz, 100.0);
    k.pos("autopilot.connect_timeout_s", a.connect_timeout_s, 600.0);
    k.pos("autopilot.step_resend_s", a.step_resend_s, 60.0);
    k.pos("autopilot.step_timeout_s", a.step_timeout_s, 3600.0);
    k.f("autopilot.sitl_loss_share", a.sitl_loss_share, 0.0, 0.5);
    k.f("autopilot.sitl_latency_s", a.sitl_latency_s, 0.0, 2.0);
    k.f("autopilot.sitl_cut_at_s", a.sitl_cut_at_s, 0.0, 1e7);
    k.f("autopilot.sitl_cut_for_s", a.sitl_cut_for_s, 0.0, 3600.0);
    k.f("autopilot.sitl_leak_at_s", a.sitl_leak_at_s, 0.0, 1e7);
    if !["hold", "surface"].contains(&a.abort_action.as_str()) {
        k.bad(
            "autopilot.abort_action",
            &a.abort_action,
            "hold (ALT_HOLD) or surface (SURFACE)",
        );
    }
    k.f("autopilot.min_battery_v", a.min_battery_v, 0.0, 60.0);
    k.f("autopilot.min_battery_pct", a.min_battery_pct, 0.0, 100.0);
    k.f("autopilot.keep_out_m", a.keep_out_m, 0.0, 100.0);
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
    k.pos("track.centre_sigma_m", t.centre_sigma_m, 10.0);
    k.pos("track.distance_sigma_m", t.distance_sigma_m, 10.0);
    k.f(
        "track.process_noise_m_per_sqrt_s",
        t.process_noise_m_per_sqrt_s,
        0.0,
        10.0,
    );
    k.f("track.gate_chi2", t.gate_chi2, 1.0, 1000.0);
    k.u("track.reset_after_rejects", t.reset_after_rejects, 1, 1000);
    k.f("track.restart_offset_m", t.restart_offset_m, 0.0, 100.0);
    k.pos("track.lost_after_s", t.lost_after_s, 3600.0);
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
    k.f("recording.rotate_mb", c.recording.rotate_mb, 0.0, 1e6);
    k.f("recording.rotate_s", c.recording.rotate_s, 0.0, 1e7);
    k.f("recording.max_total_mb", c.recording.max_total_mb, 0.0, 1e9);
    k.f(
        "recording.series_memory_s",
        c.recording.series_memory_s,
        0.0,
        1e9,
    );
    live(&mut k, &c.live);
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

/// `[mission]`.
fn mission(k: &mut Checker, mi: &MissionConfig) {
    k.pos("mission.max_duration_s", mi.max_duration_s, 86_400.0);
}

/// `[time]`: the loop periods, each a whole multiple of the lockstep barrier's.
fn time(k: &mut Checker, t: &TimeConfig) {
    k.f("time.plant_step_s", t.plant_step_s, 1e-4, 0.01);
    k.f("time.control_period_s", t.control_period_s, 0.01, 1.0);
    k.f("time.guidance_period_s", t.guidance_period_s, 0.01, 1.0);
    k.f("time.sonar_period_s", t.sonar_period_s, 0.05, 10.0);
    k.f("time.nav_period_s", t.nav_period_s, 0.01, 1.0);
    k.f("time.detector_latency_s", t.detector_latency_s, 0.0, 5.0);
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
    k.pos("vehicle.mass_kg", v.mass_kg, 1e4);
    k.pos("vehicle.inertia_z_kgm2", v.inertia_z_kgm2, 1e4);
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
    k.pos("thrusters.max_forward_n", th.max_forward_n, 1e3);
    k.pos("thrusters.max_reverse_n", th.max_reverse_n, 1e3);
    k.pos("thrusters.max_rpm", th.max_rpm, 1e5);
    k.pos("thrusters.horizontal_arm_m[0]", th.horizontal_arm_m[0], 5.0);
    k.pos("thrusters.horizontal_arm_m[1]", th.horizontal_arm_m[1], 5.0);
    k.pos("thrusters.vertical_arm_m[0]", th.vertical_arm_m[0], 5.0);
    k.pos("thrusters.vertical_arm_m[1]", th.vertical_arm_m[1], 5.0);
    k.pos("thrusters.command_timeout_s", th.command_timeout_s, 60.0);
}

/// `[environment]`: current and initial state.
fn environment(k: &mut Checker, e: &EnvironmentConfig) {
    k.f(
        "environment.current_ned_mps[0]",
        e.current_ned_mps[0],
        -3.0,
        3.0,
    );
    k.f(
        "environment.current_ned_mps[1]",
        e.current_ned_mps[1],
        -3.0,
        3.0,
    );
    for (i, p) in e.initial_position_ned_m.iter().enumerate() {
        k.f(
            &format!("environment.initial_position_ned_m[{i}]"),
            *p,
            -1e4,
            1e4,
        );
    }
    k.f(
        "environment.initial_yaw_deg",
        e.initial_yaw_deg,
        -360.0,
        360.0,
    );
}

/// `[nav]`: navigation noise.
fn nav(k: &mut Checker, n: &NavConfig) {
    k.f("nav.position_noise_m", n.position_noise_m, 0.0, 10.0);
    k.f("nav.yaw_noise_deg", n.yaw_noise_deg, 0.0, 45.0);
    k.f("nav.velocity_noise_mps", n.velocity_noise_mps, 0.0, 1.0);
    k.f(
        "nav.position_drift_m_per_sqrt_s",
        n.position_drift_m_per_sqrt_s,
        0.0,
        1.0,
    );
    k.f(
        "nav.yaw_drift_deg_per_sqrt_s",
        n.yaw_drift_deg_per_sqrt_s,
        0.0,
        10.0,
    );
}

/// `[scene]`: the net cage.
fn scene(k: &mut Checker, s: &SceneConfig) {
    k.f(
        "scene.cage_center_ned_m[0]",
        s.cage_center_ned_m[0],
        -1e4,
        1e4,
    );
    k.f(
        "scene.cage_center_ned_m[1]",
        s.cage_center_ned_m[1],
        -1e4,
        1e4,
    );
    k.f(
        "scene.map_error_ned_m[0]",
        s.map_error_ned_m[0],
        -100.0,
        100.0,
    );
    k.f(
        "scene.map_error_ned_m[1]",
        s.map_error_ned_m[1],
        -100.0,
        100.0,
    );
    k.f(
        "scene.map_post_rotation_deg",
        s.map_post_rotation_deg,
        -180.0,
        180.0,
    );
    k.f(
        "scene.post_circle_diameter_m",
        s.post_circle_diameter_m,
        1.0,
        200.0,
    );
    // 0: a pen without posts (a commercial pen's net hangs from its collar).
    if s.post_count != 0 {
        k.u("scene.post_count", s.post_count, 3, 200);
    }
    k.f("scene.post_height_m", s.post_height_m, 0.5, 100.0);
    k.f("scene.post_diameter_m", s.post_diameter_m, 0.01, 2.0);
    k.f("scene.net_height_m", s.net_height_m, 0.1, 100.0);
    k.f(
        "scene.net_equator_depth_m",
        s.net_equator_depth_m,
        0.0,
        100.0,
    );
    k.f(
        "scene.net_equator_radius_m",
        s.net_equator_radius_m,
        0.1,
        s.post_circle_diameter_m / 2.0,
    );
    k.f("scene.post_reflectivity", s.post_reflectivity, 0.0, 1.0);
    k.f("scene.net_reflectivity", s.net_reflectivity, 0.0, 1.0);
    k.f(
        "scene.surface_reflectivity",
        s.surface_reflectivity,
        0.0,
        1.0,
    );
    k.f("scene.seabed_depth_m", s.seabed_depth_m, 0.0, 1e4);
    k.f("scene.seabed_reflectivity", s.seabed_reflectivity, 0.0, 1.0);
    k.f("scene.net_transmission", s.net_transmission, 0.0, 1.0);
}

/// `[pen]`: the net as it is.
fn pen(k: &mut Checker, p: &PenConfig) {
    k.pos("pen.wall_depth_m", p.wall_depth_m, 200.0);
    k.f("pen.cone_depth_m", p.cone_depth_m, 0.0, 200.0);
    k.f("pen.mesh_size_m", p.mesh_size_m, 0.0, 1.0);
    k.f("pen.mesh_contrast", p.mesh_contrast, 0.0, 1.0);
    k.f("pen.fouling_share", p.fouling_share, 0.0, 1.0);
    k.f("pen.fouling_gain", p.fouling_gain, 1.0, 100.0);
    k.pos("pen.fouling_patch_m", p.fouling_patch_m, 100.0);
    k.f("pen.drift_m_per_mps2", p.drift_m_per_mps2, 0.0, 100.0);
    k.f("pen.lift_per_mps2", p.lift_per_mps2, 0.0, 10.0);
    k.f(
        "pen.collar_pipe_diameter_m",
        p.collar_pipe_diameter_m,
        0.0,
        2.0,
    );
    k.f("pen.collar_offset_m", p.collar_offset_m, 0.0, 10.0);
    k.f("pen.collar_depth_m", p.collar_depth_m, -1.0, 2.0);
    k.f("pen.collar_reflectivity", p.collar_reflectivity, 0.0, 1.0);
    for (i, a) in p.dim_azimuth_deg.iter().enumerate() {
        k.f(&format!("pen.dim_azimuth_deg[{i}]"), *a, -360.0, 360.0);
    }
    for (i, z) in p.dim_depth_m.iter().enumerate() {
        k.f(&format!("pen.dim_depth_m[{i}]"), *z, 0.0, 200.0);
    }
    k.f("pen.dim_db", p.dim_db, 0.0, 60.0);
    k.f("pen.hole_share", p.hole_share, 0.0, 1.0);
    k.pos("pen.hole_size_m", p.hole_size_m, 50.0);
}

/// A density key: −1 (the level's value) or a value in [0, hi].
fn level_or(k: &mut Checker, key: &str, v: f64, hi: f64) {
    if v != -1.0 {
        k.f(key, v, 0.0, hi);
    }
}

/// A range [lo, hi] with lo <= hi, both within [min, max].
fn span(k: &mut Checker, key: &str, v: [f64; 2], min: f64, max: f64) {
    k.f(&format!("{key}[0]"), v[0], min, max);
    k.f(&format!("{key}[1]"), v[1], v[0], max);
}

/// `[clutter]`.
fn clutter(k: &mut Checker, c: &ClutterConfig) {
    level_or(
        k,
        "clutter.fish_schools_per_1000m3",
        c.fish_schools_per_1000m3,
        1000.0,
    );
    if c.fish_per_school != -1 {
        k.u(
            "clutter.fish_per_school",
            u64::try_from(c.fish_per_school).unwrap_or(u64::MAX),
            0,
            500,
        );
    }
    level_or(
        k,
        "clutter.fish_outside_per_100m",
        c.fish_outside_per_100m,
        1000.0,
    );
    level_or(k, "clutter.particles_per_m3", c.particles_per_m3, 1000.0);
    level_or(k, "clutter.bubbles_per_m3", c.bubbles_per_m3, 1000.0);
    level_or(k, "clutter.bubble_layer_m", c.bubble_layer_m, 20.0);
    level_or(k, "clutter.tether_length_m", c.tether_length_m, 500.0);
    k.pos("clutter.school_radius_m", c.school_radius_m, 50.0);
    span(k, "clutter.fish_length_m", c.fish_length_m, 0.05, 5.0);
    span(
        k,
        "clutter.fish_reflectivity",
        c.fish_reflectivity,
        0.0,
        1.0,
    );
    span(k, "clutter.fish_speed_mps", c.fish_speed_mps, 0.0, 5.0);
    k.pos("clutter.particle_range_m", c.particle_range_m, 100.0);
    k.f(
        "clutter.particle_amplitude",
        c.particle_amplitude,
        0.0,
        10.0,
    );
    k.f("clutter.bubble_amplitude", c.bubble_amplitude, 0.0, 10.0);
    k.pos("clutter.tether_diameter_m", c.tether_diameter_m, 0.5);
    k.f(
        "clutter.tether_reflectivity",
        c.tether_reflectivity,
        0.0,
        1.0,
    );
    k.f("clutter.tether_meander_m", c.tether_meander_m, 0.0, 50.0);
}

/// `[sonar]`: the simulator (the producer is typed, [`crate::SonarProducer`]).
fn sonar(k: &mut Checker, so: &SonarConfig) {
    k.f("sonar.frequency_hz", so.frequency_hz, 1e4, 1e7);
    k.f(
        "sonar.horizontal_fov_deg",
        so.horizontal_fov_deg,
        1.0,
        170.0,
    );
    k.f("sonar.vertical_fov_deg", so.vertical_fov_deg, 0.1, 90.0);
    k.u("sonar.n_beams", so.n_beams, 2, shared_max_beams());
    k.u("sonar.n_bins", so.n_bins, 2, shared_max_bins());
    k.f("sonar.range_max_m", so.range_max_m, 0.5, 200.0);
    k.f("sonar.bandwidth_hz", so.bandwidth_hz, 100.0, 1e7);
    k.f("sonar.sound_speed_mps", so.sound_speed_mps, 1300.0, 1700.0);
    for (i, p) in so.mount_position_body_m.iter().enumerate() {
        k.f(&format!("sonar.mount_position_body_m[{i}]"), *p, -2.0, 2.0);
    }
    k.u("sonar.rays_per_beam", so.rays_per_beam, 1, 64);
    k.u("sonar.render_threads", so.render_threads, 1, 16);
    if !matches!(so.display_law.as_str(), "log" | "linear") {
        k.bad(
            "sonar.display_law",
            &so.display_law,
            "\"log\" or \"linear\"",
        );
    }
    k.f("sonar.display_gamma", so.display_gamma, 0.1, 10.0);
    k.f("sonar.pulse_tail_bins", so.pulse_tail_bins, 0.0, 50.0);
    k.f("sonar.noise_corr_bins", so.noise_corr_bins, 0.0, 32.0);
    k.f("sonar.noise_corr_beams", so.noise_corr_beams, 0.0, 32.0);
    k.f(
        "sonar.volume_reverb_level",
        so.volume_reverb_level,
        0.0,
        10.0,
    );
    k.f(
        "sonar.volume_reverb_patch_m",
        so.volume_reverb_patch_m,
        0.05,
        100.0,
    );
    k.f(
        "sonar.volume_reverb_patchiness",
        so.volume_reverb_patchiness,
        0.0,
        3.0,
    );
    k.f("sonar.external_wait_s", so.external_wait_s, 0.0, 3600.0);
    k.u("sonar.oculus_status_port", so.oculus_status_port, 1, 65535);
    k.f(
        "sonar.oculus_gain_percent",
        so.oculus_gain_percent,
        0.0,
        100.0,
    );
    k.f(
        "sonar.oculus_salinity_ppt",
        so.oculus_salinity_ppt,
        0.0,
        50.0,
    );
    k.f("sonar.oculus_timeout_s", so.oculus_timeout_s, 0.05, 60.0);
    k.f(
        "sonar.oculus_emu_restart_at_s",
        so.oculus_emu_restart_at_s,
        0.0,
        1e6,
    );
    k.f(
        "sonar.oculus_emu_restart_for_s",
        so.oculus_emu_restart_for_s,
        0.0,
        600.0,
    );
    k.u(
        "sonar.oculus_emu_fault_every",
        so.oculus_emu_fault_every,
        0,
        1_000_000,
    );
    k.f("sonar.oculus_emu_slow_s", so.oculus_emu_slow_s, 0.0, 60.0);
    k.f(
        "sonar.absorption_db_per_m",
        so.absorption_db_per_m,
        0.0,
        10.0,
    );
    k.f("sonar.noise_level", so.noise_level, 0.0, 10.0);
    k.f("sonar.gain_db", so.gain_db, -100.0, 100.0);
    k.f(
        "sonar.tvg_slope_db_per_m",
        so.tvg_slope_db_per_m,
        -10.0,
        10.0,
    );
    k.f("sonar.dynamic_range_db", so.dynamic_range_db, 1.0, 200.0);
    k.f("sonar.beam_coupling", so.beam_coupling, 0.0, 1.0);
    k.f("sonar.pulse_sigma_bins", so.pulse_sigma_bins, 0.1, 20.0);
    k.f(
        "sonar.surface_reverb_level",
        so.surface_reverb_level,
        0.0,
        10.0,
    );
    k.f(
        "sonar.vertical_sidelobe_level",
        so.vertical_sidelobe_level,
        0.0,
        1.0,
    );
}

/// `[detector]`.
fn detector(k: &mut Checker, d: &DetectorConfig) {
    k.f(
        "detector.post_max_elongation",
        d.post_max_elongation,
        0.0,
        100.0,
    );
    k.f(
        "detector.threshold_above_median_grey",
        d.threshold_above_median_grey,
        0.0,
        254.0,
    );
    k.u("detector.bilateral_d", d.bilateral_d.max(0) as u64, 1, 31);
    k.f(
        "detector.bilateral_sigma_color",
        d.bilateral_sigma_color,
        0.1,
        1000.0,
    );
    k.f(
        "detector.bilateral_sigma_space",
        d.bilateral_sigma_space,
        0.1,
        1000.0,
    );
    k.u("detector.threshold", d.threshold, 1, 255);
    k.f("detector.d_critical_m", d.d_critical_m, 0.0, 50.0);
    k.u("detector.a_min_px", d.a_min_px, 1, 100_000);
    k.f("detector.d_max_px", d.d_max_px, 1.0, 600.0);
    k.f(
        "detector.d_pole_tolerance_px",
        d.d_pole_tolerance_px,
        0.0,
        300.0,
    );
    k.pos("detector.mse_threshold_px2", d.mse_threshold_px2, 1e6);
    k.u("detector.max_filter_rounds", d.max_filter_rounds, 1, 100);
    k.u("detector.min_points", d.min_points, 3, 100_000);
    k.u("detector.min_blob_area_px", d.min_blob_area_px, 1, 100_000);
    for (i, x) in d.distance_correction.iter().enumerate() {
        k.f(
            &format!("detector.distance_correction[{i}]"),
            *x,
            -10.0,
            10.0,
        );
    }
    k.pos("detector.max_center_jump_m", d.max_center_jump_m, 1000.0);
    k.f("detector.blank_share", d.blank_share, 0.0, 1.0);
    k.f("detector.saturated_share", d.saturated_share, 0.0, 1.0);
    k.f("detector.max_white_share", d.max_white_share, 0.0, 1.0);
    k.pos("detector.evidence_band_m", d.evidence_band_m, 5.0);
    k.f("detector.min_support_deg", d.min_support_deg, 0.0, 360.0);
    k.f(
        "detector.min_contrast_grey",
        d.min_contrast_grey,
        0.0,
        255.0,
    );
    k.f("detector.model_band_m", d.model_band_m, 0.0, 10.0);
    k.f("detector.pole_adjust_max_m", d.pole_adjust_max_m, 0.0, 10.0);
    k.f("detector.pole_gate_m", d.pole_gate_m, 0.0, 10.0);
    k.f("detector.min_visible_share", d.min_visible_share, 0.0, 1.0);
    k.f("detector.lattice_search_m", d.lattice_search_m, 0.0, 2.0);
    k.u(
        "detector.reacquire_after_invalid",
        d.reacquire_after_invalid,
        1,
        1000,
    );
    k.f("detector.acquire_cell_m", d.acquire_cell_m, 0.02, 1.0);
    k.f(
        "detector.acquire_min_returns",
        d.acquire_min_returns,
        0.0,
        100.0,
    );
    k.f(
        "detector.track_min_returns",
        d.track_min_returns,
        0.0,
        100.0,
    );
    k.u("detector.confirm_pings", d.confirm_pings, 1, 100);
    k.f("detector.confirm_gate_m", d.confirm_gate_m, 0.01, 100.0);
    k.f("detector.tukey_c_m", d.tukey_c_m, 0.01, 5.0);
    k.f(
        "detector.threshold_false_alarm",
        d.threshold_false_alarm,
        0.0,
        0.2,
    );
    k.f(
        "detector.threshold_floor_above_median_grey",
        d.threshold_floor_above_median_grey,
        0.0,
        255.0,
    );
    k.u(
        "detector.threshold_range_rings",
        d.threshold_range_rings,
        1,
        32,
    );
    k.f(
        "detector.threshold_level_quantile",
        d.threshold_level_quantile,
        0.01,
        0.999,
    );
    k.f(
        "detector.confirm_strong_returns",
        d.confirm_strong_returns,
        0.0,
        1000.0,
    );
    k.u("detector.threads", d.threads, 1, 16);
    k.f("detector.reacquire_gate_m", d.reacquire_gate_m, 0.0, 100.0);
    k.f("detector.map_gate_m", d.map_gate_m, 0.0, 1000.0);
    k.f("detector.local_return_z", d.local_return_z, 0.0, 100.0);
    k.u(
        "detector.reacquire_confirm_pings",
        d.reacquire_confirm_pings,
        1,
        100,
    );
    k.u(
        "detector.acquire_check_every",
        d.acquire_check_every,
        0,
        100_000,
    );
    k.u("detector.acquire_candidates", d.acquire_candidates, 1, 16);
    k.u("detector.check_candidates", d.check_candidates, 1, 16);
    k.f(
        "detector.distance_correction_per_m",
        d.distance_correction_per_m,
        -1.0,
        1.0,
    );
    k.f("detector.wall_band_m", d.wall_band_m, 0.01, 2.0);
    k.u(
        "detector.wall_ransac_iterations",
        d.wall_ransac_iterations,
        1,
        100_000,
    );
    k.f(
        "detector.wall_min_span_deg",
        d.wall_min_span_deg,
        0.0,
        180.0,
    );
    k.f("detector.wall_min_fill", d.wall_min_fill, 0.0, 1.0);
    k.f(
        "detector.wall_min_length_m",
        d.wall_min_length_m,
        0.0,
        100.0,
    );
    k.f(
        "detector.wall_oblique_length_m",
        d.wall_oblique_length_m,
        0.0,
        1000.0,
    );
    k.f("detector.wall_gate_m", d.wall_gate_m, 0.01, 100.0);
    k.f("detector.wall_gate_deg", d.wall_gate_deg, 0.1, 180.0);
    k.u("detector.max_fit_points", d.max_fit_points, 3, 1_000_000);
}

/// `[camera]`.
fn camera(k: &mut Checker, c: &CameraConfig) {
    k.f(
        "camera.horizontal_fov_deg",
        c.horizontal_fov_deg,
        1.0,
        180.0,
    );
    k.f("camera.vertical_fov_deg", c.vertical_fov_deg, 1.0, 180.0);
    k.f("camera.max_range_m", c.max_range_m, 0.1, 100.0);
    k.f("camera.max_incidence_deg", c.max_incidence_deg, 1.0, 89.0);
    k.f("camera.depth_overlap", c.depth_overlap, 0.0, 0.9);
    k.f(
        "camera.coverage_azimuth_cell_deg",
        c.coverage_azimuth_cell_deg,
        0.1,
        45.0,
    );
    k.f(
        "camera.coverage_depth_cell_m",
        c.coverage_depth_cell_m,
        0.05,
        5.0,
    );
}

/// `[guidance]`.
fn guidance(k: &mut Checker, g: &GuidanceConfig) {
    k.f(
        "guidance.desired_distance_m",
        g.desired_distance_m,
        1.0,
        12.0,
    );
    k.f("guidance.nominal_sway_mps", g.nominal_sway_mps, -1.0, 1.0);
    if k.first.is_none() && g.depths_m.is_empty() {
        k.first = Some(ConfigError::OutOfRange {
            key: "guidance.depths_m".into(),
            value: "[]".into(),
            allowed: "at least one depth".into(),
        });
    }
    for (i, z) in g.depths_m.iter().enumerate() {
        k.f(&format!("guidance.depths_m[{i}]"), *z, 0.2, 100.0);
    }
    if !g.depth_plan_m.is_empty() {
        let ok = matches!(g.depth_plan_m[..], [a, b] if a <= b);
        if k.first.is_none() && !ok {
            k.first = Some(ConfigError::OutOfRange {
                key: "guidance.depth_plan_m".into(),
                value: format!("{:?}", g.depth_plan_m),
                allowed: "[] or [from, to] with from <= to".into(),
            });
        }
        for (i, z) in g.depth_plan_m.iter().enumerate() {
            k.f(&format!("guidance.depth_plan_m[{i}]"), *z, 0.2, 100.0);
        }
    }
    k.f("guidance.distance_kp", g.distance_kp, 0.0, 10.0);
    k.f("guidance.distance_ki", g.distance_ki, 0.0, 10.0);
    k.pos("guidance.surge_ref_max_mps", g.surge_ref_max_mps, 2.0);
    k.f("guidance.bump_c_d", g.bump_c_d, 0.0, 1e3);
    k.f("guidance.bump_c_psi", g.bump_c_psi, 0.0, 1e3);
    k.pos(
        "guidance.condition_distance_tol_m",
        g.condition_distance_tol_m,
        5.0,
    );
    k.pos(
        "guidance.condition_yaw_tol_deg",
        g.condition_yaw_tol_deg,
        90.0,
    );
    k.pos("guidance.align_tol_deg", g.align_tol_deg, 90.0);
    k.pos("guidance.depth_tol_m", g.depth_tol_m, 5.0);
    k.f(
        "guidance.sway_accel_limit_mps2",
        g.sway_accel_limit_mps2,
        0.0,
        10.0,
    );
    k.f(
        "guidance.approach_speed_max_mps",
        g.approach_speed_max_mps,
        0.0,
        2.0,
    );
    k.f(
        "guidance.approach_gain_per_s",
        g.approach_gain_per_s,
        0.01,
        5.0,
    );
    k.f(
        "guidance.approach_brake_mps2",
        g.approach_brake_mps2,
        0.001,
        2.0,
    );
    k.f(
        "guidance.distance_anti_windup_ka",
        g.distance_anti_windup_ka,
        0.0,
        1e4,
    );
    k.f(
        "guidance.surge_accel_limit_mps2",
        g.surge_accel_limit_mps2,
        0.0,
        10.0,
    );
    k.f(
        "guidance.stale_measurement_periods",
        g.stale_measurement_periods,
        1.0,
        100.0,
    );
    k.f("guidance.recovery_after_s", g.recovery_after_s, 0.0, 3600.0);
    k.f("guidance.recovery_coast_m", g.recovery_coast_m, 0.0, 100.0);
    k.f(
        "guidance.recovery_sweep_deg",
        g.recovery_sweep_deg,
        0.0,
        90.0,
    );
    k.f("guidance.recovery_sweep_s", g.recovery_sweep_s, 1.0, 600.0);
    k.f(
        "guidance.recovery_backoff_m",
        g.recovery_backoff_m,
        0.0,
        20.0,
    );
    k.f(
        "guidance.recovery_backoff_mps",
        g.recovery_backoff_mps,
        0.01,
        1.0,
    );
    k.f("guidance.post_clearance_m", g.post_clearance_m, 0.0, 20.0);
    k.pos(
        "guidance.clearance_gain_per_s",
        g.clearance_gain_per_s,
        100.0,
    );
    k.pos(
        "guidance.clearance_speed_max_mps",
        g.clearance_speed_max_mps,
        5.0,
    );
}

/// `[control]` and `[control.current_observer]`.
fn control(k: &mut Checker, ct: &ControlConfig) {
    k.pid("control.surge", &ct.surge);
    k.pid("control.sway", &ct.sway);
    k.pid("control.yaw", &ct.yaw);
    k.pid("control.depth", &ct.depth);
    k.f("control.anti_windup_ka", ct.anti_windup_ka, 0.0, 1e4);
    k.f(
        "control.references_timeout_s",
        ct.references_timeout_s,
        0.05,
        60.0,
    );

    let co = &ct.current_observer;
    k.f(
        "control.current_observer.velocity_gain_per_s",
        co.velocity_gain_per_s,
        0.01,
        100.0,
    );
    k.f(
        "control.current_observer.current_gain_per_s",
        co.current_gain_per_s,
        0.0,
        100.0,
    );
    k.f(
        "control.current_observer.max_current_mps",
        co.max_current_mps,
        0.0,
        5.0,
    );
}

/// `[monitor]`.
fn monitor(k: &mut Checker, m: &MonitorConfig) {
    k.f("monitor.deadline_fraction", m.deadline_fraction, 0.01, 10.0);
    k.f("monitor.min_rate_ratio", m.min_rate_ratio, 0.0, 100.0);
    k.f("monitor.health_period_s", m.health_period_s, 0.1, 60.0);
}

/// `[supervision]`.
fn supervision(k: &mut Checker, sv: &SupervisionConfig) {
    k.u("supervision.max_restarts", sv.max_restarts, 0, 100);
    k.f("supervision.tick_timeout_s", sv.tick_timeout_s, 0.1, 600.0);
    k.f("supervision.restart_delay_s", sv.restart_delay_s, 0.0, 60.0);
}

/// `[faults]`: topic, sensor and process faults.
fn faults(k: &mut Checker, f: &FaultsConfig) {
    for (i, d) in f.drop.iter().enumerate() {
        if !crate::FAULT_TOPICS.iter().any(|(n, _)| *n == d.topic) {
            k.bad(
                &format!("faults.drop[{i}].topic"),
                &format!("\"{}\"", d.topic),
                "one of frames, measurements, references, forces, nav",
            );
        }
        k.f(
            &format!("faults.drop[{i}].start_s"),
            d.start_s,
            0.0,
            86_400.0,
        );
        k.f(
            &format!("faults.drop[{i}].duration_s"),
            d.duration_s,
            0.0,
            86_400.0,
        );
    }
    for (i, d) in f.corrupt.iter().enumerate() {
        if d.topic != "frames" {
            k.bad(
                &format!("faults.corrupt[{i}].topic"),
                &format!("\"{}\"", d.topic),
                "frames (the only topic with a corruption model)",
            );
        }
        k.f(&format!("faults.corrupt[{i}].at_s"), d.at_s, 0.0, 86_400.0);
    }
    for (i, w) in f.sensor.iter().enumerate() {
        k.f(
            &format!("faults.sensor[{i}].start_s"),
            w.start_s,
            0.0,
            86_400.0,
        );
        k.pos(
            &format!("faults.sensor[{i}].duration_s"),
            w.duration_s,
            86_400.0,
        );
    }
    for (i, w) in f.slow.iter().enumerate() {
        if !crate::FAULT_PROCESSES.contains(&w.process.as_str()) {
            k.bad(
                &format!("faults.slow[{i}].process"),
                &format!("\"{}\"", w.process),
                "one of plant, sonar, detector, guidance, control",
            );
        }
        k.f(
            &format!("faults.slow[{i}].start_s"),
            w.start_s,
            0.0,
            86_400.0,
        );
        k.pos(
            &format!("faults.slow[{i}].duration_s"),
            w.duration_s,
            86_400.0,
        );
    }
    k.f("faults.slow_extra_exec_s", f.slow_extra_exec_s, 0.0, 10.0);
    k.f(
        "faults.sensor_random_share",
        f.sensor_random_share,
        0.0,
        1.0,
    );
    k.pos("faults.saturate_gain_db", f.saturate_gain_db, 200.0);
    k.u(
        "faults.beams_block_width",
        f.beams_block_width,
        1,
        shared_max_beams(),
    );
    k.u("faults.beams_block_count", f.beams_block_count, 1, 64);
    k.u("faults.interference_arcs", f.interference_arcs, 0, 64);
    k.u("faults.interference_streaks", f.interference_streaks, 0, 64);
}

const fn shared_max_beams() -> u64 {
    512
}
const fn shared_max_bins() -> u64 {
    598
}
