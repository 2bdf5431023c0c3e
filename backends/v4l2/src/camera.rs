//! [`V4l2Camera`]: the [`Camera`] on top of a [`FrameSource`].
//!
//! ```text
//!  capture thread: source.next() -> stamp (kernel time on the rig clock) -> sequence gaps
//!        | try_send, round robin; a full queue drops the frame (counted), never waits
//!        v
//!  conversion threads (convert_threads): YUYV/MJPEG -> BGR8; corrupt frames marked
//!        | bounded queues, read back in the same round-robin order: frames stay in order
//!        v
//!  next_frame(): skips (and counts) corrupt frames; a stall is Timeout, a disconnect
//!                Connection, both from the capture thread
//! ```
//!
//! The capture thread does nothing but dequeue, stamp and hand over, so the driver's
//! buffers are re-queued at once however slow conversion is. When conversion falls behind
//! (MJPEG at 1080p60 on one slow core, a consumer that stopped reading) its queues fill and
//! the capture thread drops the newest frames, counted in
//! [`CaptureStats::conversion_overruns`]; the gap shows in the frames' sequence numbers.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use async_trait::async_trait;
use fastumi_core::{
    Camera, Clock, DeviceInfo, Error, Frame, PixelFormat, Result, Stamped, Timestamp,
};
use serde::Serialize;
use tokio::sync::mpsc;

use crate::config::{V4l2Config, YuvMatrix};
use crate::convert::Converter;
use crate::error::V4l2Error;
use crate::source::{FrameSource, SourceInfo};
use crate::sys;

/// What the capture pipeline counted since the camera was created.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct CaptureStats {
    /// Frames dequeued from the source.
    pub captured: u64,
    /// Frames the driver's sequence numbers say it dropped before we saw them.
    pub driver_drops: u64,
    /// Frames dropped because every conversion queue was full.
    pub conversion_overruns: u64,
    /// Frames the driver flagged as damaged or that did not convert (skipped).
    pub corrupt: u64,
    /// Frames whose timestamp was not on `CLOCK_MONOTONIC` (stamped at receipt instead).
    pub untimed: u64,
    /// Frames handed out by `next_frame`.
    pub delivered: u64,
}

#[derive(Debug, Default)]
struct Counters {
    captured: AtomicU64,
    driver_drops: AtomicU64,
    conversion_overruns: AtomicU64,
    corrupt: AtomicU64,
    untimed: AtomicU64,
    delivered: AtomicU64,
}

impl Counters {
    fn add(c: &AtomicU64, n: u64) {
        c.fetch_add(n, Ordering::Relaxed);
    }
    fn snapshot(&self) -> CaptureStats {
        let g = |c: &AtomicU64| c.load(Ordering::Relaxed);
        CaptureStats {
            captured: g(&self.captured),
            driver_drops: g(&self.driver_drops),
            conversion_overruns: g(&self.conversion_overruns),
            corrupt: g(&self.corrupt),
            untimed: g(&self.untimed),
            delivered: g(&self.delivered),
        }
    }
}

/// A raw frame on its way to a conversion thread.
struct Job {
    data: Vec<u8>,
    host: Timestamp,
    device_s: f64,
    sequence: u64,
}

type Converted = std::result::Result<Stamped<Frame>, V4l2Error>;

struct Running {
    stop: Arc<AtomicBool>,
    capture: Option<JoinHandle<Box<dyn FrameSource>>>,
    outputs: Vec<mpsc::Receiver<Converted>>,
    next: usize,
    fault: Arc<Mutex<Option<V4l2Error>>>,
}

