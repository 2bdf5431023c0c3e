//! The writer thread: turns spooled episodes into HDF5 files, one at a time and in order,
//! off the acquisition path. Its queue holds only indices (the episodes are on disk), so a
//! backlog costs disk, not memory. While an episode records it runs at idle priority
//! ([`EpisodeWriter::background`]), so compression never takes CPU from acquisition.

use std::path::PathBuf;
use std::sync::atomic::{AtomicI32, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use serde::{Deserialize, Serialize};
use tokio::sync::{Notify, mpsc};

use super::spool;
use crate::episode::{WriteOptions, write_episode_frames};
use crate::error::{Error, ErrorKind, Result};

/// The outcome of writing one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WriteReport {
    /// Episode index.
    pub index: u64,
    /// Final path.
    pub path: PathBuf,
    /// Steps written.
    pub steps: usize,
    /// Wall-clock time spent compressing and writing (s).
    pub write_s: f64,
    /// File size (bytes), when written.
    pub bytes: Option<u64>,
    /// The error, when the write failed (the partial file is removed).
    pub error: Option<String>,
    /// Whether the error was an I/O error (full disk, permissions).
    pub io_error: bool,
}

struct Job {
    index: u64,
    path: PathBuf,
}

#[derive(Default)]
struct Shared {
    done: Mutex<Vec<WriteReport>>,
    fatal: Mutex<Option<String>>,
    pending: AtomicUsize,
    progress: Notify,
    /// The writer thread's kernel id (0 until it runs), for changing its priority.
    tid: AtomicI32,
    /// Live [`Background`] guards.
    background: Mutex<usize>,
}

/// While it lives, the writer thread runs at idle priority (see
/// [`EpisodeWriter::background`]).
#[derive(Debug)]
pub struct Background {
    shared: Arc<Shared>,
}

impl Drop for Background {
    fn drop(&mut self) {
        if let Ok(mut n) = self.shared.background.lock() {
            *n = n.saturating_sub(1);
            if *n == 0 {
                set_idle_priority(self.shared.tid.load(Ordering::SeqCst), false);
            }
        }
    }
}

impl std::fmt::Debug for Shared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Shared").finish_non_exhaustive()
    }
}

/// Moves thread `tid` to the idle scheduling class (`SCHED_IDLE`: it runs only on CPU
/// time no other thread wants) or back to the normal one. Best effort: false when the
/// system refuses or is not Linux.
#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
fn set_idle_priority(tid: i32, idle: bool) -> bool {
    if tid <= 0 {
        return false;
    }
    let param = libc::sched_param { sched_priority: 0 };
    let policy = if idle {
        libc::SCHED_IDLE
    } else {
        libc::SCHED_OTHER
    };
    // SAFETY: `param` is a valid sched_param for the duration of the call, and the call
    // only changes the scheduling policy of thread `tid` (ours: the writer thread).
    unsafe { libc::sched_setscheduler(tid, policy, &param) == 0 }
}

#[cfg(not(target_os = "linux"))]
fn set_idle_priority(_tid: i32, _idle: bool) -> bool {
    false
}

#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
fn current_tid() -> i32 {
    // SAFETY: gettid has no preconditions and cannot fail.
    unsafe { libc::gettid() }
}

#[cfg(not(target_os = "linux"))]
fn current_tid() -> i32 {
    0
}

/// A writer thread with a queue of spooled episodes.
pub struct EpisodeWriter {
    tx: Option<mpsc::UnboundedSender<Job>>,
    thread: Option<std::thread::JoinHandle<()>>,
    shared: Arc<Shared>,
}

impl std::fmt::Debug for EpisodeWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EpisodeWriter")
            .field("pending", &self.pending())
            .finish()
    }
}

impl EpisodeWriter {
    /// Starts the thread; it reads spools from `spool_dir`.
    pub fn spawn(options: WriteOptions, spool_dir: PathBuf) -> Result<Self> {
        Self::spawn_held(options, spool_dir, None)
    }

    /// Like [`spawn`](Self::spawn); before each file the thread takes `hold` (tests keep
    /// it locked to stand for a compressor that cannot keep up).
    pub(crate) fn spawn_held(
        options: WriteOptions,
        spool_dir: PathBuf,
        hold: Option<Arc<Mutex<()>>>,
    ) -> Result<Self> {
        let (tx, mut rx) = mpsc::unbounded_channel::<Job>();
        let shared = Arc::new(Shared::default());
        let sh = shared.clone();
        let thread = std::thread::Builder::new()
            .name("episode-writer".into())
            .spawn(move || {
                sh.tid.store(current_tid(), Ordering::SeqCst);
                if let Ok(n) = sh.background.lock()
                    && *n > 0
                {
                    // Under the lock, so a guard dropped meanwhile cannot be undone.
                    set_idle_priority(current_tid(), true);
                }
                while let Some(job) = rx.blocking_recv() {
                    let start = Instant::now();
                    if let Some(h) = &hold {
                        drop(h.lock());
                    }
                    // Streamed from the spool: one frame in memory at a time.
                    let mut steps = 0;
                    let result = spool::open(&spool_dir, job.index).and_then(|(ep, mut frames)| {
                        steps = ep.len();
                        write_episode_frames(&job.path, &ep, &mut frames, &options)
                    });
                    if result.is_ok() {
                        spool::remove(&spool_dir, job.index);
                    }
                    let report = WriteReport {
                        index: job.index,
                        bytes: std::fs::metadata(&job.path).ok().map(|m| m.len()),
                        path: job.path,
                        steps,
                        write_s: start.elapsed().as_secs_f64(),
                        io_error: result.as_ref().is_err_and(|e| e.kind() == ErrorKind::Io),
                        error: result.err().map(|e| e.to_string()),
                    };
                    if report.io_error
                        && let Ok(mut f) = sh.fatal.lock()
                        && f.is_none()
                    {
                        *f = report.error.clone();
                    }
                    if let Ok(mut d) = sh.done.lock() {
                        d.push(report);
                    }
                    sh.pending.fetch_sub(1, Ordering::SeqCst);
                    sh.progress.notify_waiters();
                }
            })
            .map_err(|e| Error::io("starting the writer thread for", "episodes", e))?;
        Ok(EpisodeWriter {
            tx: Some(tx),
            thread: Some(thread),
            shared,
        })
    }

