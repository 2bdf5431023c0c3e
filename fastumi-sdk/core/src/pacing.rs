//! Precise periodic timing for streaming loops and their benchmarks.
//!
//! [`Pacer`] wakes a loop at absolute deadlines `origin + k x period` (no drift: a late
//! cycle does not push the later ones). Tokio's timer has 1 ms steps, too coarse at 1 kHz,
//! so inside a multi-threaded runtime the pacer leaves the async scheduler for the wait
//! (`block_in_place`: the worker's other tasks move to another thread), sleeps on the OS's
//! high-resolution timer until `spin` before the deadline, then spins to it. On a
//! current-thread runtime it falls back to Tokio's timer and yields until the deadline.
//!
//! [`sustain`] streams one cycle per deadline and counts missed cycles; [`Latency`],
//! [`tcp_ping_pong`] and [`load_average`] are the other pieces the backends' loopback
//! benchmarks (`fastumi bench xarm|ur`) share.

use std::time::{Duration, Instant};

use serde::Serialize;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use crate::clock::Timestamp;
use crate::error::{Error, ErrorKind, Result};

/// A deadline the pacer woke for.
#[derive(Debug, Clone, Copy)]
pub struct Tick {
    /// Index of the deadline (`origin + index x period`).
    pub index: u64,
    /// The deadline.
    pub deadline: Instant,
    /// How long after the deadline the wait returned.
    pub late: Duration,
}

/// Absolute periodic deadlines with a precise wait (see the module docs).
#[derive(Debug, Clone)]
pub struct Pacer {
    period: Duration,
    origin: Instant,
    next: u64,
    spin: Duration,
}

impl Pacer {
    /// Deadlines every `period` from one period after now; the last `spin` before each is
    /// spent spinning (200 µs is plenty on Linux; 0 sleeps all the way).
    pub fn new(period: Duration, spin: Duration) -> Self {
        Pacer {
            period,
            origin: Instant::now() + period,
            next: 0,
            spin,
        }
    }

    /// The period.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// Deadline `index`.
    pub fn deadline(&self, index: u64) -> Instant {
        self.origin + self.period.mul_f64(index as f64)
    }

    /// Waits for the next deadline and returns it.
    pub async fn wait(&mut self) -> Tick {
        let index = self.next;
        self.next += 1;
        let deadline = self.deadline(index);
        let multi = tokio::runtime::Handle::try_current()
            .is_ok_and(|h| h.runtime_flavor() == tokio::runtime::RuntimeFlavor::MultiThread);
        if multi {
            let spin = self.spin;
            tokio::task::block_in_place(|| wait_blocking(deadline, spin));
        } else {
            let early = deadline.checked_sub(Duration::from_micros(1500));
            if let Some(early) = early.filter(|e| *e > Instant::now()) {
                tokio::time::sleep_until(early.into()).await;
            }
            while Instant::now() < deadline {
                tokio::task::yield_now().await;
            }
        }
        Tick {
            index,
            deadline,
            late: Instant::now().saturating_duration_since(deadline),
        }
    }

    /// Skips every deadline already past at `now` (after a late cycle) and returns how
    /// many were skipped; the next [`wait`](Self::wait) is for the first future one.
    pub fn skip_past(&mut self, now: Instant) -> u64 {
        let mut skipped = 0;
        while self.deadline(self.next) <= now {
            self.next += 1;
            skipped += 1;
        }
        skipped
    }
}

/// Sleeps on the OS timer until `spin` before `deadline`, then spins to it.
fn wait_blocking(deadline: Instant, spin: Duration) {
    let now = Instant::now();
    if let Some(sleep) = deadline
        .checked_sub(spin)
        .and_then(|wake| wake.checked_duration_since(now))
    {
        std::thread::sleep(sleep);
    }
    while Instant::now() < deadline {
        std::hint::spin_loop();
    }
}

