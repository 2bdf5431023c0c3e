//! Time, injected: every loop receives a [`Clock`] instead of reading the system time.
//!
//! - [`MonotonicClock`]: the host's monotonic clock, for real devices.
//! - [`SimClock`]: a simulated clock. In manual mode tests move it with
//!   [`SimClock::advance`]; in auto mode it follows Tokio's clock, which, in a runtime built
//!   by [`sim_runtime`], jumps straight to the next timer whenever every task is waiting, so a
//!   60 s session runs in the time its computation takes.
//!
//! Timestamps are [`Timestamp`]s: nanoseconds since the clock's own epoch (its creation), a
//! single time base shared by every device in a rig. Samples keep the device's own clock
//! next to it (see [`crate::Stamped`]).

use std::fmt;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use async_trait::async_trait;
use serde::{Deserialize, Serialize};

/// A point on a clock's time line: nanoseconds since the clock's epoch.
#[derive(Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Timestamp(u64);

impl Timestamp {
    /// The epoch.
    pub const ZERO: Timestamp = Timestamp(0);

    /// From nanoseconds.
    pub const fn from_nanos(nanos: u64) -> Self {
        Timestamp(nanos)
    }

    /// From seconds; negative and non-finite values clamp to zero.
    pub fn from_secs_f64(secs: f64) -> Self {
        if secs.is_finite() && secs > 0.0 {
            Timestamp((secs * 1e9).round() as u64)
        } else {
            Timestamp(0)
        }
    }

    /// Nanoseconds since the epoch.
    pub const fn as_nanos(self) -> u64 {
        self.0
    }

    /// Seconds since the epoch.
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// Time elapsed since `earlier` (zero if `earlier` is later).
    pub fn saturating_since(self, earlier: Timestamp) -> Duration {
        Duration::from_nanos(self.0.saturating_sub(earlier.0))
    }

    /// Signed difference `self - other` in seconds.
    pub fn secs_since(self, other: Timestamp) -> f64 {
        (self.0 as i128 - other.0 as i128) as f64 * 1e-9
    }
}

impl std::ops::Add<Duration> for Timestamp {
    type Output = Timestamp;
    fn add(self, rhs: Duration) -> Timestamp {
        Timestamp(
            self.0
                .saturating_add(rhs.as_nanos().min(u64::MAX as u128) as u64),
        )
    }
}

impl std::ops::Sub<Duration> for Timestamp {
    type Output = Timestamp;
    fn sub(self, rhs: Duration) -> Timestamp {
        Timestamp(
            self.0
                .saturating_sub(rhs.as_nanos().min(u64::MAX as u128) as u64),
        )
    }
}

impl fmt::Debug for Timestamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:.6}s", self.as_secs_f64())
    }
}

impl fmt::Display for Timestamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:.6}s", self.as_secs_f64())
    }
}

/// A source of time for loops and devices.
///
/// # Implementing this trait
/// `now` must be monotonic (never go back) and cheap: loops call it every cycle.
/// `sleep_until` returns at or after `deadline` on this clock's time line, and returns at
/// once if the deadline has passed.
#[async_trait]
pub trait Clock: Send + Sync + fmt::Debug {
    /// The current time.
    fn now(&self) -> Timestamp;
    /// Waits until `deadline`.
    async fn sleep_until(&self, deadline: Timestamp);
    /// Waits for `d`.
    async fn sleep(&self, d: Duration) {
        let deadline = self.now() + d;
        self.sleep_until(deadline).await;
    }
}

#[async_trait]
impl<C: Clock + ?Sized> Clock for Arc<C> {
    fn now(&self) -> Timestamp {
        (**self).now()
    }
    async fn sleep_until(&self, deadline: Timestamp) {
        (**self).sleep_until(deadline).await
    }
}

/// The host's monotonic clock; its epoch is the moment it was created.
#[derive(Debug, Clone)]
pub struct MonotonicClock {
    epoch: std::time::Instant,
}

