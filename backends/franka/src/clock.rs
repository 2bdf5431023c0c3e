//! The robot's own time as a [`Clock`]: every robot state advances it by the milliseconds
//! its `RobotState::time` moved.
//!
//! Why: franka-sim (and a real FR3 on a loaded host) does not run at wall-clock 1 kHz; the
//! simulator ran at 0.6-0.9x real time in our measurements and paces the client. An
//! execution loop on the host's monotonic clock would compute more set-points than the robot
//! consumes and fall out of step with it. On this clock the loop's 1 ms period *is* one
//! robot cycle, so it computes exactly one set-point per cycle, whatever the wall clock does.
//!
//! The clock starts at zero and never goes back: a new connection (whose robot time starts
//! elsewhere) continues from where the last one stopped.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use async_trait::async_trait;
use fastumi_core::{Clock, Timestamp};
use tokio::sync::watch;

/// A clock driven by the robot's state stream. Cheap to clone; all clones share one time line.
///
/// `sleep_until` returns once the robot's time reaches the deadline, and also, earlier, when
/// no state has come for the arm's `state_timeout_ms` or the link has closed: a loop that
/// sleeps on this clock then wakes, and its next call to the arm reports why the robot went
/// quiet instead of waiting forever.
#[derive(Debug, Clone)]
pub struct RobotClock {
    core: Arc<ClockCore>,
}

#[derive(Debug)]
pub(crate) struct ClockCore {
    inner: Mutex<Inner>,
    now_ns: watch::Sender<u64>,
    stall: Duration,
}

#[derive(Debug, Default)]
struct Inner {
    /// The robot time of the last state of this session (ms), `None` before its first.
    last_robot_ms: Option<u64>,
    /// A session is streaming states.
    live: bool,
}

impl ClockCore {
    pub(crate) fn new(stall: Duration) -> Arc<Self> {
        Arc::new(ClockCore {
            inner: Mutex::new(Inner::default()),
            now_ns: watch::channel(0).0,
            stall,
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A new connection: its first state sets the reference without moving the clock.
    pub(crate) fn begin_session(&self) {
        let mut g = self.lock();
        g.last_robot_ms = None;
        g.live = true;
    }

    /// The connection is gone: wake every sleeper.
    pub(crate) fn end_session(&self) {
        self.lock().live = false;
        self.now_ns.send_modify(|_| {});
    }

    /// One robot state with time `robot_ms`.
    pub(crate) fn publish(&self, robot_ms: u64) {
        let mut g = self.lock();
        let step_ms = match g.last_robot_ms {
            Some(last) if robot_ms > last => robot_ms - last,
            _ => 0,
        };
        g.last_robot_ms = Some(robot_ms);
        drop(g);
        if step_ms > 0 {
            self.now_ns
                .send_modify(|t| *t = t.saturating_add(step_ms.saturating_mul(1_000_000)));
        }
    }

    fn live(&self) -> bool {
        self.lock().live
    }
}

impl RobotClock {
    pub(crate) fn new(core: Arc<ClockCore>) -> Self {
        RobotClock { core }
    }
}

#[async_trait]
impl Clock for RobotClock {
    fn now(&self) -> Timestamp {
        Timestamp::from_nanos(*self.core.now_ns.borrow())
    }

    async fn sleep_until(&self, deadline: Timestamp) {
        let mut rx = self.core.now_ns.subscribe();
        loop {
            if *rx.borrow_and_update() >= deadline.as_nanos() || !self.core.live() {
                return;
            }
            match tokio::time::timeout(self.core.stall, rx.changed()).await {
                Ok(Ok(())) => {}
                // Silent for longer than a state may be, or the sender is gone.
                _ => return,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn robot_time_moves_the_clock_and_a_new_session_continues_it() {
        let core = ClockCore::new(Duration::from_secs(5));
        let clock = RobotClock::new(core.clone());
        core.begin_session();
        core.publish(1_000);
        assert_eq!(clock.now(), Timestamp::ZERO);
        core.publish(1_003);
        assert_eq!(clock.now(), Timestamp::from_nanos(3_000_000));
        // Another connection whose robot time starts lower: no step back, no jump.
        core.begin_session();
        core.publish(7);
        core.publish(8);
        assert_eq!(clock.now(), Timestamp::from_nanos(4_000_000));
    }

    #[tokio::test]
    async fn sleepers_wake_on_robot_time_and_when_the_link_ends() {
        let core = ClockCore::new(Duration::from_secs(30));
        let clock = RobotClock::new(core.clone());
        core.begin_session();
        core.publish(0);
        let c2 = clock.clone();
        let sleeper =
            tokio::spawn(async move { c2.sleep_until(Timestamp::from_nanos(2_000_000)).await });
        tokio::task::yield_now().await;
        core.publish(1);
        tokio::task::yield_now().await;
        assert!(!sleeper.is_finished());
        core.publish(2);
        sleeper.await.unwrap();
        assert_eq!(clock.now(), Timestamp::from_nanos(2_000_000));

        let c3 = clock.clone();
        let sleeper =
            tokio::spawn(async move { c3.sleep_until(Timestamp::from_nanos(u64::MAX)).await });
        tokio::task::yield_now().await;
        core.end_session();
        sleeper.await.unwrap();
    }

    #[tokio::test(start_paused = true)]
    async fn a_silent_robot_wakes_the_sleeper_after_the_stall_time() {
        let core = ClockCore::new(Duration::from_millis(50));
        let clock = RobotClock::new(core.clone());
        core.begin_session();
        core.publish(0);
        let t0 = tokio::time::Instant::now();
        clock.sleep_until(Timestamp::from_nanos(10_000_000)).await;
        assert!(t0.elapsed() >= Duration::from_millis(50));
        assert_eq!(clock.now(), Timestamp::ZERO);
    }
}
