//! The V4L2 camera passes the `Camera` conformance suite on a recorded stream played back
//! at its recorded pace: the same stamping, sequence and conversion code a capture card
//! goes through, with the replay as its frame source.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use fastumi_core::testing::conformance::{self, ConformanceOptions, Subject};
use fastumi_core::{MonotonicClock, Result};
use fastumi_v4l2::convert::bgr_to_yuyv;
use fastumi_v4l2::sys::BUF_FLAG_TIMESTAMP_MONOTONIC;
use fastumi_v4l2::{
    CaptureFormat, Dequeued, FrameSource, Record, ReplayEnd, ReplaySource, SourceInfo,
    StreamHeader, StreamWriter, V4l2Camera, V4l2Config, V4l2Error, YuvMatrix,
};

const W: u32 = 64;
const H: u32 = 32;
const FPS: f64 = 60.0;

/// A short YUYV recording at 60 Hz (frames of a moving gradient), written once per test
/// process.
fn recording() -> PathBuf {
    static PATH: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    PATH.get_or_init(|| {
        let dir =
            std::env::temp_dir().join(format!("fastumi-v4l2-conformance-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("stream.bin");
        let header = StreamHeader {
            format: CaptureFormat::Yuyv,
            width: W,
            height: H,
            fps: FPS,
            yuv: YuvMatrix::Bt601Full,
        };
        let mut w = StreamWriter::create(&path, header).unwrap();
        for k in 0..30u32 {
            let bgr: Vec<u8> = (0..W * H)
                .flat_map(|p| {
                    let x = (p % W + k) as u8;
                    [x, x.wrapping_mul(2), 255 - x]
                })
                .collect();
            let t = Duration::from_secs_f64(1.0 + f64::from(k) / FPS);
            w.push(&Record::Frame(Dequeued {
                data: bgr_to_yuyv(&bgr, YuvMatrix::Bt601Full),
                flags: BUF_FLAG_TIMESTAMP_MONOTONIC,
                sequence: k,
                timestamp: t,
                dequeued_at: t + Duration::from_millis(3),
            }))
            .unwrap();
        }
        w.finish().unwrap();
        path
    })
    .clone()
}

/// The replay, looping, with a switch that makes it deliver nothing from then on (as a
/// card whose signal went away does) while it stays open.
struct Stallable {
    replay: ReplaySource,
    stalled: Arc<AtomicBool>,
}

impl FrameSource for Stallable {
    fn info(&self) -> &SourceInfo {
        self.replay.info()
    }
    fn start(&mut self) -> std::result::Result<(), V4l2Error> {
        self.replay.start()
    }
    fn next(&mut self, wait: Duration) -> std::result::Result<Option<Dequeued>, V4l2Error> {
        if self.stalled.load(Ordering::SeqCst) {
            std::thread::sleep(wait);
            return Ok(None);
        }
        self.replay.next(wait)
    }
    fn stop(&mut self) -> std::result::Result<(), V4l2Error> {
        self.replay.stop()
    }
}

/// A camera on a fresh replay of the recording; the stall injector silences the source.
async fn fresh() -> Result<Subject<V4l2Camera<MonotonicClock>>> {
    let path = recording();
    let stalled = Arc::new(AtomicBool::new(false));
    let source = Stallable {
        replay: ReplaySource::open(&path, true, ReplayEnd::Loop)?,
        stalled: stalled.clone(),
    };
    let config = V4l2Config {
        replay: Some(path),
        replay_end: ReplayEnd::Loop,
        timeout_s: 0.3,
        ..Default::default()
    };
    let camera = V4l2Camera::with_source(Box::new(source), config, 0.0, MonotonicClock::new())?;
    Ok(Subject::new(camera).with_stall(move || stalled.store(true, Ordering::SeqCst)))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_v4l2_camera_conforms_to_the_camera_suite() {
    conformance::camera(fresh, &ConformanceOptions::default())
        .await
        .assert_passed();
}
