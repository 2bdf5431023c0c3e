//! [`T265Tracker`]: the [`PoseTracker`] of a live T265 or of a `.bag` recording.
//!
//! One path for both: resolve the pipeline (the device or the file), set the options (live)
//! or turn real-time playback off (recording), start it with a frame callback. The callback
//! runs on librealsense's thread and only stamps and queues each pose; `next_sample`
//! decodes. The pipeline's own output queue holds one frame, so a reader that polled it
//! would lose poses whenever it was late by 5 ms; the callback is never late.
//!
//! - **Live:** each pose is stamped on the rig clock in the callback (receipt). When the
//!   queue is full the oldest pose goes, and the gap in frame numbers says so.
//! - **Recording:** librealsense plays the file as fast as the callback takes poses, and the
//!   callback waits while the queue is full, so nothing is ever dropped. `next_sample` paces
//!   delivery by the poses' own timestamps: the first pose after `start` is stamped with the
//!   rig clock's time then, each later one with that time plus its device-time offset, and
//!   is delivered no earlier than its stamp. A recording thus replays at its own rate on
//!   the rig clock, beside a simulated camera, like the live device it was taken from.
//! - **Drops:** every sample says how many frame numbers were skipped before it
//!   (`dropped_before` in [`PoseSample::extra`]); the recorder adds them to the episode's
//!   `poses_lost_by_device`. A pose that does not decode is skipped and counted the same way.
//! - **Relocalization** (live): the pose sensor's notifications of category 6 mark the next
//!   sample with `relocalized = 1` (the quality checks flag it).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use async_trait::async_trait;
use fastumi_core::device::DeviceInfo;
use fastumi_core::{Clock, PoseSample, PoseTracker, Result, Stamped, Timestamp};

use crate::config::T265Config;
use crate::decode::{FrameGaps, decode};
use crate::error::RealsenseError;
use crate::ffi::{
    DOMAIN_GLOBAL_TIME, DeviceText, Library, NOTIFICATION_RELOCALIZATION, PoseFrame, Session,
    Source, StreamEvent, Streaming, TrackingOption,
};

/// The T265 streams pose at 200 Hz (fixed in firmware).
pub const POSE_RATE_HZ: f64 = 200.0;

/// Names in [`PoseSample::extra`] generic code reads (the recorder and quality checks).
pub mod keys {
    /// Frame numbers skipped just before this sample: poses the device or the queue lost.
    pub const DROPPED_BEFORE: &str = "dropped_before";
    /// Relocalization notifications received since the previous sample (usually 0 or 1).
    pub const RELOCALIZED: &str = "relocalized";
}

/// What librealsense's thread hands the reader.
enum Item {
    Pose(PoseFrame, Timestamp),
    Error(RealsenseError),
}

struct Queue {
    items: VecDeque<Item>,
    closing: bool,
}

/// The queue between librealsense's callback thread and `next_sample`.
struct Shared {
    queue: Mutex<Queue>,
    space: Condvar,
    ready: tokio::sync::Notify,
    capacity: usize,
    /// A recording waits for space; a live device must not be held up.
    wait_when_full: bool,
    relocalizations: AtomicU64,
}

