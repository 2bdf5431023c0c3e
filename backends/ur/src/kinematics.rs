//! Forward kinematics for the TCP pose the simulator reports (`actual_TCP_pose`), in UR's
//! convention: `[x, y, z, rx, ry, rz]`, metres and a rotation vector (axis times angle, rad).

use fastumi_core::{ArmModel, Error, Result};
use nalgebra::Isometry3;

/// The flange pose of an arm model as a function of its joints.
pub struct FlangeKinematics {
    chain: k::SerialChain<f64>,
}

impl std::fmt::Debug for FlangeKinematics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FlangeKinematics")
            .field("dof", &self.chain.dof())
            .finish()
    }
}

impl FlangeKinematics {
    /// Builds the serial chain of `model` from its URDF.
    pub fn new(model: &ArmModel) -> Result<Self> {
        let robot = urdf_rs::read_from_string(&model.urdf)
            .map_err(|e| Error::config(format!("URDF of {}", model.name), e.to_string()))?;
        let chain = k::Chain::<f64>::from(&robot);
        let end = chain.find_link(&model.tip_link).ok_or_else(|| {
            Error::config(
                format!("URDF of {}", model.name),
                format!("no link named {}", model.tip_link),
            )
        })?;
        let serial = k::SerialChain::from_end(end);
        if serial.dof() != model.dof() {
            return Err(Error::config(
                format!("model {}", model.name),
                format!("chain has {} joints, model {}", serial.dof(), model.dof()),
            ));
        }
        Ok(FlangeKinematics { chain: serial })
    }

    /// The flange pose at joints `q` (clamped into the joint limits).
    pub fn pose(&self, q: &[f64]) -> Isometry3<f64> {
        self.chain.set_joint_positions_clamped(q);
        self.chain.end_transform()
    }

    /// Joints that put the flange at `target`, searched from `seed` (damped Jacobian
    /// iterations; the nearest solution to the seed, so the elbow and wrist keep their
    /// configuration).
    pub fn ik(&self, target: &Isometry3<f64>, seed: &[f64]) -> Result<Vec<f64>> {
        use k::InverseKinematicsSolver;
        self.chain.set_joint_positions_clamped(seed);
        let solver = k::JacobianIkSolver::new(1e-5, 1e-4, 0.5, 100);
        solver
            .solve(&self.chain, target)
            .map_err(|e| Error::NoSolution {
                what: "UR inverse kinematics".into(),
                detail: e.to_string(),
            })?;
        Ok(self.chain.joint_positions())
    }

    /// The flange pose at `q` as UR's `[x, y, z, rx, ry, rz]`.
    pub fn ur_pose(&self, q: &[f64]) -> [f64; 6] {
        pose_to_ur(&self.pose(q))
    }
}

/// An isometry as UR's `[x, y, z, rx, ry, rz]` (rotation vector).
pub fn pose_to_ur(p: &Isometry3<f64>) -> [f64; 6] {
    let t = p.translation.vector;
    let r = p.rotation.scaled_axis();
    [t.x, t.y, t.z, r.x, r.y, r.z]
}

/// UR's `[x, y, z, rx, ry, rz]` as an isometry.
pub fn pose_from_ur(v: &[f64; 6]) -> Isometry3<f64> {
    Isometry3::new(
        nalgebra::Vector3::new(v[0], v[1], v[2]),
        nalgebra::Vector3::new(v[3], v[4], v[5]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ik_inverts_fk_near_the_seed_and_poses_convert() {
        let model = fastumi_sdk::kinematics::robots::ur5e();
        let kin = FlangeKinematics::new(&model).unwrap();
        let q = [0.1, -1.1, 1.3, -1.7, -1.5, 0.2];
        let target = kin.pose(&q);
        let seed = [0.12, -1.12, 1.28, -1.68, -1.52, 0.18];
        let sol = kin.ik(&target, &seed).unwrap();
        let back = kin.pose(&sol);
        assert!((back.translation.vector - target.translation.vector).norm() < 1e-4);
        assert!(back.rotation.angle_to(&target.rotation) < 1e-3);
        let ur = pose_to_ur(&target);
        let again = pose_from_ur(&ur);
        assert!((again.translation.vector - target.translation.vector).norm() < 1e-12);
        assert!(again.rotation.angle_to(&target.rotation) < 1e-12);
    }
}
