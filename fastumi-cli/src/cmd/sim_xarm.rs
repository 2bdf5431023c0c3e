//! `fastumi sim xarm`: the xArm controller simulator of `fastumi-xarm`.

use std::path::PathBuf;
use std::process::ExitCode;

use fastumi_sdk::MonotonicClock;
use fastumi_xarm::XArmModelKind;
use fastumi_xarm::model::{DEFAULT_ACCEL_JERK, builtin_model, model_from_urdf};
use fastumi_xarm::sim::{SimPorts, XArmSimConfig, XArmSimulator};
use serde::Serialize;

use super::serve::ServeArgs;
use crate::output::CmdResult;

/// Arguments of `fastumi sim xarm`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    serve: ServeArgs,
    /// Which arm to pretend to be: xarm5, xarm6, xarm7, lite6.
    #[arg(long, default_value = "xarm6", value_parser = parse_kind)]
    model: XArmModelKind,
    /// A URDF for the simulated arm (joints, limits, geometry); default: the SDK's built-in
    /// model of `--model` (xarm6 ships).
    #[arg(long)]
    urdf: Option<PathBuf>,
    /// With `--urdf`: the link the chain ends at (the flange).
    #[arg(long, default_value = "flange")]
    tip: String,
}

fn parse_kind(s: &str) -> Result<XArmModelKind, String> {
    fastumi_xarm::XArmConfig::from_toml(&format!("model = \"{s}\""))
        .map(|c| c.model)
        .map_err(|_| format!("unknown model {s:?}: xarm5, xarm6, xarm7 or lite6"))
}

#[derive(Serialize)]
struct Listening {
    model: &'static str,
    command: String,
    report_normal: String,
    report_rich: String,
    report_real: String,
}

/// Starts the simulator and serves until Ctrl-C or `--seconds`.
pub fn run(args: Args) -> CmdResult {
    args.serve.validate()?;
    let model = match &args.urdf {
        Some(path) => model_from_urdf(args.model, path, &args.tip, DEFAULT_ACCEL_JERK)?,
        None => builtin_model(args.model)?,
    };
    let config = XArmSimConfig {
        host: args.serve.host.clone(),
        ports: SimPorts::vendor_offset(args.serve.port_offset)?,
        model: args.model,
        ..Default::default()
    };
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async {
        let sim = XArmSimulator::start(config, model, MonotonicClock::new()).await?;
        let a = sim.addrs();
        let l = Listening {
            model: args.model.name(),
            command: a.command.to_string(),
            report_normal: a.normal.to_string(),
            report_rich: a.rich.to_string(),
            report_real: a.real.to_string(),
        };
        let name = format!("xArm simulator ({})", l.model);
        args.serve
            .announce_and_wait(
                &name,
                &l,
                &[
                    ("commands", l.command.clone()),
                    ("report normal (5 Hz)", l.report_normal.clone()),
                    ("report rich (5 Hz)", l.report_rich.clone()),
                    ("report real-time (100 Hz)", l.report_real.clone()),
                ],
            )
            .await?;
        drop(sim);
        Ok::<_, Box<dyn std::error::Error + Send + Sync>>(ExitCode::SUCCESS)
    })
}
