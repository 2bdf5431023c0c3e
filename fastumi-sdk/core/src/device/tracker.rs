//! Pose trackers: the T265, the RoboBaton MINI, a motion-capture bridge, a simulator.

use async_trait::async_trait;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::{DeviceInfo, Stamped};
use crate::error::Result;
use crate::geometry::Pose;

/// Tracking confidence, as the T265 reports it (0 Failed .. 3 High). Trackers with a
/// different notion of quality map theirs onto these four levels.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, Default,
)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum Confidence {
    /// Tracking lost.
    Failed = 0,
    /// Poor: usually too little light or texture.
    Low = 1,
    /// Usable.
    Medium = 2,
    /// Good.
    #[default]
    High = 3,
}

impl Confidence {
    /// From the T265's integer level; anything above 3 is High, anything unknown Failed.
    pub fn from_level(level: u8) -> Self {
        match level {
            0 => Confidence::Failed,
            1 => Confidence::Low,
            2 => Confidence::Medium,
            _ => Confidence::High,
        }
    }

    /// The integer level (0..=3) stored in episode files.
    pub fn level(self) -> u8 {
        self as u8
    }
}

/// One tracker sample.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseSample {
    /// Pose of the tracker relative to where it started (its world frame is fixed at start).
    pub pose: Pose,
    /// Linear velocity in the tracker's world frame (m/s), where the device gives it.
    pub linear_velocity: Option<Vector3<f64>>,
    /// Angular velocity (rad/s), where the device gives it.
    pub angular_velocity: Option<Vector3<f64>>,
    /// How much the device trusts this pose.
    pub confidence: Confidence,
    /// Device-specific scalars worth keeping beside the pose (a T265's mapper confidence or
    /// acceleration, a relocalization flag), as `(name, value)`; empty for most devices.
    /// Names are snake_case with the unit in the name (`accel_x_mps2`).
    pub extra: Vec<(&'static str, f64)>,
}

impl PoseSample {
    /// The [`extra`](Self::extra) name for the samples a device lost just before this one
    /// (a gap in its frame numbers); the recorder sums it into the episode's
    /// `poses_lost_by_device`.
    pub const DROPPED_BEFORE: &'static str = "dropped_before";
    /// The [`extra`](Self::extra) name for relocalizations the device reported since the
    /// previous sample; the quality checks flag them.
    pub const RELOCALIZED: &'static str = "relocalized";
}

/// A device that streams its own pose.
///
/// # Implementing this trait
/// - `start` opens the stream; `next_sample` before `start` (or after `stop`) fails with
///   `ErrorKind::NotEnabled`.
/// - `next_sample` waits for the next sample and stamps it with the rig clock's time at
///   receipt (`Stamped::host`), keeping the device's own timestamp in `device_s`. It must not
///   buffer samples indefinitely: the collection loop reads it from its own task and counts
///   what it cannot keep.
/// - A device that stops delivering returns `ErrorKind::Timeout` (or `Connection` if the
///   link dropped) from `next_sample` rather than waiting forever.
/// - `reset` re-initializes tracking at the current pose (the paper's drift remedy); the
///   next samples are relative to that pose.
/// - Map vendor errors into [`crate::Error`] with the kind generic code should branch on.
#[cfg_attr(any(test, feature = "mock"), mockall::automock)]
#[async_trait]
pub trait PoseTracker: Send {
    /// What the device says about itself.
    fn info(&self) -> Result<DeviceInfo>;
    /// The rate the device streams at, in Hz.
    fn nominal_rate_hz(&self) -> Result<f64>;
    /// Opens the stream.
    async fn start(&mut self) -> Result<()>;
    /// Closes the stream.
    async fn stop(&mut self) -> Result<()>;
    /// The next sample.
    async fn next_sample(&mut self) -> Result<Stamped<PoseSample>>;
    /// Re-initializes tracking at the current pose.
    async fn reset(&mut self) -> Result<()>;
}
