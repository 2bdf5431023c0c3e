//! Rig files: which tracker, camera, arm and gripper a rig uses, and their settings.
//!
//! A rig file is TOML. Each device is a section with a `backend` name and a `settings` table
//! that the backend parses into its own struct (with `deny_unknown_fields`, so a misspelt
//! key is an error that names it):
//!
//! ```toml
//! name = "bench-sim"
//!
//! [tracker]
//! backend = "sim"
//! [tracker.settings]
//! rate_hz = 200.0
//!
//! [camera]
//! backend = "sim"
//! [camera.settings]
//! width = 1920
//! height = 1080
//! ```
//!
//! The core knows no backend by name: the `fastumi` command keeps the registry that turns
//! `backend = "xarm"` into a device, and integrators can do the same in their own programs.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::sim::{ScenarioConfig, SimRigConfig};

pub use fastumi_core::device::DeviceSection;

/// A whole rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigConfig {
    /// A name for the rig, stored in every episode.
    #[serde(default = "default_name")]
    pub name: String,
    /// The pose tracker.
    #[serde(default = "sim_section")]
    pub tracker: DeviceSection,
    /// The camera.
    #[serde(default = "sim_section")]
    pub camera: DeviceSection,
    /// The arm, for execution.
    #[serde(default)]
    pub arm: Option<DeviceSection>,
    /// The gripper, for execution.
    #[serde(default)]
    pub gripper: Option<DeviceSection>,
    /// The scripted demonstration simulated devices observe.
    #[serde(default)]
    pub scenario: Option<ScenarioConfig>,
    /// Tracker -> robot base frames (`fastumi convert` / `fastumi export zarr`,
    /// docs/frames.md).
    #[serde(default)]
    pub frames: Option<crate::frames::FramesConfig>,
    /// The gripper-width calibration `fastumi calibrate-width` saves (docs/gripper-width.md).
    #[serde(default)]
    pub gripper_width: Option<crate::aruco::width::WidthCalibration>,
    /// Device latencies the collection loop corrects (`fastumi calibrate-latency` writes
    /// the camera's; docs/camera.md).
    #[serde(default)]
    pub timing: Option<TimingConfig>,
}

/// `[timing]`: how late each device stamps what it measured, subtracted from its stamps
/// by the collection loop.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimingConfig {
    /// Camera frames: stamp minus the moment the image was taken (s). UMI measured about
    /// 0.125 s for a GoPro through an HDMI capture card.
    pub camera_latency_s: f64,
    /// Tracker poses: stamp minus the moment measured (s).
    pub tracker_latency_s: f64,
}

impl TimingConfig {
    /// Checks both are finite and within (-1, 2) s.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("camera_latency_s", self.camera_latency_s),
            ("tracker_latency_s", self.tracker_latency_s),
        ] {
            if !(v.is_finite() && v > -1.0 && v < 2.0) {
                return Err(Error::config(
                    "[timing]",
                    format!("{name} = {v}: expected a latency between -1 and 2 s"),
                ));
            }
        }
        Ok(())
    }
}

fn default_name() -> String {
    "unnamed-rig".into()
}

fn sim_section() -> DeviceSection {
    DeviceSection::new("sim")
}

impl Default for RigConfig {
    /// The all-simulated rig.
    fn default() -> Self {
        RigConfig {
            name: "sim".into(),
            tracker: sim_section(),
            camera: sim_section(),
            arm: Some(sim_section()),
            gripper: Some(sim_section()),
            scenario: None,
            frames: None,
            gripper_width: None,
            timing: None,
        }
    }
}

impl RigConfig {
    /// Parses a rig from TOML text; `source_name` names it in errors.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self> {
        let rig: RigConfig =
            toml::from_str(text).map_err(|e| Error::config(source_name, e.to_string()))?;
        if let Some(t) = &rig.timing {
            t.validate()?;
        }
        Ok(rig)
    }

    /// Reads a rig file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io("reading", path, e))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }
}

// Reading a rig file into the simulated devices' settings is the rig file's business: the
// simulators know nothing of rig files (so `sim` does not import `config`).
impl SimRigConfig {
    /// The simulated parts of a rig file: each device whose backend is `sim` takes its
    /// settings from the file, the others keep their defaults.
    pub fn from_rig(rig: &RigConfig) -> Result<Self> {
        let mut c = SimRigConfig {
            scenario: rig.scenario.clone().unwrap_or_default(),
            ..Default::default()
        };
        if rig.tracker.backend == "sim" {
            c.tracker = rig.tracker.settings_as("tracker")?;
        }
        if rig.camera.backend == "sim" {
            c.camera = rig.camera.settings_as("camera")?;
        }
        if let Some(arm) = rig.arm.as_ref().filter(|a| a.backend == "sim") {
            c.arm = arm.settings_as("arm")?;
        }
        Ok(c)
    }
}

