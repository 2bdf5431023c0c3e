//! `fastumi demo`: the simulated rig, end to end.

use std::process::ExitCode;
use std::time::Duration;

use fastumi_sdk::sim::{SimCameraConfig, SimRig, SimRigConfig};
use fastumi_sdk::survey::{SurveyReport, survey};
use fastumi_sdk::{SimClock, sim_runtime};

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Simulated seconds to run the rig for.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// Camera image width (px); the height keeps 16:9.
    #[arg(long, default_value_t = 1920)]
    width: u32,
    /// Seed of the simulated demonstration and sensors.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Episodes to record and check after the survey (0 to skip).
    #[arg(long, default_value_t = 3)]
    episodes: usize,
    /// Length of each episode (s); the simulated demonstration's pick-and-place takes 10 s,
    /// and an episode starts at its beginning.
    #[arg(long, default_value_t = 9.0)]
    episode_seconds: f64,
    /// Width of the recorded images (px, 16:9); small by default so the demo is quick.
    #[arg(long, default_value_t = 640)]
    record_width: u32,
    /// Where the episodes go; default: a fresh temporary directory.
    #[arg(long)]
    out: Option<std::path::PathBuf>,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
}

#[derive(serde::Serialize)]
struct DemoReport {
    survey: SurveyReport,
    session: Option<fastumi_sdk::collect::SessionReport>,
    checks: Vec<fastumi_sdk::quality::FileReport>,
    width: Vec<super::demo_pipeline::WidthRow>,
    convert: Vec<super::demo_pipeline::ConvertRow>,
    export: Option<fastumi_sdk::umi_zarr::ExportSummary>,
    replay: Option<super::demo_pipeline::ReplayRow>,
    policy: Option<super::demo_policy::PolicyRow>,
    out: Option<std::path::PathBuf>,
    wall_s: f64,
}

/// Records `args.episodes` simulated episodes (simulated clock) and checks the files.
fn record_and_check(
    args: &Args,
    config: &SimRigConfig,
) -> Result<
    (
        fastumi_sdk::collect::SessionReport,
        Vec<fastumi_sdk::quality::FileReport>,
        std::path::PathBuf,
    ),
    Box<dyn std::error::Error + Send + Sync>,
> {
    use fastumi_sdk::collect::{CollectConfig, Control, Recorder, SessionPlan, run_session};
    let out = match &args.out {
        Some(d) => d.clone(),
        None => std::env::temp_dir().join(format!("fastumi-demo-{}", std::process::id())),
    };
    let mut rig_cfg = config.clone();
    rig_cfg.camera.width = args.record_width;
    rig_cfg.camera.height = ((args.record_width as u64 * 9 / 16) as u32) & !1;
    let collect = CollectConfig {
        duration_s: Some(args.episode_seconds),
        // The public layout (and its conformance checker) says `sim = false` for recordings;
        // that the devices were simulated is in the device-info attributes.
        sim: false,
        ..Default::default()
    };
    // A simulated operator: like a person holding the gripper at its start pose, it starts
    // each episode in the rest at the beginning of a pick-and-place cycle, so every episode
    // begins at the start pose the conversion assumes (the first cycle covers the
    // environment validation).
    let plan = SessionPlan {
        episodes: Some(args.episodes),
        operator_starts: true,
        ..Default::default()
    };
    let cycle_s = rig_cfg.scenario.cycle_s;
    let episodes = args.episodes;
    let rt = sim_runtime()?;
    let session = rt.block_on(async {
        let clock = SimClock::auto();
        let rig = SimRig::new(&rig_cfg, clock.clone())?;
        let rec = Recorder::new(rig.tracker, rig.camera, clock.clone(), collect, &out)?;
        let control = Control::new();
        let operator = fastumi_sdk::collect::spawn_cycle_operator(
            control.clone(),
            clock,
            cycle_s,
            Some(episodes),
        );
        let session = run_session(rec, &plan, &control, &mut |_| {}).await;
        operator.abort();
        session
    })?;
    let files: Vec<_> = session
        .writes
        .iter()
        .filter(|w| w.error.is_none())
        .map(|w| w.path.clone())
        .collect();
    let checks = fastumi_sdk::quality::check_files(
        &files,
        &fastumi_sdk::quality::QualityConfig::default(),
        None,
    )?;
    Ok((session, checks, out))
}