/// A UVC capture device (or a recorded stream) as a [`Camera`] delivering BGR8 frames.
///
/// Frame times: `Stamped::host` is the kernel's buffer timestamp mapped onto the rig clock
/// (the moment the driver finished receiving the frame, free of the jitter of user-space
/// scheduling and conversion); `Stamped::device_s` is that minus the calibrated capture
/// latency (`fastumi calibrate-latency`), the best estimate of when the image was taken,
/// in seconds on the rig clock. The collection loop computes the same from `host` and its
/// `camera_latency_s`. When the driver's timestamp is not on `CLOCK_MONOTONIC` the frame
/// is stamped when dequeued instead (counted in [`CaptureStats::untimed`]).
pub struct V4l2Camera<K> {
    config: V4l2Config,
    latency_s: f64,
    clock: K,
    source: Option<Box<dyn FrameSource>>,
    info: SourceInfo,
    running: Option<Running>,
    counters: Arc<Counters>,
}

impl<K> std::fmt::Debug for V4l2Camera<K> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("V4l2Camera")
            .field("source", &self.info)
            .field("latency_s", &self.latency_s)
            .field("running", &self.running.is_some())
            .finish()
    }
}

impl<K: Clock + Clone + 'static> V4l2Camera<K> {
    /// Opens the device (or the recorded stream) `config` names. `latency_s` is the
    /// calibrated capture latency subtracted in `device_s`.
    pub fn open(config: V4l2Config, latency_s: f64, clock: K) -> Result<Self> {
        config.validate()?;
        let source: Box<dyn FrameSource> = match &config.replay {
            Some(path) => Box::new(crate::stream::ReplaySource::open(
                path,
                config.replay_realtime,
                config.replay_end,
            )?),
            None => Box::new(crate::device::DeviceSource::open(&config)?),
        };
        Self::with_source(source, config, latency_s, clock)
    }

    /// A camera on any [`FrameSource`] (tests feed generated streams this way). Size and
    /// format come from the source.
    pub fn with_source(
        source: Box<dyn FrameSource>,
        config: V4l2Config,
        latency_s: f64,
        clock: K,
    ) -> Result<Self> {
        config.validate()?;
        if !(latency_s.is_finite() && (-1.0..=2.0).contains(&latency_s)) {
            return Err(V4l2Error::Config(format!(
                "camera latency {latency_s} s: expected -1..2 s"
            ))
            .into());
        }
        let info = source.info().clone();
        Ok(V4l2Camera {
            config,
            latency_s,
            clock,
            source: Some(source),
            info,
            running: None,
            counters: Arc::new(Counters::default()),
        })
    }

    /// What the source delivers.
    pub fn source_info(&self) -> &SourceInfo {
        &self.info
    }

    /// What the pipeline counted so far.
    pub fn stats(&self) -> CaptureStats {
        self.counters.snapshot()
    }

    fn yuv(&self) -> YuvMatrix {
        match self.config.yuv {
            YuvMatrix::Auto => self.info.yuv,
            m => m,
        }
    }

    fn shut_down(&mut self) {
        if let Some(mut run) = self.running.take() {
            run.stop.store(true, Ordering::SeqCst);
            // Closing the outputs releases conversion threads blocked on a full queue.
            run.outputs.clear();
            if let Some(h) = run.capture.take() {
                match h.join() {
                    Ok(source) => self.source = Some(source),
                    Err(_) => tracing::error!("V4L2 capture thread panicked; the source is lost"),
                }
            }
        }
    }
}

impl<K> Drop for V4l2Camera<K> {
    fn drop(&mut self) {
        if let Some(run) = &self.running {
            run.stop.store(true, Ordering::SeqCst);
        }
    }
}

