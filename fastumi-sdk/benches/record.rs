//! Recording pipeline benchmark: a simulated 1920x1080 60 Hz camera and a 200 Hz tracker on
//! the simulated clock, episodes back to back, spooled during acquisition and written to
//! HDF5 (default compression: deflate 4) by the writer thread.
//!
//! `cargo bench -p fastumi-sdk --bench record` runs each configuration in its own process
//! (so each peak-memory figure, VmHWM from /proc/self/status, is its own) and prints:
//! - acquisition throughput: simulated seconds recorded per wall second from the first
//!   episode's start to the last one's end (episodes start back to back, never waiting for
//!   the writer), and its ratio to the devices-only baseline of the same run;
//! - drops; the backlog (episodes spooled and waiting for compression) at the end of
//!   acquisition and the disk its spools take; the writer's measured wall time per
//!   episode; the time the backlog took to finish after the last episode (or, with
//!   `FASTUMI_BENCH_FINISH=0`, its projection from the writer's measured rate: the
//!   process then exits and the spools are deleted unwritten);
//! - peak RSS after the first minute of data and at the end of the run, in the same
//!   process: it must not grow with the session's length.
//!
//! Environment:
//! - `FASTUMI_BENCH_EPISODES` session lengths in episodes (default `3,8`);
//! - `FASTUMI_BENCH_EPISODE_S` episode length in simulated seconds (default 9);
//! - `FASTUMI_BENCH_CODECS` spool codecs to compare (`raw`, `lz4`; default `lz4`);
//! - `FASTUMI_BENCH_BACKGROUND` `1` (default): writer at idle priority while recording;
//!   `0`: normal priority throughout; `0,1`: both;
//! - `FASTUMI_BENCH_FINISH` `1` (default) waits for the backlog, `0` does not;
//! - `FASTUMI_BENCH_REPEAT` runs per configuration, median reported (default 1);
//! - `FASTUMI_BENCH_DIR` where the episodes go (default: the system temp dir); deleted
//!   after each run.
//!
//! - `FASTUMI_BENCH_WRITERS` `stream` (the episode writer: one image chunk at a time from
//!   the spool), `memory` (the previous writer, whole episode in memory, on a thread
//!   beside the recorder, for comparison; not at idle priority; its "finish s" is the
//!   wait after acquisition), or both (default `stream,memory`).
//!
//! The 10-minute session of docs/collection.md:
//! `FASTUMI_BENCH_EPISODES=2,20 FASTUMI_BENCH_EPISODE_S=30 FASTUMI_BENCH_FINISH=0`.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use fastumi_sdk::collect::{CollectConfig, Control, Recorder, SpoolCodec, spool};
use fastumi_sdk::episode::WriteOptions;
use fastumi_sdk::sim::{SimRig, SimRigConfig};
use fastumi_sdk::{SimClock, sim_runtime};

#[derive(Debug, Clone, Copy)]
struct Case {
    episodes: usize,
    episode_s: f64,
    codec: SpoolCodec,
    background: bool,
    finish: bool,
    /// The previous writer (whole episode in memory, `hdf5-pure`) instead of the streaming
    /// one: the comparison of the same run.
    in_memory: bool,
}

/// The writer this SDK had before the streaming one, kept here (and only here) as the
/// benchmark's comparison: it loads a spooled episode whole and hands `hdf5-pure` the image
/// array, which lays the file out (chunks split and compressed) before writing a byte. The
/// image dataset is written exactly as before (same chunks, same filter); the small
/// `fastumi/` metadata is left out, it does not change the figures.
mod in_memory {
    use std::io::Write;
    use std::path::Path;

    use fastumi_sdk::collect::spool;
    use hdf5_pure as h5;

