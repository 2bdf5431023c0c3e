//! The internal source interface: where raw frames come from. A V4L2 device
//! ([`crate::device::DeviceSource`]) and a recorded stream ([`crate::stream::ReplaySource`])
//! both implement it, so everything above it (timestamps, sequence gaps, corrupt frames,
//! stalls, disconnects, conversion) is the same code whether or not a card is plugged in.

use std::time::Duration;

use crate::config::{CaptureFormat, YuvMatrix};
use crate::error::V4l2Error;
pub use crate::sys::Dequeued;

/// What a source delivers and where it comes from.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceInfo {
    /// Card name (`VIDIOC_QUERYCAP`), or the file for a replay.
    pub card: String,
    /// Driver name, or `replay`.
    pub driver: String,
    /// Bus info or file path.
    pub bus: String,
    /// The node's path or the file's.
    pub path: String,
    /// Pixel format of the raw frames.
    pub format: CaptureFormat,
    /// Frame width (px).
    pub width: u32,
    /// Frame height (px).
    pub height: u32,
    /// Frame rate (Hz).
    pub fps: f64,
    /// YUYV colour matrix the source reports (never `Auto`).
    pub yuv: YuvMatrix,
}

/// A source of raw frames. Implementations do I/O only; the camera above stamps, counts,
/// converts and hands out frames.
///
/// # Implementing this trait
/// - `next` waits at most `wait` and returns `Ok(None)` when nothing came: the caller
///   adds up the waits and decides when the stream has stalled.
/// - The frame's `timestamp` and `dequeued_at` are on one clock of the source's choosing
///   (`CLOCK_MONOTONIC` for a device); only their difference, the frame's age when it was
///   handed over, is used. Keep the driver's `flags` so the camera can check the
///   timestamp's clock.
/// - A device that went away is [`V4l2Error::Disconnected`].
pub trait FrameSource: Send {
    /// What it delivers.
    fn info(&self) -> &SourceInfo;
    /// Starts streaming.
    fn start(&mut self) -> Result<(), V4l2Error>;
    /// The next raw frame, waiting at most `wait`.
    fn next(&mut self, wait: Duration) -> Result<Option<Dequeued>, V4l2Error>;
    /// Stops streaming.
    fn stop(&mut self) -> Result<(), V4l2Error>;
}