impl MonotonicClock {
    /// A clock whose epoch is now.
    pub fn new() -> Self {
        MonotonicClock {
            epoch: std::time::Instant::now(),
        }
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

#[async_trait]
impl Clock for MonotonicClock {
    fn now(&self) -> Timestamp {
        Timestamp::from_nanos(self.epoch.elapsed().as_nanos() as u64)
    }
    async fn sleep_until(&self, deadline: Timestamp) {
        let target = self.epoch + Duration::from_nanos(deadline.as_nanos());
        tokio::time::sleep_until(tokio::time::Instant::from_std(target)).await;
    }
}

#[derive(Debug)]
enum SimMode {
    /// Time moves only when a test calls `advance`.
    Manual {
        now: Mutex<Timestamp>,
        changed: tokio::sync::watch::Sender<Timestamp>,
    },
    /// Time is Tokio's, which a paused runtime advances to the next timer when idle.
    Auto { epoch: tokio::time::Instant },
}

/// A simulated clock, shared by cloning.
#[derive(Debug, Clone)]
pub struct SimClock {
    mode: Arc<SimMode>,
}

impl SimClock {
    /// A clock at zero that moves only when [`advance`](Self::advance) is called.
    pub fn manual() -> Self {
        let (changed, _) = tokio::sync::watch::channel(Timestamp::ZERO);
        SimClock {
            mode: Arc::new(SimMode::Manual {
                now: Mutex::new(Timestamp::ZERO),
                changed,
            }),
        }
    }

    /// A clock that follows Tokio's time, starting at zero now. Inside a runtime from
    /// [`sim_runtime`] time is paused and jumps to the next timer whenever all tasks wait,
    /// so simulated sessions run faster than real time and deterministically. It must be
    /// created inside that runtime.
    pub fn auto() -> Self {
        SimClock {
            mode: Arc::new(SimMode::Auto {
                epoch: tokio::time::Instant::now(),
            }),
        }
    }

    /// Moves a manual clock forward by `d`, waking every sleeper whose deadline passed.
    /// On an auto clock this does nothing: use `tokio::time::advance` there.
    pub fn advance(&self, d: Duration) {
        if let SimMode::Manual { now, changed } = &*self.mode {
            let mut guard = now.lock().unwrap_or_else(|p| p.into_inner());
            *guard = *guard + d;
            let t = *guard;
            drop(guard);
            changed.send_replace(t);
        }
    }

    /// Moves a manual clock to `t` if `t` is later than now.
    pub fn advance_to(&self, t: Timestamp) {
        let now = self.now();
        if t > now {
            self.advance(t.saturating_since(now));
        }
    }
}

#[async_trait]
impl Clock for SimClock {
    fn now(&self) -> Timestamp {
        match &*self.mode {
            SimMode::Manual { now, .. } => *now.lock().unwrap_or_else(|p| p.into_inner()),
            SimMode::Auto { epoch } => {
                Timestamp::from_nanos(epoch.elapsed().as_nanos().min(u64::MAX as u128) as u64)
            }
        }
    }

    async fn sleep_until(&self, deadline: Timestamp) {
        match &*self.mode {
            SimMode::Manual { changed, .. } => {
                let mut rx = changed.subscribe();
                loop {
                    if *rx.borrow_and_update() >= deadline {
                        return;
                    }
                    if rx.changed().await.is_err() {
                        return;
                    }
                }
            }
            SimMode::Auto { epoch } => {
                tokio::time::sleep_until(*epoch + Duration::from_nanos(deadline.as_nanos())).await
            }
        }
    }
}

/// A single-threaded Tokio runtime with paused time, for running simulated rigs faster than
/// real time with [`SimClock::auto`]. Heavy work handed to `spawn_blocking` holds the clock
/// still until it finishes, so a slow consumer shows up as low throughput, never as a
/// simulated drop.
pub fn sim_runtime() -> std::io::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_convert_and_order() {
        let t = Timestamp::from_secs_f64(1.5);
        assert_eq!(t.as_nanos(), 1_500_000_000);
        assert_eq!(
            t + Duration::from_millis(500),
            Timestamp::from_secs_f64(2.0)
        );
        assert_eq!(Timestamp::from_secs_f64(f64::NAN), Timestamp::ZERO);
        assert!((t.secs_since(Timestamp::from_secs_f64(2.0)) + 0.5).abs() < 1e-12);
    }

    #[tokio::test]
    async fn manual_clock_wakes_sleepers_when_advanced() {
        let clock = SimClock::manual();
        let c2 = clock.clone();
        let sleeper = tokio::spawn(async move {
            c2.sleep_until(Timestamp::from_secs_f64(1.0)).await;
            c2.now()
        });
        tokio::task::yield_now().await;
        assert!(!sleeper.is_finished());
        clock.advance(Duration::from_millis(400));
        tokio::task::yield_now().await;
        assert!(!sleeper.is_finished());
        clock.advance(Duration::from_millis(600));
        let woke_at = sleeper.await.unwrap();
        assert_eq!(woke_at, Timestamp::from_secs_f64(1.0));
    }

    #[test]
    fn auto_clock_runs_a_minute_faster_than_real_time() {
        let rt = sim_runtime().unwrap();
        let wall = std::time::Instant::now();
        let simulated = rt.block_on(async {
            let clock = SimClock::auto();
            for _ in 0..600 {
                clock.sleep(Duration::from_millis(100)).await;
            }
            clock.now()
        });
        assert!(simulated >= Timestamp::from_secs_f64(60.0));
        assert!(wall.elapsed() < Duration::from_secs(1));
    }
}
