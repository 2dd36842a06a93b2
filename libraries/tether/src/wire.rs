//! What crosses the tether, as bytes: the keys, the header every message
//! carries as its Zenoh attachment, the payload's compression, the sonar
//! frame's reduction to a size, and the byte budget. Plain functions, unit
//! tested without a network.

use crate::TetherError;
use std::time::Instant;

/// Root of every key: `netinspect/<vehicle>/…`.
pub const ROOT: &str = "netinspect";

/// A vehicle's name on the network: 1–40 characters of `[A-Za-z0-9_-]`
/// (a Zenoh key chunk with no wildcard or separator in it).
pub fn check_vehicle(name: &str) -> Result<(), TetherError> {
    let ok = !name.is_empty()
        && name.len() <= 40
        && !name.starts_with('_')
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(TetherError::Vehicle(name.to_string()))
    }
}

/// The key of one of a vehicle's topics: `netinspect/<vehicle>/<topic>`
/// (the topic as the recording names its channel, without the leading `/`).
pub fn data_key(vehicle: &str, topic: &str) -> String {
    format!("{ROOT}/{vehicle}/{topic}")
}

/// The vehicle's liveliness token (present while its uplink runs).
pub fn alive_key(vehicle: &str) -> String {
    format!("{ROOT}/{vehicle}/_alive")
}

/// The vehicle's queryable for the schema of each of its topics:
/// `netinspect/<vehicle>/_schema/<topic>`.
pub fn schema_key(vehicle: &str, topic: &str) -> String {
    format!("{ROOT}/{vehicle}/_schema/{topic}")
}

/// Every topic's schema key of a vehicle: `netinspect/<vehicle>/_schema/**`.
pub fn schemas_key(vehicle: &str) -> String {
    format!("{ROOT}/{vehicle}/_schema/**")
}

/// The vehicle's queryable that sends again what a topside missed
/// (parameters `from` and `to`, sequence numbers, both included).
pub fn replay_key(vehicle: &str) -> String {
    format!("{ROOT}/{vehicle}/_replay")
}

/// The vehicle's queryable for an operator's command (parameters `id`,
/// `kind`, `depths` comma-separated, `from`); its one reply is
/// [`CommandAnswer`] as JSON.
pub fn command_key(vehicle: &str) -> String {
    format!("{ROOT}/{vehicle}/_command")
}

/// An operator's command as the tether carries it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Command {
    /// The topside's number for it (echoed in the answer).
    pub id: u64,
    /// `pause`, `resume`, `abort`, `set_depths` or `return`.
    pub kind: String,
    /// `set_depths`: the new plan, m.
    pub depths_m: Vec<f64>,
    /// Who sent it.
    pub from: String,
}

/// The kinds of command a vehicle takes.
pub const COMMAND_KINDS: [&str; 5] = ["pause", "resume", "abort", "set_depths", "return"];

impl Command {
    /// Reads a command from a query's parameters (`id=7;kind=set_depths;
    /// depths=2.0,3.5;from=topside`, `&` also separates); an error names
    /// what is wrong.
    pub fn parse(params: &str) -> Result<Self, String> {
        let mut c = Command {
            id: 0,
            kind: String::new(),
            depths_m: Vec::new(),
            from: String::new(),
        };
        for kv in params.split([';', '&']).filter(|s| !s.is_empty()) {
            let (k, v) = kv.split_once('=').unwrap_or((kv, ""));
            match k {
                "id" => c.id = v.parse().map_err(|_| format!("id `{v}` is not a number"))?,
                "kind" => c.kind = v.to_string(),
                "depths" => {
                    c.depths_m = v
                        .split(',')
                        .filter(|s| !s.is_empty())
                        .map(|d| {
                            d.parse::<f64>()
                                .map_err(|_| format!("depth `{d}` is not a number"))
                        })
                        .collect::<Result<_, _>>()?
                }
                "from" => c.from = v.to_string(),
                "vehicle" | "_anyke" => {}
                _ => return Err(format!("unknown parameter `{k}`")),
            }
        }
        if !COMMAND_KINDS.contains(&c.kind.as_str()) {
            return Err(format!(
                "kind `{}`: one of {}",
                c.kind,
                COMMAND_KINDS.join(", ")
            ));
        }
        if c.kind == "set_depths" && !(1..=8).contains(&c.depths_m.len()) {
            return Err(format!(
                "set_depths takes 1 to 8 depths, got {}",
                c.depths_m.len()
            ));
        }
        Ok(c)
    }

