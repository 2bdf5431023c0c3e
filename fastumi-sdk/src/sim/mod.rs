//! Simulated devices that behave like the real ones, deterministic for a given seed: the
//! embedded default, so every command and test runs without hardware.
//!
//! - [`SimTracker`]: a T265-like 200 Hz tracker with noise, drift and confidence drops.
//! - [`SimCamera`]: a 60 Hz fisheye camera whose frames show real `DICT_4X4_50` fingertip
//!   markers that open and close with the gripper.
//! - [`SimArm`]: a position-controlled arm that enforces its model's limits.
//! - [`SimGripper`]: a gripper whose width follows commands at a bounded speed.
//!
//! Tracker and camera watch the same [`Scenario`], a scripted pick-and-place, so what one
//! sees agrees with what the other measures, and tests can compare against ground truth.

mod arm;
mod camera;
mod frames;
mod gripper;
mod rng;
mod scenario;
mod tracker;

use std::sync::Arc;

use serde::{Deserialize, Serialize};

pub use arm::{SIM6_URDF, SimArm, SimArmConfig, SimArmFault, SimArmProbe, sim6_model};
pub use camera::{
    D_MAX_PX_1920, D_MIN_PX_1920, MarkerTruth, SimCamera, SimCameraConfig, WorldMarker,
};
pub use frames::{SIM_TRACKER_TO_GRIPPER_RPY_RAD, sim_rig_frames};
pub use gripper::{SimGripper, SimGripperProbe, handheld_profile};
pub use rng::SimRng;
pub use scenario::{Motion, Scenario, ScenarioConfig};
pub use tracker::{ConfidenceStretch, SimTracker, SimTrackerConfig};

use crate::clock::Clock;
use crate::device::GripperProfile;
use crate::error::{Error, Result};

/// Settings of a whole simulated rig.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimRigConfig {
    /// The demonstration both sensors observe.
    pub scenario: ScenarioConfig,
    /// The tracker.
    pub tracker: SimTrackerConfig,
    /// The camera.
    pub camera: SimCameraConfig,
    /// The arm.
    pub arm: SimArmConfig,
    /// The gripper's profile; default: the handheld parallel gripper.
    pub gripper: Option<GripperProfile>,
}

/// A complete simulated rig on one clock.
#[derive(Debug)]
pub struct SimRig<C> {
    /// The shared demonstration.
    pub scenario: Arc<Scenario>,
    /// The tracker.
    pub tracker: SimTracker<C>,
    /// The camera.
    pub camera: SimCamera<C>,
    /// The arm (the built-in `sim6` model).
    pub arm: SimArm<C>,
    /// The gripper.
    pub gripper: SimGripper<C>,
}

impl<C: Clock + Clone> SimRig<C> {
    /// Builds every simulated device from `config`, all on `clock`.
    pub fn new(config: &SimRigConfig, clock: C) -> Result<Self> {
        let mut scenario_cfg = config.scenario.clone();
        let profile = config.gripper.clone().unwrap_or_else(handheld_profile);
        if !(scenario_cfg.max_width_m > 0.0 && scenario_cfg.object_width_m >= 0.0) {
            return Err(Error::config(
                "sim scenario",
                "max_width_m must be > 0, object_width_m >= 0",
            ));
        }
        scenario_cfg.max_width_m = scenario_cfg.max_width_m.min(profile.max_width_m);
        let scenario = Arc::new(Scenario::new(scenario_cfg));
        Ok(SimRig {
            tracker: SimTracker::new(config.tracker.clone(), scenario.clone(), clock.clone())?,
            camera: SimCamera::new(config.camera.clone(), scenario.clone(), clock.clone())?,
            arm: SimArm::new(sim6_model(), config.arm.clone(), clock.clone())?,
            gripper: SimGripper::new(profile, clock)?,
            scenario,
        })
    }
}

#[cfg(test)]
mod tests;
