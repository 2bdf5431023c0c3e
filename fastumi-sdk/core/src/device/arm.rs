//! Robot arms: xArm, UR, Franka, a simulator.

use std::time::Duration;

use async_trait::async_trait;
use serde::{Deserialize, Serialize};

use super::{DeviceInfo, Stamped};
use crate::error::{Error, Result};

/// The limits of one joint. Units: rad (or m for a prismatic joint), per second, per second
/// squared, per second cubed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimits {
    /// Lowest position.
    pub position_min: f64,
    /// Highest position.
    pub position_max: f64,
    /// Largest speed (absolute value).
    pub velocity: f64,
    /// Largest acceleration (absolute value).
    pub acceleration: f64,
    /// Largest jerk (absolute value).
    pub jerk: f64,
}

impl JointLimits {
    /// Checks that the limits make sense (finite, ordered, positive rates).
    pub fn validate(&self, joint: &str) -> Result<()> {
        let ok = self.position_min.is_finite()
            && self.position_max.is_finite()
            && self.position_min < self.position_max
            && [self.velocity, self.acceleration, self.jerk]
                .iter()
                .all(|v| v.is_finite() && *v > 0.0);
        if ok {
            Ok(())
        } else {
            Err(Error::config(
                format!("joint {joint} limits"),
                format!("{self:?} must be finite, min < max, rates > 0"),
            ))
        }
    }
}

/// The kinematic model of an arm: its joints in chain order, their limits, and the URDF it
/// was read from (so kinematics can be built from exactly what the arm reports).
#[derive(Debug, Clone, PartialEq)]
pub struct ArmModel {
    /// Model name, e.g. `xarm6`.
    pub name: String,
    /// Movable joints from base to tip.
    pub joint_names: Vec<String>,
    /// One entry per joint.
    pub limits: Vec<JointLimits>,
    /// The URDF text.
    pub urdf: String,
    /// The link the chain starts at.
    pub base_link: String,
    /// The link the chain ends at (the flange).
    pub tip_link: String,
}

impl ArmModel {
    /// Reads the serial chain of a URDF from its root link to `tip_link` (`urdf` feature).
    ///
    /// URDF carries position and velocity limits but no acceleration or jerk limits, so those
    /// come in `accel_jerk`, one `(acceleration, jerk)` pair per movable joint in chain order.
    #[cfg(feature = "urdf")]
    pub fn from_urdf(
        name: &str,
        urdf: &str,
        tip_link: &str,
        accel_jerk: &[(f64, f64)],
    ) -> Result<Self> {
        let robot = urdf_rs::read_from_string(urdf)
            .map_err(|e| Error::config(format!("URDF of {name}"), e.to_string()))?;
        // Walk back from the tip to the root, then reverse.
        let mut chain = Vec::new();
        let mut link = tip_link.to_string();
        loop {
            let parent_joint = robot.joints.iter().find(|j| j.child.link == link);
            match parent_joint {
                Some(j) => {
                    chain.push(j);
                    link = j.parent.link.clone();
                    if chain.len() > robot.joints.len() {
                        return Err(Error::config(
                            format!("URDF of {name}"),
                            "the joint tree has a cycle",
                        ));
                    }
                }
                None => break,
            }
        }
        if chain.is_empty() && !robot.links.iter().any(|l| l.name == tip_link) {
            return Err(Error::config(
                format!("URDF of {name}"),
                format!("no link named {tip_link}"),
            ));
        }
        chain.reverse();
        let base_link = link;
        let movable: Vec<_> = chain
            .into_iter()
            .filter(|j| {
                matches!(
                    j.joint_type,
                    urdf_rs::JointType::Revolute
                        | urdf_rs::JointType::Prismatic
                        | urdf_rs::JointType::Continuous
                )
            })
            .collect();
        if movable.len() != accel_jerk.len() {
            return Err(Error::config(
                format!("model {name}"),
                format!(
                    "{} movable joints from {base_link} to {tip_link}, but {} acceleration/jerk pairs",
                    movable.len(),
                    accel_jerk.len()
                ),
            ));
        }
        let mut joint_names = Vec::new();
        let mut limits = Vec::new();
        for (j, &(acceleration, jerk)) in movable.iter().zip(accel_jerk) {
            let (lo, hi) = match j.joint_type {
                urdf_rs::JointType::Continuous => {
                    (-2.0 * std::f64::consts::PI, 2.0 * std::f64::consts::PI)
                }
                _ => (j.limit.lower, j.limit.upper),
            };
            let l = JointLimits {
                position_min: lo,
                position_max: hi,
                velocity: j.limit.velocity,
                acceleration,
                jerk,
            };
            l.validate(&j.name)?;
            joint_names.push(j.name.clone());
            limits.push(l);
        }
        Ok(ArmModel {
            name: name.to_string(),
            joint_names,
            limits,
            urdf: urdf.to_string(),
            base_link,
            tip_link: tip_link.to_string(),
        })
    }

