//! Adapters between the rig and a policy, so the policy sees what it was trained on and its
//! actions mean what training meant.
//!
//! - **Image**: the latest camera frame, centre-cropped to a square and resized with
//!   `fastumi_sdk::umi_zarr::center_crop_resize`, then put in RGB order, the very code
//!   `fastumi export zarr` prepares `camera0_rgb` with.
//! - **State**: the columns `fastumi convert` writes ([`StatePart`]): absolute TCP
//!   `[x, y, z, qx, qy, qz, qw]`, TCP relative to the first observation, joints, and the
//!   gripper column (opening / largest opening, clipped to [0, 1]) or the width in metres.
//! - **Actions**: rows in one of the convert layouts ([`ActionLayout`]) become timed
//!   targets, action k due `k / rate_hz` after the observation it answers; every value is
//!   checked (finite, the right number of columns, quaternions that are rotations) before
//!   anything reaches the loop.

use std::time::Duration;

use fastumi_sdk::device::{Frame, PixelFormat};
use fastumi_sdk::episode::{ChannelOrder, convert_order};
use fastumi_sdk::execution::{Action, ActionChunk, Observation, Target};
use fastumi_sdk::geometry::{Pose, pose_to_array};
use fastumi_sdk::umi_zarr::center_crop_resize;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use crate::error::{PolicyError, Result};
use crate::msgpack_numpy::NdArray;
use crate::spec::{ActionLayout, ImageDType, ImageLayout, PolicySpec, StatePart};

/// A policy's quaternion may be off unit by this much (learned outputs never are exactly
/// unit); it is renormalized. Farther off it is no rotation and the chunk is refused.
pub const QUATERNION_NORM_SLACK: f64 = 0.1;

/// Turns observations into policy inputs and policy outputs into action chunks.
#[derive(Debug, Clone)]
pub struct Adapter {
    spec: PolicySpec,
    dof: usize,
    max_width_m: f64,
    /// The TCP at the first observation, for [`StatePart::RelTcp`].
    start_tcp: Option<Pose>,
}

/// The inputs for one inference, by key.
#[derive(Debug, Clone, PartialEq)]
pub struct Inputs {
    /// The state vector (shape `[columns]`), when the spec has one.
    pub state: Option<(String, NdArray)>,
    /// The image (`[S, S, 3]` or `[3, S, S]`), when the spec has one.
    pub image: Option<(String, NdArray)>,
}

impl Adapter {
    /// An adapter for an arm of `dof` joints whose gripper opens `max_width_m` at most
    /// (used unless the spec gives `gripper_max_width_m`).
    pub fn new(spec: PolicySpec, dof: usize, max_width_m: f64) -> Result<Self> {
        spec.validate("policy config")?;
        let max_width_m = spec.gripper_max_width_m.unwrap_or(max_width_m);
        if !(max_width_m.is_finite() && max_width_m > 0.0) {
            return Err(PolicyError::config(
                "policy config",
                format!("gripper largest opening {max_width_m} m must be > 0"),
            )
            .into());
        }
        Ok(Adapter {
            spec,
            dof,
            max_width_m,
            start_tcp: None,
        })
    }

    /// The description.
    pub fn spec(&self) -> &PolicySpec {
        &self.spec
    }

    /// Joints of the arm.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// The width a gripper column of 1 means (m).
    pub fn max_width_m(&self) -> f64 {
        self.max_width_m
    }

    /// The inputs for `obs`. `MissingObservation` when the spec needs something the
    /// observation does not have yet (no camera frame, no gripper reading).
    pub fn inputs(&mut self, obs: &Observation) -> Result<Inputs> {
        let state = match self.spec.state.clone() {
            Some(s) => {
                let v = self.state(obs, &s.parts)?;
                Some((s.key, NdArray::from_f32(vec![v.len()], &v)))
            }
            None => None,
        };
        let image = match &self.spec.image {
            Some(i) => {
                let f = obs.frame.as_ref().ok_or_else(|| {
                    PolicyError::MissingObservation("a camera frame (the spec has [image])".into())
                })?;
                Some((i.key.clone(), self.image(&f.value)?))
            }
            None => None,
        };
        Ok(Inputs { state, image })
    }

