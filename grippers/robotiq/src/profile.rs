//! Profiles of the Robotiq 2F-85 and 2F-140, and the map between the gripper's position
//! counts (0 open .. 255 closed) and the opening in metres.

use std::path::Path;

use fastumi_core::{Error, GripperProfile, Result};
use serde::{Deserialize, Serialize};

/// Name of the built-in 2F-85 profile.
pub const ROBOTIQ_2F85: &str = "robotiq-2f85";
/// Name of the built-in 2F-140 profile.
pub const ROBOTIQ_2F140: &str = "robotiq-2f140";

/// The Robotiq 2F-85 profile shipped in `grippers/profiles/robotiq-2f85.toml`.
pub fn robotiq_2f85() -> Result<GripperProfile> {
    GripperProfile::by_name(ROBOTIQ_2F85)
}

/// The Robotiq 2F-140 profile shipped in `grippers/profiles/robotiq-2f140.toml`.
pub fn robotiq_2f140() -> Result<GripperProfile> {
    GripperProfile::by_name(ROBOTIQ_2F140)
}

/// A shipped profile name (`robotiq-2f85`, `robotiq-2f140`, or any other of
/// [`GripperProfile::built_in_names`]) or the path of a profile TOML file (the
/// `grippers/profiles/` format, provenance included).
pub fn resolve_profile(name_or_path: &str) -> Result<GripperProfile> {
    if GripperProfile::built_in_names().contains(&name_or_path) {
        return GripperProfile::by_name(name_or_path);
    }
    if !Path::new(name_or_path).exists() {
        return Err(Error::config(
            "robotiq profile",
            format!(
                "`{name_or_path}` is neither a shipped profile ({}) nor an existing file",
                GripperProfile::built_in_names().join(", ")
            ),
        ));
    }
    GripperProfile::load(name_or_path)
}

/// The position counts the fingers reach when fully open and fully closed (no object).
///
/// The gripper calibrates itself to 0..255 against its mechanical stops on activation, but
/// with fingers fitted a 2F-85 reaches only about 3 (open) and 230 (closed), per Robotiq's
/// knowledge base; [`RobotiqGripper::calibrate`](crate::RobotiqGripper::calibrate) measures
/// them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderRange {
    /// Counts at the widest opening (`max_width_m`).
    pub open_count: u8,
    /// Counts with the fingertips touching (width 0).
    pub closed_count: u8,
}

impl Default for EncoderRange {
    /// Robotiq's typical figures for a 2F-85 with its standard fingers.
    fn default() -> Self {
        EncoderRange {
            open_count: 3,
            closed_count: 230,
        }
    }
}

impl EncoderRange {
    /// Checks that the range is usable.
    pub fn validate(&self) -> Result<()> {
        if self.closed_count > self.open_count {
            Ok(())
        } else {
            Err(Error::config(
                "robotiq encoder range",
                format!(
                    "closed_count ({}) must be greater than open_count ({})",
                    self.closed_count, self.open_count
                ),
            ))
        }
    }

    fn span(&self) -> f64 {
        f64::from(self.closed_count.saturating_sub(self.open_count).max(1))
    }

    /// The opening (m) at position `count`, clipped to `[0, max_width_m]`.
    pub fn width_m(&self, count: u8, max_width_m: f64) -> f64 {
        let closed_by = f64::from(self.closed_count) - f64::from(count);
        (max_width_m * closed_by / self.span()).clamp(0.0, max_width_m)
    }

    /// The position request (counts) for an opening of `width_m`.
    pub fn count_for(&self, width_m: f64, max_width_m: f64) -> u8 {
        let w = width_m.clamp(0.0, max_width_m);
        let c = f64::from(self.closed_count) - w / max_width_m * self.span();
        c.round().clamp(0.0, 255.0) as u8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_profiles_resolve_by_name_and_path() {
        assert_eq!(robotiq_2f85().unwrap().max_width_m, 0.085);
        assert_eq!(robotiq_2f140().unwrap().max_width_m, 0.140);
        assert_eq!(
            resolve_profile("robotiq-2f140").unwrap(),
            robotiq_2f140().unwrap()
        );
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../profiles/robotiq-2f85.toml");
        assert_eq!(resolve_profile(path).unwrap(), robotiq_2f85().unwrap());
        let e = resolve_profile("no-such-profile").unwrap_err();
        assert!(e.to_string().contains("no-such-profile"), "{e}");
    }

    #[test]
    fn counts_and_widths_round_trip_within_one_count() {
        let r = EncoderRange::default();
        let max = 0.085;
        assert_eq!(r.count_for(max, max), 3);
        assert_eq!(r.count_for(0.0, max), 230);
        assert_eq!(r.width_m(3, max), max);
        assert_eq!(r.width_m(230, max), 0.0);
        // Beyond the calibrated stops the width clips instead of going negative.
        assert_eq!(r.width_m(255, max), 0.0);
        assert_eq!(r.width_m(0, max), max);
        let step = max / 227.0;
        for mm in 0..=85 {
            let w = f64::from(mm) / 1000.0;
            let back = r.width_m(r.count_for(w, max), max);
            assert!((back - w).abs() <= step / 2.0 + 1e-12, "{w} -> {back}");
        }
        assert!(
            EncoderRange {
                open_count: 10,
                closed_count: 10
            }
            .validate()
            .is_err()
        );
    }
}
