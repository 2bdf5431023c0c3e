//! The collection pipeline: synchronized recording of a [`PoseTracker`] and a [`Camera`]
//! into FastUMI episode files.
//!
//! ```text
//!  tracker task --try_send--> [bounded queue] --\
//!                                                 >-- episode loop: decimate frames, keep
//!  camera task  --try_send--> [bounded queue] --/     the full pose stream, stop on Enter /
//!                                                     duration / steps / fault / Ctrl-C
//!                                                        |
//!                        | each kept frame --> [small queue] --> spool thread (LZ4) --> .spool/episode_<i>.frames
//!                        v
//!                    pair each kept frame with the pose interpolated at its time,
//!                    quality report --> .spool/episode_<i>.json (fsync)
//!                    --> [writer thread: one spooled episode at a time] --> .hdf5.tmp, fsync, rename
//! ```
//!
//! - Each sensor is read in its own task, so a slow consumer never delays a device read; a
//!   sample that does not fit its queue is dropped and counted (none in a healthy run).
//!   Queues are new for every episode.
//! - Retained frames (the camera's `Bytes`, never copied) stream to a spool file during
//!   the episode, encoded and written by a spool thread beside the loop (see [`spool`]);
//!   when the episode ends its spool is complete and fsynced, and the next episode starts
//!   at once. Compression and writing happen on a writer thread that takes spooled
//!   episodes one at a time and runs at idle priority while an episode records: a backlog
//!   costs disk, never memory, waiting or acquisition's CPU. Memory is bounded by the
//!   camera queue (in bytes), the spool queue and the episode being written, whatever the
//!   session's length. Complete
//!   spools left by an interrupted session are finished by the next recorder in the same
//!   directory ([`Recorder::resumed_spools`]).
//! - Faults (tracker stops, camera stalls, Ctrl-C) end the episode: what was captured is
//!   saved, marked incomplete with the reason. A write failure (full disk) removes the
//!   partial file (the spool stays) and makes the next [`Recorder::record_episode`]
//!   refuse; earlier files are never touched.

mod extra;
mod operator;
pub mod recover;
mod session;
pub mod spool;
mod sync;
mod writer;

use std::path::{Path, PathBuf};
use std::time::Duration;

use bytes::Bytes;
use serde::{Deserialize, Serialize};
use tokio::sync::{mpsc, watch};

pub use extra::PREFIX as TRACKER_EXTRA_PREFIX;
pub use operator::spawn_cycle_operator;
pub use session::{SessionEvent, SessionPlan, SessionReport, run_session};
pub use spool::SpoolCodec;
pub use sync::{FrameDecimator, Paired, Pairing, Spread, TimedPose, common_rate_hz, pair};
pub use writer::{Background, EpisodeWriter, WriteReport};

use crate::clock::{Clock, Timestamp};
use crate::device::{Camera, Confidence, DeviceInfo, Frame, PixelFormat, PoseTracker, Stamped};
use crate::episode::{
    ChannelOrder, Episode, EpisodeMeta, ImageStack, SCHEMA_VERSION, Table, TrackerStream,
    WriteOptions,
};
use crate::error::{Error, ErrorKind, Result};
use crate::geometry::pose_is_finite;
use crate::quality::{self, QualityConfig, QualityReport};

/// Settings of the collection loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CollectConfig {
    /// Step rate (Hz); default: the greatest common frequency of tracker and camera.
    pub rate_hz: Option<f64>,
    /// Interpolated (default) or nearest-neighbour poses.
    pub pairing: Pairing,
    /// Longest gap between the two poses a frame is interpolated between (s).
    pub max_span_s: f64,
    /// Frames the camera queue holds.
    pub frame_queue: usize,
    /// Bytes of pixels the camera queue holds (whichever of this and `frame_queue` is
    /// reached first; at least one frame is always let in): what bounds acquisition's
    /// memory whatever the frame size.
    pub frame_queue_bytes: u64,
    /// Samples the tracker queue holds.
    pub pose_queue: usize,
    /// Stop after this many steps (the public tooling records 180).
    pub fixed_steps: Option<usize>,
    /// Stop after this long (s), when the operator does not stop first.
    pub duration_s: Option<f64>,
    /// Subtracted from frame receipt times (s): exposure-to-host latency.
    pub camera_latency_s: f64,
    /// Subtracted from pose receipt times (s).
    pub tracker_latency_s: f64,
    /// Retained frames waiting for the spool file (the disk) before the episode loop waits.
    pub spool_queue: usize,
    /// How retained frames are stored in the spool.
    pub spool_codec: SpoolCodec,
    /// While an episode records, the writer thread runs at idle priority (Linux
    /// `SCHED_IDLE`: only on CPU time nothing else wants), so compression never takes CPU
    /// from acquisition; between episodes and after the session it runs normally.
    pub background_writer: bool,
    /// Root attribute `sim` of the files (false: recorded data, what the public files and
    /// tools expect; simulated devices are named in the device-info attributes).
    pub sim: bool,
    /// How files are written.
    pub write: WriteOptions,
    /// Quality thresholds (low-confidence exclusion uses `quality.min_confidence`).
    pub quality: QualityConfig,
}

