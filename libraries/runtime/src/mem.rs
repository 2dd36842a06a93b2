//! The in-memory transport: the semantics of the shared-memory services
//! (one queue per subscriber, bounded, the oldest sample dropped on overflow;
//! `history` samples for a late subscriber) inside one process, so that a
//! node's per-tick logic runs in a unit test exactly as in the stack, with
//! no iceoryx2 service and no file in `/dev/shm` (as dora's `init_testing`).
//!
//! A [`MemBus`] is shared by every [`crate::RunContext::in_memory`] of one
//! test; the test plays the other processes with its own publishers and
//! subscribers on the same bus (see [`crate::testing`]).

use std::any::Any;
use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard, Weak};

/// One published sample, shared by every subscriber that received it.
pub(crate) type Item = Arc<dyn Any + Send + Sync>;

/// A subscriber's queue.
pub(crate) type Queue = Arc<Mutex<VecDeque<Item>>>;

#[derive(Default)]
struct TopicState {
    subscribers: Vec<(Weak<Mutex<VecDeque<Item>>>, usize)>,
    history: VecDeque<Item>,
}

/// An in-memory message bus (cheap to clone: every clone is the same bus).
#[derive(Clone, Default)]
pub struct MemBus {
    topics: Arc<Mutex<HashMap<String, TopicState>>>,
}

/// Poisoning only says another test thread panicked while holding the lock;
/// the queues themselves are always consistent.
pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl MemBus {
    /// A new, empty bus.
    pub fn new() -> Self {
        Self::default()
    }

    /// A subscriber queue on `topic` holding at most `buffer` samples,
    /// primed with the topic's history.
    pub(crate) fn subscribe(&self, topic: &str, buffer: usize) -> Queue {
        let mut topics = lock(&self.topics);
        let t = topics.entry(topic.to_string()).or_default();
        let q: Queue = Arc::new(Mutex::new(t.history.iter().cloned().collect()));
        t.subscribers.push((Arc::downgrade(&q), buffer.max(1)));
        q
    }

    /// Delivers `item` to every live subscriber of `topic` and keeps the
    /// newest `history` items for later subscribers.
    pub(crate) fn publish(&self, topic: &str, item: Item, history: usize) {
        let mut topics = lock(&self.topics);
        let t = topics.entry(topic.to_string()).or_default();
        t.subscribers.retain(|(w, _)| w.strong_count() > 0);
        for (w, buffer) in &t.subscribers {
            if let Some(q) = w.upgrade() {
                let mut q = lock(&q);
                if q.len() >= *buffer {
                    q.pop_front();
                }
                q.push_back(item.clone());
            }
        }
        if history > 0 {
            if t.history.len() >= history {
                t.history.pop_front();
            }
            t.history.push_back(item);
        }
    }
}
