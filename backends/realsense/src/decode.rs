//! From librealsense's pose frames to the SDK's [`PoseSample`]: units, axes, confidence,
//! the extras, and the frame-number bookkeeping that turns gaps into drop counts.
//!
//! # Axes
//! The SDK's tracker frames are the T265's own (docs/frames.md,
//! [`fastumi_sdk::frames::T265_AXES`]): the world W is where tracking started, +Y up
//! (against gravity), the start heading; the body T has +X toward the right imager, +Y up,
//! +Z toward the back (the cameras look along -Z). [`t265_to_tracker_frame`] is therefore
//! the identity on axes; what it does is explicit anyway: f32 to f64, the quaternion from
//! librealsense's `(x, y, z, w)` into nalgebra's `(w; x, y, z)`, normalized, and it refuses
//! what is not a pose. Putting W into a robot base is the rig's `[frames]` section
//! (`frames::t265_world_to_zup_forward_x` for a Z-up base facing the start heading).

use fastumi_core::{Confidence, Pose, PoseSample};
use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::error::RealsenseError;
use crate::ffi::{PoseFrame, RawPose, RawVector};

/// Names of the values each sample carries in [`PoseSample::extra`]; the recorder stores
/// each as `fastumi/extra/tracker_<name>`.
pub mod extra {
    /// `mapper_confidence` (0 Failed .. 3 High).
    pub const MAPPER_CONFIDENCE: &str = "mapper_confidence";
    /// The frame number librealsense gave the pose.
    pub const FRAME_NUMBER: &str = "frame_number";
    /// Linear velocity, world axes (m/s).
    pub const VELOCITY: [&str; 3] = ["vel_x_mps", "vel_y_mps", "vel_z_mps"];
    /// Linear acceleration, world axes (m/s²).
    pub const ACCELERATION: [&str; 3] = ["accel_x_mps2", "accel_y_mps2", "accel_z_mps2"];
    /// Angular velocity (rad/s).
    pub const ANGULAR_VELOCITY: [&str; 3] =
        ["ang_vel_x_radps", "ang_vel_y_radps", "ang_vel_z_radps"];
    /// Angular acceleration (rad/s²).
    pub const ANGULAR_ACCELERATION: [&str; 3] = [
        "ang_accel_x_radps2",
        "ang_accel_y_radps2",
        "ang_accel_z_radps2",
    ];
}

/// A quaternion whose norm is this far from 1 is not a rotation (librealsense's are unit
/// to float precision).
const MAX_NORM_ERROR: f64 = 1e-3;

/// A T265 position and orientation in the SDK's tracker frame (see the module docs).
pub fn t265_to_tracker_frame(raw: &RawPose) -> Option<Pose> {
    let t = Vector3::new(
        f64::from(raw.translation.x),
        f64::from(raw.translation.y),
        f64::from(raw.translation.z),
    );
    let q = Quaternion::new(
        f64::from(raw.rotation.w),
        f64::from(raw.rotation.x),
        f64::from(raw.rotation.y),
        f64::from(raw.rotation.z),
    );
    let norm = q.norm();
    if !(t.iter().all(|v| v.is_finite())
        && norm.is_finite()
        && (norm - 1.0).abs() <= MAX_NORM_ERROR)
    {
        return None;
    }
    Some(Pose::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_quaternion(q),
    ))
}

fn vector(v: &RawVector) -> Vector3<f64> {
    Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
}

fn confidence(level: u32, which: &str, frame: u64) -> Result<Confidence, RealsenseError> {
    match u8::try_from(level) {
        Ok(l @ 0..=3) => Ok(Confidence::from_level(l)),
        _ => Err(RealsenseError::InvalidPose {
            frame,
            detail: format!("{which} {level} is not a level 0..=3"),
        }),
    }
}

