#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod config;
pub mod error;
pub mod gripper;
pub mod profile;
pub mod registers;
#[cfg(feature = "sim")]
pub mod sim;
pub mod urcap;

pub use config::{RobotiqConfig, Transport};
pub use error::RobotiqError;
pub use gripper::{MoveOutcome, RobotiqGripper, needs_reactivation};
pub use profile::{EncoderRange, resolve_profile, robotiq_2f85, robotiq_2f140};
#[cfg(feature = "sim")]
pub use sim::{RobotiqSim, RobotiqSimSettings};
