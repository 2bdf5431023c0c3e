#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod config;
pub mod error;
mod hand;

pub use config::FrankaHandConfig;
pub use error::FrankaHandError;
pub use hand::{FrankaHand, HandState};
