//! The live view's side of the recording: every message recorded is offered
//! to the live server (`netinspect-live`), decimated in wall time (`[live]`).

use super::decimate::Decimator;
use super::mcap::{schema_for, Msg};
use anyhow::Result;
use std::collections::BTreeMap;
use std::time::Instant;

/// The live server and what was last sent on each channel.
pub(super) struct LiveTap {
    pub server: netinspect_live::Server,
    ids: BTreeMap<String, u32>,
    decimator: Decimator,
    started: Instant,
}

impl LiveTap {
    pub fn start(cfg: &netinspect_config::LiveConfig, run: &str) -> Result<Self> {
        let server = netinspect_live::Server::start(netinspect_live::Options {
            bind: cfg.bind.clone(),
            max_clients: cfg.max_clients as usize,
            client_queue: cfg.client_queue as usize,
            name: format!("netinspect {run}"),
            farm: false,
        })?;
        Ok(Self {
            server,
            ids: BTreeMap::new(),
            decimator: Decimator::new(cfg.max_channel_hz, cfg.max_frame_hz),
            started: Instant::now(),
        })
    }

    pub fn has_channel(&self, topic: &str) -> bool {
        self.ids.contains_key(topic)
    }

    pub fn offer(&mut self, m: &Msg) {
        let id = match self.ids.get(m.topic) {
            Some(id) => *id,
            None => {
                let id = self.server.channel(
                    &format!("/{}", m.topic),
                    m.schema_name,
                    &schema_for(m.schema_name, m.v),
                );
                self.ids.insert(m.topic.to_string(), id);
                id
            }
        };
        let now_ns = self.started.elapsed().as_nanos() as u64;
        let wanted = self.server.subscribed(id);
        // (`publish` copies nothing for a channel nobody subscribed to.)
        if self.decimator.due(m.topic, m.stamp_ns, now_ns, wanted) {
            self.server.publish(id, m.log_ns, m.data);
        }
    }
}
