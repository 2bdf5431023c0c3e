//! `fastumi replay`: executes a recorded episode on the simulated arm and reports how well
//! it went (library: `fastumi_sdk::execution::{replay_episode, plot::plot_replay}`).

use std::path::PathBuf;
use std::process::ExitCode;

use fastumi_sdk::GripperProfile;
use fastumi_sdk::convert::frames_from_rig_file;
use fastumi_sdk::execution::{
    EpisodeReplayOptions, ReplayReport, plot::plot_replay, replay_episode,
};
use fastumi_sdk::kinematics::robots;
use serde::Serialize;

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The episode: a `fastumi convert --to tcp` or `--to joint` file, or a raw recording.
    episode: PathBuf,
    /// Arm model: xarm6, ur5e or fr3 (franka_fr3).
    #[arg(long, default_value = "xarm6")]
    robot: String,
    /// Rig file whose `[frames]` section puts a raw recording's tracker poses into the base
    /// frame (docs/frames.md); default: the simulated rig's mount for episodes from the
    /// simulated tracker, else the public FastUMI xArm 6 constants.
    #[arg(long)]
    rig: Option<PathBuf>,
    /// Gripper profile: a name of grippers/profiles (xarm-gripper, robotiq-2f85,
    /// robotiq-2f140, handheld-parallel) or a profile file.
    #[arg(long, default_value = "xarm-gripper")]
    gripper: String,
    /// Write PNG plots (TCP demo vs executed, tracking error, joint velocity) into DIR.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
    /// The arm that executes it: `sim` (the simulated twin, faster than real time) or
    /// `franka` (a Franka FR3 at `--address`, or franka-sim there; see replay_franka.rs).
    #[arg(long, default_value = "sim")]
    pub(crate) arm: String,
    /// The arm's address (`--arm franka`: the FCI address, `host[:port]`).
    #[arg(long)]
    pub(crate) address: Option<String>,
    /// Real-time scheduling for `--arm franka`: `enforce` (hardware) or `ignore` (franka-sim).
    #[arg(long, default_value = "enforce")]
    pub(crate) realtime: String,
    /// With `--arm franka`: drive the Franka Hand at this address (`host[:port]`) instead
    /// of the simulated gripper.
    #[arg(long)]
    pub(crate) hand_address: Option<String>,
}

#[derive(Serialize)]
struct Output<'a> {
    episode: &'a std::path::Path,
    report: &'a ReplayReport,
    plots: &'a [PathBuf],
}

/// The arm model of a `--robot` name (`fr3` is `franka_fr3`).
pub fn model_by_name(name: &str) -> fastumi_sdk::Result<fastumi_sdk::ArmModel> {
    robots::by_name(if name == "fr3" { "franka_fr3" } else { name })
}

/// Loads a gripper profile by name, or from a file when `name` is a path that exists.
pub fn profile_by_name(name: &str) -> fastumi_sdk::Result<GripperProfile> {
    let path = std::path::Path::new(name);
    if path.is_file() {
        GripperProfile::load(path)
    } else {
        GripperProfile::by_name(name)
    }
}

