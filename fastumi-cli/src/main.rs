//! The `fastumi` command. Every subcommand is a thin layer over a library call of
//! `fastumi-sdk` (or a backend crate), so what it does, tests and integrators can do too.

mod camera_control;
mod cmd;
mod output;
mod registry;
mod rig_devices;
mod run_devices;

use std::process::ExitCode;

use clap::{ArgAction, Parser, Subcommand};

/// FastUMI SDK: record demonstrations with a handheld gripper, check and convert them into
/// training data, and run policies on arms and grippers. Runs on simulated devices unless a
/// rig file names real ones.
#[derive(Debug, Parser)]
#[command(name = "fastumi", version, propagate_version = true)]
struct Cli {
    /// More log output (-v info, -vv debug, -vvv trace); RUST_LOG overrides.
    #[arg(short, long, action = ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the simulated rig for a few seconds and show what each device delivered.
    Demo(cmd::demo::Args),
    /// List the device backends compiled into this build.
    Devices(cmd::devices::Args),
    /// Run a protocol simulator of a real controller on loopback (`fastumi sim xarm`).
    Sim(cmd::sim::Args),
    /// Inverse kinematics of every pose of a CSV, seeded row to row.
    Ik(cmd::ik::Args),
    /// Forward kinematics of every joint vector of a CSV.
    Fk(cmd::fk::Args),
    /// Benchmarks (`fastumi bench ik`, `fastumi bench xarm`, `fastumi bench ur`, `fastumi bench t265`).
    Bench(cmd::bench::Args),
    /// Convert episodes to TCP, relative TCP or joint trajectories for training.
    Convert(cmd::convert::Args),
    /// Export episodes for training and viewing (`export zarr`: UMI replay buffer; `export
    /// lerobot`: LeRobot v3.0 dataset; `export mcap`: MCAP for Foxglove).
    Export(cmd::export::Args),
    /// Record synchronized episodes into FastUMI HDF5 files.
    Record(cmd::record::Args),
    /// Write the episodes an interrupted `record` left spooled; recover cut-off ones.
    Recover(cmd::recover::Args),
    /// Quality report of episode files (non-zero exit when one fails).
    Check(cmd::check::Args),
    /// Layout, shapes, dtypes, duration, rates and attributes of an episode file.
    Inspect(cmd::inspect::Args),
    /// Gripper width per frame from the fingertip markers, stored into each episode.
    Width(cmd::width::Args),
    /// Calibrate d_min/d_max of the width mapping from an open/close recording.
    CalibrateWidth(cmd::calibrate_width::Args),
    /// Execute a recorded episode on the simulated arm and report tracking and limits.
    Replay(cmd::replay::Args),
    /// Control a GoPro over USB (Open GoPro HTTP): status, settings, shutter, webcam.
    Gopro(cmd::gopro::Args),
    /// Measure the camera's latency relative to the tracker by waving at a marker.
    CalibrateLatency(cmd::calibrate_latency::Args),
    /// V4L2 byte streams: write one from the simulated camera, record one from a card.
    V4l2(cmd::v4l2::Args),
    /// Run a learned policy (openpi server or ONNX model) on the arm through the execution loop.
    Run(cmd::run::Args),
}

fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        2 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
}

/// Restores the default SIGPIPE action, so `fastumi ... --json | head` ends quietly when the
/// reader goes away, as other command-line tools do, instead of panicking in `println!`
/// (Rust ignores SIGPIPE by default).
#[cfg(unix)]
#[allow(unsafe_code)]
fn reset_sigpipe() {
    // SAFETY: called first thing in main, before any thread exists; setting a signal's
    // disposition to its default is async-signal-safe and touches no Rust state.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(unix))]
fn reset_sigpipe() {}

fn main() -> ExitCode {
    reset_sigpipe();
    let cli = Cli::parse();
    init_logging(cli.verbose);
    let result = match cli.command {
        Command::Demo(args) => cmd::demo::run(args),
        Command::Devices(args) => cmd::devices::run(args),
        Command::Sim(args) => cmd::sim::run(args),
        Command::Ik(args) => cmd::ik::run(args),
        Command::Fk(args) => cmd::fk::run(args),
        Command::Bench(args) => cmd::bench::run(args),
        Command::Recover(args) => cmd::recover::run(args),
        Command::Record(args) => cmd::record::run(args),
        Command::Check(args) => cmd::check::run(args),
        Command::Inspect(args) => cmd::inspect::run(args),
        Command::Width(args) => cmd::width::run(args),
        Command::CalibrateWidth(args) => cmd::calibrate_width::run(args),
        Command::Convert(args) => cmd::convert::run(args),
        Command::Export(args) => cmd::export::run(args),
        Command::Replay(args) => cmd::replay::run(args),
        Command::Gopro(args) => cmd::gopro::run(args),
        Command::CalibrateLatency(args) => cmd::calibrate_latency::run(args),
        Command::V4l2(args) => cmd::v4l2::run(args),
        Command::Run(args) => cmd::run::run(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            output::print_error(&*e);
            ExitCode::FAILURE
        }
    }
}