    /// The query's parameters of the command.
    pub fn params(&self) -> String {
        let d: Vec<String> = self.depths_m.iter().map(|d| d.to_string()).collect();
        format!(
            "id={};kind={};depths={};from={}",
            self.id,
            self.kind,
            d.join(","),
            self.from
        )
    }
}

/// A vehicle's answer to a command.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CommandAnswer {
    /// The command's id.
    pub id: u64,
    /// The vehicle.
    pub vehicle: String,
    /// Whether guidance took it.
    pub accepted: bool,
    /// Guidance's word (`accepted: pause: holding`, `refused: resume: no
    /// valid track …`), or why it never reached guidance.
    pub text: String,
}

/// Where a topside says how far it holds the vehicle's stream without a
/// gap ([`encode_ack`]: the stream and the next sequence number it waits
/// for).
pub fn ack_key(vehicle: &str) -> String {
    format!("{ROOT}/{vehicle}/_ack")
}

/// Where the vehicle says how far its stream goes ([`encode_ack`]: the
/// stream and the number of messages sent), twice a second.
pub fn head_key(vehicle: &str) -> String {
    format!("{ROOT}/{vehicle}/_head")
}

/// A stream and a sequence number, 12 bytes LE (`_ack`, `_head`).
pub fn encode_ack(stream: u32, seq: u64) -> [u8; 12] {
    let mut b = [0u8; 12];
    b[..4].copy_from_slice(&stream.to_le_bytes());
    b[4..].copy_from_slice(&seq.to_le_bytes());
    b
}

/// [`encode_ack`] read back; `None` for any other length.
pub fn decode_ack(b: &[u8]) -> Option<(u32, u64)> {
    if b.len() != 12 {
        return None;
    }
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[4..]);
    Some((
        u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        u64::from_le_bytes(w),
    ))
}

/// A key of the tether, taken apart.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Key<'a> {
    /// One of a vehicle's topics.
    Data {
        /// The vehicle.
        vehicle: &'a str,
        /// The topic (may hold `/`).
        topic: &'a str,
    },
    /// A control key (`_alive`, `_ack`, `_schema/…`, `_replay`, `_lost`).
    Control {
        /// The vehicle.
        vehicle: &'a str,
        /// The control key's name and what follows it.
        name: &'a str,
    },
}

/// Takes a key apart; `None` for a key outside `netinspect/<vehicle>/…`.
pub fn parse_key(key: &str) -> Option<Key<'_>> {
    let rest = key.strip_prefix(ROOT)?.strip_prefix('/')?;
    let (vehicle, tail) = rest.split_once('/')?;
    if check_vehicle(vehicle).is_err() || tail.is_empty() {
        return None;
    }
    Some(if tail.starts_with('_') {
        Key::Control {
            vehicle,
            name: tail,
        }
    } else {
        Key::Data {
            vehicle,
            topic: tail,
        }
    })
}

/// Version of the header below.
pub const HEADER_VERSION: u8 = 1;
/// Bytes of the header.
pub const HEADER_LEN: usize = 40;
/// Header flag: the payload is zstd-compressed.
pub const FLAG_ZSTD: u8 = 1;