impl Shared {
    fn new(capacity: usize, wait_when_full: bool) -> Arc<Self> {
        Arc::new(Shared {
            queue: Mutex::new(Queue {
                items: VecDeque::with_capacity(capacity.min(8192)),
                closing: false,
            }),
            space: Condvar::new(),
            ready: tokio::sync::Notify::new(),
            capacity,
            wait_when_full,
            relocalizations: AtomicU64::new(0),
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Queue> {
        self.queue.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// On librealsense's thread.
    fn push(&self, item: Item) {
        let mut q = self.lock();
        while q.items.len() >= self.capacity && !q.closing {
            if self.wait_when_full {
                q = self.space.wait(q).unwrap_or_else(|p| p.into_inner());
            } else {
                q.items.pop_front();
            }
        }
        if q.closing {
            return;
        }
        q.items.push_back(item);
        drop(q);
        self.ready.notify_one();
    }

    fn pop(&self) -> Option<Item> {
        let item = self.lock().items.pop_front();
        if item.is_some() {
            self.space.notify_one();
        }
        item
    }

    fn is_empty(&self) -> bool {
        self.lock().items.is_empty()
    }

    /// Releases a callback waiting for space and refuses new items.
    fn close(&self) {
        self.lock().closing = true;
        self.space.notify_all();
    }
}

/// A running stream and its queue.
struct Running {
    /// Always `Some` until the stream is stopped (taken out to stop it by value).
    streaming: Option<Streaming>,
    shared: Arc<Shared>,
    /// Rig time of the first pose's stamp, and that pose's device time (ms): recordings only.
    anchor: Option<(Timestamp, f64)>,
    last_stamp: Timestamp,
    delivered: u64,
}

impl Drop for Running {
    /// A recording's callback may be waiting for room in the queue; stopping the sensor
    /// waits for the callback, so let it go first.
    fn drop(&mut self) {
        self.shared.close();
    }
}

/// An Intel RealSense T265, live or from a `.bag` recording.
pub struct T265Tracker<K> {
    config: T265Config,
    library: Library,
    clock: K,
    source: Source,
    playback: bool,
    text: DeviceText,
    /// The session resolved by `open` (to read the device's info and check the file),
    /// used by the first `start`.
    resolved: Option<Session>,
    running: Option<Running>,
    /// A sample taken from the queue and waiting for its time (recordings).
    pending: Option<Stamped<PoseSample>>,
    gaps: FrameGaps,
    relocalizations: u64,
}

impl<K> std::fmt::Debug for T265Tracker<K> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("T265Tracker")
            .field("source", &self.source)
            .field("library", &self.library)
            .field("running", &self.running.is_some())
            .finish()
    }
}

impl<K: Clock + Clone + 'static> T265Tracker<K> {
    /// Loads librealsense (see [`crate::discovery`]), opens the device or the recording
    /// and reads what it says about itself; nothing streams until `start`. Errors: no
    /// library or a wrong version (`Config`), no device (`Connection`), a recording that is
    /// missing or that librealsense cannot play (`Config` / `InvalidData`).
    pub fn open(config: T265Config, clock: K) -> Result<Self> {
        config.validate()?;
        let library = crate::discovery::load(config.library.as_deref())?;
        Self::with_library(config, library, clock)
    }

    /// As [`open`](Self::open), with a library already loaded.
    pub fn with_library(config: T265Config, library: Library, clock: K) -> Result<Self> {
        config.validate()?;
        let source = match &config.bag {
            Some(path) => {
                let meta = std::fs::metadata(path).map_err(|e| {
                    fastumi_core::Error::config(
                        "[tracker.settings] bag",
                        format!("{}: {e}", path.display()),
                    )
                })?;
                if !meta.is_file() {
                    return Err(fastumi_core::Error::config(
                        "[tracker.settings] bag",
                        format!("{} is not a file", path.display()),
                    ));
                }
                Source::Bag { path: path.clone() }
            }
            None => {
                if library.device_count()? == 0 {
                    return Err(RealsenseError::NoDevice {
                        serial: config.serial.clone(),
                        library: library.path().display().to_string(),
                    }
                    .into());
                }
                Source::Live {
                    serial: config.serial.clone(),
                }
            }
        };
        let session = resolve(&library, &source)?;
        let playback = session.is_playback();
        if !playback && library.version() > crate::ffi::API_VERSION {
            tracing::warn!(
                "librealsense {} no longer drives a T265 (support ended with 2.53.1)",
                library.version_text()
            );
        }
        let text = session.device_text();
        Ok(T265Tracker {
            config,
            library,
            clock,
            source,
            playback,
            text,
            resolved: Some(session),
            running: None,
            pending: None,
            gaps: FrameGaps::default(),
            relocalizations: 0,
        })
    }

    /// True when playing a recording.
    pub fn is_playback(&self) -> bool {
        self.playback
    }

    /// The library in use.
    pub fn library(&self) -> &Library {
        &self.library
    }

    /// Poses lost since `open` (frame-number gaps and poses that did not decode).
    pub fn poses_lost(&self) -> u64 {
        self.gaps.lost()
    }

    /// Relocalizations reported since `open`.
    pub fn relocalizations(&self) -> u64 {
        self.relocalizations
    }

    fn name(&self) -> String {
        match &self.source {
            Source::Bag { path } => format!("t265 recording {}", path.display()),
            Source::Live { serial } => format!("t265 {}", serial.as_deref().unwrap_or("")),
        }
    }

    /// Resolves (or takes the session `open` resolved), applies the settings and starts.
    fn start_stream(&mut self) -> Result<()> {
        let session = match self.resolved.take() {
            Some(s) => s,
            None => resolve(&self.library, &self.source)?,
        };
        if session.is_playback() {
            session.set_real_time(false)?;
        } else {
            self.apply_options(&session)?;
        }
        let shared = Shared::new(self.config.queue_capacity, session.is_playback());
        let sink = shared.clone();
        let clock = self.clock.clone();
        let on_frame = Box::new(move |ev: StreamEvent| match ev {
            StreamEvent::Pose(p) => sink.push(Item::Pose(p, clock.now())),
            StreamEvent::Error(e) => sink.push(Item::Error(e)),
        });
        let notes = shared.clone();
        let on_notification = Box::new(move |n: crate::ffi::Notification| {
            if n.category == NOTIFICATION_RELOCALIZATION {
                notes.relocalizations.fetch_add(1, Ordering::SeqCst);
                tracing::info!("t265: {}", n.description);
            } else {
                tracing::debug!("t265 notification {}: {}", n.category, n.description);
            }
        });
        let streaming = session.start(on_frame, Some(on_notification))?;
        self.running = Some(Running {
            streaming: Some(streaming),
            shared,
            anchor: None,
            last_stamp: Timestamp::ZERO,
            delivered: 0,
        });
        self.gaps.restart();
        self.pending = None;
        Ok(())
    }

    fn apply_options(&self, session: &Session) -> Result<()> {
        let c = &self.config;
        for (option, on) in [
            (TrackingOption::Mapping, c.mapping),
            (TrackingOption::Relocalization, c.relocalization),
            (TrackingOption::PoseJumping, c.pose_jumping),
            (TrackingOption::DynamicCalibration, c.dynamic_calibration),
            (TrackingOption::MapPreservation, c.map_preservation),
        ] {
            if !session.set_option(option, on)? {
                tracing::warn!(
                    "t265: the device has no {} option; `{}` is ignored",
                    option.name(),
                    option.name()
                );
            }
        }
        Ok(())
    }

    fn stop_stream(&mut self) -> Result<()> {
        self.pending = None;
        if let Some(mut r) = self.running.take() {
            r.shared.close();
            if let Some(streaming) = r.streaming.take() {
                streaming.stop()?;
            }
        }
        Ok(())
    }

    /// The next decoded sample from the queue, stamped (not yet paced).
    async fn take_sample(&mut self) -> Result<Stamped<PoseSample>> {
        let timeout = Duration::from_secs_f64(self.config.timeout_s);
        let waited_since = Instant::now();
        loop {
            let name = self.name();
            let playback = self.playback;
            let Some(run) = self.running.as_mut() else {
                return Err(RealsenseError::NotStarted { op: "read a pose" }.into());
            };
            let shared = run.shared.clone();
            let notified = shared.ready.notified();
            match shared.pop() {
                Some(Item::Error(e)) => return Err(e.into()),
                Some(Item::Pose(frame, received)) => {
                    let dropped = self.gaps.observe(frame.number);
                    let mut sample = match decode(&frame) {
                        Ok(s) => s,
                        Err(e) => {
                            tracing::warn!("{name}: {e}; the pose is skipped and counted as lost");
                            self.gaps.lose(frame.number);
                            continue;
                        }
                    };
                    if frame.domain != DOMAIN_GLOBAL_TIME && run.delivered == 0 {
                        tracing::warn!(
                            "{name}: timestamps in domain {} (a live T265 uses GLOBAL_TIME, 2)",
                            frame.domain
                        );
                    }
                    let relocalized = shared.relocalizations.swap(0, Ordering::SeqCst);
                    self.relocalizations += relocalized;
                    sample.extra.push((keys::DROPPED_BEFORE, dropped as f64));
                    sample.extra.push((keys::RELOCALIZED, relocalized as f64));
                    let host = if playback {
                        let (t0, ms0) = *run
                            .anchor
                            .get_or_insert((self.clock.now(), frame.timestamp_ms));
                        let offset = ((frame.timestamp_ms - ms0) / 1000.0).max(0.0);
                        (t0 + Duration::from_secs_f64(offset)).max(run.last_stamp)
                    } else {
                        received
                    };
                    run.last_stamp = host;
                    run.delivered += 1;
                    return Ok(Stamped {
                        host,
                        device_s: Some(frame.timestamp_ms / 1000.0),
                        value: sample,
                    });
                }
                None => {}
            }
            if playback
                && (run.delivered > 0 || !shared.is_empty())
                && match run.streaming.as_mut() {
                    Some(st) => st.playback_finished()? == Some(true),
                    None => true,
                }
                && shared.is_empty()
            {
                return Err(RealsenseError::EndOfRecording {
                    path: name,
                    poses: run.delivered,
                }
                .into());
            }
            let elapsed = waited_since.elapsed();
            if elapsed >= timeout {
                return Err(RealsenseError::Timeout {
                    after_s: timeout.as_secs_f64(),
                }
                .into());
            }
            // A recording's end shows only in its status: look again every 20 ms.
            let slice = if playback {
                Duration::from_millis(20)
            } else {
                timeout - elapsed
            };
            let _ = tokio::time::timeout(slice.min(timeout - elapsed), notified).await;
        }
    }
}

fn resolve(library: &Library, source: &Source) -> Result<Session> {
    Session::resolve(library, source).map_err(|e| match (source, e) {
        (Source::Bag { path }, RealsenseError::Call { message, function, .. }) => RealsenseError::BadRecording {
            path: path.display().to_string(),
            detail: format!("{function}: {message} (is it a librealsense ROS1 .bag with a pose stream, and complete?)"),
        }
        .into(),
        (Source::Live { serial }, RealsenseError::Call { message, .. }) if message.contains("No device connected") => {
            RealsenseError::NoDevice {
                serial: serial.clone(),
                library: library.path().display().to_string(),
            }
            .into()
        }
        (_, e) => e.into(),
    })
}

#[async_trait]
impl<K: Clock + Clone + 'static> PoseTracker for T265Tracker<K> {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(DeviceInfo {
            backend: "t265".into(),
            vendor: "Intel".into(),
            model: self
                .text
                .name
                .clone()
                .unwrap_or_else(|| "Intel RealSense T265".into()),
            serial: self.text.serial.clone(),
            firmware: match (&self.text.firmware, &self.source) {
                (Some(f), _) => Some(f.clone()),
                (None, Source::Bag { path }) => Some(format!(
                    "recording {} (librealsense {})",
                    path.file_name()
                        .map(|f| f.to_string_lossy().into_owned())
                        .unwrap_or_default(),
                    self.library.version_text()
                )),
                (None, Source::Live { .. }) => None,
            },
        })
    }

    fn nominal_rate_hz(&self) -> Result<f64> {
        Ok(POSE_RATE_HZ)
    }

    async fn start(&mut self) -> Result<()> {
        if self.running.is_some() {
            return Ok(());
        }
        block_in_place_or_run(|| self.start_stream())
    }

    async fn stop(&mut self) -> Result<()> {
        block_in_place_or_run(|| self.stop_stream())
    }

    async fn next_sample(&mut self) -> Result<Stamped<PoseSample>> {
        if self.pending.is_none() {
            let s = self.take_sample().await?;
            self.pending = Some(s);
        }
        if self.playback
            && self.config.pace_playback
            && let Some(due) = self.pending.as_ref().map(|p| p.host)
        {
            self.clock.sleep_until(due).await;
        }
        self.pending
            .take()
            .ok_or_else(|| RealsenseError::NotStarted { op: "read a pose" }.into())
    }

    /// Restarts the stream: a new tracking run whose origin is the current pose (the map
    /// is dropped unless `map_preservation` is on). A recording plays again from its start.
    async fn reset(&mut self) -> Result<()> {
        if self.running.is_none() {
            return Err(RealsenseError::NotStarted { op: "reset" }.into());
        }
        block_in_place_or_run(|| {
            self.stop_stream()?;
            self.start_stream()
        })
    }
}