impl Default for CollectConfig {
    fn default() -> Self {
        CollectConfig {
            rate_hz: None,
            pairing: Pairing::Interpolate,
            max_span_s: 0.1,
            frame_queue: 120,
            frame_queue_bytes: 256 << 20,
            pose_queue: 2000,
            fixed_steps: None,
            duration_s: None,
            camera_latency_s: 0.0,
            tracker_latency_s: 0.0,
            spool_queue: 8,
            spool_codec: SpoolCodec::Lz4,
            background_writer: true,
            sim: false,
            write: WriteOptions::default(),
            quality: QualityConfig::default(),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Signal {
    Run,
    Stop,
    Cancel(String),
}

/// Starts and stops episodes from outside the loop: the operator's Enter ([`press`]
/// starts an episode when none is running and stops the running one), `stop`, and Ctrl-C
/// (`cancel`, which also ends the session). Clone it freely.
///
/// [`press`]: Control::press
#[derive(Debug, Clone)]
pub struct Control {
    tx: std::sync::Arc<watch::Sender<Signal>>,
    starts: std::sync::Arc<tokio::sync::Semaphore>,
    recording: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl Default for Control {
    fn default() -> Self {
        Self::new()
    }
}

impl Control {
    /// A control in the running state.
    pub fn new() -> Self {
        Control {
            tx: std::sync::Arc::new(watch::channel(Signal::Run).0),
            starts: std::sync::Arc::new(tokio::sync::Semaphore::new(0)),
            recording: std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false)),
        }
    }
    /// The operator's key press: stops the running episode, or allows the next to start.
    pub fn press(&self) {
        if self.recording.load(std::sync::atomic::Ordering::SeqCst) {
            self.stop();
        } else {
            self.starts.add_permits(1);
        }
    }
    /// Waits for a [`press`](Self::press); false when the session was cancelled instead.
    pub async fn wait_for_start(&self) -> bool {
        let mut signal = self.tx.subscribe();
        loop {
            if self.is_cancelled() {
                return false;
            }
            tokio::select! {
                p = self.starts.acquire() => {
                    if let Ok(p) = p {
                        p.forget();
                    }
                    return !self.is_cancelled();
                }
                r = signal.changed() => if r.is_err() { return false },
            }
        }
    }
    /// Ends the current episode normally (the operator's stop).
    pub fn stop(&self) {
        self.tx.send_if_modified(|s| {
            if *s == Signal::Run {
                *s = Signal::Stop;
                true
            } else {
                false
            }
        });
    }
    /// Ends the current episode as incomplete and the session with it (Ctrl-C).
    pub fn cancel(&self, reason: impl Into<String>) {
        self.tx.send_replace(Signal::Cancel(reason.into()));
    }
    /// True while an episode records.
    pub fn is_recording(&self) -> bool {
        self.recording.load(std::sync::atomic::Ordering::SeqCst)
    }
    /// True once cancelled.
    pub fn is_cancelled(&self) -> bool {
        matches!(*self.tx.borrow(), Signal::Cancel(_))
    }
    fn rearm(&self) {
        self.tx.send_if_modified(|s| {
            if *s == Signal::Stop {
                *s = Signal::Run;
                true
            } else {
                false
            }
        });
    }
}

/// Per-episode sync statistics, stored in the file's `fastumi/` `sync` attribute.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct SyncStats {
    /// Step rate (Hz).
    pub rate_hz: f64,
    /// Pairing mode.
    pub pairing: Pairing,
    /// Nominal camera and tracker rates (Hz).
    pub camera_rate_hz: f64,
    /// Nominal tracker rate (Hz).
    pub tracker_rate_hz: f64,
    /// Frames received from the camera.
    pub frames_received: u64,
    /// Frames dropped because the queue was full.
    pub frames_dropped: u64,
    /// Frames the camera's own sequence numbers say never reached the loop (lost by the
    /// driver, dropped or skipped as corrupt by the backend): gaps between consecutive
    /// received frames.
    #[serde(default)]
    pub frames_skipped: u64,
    /// Frames retained by the decimator.
    pub frames_retained: u64,
    /// Retained frames without usable poses around them (not stored).
    pub frames_unpaired: u64,
    /// Poses received.
    pub poses_received: u64,
    /// Poses dropped because the queue was full.
    pub poses_dropped: u64,
    /// Non-finite poses refused.
    pub poses_invalid: u64,
    /// Poses the tracker itself says it lost (gaps in its frame numbers, reported as
    /// `PoseSample::DROPPED_BEFORE`), before the samples of this episode.
    #[serde(default)]
    pub poses_lost_by_device: u64,
    /// Steps whose pose was re-filled around low-confidence samples.
    pub poses_filled: u64,
    /// Measured camera rate over the episode (Hz).
    pub measured_camera_hz: f64,
    /// Measured tracker rate over the episode (Hz).
    pub measured_tracker_hz: f64,
    /// |frame time - nearest raw pose time| (s).
    pub nearest_dt_s: Option<Spread>,
    /// Time between the two poses each frame was interpolated between (s).
    pub span_s: Option<Spread>,
}

/// How an episode went, returned as soon as acquisition ends (the file may still be being
/// written: see [`WriteReport`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// Index in the output directory.
    pub index: u64,
    /// Where the file is being written.
    pub path: PathBuf,
    /// Steps stored.
    pub steps: usize,
    /// Recorded length (s).
    pub duration_s: f64,
    /// False when cut short.
    pub complete: bool,
    /// Why, when cut short.
    pub incomplete_reason: Option<String>,
    /// Sync statistics.
    pub sync: SyncStats,
    /// Quality report.
    pub quality: QualityReport,
}

