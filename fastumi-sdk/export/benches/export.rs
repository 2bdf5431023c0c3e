//! Export throughput on full-size (1920x1080) episodes: LeRobot datasets at 224x224 and at
//! 854x480 (480p), against reading (decoding) the same frames alone, measured in the same
//! run; and peak memory with one episode against all of them, to show it does not grow
//! with the number of episodes.
//!
//! `cargo bench -p fastumi-export --bench export` writes a few simulated 1080p episodes
//! (the simulated camera's frames, deflate level 4 like the public files, with a gripper
//! track), then runs each case in its own process (so each peak RSS, VmHWM, is its own),
//! interleaved, `FASTUMI_BENCH_REPEAT` times (default 3), and prints medians.
//!
//! Environment: `FASTUMI_BENCH_DIR` (default: the system temp dir; removed at the end),
//! `FASTUMI_BENCH_EPISODES` (default 8), `FASTUMI_BENCH_FRAMES` (per episode, default 10),
//! `FASTUMI_BENCH_JOBS` (export workers, default 2), `FASTUMI_BENCH_QUANTIZERS` (set: also
//! quantizers 50 and 120 at 224x224). Peak RSS is measured for 1, 2, 4, 8 ... episodes, each
//! count in its own process.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Instant;

use fastumi_export::image::ImageSize;
use fastumi_export::video::VideoSettings;
use fastumi_export::{LerobotOptions, McapOptions, Tasks, export_lerobot, export_mcap};
use fastumi_sdk::SimClock;
use fastumi_sdk::convert::{ConvertOptions, ConvertTarget, RelativeMode};
use fastumi_sdk::episode::{
    ChannelOrder, Episode, EpisodeReader, ImageStack, WriteOptions, write_episode_owned,
};
use fastumi_sdk::geometry::pose_from_xyz_rpy;
use fastumi_sdk::kinematics::trajectory::TrajectoryOptions;
use fastumi_sdk::kinematics::{Kinematics, robots};
use fastumi_sdk::sim::{Scenario, ScenarioConfig, SimCamera, SimCameraConfig, sim_rig_frames};

const W: u32 = 1920;
const H: u32 = 1080;

fn vm_hwm_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
        .max(1)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn make_episodes(dir: &Path, episodes: usize, frames: usize) -> Result<Vec<PathBuf>, String> {
    let scenario = Arc::new(Scenario::new(ScenarioConfig::default()));
    let cam = SimCamera::new(
        SimCameraConfig {
            width: W,
            height: H,
            ..SimCameraConfig::default()
        },
        scenario.clone(),
        SimClock::manual(),
    )
    .map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for e in 0..episodes {
        let times: Vec<f64> = (0..frames)
            .map(|i| 0.5 + e as f64 * 0.7 + i as f64 / 20.0)
            .collect();
        let mut images = ImageStack::new(W, H, ChannelOrder::Bgr);
        for &t in &times {
            images.push(&cam.render(t)).map_err(|e| e.to_string())?;
        }
        let poses: Vec<_> = times.iter().map(|&t| scenario.pose_at(t)).collect();
        let widths: Vec<f64> = times.iter().map(|&t| cam.ground_truth_width(t)).collect();
        let t0 = times.first().copied().unwrap_or(0.0);
        let mut ep = Episode::from_poses(images, &poses, times.iter().map(|t| t - t0).collect());
        ep.set_gripper(widths, vec![3; frames])
            .map_err(|e| e.to_string())?;
        let path = dir.join(format!("episode_{e}.hdf5"));
        write_episode_owned(
            &path,
            ep,
            &WriteOptions {
                fsync: false,
                ..WriteOptions::default()
            },
        )
        .map_err(|e| e.to_string())?;
        out.push(path);
    }
    Ok(out)
}

