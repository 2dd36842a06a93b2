//! The recording as one file, or (`[recording]` rotation on) as a sequence
//! of segments `recording-NNNN.mcap`, each a complete MCAP file, the oldest
//! deleted while the segments exceed `recording.max_total_mb`.

use super::live_tap::LiveTap;
use super::mcap::{Mcap, Msg};
use super::uplink_tap::UplinkTap;
use anyhow::{Context, Result};
use netinspect_config::RecordingConfig;
use serde_json::Value;
use shared_types::time::ns_to_s;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// The segments of the recording and the live view it feeds.
pub(super) struct Recording {
    dir: PathBuf,
    cfg: RecordingConfig,
    cur: Mcap,
    cur_path: PathBuf,
    index: u32,
    /// Finished segments and their sizes on disk, oldest first.
    closed: VecDeque<(PathBuf, u64)>,
    /// Segments deleted to bound the disk (file names), not yet reported.
    pub dropped: Vec<String>,
    /// The live view (`live.bind`), fed with every message recorded.
    live: Option<LiveTap>,
    /// The tether's uplink (`[tether]`), fed likewise.
    uplink: Option<UplinkTap>,
}

impl Recording {
    fn rotating(cfg: &RecordingConfig) -> bool {
        cfg.rotate_mb > 0.0 || cfg.rotate_s > 0.0
    }

    fn segment_path(dir: &Path, cfg: &RecordingConfig, index: u32) -> PathBuf {
        if Self::rotating(cfg) {
            dir.join(format!("recording-{index:04}.mcap"))
        } else {
            dir.join("recording.mcap")
        }
    }

    pub fn create(
        dir: &Path,
        cfg: &RecordingConfig,
        live: Option<LiveTap>,
        uplink: Option<UplinkTap>,
    ) -> Result<Self> {
        let cur_path = Self::segment_path(dir, cfg, 0);
        Ok(Self {
            dir: dir.to_path_buf(),
            cfg: cfg.clone(),
            cur: Mcap::create(&cur_path)?,
            cur_path,
            index: 0,
            closed: Default::default(),
            dropped: Vec::new(),
            live,
            uplink,
        })
    }

    /// Writes one message (rotating first when the segment is full) and
    /// offers it to the live view.
    pub fn write(
        &mut self,
        topic: &str,
        schema_name: &str,
        v: &Value,
        stamp_ns: u64,
        log_ns: u64,
    ) -> Result<()> {
        let data = serde_json::to_vec(v)?;
        self.write_bytes(topic, schema_name, v, &data, stamp_ns, log_ns)
    }

    /// Writes one message already encoded as JSON (`data`); `v` gives the
    /// channel's schema where no official one exists (else `Null`).
    pub fn write_bytes(
        &mut self,
        topic: &str,
        schema_name: &str,
        v: &Value,
        data: &[u8],
        stamp_ns: u64,
        log_ns: u64,
    ) -> Result<()> {
        self.rotate_if_due(log_ns)?;
        let m = Msg {
            topic,
            schema_name,
            v,
            data,
            stamp_ns,
            log_ns,
        };
        self.cur.write(&m)?;
        if let Some(l) = &mut self.live {
            l.offer(&m);
        }
        if let Some(u) = &mut self.uplink {
            u.offer(&m);
        }
        Ok(())
    }

    /// Starts the next segment if the current one is full (by size or by
    /// the log time `log_ns`).
    pub fn rotate_if_due(&mut self, log_ns: u64) -> Result<()> {
        if Self::rotating(&self.cfg) {
            let by_size =
                self.cfg.rotate_mb > 0.0 && self.cur.bytes as f64 >= self.cfg.rotate_mb * 1e6;
            let by_time = self.cfg.rotate_s > 0.0
                && self
                    .cur
                    .first_log_ns
                    .is_some_and(|t0| ns_to_s(log_ns.saturating_sub(t0)) >= self.cfg.rotate_s);
            if by_size || by_time {
                self.rotate()?;
            }
        }
        Ok(())
    }

    /// True once `topic` has its channel in the current segment and the
    /// live view (its schema is known).
    pub fn has_channel(&self, topic: &str) -> bool {
        self.cur.has_channel(topic) && self.live.as_ref().is_none_or(|l| l.has_channel(topic))
    }

    /// Finishes the current segment, opens the next, and deletes the oldest
    /// finished ones while they exceed the disk bound.
    fn rotate(&mut self) -> Result<()> {
        self.index += 1;
        let next_path = Self::segment_path(&self.dir, &self.cfg, self.index);
        let next = Mcap::create(&next_path)?;
        let mut old = std::mem::replace(&mut self.cur, next);
        old.writer
            .finish()
            .with_context(|| format!("finishing {}", self.cur_path.display()))?;
        drop(old);
        let size = std::fs::metadata(&self.cur_path).map_or(0, |m| m.len());
        let done = std::mem::replace(&mut self.cur_path, next_path);
        self.closed.push_back((done, size));
        if self.cfg.max_total_mb > 0.0 {
            let limit = (self.cfg.max_total_mb * 1e6) as u64;
            while self.closed.iter().map(|c| c.1).sum::<u64>() > limit {
                let Some((p, _)) = self.closed.pop_front() else {
                    break;
                };
                std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
                self.dropped.push(
                    p.file_name()
                        .map_or(String::new(), |n| n.to_string_lossy().into()),
                );
            }
        }
        Ok(())
    }

    /// Finishes the current segment, then flushes the tether's uplink and
    /// writes its report (`tether.json`).
    pub fn finish(&mut self) -> Result<()> {
        self.cur
            .writer
            .finish()
            .with_context(|| format!("finishing {}", self.cur_path.display()))?;
        if let Some(u) = self.uplink.take() {
            // The tether's failure costs the run nothing of its own
            // results: it is written down, and the run's files follow.
            let text = match u.finish() {
                Ok(r) => serde_json::to_string_pretty(&r)?,
                Err(e) => {
                    tracing::error!("{e}");
                    serde_json::json!({"error": e.to_string()}).to_string()
                }
            };
            let p = self.dir.join("tether.json");
            std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?;
        }
        Ok(())
    }
}
