#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod client;
pub mod config;
pub mod control;
pub mod error;
pub mod health;
pub mod protocol;
pub mod status;

#[cfg(feature = "sim")]
pub mod bench;
#[cfg(feature = "sim")]
pub mod sim;

pub use client::{BatonMini, MiniStats};
pub use config::{MiniConfig, PoseSource};
pub use control::MiniVersion;
pub use error::{BACKEND, MiniError};
pub use status::SystemStatus;
