//! The policy benchmark without the `fastumi` command (same library call as
//! `fastumi bench policy`): `cargo run --release -p fastumi-policy --example bench_policy`.
//! Prints the report as JSON.

use fastumi_policy::bench::{PolicyBenchConfig, run_policy_bench};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut cfg = PolicyBenchConfig::default();
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--quick") {
        cfg.act_runs = 5;
        cfg.mlp_runs = 100;
        cfg.round_trips = 100;
        cfg.loop_seconds = 3.0;
    }
    let r = run_policy_bench(&cfg)?;
    println!("{}", serde_json::to_string_pretty(&r)?);
    Ok(())
}
