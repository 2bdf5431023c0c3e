//! Opens a rig file's arm, gripper and camera for `fastumi run` by backend name: simulated
//! devices by default; the xArm (arm and its gripper on the arm's connection), the UR
//! (RTDE + its servo program), the Robotiq 2F (URCap socket or Modbus RTU), the Franka
//! FR3 with the Franka Hand, and the V4L2 camera by name. A Franka's loop runs on the
//! robot's own clock ([`RunDevices::loop_clock`]), as `fastumi replay --arm franka` does.
//! An arm or gripper backend crate that can be driven by the execution loop adds one arm
//! to [`open_arm`] or [`open_gripper`] (parsing its own settings with
//! `DeviceSection::settings_as`); the registry (`registry.rs`) lists what exists.

use std::sync::Arc;

use fastumi_policy::SimDevices;
use fastumi_sdk::config::{DeviceSection, RigConfig};
use fastumi_sdk::sim::{SimArm, SimArmConfig, SimGripper, SimRigConfig};
use fastumi_sdk::{Arm, Clock, Gripper, MonotonicClock};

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
    /// The clock the loop must run on when it is not the host's: a Franka's robot time,
    /// which its 1 kHz set-point pipeline is paced by.
    pub loop_clock: Option<Arc<dyn Clock>>,
    /// Settings the arm needs from the loop, applied over `--execution-config`.
    pub loop_needs: Option<LoopNeeds>,
}

/// What an arm backend needs of the execution loop's settings.
#[derive(Debug, Clone, Copy)]
pub struct LoopNeeds {
    /// At least this `safety.deadline_tolerance_periods`.
    pub min_deadline_tolerance_periods: f64,
    /// At most this `limit_fraction`.
    pub max_limit_fraction: f64,
}

/// The arm backends `fastumi run` drives.
pub const RUN_ARMS: &[&str] = &[SIM, XARM, UR, FRANKA];
/// The gripper backends `fastumi run` drives.
pub const RUN_GRIPPERS: &[&str] = &[SIM, XARM_GRIPPER, ROBOTIQ, FRANKA_HAND];

const XARM: &str = "xarm";
const XARM_GRIPPER: &str = "xarm-gripper";
const UR: &str = "ur";
const ROBOTIQ: &str = "robotiq";
const FRANKA: &str = "franka";
const FRANKA_HAND: &str = "franka-hand";

/// What the arm backend opened, besides the arm: the xArm's connection, which its gripper
/// shares; a Franka's robot clock and what its loop needs.
enum ArmExtra {
    None,
    XArm(fastumi_xarm::SharedConnection),
    Franka(fastumi_franka::RobotClock, LoopNeeds),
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
    let (loop_clock, loop_needs) = match &extra {
        ArmExtra::Franka(c, needs) => (Some(Arc::new(c.clone()) as Arc<dyn Clock>), Some(*needs)),
        _ => (None, None),
    };
    let gripper = open_gripper(rig.gripper.as_ref(), sim, &extra, clock)?;
    // The loop plans with `--robot`'s model and the adapter scales widths by `--gripper`'s
    // profile: a device that is something else is refused, not driven with wrong numbers.
    let arm_model = arm.model().map_err(|e| format!("[arm]: {e}"))?;
    if arm_model.name != sim.model.name {
        return Err(format!(
            "[arm] {} is a {}, but the run plans for --robot {}: pass --robot {}",
            backend(rig.arm.as_ref()),
            arm_model.name,
            sim.model.name,
            arm_model.name
        ));
    }
    let gripper_profile = gripper.profile().map_err(|e| format!("[gripper]: {e}"))?;
    if gripper_profile.name != sim.profile.name {
        return Err(format!(
            "[gripper] {} has the profile {}, but the run uses --gripper {}: pass --gripper {}",
            backend(rig.gripper.as_ref()),
            gripper_profile.name,
            sim.profile.name,
            gripper_profile.name
        ));
    }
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
        loop_clock,
        loop_needs,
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
        UR => {
            let section = section.ok_or("no [arm] section")?;
            let cfg = fastumi_ur::UrConfig::from_rig_section(section).map_err(|e| e.to_string())?;
            // The controller does not say which arm it is over RTDE: the model is the
            // run's, and it has to be a UR's.
            if !sim.model.name.starts_with("ur") {
                return Err(format!(
                    "[arm] ur drives a Universal Robots arm, but the run plans for --robot {}: pass --robot ur5e",
                    sim.model.name
                ));
            }
            let arm = fastumi_ur::UrArm::new(cfg, sim.model.clone(), clock.clone())
                .map_err(|e| format!("[arm] ur: {e}"))?;
            Ok((Box::new(arm), ArmExtra::None))
        }
        FRANKA => {
            let section = section.ok_or("no [arm] section")?;
            if sim.model.name != "franka_fr3" {
                return Err(format!(
                    "[arm] franka drives an FR3, but the run plans for --robot {}: pass --robot fr3",
                    sim.model.name
                ));
            }
            let cfg = fastumi_franka::FrankaConfig::from_rig_section(section)
                .map_err(|e| e.to_string())?;
            let needs = LoopNeeds {
                min_deadline_tolerance_periods: cfg.loop_deadline_tolerance_periods(),
                max_limit_fraction: fastumi_franka::RECOMMENDED_LIMIT_FRACTION,
            };
            let arm = fastumi_franka::FrankaArm::new(cfg, sim.model.clone())
                .map_err(|e| format!("[arm] franka: {e}"))?;
            let robot_clock = arm.clock();
            Ok((Box::new(arm), ArmExtra::Franka(robot_clock, needs)))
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
        ROBOTIQ => {
            let section = section.ok_or("no [gripper] section")?;
            let g =
                fastumi_robotiq::RobotiqGripper::from_rig_section(section, Arc::new(clock.clone()))
                    .map_err(|e| format!("[gripper] robotiq: {e}"))?;
            Ok(Box::new(g))
        }
        FRANKA_HAND => {
            let section = section.ok_or("no [gripper] section")?;
            let cfg = fastumi_franka_hand::FrankaHandConfig::from_rig_section(section)
                .map_err(|e| e.to_string())?;
            // On the robot's time line when the arm is a Franka, like the loop.
            let hand_clock: Arc<dyn Clock> = match extra {
                ArmExtra::Franka(c, _) => Arc::new(c.clone()),
                _ => Arc::new(clock.clone()),
            };
            let g = fastumi_franka_hand::FrankaHand::new(cfg, hand_clock)
                .map_err(|e| format!("[gripper] franka-hand: {e}"))?;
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
