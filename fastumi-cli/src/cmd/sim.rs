//! `fastumi sim <controller>`: run a protocol simulator of a real controller on loopback.

use crate::output::CmdResult;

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
