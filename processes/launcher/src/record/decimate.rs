//! Which recorded messages go on to a viewer: sonar frames at most every
//! `1 / max_frame_hz` (the frame's metadata decides, its image and
//! annotations follow the same ping), any other periodic channel at most
//! every `1 / max_channel_hz`, events and deadline misses always. The clock
//! is the caller's: wall time for the live view, run time for the tether.

use crate::overlay;
use shared_types::topic;
use std::collections::BTreeMap;

/// The decimation state of one viewer.
pub(super) struct Decimator {
    last_sent_ns: BTreeMap<String, u64>,
    min_gap_ns: u64,
    min_frame_gap_ns: u64,
    /// Ping time of the last frame let through.
    frame_stamp_ns: Option<u64>,
    frame_sent_ns: Option<u64>,
}

/// The topic that decides for the frame group.
pub(super) const FRAME_META: &str = "sonar/frame_meta";

impl Decimator {
    pub fn new(max_channel_hz: f64, max_frame_hz: f64) -> Self {
        Self {
            last_sent_ns: BTreeMap::new(),
            min_gap_ns: (1e9 / max_channel_hz) as u64,
            min_frame_gap_ns: (1e9 / max_frame_hz) as u64,
            frame_stamp_ns: None,
            frame_sent_ns: None,
        }
    }

    /// Whether the message of `topic` stamped `stamp_ns` goes at `now_ns`.
    /// `wanted`: whether anyone wants a periodic channel's message now (a
    /// message nobody wants does not use up its channel's slot).
    pub fn due(&mut self, topic: &str, stamp_ns: u64, now_ns: u64, wanted: bool) -> bool {
        match topic {
            // The frame group: the metadata comes first and decides (also
            // when nobody wants the metadata itself).
            FRAME_META => {
                let due = self
                    .frame_sent_ns
                    .is_none_or(|t| now_ns.saturating_sub(t) >= self.min_frame_gap_ns);
                if due {
                    self.frame_sent_ns = Some(now_ns);
                    self.frame_stamp_ns = Some(stamp_ns);
                }
                due
            }
            t if t == topic::SONAR_FRAME || t == overlay::ANNOTATIONS_TOPIC => {
                self.frame_stamp_ns == Some(stamp_ns)
            }
            t if t == topic::EVENTS || t == topic::DEADLINE_MISS => true,
            _ if !wanted => false,
            _ => {
                let due = self
                    .last_sent_ns
                    .get(topic)
                    .is_none_or(|t| now_ns.saturating_sub(*t) >= self.min_gap_ns);
                if due {
                    self.last_sent_ns.insert(topic.to_string(), now_ns);
                }
                due
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_follow_their_metadata_and_events_always_go() {
        let mut d = Decimator::new(2.0, 0.5);
        let s = 1_000_000_000u64;
        // Frame at 0 s goes with its image; the one at 0.8 s does not; 2.4 s does.
        assert!(d.due(FRAME_META, 0, 0, true));
        assert!(d.due(topic::SONAR_FRAME, 0, 0, true));
        assert!(!d.due(FRAME_META, 8 * s / 10, 8 * s / 10, true));
        assert!(!d.due(topic::SONAR_FRAME, 8 * s / 10, 8 * s / 10, true));
        assert!(d.due(FRAME_META, 24 * s / 10, 24 * s / 10, false));
        assert!(d.due(overlay::ANNOTATIONS_TOPIC, 24 * s / 10, 24 * s / 10, false));
        // Periodic channels at 2 Hz; unwanted ones keep their slot.
        assert!(d.due(topic::NAV_STATE, 0, 0, true));
        assert!(!d.due(topic::NAV_STATE, 0, s / 10, true));
        assert!(!d.due(topic::REFERENCES, 0, 0, false));
        assert!(d.due(topic::REFERENCES, 0, s / 10, true));
        assert!(d.due(topic::NAV_STATE, 0, s / 2, true));
        assert!(d.due(topic::EVENTS, 0, s / 2, false));
        assert!(d.due(topic::DEADLINE_MISS, 0, s / 2, false));
    }
}
