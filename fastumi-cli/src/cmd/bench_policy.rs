//! `fastumi bench policy`: local inference latency (an ACT-ResNet18-sized model and a small
//! MLP, generated at run time), the round trip to a loopback openpi server against a bare
//! websocket echo in the same run, and the control loop's cycle time while the big model
//! infers beside it (library: `fastumi_policy::bench`).

use std::process::ExitCode;

use fastumi_policy::bench::{PolicyBenchConfig, run_policy_bench};

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi bench policy`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Inferences of the ACT-sized model.
    #[arg(long, default_value_t = 10)]
    act_runs: usize,
    /// Inferences of the MLP.
    #[arg(long, default_value_t = 200)]
    mlp_runs: usize,
    /// Round trips to each loopback server.
    #[arg(long, default_value_t = 200)]
    round_trips: usize,
    /// Seconds of the control loop per configuration (0 skips it).
    #[arg(long, default_value_t = 5.0)]
    loop_seconds: f64,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
}

/// Runs the benchmark and prints it.
pub fn run(a: Args) -> CmdResult {
    let cfg = PolicyBenchConfig {
        act_runs: a.act_runs.max(1),
        mlp_runs: a.mlp_runs.max(1),
        round_trips: a.round_trips.max(1),
        loop_seconds: a.loop_seconds.max(0.0),
    };
    let r = run_policy_bench(&cfg)?;
    if a.json {
        print_json(&r)?;
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "ACT-sized model: {:.1} M parameters, loaded and optimized in {:.0} ms\n",
        r.act_parameters as f64 / 1e6,
        r.act_load_ms
    );
    let rows: Vec<Vec<String>> = r
        .inference
        .iter()
        .chain(&r.round_trip)
        .map(|c| {
            vec![
                c.name.clone(),
                c.runs.to_string(),
                format!("{:.3}", c.ms.p50),
                format!("{:.3}", c.ms.p99),
                format!("{:.3}", c.ms.max),
            ]
        })
        .collect();
    print_table(&["case", "runs", "median ms", "p99 ms", "max ms"], &rows);
    println!(
        "\nopenpi round trip / bare websocket with the same bytes each way (medians, same run): {:.2}x\n",
        r.round_trip_ratio
    );
    if !r.control_loop.is_empty() {
        let rows: Vec<Vec<String>> = r
            .control_loop
            .iter()
            .map(|c| {
                vec![
                    c.name.clone(),
                    c.cycles.to_string(),
                    format!("{:.1}", c.compute_us.p50),
                    format!("{:.1}", c.compute_us.p99),
                    format!("{:.1}", c.compute_us.max),
                    c.late_cycles.to_string(),
                    format!("{:.2}", c.max_lateness_ms),
                    c.heavy_inferences.to_string(),
                    c.chunks.to_string(),
                    c.chunk_entries.to_string(),
                    c.rejections.to_string(),
                    c.fault.clone().unwrap_or_else(|| "-".into()),
                ]
            })
            .collect();
        print_table(
            &[
                "control loop (xArm 6, 4 ms, real time)",
                "cycles",
                "compute p50 us",
                "p99 us",
                "max us",
                "late",
                "max late ms",
                "heavy inferences",
                "chunks",
                "blended in",
                "refused",
                "fault",
            ],
            &rows,
        );
        for (c, how) in r
            .control_loop
            .iter()
            .skip(1)
            .zip(["sleeping between cycles", "spinning between cycles"])
        {
            println!(
                "\ntarget: cycle compute p99 <= 100 us while the ACT-sized model infers, {how}: {} ({:.1} us)",
                if c.compute_us.p99 <= 100.0 {
                    "met"
                } else {
                    "NOT met"
                },
                c.compute_us.p99
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
