//! `fastumi bench camera`: the V4L2 backend's conversion cost per 1080p frame (YUYV and
//! MJPEG to BGR, beside a memcpy of the same frame in the same run) and the frames per
//! second a recorded 1080p60 stream delivers through the backend while the collection loop
//! records it.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

use fastumi_sdk::collect::{CollectConfig, Control, Recorder};
use fastumi_sdk::episode::WriteOptions;
use fastumi_sdk::sim::{Scenario, ScenarioConfig, SimCamera, SimCameraConfig, SimTracker};
use fastumi_sdk::{MonotonicClock, PixelFormat, SimClock};
use fastumi_v4l2::convert::{Converter, bgr_to_mjpeg, bgr_to_yuyv, decode_mjpeg};
use fastumi_v4l2::{
    CaptureFormat, Dequeued, Record, StreamHeader, StreamWriter, V4l2Camera, V4l2Config, YuvMatrix,
    sys,
};
use serde::Serialize;

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi bench camera`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Conversions timed per case.
    #[arg(long, default_value_t = 40)]
    iters: usize,
    /// Length of each recording through the collection loop (s); 0 skips them.
    #[arg(long, default_value_t = 5.0)]
    record_seconds: f64,
    /// Frames in the recorded stream (looped); 60 is one second of 1080p60.
    #[arg(long, default_value_t = 60)]
    stream_frames: u32,
    /// Conversion threads for the MJPEG recording.
    #[arg(long, default_value_t = 2)]
    mjpeg_threads: usize,
    /// Where the streams and episodes go (default: a temporary directory, removed after).
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct Timing {
    case: String,
    /// Thread CPU time per frame (ms), median.
    median_ms: f64,
    /// Thread CPU time per frame (ms), 90th percentile.
    p90_ms: f64,
    /// Wall time per frame (ms), median: includes waiting for a core on a loaded host.
    wall_median_ms: f64,
    vs_memcpy: f64,
}

#[derive(Debug, Serialize)]
struct Throughput {
    stream: String,
    paced: bool,
    seconds: f64,
    frames_per_s: f64,
    frames_received: u64,
    dropped_by_loop: u64,
    skipped_before_loop: u64,
    steps: usize,
}

#[derive(Debug, Serialize)]
struct Report {
    load_average: String,
    conversion: Vec<Timing>,
    recording: Vec<Throughput>,
}

/// CPU time of this thread (s): what a conversion costs one core, whatever else the
/// machine runs (wall time on a loaded host mostly measures waiting for a core).
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec to write; CLOCK_THREAD_CPUTIME_ID exists on Linux.
    #[allow(unsafe_code)]
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Median and p90 of the thread CPU time (ms), and the median wall time (ms).
fn time_ms(iters: usize, mut f: impl FnMut()) -> (f64, f64, f64) {
    f();
    let (mut cpu, mut wall): (Vec<f64>, Vec<f64>) = (0..iters.max(1))
        .map(|_| {
            let (c, s) = (thread_cpu_s(), Instant::now());
            f();
            ((thread_cpu_s() - c) * 1e3, s.elapsed().as_secs_f64() * 1e3)
        })
        .unzip();
    cpu.sort_by(f64::total_cmp);
    wall.sort_by(f64::total_cmp);
    let n = cpu.len();
    (cpu[n / 2], cpu[(n * 9 / 10).min(n - 1)], wall[n / 2])
}

fn frame_1080p(t_s: f64) -> Result<Vec<u8>, Box<dyn std::error::Error + Send + Sync>> {
    let cam = SimCamera::new(
        SimCameraConfig {
            format: PixelFormat::Bgr8,
            ..Default::default()
        },
        Arc::new(Scenario::new(ScenarioConfig::default())),
        SimClock::manual(),
    )?;
    Ok(cam.render(t_s))
}

fn write_stream(
    path: &std::path::Path,
    format: CaptureFormat,
    frames: u32,
) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let cam = SimCamera::new(
        SimCameraConfig::default(),
        Arc::new(Scenario::new(ScenarioConfig::default())),
        SimClock::manual(),
    )?;
    let header = StreamHeader {
        format,
        width: 1920,
        height: 1080,
        fps: 60.0,
        yuv: YuvMatrix::Bt601,
    };
    let mut w = StreamWriter::create(path, header)?;
    for i in 0..frames {
        let t = i as f64 / 60.0;
        let bgr = cam.render(t);
        let data = match format {
            CaptureFormat::Yuyv => bgr_to_yuyv(&bgr, YuvMatrix::Bt601),
            CaptureFormat::Mjpeg => bgr_to_mjpeg(&bgr, 1920, 1080, 85, true)?,
        };
        let ts = Duration::from_secs(1000) + Duration::from_secs_f64(t);
        w.push(&Record::Frame(Dequeued {
            data,
            flags: sys::BUF_FLAG_TIMESTAMP_MONOTONIC,
            sequence: i,
            timestamp: ts,
            dequeued_at: ts + Duration::from_millis(2),
        }))?;
    }
    w.finish()?;
    Ok(())
}

async fn record_through(
    stream: &std::path::Path,
    threads: usize,
    paced: bool,
    seconds: f64,
    out: &std::path::Path,
) -> Result<(f64, fastumi_sdk::collect::SyncStats, usize), Box<dyn std::error::Error + Send + Sync>>
{
    let clock = MonotonicClock::new();
    let cfg = V4l2Config {
        replay: Some(stream.to_path_buf()),
        replay_realtime: paced,
        convert_threads: threads,
        ..Default::default()
    };
    let camera = V4l2Camera::open(cfg, 0.0, clock.clone())?;
    let scenario = Arc::new(Scenario::new(ScenarioConfig::default()));
    let tracker = SimTracker::new(Default::default(), scenario, clock.clone())?;
    let config = CollectConfig {
        duration_s: Some(seconds),
        write: WriteOptions {
            compression: Some(1),
            fsync: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut rec = Recorder::new(tracker, camera, clock, config, out)?;
    rec.start().await?;
    let control = Control::new();
    let start = Instant::now();
    let sum = rec.record_episode(&control, &mut |_| {}).await?;
    let elapsed = start.elapsed().as_secs_f64();
    rec.stop_devices().await;
    // The file is not what is measured; do not wait for it.
    drop(rec);
    Ok((elapsed, sum.sync, sum.steps))
}

/// Runs the benchmark.
pub fn run(a: Args) -> CmdResult {
    let load = std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default();
    let bgr = frame_1080p(1.0)?;
    let yuyv = bgr_to_yuyv(&bgr, YuvMatrix::Bt601);
    let mjpeg = bgr_to_mjpeg(&bgr, 1920, 1080, 85, true)?;
    let mjpeg_dht = bgr_to_mjpeg(&bgr, 1920, 1080, 85, false)?;
    let mut sink = vec![0u8; bgr.len()];
    let (copy_med, copy_p90, copy_wall) = time_ms(a.iters, || {
        sink.copy_from_slice(&bgr);
        std::hint::black_box(&sink);
    });
    let conv = Converter::new(CaptureFormat::Yuyv, 1920, 1080, YuvMatrix::Bt601);
    let mut out = Vec::new();
    let mut cases = vec![Timing {
        case: "memcpy of a 1080p BGR frame (6.2 MB), baseline".into(),
        median_ms: copy_med,
        p90_ms: copy_p90,
        wall_median_ms: copy_wall,
        vs_memcpy: 1.0,
    }];
    let mut push = |case: &str, (m, p, w): (f64, f64, f64)| {
        cases.push(Timing {
            case: case.into(),
            median_ms: m,
            p90_ms: p,
            wall_median_ms: w,
            vs_memcpy: m / copy_med.max(1e-9),
        })
    };
    push(
        "YUYV -> BGR, 1080p, lookup tables (target <= 4 ms)",
        time_ms(a.iters, || {
            out = conv.to_bgr(&yuyv).unwrap_or_default();
            std::hint::black_box(&out);
        }),
    );
    push(
        &format!(
            "MJPEG -> BGR, 1080p q85 4:2:2, no DHT ({} KiB), zune-jpeg",
            mjpeg.len() / 1024
        ),
        time_ms(a.iters, || {
            out = decode_mjpeg(&mjpeg, 1920, 1080).unwrap_or_default();
            std::hint::black_box(&out);
        }),
    );
    push(
        "MJPEG -> BGR, same frame with its own DHT (no splice)",
        time_ms(a.iters, || {
            out = decode_mjpeg(&mjpeg_dht, 1920, 1080).unwrap_or_default();
            std::hint::black_box(&out);
        }),
    );
    if out.len() != bgr.len() {
        return Err("a conversion failed during the benchmark".into());
    }

    let mut recording = Vec::new();
    if a.record_seconds > 0.0 {
        let tmp = a.dir.clone().unwrap_or_else(|| {
            std::env::temp_dir().join(format!("fastumi-bench-camera-{}", std::process::id()))
        });
        std::fs::create_dir_all(&tmp).map_err(|e| fastumi_sdk::Error::io("creating", &tmp, e))?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?;
        for (name, format, threads) in [
            ("yuyv", CaptureFormat::Yuyv, 1),
            ("mjpeg", CaptureFormat::Mjpeg, a.mjpeg_threads),
        ] {
            let stream = tmp.join(format!("{name}-1080p60.bin"));
            write_stream(&stream, format, a.stream_frames)?;
            for paced in [true, false] {
                let out_dir = tmp.join(format!("episodes-{name}-{paced}"));
                let (s, sync, steps) = rt.block_on(record_through(
                    &stream,
                    threads,
                    paced,
                    a.record_seconds,
                    &out_dir,
                ))?;
                recording.push(Throughput {
                    stream: format!("{name} 1080p60, {threads} conversion thread(s)"),
                    paced,
                    seconds: s,
                    frames_per_s: sync.frames_received as f64 / s,
                    frames_received: sync.frames_received,
                    dropped_by_loop: sync.frames_dropped,
                    skipped_before_loop: sync.frames_skipped,
                    steps,
                });
            }
            let _ = std::fs::remove_file(&stream);
        }
        drop(rt);
        if a.dir.is_none() {
            let _ = std::fs::remove_dir_all(&tmp);
        }
    }
    let report = Report {
        load_average: load,
        conversion: cases,
        recording,
    };
    if a.json {
        print_json(&report)?;
        return Ok(ExitCode::SUCCESS);
    }
    println!("load average: {}", report.load_average);
    let rows: Vec<Vec<String>> = report
        .conversion
        .iter()
        .map(|t| {
            vec![
                t.case.clone(),
                format!("{:.2}", t.median_ms),
                format!("{:.2}", t.p90_ms),
                format!("{:.2}", t.wall_median_ms),
                format!("{:.1}x", t.vs_memcpy),
            ]
        })
        .collect();
    print_table(
        &[
            "conversion (one core)",
            "CPU median ms",
            "CPU p90 ms",
            "wall median ms",
            "CPU vs memcpy",
        ],
        &rows,
    );
    if !report.recording.is_empty() {
        let rows: Vec<Vec<String>> = report
            .recording
            .iter()
            .map(|r| {
                vec![
                    r.stream.clone(),
                    if r.paced {
                        "60 Hz (recorded pace)"
                    } else {
                        "as fast as possible"
                    }
                    .into(),
                    format!("{:.1}", r.frames_per_s),
                    r.frames_received.to_string(),
                    r.dropped_by_loop.to_string(),
                    r.skipped_before_loop.to_string(),
                    r.steps.to_string(),
                ]
            })
            .collect();
        print_table(
            &[
                "stream through the loop",
                "replay",
                "frames/s",
                "frames",
                "loop drops",
                "skipped",
                "steps",
            ],
            &rows,
        );
    }
    Ok(ExitCode::SUCCESS)
}
