//! One MCAP file: its channels (one per topic, a `jsonschema` schema each)
//! and the messages written to it.

use crate::json;
use crate::overlay;
use anyhow::{Context, Result};
use serde_json::Value;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// One message on its way to the recording and the live view.
pub(super) struct Msg<'a> {
    pub topic: &'a str,
    pub schema_name: &'a str,
    /// The message (its first one also gives the channel's schema).
    pub v: &'a Value,
    /// Its JSON bytes.
    pub data: &'a [u8],
    pub stamp_ns: u64,
    pub log_ns: u64,
}

/// zstd level of the recording's chunks.
pub const ZSTD_LEVEL: u32 = 1;

/// An MCAP file being written (zstd chunks).
pub(super) struct Mcap {
    pub writer: ::mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<String, u16>,
    seq: u32,
    /// Message bytes written (before compression).
    pub bytes: u64,
    /// Log time of the first message, ns.
    pub first_log_ns: Option<u64>,
}

impl Mcap {
    pub fn create(path: &Path) -> Result<Self> {
        let f = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        // zstd level 1 on the writer's own thread (issue 35): the default
        // (level 3, one compression thread per core) took the core the
        // detector runs its second thread on; level 1 writes T1's
        // recording about as fast as the stack makes it.
        let writer = ::mcap::WriteOptions::new()
            .compression(Some(::mcap::Compression::Zstd))
            .compression_level(ZSTD_LEVEL)
            .compression_threads(0)
            .profile("")
            .create(BufWriter::new(f))
            .context("starting the MCAP writer")?;
        Ok(Self {
            writer,
            channels: BTreeMap::new(),
            seq: 0,
            bytes: 0,
            first_log_ns: None,
        })
    }

    fn channel(&mut self, topic: &str, schema_name: &str, schema: &Value) -> Result<u16> {
        if let Some(id) = self.channels.get(topic) {
            return Ok(*id);
        }
        let schema_bytes = serde_json::to_vec(schema)?;
        let sid = self
            .writer
            .add_schema(schema_name, "jsonschema", &schema_bytes)?;
        let cid = self
            .writer
            .add_channel(sid, &format!("/{topic}"), "json", &BTreeMap::new())?;
        self.channels.insert(topic.to_string(), cid);
        Ok(cid)
    }

    pub fn has_channel(&self, topic: &str) -> bool {
        self.channels.contains_key(topic)
    }

    pub fn write(&mut self, m: &Msg) -> Result<()> {
        let cid = match self.channels.get(m.topic) {
            Some(c) => *c,
            None => self.channel(m.topic, m.schema_name, &schema_for(m.schema_name, m.v))?,
        };
        self.seq = self.seq.wrapping_add(1);
        self.bytes += m.data.len() as u64;
        self.first_log_ns.get_or_insert(m.log_ns);
        self.writer.write_to_known_channel(
            &::mcap::records::MessageHeader {
                channel_id: cid,
                sequence: self.seq,
                log_time: m.log_ns,
                publish_time: m.stamp_ns,
            },
            m.data,
        )?;
        Ok(())
    }
}

/// The JSON schema of a channel: the official one for the Foxglove types,
/// else inferred from its first message.
pub(super) fn schema_for(schema_name: &str, v: &Value) -> Value {
    let official = match schema_name {
        "foxglove.RawImage" => return json::raw_image_schema(),
        "foxglove.ImageAnnotations" => overlay::IMAGE_ANNOTATIONS_SCHEMA,
        "foxglove.SceneUpdate" => overlay::SCENE_UPDATE_SCHEMA,
        _ => return json::schema_of(schema_name, v),
    };
    serde_json::from_str(official).unwrap_or_else(|_| json::schema_of(schema_name, v))
}
