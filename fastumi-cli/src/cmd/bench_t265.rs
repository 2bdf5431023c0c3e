//! `fastumi bench t265`: the T265 backend on the real librealsense, without hardware.
//!
//! - Decode throughput: poses per second from a synthetic `.bag` through `T265Tracker`
//!   (librealsense's playback, the frame callback, the queue, decoding), unpaced, against
//!   the library's own read rate in the same run (the pipeline's polling API counting
//!   frames, no decoding) as the baseline.
//! - Poses lost at 200 Hz: a paced playback read the way the recorder reads a tracker (its
//!   own task, `try_send` into a bounded queue), on whatever load the host has; lost =
//!   poses written - poses received, and the tracker's own frame-gap count.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use fastumi_realsense::ffi::count_bag_frames;
use fastumi_realsense::fixtures::{demo_stream, write_bag};
use fastumi_realsense::{Library, T265Config, T265Tracker};
use fastumi_sdk::sim::ScenarioConfig;
use fastumi_sdk::{MonotonicClock, PoseTracker};
use serde::Serialize;

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi bench t265`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// librealsense to load; default: $FASTUMI_LIBREALSENSE, then the sonames.
    #[arg(long)]
    library: Option<PathBuf>,
    /// Poses in the throughput recording (200 Hz).
    #[arg(long, default_value_t = 4000)]
    poses: usize,
    /// Throughput runs (baseline and backend interleaved); medians are reported.
    #[arg(long, default_value_t = 3)]
    runs: usize,
    /// Length of the paced 200 Hz playback (s).
    #[arg(long, default_value_t = 10.0)]
    paced_s: f64,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// What the benchmark measured.
#[derive(Debug, Serialize)]
pub struct Report {
    /// The library used and its version.
    pub library: String,
    /// Poses in the throughput recording.
    pub poses: usize,
    /// Library read rate per run (poses/s).
    pub baseline_poses_per_s: Vec<f64>,
    /// Backend rate per run (poses/s).
    pub backend_poses_per_s: Vec<f64>,
    /// Median of each.
    pub baseline_median: f64,
    /// Median of the backend's.
    pub backend_median: f64,
    /// backend / baseline (medians).
    pub ratio: f64,
    /// Poses the backend delivered in every throughput run (must equal `poses`).
    pub backend_delivered_all: bool,
    /// Paced run: poses written.
    pub paced_written: u64,
    /// Paced run: poses received by the reader task.
    pub paced_received: u64,
    /// Paced run: written - received.
    pub paced_lost: u64,
    /// Paced run: the tracker's frame-gap count.
    pub paced_gaps: u64,
    /// Paced run: measured rate (Hz).
    pub paced_rate_hz: f64,
    /// 1-minute load average at the end (Linux).
    pub load_average: Option<f64>,
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => (s[n / 2 - 1] + s[n / 2]) / 2.0,
    }
}

fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// Plays `bag` to its end through the backend; returns (poses, seconds).
async fn drain(
    lib: &Library,
    bag: &std::path::Path,
    pace: bool,
) -> fastumi_sdk::Result<(u64, f64, u64)> {
    let cfg = T265Config {
        bag: Some(bag.to_path_buf()),
        pace_playback: pace,
        ..Default::default()
    };
    let mut t = T265Tracker::with_library(cfg, lib.clone(), MonotonicClock::new())?;
    let start = Instant::now();
    t.start().await?;
    let mut n = 0u64;
    loop {
        match t.next_sample().await {
            Ok(_) => n += 1,
            Err(e) if e.kind() == fastumi_sdk::ErrorKind::Connection => break,
            Err(e) => return Err(e),
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let gaps = t.poses_lost();
    t.stop().await?;
    Ok((n, secs, gaps))
}

/// Runs the benchmark.
pub fn run(args: Args) -> CmdResult {
    if args.poses == 0 || args.runs == 0 || !(args.paced_s > 0.0 && args.paced_s <= 600.0) {
        return Err("--poses and --runs must be positive, --paced-s in (0, 600]".into());
    }
    let lib = fastumi_realsense::discovery::load(args.library.as_deref())?;
    let dir = std::env::temp_dir().join(format!("fastumi-bench-t265-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let scenario = ScenarioConfig::default();
    let poses = demo_stream(&scenario, 200.0, args.poses as f64 / 200.0);
    let bag = write_bag(&lib, &dir.join("throughput.bag"), 200, &poses, &[])?;
    let paced = demo_stream(&scenario, 200.0, args.paced_s);
    let paced_bag = write_bag(&lib, &dir.join("paced.bag"), 200, &paced, &[])?;

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let mut baseline = Vec::new();
    let mut backend = Vec::new();
    let mut all = true;
    for _ in 0..args.runs {
        let (n, elapsed) = count_bag_frames(&lib, &bag)?;
        baseline.push(n as f64 / elapsed.as_secs_f64());
        all &= n == poses.len() as u64;
        let (n, secs, _) = rt.block_on(drain(&lib, &bag, false))?;
        backend.push(n as f64 / secs);
        all &= n == poses.len() as u64;
    }
    // Paced, read like the recorder reads: its own task, try_send into a bounded queue.
    let (received, gaps, rate) = rt.block_on(async {
        let cfg = T265Config {
            bag: Some(paced_bag.clone()),
            ..Default::default()
        };
        let mut t = T265Tracker::with_library(cfg, lib.clone(), MonotonicClock::new())?;
        t.start().await?;
        let (tx, mut rx) = tokio::sync::mpsc::channel(2000);
        let reader = tokio::spawn(async move {
            let mut dropped = 0u64;
            while let Ok(s) = t.next_sample().await {
                if tx.try_send(s).is_err() {
                    dropped += 1;
                }
            }
            let gaps = t.poses_lost();
            let _ = t.stop().await;
            (dropped, gaps)
        });
        // The rate between the first and the last pose received.
        let mut first: Option<Instant> = None;
        let mut last = Instant::now();
        let mut n = 0u64;
        while rx.recv().await.is_some() {
            last = Instant::now();
            first.get_or_insert(last);
            n += 1;
        }
        let secs = first.map_or(0.0, |f| last.duration_since(f).as_secs_f64());
        let (_dropped, gaps) = reader
            .await
            .map_err(|e| fastumi_sdk::Error::invalid_data("bench reader", e.to_string()))?;
        Ok::<_, fastumi_sdk::Error>((n, gaps, n.saturating_sub(1) as f64 / secs))
    })?;
    let _ = std::fs::remove_dir_all(&dir);
    let (bm, am) = (median(&baseline), median(&backend));
    let report = Report {
        library: format!("{} ({})", lib.path().display(), lib.version_text()),
        poses: poses.len(),
        baseline_median: bm,
        backend_median: am,
        ratio: am / bm,
        baseline_poses_per_s: baseline,
        backend_poses_per_s: backend,
        backend_delivered_all: all,
        paced_written: paced.len() as u64,
        paced_received: received,
        paced_lost: (paced.len() as u64).saturating_sub(received),
        paced_gaps: gaps,
        paced_rate_hz: rate,
        load_average: load_average(),
    };
    if args.json {
        print_json(&report)?;
    } else {
        println!("librealsense: {}", report.library);
        print_table(
            &["case", "poses", "median poses/s", "runs", "vs library"],
            &[
                vec![
                    "library read (pipeline poll, baseline)".into(),
                    report.poses.to_string(),
                    format!("{:.0}", bm),
                    format!(
                        "{:?}",
                        report
                            .baseline_poses_per_s
                            .iter()
                            .map(|v| v.round())
                            .collect::<Vec<_>>()
                    ),
                    "1.00".into(),
                ],
                vec![
                    "T265Tracker, unpaced playback".into(),
                    report.poses.to_string(),
                    format!("{:.0}", am),
                    format!(
                        "{:?}",
                        report
                            .backend_poses_per_s
                            .iter()
                            .map(|v| v.round())
                            .collect::<Vec<_>>()
                    ),
                    format!("{:.2}", report.ratio),
                ],
            ],
        );
        println!(
            "paced 200 Hz playback: {} written, {} received, {} lost ({} frame gaps), {:.2} Hz; load average {}",
            report.paced_written,
            report.paced_received,
            report.paced_lost,
            report.paced_gaps,
            report.paced_rate_hz,
            report
                .load_average
                .map(|l| format!("{l:.1}"))
                .unwrap_or_else(|| "?".into())
        );
    }
    Ok(
        if report.backend_delivered_all && report.paced_lost == 0 && report.paced_gaps == 0 {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        },
    )
}