    /// Runs the writer thread at idle priority until the returned guard is dropped (the
    /// recorder holds one while an episode records), so compression only uses CPU time
    /// acquisition does not want. Between guards it runs at normal priority.
    pub fn background(&self) -> Background {
        if let Ok(mut n) = self.shared.background.lock() {
            *n += 1;
            if *n == 1 {
                set_idle_priority(self.shared.tid.load(Ordering::SeqCst), true);
            }
        }
        Background {
            shared: self.shared.clone(),
        }
    }

    /// The writer thread's kernel thread id, once it runs (0 before, and off Linux).
    #[cfg(test)]
    pub(crate) fn thread_id(&self) -> i32 {
        self.shared.tid.load(Ordering::SeqCst)
    }

    /// Episodes queued or being written.
    pub fn pending(&self) -> usize {
        self.shared.pending.load(Ordering::SeqCst)
    }

    /// Waits until a file is finished (or returns at once when nothing is pending).
    pub async fn wait_for_progress(&self) {
        let notified = self.shared.progress.notified();
        if self.pending() > 0 {
            notified.await;
        }
    }

    /// The first I/O failure (full disk): once set, recording must stop.
    pub fn fatal(&self) -> Option<Error> {
        let msg = self.shared.fatal.lock().ok()?.clone()?;
        Some(Error::Io {
            op: "writing",
            path: format!("episodes ({msg})"),
            source: std::io::Error::other(
                "an earlier episode could not be written; recording stopped",
            ),
        })
    }

    /// Queues the complete spool of episode `index` for writing to `path`; never waits.
    pub fn submit(&self, index: u64, path: PathBuf) -> Result<()> {
        let tx = self
            .tx
            .as_ref()
            .ok_or_else(|| Error::invalid_data("episode writer", "already closed"))?;
        self.shared.pending.fetch_add(1, Ordering::SeqCst);
        tx.send(Job { index, path }).map_err(|_| {
            self.shared.pending.fetch_sub(1, Ordering::SeqCst);
            Error::invalid_data("episode writer", "the writer thread has stopped")
        })
    }

    /// Reports finished since the last call.
    pub fn finished(&mut self) -> Vec<WriteReport> {
        self.shared
            .done
            .lock()
            .map(|mut d| std::mem::take(&mut *d))
            .unwrap_or_default()
    }

    /// Closes the queue, waits for the thread to write everything, returns the reports.
    pub async fn close(&mut self) -> Result<Vec<WriteReport>> {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            tokio::task::spawn_blocking(move || t.join())
                .await
                .map_err(|e| Error::invalid_data("episode writer", e.to_string()))?
                .map_err(|_| Error::invalid_data("episode writer", "the writer thread panicked"))?;
        }
        Ok(self.finished())
    }
}

impl Drop for EpisodeWriter {
    fn drop(&mut self) {
        // Closing the queue lets the thread finish what it has (the thread is detached, not
        // killed); whatever it does not finish stays spooled for the next recorder.
        self.tx = None;
    }
}

#[cfg(all(test, target_os = "linux"))]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The scheduling policy of thread `tid` of this process (field 41 of its `stat`):
    /// 0 normal, 5 idle.
    fn policy(tid: i32) -> u32 {
        let stat = std::fs::read_to_string(format!("/proc/self/task/{tid}/stat")).unwrap();
        // The command name (field 2) is in parentheses and may hold spaces.
        let rest = &stat[stat.rfind(')').unwrap() + 2..];
        rest.split(' ').nth(41 - 3).unwrap().parse().unwrap()
    }

    #[test]
    fn the_writer_runs_at_idle_priority_only_while_a_guard_lives() {
        let dir = std::env::temp_dir().join(format!("fastumi-writer-prio-{}", std::process::id()));
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        rt.block_on(async {
            let mut w = EpisodeWriter::spawn(WriteOptions::default(), dir.clone()).unwrap();
            let mut tid = 0;
            for _ in 0..200 {
                tid = w.thread_id();
                if tid > 0 {
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            assert!(tid > 0, "the writer thread did not start");
            assert_eq!(policy(tid), 0);
            let a = w.background();
            assert_eq!(policy(tid), 5, "SCHED_IDLE while recording");
            let b = w.background();
            drop(a);
            assert_eq!(policy(tid), 5, "still one guard alive");
            drop(b);
            assert_eq!(policy(tid), 0, "normal again between episodes");
            w.close().await.unwrap();
        });
        let _ = std::fs::remove_dir_all(&dir);
    }
}
