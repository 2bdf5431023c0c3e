#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

#[cfg(feature = "sim")]
pub mod bench;
mod client;
pub mod codes;
pub mod config;
pub mod connection;
pub mod error;
pub mod model;
pub mod protocol;
mod report;
#[cfg(feature = "sim")]
pub mod sim;
pub mod tool_bus;

pub use client::{ReportWatchdog, XArm};
pub use config::{ReportPort, XArmConfig, XArmModelKind};
pub use connection::{SharedConnection, TOOL_RS485_HOST_ID, XArmConnection};
pub use error::XArmError;
pub use tool_bus::XArmToolBus;