/// A snapshot for a progress line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Progress {
    /// Episode index.
    pub index: u64,
    /// Time since the episode's start (s).
    pub elapsed_s: f64,
    /// Steps retained so far.
    pub steps: usize,
    /// Frames and poses received per second so far.
    pub camera_hz: f64,
    /// Poses received per second so far.
    pub tracker_hz: f64,
    /// Samples dropped so far (frames + poses).
    pub dropped: u64,
    /// Confidence of the last pose.
    pub confidence: Option<Confidence>,
    /// Episodes waiting for compression (spooled, not yet written as HDF5).
    pub backlog: usize,
}

#[derive(Debug, Default)]
struct ReaderStats {
    received: u64,
    dropped: u64,
    /// Gaps in the device's sequence numbers (cameras).
    skipped: u64,
    fault: Option<Error>,
}

/// Records episodes from a tracker and a camera on one clock.
#[derive(Debug)]
pub struct Recorder<P, C, K> {
    tracker: Option<P>,
    camera: Option<C>,
    clock: K,
    config: CollectConfig,
    out_dir: PathBuf,
    writer: EpisodeWriter,
    next_index: u64,
    resumed: (Vec<u64>, Vec<u64>),
    recovered: (Vec<recover::Recovered>, Vec<recover::Lost>),
    started_at: Option<Timestamp>,
    rates: (f64, f64),
    infos: (Option<DeviceInfo>, Option<DeviceInfo>),
}

/// The first index not used by an `episode_<idx>.hdf5` in `dir` nor by a spool in it.
pub fn next_free_index(dir: &Path) -> u64 {
    let files = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter_map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    name.strip_prefix("episode_")?
                        .strip_suffix(".hdf5")?
                        .parse::<u64>()
                        .ok()
                })
                .map(|i| i + 1)
                .max()
                .unwrap_or(0)
        })
        .unwrap_or(0);
    let (complete, partial) = spool::list_spools(&spool::spool_dir(dir));
    complete
        .into_iter()
        .chain(partial)
        .map(|i| i + 1)
        .fold(files, u64::max)
}

