//! The live view's side of the recording: every message recorded is offered
//! to the live server (`netinspect-live`), decimated in wall time (`[live]`).

use super::mcap::{schema_for, Msg};
use crate::overlay;
use anyhow::Result;
use shared_types::topic;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// The live server and what was last sent on each channel.
pub(super) struct LiveTap {
    pub server: netinspect_live::Server,
    ids: BTreeMap<String, u32>,
    last_sent: BTreeMap<String, Instant>,
    min_gap: Duration,
    min_frame_gap: Duration,
    /// Ping time of the last frame sent live (its metadata and annotations follow it).
    frame_stamp_ns: Option<u64>,
    frame_sent_at: Option<Instant>,
}

impl LiveTap {
    pub fn start(cfg: &netinspect_config::LiveConfig, run: &str) -> Result<Self> {
        let server = netinspect_live::Server::start(netinspect_live::Options {
            bind: cfg.bind.clone(),
            max_clients: cfg.max_clients as usize,
            client_queue: cfg.client_queue as usize,
            name: format!("netinspect {run}"),
        })?;
        Ok(Self {
            server,
            ids: BTreeMap::new(),
            last_sent: BTreeMap::new(),
            min_gap: Duration::from_secs_f64(1.0 / cfg.max_channel_hz),
            min_frame_gap: Duration::from_secs_f64(1.0 / cfg.max_frame_hz),
            frame_stamp_ns: None,
            frame_sent_at: None,
        })
    }

    pub fn has_channel(&self, topic: &str) -> bool {
        self.ids.contains_key(topic)
    }

    pub fn offer(&mut self, m: &Msg) {
        let (topic, stamp_ns) = (m.topic, m.stamp_ns);
        let id = match self.ids.get(topic) {
            Some(id) => *id,
            None => {
                let id = self.server.channel(
                    &format!("/{topic}"),
                    m.schema_name,
                    &schema_for(m.schema_name, m.v),
                );
                self.ids.insert(topic.to_string(), id);
                id
            }
        };
        let now = Instant::now();
        let due = match topic {
            // The frame group: the metadata comes first and decides (also
            // when nobody subscribed to the metadata itself).
            "sonar/frame_meta" => {
                let due = self
                    .frame_sent_at
                    .is_none_or(|t| now.duration_since(t) >= self.min_frame_gap);
                if due {
                    self.frame_sent_at = Some(now);
                    self.frame_stamp_ns = Some(stamp_ns);
                }
                due
            }
            t if t == topic::SONAR_FRAME || t == overlay::ANNOTATIONS_TOPIC => {
                self.frame_stamp_ns == Some(stamp_ns)
            }
            t if t == topic::EVENTS || t == topic::DEADLINE_MISS => true,
            _ if !self.server.subscribed(id) => false,
            _ => {
                let due = self
                    .last_sent
                    .get(topic)
                    .is_none_or(|t| now.duration_since(*t) >= self.min_gap);
                if due {
                    self.last_sent.insert(topic.to_string(), now);
                }
                due
            }
        };
        // (`publish` copies nothing for a channel nobody subscribed to.)
        if due {
            self.server.publish(id, m.log_ns, m.data);
        }
    }
}
