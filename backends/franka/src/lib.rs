#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod arm;
pub mod bench;
pub mod clock;
pub mod config;
pub mod error;
pub mod fake;
pub mod sim;
mod worker;

pub use arm::FrankaArm;
pub use clock::RobotClock;
pub use config::{Controller, FrankaConfig, Realtime};
pub use error::FrankaArmError;
/// The fraction of the model's velocity, acceleration and jerk limits an execution loop
/// should plan with on a Franka arm (its `limit_fraction`). The SDK's FR3 limits are
/// Franka's own, which the robot checks its commands against; planning right at them leaves
/// no room for the blend-in of the first set-point; the SDK's trajectory generator's first
/// step from rest has a finite-difference jerk of 7/6 of the jerk it plans with (measured on
/// franka-sim: 5250 rad/s^3 at 0.9 of 5000), which the robot would see; and the FR3 lowers its
/// velocity limit near the ends of each joint's range (a position-dependent bound the model
/// cannot carry). The 1 kHz thread refuses any set-point over the limits, so planning too
/// close to them ends a run with `OutOfLimit` instead of a reflex.
pub const RECOMMENDED_LIMIT_FRACTION: f64 = 0.8;

pub use worker::{COMMAND_LOG_CAP, FrankaState, StreamStats};