/// Frames, video PSNR (dB, decoded YUV vs encoded input) and video bytes.
fn lerobot(
    files: &[PathBuf],
    out: &Path,
    size: (u32, u32),
    jobs: usize,
    quantizer: u8,
) -> Result<(usize, f64, u64), String> {
    let kinematics = Kinematics::new(
        &robots::xarm6(),
        pose_from_xyz_rpy([0.0, 0.0, 0.172], [0.0; 3]),
    )
    .map_err(|e| e.to_string())?;
    let convert = ConvertOptions {
        target: ConvertTarget::Tcp,
        frames: sim_rig_frames(),
        kinematics,
        gripper_max_width_m: 0.088,
        trajectory: TrajectoryOptions::default(),
        write: WriteOptions::default(),
        relative: RelativeMode::Consecutive,
        copy_images: false,
    };
    let mut opts = LerobotOptions::new(
        convert,
        Tasks {
            default: Some("bench".into()),
            ..Default::default()
        },
    );
    opts.size = ImageSize::Fixed {
        width: size.0,
        height: size.1,
    };
    opts.jobs = jobs;
    opts.video.quantizer = quantizer;
    let s = export_lerobot(files, out, &opts, &|_| {}).map_err(|e| e.to_string())?;
    if s.failed > 0 {
        return Err(format!("{:?}", s.episodes));
    }
    Ok((s.frames, s.video_psnr_db, s.video_bytes))
}

/// One case in this process; prints `ok <seconds> <frames> <peak MB> <psnr dB> <video bytes>`.
fn child(case: &str, dir: &Path, files: &[PathBuf], jobs: usize) -> Result<String, String> {
    let out = dir.join(format!("out-{case}-{}", std::process::id()));
    let t0 = Instant::now();
    let q = VideoSettings::default().quantizer;
    let (frames, psnr, bytes) = match case {
        "read" => {
            let mut n = 0;
            for f in files {
                let r = EpisodeReader::open(f).map_err(|e| e.to_string())?;
                for i in 0..r.len() {
                    std::hint::black_box(r.frame(i).map_err(|e| e.to_string())?);
                    n += 1;
                }
            }
            (n, f64::NAN, 0)
        }
        "lerobot-224" => lerobot(files, &out, (224, 224), jobs, q)?,
        c if c.starts_with("rss-") => {
            // Peak memory against the number of episodes: the first N.
            let n: usize = c
                .trim_start_matches("rss-")
                .parse()
                .map_err(|_| format!("bad case {c}"))?;
            let some = files.get(..n).ok_or(format!("{n} episodes needed"))?;
            lerobot(some, &out, (224, 224), jobs, q)?
        }
        "lerobot-224-q50" => lerobot(files, &out, (224, 224), jobs, 50)?,
        "lerobot-224-q120" => lerobot(files, &out, (224, 224), jobs, 120)?,
        "lerobot-480p" => lerobot(files, &out, (854, 480), jobs, q)?,
        "mcap" => {
            std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
            let mut n = 0;
            for (i, f) in files.iter().enumerate() {
                let opts = McapOptions {
                    frames: sim_rig_frames(),
                    ..Default::default()
                };
                let s = export_mcap(f, &out.join(format!("{i}.mcap")), &opts)
                    .map_err(|e| e.to_string())?;
                n += s.topics.get("/camera/front").copied().unwrap_or(0) as usize;
            }
            (n, f64::NAN, 0)
        }
        other => return Err(format!("unknown case {other}")),
    };
    let secs = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&out);
    Ok(format!(
        "ok {secs:.4} {frames} {:.1} {psnr:.3} {bytes}",
        vm_hwm_mb()
    ))
}

/// A case: name, seconds per run, peak MB per run, frames, video PSNR (dB), video bytes.
type CaseRuns = (String, Vec<f64>, Vec<f64>, usize, f64, u64);