    /// The state vector in the spec's parts.
    pub fn state(&mut self, obs: &Observation, parts: &[StatePart]) -> Result<Vec<f32>> {
        let tcp = obs.tcp.value;
        let start = *self.start_tcp.get_or_insert(tcp);
        let mut out = Vec::with_capacity(parts.len() * 7);
        for part in parts {
            match part {
                StatePart::Tcp => out.extend(pose_to_array(&tcp).iter().map(|&v| v as f32)),
                StatePart::RelTcp => out.extend(
                    pose_to_array(&(start.inverse() * tcp))
                        .iter()
                        .map(|&v| v as f32),
                ),
                StatePart::Joints => {
                    let q = &obs.joints.value.positions;
                    if q.len() != self.dof {
                        return Err(PolicyError::MissingObservation(format!(
                            "{} joints (the arm reported {})",
                            self.dof,
                            q.len()
                        ))
                        .into());
                    }
                    out.extend(q.iter().map(|&v| v as f32));
                }
                StatePart::Gripper | StatePart::GripperWidthM => {
                    let w = obs.gripper_width_m.as_ref().ok_or_else(|| {
                        PolicyError::MissingObservation("a gripper width reading".into())
                    })?;
                    let v = if *part == StatePart::Gripper {
                        (w.value / self.max_width_m).clamp(0.0, 1.0)
                    } else {
                        w.value
                    };
                    out.push(v as f32);
                }
            }
        }
        if let Some(i) = out.iter().position(|v| !v.is_finite()) {
            return Err(PolicyError::MissingObservation(format!(
                "a finite state (element {i} is {})",
                out[i]
            ))
            .into());
        }
        Ok(out)
    }

    /// The frame as `fastumi export zarr` stores it (centre crop, resize, RGB), in the
    /// spec's layout and type.
    pub fn image(&self, frame: &Frame) -> Result<NdArray> {
        let Some(spec) = &self.spec.image else {
            return Err(PolicyError::config("policy config", "no [image] section").into());
        };
        let order = match frame.format {
            PixelFormat::Bgr8 => ChannelOrder::Bgr,
            PixelFormat::Rgb8 => ChannelOrder::Rgb,
            other => {
                return Err(PolicyError::MissingObservation(format!(
                    "an RGB or BGR camera frame (got {other:?}; set the camera to bgr8 or rgb8)"
                ))
                .into());
            }
        };
        frame.validate()?;
        let mut hwc = center_crop_resize(&frame.data, frame.width, frame.height, spec.size)?;
        convert_order(&mut hwc, order, ChannelOrder::Rgb);
        let s = spec.size as usize;
        let (shape, bytes) = match spec.layout {
            ImageLayout::Hwc => (vec![s, s, 3], hwc),
            ImageLayout::Chw => {
                let mut chw = vec![0u8; hwc.len()];
                for (p, px) in hwc.chunks_exact(3).enumerate() {
                    for c in 0..3 {
                        chw[c * s * s + p] = px[c];
                    }
                }
                (vec![3, s, s], chw)
            }
        };
        Ok(match spec.dtype {
            ImageDType::U8 => NdArray::from_u8(shape, bytes),
            ImageDType::F32 => {
                let f: Vec<f32> = bytes.iter().map(|&b| b as f32 / 255.0).collect();
                NdArray::from_f32(shape, &f)
            }
        })
    }

