//! The report socket reader: a task that keeps the newest report, stamped with the rig
//! clock at receipt, and notices at once when the stream breaks.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use fastumi_core::pacing::before_deadline;
use fastumi_core::{Clock, Timestamp};
use tokio::io::AsyncReadExt;
use tokio::net::TcpStream;
use tokio::task::JoinHandle;

use crate::codes::{cmd, set_state};
use crate::connection::SharedConnection;
use crate::error::XArmError;
use crate::protocol::{Report, take_report};

/// What the reader has seen so far.
#[derive(Debug, Default)]
pub(crate) struct Feed {
    /// The newest report and when it arrived.
    pub latest: Option<(Report, Timestamp)>,
    /// Reports received.
    pub count: u64,
    /// Set once the stream broke; the reader has stopped.
    pub failure: Option<XArmError>,
    /// When the reader gave up (rig clock).
    pub failed_at: Option<Timestamp>,
}

/// A running reader.
#[derive(Debug)]
pub(crate) struct ReportReader {
    feed: Arc<Mutex<Feed>>,
    task: JoinHandle<()>,
    changed: tokio::sync::watch::Receiver<u64>,
}

impl ReportReader {
    /// Starts reading `stream`. When it breaks, or no report arrives within `deadline` of
    /// the previous one (the first may take `first_within`), the reader sends a stop (set
    /// state 4) on `stop_on_loss`, so the arm does not keep following a set-point nobody
    /// watches.
    pub fn start<C: Clock + Clone + 'static>(
        stream: TcpStream,
        peer: String,
        clock: C,
        stop_on_loss: SharedConnection,
        watchdog: Watchdog,
    ) -> Self {
        let feed = Arc::new(Mutex::new(Feed::default()));
        let (tx, changed) = tokio::sync::watch::channel(0u64);
        let f = feed.clone();
        let task = tokio::spawn(async move {
            let failure = read_loop(stream, &peer, &clock, &f, &tx, watchdog).await;
            tracing::warn!(%peer, error = %failure, "report stream lost; stopping the arm");
            {
                let mut g = lock(&f);
                g.failure = Some(failure);
                g.failed_at = Some(clock.now());
            }
            tx.send_modify(|n| *n += 1);
            // Best effort: the command socket may be gone too.
            if let Ok(mut c) =
                tokio::time::timeout(Duration::from_millis(200), stop_on_loss.lock()).await
            {
                let _ = c
                    .request(
                        cmd::SET_STATE,
                        &[set_state::STOP],
                        Some(Duration::from_millis(200)),
                    )
                    .await;
            }
        });
        ReportReader {
            feed,
            task,
            changed,
        }
    }

    /// The shared feed.
    pub fn feed(&self) -> MutexGuard<'_, Feed> {
        lock(&self.feed)
    }

    /// Waits until the reader has more than `seen` reports or failed, up to `timeout`.
    pub async fn wait_past(&mut self, seen: u64, timeout: Duration) -> bool {
        let fut = self.changed.wait_for(|_| {
            let f = lock(&self.feed);
            f.count > seen || f.failure.is_some()
        });
        matches!(tokio::time::timeout(timeout, fut).await, Ok(Ok(_)))
    }
}

impl Drop for ReportReader {
    fn drop(&mut self) {
        self.task.abort();
    }
}

fn lock(f: &Mutex<Feed>) -> MutexGuard<'_, Feed> {
    f.lock().unwrap_or_else(|p| p.into_inner())
}

/// When the report stream counts as silent.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Watchdog {
    /// The nominal report period.
    pub period: Duration,
    /// Allowed time from one complete report to the next (expected arrival + slack).
    pub deadline: Duration,
    /// Allowed time for the first report after connecting.
    pub first_within: Duration,
}

async fn read_loop<C: Clock>(
    mut stream: TcpStream,
    peer: &str,
    clock: &C,
    feed: &Mutex<Feed>,
    tx: &tokio::sync::watch::Sender<u64>,
    watchdog: Watchdog,
) -> XArmError {
    let mut buf = Vec::with_capacity(4096);
    let mut chunk = [0u8; 4096];
    // The deadline runs from the last *complete* report: a trickle of bytes that never
    // makes a packet is silence too.
    let mut due = std::time::Instant::now() + watchdog.first_within;
    let mut allowed = watchdog.first_within;
    loop {
        let read = before_deadline(due, stream.read(&mut chunk)).await;
        match read {
            None => {
                let op = format!(
                    "report stream (no report for {:.1} ms; one expected every {:.1} ms, \
                     deadline = expected arrival + {:.1} periods)",
                    allowed.as_secs_f64() * 1e3,
                    watchdog.period.as_secs_f64() * 1e3,
                    (allowed.as_secs_f64() / watchdog.period.as_secs_f64().max(1e-9)) - 1.0,
                );
                return XArmError::Timeout {
                    peer: peer.to_string(),
                    op,
                    after: allowed,
                };
            }
            Some(Ok(0)) => return XArmError::lost(peer, "the controller closed the report socket"),
            Some(Ok(n)) => buf.extend_from_slice(chunk.get(..n).unwrap_or(&[])),
            Some(Err(e)) => return XArmError::lost(peer, format!("report socket: {e}")),
        }
        let now = clock.now();
        loop {
            let packet = match take_report(&mut buf, peer) {
                Ok(Some(p)) => p,
                Ok(None) => break,
                Err(e) => return e,
            };
            match Report::decode(&packet, peer) {
                Ok(r) => {
                    due = std::time::Instant::now() + watchdog.deadline;
                    allowed = watchdog.deadline;
                    let mut f = lock(feed);
                    f.latest = Some((r, now));
                    f.count += 1;
                    let n = f.count;
                    drop(f);
                    tx.send_replace(n);
                }
                Err(e) => return e,
            }
        }
    }
}
