//! `fastumi bench soak`: record -> check -> convert -> replay, over and over, in one process,
//! on the simulated rig at the real-time clock, for a long time (an hour by default),
//! sampling the process's resident memory, open files and threads every minute. A leak
//! (memory, file descriptors, threads) shows as a series that climbs; any error is counted
//! and reported. A benchmark, not a test: it is not part of CI.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use fastumi_sdk::MonotonicClock;
use fastumi_sdk::collect::{CollectConfig, Control, Recorder, SessionPlan, run_session};
use fastumi_sdk::sim::{SimCameraConfig, SimRig, SimRigConfig};

use crate::output::CmdResult;

/// Arguments of `fastumi bench soak`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// How long to run (minutes of wall time).
    #[arg(long, default_value_t = 60.0)]
    minutes: f64,
    /// Sampling period of memory, files and threads (s).
    #[arg(long, default_value_t = 60.0)]
    sample_s: f64,
    /// Length of each recorded episode (s, real time).
    #[arg(long, default_value_t = 9.0)]
    episode_seconds: f64,
    /// Width of the recorded images (px, 16:9).
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Working directory (each cycle's files are removed after the cycle).
    #[arg(long)]
    out: PathBuf,
    /// Where the samples go, one JSON object per line (default: `<out>/soak-series.jsonl`).
    #[arg(long)]
    series: Option<PathBuf>,
}

/// One sample of the process.
#[derive(Debug, Clone, serde::Serialize)]
struct Sample {
    wall_s: f64,
    cycles: u64,
    errors: u64,
    rss_mb: f64,
    hwm_mb: f64,
    open_files: usize,
    threads: usize,
    load1: f64,
}

fn status_kb(status: &str, key: &str) -> f64 {
    status
        .lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(f64::NAN)
}

fn sample(start: Instant, cycles: u64, errors: u64) -> Sample {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let load1 = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(f64::NAN);
    Sample {
        wall_s: start.elapsed().as_secs_f64(),
        cycles,
        errors,
        rss_mb: status_kb(&status, "VmRSS:") / 1024.0,
        hwm_mb: status_kb(&status, "VmHWM:") / 1024.0,
        open_files: std::fs::read_dir("/proc/self/fd").map_or(0, |d| d.count()),
        threads: status_kb(&status, "Threads:") as usize,
        load1,
    }
}

/// One record -> check -> convert -> replay cycle in `dir`; the first error ends it.
fn cycle(
    rt: &tokio::runtime::Runtime,
    rig_cfg: &SimRigConfig,
    episode_s: f64,
    dir: &Path,
) -> Result<(), String> {
    let collect = CollectConfig {
        duration_s: Some(episode_s),
        sim: false,
        ..Default::default()
    };
    let plan = SessionPlan {
        episodes: Some(1),
        operator_starts: true,
        ..Default::default()
    };
    let cycle_s = rig_cfg.scenario.cycle_s;
    let session = rt
        .block_on(async {
            let clock = MonotonicClock::new();
            let rig = SimRig::new(rig_cfg, clock.clone())?;
            let rec = Recorder::new(rig.tracker, rig.camera, clock.clone(), collect, dir)?;
            let control = Control::new();
            let operator = fastumi_sdk::collect::spawn_cycle_operator(
                control.clone(),
                clock,
                cycle_s,
                Some(1),
            );
            let report = run_session(rec, &plan, &control, &mut |_| {}).await;
            operator.abort();
            report
        })
        .map_err(|e| format!("record: {e}"))?;
    if let Some(why) = &session.ended_by {
        return Err(format!("record: session ended early: {why}"));
    }
    let dropped: u64 = session
        .episodes
        .iter()
        .map(|e| e.sync.frames_dropped + e.sync.poses_dropped)
        .sum();
    if dropped > 0 {
        return Err(format!("record: {dropped} samples dropped"));
    }
    let files: Vec<PathBuf> = session
        .writes
        .iter()
        .map(|w| match &w.error {
            None => Ok(w.path.clone()),
            Some(e) => Err(format!("write {}: {e}", w.path.display())),
        })
        .collect::<Result<_, _>>()?;
    if files.is_empty() {
        return Err("record: no episode written".into());
    }
    let checks = fastumi_sdk::quality::check_files(
        &files,
        &fastumi_sdk::quality::QualityConfig::default(),
        None,
    )
    .map_err(|e| format!("check: {e}"))?;
    if let Some(c) = checks.iter().find(|c| c.error.is_some()) {
        return Err(format!("check {}: {:?}", c.path.display(), c.error));
    }
    let converted =
        super::demo_pipeline::convert_stage(&files, dir).map_err(|e| format!("convert: {e}"))?;
    if let Some(c) = converted.iter().find(|c| c.error.is_some()) {
        return Err(format!("convert {}: {:?}", c.path.display(), c.error));
    }
    let tcp = converted
        .iter()
        .filter(|c| c.target == "tcp")
        .find_map(|c| c.report.as_ref())
        .ok_or("convert: no TCP episode")?;
    let replay = super::demo_pipeline::replay_stage(&tcp.output, &dir.join("replay-plots"));
    if let Some(e) = replay.error {
        return Err(format!("replay: {e}"));
    }
    if let Some(f) = replay.report.and_then(|r| r.execution.fault) {
        return Err(format!("replay: fault {f:?}"));
    }
    Ok(())
}