/// Runs blocking librealsense calls (resolving, starting and stopping a pipeline can take
/// a second on a live device) without stalling the runtime's other tasks where it allows it
/// (a multi-threaded runtime), and directly otherwise.
fn block_in_place_or_run<R>(f: impl FnOnce() -> R) -> R {
    match tokio::runtime::Handle::try_current().map(|h| h.runtime_flavor()) {
        Ok(tokio::runtime::RuntimeFlavor::MultiThread) => tokio::task::block_in_place(f),
        _ => f(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ffi::RawPose;

    fn pose(number: u64) -> Item {
        Item::Pose(
            PoseFrame {
                number,
                timestamp_ms: number as f64 * 5.0,
                domain: 2,
                pose: RawPose::default(),
            },
            Timestamp::ZERO,
        )
    }

    fn number(item: Option<Item>) -> Option<u64> {
        match item {
            Some(Item::Pose(p, _)) => Some(p.number),
            _ => None,
        }
    }

    #[test]
    fn a_live_queue_drops_the_oldest_and_the_gap_shows_it() {
        let q = Shared::new(3, false);
        for n in 1..=5 {
            q.push(pose(n));
        }
        let mut gaps = FrameGaps::default();
        let got: Vec<u64> = std::iter::from_fn(|| number(q.pop())).collect();
        assert_eq!(got, [3, 4, 5]);
        gaps.observe(1);
        let lost: u64 = got.iter().map(|&n| gaps.observe(n)).sum();
        assert_eq!(lost, 1, "frame 2 was dropped for frame 5");
    }

    #[tokio::test]
    async fn a_recording_queue_waits_for_space_and_lets_go_on_close() {
        let q = Shared::new(2, true);
        q.push(pose(1));
        q.push(pose(2));
        let producer = {
            let q = q.clone();
            std::thread::spawn(move || (3..=6).for_each(|n| q.push(pose(n))))
        };
        // The producer waits for room instead of dropping: every pose arrives, in order.
        let mut got = Vec::new();
        while got.len() < 6 {
            let n = fastumi_core::testing::eventually(
                "the next pose",
                Duration::from_secs(10),
                || async { number(q.pop()) },
            )
            .await
            .unwrap_or_else(|e| panic!("{e}"));
            got.push(n);
        }
        assert_eq!(got, [1, 2, 3, 4, 5, 6]);
        producer.join().unwrap_or_else(|_| panic!("producer"));
        // Closing releases a waiting producer and refuses new poses.
        q.push(pose(7));
        q.push(pose(8));
        let blocked = {
            let q = q.clone();
            std::thread::spawn(move || q.push(pose(9)))
        };
        q.close();
        blocked
            .join()
            .unwrap_or_else(|_| panic!("blocked producer"));
        q.push(pose(10));
        assert_eq!(q.lock().items.len(), 2);
    }
}