impl<P, C, K> Recorder<P, C, K>
where
    P: PoseTracker + 'static,
    C: Camera + 'static,
    K: Clock + Clone + 'static,
{
    /// A recorder writing into `out_dir` (created if needed). Episode indices continue
    /// after the files already there, which are never overwritten. Complete spools left
    /// in `out_dir/.spool` by an interrupted session are queued for writing first.
    pub fn new(
        tracker: P,
        camera: C,
        clock: K,
        config: CollectConfig,
        out_dir: impl Into<PathBuf>,
    ) -> Result<Self> {
        let out_dir = out_dir.into();
        let cr = camera.nominal_rate_hz()?;
        if let Some(r) = config.rate_hz
            && !(r.is_finite() && r > 0.0 && r <= cr)
        {
            return Err(Error::config(
                "collect rate_hz",
                format!("{r} Hz: must be > 0 and at most the camera's {cr} Hz"),
            ));
        }
        Self::with_writer_hold(tracker, camera, clock, config, out_dir, None)
    }

    /// Like [`new`](Self::new); before each file the writer thread takes `hold` (tests
    /// keep it locked to stand for a compressor that cannot keep up; the record benchmark,
    /// to run the previous whole-episode writer beside the recorder for comparison).
    #[doc(hidden)]
    pub fn with_writer_hold(
        tracker: P,
        camera: C,
        clock: K,
        config: CollectConfig,
        out_dir: PathBuf,
        hold: Option<std::sync::Arc<std::sync::Mutex<()>>>,
    ) -> Result<Self> {
        std::fs::create_dir_all(&out_dir).map_err(|e| Error::io("creating", &out_dir, e))?;
        let tr = tracker.nominal_rate_hz()?;
        let cr = camera.nominal_rate_hz()?;
        let spool_dir = spool::spool_dir(&out_dir);
        let writer = EpisodeWriter::spawn_held(config.write.clone(), spool_dir.clone(), hold)?;
        // Episodes cut off by a process that died become complete (truncated) spools first.
        let mut recovered = Vec::new();
        let mut lost = Vec::new();
        for i in spool::list_spools(&spool_dir).1 {
            match recover::recover_partial(&spool_dir, i) {
                Ok(r) => recovered.push(r),
                Err(e) => lost.push(recover::Lost {
                    index: i,
                    reason: e.to_string(),
                }),
            }
        }
        let (complete, partial) = spool::list_spools(&spool_dir);
        for &i in &complete {
            let path = out_dir.join(format!("episode_{i}.hdf5"));
            if path.exists() {
                // Written, but the spool was not yet deleted when the session stopped.
                spool::remove(&spool_dir, i);
            } else {
                writer.submit(i, path)?;
            }
        }
        Ok(Recorder {
            resumed: (complete, partial),
            recovered: (recovered, lost),
            infos: (tracker.info().ok(), camera.info().ok()),
            tracker: Some(tracker),
            camera: Some(camera),
            clock,
            next_index: next_free_index(&out_dir),
            out_dir,
            config,
            writer,
            started_at: None,
            rates: (tr, cr),
        })
    }

    /// The step rate in use (Hz).
    pub fn rate_hz(&self) -> Result<f64> {
        match self.config.rate_hz {
            Some(r) => Ok(r),
            None => common_rate_hz(self.rates.0, self.rates.1).ok_or_else(|| {
                Error::config(
                    "collect rates",
                    format!("tracker {} Hz, camera {} Hz", self.rates.0, self.rates.1),
                )
            }),
        }
    }

    /// Rig-clock time at which the devices were started.
    pub fn started_at(&self) -> Option<Timestamp> {
        self.started_at
    }

    /// The settings.
    pub fn config(&self) -> &CollectConfig {
        &self.config
    }

    /// The tracker, between episodes.
    pub fn tracker_mut(&mut self) -> Option<&mut P> {
        self.tracker.as_mut()
    }

    /// Starts both devices.
    pub async fn start(&mut self) -> Result<()> {
        let (Some(t), Some(c)) = (self.tracker.as_mut(), self.camera.as_mut()) else {
            return Err(Error::invalid_data(
                "recorder",
                "devices were lost in a fault",
            ));
        };
        t.start().await?;
        c.start().await?;
        self.started_at = Some(self.clock.now());
        Ok(())
    }

    /// Environment validation over the configured window; refuses with the reason.
    pub async fn validate_environment(&mut self) -> Result<quality::EnvironmentReport> {
        let t = self
            .tracker
            .as_mut()
            .ok_or_else(|| Error::invalid_data("recorder", "no tracker"))?;
        quality::validate_environment(t, &self.clock, &self.config.quality).await
    }

    /// Re-initializes the tracker at a stationary reference (after a drift flag).
    pub async fn reinitialize_tracker(&mut self, still_s: f64) -> Result<()> {
        let t = self
            .tracker
            .as_mut()
            .ok_or_else(|| Error::invalid_data("recorder", "no tracker"))?;
        quality::reinitialize(t, &self.clock, still_s).await
    }

    /// Spools found when the recorder was created: the complete ones (queued for writing
    /// before anything new) and frame files without their step table (episodes cut off
    /// before they ended, e.g. by a crash: left in place, not recoverable).
    pub fn resumed_spools(&self) -> (&[u64], &[u64]) {
        (&self.resumed.0, &self.resumed.1)
    }

    /// Episodes an earlier process was recording when it died: those recovered from their
    /// spools (truncated; they are among [`resumed_spools`](Self::resumed_spools)' complete
    /// ones) and those that could not be, with the reason.
    pub fn recovered_spools(&self) -> (&[recover::Recovered], &[recover::Lost]) {
        (&self.recovered.0, &self.recovered.1)
    }

    /// Waits until the writer finishes a file (at once when nothing is pending).
    pub async fn wait_for_writer(&self) {
        self.writer.wait_for_progress().await;
    }

    /// Episodes handed to the writer and not yet written as HDF5 (they are spooled).
    pub fn pending_writes(&self) -> usize {
        self.writer.pending()
    }

    /// Results of the writes finished so far (drains them).
    pub fn finished_writes(&mut self) -> Vec<WriteReport> {
        self.writer.finished()
    }

    /// Records one episode until the operator stops it (`control.stop()`), the configured
    /// duration or step count is reached, a device fails or `control.cancel` is called, and
    /// hands it to the writer. Returns as soon as acquisition ends and the episode's spool
    /// is durable; never waits for the writer.
    pub async fn record_episode(
        &mut self,
        control: &Control,
        on_progress: &mut (dyn FnMut(&Progress) + Send),
    ) -> Result<EpisodeSummary> {
        if let Some(e) = self.writer.fatal() {
            return Err(e);
        }
        if control.is_cancelled() {
            return Err(Error::Cancelled {
                reason: "session cancelled".into(),
            });
        }
        let rate_hz = self.rate_hz()?;
        let (Some(mut tracker), Some(mut camera)) = (self.tracker.take(), self.camera.take())
        else {
            return Err(Error::invalid_data(
                "recorder",
                "a device did not come back from the previous episode",
            ));
        };
        let index = self.next_index;
        let spool_dir = spool::spool_dir(&self.out_dir);
        let mut frame_spool = match spool::FrameSpool::create(
            &spool_dir,
            index,
            self.config.spool_queue,
            self.config.spool_codec,
        ) {
            Ok(s) => s,
            Err(e) => {
                self.tracker = Some(tracker);
                self.camera = Some(camera);
                return Err(e);
            }
        };
        let backlog = self.writer.pending();
        // Dropped when this function returns, however it returns: normal priority again.
        let _background = self
            .config
            .background_writer
            .then(|| self.writer.background());
        control.rearm();
        let mut signal = control.tx.subscribe();
        signal.mark_unchanged();
        control
            .recording
            .store(true, std::sync::atomic::Ordering::SeqCst);
        let _recording = RecordingFlag(&control.recording);

        let cfg = self.config.clone();
        let (ftx, mut frx) = mpsc::channel::<Stamped<Frame>>(cfg.frame_queue.max(1));
        let (ptx, mut prx) = mpsc::channel(cfg.pose_queue.max(1));
        let (halt_tx, halt_rx) = watch::channel(false);

        let drops = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        // Samples a device buffered before the episode started are not part of it; the
        // readers discard them before they can crowd the queues.
        let t0 = self.clock.now();
        // What a recovery needs if the process dies before the episode ends.
        let start = recover::StartRecord {
            meta: EpisodeMeta {
                sim: cfg.sim,
                schema_version: SCHEMA_VERSION,
                complete: false,
                index: Some(index),
                start_time_s: t0.as_secs_f64(),
                tracker: self.infos.0.clone(),
                camera: self.infos.1.clone(),
                ..Default::default()
            },
            config: cfg.clone(),
            rate_hz,
        };
        if let Err(e) = frame_spool.begin_journal(&start) {
            drop(frame_spool);
            spool::remove(&spool_dir, index);
            self.tracker = Some(tracker);
            self.camera = Some(camera);
            return Err(e);
        }
        let stale_before = t0 - Duration::from_secs_f64(cfg.max_span_s.max(0.0));
        let cam_drops = drops.clone();
        let trk_drops = drops.clone();
        // Pixel bytes in the camera queue: the reader takes, the loop gives back on receipt.
        let queued_bytes = std::sync::Arc::new(ByteBudget::new(cfg.frame_queue_bytes));
        let cam_queued = queued_bytes.clone();
        let mut halt = halt_rx.clone();
        let cam_task = tokio::spawn(async move {
            let mut st = ReaderStats::default();
            let mut last_sequence: Option<u64> = None;
            loop {
                tokio::select! {
                    biased;
                    _ = halt.changed() => break,
                    r = camera.next_frame() => match r {
                        Ok(f) if f.host < stale_before => {}
                        Ok(f) => {
                            st.received += 1;
                            let seq = f.value.sequence;
                            if let Some(prev) = last_sequence.replace(seq) {
                                st.skipped += seq.saturating_sub(prev).saturating_sub(1);
                            }
                            let n = f.value.data.len() as u64;
                            let admitted = cam_queued.try_take(n);
                            if !admitted || ftx.try_send(f).is_err() {
                                if admitted {
                                    cam_queued.give_back(n);
                                }
                                st.dropped += 1;
                                cam_drops.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            }
                        }
                        Err(e) => {
                            st.fault = Some(e);
                            break;
                        }
                    },
                }
            }
            (camera, st)
        });
        let mut halt = halt_rx;
        let trk_task = tokio::spawn(async move {
            let mut st = ReaderStats::default();
            loop {
                tokio::select! {
                    biased;
                    _ = halt.changed() => break,
                    r = tracker.next_sample() => match r {
                        Ok(p) if p.host < stale_before => {}
                        Ok(p) => {
                            st.received += 1;
                            if ptx.try_send(p).is_err() {
                                st.dropped += 1;
                                trk_drops.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            }
                        }
                        Err(e) => {
                            st.fault = Some(e);
                            break;
                        }
                    },
                }
            }
            (tracker, st)
        });

        let mut decimator = FrameDecimator::new(rate_hz, self.rates.1);
        let mut frame_shape: Option<(u32, u32, ChannelOrder)> = None;
        let mut frame_t: Vec<f64> = Vec::new();
        let mut frame_seq: Vec<i64> = Vec::new();
        let mut poses: Vec<TimedPose> = Vec::new();
        let mut extras = extra::ExtraRows::default();
        let mut poses_invalid = 0u64;
        let (mut frames_seen, mut poses_seen) = (0u64, 0u64);
        let mut ending_at: Option<Timestamp> = None;
        let deadline = cfg
            .duration_s
            .map(|d| t0 + Duration::from_secs_f64(d.max(0.0)));
        let grace = Duration::from_secs_f64((3.0 / self.rates.0).max(0.005));
        let mut incomplete: Option<String> = None;
        let mut camera_done = false;
        let mut tracker_done = false;
        let mut next_progress = 0.0;
        let mut frame_error: Option<Error> = None;
        let mut spool_error: Option<Error> = None;

        loop {
            let wake = match (ending_at, deadline) {
                (Some(e), _) => Some(e),
                (None, d) => d,
            };
            let clock = self.clock.clone();
            let sleeper = async move {
                match wake {
                    Some(t) => clock.sleep_until(t).await,
                    None => std::future::pending::<()>().await,
                }
            };
            tokio::select! {
                biased;
                r = signal.changed() => {
                    let s = if r.is_ok() { signal.borrow_and_update().clone() } else { Signal::Stop };
                    match s {
                        Signal::Run => {}
                        Signal::Stop => break,
                        Signal::Cancel(reason) => {
                            incomplete = Some(format!("cancelled: {reason}"));
                            break;
                        }
                    }
                }
                () = sleeper => {
                    if ending_at.is_some() {
                        break;
                    }
                    // Duration reached: give the tracker a moment to bracket the last frame.
                    ending_at = Some(self.clock.now() + grace);
                }
                f = frx.recv(), if !camera_done => match f {
                    Some(f) => {
                        queued_bytes.give_back(f.value.data.len() as u64);
                        frames_seen += 1;
                        if ending_at.is_some() {
                            continue;
                        }
                        let t = f.host.secs_since(t0) - cfg.camera_latency_s;
                        if t < 0.0 || !decimator.keep(t) {
                            continue;
                        }
                        let sequence = f.value.sequence as i64;
                        let px = match frame_pixels(&mut frame_shape, f.value) {
                            Ok(px) => px,
                            Err(e) => {
                                frame_error = Some(e);
                                break;
                            }
                        };
                        if let Err(e) = frame_spool.push(px, t, sequence, frame_shape).await {
                            spool_error = Some(e);
                            break;
                        }
                        frame_t.push(t);
                        frame_seq.push(sequence);
                        if cfg.fixed_steps.is_some_and(|n| frame_t.len() >= n) {
                            ending_at = Some(self.clock.now() + grace);
                        }
                    }
                    None => {
                        camera_done = true;
                        break;
                    }
                },
                p = prx.recv(), if !tracker_done => match p {
                    Some(p) => {
                        poses_seen += 1;
                        let t = p.host.secs_since(t0) - cfg.tracker_latency_s;
                        if !pose_is_finite(&p.value.pose) {
                            poses_invalid += 1;
                            continue;
                        }
                        if t < -cfg.max_span_s {
                            // Buffered from before the episode: not part of it.
                            continue;
                        }
                        let tp = TimedPose { t_s: t, pose: p.value.pose, confidence: p.value.confidence };
                        frame_spool.journal_pose(&tp);
                        poses.push(tp);
                        extras.push(p.value.extra);
                        let elapsed = self.clock.now().secs_since(t0);
                        if elapsed >= next_progress && elapsed > 0.1 {
                            next_progress = elapsed + 0.5;
                            on_progress(&Progress {
                                index,
                                elapsed_s: elapsed,
                                steps: frame_t.len(),
                                camera_hz: frames_seen as f64 / elapsed.max(1e-9),
                                tracker_hz: poses_seen as f64 / elapsed.max(1e-9),
                                dropped: drops.load(std::sync::atomic::Ordering::Relaxed),
                                confidence: Some(p.value.confidence),
                                backlog,
                            });
                        }
                    }
                    None => {
                        tracker_done = true;
                        break;
                    }
                },
            }
        }
        let _ = halt_tx.send(true);
        // Poses already queued arrived before the stop: keep them, they bracket the last frames.
        while let Ok(p) = prx.try_recv() {
            if pose_is_finite(&p.value.pose) {
                let tp = TimedPose {
                    t_s: p.host.secs_since(t0) - cfg.tracker_latency_s,
                    pose: p.value.pose,
                    confidence: p.value.confidence,
                };
                frame_spool.journal_pose(&tp);
                poses.push(tp);
                extras.push(p.value.extra);
            } else {
                poses_invalid += 1;
            }
        }
        let end = self.clock.now();
        let spooled = match spool_error {
            Some(e) => Err(e),
            None => frame_spool.finish().await,
        };
        let (camera, cam_st) = cam_task
            .await
            .map_err(|e| Error::invalid_data("camera task", e.to_string()))?;
        let (tracker, trk_st) = trk_task
            .await
            .map_err(|e| Error::invalid_data("tracker task", e.to_string()))?;
        self.tracker = Some(tracker);
        self.camera = Some(camera);
        let spooled = match spooled {
            Ok(n) => n,
            Err(e) => {
                // The frames could not reach the disk (full disk). What did reach it stays
                // spooled with its journal: `fastumi recover` (or the next recorder, once
                // there is space) turns it into a truncated episode.
                self.next_index += 1;
                return Err(e);
            }
        };
        if incomplete.is_none() {
            incomplete = if let Some(e) = frame_error {
                Some(format!("camera delivered an unusable frame: {e}"))
            } else if let Some(e) = trk_st.fault.as_ref().filter(|_| tracker_done) {
                Some(format!("tracker stopped delivering: {e}"))
            } else {
                cam_st
                    .fault
                    .as_ref()
                    .filter(|_| camera_done)
                    .map(|e| format!("camera stalled: {e}"))
            };
        }
        // Sorted by time, the extras in the same order.
        let mut order: Vec<usize> = (0..poses.len()).collect();
        order.sort_by(|&a, &b| poses[a].t_s.total_cmp(&poses[b].t_s));
        let poses: Vec<TimedPose> = order.iter().map(|&i| poses[i]).collect();
        let extra_columns = extras.columns(&order);

        // Pair every retained frame; frames without usable poses around them are dropped.
        let shape = frame_shape.unwrap_or((0, 0, ChannelOrder::Bgr));
        let mut kept_frames: Vec<u64> = Vec::new();
        let frame_t = &frame_t[..frame_t.len().min(spooled.frames as usize)];
        let mut step_poses = Vec::new();
        let mut step_t = Vec::new();
        let mut seqs = Vec::new();
        let mut filled = Vec::new();
        let mut dts = Vec::new();
        let mut spans = Vec::new();
        for (i, &t) in frame_t.iter().enumerate() {
            let Some(p) = pair(
                t,
                &poses,
                cfg.pairing,
                cfg.quality.min_confidence,
                cfg.max_span_s,
            ) else {
                continue;
            };
            kept_frames.push(i as u64);
            step_poses.push(p.pose);
            step_t.push(t);
            seqs.push(frame_seq.get(i).copied().unwrap_or(-1));
            filled.push(u8::from(p.filled));
            dts.push(p.nearest_dt_s);
            spans.push(p.span_s);
        }
        let kept = kept_frames.len();

        let elapsed = end.secs_since(t0).max(1e-9);
        let sync = SyncStats {
            rate_hz,
            pairing: cfg.pairing,
            camera_rate_hz: self.rates.1,
            tracker_rate_hz: self.rates.0,
            frames_received: cam_st.received,
            frames_dropped: cam_st.dropped,
            frames_skipped: cam_st.skipped,
            frames_retained: frame_t.len() as u64,
            frames_unpaired: (frame_t.len() - kept) as u64,
            poses_received: trk_st.received,
            poses_dropped: trk_st.dropped,
            poses_invalid,
            poses_lost_by_device: extras.lost_by_device(),
            poses_filled: filled.iter().filter(|&&f| f != 0).count() as u64,
            measured_camera_hz: cam_st.received as f64 / elapsed,
            measured_tracker_hz: trk_st.received as f64 / elapsed,
            nearest_dt_s: Spread::of(&dts),
            span_s: Spread::of(&spans),
        };
        let qpos = Table::from_poses(&step_poses);
        let mut ep = Episode {
            meta: EpisodeMeta {
                sim: cfg.sim,
                schema_version: SCHEMA_VERSION,
                complete: incomplete.is_none(),
                incomplete_reason: incomplete.clone(),
                index: Some(index),
                start_time_s: t0.as_secs_f64(),
                tracker: self.infos.0.clone(),
                camera: self.infos.1.clone(),
                sync: serde_json::to_value(&sync).ok(),
                ..Default::default()
            },
            action: qpos.clone(),
            qpos,
            step_time_s: step_t,
            frame_sequence: seqs,
            pose_filled: filled,
            tracker: Some(TrackerStream {
                time_s: poses.iter().map(|p| p.t_s).collect(),
                poses: poses.iter().map(|p| p.pose).collect(),
                confidence: poses.iter().map(|p| p.confidence.level()).collect(),
            }),
            extra: extra_columns,
            ..Default::default()
        };
        let steps = ep.qpos.rows();
        let quality = quality::assess(&ep, &cfg.quality)?;
        ep.meta.quality = serde_json::to_value(&quality).ok();
        let path = self.out_dir.join(format!("episode_{index}.hdf5"));
        let summary = EpisodeSummary {
            index,
            path: path.clone(),
            steps,
            duration_s: ep.duration_s().unwrap_or(0.0),
            complete: ep.meta.complete,
            incomplete_reason: incomplete,
            sync,
            quality,
        };
        self.next_index += 1;
        if steps == 0 {
            // Nothing to save: say so in the summary; no file is written.
            spool::remove(&spool_dir, index);
            return Ok(summary);
        }
        if let Err(e) = spool::write_meta(&spool_dir, index, &ep, shape, spooled, kept_frames) {
            spool::remove(&spool_dir, index);
            return Err(e);
        }
        self.writer.submit(index, path)?;
        Ok(summary)
    }

    /// Stops the devices (the writer goes on; see [`finish`](Self::finish)).
    pub async fn stop_devices(&mut self) {
        if let Some(t) = self.tracker.as_mut() {
            let _ = t.stop().await;
        }
        if let Some(c) = self.camera.as_mut() {
            let _ = c.stop().await;
        }
    }

    /// Stops the devices and waits for every pending write; returns their reports.
    pub async fn finish(mut self) -> Result<Vec<WriteReport>> {
        if let Some(t) = self.tracker.as_mut() {
            let _ = t.stop().await;
        }
        if let Some(c) = self.camera.as_mut() {
            let _ = c.stop().await;
        }
        self.writer.close().await
    }
}