/// The header of every message on the tether (its Zenoh attachment), 40
/// bytes little-endian: version u8, flags u8, 2 reserved bytes (0), u32
/// `stream`, then u64 `seq`, `stamp_ns`, `log_ns`, `sent_unix_ns`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// [`FLAG_ZSTD`].
    pub flags: u8,
    /// Which run of the vehicle's uplink the message belongs to (its
    /// sequence numbers start again at 0 with each).
    pub stream: u32,
    /// The vehicle's sequence number of the message: one stream for all its
    /// topics, from 0, without holes (what the budget drops gets none).
    pub seq: u64,
    /// The instant the data is valid for (the recording's publish time).
    pub stamp_ns: u64,
    /// The recording's log time of the message.
    pub log_ns: u64,
    /// The vehicle's wall clock (Unix ns) when the uplink first sent it; a
    /// replay keeps it.
    pub sent_unix_ns: u64,
}

impl Header {
    /// The 40 bytes.
    pub fn encode(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        b[0] = HEADER_VERSION;
        b[1] = self.flags;
        b[4..8].copy_from_slice(&self.stream.to_le_bytes());
        b[8..16].copy_from_slice(&self.seq.to_le_bytes());
        b[16..24].copy_from_slice(&self.stamp_ns.to_le_bytes());
        b[24..32].copy_from_slice(&self.log_ns.to_le_bytes());
        b[32..40].copy_from_slice(&self.sent_unix_ns.to_le_bytes());
        b
    }

    /// Reads a header; a wrong length or version is an error naming it.
    pub fn decode(b: &[u8]) -> Result<Self, TetherError> {
        if b.len() != HEADER_LEN {
            return Err(TetherError::Wire(format!(
                "header of {} bytes, expected {HEADER_LEN}",
                b.len()
            )));
        }
        if b[0] != HEADER_VERSION {
            return Err(TetherError::Wire(format!(
                "header version {}, this build reads {HEADER_VERSION}",
                b[0]
            )));
        }
        let u = |i: usize| {
            let mut w = [0u8; 8];
            w.copy_from_slice(&b[i..i + 8]);
            u64::from_le_bytes(w)
        };
        Ok(Self {
            flags: b[1],
            stream: u32::from_le_bytes([b[4], b[5], b[6], b[7]]),
            seq: u(8),
            stamp_ns: u(16),
            log_ns: u(24),
            sent_unix_ns: u(32),
        })
    }
}

/// Payloads shorter than this go as they are.
pub const COMPRESS_MIN_BYTES: usize = 512;

/// The payload as it goes on the wire, and its flags: zstd at `level` when
/// that saves at least a tenth of it.
pub fn pack(data: &[u8], level: i32) -> (Vec<u8>, u8) {
    if data.len() >= COMPRESS_MIN_BYTES {
        if let Ok(z) = zstd::bulk::compress(data, level) {
            if z.len() * 10 <= data.len() * 9 {
                return (z, FLAG_ZSTD);
            }
        }
    }
    (data.to_vec(), 0)
}

/// The recording's bytes of a message back from the wire.
pub fn unpack(payload: &[u8], flags: u8, max_bytes: usize) -> Result<Vec<u8>, TetherError> {
    if flags & FLAG_ZSTD == 0 {
        return Ok(payload.to_vec());
    }
    zstd::bulk::decompress(payload, max_bytes)
        .map_err(|e| TetherError::Wire(format!("zstd payload: {e}")))
}

/// A `foxglove.RawImage` (mono8) taken apart from the recording's bytes
/// (`netinspect_launcher::json::frame_raw_image_bytes`: keys in sorted
/// order, `data` first).
#[derive(Debug, Clone, PartialEq)]
pub struct RawImage {
    /// Pixels, row-major, `width` per row.
    pub data: Vec<u8>,
    /// Columns (beams).
    pub width: usize,
    /// Rows (range bins).
    pub height: usize,
    /// Everything else of the message (frame id, timestamp), as JSON.
    pub rest: serde_json::Map<String, serde_json::Value>,
}

