//! `fastumi v4l2 stream`: writes a recorded V4L2 byte stream from the simulated camera (a
//! test and playback source for `replay = "..."`); `fastumi v4l2 capture`: records one
//! from a real capture card.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use fastumi_sdk::sim::{Scenario, ScenarioConfig, SimCamera, SimCameraConfig};
use fastumi_sdk::{PixelFormat, SimClock};
use fastumi_v4l2::convert::{bgr_to_mjpeg, bgr_to_yuyv};
use fastumi_v4l2::device::DeviceSource;
use fastumi_v4l2::{
    CaptureFormat, Dequeued, FrameSource, Record, StreamHeader, StreamWriter, V4l2Config,
    YuvMatrix, sys,
};

use crate::output::CmdResult;

/// Arguments of `fastumi v4l2`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(Debug, clap::Subcommand)]
enum What {
    /// Write a recorded stream of the simulated camera's frames, as a card would send them.
    Stream(StreamArgs),
    /// Record a stream from a capture card, for replay later.
    Capture(CaptureArgs),
}

#[derive(Debug, clap::Args)]
struct StreamArgs {
    /// Output file.
    #[arg(long)]
    out: PathBuf,
    /// `yuyv` or `mjpeg`.
    #[arg(long, default_value = "yuyv")]
    format: String,
    #[arg(long, default_value_t = 1920)]
    width: u32,
    #[arg(long, default_value_t = 1080)]
    height: u32,
    #[arg(long, default_value_t = 60)]
    fps: u32,
    /// Length (s).
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// JPEG quality (MJPEG).
    #[arg(long, default_value_t = 85)]
    quality: u8,
    /// Keep the Huffman tables in MJPEG frames (cards usually leave them out).
    #[arg(long)]
    keep_dht: bool,
    /// Leave out every N-th frame (a gap in the sequence numbers, as a driver drop).
    #[arg(long)]
    drop_every: Option<u64>,
    /// Cut every N-th frame short (a damaged frame the camera must skip).
    #[arg(long)]
    corrupt_every: Option<u64>,
    /// What follows the last frame: `none`, `stall` or `disconnect`.
    #[arg(long, default_value = "none")]
    end: String,
    /// Milliseconds between a frame's kernel timestamp and its dequeue.
    #[arg(long, default_value_t = 2.0)]
    age_ms: f64,
}

#[derive(Debug, clap::Args)]
struct CaptureArgs {
    /// Output file.
    #[arg(long)]
    out: PathBuf,
    /// Device node (default /dev/video0).
    #[arg(long)]
    device: Option<String>,
    /// Or a card name (substring of what the driver reports).
    #[arg(long)]
    card: Option<String>,
    /// `yuyv` or `mjpeg`.
    #[arg(long, default_value = "yuyv")]
    format: String,
    #[arg(long, default_value_t = 1920)]
    width: u32,
    #[arg(long, default_value_t = 1080)]
    height: u32,
    #[arg(long, default_value_t = 60)]
    fps: u32,
    /// Length (s).
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
}

fn parse_format(s: &str) -> Result<CaptureFormat, String> {
    match s {
        "yuyv" => Ok(CaptureFormat::Yuyv),
        "mjpeg" | "mjpg" => Ok(CaptureFormat::Mjpeg),
        other => Err(format!("--format {other:?}: expected yuyv or mjpeg")),
    }
}

/// Runs the chosen subcommand.
pub fn run(args: Args) -> CmdResult {
    match args.what {
        What::Stream(a) => stream(a),
        What::Capture(a) => capture(a),
    }
}

