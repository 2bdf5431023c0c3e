#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

// The vocabulary lives in the small core crate that backends build on; the SDK re-exports it
// under the same paths, so `fastumi_sdk::device::Arm` and `fastumi_core::device::Arm` are one
// trait.
pub use fastumi_core::{clock, device, error, geometry, pacing, testing};

pub mod aruco;
pub mod atomic;
pub mod collect;
pub mod config;
pub mod convert;
pub mod episode;
pub mod execution;
pub mod frames;
pub mod kinematics;
pub mod latency;
pub mod plot_text;
pub mod quality;
pub mod sim;
pub mod survey;
pub mod umi_zarr;

pub use clock::{Clock, MonotonicClock, SimClock, Timestamp, sim_runtime};
pub use config::{DeviceSection, RigConfig};
pub use device::{
    Arm, ArmModel, Camera, CompensationProfile, Confidence, DeviceInfo, Frame, Gripper,
    GripperCommand, GripperProfile, JointLimits, JointState, PixelFormat, PoseSample, PoseTracker,
    Stamped,
};
pub use error::{Error, ErrorKind, Result};
pub use geometry::Pose;

/// Mocks of the device traits, for tests of code generic over them.
#[cfg(any(test, feature = "mock"))]
pub mod mock {
    pub use fastumi_core::mock::*;
}

/// The names most programs need.
pub mod prelude {
    pub use crate::clock::{Clock, MonotonicClock, SimClock, Timestamp};
    pub use crate::device::{
        Arm, Camera, Confidence, Frame, Gripper, GripperCommand, PixelFormat, PoseSample,
        PoseTracker, Stamped,
    };
    pub use crate::error::{Error, ErrorKind, Result};
    pub use crate::geometry::Pose;
}
