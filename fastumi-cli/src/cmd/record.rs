//! `fastumi record`: synchronized episodes into `DIR/episode_<idx>.hdf5`.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use fastumi_sdk::collect::{
    CollectConfig, Control, Pairing, Recorder, SessionEvent, SessionPlan, SessionReport,
    SpoolCodec, run_session,
};
use fastumi_sdk::episode::{ChannelOrder, WriteOptions};
use fastumi_sdk::sim::SimRigConfig;
use fastumi_sdk::{Clock, MonotonicClock, RigConfig, SimClock, sim_runtime};

use crate::output::{CmdResult, print_json, print_table};
use crate::rig_devices;

/// Arguments of `fastumi record`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig file (TOML); default: the all-simulated rig at 1920x1080.
    #[arg(long)]
    rig: Option<PathBuf>,
    /// Output directory; existing episodes are kept and numbering continues after them.
    #[arg(long, default_value = "episodes")]
    out: PathBuf,
    /// Record N episodes without waiting for Enter (needs --duration or --fixed-steps).
    #[arg(long)]
    episodes: Option<usize>,
    /// Episode length, e.g. `9s`, `500ms`, `1.5` (seconds).
    #[arg(long, value_parser = parse_duration_s)]
    duration: Option<f64>,
    /// Fixed-length episodes of this many steps (the public tooling uses 180).
    #[arg(long)]
    fixed_steps: Option<usize>,
    /// Step rate (Hz); default: the greatest common frequency of tracker and camera.
    #[arg(long)]
    rate: Option<f64>,
    /// Pair frames with the nearest pose instead of interpolating.
    #[arg(long)]
    nearest: bool,
    /// Deflate level 0-9 for the images (the public files use 4); `none` to store raw.
    #[arg(long, default_value = "4")]
    compression: String,
    /// Store images as RGB instead of the public files' BGR.
    #[arg(long)]
    rgb: bool,
    /// How frames wait on disk for compression: `lz4` (default: less disk, a little CPU
    /// on the spool thread) or `raw` (no CPU, about 124 MB per second at 1080p and 20 Hz).
    #[arg(long, default_value = "lz4")]
    spool: String,
    /// Resize frames to WxH before writing, e.g. `640x360`.
    #[arg(long, value_parser = parse_size)]
    resize: Option<(u32, u32)>,
    /// Skip the environment (tracker confidence) validation.
    #[arg(long)]
    no_validate: bool,
    /// Re-initialize the tracker when an episode's drift check is flagged.
    #[arg(long)]
    reinit_on_drift: bool,
    /// Clock: `sim` runs simulated devices faster than real time (the default with
    /// --episodes), `real` paces them in real time (the default when interactive).
    #[arg(long)]
    clock: Option<String>,
    /// Value of the files' root `sim` attribute. Default: false (recorded data, what the
    /// public FastUMI files and tools expect); that the devices were simulated is in each
    /// file's device-info attributes (`backend: "sim"`). `--sim-attr true` sets it.
    #[arg(long)]
    sim_attr: Option<bool>,
    /// Print the session report as JSON.
    #[arg(long)]
    json: bool,
}

/// `9s`, `500ms`, `2m`, or plain seconds.
pub fn parse_duration_s(s: &str) -> Result<f64, String> {
    let s = s.trim();
    let (num, scale) = if let Some(v) = s.strip_suffix("ms") {
        (v, 1e-3)
    } else if let Some(v) = s.strip_suffix('s') {
        (v, 1.0)
    } else if let Some(v) = s.strip_suffix('m') {
        (v, 60.0)
    } else {
        (s, 1.0)
    };
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a duration (try 9s or 500ms)"))?;
    let v = v * scale;
    if v.is_finite() && v > 0.0 && v <= 24.0 * 3600.0 {
        Ok(v)
    } else {
        Err(format!("duration {s:?} must be positive and at most a day"))
    }
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?}: expected WxH, e.g. 640x360"))?;
    let w: u32 = w.parse().map_err(|_| format!("{s:?}: bad width"))?;
    let h: u32 = h.parse().map_err(|_| format!("{s:?}: bad height"))?;
    if w == 0 || h == 0 {
        return Err(format!("{s:?}: sizes must be positive"));
    }
    Ok((w, h))
}