fn main() {
    let jobs = env_usize("FASTUMI_BENCH_JOBS", 2);
    if let (Ok(case), Ok(dir)) = (
        std::env::var("FASTUMI_BENCH_CHILD"),
        std::env::var("FASTUMI_BENCH_CHILD_DIR"),
    ) {
        let dir = PathBuf::from(dir);
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .map(|rd| {
                rd.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "hdf5"))
                    .collect()
            })
            .unwrap_or_default();
        files.sort();
        match child(&case, &dir, &files, jobs) {
            Ok(s) => println!("{s}"),
            Err(e) => println!("error {e}"),
        }
        return;
    }
    let base = std::env::var_os("FASTUMI_BENCH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    let repeat = env_usize("FASTUMI_BENCH_REPEAT", 3);
    let episodes = env_usize("FASTUMI_BENCH_EPISODES", 8);
    let frames = env_usize("FASTUMI_BENCH_FRAMES", 10);
    let dir = base.join(format!("fastumi-bench-export-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("cannot create {}: {e}", dir.display());
        std::process::exit(1);
    }
    println!(
        "writing {episodes} episodes of {frames} frames, {W}x{H}, deflate 4, into {}",
        dir.display()
    );
    if let Err(e) = make_episodes(&dir, episodes, frames) {
        eprintln!("{e}");
        let _ = std::fs::remove_dir_all(&dir);
        std::process::exit(1);
    }
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let mut cases: Vec<String> = ["read", "lerobot-224", "lerobot-480p", "mcap"]
        .map(String::from)
        .to_vec();
    if std::env::var_os("FASTUMI_BENCH_QUANTIZERS").is_some() {
        cases.extend(["lerobot-224-q50", "lerobot-224-q120"].map(String::from));
    }
    // Peak RSS for 1, 2, 4, 8, ... episodes, each count in its own process.
    let mut counts = Vec::new();
    let mut k = 1;
    while k <= episodes {
        counts.push(k);
        k *= 2;
    }
    cases.extend(counts.iter().map(|k| format!("rss-{k}")));
    let mut results: Vec<CaseRuns> = cases
        .iter()
        .map(|c| (c.clone(), Vec::new(), Vec::new(), 0, f64::NAN, 0))
        .collect();
    // Interleaved so that load changes hit every case alike.
    for _ in 0..repeat {
        for (case, secs, peaks, n, psnr, bytes) in results.iter_mut() {
            let text = Command::new(&exe)
                .env("FASTUMI_BENCH_CHILD", case.as_str())
                .env("FASTUMI_BENCH_CHILD_DIR", &dir)
                .output()
                .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
                .unwrap_or_else(|e| format!("error {e}"));
            let f: Vec<&str> = text.split_whitespace().collect();
            if f.first() != Some(&"ok") {
                eprintln!("{case}: {text}");
                continue;
            }
            secs.push(f.get(1).and_then(|s| s.parse().ok()).unwrap_or(f64::NAN));
            *n = f.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
            peaks.push(f.get(3).and_then(|s| s.parse().ok()).unwrap_or(f64::NAN));
            *psnr = f.get(4).and_then(|s| s.parse().ok()).unwrap_or(f64::NAN);
            *bytes = f.get(5).and_then(|s| s.parse().ok()).unwrap_or(0);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let read_fps = results
        .first()
        .map(|r| r.3 as f64 / median(r.1.clone()))
        .unwrap_or(f64::NAN);
    println!("\n{jobs} export workers, {repeat} runs per case, medians");
    println!(
        "{:<18} {:>10} {:>8} {:>10} {:>10} {:>14} {:>10} {:>12}",
        "case",
        "median s",
        "frames",
        "frames/s",
        "peak MB",
        "fps / read fps",
        "PSNR dB",
        "KB / frame"
    );
    for (case, secs, peaks, n, psnr, bytes) in &results {
        let s = median(secs.clone());
        let fps = *n as f64 / s;
        println!(
            "{case:<18} {s:>10.3} {n:>8} {fps:>10.2} {:>10.1} {:>14.3} {psnr:>10.2} {:>12.2}",
            median(peaks.clone()),
            fps / read_fps,
            *bytes as f64 / 1024.0 / (*n).max(1) as f64
        );
    }
    let peak = |name: &str| {
        results
            .iter()
            .find(|r| r.0 == name)
            .map(|r| median(r.2.clone()))
            .unwrap_or(f64::NAN)
    };
    let one = peak("rss-1");
    println!("\npeak RSS, 224x224, {jobs} workers, against the number of episodes:");
    for k in &counts {
        let p = peak(&format!("rss-{k}"));
        println!(
            "  {k:>3} episodes: {p:>7.1} MB ({:.2}x one episode)",
            p / one
        );
    }
}
