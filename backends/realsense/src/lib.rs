#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod config;
pub mod decode;
pub mod discovery;
pub mod error;
pub mod ffi;
#[cfg(feature = "fixtures")]
pub mod fixtures;
mod tracker;

pub use config::T265Config;
pub use error::RealsenseError;
pub use ffi::{API_VERSION, Library};
pub use tracker::{POSE_RATE_HZ, T265Tracker, keys};