/// Runs the soak and writes its series.
pub fn run(args: Args) -> CmdResult {
    if !(args.minutes.is_finite() && args.minutes > 0.0) {
        return Err("--minutes must be positive".into());
    }
    if !(args.sample_s.is_finite() && args.sample_s >= 1.0) {
        return Err("--sample-s must be at least 1".into());
    }
    std::fs::create_dir_all(&args.out)?;
    let series_path = args
        .series
        .clone()
        .unwrap_or_else(|| args.out.join("soak-series.jsonl"));
    let mut series = std::fs::File::create(&series_path)?;
    let rig_cfg = SimRigConfig {
        camera: SimCameraConfig {
            width: args.width,
            height: ((args.width as u64 * 9 / 16) as u32) & !1,
            ..Default::default()
        },
        ..Default::default()
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let start = Instant::now();
    let until = Duration::from_secs_f64(args.minutes * 60.0);
    let cycles = Arc::new(AtomicU64::new(0));
    let errors = Arc::new(AtomicU64::new(0));
    let done = Arc::new(AtomicBool::new(false));
    let (tx, rx) = std::sync::mpsc::channel::<Sample>();
    let sampler = {
        let (cycles, errors, done) = (cycles.clone(), errors.clone(), done.clone());
        let period = Duration::from_secs_f64(args.sample_s);
        std::thread::Builder::new()
            .name("soak-sampler".into())
            .spawn(move || {
                let mut next = Duration::ZERO;
                while !done.load(Ordering::SeqCst) {
                    if start.elapsed() >= next {
                        let s = sample(
                            start,
                            cycles.load(Ordering::SeqCst),
                            errors.load(Ordering::SeqCst),
                        );
                        if tx.send(s).is_err() {
                            break;
                        }
                        next += period;
                    }
                    std::thread::sleep(Duration::from_millis(200));
                }
            })?
    };
    let mut samples = Vec::new();
    let mut first_errors = Vec::new();
    let drain = |samples: &mut Vec<Sample>, series: &mut std::fs::File| {
        while let Ok(s) = rx.try_recv() {
            if let Ok(line) = serde_json::to_string(&s) {
                let _ = writeln!(series, "{line}");
                let _ = series.flush();
                eprintln!("soak: {line}");
            }
            samples.push(s);
        }
    };
    while start.elapsed() < until {
        let n = cycles.load(Ordering::SeqCst);
        let dir = args.out.join(format!("cycle-{n}"));
        if let Err(e) = cycle(&rt, &rig_cfg, args.episode_seconds, &dir) {
            errors.fetch_add(1, Ordering::SeqCst);
            eprintln!("soak: cycle {n}: {e}");
            if first_errors.len() < 10 {
                first_errors.push(format!("cycle {n}: {e}"));
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
        cycles.fetch_add(1, Ordering::SeqCst);
        drain(&mut samples, &mut series);
    }
    done.store(true, Ordering::SeqCst);
    let _ = sampler.join();
    let last = sample(
        start,
        cycles.load(Ordering::SeqCst),
        errors.load(Ordering::SeqCst),
    );
    drain(&mut samples, &mut series);
    if let Ok(line) = serde_json::to_string(&last) {
        let _ = writeln!(series, "{line}");
    }
    samples.push(last.clone());
    println!(
        "soak: {:.1} min, {} cycles, {} errors; RSS MB min/max {:.1}/{:.1}, open files {}..{}, threads {}..{}; series in {}",
        last.wall_s / 60.0,
        last.cycles,
        last.errors,
        samples
            .iter()
            .map(|s| s.rss_mb)
            .fold(f64::INFINITY, f64::min),
        samples.iter().map(|s| s.rss_mb).fold(0.0, f64::max),
        samples.iter().map(|s| s.open_files).min().unwrap_or(0),
        samples.iter().map(|s| s.open_files).max().unwrap_or(0),
        samples.iter().map(|s| s.threads).min().unwrap_or(0),
        samples.iter().map(|s| s.threads).max().unwrap_or(0),
        series_path.display()
    );
    for e in &first_errors {
        println!("  {e}");
    }
    Ok(if last.errors == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