/// The collection settings the arguments describe.
fn collect_config(args: &Args, sim: bool) -> Result<CollectConfig, String> {
    let compression = match args.compression.as_str() {
        "none" | "off" => None,
        l => Some(
            l.parse::<u32>()
                .ok()
                .filter(|l| *l <= 9)
                .ok_or_else(|| format!("--compression {l:?}: expected 0-9 or none"))?,
        ),
    };
    let spool_codec = match args.spool.as_str() {
        "lz4" => SpoolCodec::Lz4,
        "raw" => SpoolCodec::Raw,
        s => return Err(format!("--spool {s:?}: expected lz4 or raw")),
    };
    Ok(CollectConfig {
        spool_codec,
        rate_hz: args.rate,
        pairing: if args.nearest {
            Pairing::Nearest
        } else {
            Pairing::Interpolate
        },
        fixed_steps: args.fixed_steps,
        duration_s: args.duration,
        sim,
        write: WriteOptions {
            compression,
            order: if args.rgb {
                ChannelOrder::Rgb
            } else {
                ChannelOrder::Bgr
            },
            resize: args.resize,
            fsync: true,
        },
        ..Default::default()
    })
}

/// Records a session.
pub fn run(args: Args) -> CmdResult {
    let rig = match &args.rig {
        Some(p) => RigConfig::load(p)?,
        None => RigConfig::default(),
    };
    // A camera section may carry camera control (`[camera.settings.gopro]`): set the camera
    // up and keep it awake for the session; the camera backend never sees that block.
    let (rig, camera_control) = crate::camera_control::split(rig)?;
    let _camera_awake = crate::camera_control::prepare(camera_control.as_ref())?;
    let sim_cfg = SimRigConfig::from_rig(&rig)?;
    let interactive = args.episodes.is_none();
    if !interactive && args.duration.is_none() && args.fixed_steps.is_none() {
        return Err("--episodes needs --duration or --fixed-steps".into());
    }
    let all_sim = rig_devices::all_simulated(&rig);
    let clock = args.clock.clone().unwrap_or_else(|| {
        if interactive || !all_sim {
            "real"
        } else {
            "sim"
        }
        .into()
    });
    if clock == "sim" && !all_sim {
        return Err(format!(
            "--clock sim runs simulated devices faster than real time; this rig has a real {} (backend {:?}), which needs --clock real",
            if rig.tracker.backend != rig_devices::SIM { "tracker" } else { "camera" },
            if rig.tracker.backend != rig_devices::SIM { &rig.tracker.backend } else { &rig.camera.backend },
        )
        .into());
    }
    // Each device's info attributes say whether it was simulated; the root `sim` attribute
    // keeps the recorded-data default.
    let mut config = collect_config(&args, args.sim_attr.unwrap_or(false))?;
    // The rig's calibrated latencies (`fastumi calibrate-latency`), corrected by the loop.
    if let Some(t) = rig.timing {
        config.camera_latency_s = t.camera_latency_s;
        config.tracker_latency_s = t.tracker_latency_s;
    }
    // Without a keyboard, a simulated operator starts each episode at the start pose, at
    // the beginning of a cycle of the simulated demonstration (as a person would), rather
    // than back to back in the middle of a motion.
    let plan = SessionPlan {
        episodes: args.episodes,
        operator_starts: true,
        validate_environment: !args.no_validate,
        reinitialize_on_drift: args.reinit_on_drift,
        ..Default::default()
    };
    if interactive {
        eprintln!(
            "Press Enter to start an episode and Enter again to stop it; Ctrl-C ends the session."
        );
    }
    let report = match clock.as_str() {
        "sim" => {
            let rt = sim_runtime()?;
            rt.block_on(async {
                let clock = SimClock::auto();
                session(&rig, &sim_cfg, clock, config, &args.out, &plan, interactive).await
            })?
        }
        "real" => {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()?;
            rt.block_on(async {
                session(
                    &rig,
                    &sim_cfg,
                    MonotonicClock::new(),
                    config,
                    &args.out,
                    &plan,
                    interactive,
                )
                .await
            })?
        }
        other => return Err(format!("--clock {other:?}: expected sim or real").into()),
    };
    print_report(&report, args.json)
}