/// Runs the simulated rig on a simulated clock (faster than real time) and reports.
pub fn run(args: Args) -> CmdResult {
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 3600.0) {
        return Err(format!("--seconds must be in (0, 3600], got {}", args.seconds).into());
    }
    let height = (args.width as u64 * 9 / 16) as u32;
    let mut config = SimRigConfig {
        camera: SimCameraConfig {
            width: args.width,
            height: height & !1,
            seed: args.seed,
            ..Default::default()
        },
        ..Default::default()
    };
    config.scenario.seed = args.seed;
    config.tracker.seed = args.seed;
    let wall = std::time::Instant::now();
    let rt = sim_runtime()?;
    let report: SurveyReport = rt.block_on(async {
        let clock = SimClock::auto();
        let mut rig = SimRig::new(&config, clock.clone())?;
        survey(
            &mut rig.tracker,
            &mut rig.camera,
            &mut rig.arm,
            &mut rig.gripper,
            &clock,
            Duration::from_secs_f64(args.seconds),
        )
        .await
    })?;
    let recorded = if args.episodes > 0 {
        if !(args.episode_seconds.is_finite() && args.episode_seconds > 0.0) {
            return Err("--episode-seconds must be positive".into());
        }
        Some(record_and_check(&args, &config)?)
    } else {
        None
    };
    // Width, then conversion, on the files that were written.
    let (width, convert, export, replay, policy) = match &recorded {
        Some((session, _, out)) => {
            let files: Vec<_> = session
                .writes
                .iter()
                .filter(|w| w.error.is_none())
                .map(|w| w.path.clone())
                .collect();
            let width = super::demo_pipeline::width_stage(&files);
            let convert = super::demo_pipeline::convert_stage(&files, out)?;
            let export = super::demo_pipeline::export_stage(&files, out)?;
            // Replay the first episode that converted to TCP.
            let replay = convert
                .iter()
                .filter(|c| c.target == "tcp")
                .find_map(|c| c.report.as_ref())
                .map(|r| super::demo_pipeline::replay_stage(&r.output, &out.join("replay-plots")));
            let policy = super::demo_policy::policy_stage(&out.join("policy-plots"));
            (width, convert, Some(export), replay, Some(policy))
        }
        None => (Vec::new(), Vec::new(), None, None, None),
    };
    let ok = recorded
        .as_ref()
        .is_none_or(|(_, checks, _)| checks.iter().all(|c| c.passed()))
        && width.iter().all(|w| w.error.is_none())
        && convert.iter().all(|c| c.error.is_none())
        && export.as_ref().is_none_or(|e| e.failed == 0)
        && replay.as_ref().is_none_or(|r| {
            r.error.is_none()
                && r.report
                    .as_ref()
                    .is_some_and(|rep| rep.execution.fault.is_none())
        })
        && policy.as_ref().is_none_or(|p| {
            p.error.is_none()
                && p.report
                    .as_ref()
                    .is_some_and(|rep| rep.execution.fault.is_none())
        });
    let code = if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    };
    if args.json {
        let (session, checks, out) = match recorded {
            Some((s, c, o)) => (Some(s), c, Some(o)),
            None => (None, Vec::new(), None),
        };
        print_json(&DemoReport {
            survey: report,
            session,
            checks,
            width,
            convert,
            export,
            replay,
            policy,
            out,
            wall_s: wall.elapsed().as_secs_f64(),
        })?;
        return Ok(code);
    }
    println!(
        "Simulated rig, {:.1} s of simulated time in {:.2} s of wall time:\n",
        report.duration_s,
        wall.elapsed().as_secs_f64()
    );
    let stream = |name: &str, s: &fastumi_sdk::survey::StreamReport, extra: String| {
        vec![
            name.to_string(),
            s.model.clone(),
            s.count.to_string(),
            format!(
                "{:.1} Hz (nominal {:.0})",
                s.measured_rate_hz, s.nominal_rate_hz
            ),
            extra,
        ]
    };
    let rows = vec![
        stream(
            "tracker",
            &report.tracker,
            format!(
                "{:.1}% high confidence, travelled {:.0} mm",
                100.0 * report.high_confidence_share(),
                1000.0 * report.tracker_travel_m
            ),
        ),
        stream("camera", &report.camera, report.camera_frame.clone()),
        vec![
            "arm".into(),
            report.arm_model.clone(),
            report.arm_setpoints.to_string(),
            format!("{:.0} Hz", report.arm_setpoints as f64 / report.duration_s),
            "hold set-points accepted".into(),
        ],
        vec![
            "gripper".into(),
            report.gripper_profile.clone(),
            "2".into(),
            "-".into(),
            format!(
                "closed to {:.1} mm, reopened to {:.1} mm",
                1000.0 * report.gripper_widths_m[0],
                1000.0 * report.gripper_widths_m[1]
            ),
        ],
    ];
    print_table(&["device", "model", "count", "rate", "notes"], &rows);
    if let Some((session, checks, out)) = recorded {
        println!(
            "\nRecorded {} episodes of {:.1} s into {} and checked them:\n",
            session.episodes.len(),
            args.episode_seconds,
            out.display()
        );
        let rows: Vec<Vec<String>> = session
            .episodes
            .iter()
            .map(|e| {
                let check = checks.iter().find(|c| c.path == e.path);
                vec![
                    e.path.display().to_string(),
                    e.steps.to_string(),
                    format!("{}", e.sync.frames_dropped + e.sync.poses_dropped),
                    e.sync
                        .nearest_dt_s
                        .map(|s| format!("{:.2} ms", s.max * 1e3))
                        .unwrap_or_else(|| "-".into()),
                    match check {
                        Some(c) if c.passed() => "PASS".to_string(),
                        Some(c) => format!(
                            "FAIL: {}",
                            c.error.clone().unwrap_or_else(|| c
                                .report
                                .as_ref()
                                .map(|r| r.failures.join("; "))
                                .unwrap_or_default())
                        ),
                        None => "not written".into(),
                    },
                ]
            })
            .collect();
        print_table(&["file", "steps", "dropped", "max |dt|", "check"], &rows);
        println!("\nGripper width from the fingertip markers (stored into each episode):\n");
        let rows: Vec<Vec<String>> = width
            .iter()
            .map(|w| match &w.error {
                None => vec![
                    w.path.display().to_string(),
                    format!("{}/{}/{}", w.both, w.mirrored, w.imputed),
                    format!("{:.1}..{:.1} mm", 1e3 * w.range_m[0], 1e3 * w.range_m[1]),
                ],
                Some(e) => vec![w.path.display().to_string(), "FAILED".into(), e.clone()],
            })
            .collect();
        print_table(&["file", "both/mirrored/imputed", "width"], &rows);
        println!("\nConverted for training (xArm 6, xArm Gripper offset):\n");
        let rows: Vec<Vec<String>> = convert
            .iter()
            .map(|c| match (&c.report, &c.error) {
                (Some(r), _) => vec![
                    c.target.clone(),
                    r.output.display().to_string(),
                    format!("({}, {})", r.rows, r.columns),
                    r.gripper_column.clone(),
                ],
                (None, e) => vec![
                    c.target.clone(),
                    c.path.display().to_string(),
                    "FAILED".into(),
                    e.clone().unwrap_or_default(),
                ],
            })
            .collect();
        print_table(&["type", "file", "shape", "gripper"], &rows);
        if let Some(e) = &export {
            println!(
                "\nExported {} episodes ({} steps, 224x224 RGB) to the UMI Zarr replay buffer {} in {:.1} s ({} failed).",
                e.exported,
                e.steps,
                e.output.display(),
                e.elapsed_s,
                e.failed
            );
        }
        if let Some(r) = &replay {
            println!(
                "\nReplayed {} on the simulated xArm 6 (xArm Gripper), starting 0.3 rad away on every joint, in {:.1} s of wall time:\n",
                r.path.display(),
                r.wall_s
            );
            match (&r.report, &r.error) {
                (Some(rep), _) => super::replay::print_report(rep),
                (None, e) => println!("FAILED: {}", e.clone().unwrap_or_default()),
            }
            if let Some(dir) = r.plots.first().and_then(|p| p.parent()) {
                println!(
                    "\nReplay plots in {}: replay_tcp.png (x, y, z; demonstration black, executed blue), replay_error.png (mm), replay_joint_velocity.png (|v| / limit).",
                    dir.display()
                );
            }
        }
        if let Some(p) = &policy {
            super::demo_policy::print_stage(p);
        }
        println!(
            "\nAll files are in {} ({} episodes of {:.1} s at {} px wide, chosen so the demo runs well under a minute on 2 cores; {:.1} s of wall time in all).",
            out.display(),
            args.episodes,
            args.episode_seconds,
            args.record_width,
            wall.elapsed().as_secs_f64()
        );
        println!(
            "\nNext: fastumi inspect <file>, fastumi check {} --plot plots",
            out.display()
        );
    }
    Ok(code)
}