/// The SDK sample of one pose frame, or why it is not one (a non-finite value, a
/// quaternion that is not a rotation, a confidence outside 0..=3).
pub fn decode(frame: &PoseFrame) -> Result<PoseSample, RealsenseError> {
    let raw = &frame.pose;
    let pose = t265_to_tracker_frame(raw).ok_or_else(|| RealsenseError::InvalidPose {
        frame: frame.number,
        detail: format!(
            "translation {:?} / rotation (x, y, z, w) {:?} is not a finite rigid pose",
            [raw.translation.x, raw.translation.y, raw.translation.z],
            [
                raw.rotation.x,
                raw.rotation.y,
                raw.rotation.z,
                raw.rotation.w
            ]
        ),
    })?;
    let tracker = confidence(raw.tracker_confidence, "tracker_confidence", frame.number)?;
    let mapper = confidence(raw.mapper_confidence, "mapper_confidence", frame.number)?;
    let (v, a, w, aa) = (
        vector(&raw.velocity),
        vector(&raw.acceleration),
        vector(&raw.angular_velocity),
        vector(&raw.angular_acceleration),
    );
    if let Some(bad) = [
        ("velocity", v),
        ("acceleration", a),
        ("angular_velocity", w),
        ("angular_acceleration", aa),
    ]
    .iter()
    .find(|(_, x)| !x.iter().all(|c| c.is_finite()))
    {
        return Err(RealsenseError::InvalidPose {
            frame: frame.number,
            detail: format!("{} {:?} is not finite", bad.0, bad.1.as_slice()),
        });
    }
    if !frame.timestamp_ms.is_finite() {
        return Err(RealsenseError::InvalidPose {
            frame: frame.number,
            detail: format!("timestamp {} ms is not finite", frame.timestamp_ms),
        });
    }
    let mut extras: Vec<(&'static str, f64)> = Vec::with_capacity(14);
    extras.push((extra::MAPPER_CONFIDENCE, f64::from(mapper.level())));
    extras.push((extra::FRAME_NUMBER, frame.number as f64));
    for (names, vec) in [
        (extra::VELOCITY, v),
        (extra::ACCELERATION, a),
        (extra::ANGULAR_VELOCITY, w),
        (extra::ANGULAR_ACCELERATION, aa),
    ] {
        extras.extend(names.iter().copied().zip(vec.iter().copied()));
    }
    Ok(PoseSample {
        pose,
        linear_velocity: Some(v),
        angular_velocity: Some(w),
        confidence: tracker,
        extra: extras,
    })
}

/// Counts the poses missing between consecutive frame numbers.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FrameGaps {
    last: Option<u64>,
    lost: u64,
}

impl FrameGaps {
    /// Takes the next frame number; returns how many were skipped before it. A number not
    /// above the last one means the stream restarted (a new run numbers from 1 again), which
    /// loses nothing.
    pub fn observe(&mut self, number: u64) -> u64 {
        let gap = match self.last {
            Some(last) if number > last => number - last - 1,
            _ => 0,
        };
        self.last = Some(number);
        self.lost = self.lost.saturating_add(gap);
        gap
    }

    /// Counts a pose that arrived but could not be used (it is lost too).
    pub fn lose(&mut self, number: u64) {
        self.last = Some(number);
        self.lost = self.lost.saturating_add(1);
    }

    /// Poses lost so far.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Forgets the last number (after a restart).
    pub fn restart(&mut self) {
        self.last = None;
    }
}

