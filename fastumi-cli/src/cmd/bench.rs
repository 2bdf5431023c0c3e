//! `fastumi bench ik`: the IK benchmark (continuous trajectories and cold starts);
//! `fastumi bench xarm`, `fastumi bench ur` and `fastumi bench t265` (in `bench_xarm.rs`,
//! `bench_ur.rs`, `bench_t265.rs`).

use std::process::ExitCode;

use fastumi_sdk::kinematics::bench::{IkBenchConfig, IkBenchReport, run_ik_bench};
use fastumi_sdk::kinematics::robots;

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(Debug, clap::Subcommand)]
enum What {
    /// Inverse kinematics: continuous demo-like trajectories and random cold starts.
    Ik(IkArgs),
    /// The xArm client against the xArm simulator on loopback.
    Xarm(super::bench_xarm::Args),
    /// The UR client against the UR simulator on loopback.
    Ur(super::bench_ur::Args),
    /// The T265 backend on librealsense: bag decode throughput and poses lost at 200 Hz.
    T265(super::bench_t265::Args),
    /// The RoboBaton MINI client: decode throughput, latency and lost poses against its
    /// simulator on loopback.
    Mini(super::bench_mini::Args),
    /// V4L2 camera: conversion per frame and frames delivered from a recorded stream.
    Camera(super::bench_camera::Args),
    /// The Franka backend's 1 kHz stream against franka-sim on loopback.
    Franka(super::bench_franka::Args),
    /// Record -> check -> convert -> replay for an hour on the simulated rig at real time,
    /// sampling memory, open files and threads every minute.
    Soak(super::soak::Args),
    /// Learned policies: ONNX inference, policy-server round trip, loop cycle under load.
    Policy(super::bench_policy::Args),
}

#[derive(Debug, clap::Args)]
struct IkArgs {
    /// Arms to run (comma-separated); default: xarm6, ur5e and franka_fr3.
    #[arg(long, value_delimiter = ',', default_value = "xarm6,ur5e,franka_fr3")]
    robot: Vec<String>,
    /// Continuous trajectories per arm.
    #[arg(long, default_value_t = 20)]
    trajectories: usize,
    /// Frames per trajectory.
    #[arg(long, default_value_t = 180)]
    frames: usize,
    /// Random cold-start poses per arm.
    #[arg(long, default_value_t = 2000)]
    cold: usize,
    /// Generator seed.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// Runs the chosen benchmark.
pub fn run(args: Args) -> CmdResult {
    match args.what {
        What::Ik(a) => run_ik(a),
        What::Xarm(a) => super::bench_xarm::run(a),
        What::Ur(a) => super::bench_ur::run(a),
        What::T265(a) => super::bench_t265::run(a),
        What::Mini(a) => super::bench_mini::run(a),
        What::Camera(a) => super::bench_camera::run(a),
        What::Franka(a) => super::bench_franka::run(a),
        What::Soak(a) => super::soak::run(a),
        What::Policy(a) => super::bench_policy::run(a),
    }
}

fn run_ik(a: IkArgs) -> CmdResult {
    let cfg = IkBenchConfig {
        trajectories: a.trajectories,
        frames_per_trajectory: a.frames,
        cold_poses: a.cold,
        seed: a.seed,
        ..IkBenchConfig::default()
    };
    let mut reports: Vec<IkBenchReport> = Vec::new();
    for name in &a.robot {
        reports.push(run_ik_bench(&robots::by_name(name)?, &cfg)?);
    }
    if a.json {
        print_json(&reports)?;
    } else {
        let rows: Vec<Vec<String>> = reports
            .iter()
            .map(|r| {
                vec![
                    r.robot.clone(),
                    format!("{:.3}", r.fk.median_us),
                    format!("{}/{}", r.continuous.solved, r.continuous.poses),
                    format!("{:.1}", r.continuous.timing.median_us),
                    format!("{:.1}", r.continuous.timing.p99_us),
                    format!("{:.0}x", r.continuous_median_over_fk),
                    format!(
                        "{}/{} ({:.2}%)",
                        r.cold.solved, r.cold.poses, r.cold.solved_percent
                    ),
                    format!("{:.1}", r.cold.timing.median_us),
                    format!("{:.1}", r.cold.timing.p99_us),
                    r.cold.with_restarts.to_string(),
                ]
            })
            .collect();
        print_table(
            &[
                "robot",
                "fk med us",
                "cont solved",
                "cont med us",
                "cont p99 us",
                "vs fk",
                "cold solved",
                "cold med us",
                "cold p99 us",
                "cold restarted",
            ],
            &rows,
        );
        println!(
            "solved = within 0.1 mm and 0.01 rad and within the joint limits; times are medians and p99 of single calls"
        );
        if let Some(x) = reports.iter().find(|r| r.robot == "xarm6") {
            println!(
                "xarm6 targets (continuous 100%, median <= 50 us, p99 <= 500 us; cold >= 99.5%): {}",
                if x.targets_met { "met" } else { "NOT met" }
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