/// Tokio's timer step: a timer fires on the first millisecond tick at or after its deadline.
pub const TOKIO_TIMER_STEP: Duration = Duration::from_millis(1);

/// Awaits `fut`, but no later than `due`, to well under Tokio's 1 ms timer step: the
/// coarse timer is armed one step early, and the last stretch polls `fut` while yielding to
/// the scheduler. `None` when `due` passed first (and `fut` is dropped). A watchdog built on
/// it fires within microseconds of its deadline on an unloaded host, where a plain
/// `timeout_at` is up to 1 ms late (half a period of a 500 Hz stream).
pub async fn before_deadline<F: std::future::Future>(due: Instant, fut: F) -> Option<F::Output> {
    let mut fut = std::pin::pin!(fut);
    if let Some(early) = due.checked_sub(TOKIO_TIMER_STEP) {
        if early > Instant::now() {
            if let Ok(v) = tokio::time::timeout_at(early.into(), &mut fut).await {
                return Some(v);
            }
        }
    }
    loop {
        // One poll of `fut` (its waker registered), then a yield to the scheduler: what a
        // biased `select!` against `yield_now` does, without tokio's macros in the core.
        let polled = std::future::poll_fn(|cx| std::task::Poll::Ready(fut.as_mut().poll(cx))).await;
        if let std::task::Poll::Ready(v) = polled {
            return Some(v);
        }
        tokio::task::yield_now().await;
        if Instant::now() >= due {
            return None;
        }
    }
}

/// Median, 99th percentile and maximum of a latency sample (µs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Latency {
    /// Samples.
    pub n: usize,
    /// Median (µs).
    pub median_us: f64,
    /// 99th percentile (µs).
    pub p99_us: f64,
    /// Maximum (µs).
    pub max_us: f64,
}

impl Latency {
    /// The statistics of `us` (microseconds; zeros when empty).
    pub fn of(mut us: Vec<f64>) -> Self {
        if us.is_empty() {
            return Latency::default();
        }
        us.sort_by(f64::total_cmp);
        let last = us.len() - 1;
        let at = |p: f64| {
            let i = ((last as f64) * p).round() as usize;
            us.get(i.min(last)).copied().unwrap_or(0.0)
        };
        Latency {
            n: us.len(),
            median_us: at(0.5),
            p99_us: at(0.99),
            max_us: us.get(last).copied().unwrap_or(0.0),
        }
    }
}

/// Streaming at one rate.
#[derive(Debug, Clone, Serialize)]
pub struct RateRun {
    /// Rate (Hz).
    pub rate_hz: f64,
    /// Cycles run.
    pub cycles: usize,
    /// Missed cycles: the cycle's command + state round trip was not done before the next
    /// deadline.
    pub missed: usize,
    /// Deadlines that passed while a late cycle still ran (no cycle was started for them).
    pub skipped_deadlines: usize,
    /// The command + state round trip of each cycle.
    pub round_trip: Latency,
    /// How late the pacer woke for each deadline (the host's scheduling).
    pub wake_late: Latency,
    /// Backend-specific misses seen by the peer (e.g. the simulator applied consecutive
    /// set-points more than 1.5 periods apart), if the backend counts them.
    pub peer_gaps: Option<usize>,
}

impl RateRun {
    /// Missed cycles of any kind.
    pub fn all_missed(&self) -> usize {
        self.missed + self.peer_gaps.unwrap_or(0)
    }
}

/// How soon a backend's watchdog noticed a silent state stream, over several trials (the
/// simulator stalls its stream; the client's reader must give up by itself and stop the
/// arm). Built by each backend's benchmark; `fastumi bench xarm|ur` prints it.
#[derive(Debug, Clone, Default, Serialize)]
pub struct StallDetection {
    /// The stream's period.
    pub period: Duration,
    /// The watchdog's allowed gap (expected arrival + slack).
    pub deadline: Duration,
    /// Per trial: from the last state message to the reader giving up.
    pub latencies: Vec<Duration>,
    /// Trials not counted because the watchdog tripped before the stall (a scheduling gap
    /// on the host longer than the deadline).
    pub false_trips: usize,
}