async fn session<K: Clock + Clone + 'static>(
    rig: &RigConfig,
    sim_cfg: &SimRigConfig,
    clock: K,
    config: CollectConfig,
    out: &std::path::Path,
    plan: &SessionPlan,
    interactive: bool,
) -> Result<SessionReport, Box<dyn std::error::Error + Send + Sync>> {
    let (tracker, camera) = rig_devices::open_recording_devices(rig, sim_cfg, &clock)?;
    let rec = Recorder::new(tracker, camera, clock.clone(), config, out)?;
    let (resumed, _) = rec.resumed_spools();
    if !resumed.is_empty() {
        eprintln!(
            "finishing {} episode(s) spooled by an earlier session in {}: {resumed:?}",
            resumed.len(),
            out.display()
        );
    }
    let (recovered, lost) = rec.recovered_spools();
    for r in recovered {
        eprintln!(
            "episode {} was cut off while recording (the process stopped); recovered {} step(s) up to {:.2} s, marked truncated",
            r.index, r.steps, r.last_step_s
        );
    }
    for l in lost {
        eprintln!(
            "episode {} in {} was cut off and cannot be recovered ({}); its files are left there",
            l.index,
            fastumi_sdk::collect::spool::spool_dir(out).display(),
            l.reason
        );
    }
    let control = Control::new();
    let c = control.clone();
    let spools = fastumi_sdk::collect::spool::spool_dir(out);
    tokio::spawn(async move {
        while tokio::signal::ctrl_c().await.is_ok() {
            if c.is_cancelled() || FINISHING.load(std::sync::atomic::Ordering::SeqCst) {
                // Interrupting the wait for compression: the spools are durable.
                eprintln!(
                    "\nstopped; the episodes not yet written stay spooled in {} and the next `fastumi record` into this directory finishes them",
                    spools.display()
                );
                std::process::exit(130);
            }
            c.cancel("Ctrl-C");
        }
    });
    if interactive {
        let c = control.clone();
        std::thread::spawn(move || {
            let mut line = String::new();
            while std::io::stdin().read_line(&mut line).is_ok_and(|n| n > 0) {
                c.press();
                line.clear();
            }
            // End of input: finish the running episode and the session.
            c.cancel("end of input");
        });
    }
    let operator = (!interactive).then(|| {
        fastumi_sdk::collect::spawn_cycle_operator(
            control.clone(),
            clock.clone(),
            sim_cfg.scenario.cycle_s,
            plan.episodes,
        )
    });
    let mut on_event = |e: SessionEvent<'_>| print_event(&e, interactive);
    let report = run_session(rec, plan, &control, &mut on_event).await;
    if let Some(op) = operator {
        op.abort();
    }
    Ok(report?)
}

static FINISHING: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

fn print_event(e: &SessionEvent<'_>, interactive: bool) {
    let mut err = std::io::stderr();
    match e {
        SessionEvent::Backlog(n) => {
            let _ = writeln!(
                err,
                "{n} episodes waiting for compression; they will be finished after the session"
            );
        }
        SessionEvent::Finishing(n) => {
            FINISHING.store(true, std::sync::atomic::Ordering::SeqCst);
            let _ = writeln!(
                err,
                "session over: compressing {n} remaining episode(s) (Ctrl-C leaves them spooled for the next `record`)"
            );
        }
        SessionEvent::Environment(env) => {
            let _ = writeln!(
                err,
                "environment ok: {:.1}% of {} poses High (need {:.0}%)",
                env.high_fraction * 100.0,
                env.samples,
                env.required * 100.0
            );
        }
        SessionEvent::WaitingForStart(i) => {
            let _ = if interactive {
                writeln!(err, "episode {i}: press Enter to start")
            } else {
                writeln!(
                    err,
                    "episode {i}: waiting for the simulated operator to bring the gripper to its start pose"
                )
            };
        }
        SessionEvent::Progress(p) => {
            let _ = write!(
                err,
                "\repisode {}  {:6.1} s  {:4} steps  camera {:5.1} Hz  tracker {:5.1} Hz  dropped {}  confidence {:?}   ",
                p.index,
                p.elapsed_s,
                p.steps,
                p.camera_hz,
                p.tracker_hz,
                p.dropped,
                p.confidence.map(|c| format!("{c:?}")).unwrap_or_default()
            );
        }
        SessionEvent::Episode(s) => {
            let _ = writeln!(
                err,
                "\nepisode {}: {} steps, {:.2} s, {}; writing {} in the background",
                s.index,
                s.steps,
                s.duration_s,
                match &s.incomplete_reason {
                    None => "complete".to_string(),
                    Some(r) => format!("INCOMPLETE ({r})"),
                },
                s.path.display()
            );
        }
        SessionEvent::Reinitialized(r) => {
            let _ = writeln!(err, "drift flagged: tracker re-initialization {r:?}");
        }
        SessionEvent::Written(w) => {
            let _ = match &w.error {
                None => writeln!(
                    err,
                    "wrote {} ({:.1} MB in {:.2} s)",
                    w.path.display(),
                    w.bytes.unwrap_or(0) as f64 / 1e6,
                    w.write_s
                ),
                Some(e) => writeln!(err, "FAILED to write {}: {e}", w.path.display()),
            };
        }
    }
}