    pub fn write(spool_dir: &Path, index: u64, path: &Path) -> Result<(), String> {
        let ep = spool::load(spool_dir, index).map_err(|e| e.to_string())?;
        let n = ep.images.len() as u64;
        let (w, h) = (u64::from(ep.images.width), u64::from(ep.images.height));
        let mut b = h5::FileBuilder::new();
        b.set_attr("sim", h5::AttrValue::U8(0));
        let mut obs = b.create_group("observations");
        let mut imgs = obs.create_group("images");
        imgs.create_dataset("front")
            .with_raw_data(h5::make_u8_type(), ep.images.data, n * h * w * 3)
            .with_shape(&[n, h, w, 3])
            .with_chunks(&[1, h, w, 3])
            .with_deflate(4);
        obs.add_group(imgs.finish());
        obs.create_dataset("qpos")
            .with_f64_data(&ep.qpos.data)
            .with_shape(&[n, ep.qpos.columns as u64]);
        b.add_group(obs.finish());
        b.create_dataset("action")
            .with_f64_data(&ep.action.data)
            .with_shape(&[n, ep.action.columns as u64]);
        let tmp = path.with_extension("hdf5.tmp");
        let file = std::fs::File::create(&tmp).map_err(|e| e.to_string())?;
        let mut sink = std::io::BufWriter::with_capacity(1 << 20, file);
        b.finish_to(&mut sink).map_err(|e| e.to_string())?;
        sink.flush().map_err(|e| e.to_string())?;
        let file = sink.into_inner().map_err(|e| e.to_string())?;
        file.sync_all().map_err(|e| e.to_string())?;
        std::fs::rename(&tmp, path).map_err(|e| e.to_string())?;
        for ext in ["json", "frames"] {
            let _ = std::fs::remove_file(spool_dir.join(format!("episode_{index}.{ext}")));
        }
        Ok(())
    }
}

fn status_mb(key: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(key))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}

fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter_map(|e| e.metadata().ok())
                .filter(|m| m.is_file())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

fn spool_dir_of(dir: &Path) -> std::path::PathBuf {
    spool::spool_dir(dir)
}

fn rig_config() -> SimRigConfig {
    let mut rig = SimRigConfig::default();
    rig.camera.width = 1920;
    rig.camera.height = 1080;
    rig
}