impl RawImage {
    /// Parses the message; an error names what is off.
    pub fn parse(json: &[u8]) -> Result<Self, TetherError> {
        use base64::Engine as _;
        let bad = |what: &str| TetherError::Wire(format!("sonar frame: {what}"));
        let v: serde_json::Value =
            serde_json::from_slice(json).map_err(|e| bad(&format!("not JSON ({e})")))?;
        let serde_json::Value::Object(mut m) = v else {
            return Err(bad("not a JSON object"));
        };
        if m.get("encoding").and_then(|e| e.as_str()) != Some("mono8") {
            return Err(bad("encoding is not mono8"));
        }
        let dim = |m: &serde_json::Map<String, serde_json::Value>, k: &str| {
            m.get(k)
                .and_then(|x| x.as_u64())
                .map(|x| x as usize)
                .ok_or_else(|| bad(&format!("no `{k}`")))
        };
        let (width, height) = (dim(&m, "width")?, dim(&m, "height")?);
        let data = match m.remove("data") {
            Some(serde_json::Value::String(s)) => base64::engine::general_purpose::STANDARD
                .decode(s)
                .map_err(|e| bad(&format!("data is not base64 ({e})")))?,
            _ => return Err(bad("no `data` string")),
        };
        if data.len() != width * height {
            return Err(bad(&format!(
                "{} bytes of data for {width} × {height}",
                data.len()
            )));
        }
        for k in ["width", "height", "step", "encoding"] {
            m.remove(k);
        }
        Ok(Self {
            data,
            width,
            height,
            rest: m,
        })
    }

    /// The image reduced by `k` in both directions: each output pixel is
    /// the maximum of its k × k block (a post or the net is a few bright
    /// pixels: the maximum keeps it where a mean would wash it out).
    pub fn reduced(&self, k: usize) -> Self {
        let k = k.max(1);
        let (w, h) = (self.width.div_ceil(k), self.height.div_ceil(k));
        let mut data = vec![0u8; w * h];
        for (r, row) in self.data.chunks_exact(self.width.max(1)).enumerate() {
            let out = &mut data[(r / k) * w..(r / k + 1) * w];
            for (c, &p) in row.iter().enumerate() {
                let o = &mut out[c / k];
                *o = (*o).max(p);
            }
        }
        Self {
            data,
            width: w,
            height: h,
            rest: self.rest.clone(),
        }
    }

    /// The message again (`foxglove.RawImage`, mono8).
    pub fn to_json(&self) -> Vec<u8> {
        use base64::Engine as _;
        let mut m = self.rest.clone();
        m.insert(
            "data".into(),
            base64::engine::general_purpose::STANDARD
                .encode(&self.data)
                .into(),
        );
        m.insert("encoding".into(), "mono8".into());
        m.insert("width".into(), self.width.into());
        m.insert("height".into(), self.height.into());
        m.insert("step".into(), self.width.into());
        serde_json::to_vec(&serde_json::Value::Object(m)).unwrap_or_default()
    }
}

/// A sonar frame (the recording's `foxglove.RawImage` bytes) made to fit
/// `max_bytes` on the wire: compressed as it is, else reduced by 2, 4, 8
/// (block maximum) until it fits. Returns the payload, its flags and the
/// reduction used; `None` when not even 8 fits.
pub fn fit_frame(
    json: &[u8],
    max_bytes: usize,
    level: i32,
) -> Result<Option<(Vec<u8>, u8, usize)>, TetherError> {
    let (p, f) = pack(json, level);
    if p.len() <= max_bytes {
        return Ok(Some((p, f, 1)));
    }
    let img = RawImage::parse(json)?;
    for k in [2, 4, 8] {
        let (p, f) = pack(&img.reduced(k).to_json(), level);
        if p.len() <= max_bytes {
            return Ok(Some((p, f, k)));
        }
    }
    Ok(None)
}