impl StallDetection {
    /// Records one trial from what the watchdog showed after the stall: when the last
    /// message came (`last`), when it gave up (`failed`) and with what kind of error. A
    /// trial not noticed (within the caller's wait), or noticed with another kind than
    /// `expected`, is an error naming `bench` and `stream`: the watchdog is broken.
    pub fn record(
        &mut self,
        bench: &str,
        stream: &str,
        last: Option<Timestamp>,
        failed: Option<Timestamp>,
        kind: Option<ErrorKind>,
        expected: ErrorKind,
    ) -> Result<()> {
        match (last, failed, kind) {
            (Some(last), Some(failed), Some(k)) if k == expected => {
                self.latencies.push(failed.saturating_since(last));
                Ok(())
            }
            (Some(_), Some(_), k) => Err(Error::invalid_data(
                bench,
                format!("the watchdog gave up on the {stream} with {k:?}, not {expected:?}"),
            )),
            _ => Err(Error::invalid_data(
                bench,
                format!("a stalled {stream} was not noticed"),
            )),
        }
    }

    /// Whether the trials show a sound watchdog: at least `min_trials` counted (not all
    /// lost to false trips), none given up before the deadline, and the deadline one period
    /// past the expected arrival (the default slack). The error says which part failed.
    pub fn check_default_watchdog(&self, min_trials: usize) -> Result<()> {
        let bad = |detail: String| Err(Error::invalid_data("stall trials", detail));
        if self.latencies.len() < min_trials {
            return bad(format!(
                "{} trials counted, {min_trials} needed ({} false trips)",
                self.latencies.len(),
                self.false_trips
            ));
        }
        if self.early() > 0 {
            return bad(format!(
                "{} of {} trials gave up before the {:?} deadline",
                self.early(),
                self.latencies.len(),
                self.deadline
            ));
        }
        if self.deadline != self.period * 2 {
            return bad(format!(
                "deadline {:?} is not expected arrival + one period ({:?})",
                self.deadline,
                self.period * 2
            ));
        }
        Ok(())
    }

    /// Trials that gave up before the deadline had passed: a watchdog bug (must be 0).
    pub fn early(&self) -> usize {
        self.latencies
            .iter()
            .filter(|l| **l < self.deadline)
            .count()
    }

    /// Latencies from the missed message's expected arrival (one period after the last
    /// one), in periods: the figure the watchdog is designed to keep near one.
    pub fn past_due_periods(&self) -> PastDue {
        let p = self.period.as_secs_f64();
        let mut v: Vec<f64> = self
            .latencies
            .iter()
            .filter(|_| p > 0.0)
            .map(|l| l.as_secs_f64() / p - 1.0)
            .collect();
        v.sort_by(f64::total_cmp);
        PastDue {
            n: v.len(),
            median: v.get(v.len() / 2).copied().unwrap_or(0.0),
            max: v.last().copied().unwrap_or(0.0),
        }
    }
}

/// Polls `watchdog` (a backend's watchdog figures, `None` once the link is gone) every
/// millisecond until `tripped` holds or `within` passes, and returns the last figures: the
/// wait of a stall trial.
pub async fn watch_for_trip<W>(
    within: Duration,
    mut watchdog: impl FnMut() -> Option<W>,
    tripped: impl Fn(&W) -> bool,
) -> Option<W> {
    let start = Instant::now();
    loop {
        let w = watchdog();
        if w.as_ref().is_none_or(&tripped) || start.elapsed() > within {
            return w;
        }
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
}

/// Median and maximum of a handful of trials, in stream periods.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PastDue {
    /// Trials.
    pub n: usize,
    /// Median (periods).
    pub median: f64,
    /// Maximum (periods).
    pub max: f64,
}