/// Prints the session as a table (or JSON); failure exit when an episode is incomplete,
/// failed its checks or could not be written.
pub fn print_report(report: &SessionReport, json: bool) -> CmdResult {
    if json {
        print_json(report)?;
    } else {
        let rows: Vec<Vec<String>> = report
            .episodes
            .iter()
            .map(|e| {
                let w = report.writes.iter().find(|w| w.index == e.index);
                vec![
                    e.index.to_string(),
                    e.steps.to_string(),
                    format!("{:.2}", e.duration_s),
                    format!(
                        "{}/{}/{}",
                        e.sync.frames_dropped, e.sync.frames_skipped, e.sync.poses_dropped
                    ),
                    e.sync
                        .nearest_dt_s
                        .map(|s| {
                            format!(
                                "{:.2}/{:.2}/{:.2}",
                                s.min * 1e3,
                                s.median * 1e3,
                                s.max * 1e3
                            )
                        })
                        .unwrap_or_else(|| "-".into()),
                    e.quality.filled_steps.to_string(),
                    e.quality
                        .drift
                        .as_ref()
                        .map(|d| {
                            if d.returned {
                                format!(
                                    "{:.1} mm {:.2} deg{}",
                                    d.residual_mm,
                                    d.residual_deg,
                                    if d.flagged { " FLAG" } else { "" }
                                )
                            } else {
                                "did not return".into()
                            }
                        })
                        .unwrap_or_else(|| "-".into()),
                    match (&e.incomplete_reason, w.and_then(|w| w.error.as_ref())) {
                        (_, Some(err)) => format!("not written: {err}"),
                        (Some(r), None) => format!("incomplete: {r}"),
                        (None, None) if e.quality.passed => "ok".into(),
                        (None, None) => format!("check failed: {}", e.quality.failures.join("; ")),
                    },
                ]
            })
            .collect();
        print_table(
            &[
                "episode",
                "steps",
                "s",
                "dropped f/skipped f/p",
                "|dt| ms min/med/max",
                "filled",
                "drift",
                "status",
            ],
            &rows,
        );
        if let Some(r) = &report.ended_by {
            println!("session ended early: {r}");
        }
    }
    let bad = report.ended_by_failure
        || report.writes.iter().any(|w| w.error.is_some())
        || report
            .episodes
            .iter()
            .any(|e| !e.complete || !e.quality.passed);
    Ok(if bad {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse_with_units() {
        assert_eq!(parse_duration_s("9s"), Ok(9.0));
        assert_eq!(parse_duration_s("500ms"), Ok(0.5));
        assert_eq!(parse_duration_s("2m"), Ok(120.0));
        assert_eq!(parse_duration_s("1.5"), Ok(1.5));
        assert!(parse_duration_s("-1s").is_err());
        assert!(parse_duration_s("soon").is_err());
        assert_eq!(parse_size("640x360"), Ok((640, 360)));
        assert!(parse_size("640").is_err());
    }

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    fn config_of(argv: &[&str]) -> Result<CollectConfig, String> {
        use clap::Parser;
        let cli = Cli::try_parse_from(std::iter::once("record").chain(argv.iter().copied()))
            .map_err(|e| e.to_string())?;
        collect_config(&cli.args, true)
    }

    #[test]
    fn the_spool_codec_is_lz4_unless_asked_for_raw() {
        assert_eq!(config_of(&[]).unwrap().spool_codec, SpoolCodec::Lz4);
        assert_eq!(
            config_of(&["--spool", "raw"]).unwrap().spool_codec,
            SpoolCodec::Raw
        );
        let e = config_of(&["--spool", "zip"]).unwrap_err();
        assert!(e.contains("--spool") && e.contains("lz4 or raw"), "{e}");
    }
}
