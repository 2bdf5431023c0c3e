//! The device traits and the data they deliver.
//!
//! Four small traits, one per capability: [`PoseTracker`], [`Camera`], [`Arm`], [`Gripper`].
//! Each is async, takes `&mut self` (a device is a stateful thing with one owner), returns a
//! [`Result`](crate::Result) from every method, and has an explicit lifecycle. A command to
//! a device that is not in the right state fails with
//! [`ErrorKind::NotEnabled`](crate::ErrorKind::NotEnabled); it is never a silent no-op.
//!
//! Loops own the cycle and the clock; devices only do I/O.

mod arm;
mod boxed;
mod camera;
mod gripper;
mod gripper_profiles;
mod rtu;
mod section;
mod tracker;

pub use arm::{Arm, ArmModel, JointLimits, JointState};
pub use camera::{Camera, Frame, PixelFormat};
pub use gripper::{CompensationProfile, Gripper, GripperCommand, GripperProfile};
pub use gripper_profiles::{GripperProfileFile, PROFILE_FIELDS, Provenance, ValueStatus};
pub use rtu::{RtuSlave, RtuTunnel};
pub use section::DeviceSection;
pub use tracker::{Confidence, PoseSample, PoseTracker};

#[cfg(any(test, feature = "mock"))]
pub use arm::MockArm;
#[cfg(any(test, feature = "mock"))]
pub use camera::MockCamera;
#[cfg(any(test, feature = "mock"))]
pub use gripper::MockGripper;
#[cfg(any(test, feature = "mock"))]
pub use tracker::MockPoseTracker;

use serde::{Deserialize, Serialize};

use crate::clock::Timestamp;

/// What a device says about itself; stored with every episode.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DeviceInfo {
    /// The backend that drives it, e.g. `sim`, `xarm`, `t265`.
    pub backend: String,
    /// Vendor name.
    pub vendor: String,
    /// Model name.
    pub model: String,
    /// Serial number, when the device reports one.
    pub serial: Option<String>,
    /// Firmware or controller version, when known.
    pub firmware: Option<String>,
}

/// A value with the time it was received on the host's unified clock and, when the device
/// has a clock of its own, the device's timestamp (seconds on the device's time line).
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped<T> {
    /// Host time at receipt, on the rig's [`Clock`](crate::Clock).
    pub host: Timestamp,
    /// The device's own timestamp in seconds, if it gives one.
    pub device_s: Option<f64>,
    /// The value.
    pub value: T,
}

impl<T> Stamped<T> {
    /// A value stamped with host time only.
    pub fn new(host: Timestamp, value: T) -> Self {
        Stamped {
            host,
            device_s: None,
            value,
        }
    }

    /// Adds the device's own timestamp.
    pub fn with_device_time(mut self, device_s: f64) -> Self {
        self.device_s = Some(device_s);
        self
    }
}
