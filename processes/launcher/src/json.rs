//! JSON views of the messages (MCAP recording, `--json` output) and JSON
//! schemas derived from them. The messages' own views are their serde
//! forms (`shared_types` feature `serde`: names for codes, booleans for
//! flags, text for byte strings); here are the views of a frame (its
//! geometry, its image) and of an event in `metrics.json`.

use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};
use shared_types::*;

/// The JSON view of a [`MissionEvent`] (the recording, `events` in
/// metrics.json). Its `code` is a name, also of events that are no
/// `event_code` (the recorder's `recording_segment_dropped`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EventJson {
    /// Its header (`source` by name).
    pub header: Header,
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
            header: e.header,
            text: str_of(&e.text).to_string(),
            value: e.value.is_finite().then_some(e.value),
            code: event_code::name(e.code).to_string(),
            process: ProcessId::from_u32(e.process)
                .map(|p| p.name())
                .unwrap_or("unknown")
                .to_string(),
        }
    }
}

impl EventJson {
    /// Run time of the event, s.
    pub fn t_s(&self) -> f64 {
        shared_types::time::ns_to_s(self.header.stamp_ns)
    }
}

/// The JSON object of a message: its serde view (serde_json's map, keys
/// sorted).
pub fn to_json<T: Serialize>(m: &T) -> Value {
    // Numbers, strings, booleans and maps with string keys cannot fail.
    serde_json::to_value(m).unwrap_or_default()
}

/// Geometry of a frame without the intensities (channel `/sonar/frame_meta`,
/// `netinspect.SonarFrameMeta`; read back by the replay producer).
#[derive(Serialize)]
struct FrameMeta<'a> {
    header: &'a Header,
    producer: &'a str,
    n_beams: u32,
    n_bins: u32,
    range_start_m: f64,
    range_step_m: f64,
    sound_speed_mps: f64,
    frequency_hz: f64,
    vertical_fov_rad: f64,
    pose_ned: [f64; 6],
    pose_valid: bool,
    /// The `n_beams` azimuths in use.
    beam_azimuth_rad: &'a [f32],
}

/// Geometry of a frame without the intensities (channel `/sonar/frame_meta`).
pub fn frame_meta(f: &SonarFrame) -> Value {
    let n = (f.n_beams as usize).min(MAX_BEAMS);
    to_json(&FrameMeta {
        header: &f.header,
        producer: f.producer_name(),
        n_beams: f.n_beams,
        n_bins: f.n_bins,
        range_start_m: f.range_start_m,
        range_step_m: f.range_step_m,
        sound_speed_mps: f.sound_speed_mps,
        frequency_hz: f.frequency_hz,
        vertical_fov_rad: f.vertical_fov_rad,
        pose_ned: f.pose_ned,
        pose_valid: f.pose_valid == 1,
        beam_azimuth_rad: &f.beam_azimuth_rad[..n],
    })
}

/// The frame as a `foxglove.RawImage` (mono8, rows = range bins, columns =
/// beams), as JSON bytes. Written directly (the 306 KB image as base64 is
/// no `Value` string to copy and scan for escapes): the same bytes as
/// `serde_json::to_vec` of the same object built as a `Value` (keys in
/// serde_json's sorted order; a test compares them).
pub fn frame_raw_image_bytes(f: &SonarFrame) -> Vec<u8> {
    use base64::Engine as _;
    use std::io::Write as _;
    let w = (f.n_beams as usize).min(MAX_BEAMS);
    let h = (f.n_bins as usize).min(MAX_BINS);
    let data = &f.data[..w * h];
    let (sec, nsec) = shared_types::time::sec_nsec(f.header.stamp_ns);
    let mut out = Vec::with_capacity(data.len().div_ceil(3) * 4 + 160);
    out.extend_from_slice(b"{\"data\":\"");
    let at = out.len();
    out.resize(at + base64::encoded_len(data.len(), true).unwrap_or(0), 0);
    let n = base64::engine::general_purpose::STANDARD
        .encode_slice(data, &mut out[at..])
        .unwrap_or(0);
    out.truncate(at + n);
    // Writing into a Vec cannot fail.
    let _ = write!(
        out,
        "\",\"encoding\":\"mono8\",\"frame_id\":\"sonar\",\"height\":{h},\"step\":{w},\"timestamp\":{{\"nsec\":{nsec},\"sec\":{sec}}},\"width\":{w}}}"
    );
    out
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The frame as a `foxglove.RawImage` value: what
    /// [`frame_raw_image_bytes`] must write.
    fn frame_raw_image(f: &SonarFrame) -> Value {
        use base64::Engine as _;
        let w = (f.n_beams as usize).min(MAX_BEAMS);
        let h = (f.n_bins as usize).min(MAX_BINS);
        let data = &f.data[..w * h];
        let (sec, nsec) = shared_types::time::sec_nsec(f.header.stamp_ns);
        json!({
            "timestamp": {"sec": sec, "nsec": nsec},
            "frame_id": "sonar",
            "width": w, "height": h, "encoding": "mono8", "step": w,
            "data": base64::engine::general_purpose::STANDARD.encode(data),
        })
    }

    #[test]
    fn raw_image_bytes_are_serde_jsons() {
        let mut f = SonarFrame::new_boxed();
        f.n_beams = 7;
        f.n_bins = 5;
        f.header.stamp_ns = 12_345_678_901;
        for (i, b) in f.data.iter_mut().take(35).enumerate() {
            *b = (i * 37) as u8;
        }
        for (beams, bins) in [(7, 5), (512, 598), (1, 1)] {
            f.n_beams = beams;
            f.n_bins = bins;
            let via_value = serde_json::to_vec(&frame_raw_image(&f)).unwrap();
            assert_eq!(frame_raw_image_bytes(&f), via_value);
        }
    }

    #[test]
    fn schema_has_every_field() {
        let v = to_json(&NavState::default());
        let s = schema_of("netinspect.NavState", &v);
        for k in ["header", "position_ned_m", "depth_m"] {
            assert!(s["properties"].get(k).is_some(), "{k}");
        }
    }
}
