//! `fastumi sim gopro`: the Open GoPro HTTP simulator of `fastumi-gopro`.

use std::process::ExitCode;
use std::time::Duration;

use fastumi_gopro::sim::{GoProFault, GoProSimConfig, GoProSimulator};
use serde::Serialize;

use super::serve::ServeArgs;
use crate::output::CmdResult;

/// Arguments of `fastumi sim gopro`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    serve: ServeArgs,
    /// A fault at a time: `AT_S:KIND[:ARG]` with kinds busy:S, no-answer:N, server-error:N
    /// (e.g. `2:busy:5`). Repeatable. Unsupported options get the camera's 403 anyway.
    #[arg(long = "fault", value_parser = parse_scheduled)]
    faults: Vec<(f64, GoProFault)>,
}

fn parse_scheduled(s: &str) -> Result<(f64, GoProFault), String> {
    let (at, spec) = s
        .split_once(':')
        .ok_or_else(|| format!("{s:?}: expected AT_S:KIND[:ARG], e.g. 2:busy:5"))?;
    let at: f64 = at
        .parse()
        .ok()
        .filter(|t: &f64| t.is_finite() && *t >= 0.0)
        .ok_or_else(|| format!("{s:?}: {at:?} is not a time in seconds"))?;
    Ok((at, GoProFault::parse(spec)?))
}

#[derive(Serialize)]
struct Listening {
    http: String,
}

/// Starts the simulator and serves until Ctrl-C or `--seconds`.
pub fn run(args: Args) -> CmdResult {
    args.serve.validate()?;
    let port = 8080u16
        .checked_add(args.serve.port_offset)
        .ok_or("--port-offset: 8080 + offset > 65535")?;
    let config = GoProSimConfig {
        host: args.serve.host.clone(),
        port,
        ..Default::default()
    };
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async {
        let sim = std::sync::Arc::new(GoProSimulator::start(config).await?);
        for (at, fault) in args.faults.clone() {
            let sim = sim.clone();
            tokio::spawn(async move {
                tokio::time::sleep(Duration::from_secs_f64(at)).await;
                eprintln!("injecting {fault:?} at {at} s");
                sim.inject(fault);
            });
        }
        let l = Listening {
            http: sim.addr().to_string(),
        };
        args.serve
            .announce_and_wait(
                "GoPro simulator",
                &l,
                &[("Open GoPro HTTP", l.http.clone())],
            )
            .await?;
        Ok::<_, Box<dyn std::error::Error + Send + Sync>>(ExitCode::SUCCESS)
    })
}
