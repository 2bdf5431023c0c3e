#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod camera;
pub mod config;
pub mod convert;
pub mod device;
pub mod error;
pub mod huffman;
pub mod source;
pub mod stream;
// The one module with `unsafe`: the raw V4L2 ioctls (see its docs).
#[allow(unsafe_code, missing_docs)]
pub mod sys;

/// The name rig files use: `backend = "v4l2"`.
pub const BACKEND: &str = "v4l2";

pub use camera::{CaptureStats, V4l2Camera};
pub use config::{CaptureFormat, ReplayEnd, V4l2Config, YuvMatrix};
pub use device::{ProbedDevice, probe};
pub use error::V4l2Error;
pub use source::{Dequeued, FrameSource, SourceInfo};
pub use stream::{Record, ReplaySource, StreamHeader, StreamReader, StreamWriter};

#[cfg(test)]
mod tests;