/// A rig file's text with `camera_latency_s` in `[timing]` replaced by `line` (a whole
/// `camera_latency_s = ...` line): the section or key is added when missing, every other
/// line is kept as it was, comments included.
pub fn set_camera_latency_line(text: &str, line: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let is_key = |l: &str| {
        l.trim_start()
            .strip_prefix("camera_latency_s")
            .is_some_and(|rest| rest.trim_start().starts_with('='))
    };
    let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    match lines.iter().position(|l| l.trim() == "[timing]") {
        Some(h) => {
            let end = lines[h + 1..]
                .iter()
                .position(|l| l.trim_start().starts_with('['))
                .map_or(lines.len(), |i| h + 1 + i);
            match (h + 1..end).find(|&i| is_key(lines[i])) {
                Some(i) => out[i] = line.to_string(),
                None => out.insert(h + 1, line.to_string()),
            }
        }
        None => {
            if out.last().is_some_and(|l| !l.trim().is_empty()) {
                out.push(String::new());
            }
            out.push("[timing]".into());
            out.push(line.to_string());
        }
    }
    let mut text = out.join("\n");
    text.push('\n');
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_parses_is_checked_and_the_latency_line_is_set_in_place() {
        let rig = RigConfig::from_toml_str("[timing]\ncamera_latency_s = 0.125\n", "t").unwrap();
        assert_eq!(rig.timing.unwrap().camera_latency_s, 0.125);
        let e = RigConfig::from_toml_str("[timing]\ncamera_latency_s = 5.0\n", "t").unwrap_err();
        assert!(e.to_string().contains("camera_latency_s = 5"), "{e}");
        assert!(RigConfig::from_toml_str("[timing]\ncamera_lat = 0.1\n", "t").is_err());

        let line = "camera_latency_s = 0.1300  # calibrated";
        // Appended when missing.
        let t = set_camera_latency_line("name = \"r\"\n", line);
        assert_eq!(t, format!("name = \"r\"\n\n[timing]\n{line}\n"));
        // Replaced in place, the rest kept.
        let before = "# my rig\n[timing]\ntracker_latency_s = 0.0\ncamera_latency_s = 0.1 # old\n\n[camera]\nbackend = \"sim\"\n";
        let t = set_camera_latency_line(before, line);
        assert_eq!(t, before.replace("camera_latency_s = 0.1 # old", line));
        let rig = RigConfig::from_toml_str(&t, "t").unwrap();
        assert_eq!(rig.timing.unwrap().camera_latency_s, 0.13);
        // Added to a [timing] that lacks it, not to the next section.
        let t = set_camera_latency_line(
            "[timing]\ntracker_latency_s = 0.01\n[camera]\nbackend = \"sim\"\n",
            line,
        );
        let rig = RigConfig::from_toml_str(&t, "t").unwrap();
        assert_eq!(rig.timing.unwrap().camera_latency_s, 0.13);
        assert_eq!(rig.timing.unwrap().tracker_latency_s, 0.01);
    }
    use crate::sim::SimTrackerConfig;

    #[test]
    fn settings_parse_into_the_backend_struct() {
        let rig = RigConfig::from_toml_str(
            "name = \"t\"\n[tracker]\nbackend = \"sim\"\n[tracker.settings]\nrate_hz = 100.0\n",
            "t.toml",
        )
        .unwrap();
        let t: SimTrackerConfig = rig.tracker.settings_as("tracker").unwrap();
        assert_eq!(t.rate_hz, 100.0);
        assert_eq!(rig.camera.backend, "sim");
    }

    #[test]
    fn unknown_keys_are_errors_that_name_them() {
        let e = RigConfig::from_toml_str("nmae = \"t\"\n", "t.toml").unwrap_err();
        assert!(e.to_string().contains("nmae"), "{e}");
        let rig = RigConfig::from_toml_str(
            "[tracker]\nbackend = \"sim\"\n[tracker.settings]\nrate_hz_typo = 1.0\n",
            "t.toml",
        )
        .unwrap();
        let e = rig
            .tracker
            .settings_as::<SimTrackerConfig>("tracker")
            .unwrap_err();
        assert!(e.to_string().contains("rate_hz_typo"), "{e}");
        assert!(e.to_string().contains("[tracker.settings]"), "{e}");
    }
}