/// Runs `cycles` cycles at `rate_hz`, one per deadline of a [`Pacer`]: `cycle(k)` does the
/// command + state round trip of cycle `k`. A cycle that ends after the next deadline is
/// missed; deadlines that passed meanwhile are skipped (and counted), so the loop never
/// drifts or bunches cycles up.
pub async fn sustain(
    rate_hz: f64,
    cycles: usize,
    spin: Duration,
    mut cycle: impl AsyncFnMut(usize) -> Result<()>,
) -> Result<RateRun> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(Error::config(
            "pacing",
            format!("rate {rate_hz} Hz must be > 0"),
        ));
    }
    let mut pacer = Pacer::new(Duration::from_secs_f64(1.0 / rate_hz), spin);
    let mut missed = 0;
    let mut skipped = 0;
    let mut round_trip = Vec::with_capacity(cycles);
    let mut wake_late = Vec::with_capacity(cycles);
    for k in 0..cycles {
        let tick = pacer.wait().await;
        wake_late.push(tick.late.as_secs_f64() * 1e6);
        let started = Instant::now();
        cycle(k).await?;
        let done = Instant::now();
        round_trip.push(done.duration_since(started).as_secs_f64() * 1e6);
        if done > pacer.deadline(tick.index + 1) {
            missed += 1;
        }
        skipped += pacer.skip_past(done) as usize;
    }
    Ok(RateRun {
        rate_hz,
        cycles,
        missed,
        skipped_deadlines: skipped,
        round_trip: Latency::of(round_trip),
        wake_late: Latency::of(wake_late),
        peer_gaps: None,
    })
}

/// The highest of `runs`' rates at which no cycle was missed, if any, looking upward from
/// the lowest and stopping at the first rate that missed.
pub fn highest_clean_rate(runs: &[RateRun]) -> Option<f64> {
    let mut sorted: Vec<&RateRun> = runs.iter().collect();
    sorted.sort_by(|a, b| a.rate_hz.total_cmp(&b.rate_hz));
    sorted
        .iter()
        .take_while(|r| r.all_missed() == 0)
        .last()
        .map(|r| r.rate_hz)
}

/// The host's load average (1, 5, 15 min) from `/proc/loadavg`, where there is one.
pub fn load_average() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut it = text.split_whitespace().map(|s| s.parse::<f64>().ok());
    Some([it.next()??, it.next()??, it.next()??])
}

