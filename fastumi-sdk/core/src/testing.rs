//! Helpers for tests of device backends against their loopback simulators.
//!
//! A loopback test on a shared machine cannot count on a fixed sleep: under load a reader
//! task may run tens of milliseconds late, so "sleep 10 ms, then the link is reported down"
//! fails now and then although the backend is right. Wait for the condition instead, with a
//! bound generous enough for a loaded CI host, and measure latencies in benchmarks.

pub mod conformance;

use std::future::Future;
use std::time::{Duration, Instant};

use crate::error::{Error, Result};

/// How long [`eventually`] waits by default: long against any loopback reaction time, short
/// against a test run.
pub const EVENTUALLY: Duration = Duration::from_secs(5);

/// A bounded wait for a loop that polls a condition itself, for probes that need `&mut`
/// access (most [`Arm`](crate::Arm) calls), which a closure given to [`eventually`] cannot
/// lend out.
///
/// ```
/// # use std::time::Duration;
/// # use fastumi_core::testing::Patience;
/// # tokio::runtime::Builder::new_current_thread().enable_time().build().unwrap().block_on(async {
/// let mut polls = 0;
/// let mut patience = Patience::new("three polls", Duration::from_secs(1));
/// while polls < 3 {
///     polls += 1;
///     patience.tick().await.unwrap();
/// }
/// # });
/// ```
#[derive(Debug, Clone)]
pub struct Patience {
    what: String,
    within: Duration,
    start: Instant,
}

impl Patience {
    /// Starts the clock on a wait for `what`, bounded by `within`.
    pub fn new(what: impl Into<String>, within: Duration) -> Self {
        Self {
            what: what.into(),
            within,
            start: Instant::now(),
        }
    }

    /// Sleeps about a millisecond before the next poll, or gives [`Error::Timeout`] naming
    /// the wait when its bound has passed (after at least one poll past the bound).
    pub async fn tick(&mut self) -> Result<()> {
        if self.start.elapsed() > self.within {
            return Err(Error::Timeout {
                op: format!("waiting for {}", self.what),
                after: self.within,
            });
        }
        tokio::time::sleep(Duration::from_millis(1)).await;
        Ok(())
    }

    /// Time since the wait began.
    pub fn elapsed(&self) -> Duration {
        self.start.elapsed()
    }
}

/// Polls `probe` (about once a millisecond) until it returns `Some`, and returns that value.
///
/// Gives [`Error::Timeout`] naming `what` when `within` passes first. The probe runs at least
/// once, and once more after the bound, so a condition that became true while the host was
/// busy is still seen.
///
/// ```
/// # use std::time::Duration;
/// # use fastumi_core::testing::eventually;
/// # tokio::runtime::Builder::new_current_thread().enable_time().build().unwrap().block_on(async {
/// let start = std::time::Instant::now();
/// let waited = eventually("20 ms to pass", Duration::from_secs(1), || async {
///     (start.elapsed() >= Duration::from_millis(20)).then(|| start.elapsed())
/// })
/// .await
/// .unwrap();
/// assert!(waited >= Duration::from_millis(20));
/// # });
/// ```
pub async fn eventually<T, F, Fut>(what: &str, within: Duration, mut probe: F) -> Result<T>
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Option<T>>,
{
    let mut patience = Patience::new(what, within);
    loop {
        if let Some(v) = probe().await {
            return Ok(v);
        }
        patience.tick().await?;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_condition_that_never_holds_is_a_timeout_naming_it() {
        let e = eventually("the moon", Duration::from_millis(20), || async {
            None::<()>
        })
        .await
        .unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::Timeout);
        assert!(e.to_string().contains("waiting for the moon"), "{e}");
    }

    #[tokio::test]
    async fn the_first_value_is_returned() {
        let mut n = 0;
        let got = eventually("three polls", Duration::from_secs(1), || {
            n += 1;
            let v = n;
            async move { (v >= 3).then_some(v) }
        })
        .await
        .unwrap();
        assert_eq!(got, 3);
    }
}