    /// The chunk that `values` (shape `shape`: `[H, D]`, or `[1, H, D]` with a batch
    /// dimension) means, for the observation it answers.
    pub fn chunk(&self, obs: &Observation, values: &[f64], shape: &[usize]) -> Result<ActionChunk> {
        let want_d = self.spec.action_columns(self.dof);
        let (h, d) = match shape {
            [h, d] => (*h, *d),
            [1, h, d] => (*h, *d),
            other => {
                return Err(PolicyError::bad(format!(
                    "actions of shape {other:?}: want (horizon, {want_d}) or (1, horizon, {want_d})"
                ))
                .into());
            }
        };
        if d != want_d || h == 0 || values.len() != h * d {
            return Err(PolicyError::bad(format!(
                "actions of shape {shape:?} ({} values): the {:?} layout for {} joints needs (horizon >= 1, {want_d})",
                values.len(),
                self.spec.action.layout,
                self.dof
            ))
            .into());
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(PolicyError::bad(format!(
                "action {} column {} is {}",
                i / d,
                i % d,
                values[i]
            ))
            .into());
        }
        let rows: Vec<&[f64]> = values
            .chunks_exact(d)
            .take(self.spec.action.max_steps.unwrap_or(usize::MAX))
            .collect();
        let observed_at = obs.time();
        let step = 1.0 / self.spec.rate_hz;
        let at = |k: usize| observed_at + Duration::from_secs_f64(k as f64 * step);
        let width = |row: &[f64]| row[d - 1] * self.max_width_m;
        let obs_tcp = obs.tcp.value;
        let mut actions = Vec::with_capacity(rows.len());
        let mut reference = None;
        match self.spec.action.layout {
            ActionLayout::Tcp => {
                for (k, row) in rows.iter().enumerate() {
                    actions.push(Action {
                        at: at(k),
                        target: Target::AbsoluteTcp(pose_of(row, k)?),
                        gripper_width_m: width(row),
                    });
                }
            }
            ActionLayout::RelTcpWindow => {
                reference = Some(obs_tcp);
                for (k, row) in rows.iter().enumerate() {
                    actions.push(Action {
                        at: at(k),
                        target: Target::RelativeTcp(pose_of(row, k)?),
                        gripper_width_m: width(row),
                    });
                }
            }
            ActionLayout::RelTcp => {
                // Row k steps from pose k to pose k + 1; pose 0 is the observed TCP.
                let mut current = obs_tcp;
                for (k, row) in rows.iter().enumerate() {
                    let s = pose_of(row, k)?;
                    current = Isometry3::from_parts(
                        Translation3::from(current.translation.vector + s.translation.vector),
                        current.rotation * s.rotation,
                    );
                    // The gripper column belongs to the row's own step: pose k + 1 takes
                    // the next row's, the last the last row's.
                    let w = rows.get(k + 1).map(|r| width(r)).unwrap_or(width(row));
                    actions.push(Action {
                        at: at(k + 1),
                        target: Target::AbsoluteTcp(current),
                        gripper_width_m: w,
                    });
                }
            }
            ActionLayout::Joint => {
                for (k, row) in rows.iter().enumerate() {
                    actions.push(Action {
                        at: at(k),
                        target: Target::Joints(row[..self.dof].to_vec()),
                        gripper_width_m: width(row),
                    });
                }
            }
        }
        let chunk = ActionChunk {
            observed_at,
            reference,
            actions,
        };
        chunk.validate(self.dof)?;
        Ok(chunk)
    }
}

