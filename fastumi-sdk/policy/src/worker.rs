//! The thread a local model infers on: one OS thread of its own, at a lower CPU priority
//! than the control loop, outside every tokio runtime.
//!
//! Why not the blocking pool: its threads run at the loop's priority, are shared with any
//! other blocking work, and a heavy model (ACT at ~150-450 ms) on them competes with the
//! control loop on equal terms; on a 2-core machine that showed as late cycles. Here the
//! worker lowers its own priority once (`nice` +10 on Linux: when both want the CPU, the
//! loop gets about ten times the share and preempts the worker on wake-up), and tract runs
//! single-threaded in this build (tract-linalg without `multithread-mm`), so one inference
//! never occupies more than this one thread.
//!
//! The async side awaits the answer through a blocking-pool waiter that only sleeps on a
//! channel: under tokio's paused clock a pending blocking task holds simulated time still,
//! so a simulated run stays deterministic while the model runs.

use std::sync::mpsc;

use crate::error::{PolicyError, Result};

type Job = Box<dyn FnOnce() + Send>;

/// The nice value the worker runs at (0 is normal, 19 the lowest priority).
pub const WORKER_NICE: i32 = 10;

/// One inference thread; jobs run in order. Dropping it lets the thread finish the job in
/// hand and end (it is not joined: that would block the caller for a whole inference).
#[derive(Debug)]
pub struct InferenceWorker {
    jobs: mpsc::Sender<Job>,
}

impl InferenceWorker {
    /// Starts the thread, named `name`.
    pub fn spawn(name: &str) -> Result<Self> {
        let (jobs, rx) = mpsc::channel::<Job>();
        std::thread::Builder::new()
            .name(name.to_string())
            .spawn(move || {
                if !lower_current_thread_priority(WORKER_NICE) {
                    tracing::debug!("inference thread keeps the normal priority");
                }
                while let Ok(job) = rx.recv() {
                    job();
                }
            })
            .map_err(|e| PolicyError::Inference(format!("starting the inference thread: {e}")))?;
        Ok(InferenceWorker { jobs })
    }

    /// Runs `f` on the worker thread and waits for its result without blocking the runtime.
    pub async fn run<R, F>(&self, f: F) -> Result<R>
    where
        R: Send + 'static,
        F: FnOnce() -> R + Send + 'static,
    {
        let (tx, rx) = mpsc::sync_channel::<R>(1);
        self.jobs
            .send(Box::new(move || {
                // The caller may have given up (the loop stopping); nothing to tell then.
                let _ = tx.send(f());
            }))
            .map_err(|_| PolicyError::Inference("the inference thread has ended".into()))?;
        tokio::task::spawn_blocking(move || rx.recv())
            .await
            .map_err(|e| PolicyError::Inference(format!("waiting for the inference thread: {e}")))?
            .map_err(|_| {
                PolicyError::Inference("the inference thread ended during a job".into()).into()
            })
    }
}

/// A worker started on first use, so that constructors stay infallible and a policy that
/// never infers starts no thread.
#[derive(Debug, Default)]
pub struct LazyWorker(Option<InferenceWorker>);

impl LazyWorker {
    /// The worker, started now if it was not yet.
    pub fn get(&mut self) -> Result<&InferenceWorker> {
        if self.0.is_none() {
            self.0 = Some(InferenceWorker::spawn("fastumi-infer")?);
        }
        self.0
            .as_ref()
            .ok_or_else(|| PolicyError::Inference("no inference thread".into()).into())
    }
}

/// The nice value of the calling thread, for tests and reports (`None` off Linux).
pub fn current_thread_nice() -> Option<i32> {
    imp::nice()
}

/// Lowers the calling thread's priority to nice `nice`. Best effort: false when the system
/// refuses or is not Linux.
pub fn lower_current_thread_priority(nice: i32) -> bool {
    imp::set_nice(nice)
}

#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
mod imp {
    /// On Linux, `setpriority(PRIO_PROCESS, tid)` sets one thread's nice value (the
    /// threads of a process do not share it, unlike POSIX says).
    pub fn set_nice(nice: i32) -> bool {
        // SAFETY: gettid has no preconditions; setpriority takes plain integers and only
        // changes the nice value of the calling thread.
        unsafe {
            let tid = libc::gettid();
            libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, nice) == 0
        }
    }

    pub fn nice() -> Option<i32> {
        // getpriority can legitimately return -1; read the value from /proc instead, which
        // needs no errno handling. Field 19 of stat is the nice value.
        // SAFETY: gettid has no preconditions.
        let tid = unsafe { libc::gettid() };
        let stat = std::fs::read_to_string(format!("/proc/self/task/{tid}/stat")).ok()?;
        // The command name (field 2) is in parentheses and may hold spaces.
        let rest = stat.rsplit_once(')')?.1;
        rest.split_whitespace().nth(16)?.parse().ok()
    }
}

#[cfg(not(target_os = "linux"))]
mod imp {
    pub fn set_nice(_nice: i32) -> bool {
        false
    }

    pub fn nice() -> Option<i32> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jobs_run_in_order_on_a_thread_of_lower_priority() {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let w = InferenceWorker::spawn("test-infer").unwrap();
        let (a, b) = rt.block_on(async {
            let a = w
                .run(|| {
                    (
                        std::thread::current().name().map(str::to_string),
                        current_thread_nice(),
                    )
                })
                .await
                .unwrap();
            let b = w.run(|| 41 + 1).await.unwrap();
            (a, b)
        });
        assert_eq!(a.0.as_deref(), Some("test-infer"));
        assert_eq!(b, 42);
        if cfg!(target_os = "linux") {
            let here = current_thread_nice().unwrap();
            // Lowering needs no privilege; it is at least WORKER_NICE (or 19 if we started
            // higher than that).
            assert!(a.1.unwrap() >= WORKER_NICE.max(here), "{a:?}, here {here}");
        }
    }
}