/// One session; prints `ok` and the figures `main` parses, in this order.
fn child(case: Case) -> String {
    let dir = std::env::var_os("FASTUMI_BENCH_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(std::env::temp_dir)
        .join(format!("fastumi-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let steps = (case.episode_s * 20.0).round() as usize;
    let cfg = CollectConfig {
        fixed_steps: Some(steps),
        duration_s: Some(case.episode_s + 60.0),
        spool_codec: case.codec,
        background_writer: case.background,
        write: WriteOptions::default(),
        ..Default::default()
    };
    let rt = match sim_runtime() {
        Ok(rt) => rt,
        Err(e) => return format!("error {e}"),
    };
    let spool_dir = dir.join(".spool");
    // The previous writer runs on a thread of its own, taking each episode as its spool
    // completes; the recorder's own (streaming) writer is held and never writes.
    let hold = std::sync::Arc::new(std::sync::Mutex::new(()));
    let _held = case.in_memory.then(|| hold.lock());
    let in_memory_done =
        std::sync::Arc::new(std::sync::Mutex::new(
            Vec::<(f64, Option<String>, u64)>::new(),
        ));
    let acquiring = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let legacy = case.in_memory.then(|| {
        let (done, acquiring, spool_dir, dir) = (
            in_memory_done.clone(),
            acquiring.clone(),
            spool_dir_of(&dir),
            dir.clone(),
        );
        std::thread::spawn(move || {
            let mut next = 0u64;
            loop {
                let (complete, _) = spool::list_spools(&spool_dir);
                if complete.contains(&next) {
                    let t = Instant::now();
                    let path = dir.join(format!("episode_{next}.hdf5"));
                    let r = in_memory::write(&spool_dir, next, &path);
                    let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
                    if let Ok(mut d) = done.lock() {
                        d.push((t.elapsed().as_secs_f64(), r.err(), bytes));
                    }
                    next += 1;
                } else if !acquiring.load(std::sync::atomic::Ordering::SeqCst) {
                    break;
                } else {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
            }
        })
    });
    let out = rt.block_on(async {
        let clock = SimClock::auto();
        let rig = SimRig::new(&rig_config(), clock.clone()).map_err(|e| e.to_string())?;
        let mut rec = Recorder::with_writer_hold(
            rig.tracker,
            rig.camera,
            clock,
            cfg,
            dir.clone(),
            case.in_memory.then(|| hold.clone()),
        )
        .map_err(|e| e.to_string())?;
        rec.start().await.map_err(|e| e.to_string())?;
        let control = Control::new();
        let wall = Instant::now();
        let (mut data_s, mut drops) = (0.0, 0u64);
        let mut peak_1min = f64::NAN;
        let mut written = Vec::new();
        for _ in 0..case.episodes {
            let s = rec
                .record_episode(&control, &mut |_| {})
                .await
                .map_err(|e| e.to_string())?;
            data_s += s.steps as f64 / 20.0;
            drops += s.sync.frames_dropped + s.sync.poses_dropped;
            written.extend(rec.finished_writes());
            if peak_1min.is_nan() && data_s >= 59.0 {
                peak_1min = status_mb("VmHWM:");
            }
        }
        let acq_wall = wall.elapsed().as_secs_f64();
        let peak_acq = status_mb("VmHWM:");
        let backlog = rec.pending_writes();
        let spool_gb = dir_bytes(&spool_dir) as f64 / 1e9;
        let finish_s;
        if case.in_memory {
            rec.stop_devices().await;
            acquiring.store(false, std::sync::atomic::Ordering::SeqCst);
            if let Some(t) = legacy {
                let _ = t.join();
            }
            finish_s = wall.elapsed().as_secs_f64() - acq_wall;
            let done = in_memory_done.lock().map(|d| d.clone()).unwrap_or_default();
            let bad = done.iter().filter(|d| d.1.is_some()).count();
            let write_s = done.iter().map(|d| d.0).sum::<f64>() / done.len().max(1) as f64;
            let mb = done.iter().map(|d| d.2).sum::<u64>() as f64 / 1e6;
            // The held streaming writer never returns; the process exits without it.
            std::mem::forget(rec);
            return Ok::<_, String>(format!(
                "ok {:.3} {:.1} {} {:.1} {:.1} {:.1} {} {:.1} {:.2} {} {:.2} {}",
                data_s / acq_wall,
                finish_s,
                drops,
                peak_1min,
                peak_acq,
                status_mb("VmHWM:"),
                bad,
                mb / done.len().max(1) as f64,
                write_s,
                backlog,
                spool_gb,
                done.len(),
            ));
        } else if case.finish {
            written.extend(rec.finish().await.map_err(|e| e.to_string())?);
            finish_s = wall.elapsed().as_secs_f64() - acq_wall;
        } else {
            rec.stop_devices().await;
            written.extend(rec.finished_writes());
            // The writer's measured rate, applied to what is left (one episode may be
            // part written: this counts it as not started).
            let per = if written.is_empty() {
                f64::NAN
            } else {
                written.iter().map(|w| w.write_s).sum::<f64>() / written.len() as f64
            };
            finish_s = -(per * backlog as f64);
        }
        let bad = written.iter().filter(|w| w.error.is_some()).count();
        let mb: f64 = written.iter().filter_map(|w| w.bytes).sum::<u64>() as f64 / 1e6;
        let write_s = if written.is_empty() {
            f64::NAN
        } else {
            written.iter().map(|w| w.write_s).sum::<f64>() / written.len() as f64
        };
        Ok::<_, String>(format!(
            "ok {:.3} {:.1} {} {:.1} {:.1} {:.1} {} {:.1} {:.2} {} {:.2} {}",
            data_s / acq_wall,
            finish_s,
            drops,
            peak_1min,
            peak_acq,
            status_mb("VmHWM:"),
            bad,
            mb / written.len().max(1) as f64,
            write_s,
            backlog,
            spool_gb,
            written.len(),
        ))
    });
    // Unwritten spools are deleted with the rest: the disk is shared.
    let _ = std::fs::remove_dir_all(&dir);
    out.unwrap_or_else(|e| format!("error {e}"))
}

/// The baseline measured in the same run: the simulated devices alone, drained as fast as
/// they produce (no queues, no pairing, no copy, no writing), for the same simulated time.
fn baseline(case: Case) -> String {
    use fastumi_sdk::{Camera, PoseTracker};
    let rt = match sim_runtime() {
        Ok(rt) => rt,
        Err(e) => return format!("error {e}"),
    };
    let out = rt.block_on(async {
        let clock = SimClock::auto();
        let mut rig = SimRig::new(&rig_config(), clock.clone()).map_err(|e| e.to_string())?;
        rig.tracker.start().await.map_err(|e| e.to_string())?;
        rig.camera.start().await.map_err(|e| e.to_string())?;
        let data_s = case.episode_s * case.episodes as f64;
        let wall = Instant::now();
        let (mut frames, mut poses) = (0u64, 0u64);
        while (frames as f64) < data_s * 60.0 {
            tokio::select! {
                f = rig.camera.next_frame() => { f.map_err(|e| e.to_string())?; frames += 1; }
                p = rig.tracker.next_sample() => { p.map_err(|e| e.to_string())?; poses += 1; }
            }
        }
        let hwm = status_mb("VmHWM:");
        Ok::<_, String>(format!(
            "ok {:.3} 0 0 {hwm:.1} {hwm:.1} {hwm:.1} 0 0 0 0 0 {poses}",
            data_s / wall.elapsed().as_secs_f64(),
        ))
    });
    out.unwrap_or_else(|e| format!("error {e}"))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn parse_codec(s: &str) -> Option<SpoolCodec> {
    match s {
        "raw" => Some(SpoolCodec::Raw),
        "lz4" => Some(SpoolCodec::Lz4),
        _ => None,
    }
}

fn env_list<T>(key: &str, parse: impl Fn(&str) -> Option<T>, default: Vec<T>) -> Vec<T> {
    std::env::var(key)
        .ok()
        .map(|v| v.split(',').filter_map(|s| parse(s.trim())).collect())
        .filter(|v: &Vec<T>| !v.is_empty())
        .unwrap_or(default)
}

fn main() {
    if let Ok(spec) = std::env::var("FASTUMI_BENCH_CHILD") {
        let p: Vec<&str> = spec.split(',').collect();
        let case = Case {
            episodes: p.first().and_then(|s| s.parse().ok()).unwrap_or(1),
            episode_s: p.get(1).and_then(|s| s.parse().ok()).unwrap_or(9.0),
            codec: p.get(2).and_then(|s| parse_codec(s)).unwrap_or_default(),
            background: p.get(3) == Some(&"1"),
            finish: p.get(4) == Some(&"1"),
            in_memory: p.get(5) == Some(&"memory"),
        };
        if p.get(5) == Some(&"baseline") {
            println!("{}", baseline(case));
        } else {
            println!("{}", child(case));
        }
        return;
    }
    // `cargo bench` passes `--bench`; ignore arguments.
    let repeat: usize = std::env::var("FASTUMI_BENCH_REPEAT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
        .max(1);
    let lengths = env_list(
        "FASTUMI_BENCH_EPISODES",
        |s| s.parse().ok(),
        vec![3usize, 8],
    );
    let episode_s: f64 = std::env::var("FASTUMI_BENCH_EPISODE_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .filter(|s: &f64| *s > 0.0)
        .unwrap_or(9.0);
    let codecs = env_list("FASTUMI_BENCH_CODECS", parse_codec, vec![SpoolCodec::Lz4]);
    let backgrounds = env_list("FASTUMI_BENCH_BACKGROUND", |s| Some(s == "1"), vec![true]);
    let finish = std::env::var("FASTUMI_BENCH_FINISH").map_or(true, |v| v != "0");
    let writers = env_list(
        "FASTUMI_BENCH_WRITERS",
        |s| match s {
            "stream" => Some(false),
            "memory" => Some(true),
            _ => None,
        },
        vec![false, true],
    );
    let longest = lengths.iter().copied().max().unwrap_or(1);
    let mut cases = vec![(
        Case {
            episodes: longest,
            episode_s,
            codec: SpoolCodec::Raw,
            background: true,
            finish,
            in_memory: false,
        },
        true,
    )];
    for &in_memory in &writers {
        for &codec in &codecs {
            for &background in &backgrounds {
                for &n in &lengths {
                    cases.push((
                        Case {
                            episodes: n,
                            episode_s,
                            codec,
                            background,
                            finish,
                            in_memory,
                        },
                        false,
                    ));
                }
            }
        }
    }
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("cannot find the benchmark binary: {e}");
            return;
        }
    };
    println!(
        "1920x1080 60 Hz + 200 Hz, {episode_s} s episodes ({} steps), simulated clock, deflate {:?}, {repeat} run(s) each, medians",
        (episode_s * 20.0).round(),
        WriteOptions::default().compression,
    );
    println!(
        "finish s: wall time the backlog took after the last episode; negative: projected (not waited for)\n"
    );
    println!(
        "{:<5} {:<22} {:>7} {:>7} {:>6} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9} {:>8} {:>8}",
        "eps",
        "what",
        "acq x",
        "vs dev",
        "drops",
        "MB@1min",
        "MB@acq",
        "MB@end",
        "backlog",
        "spoolGB",
        "finish s",
        "MB/ep",
        "wr s/ep"
    );
    let mut devices_x = f64::NAN;
    for (case, is_baseline) in cases {
        let mut runs = Vec::new();
        for _ in 0..repeat {
            let out = Command::new(&exe)
                .env(
                    "FASTUMI_BENCH_CHILD",
                    format!(
                        "{},{},{},{},{},{}",
                        case.episodes,
                        case.episode_s,
                        match case.codec {
                            SpoolCodec::Raw => "raw",
                            SpoolCodec::Lz4 => "lz4",
                        },
                        u8::from(case.background),
                        u8::from(case.finish),
                        if is_baseline {
                            "baseline"
                        } else if case.in_memory {
                            "memory"
                        } else {
                            "pipeline"
                        }
                    ),
                )
                .output();
            let text = match out {
                Ok(o) => String::from_utf8_lossy(&o.stdout).trim().to_string(),
                Err(e) => format!("error {e}"),
            };
            let f: Vec<f64> = text
                .split_whitespace()
                .skip(1)
                .filter_map(|s| s.parse().ok())
                .collect();
            if !text.starts_with("ok") || f.len() < 12 {
                println!("{case:?}: {text}");
                continue;
            }
            runs.push(f);
        }
        if runs.is_empty() {
            continue;
        }
        let col = |i: usize| median(runs.iter().map(|r| r[i]).collect());
        if is_baseline {
            devices_x = col(0);
        }
        let what = if is_baseline {
            "devices only".to_string()
        } else {
            format!(
                "{} {} {}",
                if case.in_memory { "in-mem" } else { "stream" },
                match case.codec {
                    SpoolCodec::Raw => "raw",
                    SpoolCodec::Lz4 => "lz4",
                },
                if case.background {
                    "idle-wr"
                } else {
                    "normal-wr"
                }
            )
        };
        println!(
            "{:<5} {:<22} {:>7.2} {:>7.2} {:>6.0} {:>9.0} {:>9.0} {:>9.0} {:>8.0} {:>8.1} {:>9.1} {:>8.0} {:>8.1}{}",
            case.episodes,
            what,
            col(0),
            col(0) / devices_x,
            col(2),
            col(3),
            col(4),
            col(5),
            col(9),
            col(10),
            col(1),
            col(7),
            col(8),
            if col(6) > 0.0 { "  WRITE ERRORS" } else { "" }
        );
    }
}