/// A pose from `[x, y, z, qx, qy, qz, qw, ..]`, the quaternion renormalized.
fn pose_of(row: &[f64], k: usize) -> Result<Pose> {
    let q = Quaternion::new(row[6], row[3], row[4], row[5]);
    let n = q.norm();
    if (n - 1.0).abs() > QUATERNION_NORM_SLACK {
        return Err(PolicyError::bad(format!(
            "action {k}: quaternion norm {n:.4} is no rotation (want 1 within {QUATERNION_NORM_SLACK}; order qx, qy, qz, qw)"
        ))
        .into());
    }
    Ok(Isometry3::from_parts(
        Translation3::new(row[0], row[1], row[2]),
        UnitQuaternion::new_normalize(q),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{ActionSpec, ImageSpec};
    use bytes::Bytes;
    use fastumi_sdk::clock::Timestamp;
    use fastumi_sdk::device::{JointState, Stamped};
    use fastumi_sdk::geometry::pose_from_xyz_rpy;

    fn obs(tcp: Pose) -> Observation {
        let t = Timestamp::from_secs_f64(1.0);
        Observation {
            joints: Stamped::new(
                t,
                JointState {
                    positions: vec![0.1; 6],
                    velocities: None,
                },
            ),
            tcp: Stamped::new(t, tcp),
            gripper_width_m: Some(Stamped::new(t, 0.04)),
            frame: None,
        }
    }

    fn spec(layout: ActionLayout) -> PolicySpec {
        PolicySpec {
            action: ActionSpec {
                key: "actions".into(),
                layout,
                max_steps: None,
            },
            ..PolicySpec::onnx_default()
        }
    }

    #[test]
    fn nan_wrong_shapes_and_non_rotations_are_refused_by_name() {
        let a = Adapter::new(spec(ActionLayout::Tcp), 6, 0.08).unwrap();
        let o = obs(Pose::identity());
        let mut row = [0.3, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0, 0.5];
        assert!(a.chunk(&o, &row, &[1, 8]).is_ok());
        row[2] = f64::NAN;
        let e = a.chunk(&o, &row, &[1, 8]).unwrap_err().to_string();
        assert!(e.contains("action 0 column 2 is NaN"), "{e}");
        let e = a.chunk(&o, &[0.0; 14], &[2, 7]).unwrap_err().to_string();
        assert!(e.contains("(horizon >= 1, 8)"), "{e}");
        let e = a
            .chunk(&o, &[0.0; 8], &[1, 1, 1, 8])
            .unwrap_err()
            .to_string();
        assert!(e.contains("shape [1, 1, 1, 8]"), "{e}");
        let zero_q = [0.3, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.5];
        let e = a.chunk(&o, &zero_q, &[1, 8]).unwrap_err().to_string();
        assert!(e.contains("quaternion norm"), "{e}");
    }

    #[test]
    fn frames_are_cropped_resized_and_reordered_as_the_export_does() {
        let mut s = spec(ActionLayout::Tcp);
        s.image = Some(ImageSpec {
            key: "image".into(),
            size: 4,
            layout: ImageLayout::Chw,
            dtype: ImageDType::U8,
        });
        let a = Adapter::new(s, 6, 0.08).unwrap();
        // 6x4 BGR: blue in the left and right columns (cropped away), red in the middle.
        let mut data = Vec::new();
        for _y in 0..4 {
            for x in 0..6 {
                data.extend_from_slice(if x == 0 || x == 5 {
                    &[255, 0, 0]
                } else {
                    &[0, 0, 200]
                });
            }
        }
        let f = Frame {
            width: 6,
            height: 4,
            format: PixelFormat::Bgr8,
            sequence: 0,
            data: Bytes::from(data.clone()),
        };
        let img = a.image(&f).unwrap();
        assert_eq!(img.shape, vec![3, 4, 4]);
        // Channel 0 (red) is 200 everywhere, blue (channel 2) is 0: the crop took the centre.
        assert!(img.data[..16].iter().all(|&v| v == 200));
        assert!(img.data[32..].iter().all(|&v| v == 0));
        let mut want = center_crop_resize(&data, 6, 4, 4).unwrap();
        convert_order(&mut want, ChannelOrder::Bgr, ChannelOrder::Rgb);
        assert_eq!(img.data[0], want[0]);
        let gray = Frame {
            format: PixelFormat::Gray8,
            ..f
        };
        assert!(a.image(&gray).unwrap_err().to_string().contains("Gray8"));
    }

    #[test]
    fn relative_window_actions_are_relative_to_the_observed_tcp() {
        let a = Adapter::new(spec(ActionLayout::RelTcpWindow), 6, 0.08).unwrap();
        let here = pose_from_xyz_rpy([0.4, 0.0, 0.3], [std::f64::consts::PI, 0.0, 0.0]);
        let c = a
            .chunk(
                &obs(here),
                &[0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0],
                &[1, 8],
            )
            .unwrap();
        assert_eq!(c.reference, Some(here));
        assert!((c.actions[0].gripper_width_m - 0.08).abs() < 1e-12);
        let Target::RelativeTcp(rel) = &c.actions[0].target else {
            panic!("{:?}", c.actions[0])
        };
        // 1 cm along the TCP's own x, which is base +x for a TCP rolled by pi.
        let abs = here * rel;
        assert!((abs.translation.vector.x - 0.41).abs() < 1e-12);
    }
}
