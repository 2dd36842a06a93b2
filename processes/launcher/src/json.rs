//! JSON views of the messages (MCAP recording, `--json` output) and JSON
//! schemas derived from them.

use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};
use shared_types::*;

/// The JSON view of a message [`Header`] (every recorded message has one).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct HeaderJson {
    /// Per-publisher sequence number.
    pub seq: u64,
    /// Run time the data refers to, ns.
    pub stamp_ns: u64,
    /// Run time of publication, ns.
    pub publish_ns: u64,
    /// `CLOCK_MONOTONIC` at publish, ns.
    pub sent_mono_ns: u64,
    /// Publisher's process name (`unknown` for an unknown id).
    pub source: String,
    /// Publisher's OS pid.
    pub pid: u32,
}

impl From<&Header> for HeaderJson {
    fn from(h: &Header) -> Self {
        Self {
            seq: h.seq,
            stamp_ns: h.stamp_ns,
            publish_ns: h.publish_ns,
            sent_mono_ns: h.sent_mono_ns,
            source: process_name(h.source).to_string(),
            pid: h.pid,
        }
    }
}

/// The JSON view of a [`MissionEvent`] (the recording, `events` in
/// metrics.json).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EventJson {
    /// Its header.
    pub header: HeaderJson,
    /// Text.
    pub text: String,
    /// Value (None when not finite, `null` in JSON).
    pub value: Option<f64>,
    /// Code name (`event_code::name`).
    pub code: String,
    /// Process it is about.
    pub process: String,
}

impl From<&MissionEvent> for EventJson {
    fn from(e: &MissionEvent) -> Self {
        Self {
            header: HeaderJson::from(&e.header),
            text: str_of(&e.text).to_string(),
            value: e.value.is_finite().then_some(e.value),
            code: event_code::name(e.code).to_string(),
            process: process_name(e.process).to_string(),
        }
    }
}

impl EventJson {
    /// Run time of the event, s.
    pub fn t_s(&self) -> f64 {
        shared_types::time::ns_to_s(self.header.stamp_ns)
    }
}

fn process_name(id: u32) -> &'static str {
    ProcessId::from_u32(id)
        .map(|p| p.name())
        .unwrap_or("unknown")
}

fn header(h: &Header) -> Value {
    serde_json::to_value(HeaderJson::from(h)).unwrap_or_default()
}

/// A message with a JSON form.
pub trait ToJson {
    /// JSON object of the message.
    fn to_json(&self) -> Value;
}

impl ToJson for Tick {
    fn to_json(&self) -> Value {
        json!({"header": header(&self.header), "tick_seq": self.tick_seq,
               "sim_time_ns": self.sim_time_ns, "flags": self.flags,
               "participants": self.participants})
    }
}

impl ToJson for TickAck {
    fn to_json(&self) -> Value {
        json!({"header": header(&self.header), "tick_seq": self.tick_seq,
               "process": ProcessId::from_u32(self.process).map(|p| p.name()).unwrap_or("unknown"),
               "flags": self.flags})
    }
}

impl ToJson for NavState {
    fn to_json(&self) -> Value {
        json!({"header": header(&self.header), "position_ned_m": self.position_ned_m,
               "roll_pitch_yaw_rad": self.roll_pitch_yaw_rad, "body_velocity_mps": self.body_velocity_mps,
               "body_rate_radps": self.body_rate_radps, "depth_m": self.depth_m})
    }
}

impl ToJson for GroundTruth {
    fn to_json(&self) -> Value {
        json!({"header": header(&self.header), "position_ned_m": self.position_ned_m,
               "roll_pitch_yaw_rad": self.roll_pitch_yaw_rad, "body_velocity_mps": self.body_velocity_mps,
               "body_rate_radps": self.body_rate_radps,
               "body_velocity_rel_water_mps": self.body_velocity_rel_water_mps,
               "current_body_mps": self.current_body_mps, "current_ned_mps": self.current_ned_mps,
               "tau_commanded": self.tau_commanded, "tau_achieved": self.tau_achieved,
               "thruster_force_n": self.thruster_force_n, "thruster_rpm": self.thruster_rpm,
               "thruster_saturated_mask": self.thruster_saturated_mask,
               "rejected_commands": self.rejected_commands})
    }
}