/// Bytes a queue may hold: taken by the producer before it sends, given back by the
/// consumer on receipt. An empty queue always admits one item, however large.
#[derive(Debug)]
struct ByteBudget {
    queued: std::sync::atomic::AtomicU64,
    cap: u64,
}

impl ByteBudget {
    fn new(cap: u64) -> Self {
        ByteBudget {
            queued: std::sync::atomic::AtomicU64::new(0),
            cap,
        }
    }

    fn try_take(&self, n: u64) -> bool {
        use std::sync::atomic::Ordering::SeqCst;
        self.queued
            .fetch_update(SeqCst, SeqCst, |q| {
                (q == 0 || q.saturating_add(n) <= self.cap).then(|| q.saturating_add(n))
            })
            .is_ok()
    }

    fn give_back(&self, n: u64) {
        use std::sync::atomic::Ordering::SeqCst;
        let _ = self
            .queued
            .fetch_update(SeqCst, SeqCst, |q| Some(q.saturating_sub(n)));
    }

    #[cfg(test)]
    fn queued(&self) -> u64 {
        self.queued.load(std::sync::atomic::Ordering::SeqCst)
    }
}

/// Clears the "recording" flag when the episode ends, however it ends.
struct RecordingFlag<'a>(&'a std::sync::atomic::AtomicBool);