/// Prints the figures of a replay as tables.
pub fn print_report(report: &ReplayReport) {
    let e = &report.execution;
    let mut rows = vec![
        vec![
            "replay".to_string(),
            format!(
                "{} with {}, {:.2} s episode, {} cycles of {:.1} ms, {} faults{}",
                report.robot,
                report.gripper,
                report.episode_s,
                e.cycles,
                e.period_s * 1e3,
                usize::from(e.fault.is_some()),
                e.fault
                    .as_ref()
                    .map(|f| format!(" ({f})"))
                    .unwrap_or_default()
            ),
        ],
        vec![
            "tracking".into(),
            format!(
                "position median {:.2} mm, p99 {:.2} mm, max {:.2} mm (at {:.2} s); orientation median {:.3} deg, max {:.2} deg",
                report.tracking_mm.p50,
                report.tracking_mm.p99,
                report.tracking_mm.max,
                report.tracking_max_at_s,
                report.tracking_deg.p50,
                report.tracking_deg.max
            ),
        ],
        vec![
            "compensation".into(),
            format!("up to {:.2} mm along the TCP z", report.compensation_mm_max),
        ],
        vec![
            "compute".into(),
            format!(
                "per cycle p50 {:.1} us, p99 {:.1} us, max {:.1} us",
                e.compute_us.p50, e.compute_us.p99, e.compute_us.max
            ),
        ],
        vec![
            "peaks".into(),
            format!(
                "over all cycles, worst joint at {:.3} of its velocity, {:.3} of its acceleration, {:.3} of its jerk limit",
                e.peak_ratio[0], e.peak_ratio[1], e.peak_ratio[2]
            ),
        ],
        vec![
            "safety".into(),
            format!(
                "{} refused targets{}, {} actions skipped, {} late cycles",
                e.rejections.values().sum::<u64>(),
                if e.rejections.is_empty() {
                    String::new()
                } else {
                    format!(" {:?}", e.rejections)
                },
                e.actions_skipped,
                e.late_cycles
            ),
        ],
    ];
    if let Some(s) = &report.start {
        rows.push(vec![
            "start".into(),
            format!(
                "{} of {} start branches carry IK through the episode; chosen margin to limits {:.2} rad",
                s.feasible, s.candidates, s.min_margin_rad
            ),
        ]);
    }
    if let Some(a) = &report.approach {
        rows.push(vec![
            "approach".into(),
            format!(
                "{:.2} s ({} cycles), largest joint travel {:.2} rad, TCP {:.1} mm from the first pose before, {:.3} mm after (not in the tracking figures)",
                a.duration_s, a.cycles, a.max_joint_travel_rad, a.start_distance_mm, a.end_distance_mm
            ),
        ]);
    }
    print_table(&["", "figures"], &rows);
    println!();
    let (peaks, what) = if report.approach.is_some() {
        (
            &report.tracking_joints,
            "Peak joint rates while tracking (the approach left out):",
        )
    } else {
        (&report.joints, "Peak joint rates:")
    };
    println!("{what}\n");
    let rows: Vec<Vec<String>> = peaks
        .iter()
        .map(|j| {
            let cell =
                |p: [f64; 2]| format!("{:.2} / {:.2} ({:.0}%)", p[0], p[1], 100.0 * p[0] / p[1]);
            vec![
                j.joint.clone(),
                cell(j.velocity),
                cell(j.acceleration),
                cell(j.jerk),
            ]
        })
        .collect();
    print_table(
        &[
            "joint",
            "peak velocity / limit (rad/s)",
            "acceleration (rad/s^2)",
            "jerk (rad/s^3)",
        ],
        &rows,
    );
}

/// Replays the episode on the simulated arm (or, with `--arm franka`, on a Franka) and
/// prints the figures.
pub fn run(args: Args) -> CmdResult {
    match args.arm.as_str() {
        "sim" => {}
        "franka" => {
            return super::replay_franka::run(
                &args,
                &args.episode,
                &args.robot,
                &args.gripper,
                args.rig.as_deref(),
                args.json,
            );
        }
        other => {
            return Err(format!("--arm {other:?}: expected sim or franka").into());
        }
    }
    let model = model_by_name(&args.robot)?;
    let profile = profile_by_name(&args.gripper)?;
    let mut opts = EpisodeReplayOptions::new(model, profile);
    match &args.rig {
        Some(rig) => opts.frames = frames_from_rig_file(rig)?,
        None => {
            // Only raw recordings go through the frames; converted files are in the base
            // frame already.
            let (frames, why) =
                fastumi_sdk::convert::default_frames_for(std::slice::from_ref(&args.episode));
            opts.frames = frames;
            if !args.json {
                eprintln!("frames for raw recordings: {why}; pass --rig for your rig's [frames]");
            }
        }
    }
    let (report, series) = replay_episode(&args.episode, &opts)?;
    let plots = match &args.plot {
        Some(dir) => plot_replay(dir, &series)?,
        None => Vec::new(),
    };
    if args.json {
        print_json(&Output {
            episode: &args.episode,
            report: &report,
            plots: &plots,
        })?;
    } else {
        println!(
            "Replayed {} on the simulated {}:\n",
            args.episode.display(),
            report.robot
        );
        print_report(&report);
        for p in &plots {
            println!("plot: {}", p.display());
        }
    }
    Ok(if report.execution.fault.is_none() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
