#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

#[cfg(feature = "sim")]
pub mod bench;
mod client;
pub mod config;
pub mod error;
#[cfg(feature = "sim")]
pub mod kinematics;
pub mod net;
pub mod protocol;
pub mod script;
#[cfg(feature = "sim")]
pub mod sim;
pub mod status;
pub mod variables;

pub use client::{StreamWatchdog, UrArm, UrState};
pub use config::UrConfig;
pub use error::UrError;
