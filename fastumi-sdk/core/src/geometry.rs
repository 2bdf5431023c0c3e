//! Poses and their on-disk form.
//!
//! In memory a pose is an [`Isometry3<f64>`] (metres, unit quaternion). On disk and in every
//! file this project writes or reads, a pose is the 7-vector `[x, y, z, qx, qy, qz, qw]`:
//! translation first, then the quaternion with the scalar **last** (the order of the
//! public FastUMI dataset and of ROS messages). nalgebra stores its quaternion as
//! `[i, j, k, w]` too, but never rely on that: go through [`pose_to_array`] and
//! [`pose_from_array`], which are the one place the order is decided.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::clock::Timestamp;
use crate::error::{Error, Result};

/// A rigid transform: metres and a unit quaternion.
pub type Pose = Isometry3<f64>;

/// How far a stored quaternion's norm may be from 1 before it is refused rather than
/// renormalized. Files store f64, so anything beyond rounding is a real defect.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// The on-disk `[x, y, z, qx, qy, qz, qw]` form of a pose.
pub fn pose_to_array(pose: &Pose) -> [f64; 7] {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
}

/// A pose from `[x, y, z, qx, qy, qz, qw]`, refusing non-finite values and quaternions whose
/// norm is not 1 (within [`QUATERNION_NORM_TOLERANCE`]); the quaternion is renormalized.
pub fn pose_from_array(a: &[f64; 7]) -> Result<Pose> {
    if let Some(i) = a.iter().position(|v| !v.is_finite()) {
        return Err(Error::invalid_data(
            "pose [x, y, z, qx, qy, qz, qw]",
            format!("element {i} is {}", a[i]),
        ));
    }
    let q = Quaternion::new(a[6], a[3], a[4], a[5]);
    let norm = q.norm();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(Error::invalid_data(
            "pose [x, y, z, qx, qy, qz, qw]",
            format!("quaternion norm is {norm:.6}, expected 1 (is the order qx, qy, qz, qw?)"),
        ));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(a[0], a[1], a[2]),
        UnitQuaternion::new_normalize(q),
    ))
}

/// True when every component of the pose is finite.
pub fn pose_is_finite(pose: &Pose) -> bool {
    pose_to_array(pose).iter().all(|v| v.is_finite())
}

/// Interpolates between two poses: linear in position, spherical (shortest arc) in
/// orientation. `s` is the fraction from `a` (0) to `b` (1) and is not clamped.
pub fn interpolate(a: &Pose, b: &Pose, s: f64) -> Pose {
    let t = a.translation.vector.lerp(&b.translation.vector, s);
    // Slerp through the shortest arc: q and -q are the same rotation.
    let qa = a.rotation;
    let mut qb = b.rotation;
    if qa.coords.dot(&qb.coords) < 0.0 {
        qb = UnitQuaternion::new_unchecked(-qb.into_inner());
    }
    let r = qa.try_slerp(&qb, s, 1e-12).unwrap_or(qa);
    Isometry3::from_parts(Translation3::from(t), r)
}

/// Interpolates the pose at time `t` between two stamped poses `(ta, a)` and `(tb, b)`.
/// Exact at the endpoints; `t` outside `[ta, tb]` extrapolates linearly and is the
/// caller's choice. Fails when the two stamps are equal and `t` differs from them.
pub fn interpolate_at(
    ta: Timestamp,
    a: &Pose,
    tb: Timestamp,
    b: &Pose,
    t: Timestamp,
) -> Result<Pose> {
    if t == ta {
        return Ok(*a);
    }
    if t == tb {
        return Ok(*b);
    }
    let span = tb.secs_since(ta);
    if span == 0.0 {
        return Err(Error::invalid_data(
            "pose interpolation",
            format!("both poses are stamped {ta}, cannot interpolate at {t}"),
        ));
    }
    Ok(interpolate(a, b, t.secs_since(ta) / span))
}

/// The angle of the rotation between two orientations, in radians (0..=pi).
pub fn rotation_angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}

/// Translation distance between two poses in metres.
pub fn translation_distance(a: &Pose, b: &Pose) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

/// A pose from a translation (m) and roll-pitch-yaw Euler angles (rad, fixed axes x-y-z).
pub fn pose_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Pose {
    Isometry3::from_parts(
        Translation3::from(Vector3::from(xyz)),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn close(a: &Pose, b: &Pose) -> bool {
        translation_distance(a, b) < 1e-12 && a.rotation.angle_to(&b.rotation) < 1e-12
    }

    #[test]
    fn array_round_trip_keeps_scalar_last() {
        let p = pose_from_xyz_rpy([0.1, -0.2, 0.3], [0.0, 0.0, FRAC_PI_2]);
        let a = pose_to_array(&p);
        // A yaw of 90 degrees: qz = qw = sqrt(1/2), scalar in the last slot.
        assert!((a[5] - 0.5f64.sqrt()).abs() < 1e-12);
        assert!((a[6] - 0.5f64.sqrt()).abs() < 1e-12);
        assert!(close(&pose_from_array(&a).unwrap(), &p));
    }

    #[test]
    fn bad_arrays_are_refused_with_a_reason() {
        let e = pose_from_array(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 1.0]).unwrap_err();
        assert!(e.to_string().contains("element 1"));
        let e = pose_from_array(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0]).unwrap_err();
        assert!(e.to_string().contains("norm"));
    }

    #[test]
    fn interpolation_is_exact_at_endpoints_and_right_at_midpoint() {
        let a = pose_from_xyz_rpy([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]);
        let b = pose_from_xyz_rpy([1.0, 2.0, -4.0], [0.0, 0.0, FRAC_PI_2]);
        let (ta, tb) = (Timestamp::from_secs_f64(1.0), Timestamp::from_secs_f64(3.0));
        assert_eq!(interpolate_at(ta, &a, tb, &b, ta).unwrap(), a);
        assert_eq!(interpolate_at(ta, &a, tb, &b, tb).unwrap(), b);
        let mid = interpolate_at(ta, &a, tb, &b, Timestamp::from_secs_f64(2.0)).unwrap();
        let want = pose_from_xyz_rpy([0.5, 1.0, -2.0], [0.0, 0.0, FRAC_PI_2 / 2.0]);
        assert!(close(&mid, &want), "{mid:?} vs {want:?}");
    }

    #[test]
    fn interpolation_takes_the_short_way_round() {
        let a = pose_from_xyz_rpy([0.0; 3], [0.0, 0.0, 0.0]);
        let mut b = pose_from_xyz_rpy([0.0; 3], [0.0, 0.0, 0.2]);
        // The same rotation with the opposite quaternion sign.
        b.rotation = UnitQuaternion::new_unchecked(-b.rotation.into_inner());
        let mid = interpolate(&a, &b, 0.5);
        assert!((mid.rotation.angle() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn equal_stamps_cannot_interpolate_between() {
        let a = Pose::identity();
        let t = Timestamp::from_secs_f64(1.0);
        assert!(interpolate_at(t, &a, t, &a, Timestamp::from_secs_f64(2.0)).is_err());
    }
}
