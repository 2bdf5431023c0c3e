//! The `fr3_replay` example: an episode replayed on a Franka Research 3 (or franka-sim)
//! through the SDK's execution loop, on the robot's own clock, with the Franka Hand.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use fastumi_franka::sim::{FrankaSim, FrankaSimOptions};
use fastumi_franka::{FrankaArm, FrankaConfig, RECOMMENDED_LIMIT_FRACTION};
use fastumi_franka_hand::{FrankaHand, FrankaHandConfig};
use fastumi_sdk::execution::{ExecutionConfig, Executor, ReplayPolicy, Target, TcpKinematics};
use fastumi_sdk::kinematics::robots::franka_fr3;
use fastumi_sdk::sim::{SimCamera, SimGripper};
use fastumi_sdk::{Arm, Error, Gripper, GripperProfile, MonotonicClock, Pose, Result};
use nalgebra::{Translation3, UnitQuaternion};

use crate::{ReplayOutcome, SimCheck, load_episode, loop_kinematics};

/// The FR3 start pose of `examples/rigs/fr3-franka-hand.toml`: the TCP 0.45 m ahead of the
/// base and 0.30 m above it, pointing straight down.
pub fn start_pose() -> Pose {
    Pose::from_parts(
        Translation3::new(0.45, 0.0, 0.30),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
    )
}

/// `fr3_replay`'s command line.
#[derive(Debug, Clone, PartialEq)]
pub struct Fr3Args {
    /// The FCI address; `None` starts franka-sim on loopback (needs
    /// `FASTUMI_FRANKA_PYTHON`).
    pub host: Option<String>,
    /// Drive the Franka Hand (on the same control box, or franka-sim's gripper server);
    /// `false`: the SDK's simulated gripper with the Hand's profile.
    pub hand: bool,
    /// An episode: `.json` (`{"dt_s", "joints", "gripper_width_m"}`) or FR3 joint CSV.
    pub episode: Option<PathBuf>,
    /// Rate of a CSV episode's rows (Hz).
    pub rate_hz: f64,
    /// Length of the built-in square (s).
    pub seconds: f64,
    /// Print the report as JSON.
    pub json: bool,
}

impl Default for Fr3Args {
    fn default() -> Self {
        Fr3Args {
            host: None,
            hand: true,
            episode: None,
            rate_hz: 30.0,
            seconds: 4.0,
            json: false,
        }
    }
}

/// The options, as the binary's top comment lists them.
pub const FR3_USAGE: &str = "[--host ADDR] [--gripper hand|sim] [--episode FILE.json|FILE.csv] [--rate-hz HZ] [--seconds S] [--json]";

impl Fr3Args {
    /// Parses the arguments after the program name.
    pub fn parse(args: impl IntoIterator<Item = String>) -> std::result::Result<Self, String> {
        let mut a = Fr3Args::default();
        let mut it = args.into_iter();
        while let Some(k) = it.next() {
            let mut value = || it.next().ok_or(format!("{k} needs a value"));
            match k.as_str() {
                "--host" => a.host = Some(value()?),
                "--gripper" => {
                    a.hand = match value()?.as_str() {
                        "hand" => true,
                        "sim" => false,
                        other => return Err(format!("--gripper {other:?}: expected hand or sim")),
                    }
                }
                "--episode" => a.episode = Some(PathBuf::from(value()?)),
                "--rate-hz" => {
                    a.rate_hz = value()?.parse().map_err(|e| format!("--rate-hz: {e}"))?
                }
                "--seconds" => {
                    a.seconds = value()?.parse().map_err(|e| format!("--seconds: {e}"))?
                }
                "--json" => a.json = true,
                "-h" | "--help" => return Err(format!("usage: {FR3_USAGE}")),
                other => return Err(format!("unknown argument {other:?}; usage: {FR3_USAGE}")),
            }
        }
        if !(a.rate_hz.is_finite() && a.rate_hz > 0.0 && a.rate_hz <= 1000.0) {
            return Err(format!("--rate-hz must be in (0, 1000], got {}", a.rate_hz));
        }
        if !(a.seconds.is_finite() && (0.2..=600.0).contains(&a.seconds)) {
            return Err(format!(
                "--seconds must be in [0.2, 600], got {}",
                a.seconds
            ));
        }
        Ok(a)
    }
}

/// Runs the example: against franka-sim (started here, on free loopback ports) without
/// `args.host`, else against the robot at `args.host` (real time enforced).
pub async fn replay(args: &Fr3Args) -> Result<ReplayOutcome> {
    let model = franka_fr3();
    let profile = GripperProfile::by_name("franka-hand")?;
    let sim = match &args.host {
        Some(_) => None,
        None => Some(FrankaSim::start(&FrankaSimOptions::new(
            fastumi_franka::sim::python()?,
        ))?),
    };
    let (config, hand_address) = match (&args.host, &sim) {
        (Some(host), _) => (
            FrankaConfig {
                address: host.clone(),
                ..Default::default()
            },
            host.clone(),
        ),
        (None, Some(sim)) => (
            FrankaConfig::simulator(&sim.robot_address),
            sim.gripper_address.clone(),
        ),
        (None, None) => return Err(Error::config("fr3_replay", "no simulator and no host")),
    };
    let mut arm = FrankaArm::new(config, model.clone())?;
    arm.connect().await?;
    let here = arm.joint_state().await?.value.positions;
    let clock = arm.clock();

    let kin = loop_kinematics(&model, &profile)?;
    let episode = match &args.episode {
        Some(path) => load_episode(path, model.dof(), args.rate_hz, profile.max_width_m)?,
        None => {
            let start = kin.ik(&start_pose(), &here)?;
            crate::xarm6::built_in_episode(
                &kin,
                &start,
                args.rate_hz,
                args.seconds,
                profile.max_width_m,
            )?
        }
    };
    let first = episode
        .joints
        .first()
        .cloned()
        .ok_or_else(|| Error::invalid_data("episode", "no rows"))?;
    let policy = ReplayPolicy::from_joints(
        &episode.joints,
        &episode.widths_m,
        episode.dt_s,
        Duration::from_millis(500),
        Duration::from_millis(100),
    )?;
    let mut exec_config = ExecutionConfig {
        limit_fraction: RECOMMENDED_LIMIT_FRACTION,
        ..Default::default()
    };
    exec_config.safety.deadline_tolerance_periods = arm.config().loop_deadline_tolerance_periods();
    let mut exec = Executor::new(kin, exec_config)?.with_approach(Target::Joints(first));
    let mut gripper: Box<dyn Gripper> = if args.hand {
        Box::new(FrankaHand::new(
            FrankaHandConfig {
                address: hand_address,
                ..Default::default()
            },
            Arc::new(clock.clone()),
        )?)
    } else {
        Box::new(SimGripper::new(profile.clone(), MonotonicClock::new())?)
    };
    let r = exec
        .run(
            &mut arm,
            &mut gripper,
            None::<SimCamera<MonotonicClock>>,
            policy,
            &clock,
        )
        .await;
    let report = exec.last_report().clone();
    r?;
    let stats = arm.stats();
    Ok(ReplayOutcome {
        report,
        profile,
        sim: sim.map(|_| SimCheck {
            setpoints: stats.setpoints_sent,
            limit_violations: None,
            gripper_requests: None,
            final_gripper_width_m: None,
        }),
    })
}