impl Drop for RecordingFlag<'_> {
    fn drop(&mut self) {
        self.0.store(false, std::sync::atomic::Ordering::SeqCst);
    }
}

/// A frame's pixels as 3 channels, converting gray and YUYV to BGR and keeping RGB as it
/// is (the writer converts to the configured order); checks the size stays the same.
fn frame_pixels(shape: &mut Option<(u32, u32, ChannelOrder)>, f: Frame) -> Result<Bytes> {
    f.validate()?;
    let order = match f.format {
        PixelFormat::Rgb8 => ChannelOrder::Rgb,
        _ => ChannelOrder::Bgr,
    };
    let s = *shape.get_or_insert((f.width, f.height, order));
    if (s.0, s.1) != (f.width, f.height) {
        return Err(Error::invalid_data(
            "camera frame",
            format!(
                "size changed from {}x{} to {}x{} during the episode",
                s.0, s.1, f.width, f.height
            ),
        ));
    }
    let px = match f.format {
        PixelFormat::Bgr8 | PixelFormat::Rgb8 => f.data,
        PixelFormat::Gray8 => f
            .data
            .iter()
            .flat_map(|&g| [g, g, g])
            .collect::<Vec<u8>>()
            .into(),
        PixelFormat::Yuyv => yuyv_to_bgr(&f.data).into(),
        PixelFormat::Mjpeg => {
            return Err(Error::Unsupported {
                what: "MJPEG frames".into(),
                by: "the recorder (configure the camera for raw BGR, RGB, gray or YUYV)".into(),
            });
        }
    };
    let expected = ImageStack::new(s.0, s.1, s.2).frame_bytes();
    if px.len() != expected {
        return Err(Error::invalid_data(
            "camera frame",
            format!("{} bytes of pixels, expected {expected}", px.len()),
        ));
    }
    Ok(px)
}

fn yuyv_to_bgr(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len() / 2 * 3);
    for q in data.chunks_exact(4) {
        let (y0, u, y1, v) = (
            q[0] as f64,
            q[1] as f64 - 128.0,
            q[2] as f64,
            q[3] as f64 - 128.0,
        );
        for y in [y0, y1] {
            let r = y + 1.402 * v;
            let g = y - 0.344_136 * u - 0.714_136 * v;
            let b = y + 1.772 * u;
            out.extend([b, g, r].map(|c| c.round().clamp(0.0, 255.0) as u8));
        }
    }
    out
}

/// True for the errors that mean a device is gone rather than a bad sample.
pub fn is_device_fault(e: &Error) -> bool {
    matches!(
        e.kind(),
        ErrorKind::Timeout | ErrorKind::Connection | ErrorKind::DeviceFault
    )
}

#[cfg(test)]
mod tests;
