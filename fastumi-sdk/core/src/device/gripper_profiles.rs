//! Gripper profiles as TOML files (`grippers/profiles/*.toml`), each value with its
//! provenance: measured or estimated, and from what.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::GripperProfile;
use crate::error::{Error, Result};

/// Whether a profile value was measured or estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ValueStatus {
    /// Measured on hardware.
    Measured,
    /// Estimated (from a paper, a datasheet, a public script, geometry).
    Estimated,
}

/// Where one value came from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// Measured or estimated.
    pub status: ValueStatus,
    /// From what.
    pub source: String,
}

/// A profile file: the profile and the provenance of each of its numbers, keyed by field
/// (`max_width_m`, `compensation.d_close_m`, ...).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperProfileFile {
    /// The profile.
    pub profile: GripperProfile,
    /// Provenance per field.
    pub provenance: BTreeMap<String, Provenance>,
}

/// The numeric fields every profile file must give a provenance for.
pub const PROFILE_FIELDS: [&str; 7] = [
    "max_width_m",
    "flange_to_tcp_m",
    "max_speed_mps",
    "max_command_rate_hz",
    "compensation.d_open_m",
    "compensation.d_close_m",
    "compensation.w_max_m",
];

/// The profiles that ship with the SDK, by name.
const BUILT_IN: [(&str, &str); 5] = [
    (
        "handheld-parallel",
        include_str!("../../../../grippers/profiles/handheld-parallel.toml"),
    ),
    (
        "xarm-gripper",
        include_str!("../../../../grippers/profiles/xarm-gripper.toml"),
    ),
    (
        "robotiq-2f85",
        include_str!("../../../../grippers/profiles/robotiq-2f85.toml"),
    ),
    (
        "robotiq-2f140",
        include_str!("../../../../grippers/profiles/robotiq-2f140.toml"),
    ),
    (
        "franka-hand",
        include_str!("../../../../grippers/profiles/franka-hand.toml"),
    ),
];

impl GripperProfileFile {
    /// Parses a profile file; `source_name` names it in errors. Checks the numbers and that
    /// every value has a provenance.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self> {
        let f: GripperProfileFile =
            toml::from_str(text).map_err(|e| Error::config(source_name, e.to_string()))?;
        f.profile
            .validate()
            .map_err(|e| Error::config(source_name, e.to_string()))?;
        for field in PROFILE_FIELDS {
            match f.provenance.get(field) {
                Some(p) if !p.source.trim().is_empty() => {}
                _ => {
                    return Err(Error::config(
                        source_name,
                        format!("[provenance] has no source for {field}"),
                    ));
                }
            }
        }
        if let Some(extra) = f
            .provenance
            .keys()
            .find(|k| !PROFILE_FIELDS.contains(&k.as_str()))
        {
            return Err(Error::config(
                source_name,
                format!("[provenance] names an unknown field {extra}"),
            ));
        }
        Ok(f)
    }
}

impl GripperProfile {
    /// Reads a profile file (see `grippers/profiles/`).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io("reading", path, e))?;
        Ok(GripperProfileFile::from_toml_str(&text, &path.display().to_string())?.profile)
    }

    /// A profile shipped with the SDK: `handheld-parallel`, `xarm-gripper`, `robotiq-2f85`,
    /// `robotiq-2f140`, `franka-hand`.
    pub fn by_name(name: &str) -> Result<Self> {
        Ok(Self::built_in_file(name)?.profile)
    }

    /// The shipped profile file of that name, with provenance.
    pub fn built_in_file(name: &str) -> Result<GripperProfileFile> {
        let (_, text) = BUILT_IN.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            Error::config(
                "gripper profile",
                format!(
                    "no built-in profile {name:?}; known: {}",
                    Self::built_in_names().join(", ")
                ),
            )
        })?;
        GripperProfileFile::from_toml_str(text, &format!("built-in profile {name}"))
    }

    /// Names of the shipped profiles.
    pub fn built_in_names() -> Vec<&'static str> {
        BUILT_IN.iter().map(|(n, _)| *n).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_profile_file_parses_with_full_provenance() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../grippers/profiles");
        let mut seen = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let p = GripperProfile::load(&path).unwrap();
                assert_eq!(
                    path.file_stem().unwrap().to_str().unwrap(),
                    p.name,
                    "file name matches profile name"
                );
                // Loading by name gives the same profile as the file.
                assert_eq!(GripperProfile::by_name(&p.name).unwrap(), p);
                seen += 1;
            }
        }
        // Every file on disk is shipped, and every shipped profile has its file.
        assert_eq!(seen, BUILT_IN.len());
        let xarm = GripperProfile::by_name("xarm-gripper").unwrap();
        // The paper: about 1 cm over the stroke.
        let c = xarm.compensation;
        assert!((c.distance_m(0.0) - c.distance_m(c.w_max_m) - 0.01).abs() < 1e-12);
        assert_eq!(
            GripperProfile::by_name("handheld-parallel")
                .unwrap()
                .compensation
                .distance_m(0.0),
            0.0
        );
    }

    #[test]
    fn missing_provenance_and_unknown_names_are_errors() {
        let text = include_str!("../../../../grippers/profiles/xarm-gripper.toml");
        let cut: String = text
            .lines()
            .filter(|l| !l.starts_with("\"compensation.d_close_m\""))
            .collect::<Vec<_>>()
            .join("\n");
        let e = GripperProfileFile::from_toml_str(&cut, "cut.toml").unwrap_err();
        assert!(e.to_string().contains("compensation.d_close_m"), "{e}");
        let e = GripperProfile::by_name("nope").unwrap_err();
        assert!(e.to_string().contains("xarm-gripper"), "{e}");
    }
}