impl ToJson for ForceCommand {
    fn to_json(&self) -> Value {
        json!({"header": header(&self.header), "tau_surge_n": self.tau_surge_n,
               "tau_sway_n": self.tau_sway_n, "tau_heave_n": self.tau_heave_n,
               "tau_yaw_nm": self.tau_yaw_nm, "references_age_ns": self.references_age_ns,
               "saturated_mask": self.saturated_mask, "safe_hold": self.safe_hold})
    }
}

impl ToJson for References {
    fn to_json(&self) -> Value {
        json!({"header": header(&self.header), "surge_mps": self.surge_mps, "sway_mps": self.sway_mps,
               "yaw_rad": self.yaw_rad, "depth_m": self.depth_m, "yaw_ref_rad": self.yaw_ref_rad,
               "distance_error_m": self.distance_error_m,
               "heading_travelled_rad": self.heading_travelled_rad,
               "phase": Phase::from_u32(self.phase).map(|p| p.name()).unwrap_or("unknown"),
               "laps": self.laps, "rate_ratio": self.rate_ratio,
               "yaw_rate_radps": self.yaw_rate_radps, "surge_accel_mps2": self.surge_accel_mps2,
               "sway_accel_mps2": self.sway_accel_mps2,
               "track_distance_m": self.track_distance_m, "track_alpha_rad": self.track_alpha_rad,
               "track_distance_rate_mps": self.track_distance_rate_mps,
               "track_alpha_rate_radps": self.track_alpha_rate_radps,
               "track_cov_d_alpha": self.track_cov_d_alpha, "track_centre_ned_m": self.track_centre_ned_m,
               "track_frame_seq": self.track_frame_seq, "track_state": self.track_state,
               "track_rejected": self.track_rejected,
               "track_post_phase_rad": self.track_post_phase_rad})
    }
}

impl ToJson for NetMeasurement {
    fn to_json(&self) -> Value {
        let mut stages = Map::new();
        for (i, n) in stage::NAMES.iter().enumerate() {
            stages.insert((*n).to_string(), json!(self.stage_ns[i]));
        }
        json!({"header": header(&self.header), "frame_seq": self.frame_seq,
               "valid": self.valid == 1, "reason": invalid_reason::name(self.reason),
               "center_px": self.center_px, "center_m": self.center_m, "alpha_rad": self.alpha_rad,
               "distance_m": self.distance_m, "distance_corrected_m": self.distance_corrected_m,
               "thesis_distance_m": self.thesis_distance_m, "post_phase_rad": self.post_phase_rad,
               "gamma_rad": self.gamma_rad, "nearest_blob_px": self.nearest_blob_px,
               "mse_px2": self.mse_px2, "ping_pose": self.ping_pose,
               "ping_pose_valid": self.ping_pose_valid == 1, "stage_ns": stages,
               "n_points": self.n_points, "n_blobs": self.n_blobs,
               "pole_detected": self.pole_detected == 1, "n_poles": self.n_poles,
               "lm_iterations": self.lm_iterations})
    }
}

impl ToJson for Health {
    fn to_json(&self) -> Value {
        json!({"header": header(&self.header), "loop_name": str_of(&self.loop_name),
               "period_ns": self.period_ns, "deadline_ns": self.deadline_ns,
               "activations": self.activations, "misses": self.misses,
               "jitter_p99_ns": self.jitter_p99_ns, "exec_p99_ns": self.exec_p99_ns,
               "exec_max_ns": self.exec_max_ns, "input_age_max_ns": self.input_age_max_ns,
               "rate_ratio": self.rate_ratio, "state": self.state,
               "process": ProcessId::from_u32(self.process).map(|p| p.name()).unwrap_or("unknown")})
    }
}

impl ToJson for DeadlineMiss {
    fn to_json(&self) -> Value {
        json!({"header": header(&self.header), "name": str_of(&self.name),
               "bound_ns": self.bound_ns, "measured_ns": self.measured_ns,
               "kind": miss_kind::name(self.kind),
               "process": ProcessId::from_u32(self.process).map(|p| p.name()).unwrap_or("unknown")})
    }
}