/// The capture thread: dequeue, stamp, count, hand over. Returns the source when it ends.
#[allow(clippy::too_many_arguments)]
fn capture_loop<K: Clock>(
    mut source: Box<dyn FrameSource>,
    clock: K,
    timeout: Duration,
    latency_s: f64,
    stop: Arc<AtomicBool>,
    workers: Vec<SyncSender<Job>>,
    counters: Arc<Counters>,
    fault: Arc<Mutex<Option<V4l2Error>>>,
) -> Box<dyn FrameSource> {
    let slice = Duration::from_millis(50).min(timeout);
    let mut waited = Duration::ZERO;
    let mut next_worker = 0usize;
    let mut last: Option<(u32, u64)> = None;
    let mut warned_untimed = false;
    let set_fault = |e: V4l2Error| {
        *fault.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
    };
    while !stop.load(Ordering::SeqCst) {
        let f = match source.next(slice) {
            Ok(Some(f)) => f,
            Ok(None) => {
                waited += slice;
                if waited >= timeout {
                    set_fault(V4l2Error::Stalled {
                        device: source.info().path.clone(),
                        after: timeout,
                    });
                    break;
                }
                continue;
            }
            Err(e) => {
                set_fault(e);
                break;
            }
        };
        waited = Duration::ZERO;
        let now = clock.now();
        Counters::add(&counters.captured, 1);
        // Sequence numbers are u32 and wrap; extend them and count what is missing.
        let sequence = match last {
            None => f.sequence as u64,
            Some((raw, ext)) => {
                let step = f.sequence.wrapping_sub(raw);
                if step == 0 || step > u32::MAX / 2 {
                    // Repeated or gone backwards (driver restart): no gap to count.
                    ext + 1
                } else {
                    Counters::add(&counters.driver_drops, step as u64 - 1);
                    ext + step as u64
                }
            }
        };
        last = Some((f.sequence, sequence));
        if f.flags & sys::BUF_FLAG_ERROR != 0 {
            Counters::add(&counters.corrupt, 1);
            tracing::debug!(sequence, "driver flagged frame as damaged; skipped");
            continue;
        }
        let monotonic = f.flags & sys::BUF_FLAG_TIMESTAMP_MASK == sys::BUF_FLAG_TIMESTAMP_MONOTONIC;
        let host = match f.dequeued_at.checked_sub(f.timestamp) {
            Some(age) if monotonic => now - age,
            _ => {
                Counters::add(&counters.untimed, 1);
                if !warned_untimed {
                    warned_untimed = true;
                    tracing::warn!(
                        flags = format!("0x{:x}", f.flags),
                        "{}: frame timestamps are not on CLOCK_MONOTONIC; stamping frames when dequeued",
                        source.info().path
                    );
                }
                now
            }
        };
        let job = Job {
            data: f.data,
            host,
            device_s: host.as_secs_f64() - latency_s,
            sequence,
        };
        match workers[next_worker].try_send(job) {
            Ok(()) => next_worker = (next_worker + 1) % workers.len(),
            Err(TrySendError::Full(_)) => Counters::add(&counters.conversion_overruns, 1),
            Err(TrySendError::Disconnected(_)) => break,
        }
    }
    if let Err(e) = source.stop() {
        tracing::warn!("stopping {}: {e}", source.info().path);
    }
    source
}

fn convert_loop(
    rx: std::sync::mpsc::Receiver<Job>,
    tx: mpsc::Sender<Converted>,
    converter: Converter,
    width: u32,
    height: u32,
) {
    while let Ok(job) = rx.recv() {
        let r = match converter.to_bgr(&job.data) {
            Ok(px) => Ok(Stamped {
                host: job.host,
                device_s: Some(job.device_s),
                value: Frame {
                    width,
                    height,
                    format: PixelFormat::Bgr8,
                    sequence: job.sequence,
                    data: px.into(),
                },
            }),
            Err(detail) => Err(V4l2Error::CorruptFrame {
                sequence: job.sequence,
                detail,
            }),
        };
        if tx.blocking_send(r).is_err() {
            break;
        }
    }
}