    /// Number of movable joints.
    pub fn dof(&self) -> usize {
        self.joint_names.len()
    }

    /// Checks a joint vector against the position limits, naming the first joint outside.
    pub fn check_positions(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.dof() {
            return Err(Error::invalid_data(
                format!("joint vector for {}", self.name),
                format!("{} values for {} joints", q.len(), self.dof()),
            ));
        }
        for (i, (&v, l)) in q.iter().zip(&self.limits).enumerate() {
            if !v.is_finite() {
                return Err(Error::invalid_data(
                    format!("joint vector for {}", self.name),
                    format!("joint {} ({}) is {v}", i + 1, self.joint_names[i]),
                ));
            }
            if v < l.position_min || v > l.position_max {
                return Err(Error::out_of_limit(
                    format!("joint {} ({}) position (rad)", i + 1, self.joint_names[i]),
                    v,
                    format!("[{:.4}, {:.4}]", l.position_min, l.position_max),
                ));
            }
        }
        Ok(())
    }
}

/// Joint positions (and velocities, where the arm reports them).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointState {
    /// Positions in chain order (rad or m).
    pub positions: Vec<f64>,
    /// Velocities, where available.
    pub velocities: Option<Vec<f64>>,
}

/// A position-controlled arm that accepts a stream of joint set-points.
///
/// Lifecycle: `connect` -> `enable` -> (`servo_joints` | `joint_state`)* -> `disable` ->
/// `disconnect`. `stop` may be called in any connected state and must bring the arm to rest.
///
/// # Implementing this trait
/// - `model` returns the arm's kinematic model: joints in chain order with position,
///   velocity, acceleration and jerk limits and the URDF. The execution loop plans within
///   these limits, so give the limits the controller actually enforces.
/// - `servo_joints` sends one streaming set-point; the loop calls it once per
///   `control_period`. It must not block for longer than a period. Before `enable` it fails
///   with `ErrorKind::NotEnabled`; an out-of-range set-point fails with
///   `ErrorKind::OutOfLimit` and is not sent.
/// - `joint_state` stamps the state with the rig clock at receipt.
/// - A lost link surfaces as `ErrorKind::Connection` within one control period, and a
///   controller fault (protective stop, error code) as `ErrorKind::DeviceFault` with the
///   vendor's code and meaning.
#[cfg_attr(any(test, feature = "mock"), mockall::automock)]
#[async_trait]
pub trait Arm: Send {
    /// What the controller says about itself.
    fn info(&self) -> Result<DeviceInfo>;
    /// The arm's kinematic model.
    fn model(&self) -> Result<ArmModel>;
    /// The streaming period the controller expects (e.g. 4 ms for an xArm).
    fn control_period(&self) -> Result<Duration>;
    /// Opens the link to the controller.
    async fn connect(&mut self) -> Result<()>;
    /// Enables the motors and the streaming mode.
    async fn enable(&mut self) -> Result<()>;
    /// Disables the motors (brakes on).
    async fn disable(&mut self) -> Result<()>;
    /// Closes the link.
    async fn disconnect(&mut self) -> Result<()>;
    /// The latest joint state.
    async fn joint_state(&mut self) -> Result<Stamped<JointState>>;
    /// One streaming joint set-point.
    async fn servo_joints(&mut self, positions: &[f64]) -> Result<()>;
    /// Brings the arm to rest now.
    async fn stop(&mut self) -> Result<()>;
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO_LINK: &str = r#"<robot name="two">
      <link name="base"/><link name="l1"/><link name="tip"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="2" effort="1"/></joint>
      <joint name="j2" type="revolute"><parent link="l1"/><child link="tip"/>
        <origin xyz="0 0 0.5"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="3" effort="1"/></joint>
    </robot>"#;

    #[cfg(feature = "urdf")]
    #[test]
    fn model_reads_the_chain_in_order_with_limits() {
        let m = ArmModel::from_urdf("two", TWO_LINK, "tip", &[(5.0, 50.0), (6.0, 60.0)]).unwrap();
        assert_eq!(m.joint_names, ["j1", "j2"]);
        assert_eq!(m.base_link, "base");
        assert_eq!(m.limits[1].velocity, 3.0);
        assert_eq!(m.limits[1].jerk, 60.0);
        assert!(m.check_positions(&[0.0, 1.9]).is_ok());
        let e = m.check_positions(&[0.0, 2.1]).unwrap_err();
        assert!(e.to_string().contains("joint 2 (j2)"), "{e}");
    }

    #[cfg(feature = "urdf")]
    #[test]
    fn broken_urdf_and_wrong_limit_count_are_config_errors() {
        let e = ArmModel::from_urdf("x", "<robot", "tip", &[]).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::Config);
        let e = ArmModel::from_urdf("two", TWO_LINK, "tip", &[(1.0, 1.0)]).unwrap_err();
        assert!(e.to_string().contains("2 movable joints"), "{e}");
    }
}
