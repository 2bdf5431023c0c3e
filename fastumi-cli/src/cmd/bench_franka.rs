//! `fastumi bench franka`: the Franka backend's 1 kHz exchange against franka-sim, with the
//! idle simulator (a bare read loop) as the baseline in the same run.

use std::process::ExitCode;

use fastumi_franka::bench::{Phase, run as bench};

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi bench franka`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Robot time per phase (s).
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
}

fn row(name: &str, p: &Phase) -> Vec<String> {
    let opt = |s: Option<fastumi_franka::bench::Spread>| {
        s.map(|s| format!("{:.1} / {:.1} / {:.1}", s.p50, s.p99, s.max))
            .unwrap_or_else(|| "-".into())
    };
    vec![
        name.into(),
        format!("{:.2} / {:.2}", p.robot_s, p.wall_s),
        format!("{} ({:.2} per 1000)", p.lost_states, p.lost_per_1000),
        format!(
            "{:.2} / {:.2} / {:.1}",
            p.state_gap_ms.p50, p.state_gap_ms.p99, p.state_gap_ms.max
        ),
        opt(p.cycle_compute_us),
        opt(p.servo_call_us),
        p.command_success_rate
            .map(|r| format!("{r:.4}"))
            .unwrap_or_else(|| "-".into()),
        format!("{} / {}", p.underruns, p.setpoints_skipped),
    ]
}

/// Starts franka-sim (`FASTUMI_FRANKA_PYTHON`), runs both phases and prints the figures.
pub fn run(args: Args) -> CmdResult {
    let python = fastumi_franka::sim::python()?;
    let report = bench(
        python,
        fastumi_sdk::kinematics::robots::franka_fr3(),
        args.seconds,
    )?;
    if args.json {
        print_json(&report)?;
        return Ok(ExitCode::SUCCESS);
    }
    print_table(
        &[
            "phase",
            "robot s / wall s",
            "lost states",
            "state gap ms p50/p99/max",
            "cycle compute us p50/p99/max",
            "servo_joints us p50/p99/max",
            "command success rate",
            "underruns / skipped",
        ],
        &[
            row(
                "idle simulator, bare read loop (baseline)",
                &report.baseline,
            ),
            row("FrankaArm streaming at 1 kHz", &report.streaming),
        ],
    );
    println!(
        "simulator real-time factor while streaming: {:.2}; lost states streaming / baseline: {} / {}",
        report.real_time_factor, report.streaming.lost_states, report.baseline.lost_states
    );
    Ok(ExitCode::SUCCESS)
}
