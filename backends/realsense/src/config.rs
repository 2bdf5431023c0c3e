//! The `[tracker.settings]` of a rig whose tracker is `backend = "t265"`.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::error::RealsenseError;

/// Settings of [`T265Tracker`](crate::T265Tracker).
///
/// ```toml
/// [tracker]
/// backend = "t265"
/// [tracker.settings]
/// # library = "/opt/librealsense-2.53.1/lib/librealsense2.so"  # else FASTUMI_LIBREALSENSE, else the sonames
/// # bag = "recordings/demo.bag"    # play a recording instead of a live device
/// # serial = "905312110116"        # pin one of several T265s
/// pose_jumping = false             # continuous pose (the default)
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct T265Config {
    /// The librealsense to load (a path, or a soname the loader searches for). When
    /// unset: the `FASTUMI_LIBREALSENSE` environment variable, then the usual sonames.
    /// Relative paths (here and in `bag`) are relative to the command's working directory.
    pub library: Option<PathBuf>,
    /// Play this `.bag` recording instead of opening a device (not in real time, so no
    /// pose is dropped; delivery is paced by the poses' own timestamps).
    pub bag: Option<PathBuf>,
    /// Serial number of the T265 to open when several are connected.
    pub serial: Option<String>,
    /// `RS2_OPTION_ENABLE_MAPPING` (device default: on).
    pub mapping: bool,
    /// `RS2_OPTION_ENABLE_RELOCALIZATION` (device default: on; needs mapping).
    pub relocalization: bool,
    /// `RS2_OPTION_ENABLE_POSE_JUMPING` (device default: on). Off here: a relocalization
    /// then corrects the map without making the reported position jump.
    pub pose_jumping: bool,
    /// `RS2_OPTION_ENABLE_DYNAMIC_CALIBRATION` (device default: on).
    pub dynamic_calibration: bool,
    /// `RS2_OPTION_ENABLE_MAP_PRESERVATION` (device default: off): keep the map across a
    /// stop/start, so `reset()` keeps relocalizing against it.
    pub map_preservation: bool,
    /// Poses held between librealsense's thread and the reader (200 Hz: 4096 = 20 s). A
    /// live stream drops the oldest when full (seen as a frame-number gap); a recording
    /// waits instead.
    pub queue_capacity: usize,
    /// How long `next_sample` waits for a pose before reporting a timeout (s).
    pub timeout_s: f64,
    /// Recordings: deliver each pose no earlier than its stamp (device time from the first
    /// pose, on the rig clock), so a recording replays at its own rate beside live or
    /// simulated devices. Off: as fast as librealsense reads the file (offline work,
    /// benchmarks); the stamps are the same.
    pub pace_playback: bool,
}

impl Default for T265Config {
    fn default() -> Self {
        T265Config {
            library: None,
            bag: None,
            serial: None,
            mapping: true,
            relocalization: true,
            pose_jumping: false,
            dynamic_calibration: true,
            map_preservation: false,
            queue_capacity: 4096,
            timeout_s: 1.0,
            pace_playback: true,
        }
    }
}

impl T265Config {
    /// Refuses settings that cannot work, naming the key.
    pub fn validate(&self) -> Result<(), RealsenseError> {
        if self.queue_capacity == 0 || self.queue_capacity > 1 << 20 {
            return Err(RealsenseError::Config {
                key: "queue_capacity",
                detail: format!("{} must be 1..=1048576", self.queue_capacity),
            });
        }
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0 && self.timeout_s <= 3600.0) {
            return Err(RealsenseError::Config {
                key: "timeout_s",
                detail: format!("{} must be > 0 and at most an hour", self.timeout_s),
            });
        }
        if self.bag.is_some() && self.serial.is_some() {
            return Err(RealsenseError::Config {
                key: "serial",
                detail: "a serial pins a live device; it cannot be used with `bag`".into(),
            });
        }
        if self.relocalization && !self.mapping {
            return Err(RealsenseError::Config {
                key: "relocalization",
                detail: "relocalization needs mapping = true".into(),
            });
        }
        if (self.pose_jumping || self.map_preservation) && !self.mapping {
            return Err(RealsenseError::Config {
                key: if self.pose_jumping {
                    "pose_jumping"
                } else {
                    "map_preservation"
                },
                detail: "needs mapping = true".into(),
            });
        }
        Ok(())
    }
}
