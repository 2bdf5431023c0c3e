//! Where an xArm's kinematic model comes from.
//!
//! `builtin_model` (with the `sim` feature) gives the SDK's own model
//! (`fastumi_sdk::kinematics::robots`) where it has one: the xArm 6 today. For the others, or a customised arm, `model_from_urdf` (`urdf` feature)
//! builds one from a URDF file, checking that it has as many joints as the chosen xArm.

#[cfg(feature = "urdf")]
use std::path::Path;

#[cfg(feature = "urdf")]
use fastumi_core::{ArmModel, Error, Result};

#[cfg(feature = "urdf")]
use crate::config::XArmModelKind;

/// Default acceleration and jerk limits for a URDF (which carries neither): conservative
/// values of the same order as the SDK's simulated arm, rad/s^2 and rad/s^3.
pub const DEFAULT_ACCEL_JERK: (f64, f64) = (10.0, 100.0);

/// Reads `urdf` (a file) from its root to `tip_link` as the model of a `kind` arm, with
/// `accel_jerk` on every joint.
#[cfg(feature = "urdf")]
pub fn model_from_urdf(
    kind: XArmModelKind,
    urdf: &Path,
    tip_link: &str,
    accel_jerk: (f64, f64),
) -> Result<ArmModel> {
    let text = std::fs::read_to_string(urdf).map_err(|e| Error::io("reading", urdf, e))?;
    let model = ArmModel::from_urdf(kind.name(), &text, tip_link, &vec![accel_jerk; kind.axes()])?;
    if model.dof() != kind.axes() {
        return Err(Error::config(
            urdf.display().to_string(),
            format!(
                "{} joints up to {tip_link}, {} has {}",
                model.dof(),
                kind.name(),
                kind.axes()
            ),
        ));
    }
    Ok(model)
}

/// The SDK's built-in model of `kind` (needs the `sim` feature: the model files are the
/// SDK's); an `Unsupported` error names the way out (a URDF)
/// for the models the SDK does not ship yet.
#[cfg(feature = "sim")]
pub fn builtin_model(kind: XArmModelKind) -> Result<ArmModel> {
    match kind {
        XArmModelKind::Xarm6 => Ok(fastumi_sdk::kinematics::robots::xarm6()),
        other => Err(Error::Unsupported {
            what: format!(
                "a built-in {} model (only xarm6 ships; load a URDF with model_from_urdf)",
                other.name()
            ),
            by: "fastumi-sdk kinematics".into(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_xarm6_has_six_joints_and_the_others_say_what_to_do() {
        assert_eq!(builtin_model(XArmModelKind::Xarm6).unwrap().dof(), 6);
        let e = builtin_model(XArmModelKind::Xarm7).unwrap_err();
        assert_eq!(e.kind(), fastumi_core::ErrorKind::Unsupported);
        assert!(e.to_string().contains("URDF"), "{e}");
    }
}
