//! The Franka Hand's settings (the `[gripper.settings]` table of a rig file).

use serde::{Deserialize, Serialize};

use fastumi_core::{Error, GripperProfile, Result};

/// Settings of [`FrankaHand`](crate::FrankaHand).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrankaHandConfig {
    /// The control box's address, `host` or `host:port` (port 1338 when left out).
    /// Default `127.0.0.1` (franka-sim).
    pub address: String,
    /// A shipped profile name (`franka-hand`) or the path of a profile file.
    pub profile: String,
    /// Finger speed when a command gives none (m/s).
    pub speed_mps: f64,
    /// Grasp force when `grasp` is asked for without one (N).
    pub grasp_force_n: f64,
    /// How far inside the commanded width a grasped object may be (m).
    pub epsilon_inner_m: f64,
    /// How far outside the commanded width a grasped object may be (m).
    pub epsilon_outer_m: f64,
    /// Time allowed for connecting (s).
    pub connect_timeout_s: f64,
    /// Time allowed for one homing, move or grasp to finish (s).
    pub command_timeout_s: f64,
    /// The longest silence of the gripper's state stream before `width` fails (s).
    pub state_timeout_s: f64,
}

impl Default for FrankaHandConfig {
    fn default() -> Self {
        FrankaHandConfig {
            address: "127.0.0.1".into(),
            profile: "franka-hand".into(),
            speed_mps: 0.05,
            grasp_force_n: 20.0,
            epsilon_inner_m: 0.005,
            epsilon_outer_m: 0.005,
            connect_timeout_s: 5.0,
            command_timeout_s: 10.0,
            state_timeout_s: 1.5,
        }
    }
}

/// The Hand's continuous grasp force, Franka's published figure (N).
pub const MAX_CONTINUOUS_FORCE_N: f64 = 70.0;

impl FrankaHandConfig {
    /// Reads settings from TOML text.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self> {
        let c: FrankaHandConfig =
            toml::from_str(text).map_err(|e| Error::config(source_name, e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Reads a rig's `[gripper]` section whose backend is `franka-hand`.
    pub fn from_rig_section(g: &fastumi_core::DeviceSection) -> Result<Self> {
        if g.backend != "franka-hand" {
            return Err(Error::config(
                "[gripper]",
                format!("gripper backend is {:?}, not \"franka-hand\"", g.backend),
            ));
        }
        let c: FrankaHandConfig = g.settings_as("gripper")?;
        c.validate()?;
        Ok(c)
    }

    /// The profile this names: a shipped one, or a file; a path that does not exist but
    /// names a shipped profile file (`grippers/profiles/franka-hand.toml` read from another
    /// directory) is the shipped profile.
    pub fn load_profile(&self) -> Result<GripperProfile> {
        let path = std::path::Path::new(&self.profile);
        if GripperProfile::built_in_names().contains(&self.profile.as_str()) {
            return GripperProfile::by_name(&self.profile);
        }
        if path.is_file() {
            return GripperProfile::load(path);
        }
        if let Some(stem) = path.file_stem().and_then(|s| s.to_str()) {
            if GripperProfile::built_in_names().contains(&stem) {
                return GripperProfile::by_name(stem);
            }
        }
        Err(Error::config(
            "Franka Hand settings",
            format!(
                "profile {:?} is neither a shipped profile ({}) nor a file",
                self.profile,
                GripperProfile::built_in_names().join(", ")
            ),
        ))
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<()> {
        let bad = |detail: String| Err(Error::config("Franka Hand settings", detail));
        if self.address.trim().is_empty() {
            return bad("address is empty".into());
        }
        if !(self.grasp_force_n.is_finite()
            && self.grasp_force_n > 0.0
            && self.grasp_force_n <= MAX_CONTINUOUS_FORCE_N)
        {
            return bad(format!(
                "grasp_force_n = {} must lie in (0, {MAX_CONTINUOUS_FORCE_N}]",
                self.grasp_force_n
            ));
        }
        for (name, v, hi) in [
            ("speed_mps", self.speed_mps, 0.2),
            ("epsilon_inner_m", self.epsilon_inner_m, 0.08),
            ("epsilon_outer_m", self.epsilon_outer_m, 0.08),
            ("connect_timeout_s", self.connect_timeout_s, 60.0),
            ("command_timeout_s", self.command_timeout_s, 60.0),
            ("state_timeout_s", self.state_timeout_s, 60.0),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return bad(format!("{name} = {v} must lie in (0, {hi}]"));
            }
        }
        Ok(())
    }

    /// `host:port` with the gripper port added when missing.
    pub fn socket_address(&self) -> String {
        let a = self.address.trim();
        let has_port = match a.strip_prefix('[') {
            Some(rest) => rest.contains("]:"),
            None => a.matches(':').count() == 1,
        };
        if has_port {
            a.to_string()
        } else if a.contains(':') && !a.starts_with('[') {
            format!("[{a}]:1338")
        } else {
            format!("{a}:1338")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checked_in_rig_file_parses() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../examples/rigs/fr3-franka-hand.toml"
        );
        let rig = fastumi_sdk::RigConfig::load(std::path::Path::new(path)).unwrap();
        let c = FrankaHandConfig::from_rig_section(rig.gripper.as_ref().unwrap()).unwrap();
        assert_eq!(c.socket_address(), "172.16.0.2:1338");
        let p = c.load_profile().unwrap();
        assert_eq!(p.name, "franka-hand");
        assert_eq!(p.max_width_m, 0.08);
    }

    #[test]
    fn bad_settings_are_named() {
        let e = FrankaHandConfig::from_toml_str("grasp_force_n = 500.0", "t").unwrap_err();
        assert!(e.to_string().contains("grasp_force_n"), "{e}");
        let e = FrankaHandConfig::from_toml_str("force = 1.0", "t").unwrap_err();
        assert!(e.to_string().contains("force"), "{e}");
        let c = FrankaHandConfig {
            profile: "no-such-hand".into(),
            ..Default::default()
        };
        assert!(c.load_profile().is_err());
    }
}