fn stream(a: StreamArgs) -> CmdResult {
    let format = parse_format(&a.format)?;
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 3600.0) {
        return Err(format!("--seconds {}: expected (0, 3600]", a.seconds).into());
    }
    if !(a.age_ms.is_finite() && a.age_ms >= 0.0) {
        return Err(format!("--age-ms {}: expected >= 0", a.age_ms).into());
    }
    let end = match a.end.as_str() {
        "none" => None,
        "stall" => Some(Record::Stall),
        "disconnect" => Some(Record::Disconnect),
        other => return Err(format!("--end {other:?}: expected none, stall or disconnect").into()),
    };
    let cam = SimCamera::new(
        SimCameraConfig {
            width: a.width,
            height: a.height,
            rate_hz: a.fps as f64,
            format: PixelFormat::Bgr8,
            ..Default::default()
        },
        Arc::new(Scenario::new(ScenarioConfig::default())),
        SimClock::manual(),
    )?;
    // Cards encode limited-range BT.601 by default; the header says so.
    let yuv = YuvMatrix::Bt601;
    let header = StreamHeader {
        format,
        width: a.width,
        height: a.height,
        fps: a.fps as f64,
        yuv,
    };
    let mut w = StreamWriter::create(&a.out, header)?;
    let n = (a.seconds * a.fps as f64).round() as u64;
    // Kernel timestamps count from boot: start somewhere that is not zero.
    let base = Duration::from_secs(1000);
    let age = Duration::from_secs_f64(a.age_ms / 1000.0);
    let mut written = 0u64;
    for i in 0..n {
        if a.drop_every.is_some_and(|k| k > 1 && (i + 1) % k == 0) {
            continue;
        }
        let t_s = i as f64 / a.fps as f64;
        let bgr = cam.render(t_s);
        let mut data = match format {
            CaptureFormat::Yuyv => bgr_to_yuyv(&bgr, yuv),
            CaptureFormat::Mjpeg => bgr_to_mjpeg(&bgr, a.width, a.height, a.quality, !a.keep_dht)?,
        };
        if a.corrupt_every.is_some_and(|k| k > 1 && (i + 1) % k == 0) {
            data.truncate(data.len() / 2);
        }
        let timestamp = base + Duration::from_secs_f64(t_s);
        w.push(&Record::Frame(Dequeued {
            data,
            flags: sys::BUF_FLAG_TIMESTAMP_MONOTONIC,
            sequence: i as u32,
            timestamp,
            dequeued_at: timestamp + age,
        }))?;
        written += 1;
    }
    if let Some(r) = end {
        w.push(&r)?;
    }
    w.finish()?;
    eprintln!(
        "wrote {} ({written} {} frames {}x{} at {} Hz)",
        a.out.display(),
        a.format,
        a.width,
        a.height,
        a.fps
    );
    Ok(ExitCode::SUCCESS)
}

fn capture(a: CaptureArgs) -> CmdResult {
    let format = parse_format(&a.format)?;
    let cfg = V4l2Config {
        device: a.device,
        card: a.card,
        format,
        width: a.width,
        height: a.height,
        fps: a.fps,
        ..Default::default()
    };
    cfg.validate()?;
    let mut src = DeviceSource::open(&cfg)?;
    let info = src.info().clone();
    let mut w = StreamWriter::create(
        &a.out,
        StreamHeader {
            format,
            width: info.width,
            height: info.height,
            fps: info.fps,
            yuv: info.yuv,
        },
    )?;
    src.start()?;
    let until = std::time::Instant::now() + Duration::from_secs_f64(a.seconds.max(0.0));
    let mut frames = 0u64;
    let mut quiet = Duration::ZERO;
    while std::time::Instant::now() < until {
        match src.next(Duration::from_millis(100))? {
            Some(f) => {
                quiet = Duration::ZERO;
                frames += 1;
                w.push(&Record::Frame(f))?;
            }
            None => {
                quiet += Duration::from_millis(100);
                if quiet >= Duration::from_secs(1) {
                    w.push(&Record::Stall)?;
                    break;
                }
            }
        }
    }
    src.stop()?;
    w.finish()?;
    eprintln!(
        "recorded {frames} frames from {} ({}) into {}",
        info.path,
        info.card,
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
