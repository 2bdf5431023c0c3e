//! A recording session: environment validation, then episodes until the plan or the
//! operator ends it, with the drift remedy offered between episodes.

use serde::{Deserialize, Serialize};

use super::{Control, EpisodeSummary, Progress, Recorder, WriteReport};
use crate::clock::Clock;
use crate::device::{Camera, PoseTracker};
use crate::error::{ErrorKind, Result};
use crate::quality::EnvironmentReport;

/// What a session does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionPlan {
    /// Number of episodes; `None` records until the operator cancels.
    pub episodes: Option<usize>,
    /// Wait for the operator's [`Control::press`] before each episode (interactive).
    pub operator_starts: bool,
    /// Run environment validation first and refuse to record when it fails.
    pub validate_environment: bool,
    /// When an episode's drift check is flagged, re-initialize the tracker (it must be held
    /// still at the reference for `reinit_still_s`) before the next one.
    pub reinitialize_on_drift: bool,
    /// How long the tracker must be still for a re-initialization (s).
    pub reinit_still_s: f64,
}

impl Default for SessionPlan {
    fn default() -> Self {
        SessionPlan {
            episodes: Some(1),
            operator_starts: false,
            validate_environment: true,
            reinitialize_on_drift: false,
            reinit_still_s: 0.5,
        }
    }
}

/// Something a progress display may show.
#[derive(Debug)]
pub enum SessionEvent<'a> {
    /// Environment validation passed.
    Environment(&'a EnvironmentReport),
    /// Waiting for the operator to start episode `index`.
    WaitingForStart(u64),
    /// During an episode.
    Progress(&'a Progress),
    /// An episode's acquisition ended.
    Episode(&'a EpisodeSummary),
    /// Drift was flagged; the tracker was re-initialized (or could not be: the error).
    Reinitialized(std::result::Result<(), String>),
    /// A file was written (or failed).
    Written(&'a WriteReport),
    /// After an episode: this many episodes are waiting for compression (spooled on disk);
    /// they are finished after the session, recording goes on.
    Backlog(usize),
    /// After the last episode: waiting for this many episodes to be compressed (an
    /// interrupted wait leaves them spooled for the next recorder in the same directory).
    Finishing(usize),
}

/// The session's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionReport {
    /// Environment validation, when run.
    pub environment: Option<EnvironmentReport>,
    /// Every episode, in order.
    pub episodes: Vec<EpisodeSummary>,
    /// Every file write, in order of completion.
    pub writes: Vec<WriteReport>,
    /// Why the session ended early (Ctrl-C, write failure), if it did.
    pub ended_by: Option<String>,
    /// Whether what ended it was a failure (a disk that filled up, a file that could not be
    /// written) rather than the operator (Ctrl-C): a command's exit status.
    #[serde(default)]
    pub ended_by_failure: bool,
}

/// Runs a session on a started or unstarted recorder (it is started here) and finishes it:
/// every file is written when this returns.
pub async fn run_session<P, C, K>(
    mut rec: Recorder<P, C, K>,
    plan: &SessionPlan,
    control: &Control,
    on_event: &mut (dyn FnMut(SessionEvent<'_>) + Send),
) -> Result<SessionReport>
where
    P: PoseTracker + 'static,
    C: Camera + 'static,
    K: Clock + Clone + 'static,
{
    rec.start().await?;
    let mut report = SessionReport {
        environment: None,
        episodes: Vec::new(),
        writes: Vec::new(),
        ended_by: None,
        ended_by_failure: false,
    };
    if plan.validate_environment {
        let env = match rec.validate_environment().await {
            Ok(env) => env,
            Err(e) => {
                let _ = rec.finish().await;
                return Err(e);
            }
        };
        on_event(SessionEvent::Environment(&env));
        report.environment = Some(env);
    }
    let mut done = 0usize;
    while plan.episodes.is_none_or(|n| done < n) {
        if plan.operator_starts {
            on_event(SessionEvent::WaitingForStart(rec.next_index));
            if !control.wait_for_start().await {
                report.ended_by = Some("cancelled while waiting to start".into());
                break;
            }
        }
        let summary = {
            let mut progress = |p: &Progress| on_event(SessionEvent::Progress(p));
            rec.record_episode(control, &mut progress).await
        };
        let summary = match summary {
            Ok(s) => s,
            Err(e) if matches!(e.kind(), ErrorKind::Cancelled | ErrorKind::Io) => {
                report.ended_by_failure = e.kind() == ErrorKind::Io;
                report.ended_by = Some(e.to_string());
                break;
            }
            Err(e) => {
                let _ = rec.finish().await;
                return Err(e);
            }
        };
        on_event(SessionEvent::Episode(&summary));
        for w in rec.finished_writes() {
            on_event(SessionEvent::Written(&w));
            report.writes.push(w);
        }
        if rec.pending_writes() > 1 {
            on_event(SessionEvent::Backlog(rec.pending_writes()));
        }
        let drifted = summary.quality.drift.as_ref().is_some_and(|d| d.flagged);
        let cancelled = !summary.complete && control.is_cancelled();
        report.episodes.push(summary);
        done += 1;
        if cancelled {
            report.ended_by = Some("cancelled (Ctrl-C)".into());
            break;
        }
        if drifted && plan.reinitialize_on_drift {
            let r = rec.reinitialize_tracker(plan.reinit_still_s).await;
            on_event(SessionEvent::Reinitialized(r.map_err(|e| e.to_string())));
        }
    }
    rec.stop_devices().await;
    loop {
        for w in rec.finished_writes() {
            on_event(SessionEvent::Written(&w));
            report.writes.push(w);
        }
        let waiting = rec.pending_writes();
        if waiting == 0 {
            break;
        }
        on_event(SessionEvent::Finishing(waiting));
        rec.wait_for_writer().await;
    }
    for w in rec.finish().await? {
        on_event(SessionEvent::Written(&w));
        report.writes.push(w);
    }
    if report.ended_by.is_none()
        && let Some(w) = report.writes.iter().find(|w| w.io_error)
    {
        report.ended_by_failure = true;
        report.ended_by = Some(format!(
            "episode {} could not be written: {}",
            w.index,
            w.error.as_deref().unwrap_or("I/O error")
        ));
    }
    Ok(report)
}
