#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod arm;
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
pub use worker::{COMMAND_LOG_CAP, FrankaState, StreamStats};
