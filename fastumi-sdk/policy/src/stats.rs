//! What both policies count (inferences, latency) and how they wait for a first complete
//! observation.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use fastumi_sdk::clock::Timestamp;
use fastumi_sdk::execution::{ActionChunk, Observation, Percentiles};

use crate::error::{PolicyError, Result, policy_error_of};

/// How long (rig clock) a policy waits for an observation with everything its spec needs
/// (the first camera frame, the first gripper reading) before that is a fault.
pub const READY_TIMEOUT: Duration = Duration::from_secs(2);

/// Inference counts and latencies; clones share the figures.
#[derive(Debug, Clone, Default)]
pub struct PolicyStats {
    inner: Arc<Mutex<Inner>>,
}

#[derive(Debug, Default)]
struct Inner {
    latency_ms: Vec<f64>,
    not_ready: u64,
}

impl PolicyStats {
    /// Records one inference's wall time (observation in to chunk out).
    pub fn record(&self, took: Duration) {
        if let Ok(mut i) = self.inner.lock() {
            i.latency_ms.push(took.as_secs_f64() * 1e3);
        }
    }

    fn not_ready(&self) {
        if let Ok(mut i) = self.inner.lock() {
            i.not_ready += 1;
        }
    }

    /// Inferences that produced a chunk.
    pub fn inferences(&self) -> usize {
        self.inner.lock().map(|i| i.latency_ms.len()).unwrap_or(0)
    }

    /// Observations answered with an empty chunk because they lacked a part the spec needs.
    pub fn not_ready_count(&self) -> u64 {
        self.inner.lock().map(|i| i.not_ready).unwrap_or(0)
    }

    /// The latest inference's latency (ms).
    pub fn last_ms(&self) -> Option<f64> {
        self.inner
            .lock()
            .ok()
            .and_then(|i| i.latency_ms.last().copied())
    }

    /// Latency percentiles (ms).
    pub fn latency_ms(&self) -> Percentiles {
        self.inner
            .lock()
            .map(|i| Percentiles::of(&i.latency_ms))
            .unwrap_or_default()
    }
}

/// Answers "not yet" (an empty chunk: the loop asks again) while the observation lacks
/// what the spec needs, for at most [`READY_TIMEOUT`]; then the lack is the error.
#[derive(Debug, Default)]
pub(crate) struct Readiness {
    waiting_since: Option<Timestamp>,
    stats: Option<PolicyStats>,
}

impl Readiness {
    pub(crate) fn counting(stats: PolicyStats) -> Self {
        Readiness {
            waiting_since: None,
            stats: Some(stats),
        }
    }

    pub(crate) fn check<T>(&mut self, obs: &Observation, r: Result<T>) -> Result<Option<T>> {
        match r {
            Ok(v) => {
                self.waiting_since = None;
                Ok(Some(v))
            }
            Err(e)
                if matches!(
                    policy_error_of(&e),
                    Some(PolicyError::MissingObservation(_))
                ) =>
            {
                let now = obs.time();
                let since = *self.waiting_since.get_or_insert(now);
                if now.saturating_since(since) > READY_TIMEOUT {
                    return Err(e);
                }
                if let Some(s) = &self.stats {
                    s.not_ready();
                }
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }

    pub(crate) fn empty_chunk(obs: &Observation) -> ActionChunk {
        ActionChunk {
            observed_at: obs.time(),
            reference: None,
            actions: Vec::new(),
        }
    }
}