/// A bare TCP ping-pong on loopback: `n` round trips of `request_len` bytes out and
/// `reply_len` back, in µs. The baseline a protocol's round trip is compared against.
pub async fn tcp_ping_pong(n: usize, request_len: usize, reply_len: usize) -> Result<Vec<f64>> {
    let io = |what: &'static str| {
        move |e: std::io::Error| Error::Connection {
            device: format!("loopback baseline {what}"),
            reason: e.to_string(),
        }
    };
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .map_err(io("listener"))?;
    let addr = listener.local_addr().map_err(io("listener"))?;
    let server = tokio::spawn(async move {
        if let Ok((mut s, _)) = listener.accept().await {
            let _ = s.set_nodelay(true);
            let mut req = vec![0u8; request_len];
            let reply = vec![0u8; reply_len];
            while s.read_exact(&mut req).await.is_ok() {
                if s.write_all(&reply).await.is_err() {
                    break;
                }
            }
        }
    });
    let mut c = tokio::net::TcpStream::connect(addr)
        .await
        .map_err(io("client"))?;
    c.set_nodelay(true).map_err(io("client"))?;
    let req = vec![0u8; request_len];
    let mut reply = vec![0u8; reply_len];
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let t = Instant::now();
        c.write_all(&req).await.map_err(io("client"))?;
        c.read_exact(&mut reply).await.map_err(io("client"))?;
        out.push(t.elapsed().as_secs_f64() * 1e6);
    }
    drop(c);
    server.abort();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stall_trials_are_recorded_and_a_broken_watchdog_is_named() {
        let mut d = StallDetection {
            period: Duration::from_millis(10),
            deadline: Duration::from_millis(20),
            ..Default::default()
        };
        let t = |ms: u64| Some(Timestamp::from_secs_f64(ms as f64 / 1e3));
        d.record(
            "b",
            "s",
            t(100),
            t(121),
            Some(ErrorKind::Timeout),
            ErrorKind::Timeout,
        )
        .unwrap();
        d.record(
            "b",
            "s",
            t(100),
            t(115),
            Some(ErrorKind::Timeout),
            ErrorKind::Timeout,
        )
        .unwrap();
        assert_eq!(d.latencies.len(), 2);
        assert_eq!(d.early(), 1, "15 ms is before the 20 ms deadline");
        let e = d.check_default_watchdog(2).unwrap_err();
        assert!(e.to_string().contains("before the 20ms deadline"), "{e}");
        assert!(
            d.check_default_watchdog(3)
                .unwrap_err()
                .to_string()
                .contains("3 needed")
        );
        let p = d.past_due_periods();
        assert_eq!(p.n, 2);
        assert!((p.max - 1.1).abs() < 1e-9, "{p:?}");
        let e = d
            .record(
                "b",
                "report stream",
                t(1),
                t(2),
                Some(ErrorKind::Protocol),
                ErrorKind::Timeout,
            )
            .unwrap_err();
        assert!(e.to_string().contains("Protocol"), "{e}");
        let e = d
            .record("b", "report stream", t(1), None, None, ErrorKind::Timeout)
            .unwrap_err();
        assert!(e.to_string().contains("not noticed"), "{e}");
        assert_eq!(d.latencies.len(), 2);
    }

    #[test]
    fn latency_statistics_and_the_highest_clean_rate() {
        let l = Latency::of((1..=100).map(f64::from).collect());
        assert_eq!(
            (l.n, l.median_us, l.p99_us, l.max_us),
            (100, 51.0, 99.0, 100.0)
        );
        assert_eq!(Latency::of(vec![]), Latency::default());
        let run = |rate_hz, missed| RateRun {
            rate_hz,
            cycles: 10,
            missed,
            skipped_deadlines: 0,
            round_trip: Latency::default(),
            wake_late: Latency::default(),
            peer_gaps: None,
        };
        let runs = [run(500.0, 0), run(100.0, 0), run(1000.0, 3), run(250.0, 0)];
        assert_eq!(highest_clean_rate(&runs), Some(500.0));
        assert_eq!(highest_clean_rate(&[run(100.0, 1), run(250.0, 0)]), None);
    }

    #[test]
    fn deadlines_are_absolute_and_late_ones_are_skipped() {
        let mut p = Pacer::new(Duration::from_millis(10), Duration::ZERO);
        let d0 = p.deadline(0);
        assert_eq!(p.deadline(3) - d0, Duration::from_millis(30));
        // 25 ms after deadline 0: deadlines 0, 1 and 2 are past.
        assert_eq!(p.skip_past(d0 + Duration::from_millis(25)), 3);
        assert_eq!(p.skip_past(d0 + Duration::from_millis(25)), 0);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn before_deadline_returns_the_value_or_none_at_the_deadline() {
        let due = Instant::now() + Duration::from_millis(3);
        let v = before_deadline(due, async { 7 }).await;
        assert_eq!(v, Some(7));
        let due = Instant::now() + Duration::from_millis(3);
        let v = before_deadline(due, std::future::pending::<()>()).await;
        assert_eq!(v, None);
        assert!(Instant::now() >= due);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn the_wait_returns_at_or_after_each_deadline() {
        let mut p = Pacer::new(Duration::from_millis(2), Duration::from_micros(200));
        for i in 0..5 {
            let t = p.wait().await;
            assert_eq!(t.index, i);
            assert!(Instant::now() >= t.deadline);
        }
    }
}