#[async_trait]
impl<K: Clock + Clone + 'static> Camera for V4l2Camera<K> {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(DeviceInfo {
            backend: "v4l2".into(),
            vendor: self.info.driver.clone(),
            model: format!(
                "{} ({} {}x{} at {} Hz)",
                self.info.card,
                sys::fourcc_name(self.info.format.fourcc()),
                self.info.width,
                self.info.height,
                self.info.fps
            ),
            serial: Some(self.info.bus.clone()).filter(|s| !s.is_empty()),
            firmware: None,
        })
    }

    fn nominal_rate_hz(&self) -> Result<f64> {
        Ok(self.info.fps)
    }

    async fn start(&mut self) -> Result<()> {
        if self.running.is_some() {
            return Ok(());
        }
        let Some(mut source) = self.source.take() else {
            return Err(Error::Connection {
                device: self.info.path.clone(),
                reason: "the source was lost when its capture thread failed".into(),
            });
        };
        if let Err(e) = source.start() {
            self.source = Some(source);
            return Err(e.into());
        }
        let converter = Converter::new(
            self.info.format,
            self.info.width,
            self.info.height,
            self.yuv(),
        );
        let (w, h) = (self.info.width, self.info.height);
        let mut workers = Vec::new();
        let mut outputs = Vec::new();
        for i in 0..self.config.convert_threads {
            let (jtx, jrx) = sync_channel::<Job>(self.config.convert_queue);
            let (otx, orx) = mpsc::channel::<Converted>(self.config.convert_queue);
            let conv = converter.clone();
            std::thread::Builder::new()
                .name(format!("v4l2-convert-{i}"))
                .spawn(move || convert_loop(jrx, otx, conv, w, h))
                .map_err(|e| Error::io("spawning", "v4l2 conversion thread", e))?;
            workers.push(jtx);
            outputs.push(orx);
        }
        let stop = Arc::new(AtomicBool::new(false));
        let fault = Arc::new(Mutex::new(None));
        let (clock, counters) = (self.clock.clone(), self.counters.clone());
        let timeout = Duration::from_secs_f64(self.config.timeout_s);
        let latency_s = self.latency_s;
        let (stop2, fault2) = (stop.clone(), fault.clone());
        let capture = std::thread::Builder::new()
            .name("v4l2-capture".into())
            .spawn(move || {
                capture_loop(
                    source, clock, timeout, latency_s, stop2, workers, counters, fault2,
                )
            })
            .map_err(|e| Error::io("spawning", "v4l2 capture thread", e))?;
        self.running = Some(Running {
            stop,
            capture: Some(capture),
            outputs,
            next: 0,
            fault,
        });
        Ok(())
    }

    async fn stop(&mut self) -> Result<()> {
        self.shut_down();
        Ok(())
    }

    async fn next_frame(&mut self) -> Result<Stamped<Frame>> {
        let Some(run) = self.running.as_mut() else {
            return Err(Error::not_enabled("v4l2 camera", "next_frame", "start()"));
        };
        // The capture thread reports a stall after `timeout_s`; this bound only guards
        // against a conversion thread that hangs.
        let bound = Duration::from_secs_f64(self.config.timeout_s * 2.0 + 0.5);
        loop {
            let k = run.next;
            let clock = self.clock.clone();
            let r = tokio::select! {
                r = run.outputs[k].recv() => r,
                () = clock.sleep(bound) => {
                    return Err(Error::Timeout { op: format!("{} next_frame", self.info.path), after: bound });
                }
            };
            match r {
                Some(Ok(frame)) => {
                    run.next = (k + 1) % run.outputs.len();
                    Counters::add(&self.counters.delivered, 1);
                    return Ok(frame);
                }
                Some(Err(e)) => {
                    run.next = (k + 1) % run.outputs.len();
                    Counters::add(&self.counters.corrupt, 1);
                    tracing::warn!("skipped a corrupt frame: {e}");
                }
                None => {
                    let fault = run.fault.lock().unwrap_or_else(|p| p.into_inner()).take();
                    return Err(match fault {
                        Some(e) => e.into(),
                        None => Error::Connection {
                            device: self.info.path.clone(),
                            reason: "capture ended".into(),
                        },
                    });
                }
            }
        }
    }
}
