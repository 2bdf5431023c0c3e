#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod aruco;
pub mod atomic;
pub mod clock;
pub mod collect;
pub mod config;
pub mod convert;
pub mod device;
pub mod episode;
pub mod error;
pub mod execution;
pub mod frames;
pub mod geometry;
pub mod kinematics;
pub mod pacing;
pub mod plot_text;
pub mod quality;
pub mod sim;
pub mod survey;
pub mod testing;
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
    pub use crate::device::{MockArm, MockCamera, MockGripper, MockPoseTracker};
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