/// The byte budget of the link: a token bucket of one second's bytes,
/// refilled with the wall clock.
#[derive(Debug, Clone)]
pub struct Budget {
    rate_bytes_per_s: f64,
    tokens: f64,
    at: Instant,
}

impl Budget {
    /// A full bucket of `rate_bytes_per_s`.
    pub fn new(rate_bytes_per_s: f64, now: Instant) -> Self {
        Self {
            rate_bytes_per_s,
            tokens: rate_bytes_per_s,
            at: now,
        }
    }

    fn refill(&mut self, now: Instant) {
        let dt = now.saturating_duration_since(self.at).as_secs_f64();
        self.tokens = (self.tokens + dt * self.rate_bytes_per_s).min(self.rate_bytes_per_s);
        self.at = now;
    }

    /// Takes `n` bytes if the bucket holds them.
    pub fn take(&mut self, n: usize, now: Instant) -> bool {
        self.refill(now);
        if self.tokens >= n as f64 {
            self.tokens -= n as f64;
            true
        } else {
            false
        }
    }

    /// Takes `n` bytes whatever the bucket holds (what must always go: it
    /// may go below zero, and what follows waits for the refill).
    pub fn force(&mut self, n: usize, now: Instant) {
        self.refill(now);
        self.tokens -= n as f64;
    }