/// Reads an `rs2_pose` from its 84 bytes in memory order (x86_64: little-endian), for
/// tests that feed the decoder arbitrary bytes.
pub fn raw_pose_from_bytes(b: &[u8; 84]) -> RawPose {
    let f = |i: usize| f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    let u = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    let v = |i: usize| RawVector {
        x: f(i),
        y: f(i + 4),
        z: f(i + 8),
    };
    RawPose {
        translation: v(0),
        velocity: v(12),
        acceleration: v(24),
        rotation: crate::ffi::RawQuaternion {
            x: f(36),
            y: f(40),
            z: f(44),
            w: f(48),
        },
        angular_velocity: v(52),
        angular_acceleration: v(64),
        tracker_confidence: u(76),
        mapper_confidence: u(80),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ffi::RawQuaternion;

    fn frame(pose: RawPose) -> PoseFrame {
        PoseFrame {
            number: 7,
            timestamp_ms: 1000.0,
            domain: 2,
            pose,
        }
    }

    fn identity() -> RawPose {
        RawPose {
            rotation: RawQuaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
            tracker_confidence: 3,
            mapper_confidence: 2,
            ..Default::default()
        }
    }

    #[test]
    fn a_forward_step_is_world_minus_z_and_base_plus_x() {
        // Walking forward from the start: the cameras look along -Z, so the T265 reports
        // z < 0; the SDK keeps that, and the Z-up alignment makes it the base's +X.
        let mut raw = identity();
        raw.translation = RawVector {
            x: 0.0,
            y: 0.0,
            z: -0.5,
        };
        // Turned 90 degrees to the left (about +Y, up): x, y, z, w.
        let h = std::f32::consts::FRAC_1_SQRT_2;
        raw.rotation = RawQuaternion {
            x: 0.0,
            y: h,
            z: 0.0,
            w: h,
        };
        let s = decode(&frame(raw)).unwrap();
        assert_eq!(s.pose.translation.vector, Vector3::new(0.0, 0.0, -0.5));
        let fwd = s.pose.rotation * Vector3::new(0.0, 0.0, -1.0);
        assert!(
            (fwd - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-6,
            "looks along world -X: {fwd:?}"
        );
        let base = fastumi_sdk::frames::t265_world_to_zup_forward_x() * s.pose.translation.vector;
        assert!(
            (base - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12,
            "{base:?}"
        );
    }

    #[test]
    fn confidences_and_extras_are_kept() {
        let mut raw = identity();
        raw.velocity = RawVector {
            x: 0.25,
            y: -0.5,
            z: 1.0,
        };
        raw.acceleration = RawVector {
            x: 2.0,
            y: 0.0,
            z: -9.75,
        };
        raw.tracker_confidence = 1;
        raw.mapper_confidence = 0;
        let s = decode(&frame(raw)).unwrap();
        assert_eq!(s.confidence, Confidence::Low);
        let get = |n: &str| s.extra.iter().find(|(k, _)| *k == n).map(|(_, v)| *v);
        assert_eq!(get(extra::MAPPER_CONFIDENCE), Some(0.0));
        assert_eq!(get(extra::FRAME_NUMBER), Some(7.0));
        assert_eq!(get("vel_y_mps"), Some(-0.5));
        assert_eq!(get("accel_z_mps2"), Some(-9.75));
        assert_eq!(s.linear_velocity, Some(Vector3::new(0.25, -0.5, 1.0)));
    }

    #[test]
    fn what_is_not_a_pose_is_refused_with_the_field() {
        let mut raw = identity();
        raw.translation.y = f32::NAN;
        assert!(
            decode(&frame(raw))
                .unwrap_err()
                .to_string()
                .contains("translation")
        );
        let mut raw = identity();
        raw.rotation = RawQuaternion::default();
        assert!(
            decode(&frame(raw))
                .unwrap_err()
                .to_string()
                .contains("rotation")
        );
        let mut raw = identity();
        raw.tracker_confidence = 4;
        assert!(
            decode(&frame(raw))
                .unwrap_err()
                .to_string()
                .contains("tracker_confidence 4")
        );
        let mut raw = identity();
        raw.angular_acceleration.z = f32::INFINITY;
        assert!(
            decode(&frame(raw))
                .unwrap_err()
                .to_string()
                .contains("angular_acceleration")
        );
    }

    #[test]
    fn frame_number_gaps_count_as_drops_and_restarts_do_not() {
        let mut g = FrameGaps::default();
        assert_eq!(g.observe(1), 0);
        assert_eq!(g.observe(2), 0);
        assert_eq!(g.observe(5), 2);
        assert_eq!(g.observe(1), 0, "a restart");
        g.lose(2);
        assert_eq!(g.observe(3), 0);
        assert_eq!(g.lost(), 3);
    }

    #[test]
    fn bytes_decode_in_the_header_layout() {
        let mut b = [0u8; 84];
        b[48..52].copy_from_slice(&1.0f32.to_le_bytes());
        b[0..4].copy_from_slice(&0.5f32.to_le_bytes());
        b[76..80].copy_from_slice(&3u32.to_le_bytes());
        b[80..84].copy_from_slice(&1u32.to_le_bytes());
        let raw = raw_pose_from_bytes(&b);
        assert_eq!(raw.rotation.w, 1.0);
        assert_eq!(raw.translation.x, 0.5);
        assert_eq!((raw.tracker_confidence, raw.mapper_confidence), (3, 1));
    }

    /// xorshift64*: a fixed, dependency-free sequence for the fuzz cases.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
    }

    /// Either a sample whose every number is finite, with a unit quaternion and levels
    /// 0..=3, or an error naming the frame; never a panic.
    fn check(bytes: &[u8; 84], number: u64) -> bool {
        let raw = raw_pose_from_bytes(bytes);
        match decode(&PoseFrame {
            number,
            timestamp_ms: 5.0,
            domain: 2,
            pose: raw,
        }) {
            Ok(s) => {
                assert!((s.pose.rotation.norm() - 1.0).abs() < 1e-9);
                assert!(s.pose.translation.vector.iter().all(|v| v.is_finite()));
                assert!(s.extra.iter().all(|(_, v)| v.is_finite()));
                assert!(raw.tracker_confidence <= 3 && raw.mapper_confidence <= 3);
                true
            }
            Err(e) => {
                assert!(
                    e.to_string().contains(&format!("pose frame {number}")),
                    "{e}"
                );
                false
            }
        }
    }

    #[test]
    fn random_and_mutated_pose_bytes_never_panic() {
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        let (mut accepted, mut refused) = (0, 0);
        // Random bytes: almost never a pose.
        for i in 0..5000u64 {
            let mut b = [0u8; 84];
            b.iter_mut().for_each(|x| *x = rng.next() as u8);
            if check(&b, i) {
                accepted += 1
            } else {
                refused += 1
            }
        }
        // Mutations of a valid pose: a few bytes, bits or whole words replaced.
        let mut valid = [0u8; 84];
        valid[48..52].copy_from_slice(&1.0f32.to_le_bytes());
        valid[76..80].copy_from_slice(&3u32.to_le_bytes());
        assert!(check(&valid, 0));
        for i in 0..20000u64 {
            let mut b = valid;
            for _ in 0..=(rng.next() % 4) {
                let at = (rng.next() % 84) as usize;
                match rng.next() % 3 {
                    0 => b[at] ^= 1 << (rng.next() % 8),
                    1 => b[at] = rng.next() as u8,
                    _ => {
                        let w = at / 4 * 4;
                        let special = [
                            f32::NAN,
                            f32::INFINITY,
                            -0.0,
                            f32::MAX,
                            f32::MIN_POSITIVE,
                            1e-30,
                        ];
                        let v = special[(rng.next() % special.len() as u64) as usize];
                        b[w..w + 4].copy_from_slice(&v.to_le_bytes());
                    }
                }
            }
            if check(&b, i) {
                accepted += 1
            } else {
                refused += 1
            }
        }
        assert!(
            accepted > 1000 && refused > 1000,
            "both outcomes exercised: {accepted} / {refused}"
        );
    }

    #[test]
    fn random_frame_numbers_never_overflow_the_drop_count() {
        let mut rng = Rng(42);
        let mut g = FrameGaps::default();
        for _ in 0..20000 {
            let n = match rng.next() % 4 {
                0 => rng.next(),
                1 => u64::MAX - rng.next() % 3,
                _ => rng.next() % 1000,
            };
            let gap = g.observe(n);
            assert!(gap < u64::MAX);
        }
        assert!(g.lost() > 0);
    }
}
