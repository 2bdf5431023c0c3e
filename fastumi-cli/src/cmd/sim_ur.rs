//! `fastumi sim ur`: the UR controller simulator of `fastumi-ur`.

use std::process::ExitCode;

use fastumi_ur::sim::{UrSimConfig, UrSimulator};
use serde::Serialize;

use super::serve::ServeArgs;
use crate::output::{CmdResult, print_json};

/// Arguments of `fastumi sim ur`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    serve: ServeArgs,
}

#[derive(Debug, Serialize)]
struct Listening {
    rtde: String,
    secondary: String,
    realtime: String,
    dashboard: String,
}

#[derive(Debug, Serialize)]
struct Final {
    set_points: usize,
    stops: usize,
    limit_violations: usize,
    bad_packets: usize,
    foreign_programs: usize,
}

/// Starts the simulator and serves until Ctrl-C or `--seconds`.
pub fn run(args: Args) -> CmdResult {
    args.serve.validate()?;
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async {
        let config = UrSimConfig {
            host: args.serve.host.clone(),
            port_offset: Some(args.serve.port_offset),
            ..Default::default()
        };
        let sim = UrSimulator::start(config).await?;
        let a = sim.addrs();
        let l = Listening {
            rtde: a.rtde.to_string(),
            secondary: a.secondary.to_string(),
            realtime: a.realtime.to_string(),
            dashboard: a.dashboard.to_string(),
        };
        args.serve
            .announce_and_wait(
                "UR simulator",
                &l,
                &[
                    ("RTDE", l.rtde.clone()),
                    ("secondary (script)", l.secondary.clone()),
                    ("real-time (script)", l.realtime.clone()),
                    ("Dashboard", l.dashboard.clone()),
                ],
            )
            .await?;
        let st = sim.status().await;
        let fin = Final {
            set_points: sim.setpoints().await.len(),
            stops: st.stops,
            limit_violations: st.limit_violations,
            bad_packets: st.bad_packets,
            foreign_programs: st.foreign_programs,
        };
        if args.serve.json {
            print_json(&fin)?;
        } else {
            println!(
                "served {} set-points; {} stops, {} limit violations, {} bad packets",
                fin.set_points, fin.stops, fin.limit_violations, fin.bad_packets
            );
        }
        sim.shutdown();
        Ok::<_, Box<dyn std::error::Error + Send + Sync>>(ExitCode::SUCCESS)
    })
}