impl ToJson for MissionEvent {
    fn to_json(&self) -> Value {
        serde_json::to_value(EventJson::from(self)).unwrap_or_default()
    }
}

/// Geometry of a frame without the intensities (channel `/sonar/frame_meta`).
pub fn frame_meta(f: &SonarFrame) -> Value {
    let n = (f.n_beams as usize).min(MAX_BEAMS);
    json!({"header": header(&f.header), "producer": f.producer_name(), "n_beams": f.n_beams,
           "n_bins": f.n_bins, "range_start_m": f.range_start_m, "range_step_m": f.range_step_m,
           "sound_speed_mps": f.sound_speed_mps, "frequency_hz": f.frequency_hz,
           "vertical_fov_rad": f.vertical_fov_rad, "pose_ned": f.pose_ned,
           "pose_valid": f.pose_valid == 1, "beam_azimuth_rad": &f.beam_azimuth_rad[..n]})
}

/// The frame as a `foxglove.RawImage` (mono8, rows = range bins, columns = beams).
pub fn frame_raw_image(f: &SonarFrame) -> Value {
    let w = (f.n_beams as usize).min(MAX_BEAMS);
    let h = (f.n_bins as usize).min(MAX_BINS);
    let data = &f.data[..w * h];
    let (sec, nsec) = shared_types::time::sec_nsec(f.header.stamp_ns);
    json!({
        "timestamp": {"sec": sec, "nsec": nsec},
        "frame_id": "sonar",
        "width": w, "height": h, "encoding": "mono8", "step": w,
        "data": base64(data),
    })
}

/// The JSON schema of `foxglove.RawImage`.
pub fn raw_image_schema() -> Value {
    json!({
        "title": "foxglove.RawImage",
        "type": "object",
        "properties": {
            "timestamp": {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}},
            "frame_id": {"type": "string"},
            "width": {"type": "integer", "minimum": 0},
            "height": {"type": "integer", "minimum": 0},
            "encoding": {"type": "string"},
            "step": {"type": "integer", "minimum": 0},
            "data": {"type": "string", "contentEncoding": "base64"}
        },
        // As the official schema (@foxglove/schemas 2.1.0, checked by
        // tools/python/check_foxglove.py).
        "required": ["timestamp", "frame_id", "width", "height", "encoding", "step", "data"]
    })
}

/// A JSON schema inferred from an example value.
pub fn schema_of(title: &str, example: &Value) -> Value {
    fn walk(v: &Value) -> Value {
        match v {
            Value::Null => json!({}),
            Value::Bool(_) => json!({"type": "boolean"}),
            Value::Number(n) if n.is_f64() => json!({"type": "number"}),
            Value::Number(_) => json!({"type": "number"}),
            Value::String(_) => json!({"type": "string"}),
            Value::Array(a) => match a.first() {
                Some(x) => json!({"type": "array", "items": walk(x)}),
                None => json!({"type": "array"}),
            },
            Value::Object(o) => {
                let mut props = Map::new();
                for (k, x) in o {
                    props.insert(k.clone(), walk(x));
                }
                json!({"type": "object", "properties": props})
            }
        }
    }
    let mut s = walk(example);
    if let Value::Object(o) = &mut s {
        o.insert("title".into(), json!(title));
    }
    s
}

/// Standard base64 with padding.
pub fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        out.push(T[(n >> 18) as usize & 63] as char);
        out.push(T[(n >> 12) as usize & 63] as char);
        out.push(if c.len() > 1 {
            T[(n >> 6) as usize & 63] as char
        } else {
            '='
        });
        out.push(if c.len() > 2 {
            T[n as usize & 63] as char
        } else {
            '='
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_known_vectors() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }

    #[test]
    fn schema_has_every_field() {
        let v = NavState::default().to_json();
        let s = schema_of("netinspect.NavState", &v);
        for k in ["header", "position_ned_m", "depth_m"] {
            assert!(s["properties"].get(k).is_some(), "{k}");
        }
    }
}
