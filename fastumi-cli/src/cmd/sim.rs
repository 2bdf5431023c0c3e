//! `fastumi sim <controller>`: run a protocol simulator of a real controller on loopback.

use std::time::Duration;

use serde::Serialize;

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi sim`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    target: Target,
}

#[derive(Debug, clap::Subcommand)]
enum Target {
    /// A UFactory xArm controller (ports 502, 30001-30003).
    Xarm(super::sim_xarm::Args),
    /// A Robotiq 2F-85/2F-140 as Modbus RTU over TCP (UR tool forwarder) or the URCap socket.
    Robotiq(super::sim_robotiq::Args),
    /// A Universal Robots e-Series controller: RTDE (30004), script ports (30002/30003),
    /// Dashboard (29999).
    Ur(super::sim_ur::Args),
    /// A RoboBaton MINI tracker: HTTP control and stream (8000), fast odometry (9994),
    /// heartbeat (6789).
    Mini(super::sim_mini::Args),
    /// A GoPro's Open GoPro HTTP API (8080).
    Gopro(super::sim_gopro::Args),
}

/// Runs the chosen simulator until Ctrl-C (or `--seconds` where a simulator offers it).
pub fn run(args: Args) -> CmdResult {
    match args.target {
        Target::Xarm(a) => super::sim_xarm::run(a),
        Target::Robotiq(a) => super::sim_robotiq::run(a),
        Target::Ur(a) => super::sim_ur::run(a),
        Target::Mini(a) => super::sim_mini::run(a),
        Target::Gopro(a) => super::sim_gopro::run(a),
    }
}

/// Options the arm-controller simulators share.
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Added to every standard port, to run beside another simulator or a controller's
    /// tunnel (ports below 1024, such as the xArm's 502, need root without it).
    #[arg(long, default_value_t = 0)]
    pub port_offset: u16,
    /// Stop after this many seconds instead of waiting for Ctrl-C.
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Print the addresses (and the final status) as JSON.
    #[arg(long)]
    pub json: bool,
}

impl ServeArgs {
    /// Checks `--seconds`.
    pub fn validate(&self) -> Result<(), String> {
        match self.seconds {
            Some(s) if !(s.is_finite() && s > 0.0) => {
                Err(format!("--seconds must be > 0, got {s}"))
            }
            _ => Ok(()),
        }
    }

    /// Prints where `name` listens (`sockets`: what, address; `--json`: `listening`), then
    /// waits for Ctrl-C or `--seconds`.
    pub async fn announce_and_wait<T: Serialize>(
        &self,
        name: &str,
        listening: &T,
        sockets: &[(&str, String)],
    ) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        if self.json {
            print_json(listening)?;
        } else {
            let rows: Vec<Vec<String>> = sockets
                .iter()
                .map(|(what, addr)| vec![what.to_string(), addr.clone()])
                .collect();
            print_table(&["socket", "address"], &rows);
            eprintln!("{name} running; Ctrl-C stops it");
        }
        match self.seconds {
            Some(s) => tokio::time::sleep(Duration::from_secs_f64(s)).await,
            None => tokio::signal::ctrl_c().await?,
        }
        Ok(())
    }
}
