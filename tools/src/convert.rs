//! `netinspect convert LOG --to mcap`: a sonar log (an Oculus viewer
//! `.oculus` log, an ARIS `.aris` recording) as an MCAP file that opens in
//! Foxglove, each ping beside what the detector made of it.
//!
//! Per ping, at its logged time (ns since the Unix epoch, as log and
//! publish time):
//! - `/sonar/frame_meta` (`netinspect.SonarFrameMeta`) and `/sonar/frame`
//!   (`foxglove.RawImage`, mono8, rows = range bins, columns = beams): the
//!   frame as the stack's recording holds it, so the file also replays
//!   with `--sonar replay:FILE.mcap`;
//! - `/net/detection` (`netinspect.Detection`): the JSON object of
//!   `netinspect detect` for that ping, the pings of the log being one
//!   sequence (the track carried from ping to ping).
//!
//! A log that ends in a damaged record keeps every ping before it: the
//! file is finished and the damage reported after it.

use crate::offline::detection_json;
use anyhow::{anyhow, bail, Context, Result};
use netinspect_config::Config;
use netinspect_detector::{validate_frame, Detector};
use netinspect_launcher::json;
use shared_types::SonarFrame;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

/// What `convert` wrote.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Converted {
    /// Pings written.
    pub pings: u64,
    /// Of them, detections valid.
    pub valid: u64,
    /// Pings that did not convert into a frame (skipped, each named in the
    /// log).
    pub bad_pings: u64,
    /// Why the log ended before its end of file, if it did.
    pub damaged: Option<String>,
}

struct Channels {
    ids: BTreeMap<&'static str, u16>,
    seq: u32,
}

impl Channels {
    fn write(
        &mut self,
        w: &mut mcap::Writer<BufWriter<std::fs::File>>,
        topic: &'static str,
        schema: (&str, &serde_json::Value),
        data: &[u8],
        t_ns: u64,
    ) -> Result<()> {
        let id = match self.ids.get(topic) {
            Some(id) => *id,
            None => {
                let sid = w.add_schema(schema.0, "jsonschema", &serde_json::to_vec(schema.1)?)?;
                let cid = w.add_channel(sid, topic, "json", &BTreeMap::new())?;
                self.ids.insert(topic, cid);
                cid
            }
        };
        self.seq = self.seq.wrapping_add(1);
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: self.seq,
                log_time: t_ns,
                publish_time: t_ns,
            },
            data,
        )?;
        Ok(())
    }

    /// The JSON `value` on `topic`, as a `type_name` (its schema drawn from
    /// `value`).
    fn write_json(
        &mut self,
        w: &mut mcap::Writer<BufWriter<std::fs::File>>,
        topic: &'static str,
        type_name: &str,
        value: &serde_json::Value,
        t_ns: u64,
    ) -> Result<()> {
        let schema = json::schema_of(type_name, value);
        let data = serde_json::to_vec(value)?;
        self.write(w, topic, (type_name, &schema), &data, t_ns)
    }
}

/// Converts the sonar log `input` into the MCAP file `out`, detecting each
/// ping with `cfg`'s detector. The file is written as `OUT.part` and
/// renamed when complete, so a failure leaves no half-written `out` (and
/// an `out` that already exists is replaced only then); `out` naming the
/// input itself (by any path) is refused.
pub fn log_to_mcap(cfg: &Config, input: &Path, out: &Path) -> Result<Converted> {
    let same = match (std::fs::canonicalize(input), std::fs::canonicalize(out)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        bail!(
            "{}: the output is the input ({}); name another --out",
            out.display(),
            input.display()
        );
    }
    let mut part = out.as_os_str().to_owned();
    part.push(".part");
    let part = std::path::PathBuf::from(part);
    match write_mcap(cfg, input, &part) {
        Ok(done) => {
            std::fs::rename(&part, out)
                .with_context(|| format!("renaming {} to {}", part.display(), out.display()))?;
            Ok(done)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&part);
            Err(e)
        }
    }
}

fn write_mcap(cfg: &Config, input: &Path, out: &Path) -> Result<Converted> {
    let mut log = netinspect_sonar::logs::SonarLog::open(input)?;
    let mut det = Detector::new(&cfg.detector, &cfg.scene, &cfg.sonar)?;
    let file = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(netinspect_launcher::record::ZSTD_LEVEL)
        .profile("")
        .create(BufWriter::new(file))
        .context("starting the MCAP writer")?;
    let mut ch = Channels {
        ids: BTreeMap::new(),
        seq: 0,
    };
    let mut done = Converted::default();
    let mut frame = SonarFrame::new_boxed();
    let raw_schema = json::raw_image_schema();
    while let Some(p) = log.next_ping() {
        let p = match p {
            Ok(p) => p,
            Err(e) => {
                done.damaged = Some(e.to_string());
                break;
            }
        };
        let t_ns = (p.time_s.max(0.0) * 1e9) as u64;
        let meta = netinspect_sonar_adapters::FrameMeta {
            stamp_ns: t_ns,
            seq: done.pings,
            ..Default::default()
        };
        let name = format!("{}#{}", input.display(), p.id);
        if let Err(why) = p
            .to_frame(&meta, &mut frame)
            .map_err(|e| anyhow!(e))
            .and_then(|()| validate_frame(&frame).map_err(|e| anyhow!(e)))
        {
            tracing::warn!("convert: {name}: skipped: {why}");
            done.bad_pings += 1;
            continue;
        }
        let fm = json::frame_meta(&frame);
        ch.write_json(
            &mut w,
            "/sonar/frame_meta",
            "netinspect.SonarFrameMeta",
            &fm,
            t_ns,
        )?;
        ch.write(
            &mut w,
            "/sonar/frame",
            ("foxglove.RawImage", &raw_schema),
            &json::frame_raw_image_bytes(&frame),
            t_ns,
        )?;
        let d = det.process_frame(&frame, None);
        let v = detection_json(&name, &d, cfg);
        ch.write_json(&mut w, "/net/detection", "netinspect.Detection", &v, t_ns)?;
        done.pings += 1;
        done.valid += u64::from(d.valid);
    }
    w.finish().context("finishing the MCAP file")?;
    if done.pings == 0 {
        match &done.damaged {
            Some(why) => bail!("{why}"),
            None => bail!(
                "{}: no ping converted ({} skipped)",
                input.display(),
                done.bad_pings
            ),
        }
    }
    Ok(done)
}
