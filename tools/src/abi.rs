//! The C ABI of the messages as data: field, offset, size, type. Printed by
//! `netinspect abi --json` and compared by a test with the Python ctypes
//! mirror in `tools/python/netinspect_abi.py`.

use serde_json::{json, Value};
use shared_types::*;
use std::mem::{offset_of, size_of};

macro_rules! fields {
    ($t:ty; $($f:ident : $ty:expr),* $(,)?) => {{
        let mut v = Vec::new();
        $(
            v.push(json!({"name": stringify!($f), "offset": offset_of!($t, $f), "type": $ty}));
        )*
        json!({"size": size_of::<$t>(), "align": std::mem::align_of::<$t>(), "fields": v})
    }};
}

/// The layout of every message.
pub fn layout() -> Value {
    json!({
        "Header": fields!(Header; seq: "u64", stamp_ns: "u64", publish_ns: "u64", sent_mono_ns: "u64", source: "u32", pid: "u32"),
        "Tick": fields!(Tick; header: "Header", tick_seq: "u64", sim_time_ns: "u64", flags: "u32", participants: "u32"),
        "TickAck": fields!(TickAck; header: "Header", tick_seq: "u64", process: "u32", flags: "u32"),
        "NavState": fields!(NavState; header: "Header", position_ned_m: "f64[3]", roll_pitch_yaw_rad: "f64[3]",
            body_velocity_mps: "f64[3]", body_rate_radps: "f64[3]", depth_m: "f64"),
        "GroundTruth": fields!(GroundTruth; header: "Header", position_ned_m: "f64[3]", roll_pitch_yaw_rad: "f64[3]",
            body_velocity_mps: "f64[3]", body_rate_radps: "f64[3]", body_velocity_rel_water_mps: "f64[3]",
            current_body_mps: "f64[2]", current_ned_mps: "f64[2]", tau_commanded: "f64[4]", tau_achieved: "f64[4]",
            thruster_force_n: "f64[8]", thruster_rpm: "f64[8]", thruster_saturated_mask: "u32", rejected_commands: "u32"),
        "ForceCommand": fields!(ForceCommand; header: "Header", tau_surge_n: "f64", tau_sway_n: "f64", tau_heave_n: "f64",
            tau_yaw_nm: "f64", references_age_ns: "u64", saturated_mask: "u32", safe_hold: "u32"),
        "References": fields!(References; header: "Header", surge_mps: "f64", sway_mps: "f64", yaw_rad: "f64", depth_m: "f64",
            yaw_ref_rad: "f64", distance_error_m: "f64", heading_travelled_rad: "f64", phase: "u32", laps: "u32", rate_ratio: "f64",
            yaw_rate_radps: "f64", surge_accel_mps2: "f64", sway_accel_mps2: "f64", track_distance_m: "f64", track_alpha_rad: "f64",
            track_distance_rate_mps: "f64", track_alpha_rate_radps: "f64", track_cov_d_alpha: "f64[3]", track_centre_ned_m: "f64[2]",
            track_frame_seq: "u64", track_state: "u32", track_rejected: "u32", track_post_phase_rad: "f64"),
        "NetMeasurement": fields!(NetMeasurement; header: "Header", frame_seq: "u64", center_px: "f64[2]", center_m: "f64[2]",
            alpha_rad: "f64", distance_m: "f64", distance_corrected_m: "f64", gamma_rad: "f64", nearest_blob_px: "f64[2]",
            mse_px2: "f64", ping_pose: "f64[4]", stage_ns: "u64[8]", valid: "u32", reason: "u32", n_points: "u32",
            n_blobs: "u32", pole_detected: "u32", n_poles: "u32", lm_iterations: "u32", ping_pose_valid: "u32",
            thesis_distance_m: "f64", post_phase_rad: "f64"),
        "SonarFrame": fields!(SonarFrame; header: "Header", producer: "u8[32]", n_beams: "u32", n_bins: "u32",
            range_start_m: "f64", range_step_m: "f64", sound_speed_mps: "f64", frequency_hz: "f64", vertical_fov_rad: "f64",
            pose_ned: "f64[6]", pose_valid: "u32", _pad: "u32", beam_azimuth_rad: "f32[512]", data: "u8[306176]"),
        "Health": fields!(Health; header: "Header", loop_name: "u8[16]", period_ns: "u64", deadline_ns: "u64", activations: "u64",
            misses: "u64", jitter_p99_ns: "u64", exec_p99_ns: "u64", exec_max_ns: "u64", input_age_max_ns: "u64",
            rate_ratio: "f64", state: "u32", process: "u32"),
        "DeadlineMiss": fields!(DeadlineMiss; header: "Header", name: "u8[16]", bound_ns: "u64", measured_ns: "u64", kind: "u32", process: "u32"),
        "MissionEvent": fields!(MissionEvent; header: "Header", text: "u8[64]", value: "f64", code: "u32", process: "u32"),
        "OperatorCommand": fields!(OperatorCommand; header: "Header", id: "u64", depths_m: "f64[8]", kind: "u32", n_depths: "u32", from: "u8[32]"),
    })
}

/// The stable `type_name`s iceoryx2 uses to match publishers and subscribers.
pub fn type_names() -> Value {
    use iceoryx2::prelude::ZeroCopySend;
    // SAFETY: `type_name` only returns the string literal given in
    // `#[type_name(...)]`; it has no preconditions.
    unsafe {
        json!({
            "Header": Header::type_name(), "Tick": Tick::type_name(), "TickAck": TickAck::type_name(),
            "NavState": NavState::type_name(), "GroundTruth": GroundTruth::type_name(),
            "ForceCommand": ForceCommand::type_name(), "References": References::type_name(),
            "NetMeasurement": NetMeasurement::type_name(), "SonarFrame": SonarFrame::type_name(),
            "Health": Health::type_name(), "DeadlineMiss": DeadlineMiss::type_name(),
            "MissionEvent": MissionEvent::type_name(),
            "OperatorCommand": OperatorCommand::type_name(),
        })
    }
}
