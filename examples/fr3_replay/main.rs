//! Replay an episode on a Franka Research 3 through the SDK's execution loop.
//!
//! Hardware: an FR3 with FCI activated in Desk, its control box's LAN port wired to this
//! machine (Franka's docs use 172.16.0.2 for the robot), a `PREEMPT_RT` kernel (real time is
//! enforced on hardware; see docs/backends-franka.md), room to move a few centimetres around
//! the start pose (TCP 0.45 m ahead of the base, 0.30 m up, pointing down), and the Franka
//! Hand on the flange (`--gripper sim` replays without driving it). Without `--host` the arm
//! and the Hand are franka-sim on loopback (PyPI `franka-sim` in the venv named by
//! `FASTUMI_FRANKA_PYTHON`), paced by the simulator's own time.
//!
//! Run: `FASTUMI_FRANKA_PYTHON=/path/to/venv/bin/python cargo run -p fastumi-examples --bin fr3_replay`
//! (hardware: add `--host 172.16.0.2`).
//!
//! Options: `--episode FILE` replays FR3 joint CSV (as `fastumi ik` writes it, at
//! `--rate-hz`, 30 by default) or JSON (`{"dt_s", "joints", "gripper_width_m"}`); without it
//! a 5 cm square at the start pose is converted by IK here, `--seconds` long (4 by default).
//! `--json` prints the report.

use fastumi_examples::fr3::{Fr3Args, replay};
use fastumi_examples::{print_outcome, run_main};

fn main() -> std::process::ExitCode {
    let args = match Fr3Args::parse(std::env::args().skip(1)) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    run_main(async move {
        let outcome = replay(&args).await?;
        print_outcome(&outcome, args.json)
    })
}
