//! The tether's side of the recording (issue 34): every message recorded is
//! offered to the uplink (`netinspect-tether`), decimated in run time
//! (`[tether]`), so the same scenario and seed offer the same messages.
//! The uplink's own thread does the rest (frame size, compression, budget,
//! Zenoh); `offer` never waits.

use super::decimate::Decimator;
use super::mcap::{schema_for, Msg};
use anyhow::{Context, Result};
use crossbeam_channel::Sender;
use netinspect_config::TetherConfig;
use netinspect_tether::uplink::{Command, Offer, Uplink, UplinkOptions, UplinkReport};
use shared_types::topic;
use std::collections::BTreeSet;
use std::time::Duration;

/// The uplink and what it was offered.
pub(super) struct UplinkTap {
    uplink: Uplink,
    announced: BTreeSet<String>,
    decimator: Decimator,
}

impl UplinkTap {
    pub fn start(cfg: &TetherConfig, run: &str, commands: Sender<Command>) -> Result<Self> {
        let vehicle = if cfg.vehicle.is_empty() {
            run.to_string()
        } else {
            cfg.vehicle.clone()
        };
        let uplink = Uplink::start(UplinkOptions {
            vehicle: vehicle.clone(),
            endpoints: netinspect_tether::Endpoints {
                connect: cfg.connect.clone(),
                listen: cfg.listen.clone(),
                zenoh_config: cfg.zenoh_config.clone(),
            },
            budget_bytes_per_s: cfg.budget_kb_per_s * 1e3,
            buffer_bytes: (cfg.buffer_mb * 1e6) as usize,
            queue: cfg.queue as usize,
            frame_max_bytes: (cfg.frame_max_kb * 1e3) as usize,
            zstd_level: cfg.zstd_level as i32,
            flush_timeout: Duration::from_secs_f64(cfg.flush_timeout_s),
            always: vec![topic::EVENTS.into(), topic::DEADLINE_MISS.into()],
            frame_topic: topic::SONAR_FRAME.into(),
            commands: Some(commands),
            events_topic: topic::EVENTS.into(),
            hold_on_loss_after: (cfg.on_loss == "hold")
                .then(|| Duration::from_secs_f64(cfg.hold_after_s)),
        })
        .with_context(|| format!("starting the tether's uplink as vehicle `{vehicle}`"))?;
        Ok(Self {
            uplink,
            announced: BTreeSet::new(),
            decimator: Decimator::new(cfg.max_channel_hz, cfg.max_frame_hz),
        })
    }

    pub fn offer(&mut self, m: &Msg) {
        // The lockstep barrier's ticks are the stack's own business.
        if m.topic == topic::TICK {
            return;
        }
        // Health is one message per loop per run second: decimated by its
        // topic, the first loop's would crowd out the others'. It goes as
        // it comes.
        if m.topic != topic::HEALTH && !self.decimator.due(m.topic, m.stamp_ns, m.log_ns, true) {
            return;
        }
        // The schema goes with a topic's first message the uplink queued
        // (one the full queue dropped does not count).
        let schema = if self.announced.contains(m.topic) {
            None
        } else {
            serde_json::to_vec(&schema_for(m.schema_name, m.v)).ok()
        };
        let announces = schema.is_some();
        let queued = self.uplink.offer(Offer {
            topic: m.topic.to_string(),
            schema_name: m.schema_name.to_string(),
            schema,
            data: m.data.to_vec(),
            stamp_ns: m.stamp_ns,
            log_ns: m.log_ns,
        });
        if queued && announces {
            self.announced.insert(m.topic.to_string());
        }
    }

    /// Flushes the uplink (waiting at most `tether.flush_timeout_s` for the
    /// topside's last acknowledgement) and returns its report.
    pub fn finish(self) -> Result<UplinkReport> {
        Ok(self.uplink.finish()?)
    }
}