    /// The share of the bucket that is full, 0–1 (below 0 after `force`).
    pub fn fill(&mut self, now: Instant) -> f64 {
        self.refill(now);
        self.tokens / self.rate_bytes_per_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn keys_round_trip_and_names_are_checked() {
        assert_eq!(
            parse_key(&data_key("v1", "detector/measurement")),
            Some(Key::Data {
                vehicle: "v1",
                topic: "detector/measurement"
            })
        );
        assert_eq!(
            parse_key(&ack_key("pen-7_b")),
            Some(Key::Control {
                vehicle: "pen-7_b",
                name: "_ack"
            })
        );
        assert_eq!(decode_ack(&encode_ack(7, 1 << 40)), Some((7, 1 << 40)));
        assert_eq!(decode_ack(&[0; 8]), None);
        assert_eq!(parse_key("other/v1/x"), None);
        assert_eq!(parse_key("netinspect/v1"), None);
        assert_eq!(parse_key("netinspect/*/x"), None);
        assert!(check_vehicle("v1").is_ok());
        for bad in ["", "a/b", "a*", "_x", &"x".repeat(41)] {
            assert!(check_vehicle(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn commands_read_back_and_bad_ones_say_why() {
        let c = Command::parse("id=7;kind=set_depths;depths=2,3.5;from=top").unwrap();
        assert_eq!(c.depths_m, vec![2.0, 3.5]);
        assert_eq!(Command::parse(&c.params()).unwrap(), c);
        assert_eq!(
            Command::parse("vehicle=v1&kind=pause").unwrap().kind,
            "pause"
        );
        for (bad, says) in [
            ("kind=dive", "one of pause"),
            ("kind=set_depths", "1 to 8 depths"),
            ("kind=pause;id=x", "not a number"),
            ("kind=pause;speed=3", "unknown parameter `speed`"),
            ("kind=set_depths;depths=2,deep", "`deep`"),
        ] {
            let e = Command::parse(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn header_round_trips_and_refuses_what_it_cannot_read() {
        let h = Header {
            flags: FLAG_ZSTD,
            stream: 0xdead_beef,
            seq: 7,
            stamp_ns: 1_600_000_000,
            log_ns: 1_700_000_000,
            sent_unix_ns: u64::MAX - 3,
        };
        let b = h.encode();
        assert_eq!(Header::decode(&b).unwrap(), h);
        assert!(Header::decode(&b[..39]).is_err());
        let mut v2 = b;
        v2[0] = 2;
        let e = Header::decode(&v2).unwrap_err().to_string();
        assert!(e.contains("version 2"), "{e}");
    }

    #[test]
    fn pack_compresses_only_what_shrinks() {
        let small = b"{\"a\":1}";
        assert_eq!(pack(small, 3), (small.to_vec(), 0));
        let text = "{\"distance_m\":2.5,\"valid\":true}".repeat(40);
        let (p, f) = pack(text.as_bytes(), 3);
        assert_eq!(f, FLAG_ZSTD);
        assert!(p.len() < text.len() / 4);
        assert_eq!(unpack(&p, f, 1 << 20).unwrap(), text.as_bytes());
        // Noise does not shrink: it goes as it is.
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let noise: Vec<u8> = (0..4096)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                (x >> 24) as u8
            })
            .collect();
        assert_eq!(pack(&noise, 3).1, 0);
        assert!(unpack(b"not zstd", FLAG_ZSTD, 1024).is_err());
    }

    fn frame_json(w: usize, h: usize, px: impl Fn(usize, usize) -> u8) -> Vec<u8> {
        use base64::Engine as _;
        let data: Vec<u8> = (0..w * h).map(|i| px(i % w, i / w)).collect();
        serde_json::to_vec(&serde_json::json!({
            "data": base64::engine::general_purpose::STANDARD.encode(&data),
            "encoding": "mono8", "frame_id": "sonar", "height": h, "step": w,
            "timestamp": {"nsec": 5, "sec": 3}, "width": w,
        }))
        .unwrap()
    }

    #[test]
    fn a_frame_is_reduced_by_block_maximum_until_it_fits() {
        // A speckled image with one bright post at (100, 300).
        let json = frame_json(256, 598, |x, y| {
            let n = ((x * 7919 + y * 104_729) % 251) as u8 / 8;
            if (98..=101).contains(&x) && (299..=302).contains(&y) {
                250
            } else {
                n
            }
        });
        let img = RawImage::parse(&json).unwrap();
        assert_eq!((img.width, img.height), (256, 598));
        // As it is, when the budget allows.
        let (p, f, k) = fit_frame(&json, 1 << 20, 3).unwrap().unwrap();
        assert_eq!(k, 1);
        assert_eq!(unpack(&p, f, 1 << 20).unwrap(), json);
        // Reduced, with the post kept at its place.
        let full = pack(&json, 3).0.len();
        let (p, f, k) = fit_frame(&json, full / 3, 3).unwrap().unwrap();
        assert!(k >= 2 && p.len() <= full / 3, "k {k}, {} bytes", p.len());
        let r = RawImage::parse(&unpack(&p, f, 1 << 20).unwrap()).unwrap();
        assert_eq!(
            (r.width, r.height),
            (256usize.div_ceil(k), 598usize.div_ceil(k))
        );
        assert_eq!(r.data[(300 / k) * r.width + 100 / k], 250);
        assert_eq!(r.rest["timestamp"]["sec"], 3);
        // Too small for anything.
        assert_eq!(fit_frame(&json, 10, 3).unwrap(), None);
        // Not a frame: an error that says so.
        let e = fit_frame(&"x".repeat(600).into_bytes(), 10, 3).unwrap_err();
        assert!(e.to_string().contains("sonar frame"), "{e}");
    }

    #[test]
    fn the_budget_refills_with_time_and_force_goes_below_zero() {
        let t0 = Instant::now();
        let mut b = Budget::new(1000.0, t0);
        assert!(b.take(600, t0));
        assert!(!b.take(600, t0));
        assert!(b.take(600, t0 + Duration::from_millis(300)));
        b.force(1000, t0 + Duration::from_millis(300));
        assert!(b.fill(t0 + Duration::from_millis(300)) < 0.0);
        assert!(!b.take(100, t0 + Duration::from_millis(900)));
        assert!(b.take(100, t0 + Duration::from_millis(1500)));
        // Never more than one second's bytes.
        assert!((b.fill(t0 + Duration::from_secs(60)) - 1.0).abs() < 1e-9);
    }
}
