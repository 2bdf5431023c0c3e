//! Synthetic T265 recordings, written by librealsense itself: a software device with a
//! "Tracking Module" pose stream, recorded to a ROS1 `.bag` (LZ4) by `rs2_create_record_device_ex`.
//! The poses are a plausible demonstration: the SDK's simulated pick-and-place
//! ([`fastumi_sdk::sim::Scenario`], already in T265 axes) sampled at 200 Hz.
//!
//! This module needs the SDK's simulator, hence the `fixtures` feature.

use std::path::{Path, PathBuf};

use fastumi_sdk::sim::{Scenario, ScenarioConfig};

use crate::error::RealsenseError;
use crate::ffi::{BagWriter, DOMAIN_GLOBAL_TIME, Library, RawPose, RawQuaternion, RawVector};

/// One pose as it goes into the recording.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticPose {
    /// Its frame number (gaps are allowed: they play back as drops).
    pub frame_number: i32,
    /// Device time (ms, GLOBAL_TIME like a live T265).
    pub timestamp_ms: f64,
    /// The pose.
    pub pose: RawPose,
}

/// A device-time origin like a T265's GLOBAL_TIME (host-synchronized milliseconds).
pub const START_MS: f64 = 1_765_000_000_000.0;

/// The name the synthetic recordings give their device.
pub const DEVICE_NAME: &str = "Intel RealSense T265 (synthetic)";

fn v(x: nalgebra::Vector3<f64>) -> RawVector {
    RawVector {
        x: x.x as f32,
        y: x.y as f32,
        z: x.z as f32,
    }
}

/// `duration_s` of the simulated demonstration at `rate_hz`, frame numbers from 1, device
/// time from [`START_MS`], tracker confidence High and the mapper's cycling 0..=3 (so a
/// reader that mixes the two up is caught).
pub fn demo_stream(scenario: &ScenarioConfig, rate_hz: f64, duration_s: f64) -> Vec<SyntheticPose> {
    let s = Scenario::new(scenario.clone());
    let n = (duration_s * rate_hz).round().max(0.0) as usize;
    let dt = 1.0 / rate_hz;
    (0..n)
        .map(|i| {
            let t = i as f64 * dt;
            let p = s.pose_at(t);
            let q = p.rotation.quaternion().coords;
            let (vel, ang) = s.velocity_at(t);
            let (vel2, ang2) = s.velocity_at(t + dt);
            SyntheticPose {
                frame_number: i as i32 + 1,
                timestamp_ms: START_MS + (i as f64 * 1000.0 / rate_hz),
                pose: RawPose {
                    translation: v(p.translation.vector),
                    velocity: v(vel),
                    acceleration: v((vel2 - vel) / dt),
                    rotation: RawQuaternion {
                        x: q.x as f32,
                        y: q.y as f32,
                        z: q.z as f32,
                        w: q.w as f32,
                    },
                    angular_velocity: v(ang),
                    angular_acceleration: v((ang2 - ang) / dt),
                    tracker_confidence: 3,
                    mapper_confidence: (i % 4) as u32,
                },
            }
        })
        .collect()
}

/// Writes `poses` to `path` at a nominal `fps`, raising a relocalization notification just
/// before each pose whose index is in `relocalize_before`.
pub fn write_bag(
    lib: &Library,
    path: &Path,
    fps: i32,
    poses: &[SyntheticPose],
    relocalize_before: &[usize],
) -> Result<PathBuf, RealsenseError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| RealsenseError::Config {
            key: "fixture path",
            detail: format!("creating {}: {e}", dir.display()),
        })?;
    }
    let mut w = BagWriter::create(lib, path, fps, DEVICE_NAME)?;
    for (i, p) in poses.iter().enumerate() {
        if relocalize_before.contains(&i) {
            w.notify_relocalization(&format!(
                "synthetic relocalization before frame {}",
                p.frame_number
            ))?;
        }
        w.write_pose(&p.pose, p.timestamp_ms, DOMAIN_GLOBAL_TIME, p.frame_number)?;
    }
    w.finish()
}
