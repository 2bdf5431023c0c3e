//! Opens a rig file's arm, gripper and camera for `fastumi run` by backend name: simulated
//! devices by default, the xArm (arm and its gripper on the arm's connection) and the V4L2
//! camera by name. An arm or gripper backend crate that can be driven by the execution loop
//! adds one arm to [`open_arm`] or [`open_gripper`] (parsing its own settings with
//! `DeviceSection::settings_as`); the registry (`registry.rs`) lists what exists.

use std::sync::Arc;

use fastumi_policy::SimDevices;
use fastumi_sdk::config::{DeviceSection, RigConfig};
use fastumi_sdk::sim::{SimArm, SimArmConfig, SimGripper, SimRigConfig};
use fastumi_sdk::{Arm, Gripper, MonotonicClock};

use crate::rig_devices::{BoxedCamera, SIM, open_rig_camera};

/// An arm chosen at run time.
pub type BoxedArm = Box<dyn Arm>;
/// A gripper chosen at run time.
pub type BoxedGripper = Box<dyn Gripper>;

/// The devices of a run.
pub struct RunDevices {
    /// The arm (not yet enabled; the loop enables it).
    pub arm: BoxedArm,
    /// The gripper.
    pub gripper: BoxedGripper,
    /// The camera, when the policy looks at images.
    pub camera: Option<BoxedCamera>,
    /// Backend names, for the report: arm, gripper, camera.
    pub backends: [String; 3],
}

/// The arm backends `fastumi run` drives.
pub const RUN_ARMS: &[&str] = &[SIM, XARM];
/// The gripper backends `fastumi run` drives.
pub const RUN_GRIPPERS: &[&str] = &[SIM, XARM_GRIPPER];

const XARM: &str = "xarm";
const XARM_GRIPPER: &str = "xarm-gripper";

/// What the arm backend opened, besides the arm: the xArm's connection, which its gripper
/// shares.
enum ArmExtra {
    None,
    XArm(fastumi_xarm::SharedConnection),
}

fn backend(section: Option<&DeviceSection>) -> &str {
    section.map_or(SIM, |s| s.backend.as_str())
}

/// Opens the rig's devices. Simulated ones come from `sim` (the arm at its start joints);
/// real ones from their `[*.settings]`. An xArm is connected here, so that its gripper can
/// use the arm's connection; the loop connects it again (a no-op on a live link) and
/// enables it.
pub async fn open_run_devices(
    rig: &RigConfig,
    sim_rig: &SimRigConfig,
    sim: &SimDevices,
    want_camera: bool,
    clock: &MonotonicClock,
) -> Result<RunDevices, String> {
    let (arm, extra) = open_arm(rig.arm.as_ref(), sim, clock).await?;
    let gripper = open_gripper(rig.gripper.as_ref(), sim, &extra, clock)?;
    let camera = if want_camera {
        Some(open_rig_camera(rig, sim_rig, clock)?)
    } else {
        None
    };
    Ok(RunDevices {
        arm,
        gripper,
        camera,
        backends: [
            backend(rig.arm.as_ref()).to_string(),
            backend(rig.gripper.as_ref()).to_string(),
            if want_camera {
                rig.camera.backend.clone()
            } else {
                "none".into()
            },
        ],
    })
}

async fn open_arm(
    section: Option<&DeviceSection>,
    sim: &SimDevices,
    clock: &MonotonicClock,
) -> Result<(BoxedArm, ArmExtra), String> {
    match backend(section) {
        SIM => {
            let cfg = SimArmConfig {
                initial_joints: Some(sim.start_joints.clone()),
                control_period_s: fastumi_sdk::kinematics::robots::control_period_s(
                    &sim.model.name,
                ),
                ..Default::default()
            };
            let arm =
                SimArm::new(sim.model.clone(), cfg, clock.clone()).map_err(|e| e.to_string())?;
            Ok((Box::new(arm), ArmExtra::None))
        }
        XARM => {
            let section = section.ok_or("no [arm] section")?;
            let cfg: fastumi_xarm::XArmConfig =
                section.settings_as("arm").map_err(|e| e.to_string())?;
            let mut arm =
                fastumi_xarm::XArm::from_config(cfg, clock.clone()).map_err(|e| e.to_string())?;
            arm.connect()
                .await
                .map_err(|e| format!("[arm] xarm: connecting: {e}"))?;
            let conn = arm
                .connection()
                .ok_or("[arm] xarm: connected but has no connection to share")?;
            Ok((Box::new(arm), ArmExtra::XArm(conn)))
        }
        other => Err(format!(
            "[arm] backend {other:?} is not driven by `fastumi run` in this build (it drives {RUN_ARMS:?}; see `fastumi devices`)"
        )),
    }
}

fn open_gripper(
    section: Option<&DeviceSection>,
    sim: &SimDevices,
    extra: &ArmExtra,
    clock: &MonotonicClock,
) -> Result<BoxedGripper, String> {
    match backend(section) {
        SIM => Ok(Box::new(
            SimGripper::new(sim.profile.clone(), clock.clone()).map_err(|e| e.to_string())?,
        )),
        XARM_GRIPPER => {
            let section = section.ok_or("no [gripper] section")?;
            let ArmExtra::XArm(conn) = extra else {
                return Err(
                    "[gripper] xarm-gripper talks through the xArm's connection: the [arm] backend must be \"xarm\""
                        .into(),
                );
            };
            let g = fastumi_gripper_xarm::XArmGripper::from_rig_section(
                section,
                conn.clone(),
                Arc::new(clock.clone()),
            )
            .map_err(|e| e.to_string())?;
            Ok(Box::new(g))
        }
        other => Err(format!(
            "[gripper] backend {other:?} is not driven by `fastumi run` in this build (it drives {RUN_GRIPPERS:?}; see `fastumi devices`)"
        )),
    }
}

/// Whether a camera is one `fastumi run` can open (checked before anything connects).
pub fn check_camera(rig: &RigConfig) -> Result<(), String> {
    match rig.camera.backend.as_str() {
        SIM | fastumi_v4l2::BACKEND => Ok(()),
        other => Err(format!(
            "[camera] backend {other:?} has no driver in this build (see `fastumi devices`)"
        )),
    }
}
