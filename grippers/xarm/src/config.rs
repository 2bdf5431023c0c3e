//! Settings of the `xarm-gripper` backend.

use std::time::Duration;

use fastumi_core::{Error, Result};
use serde::{Deserialize, Serialize};

/// Settings of the xArm Gripper.
///
/// ```toml
/// [gripper]
/// backend = "xarm-gripper"
/// [gripper.settings]
/// profile = "xarm-gripper"   # shipped name, or a profile TOML path
/// ```
///
/// With an xArm arm in the rig the gripper uses the arm's connection and `host` is not
/// needed; `host`/`port` are for a gripper driven without the arm backend.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct XArmGripperConfig {
    /// A shipped profile name or the path of a profile TOML file.
    #[serde(default = "default_profile")]
    pub profile: String,
    /// Position register value when fully open (`max_width_m`).
    #[serde(default = "default_open")]
    pub open_position: i32,
    /// Position register value with the fingertips touching.
    #[serde(default = "default_closed")]
    pub closed_position: i32,
    /// Speed register value used when a command gives no speed.
    #[serde(default = "default_speed")]
    pub default_speed: u16,
    /// Speed register value that corresponds to the profile's `max_speed_mps`.
    #[serde(default = "default_max_speed")]
    pub max_speed: u16,
    /// Check (and if needed set) the tool RS-485 to the gripper's 2 Mbaud on activation,
    /// as the vendor SDK does.
    #[serde(default = "default_true")]
    pub check_baud: bool,
    /// Controller address, only for a gripper used without the arm backend.
    #[serde(default)]
    pub host: Option<String>,
    /// Controller command port, only with `host`.
    #[serde(default = "default_port")]
    pub port: u16,
    /// Reply timeout for the stand-alone connection (s).
    #[serde(default = "default_reply_timeout")]
    pub reply_timeout_s: f64,
}

fn default_profile() -> String {
    "xarm-gripper".into()
}
fn default_open() -> i32 {
    850
}
fn default_closed() -> i32 {
    0
}
fn default_speed() -> u16 {
    1500
}
fn default_max_speed() -> u16 {
    5000
}
fn default_true() -> bool {
    true
}
fn default_port() -> u16 {
    502
}
fn default_reply_timeout() -> f64 {
    0.5
}

impl Default for XArmGripperConfig {
    fn default() -> Self {
        XArmGripperConfig {
            profile: default_profile(),
            open_position: default_open(),
            closed_position: default_closed(),
            default_speed: default_speed(),
            max_speed: default_max_speed(),
            check_baud: true,
            host: None,
            port: default_port(),
            reply_timeout_s: default_reply_timeout(),
        }
    }
}

impl XArmGripperConfig {
    /// Checks the settings; errors name the key.
    pub fn validate(&self) -> Result<()> {
        if self.open_position == self.closed_position {
            return Err(Error::config(
                "xarm-gripper `open_position`",
                "must differ from closed_position",
            ));
        }
        if self.max_speed == 0 {
            return Err(Error::config("xarm-gripper `max_speed`", "must be > 0"));
        }
        if !(self.reply_timeout_s.is_finite() && self.reply_timeout_s > 0.0) {
            return Err(Error::config(
                "xarm-gripper `reply_timeout_s`",
                format!("must be finite and > 0, got {}", self.reply_timeout_s),
            ));
        }
        Ok(())
    }

    /// The reply timeout.
    pub fn reply_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.reply_timeout_s)
    }

    /// The opening (m) at a position register value, clipped to `[0, max_width_m]`.
    pub fn width_m(&self, position: i32, max_width_m: f64) -> f64 {
        let span = f64::from(self.open_position) - f64::from(self.closed_position);
        let w = max_width_m * (f64::from(position) - f64::from(self.closed_position)) / span;
        w.clamp(0.0, max_width_m)
    }

    /// The position register value for an opening of `width_m`.
    pub fn position_for(&self, width_m: f64, max_width_m: f64) -> i32 {
        let f = (width_m / max_width_m).clamp(0.0, 1.0);
        let span = f64::from(self.open_position) - f64::from(self.closed_position);
        (f64::from(self.closed_position) + f * span).round() as i32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_map_to_metres_over_the_calibrated_range() {
        let c = XArmGripperConfig::default();
        assert_eq!(c.position_for(0.085, 0.085), 850);
        assert_eq!(c.position_for(0.0, 0.085), 0);
        assert_eq!(c.position_for(0.0425, 0.085), 425);
        assert!((c.width_m(425, 0.085) - 0.0425).abs() < 1e-12);
        assert_eq!(c.width_m(900, 0.085), 0.085);
        assert_eq!(c.width_m(-5, 0.085), 0.0);
        let e = toml::from_str::<XArmGripperConfig>("profil = \"x\"\n").unwrap_err();
        assert!(e.to_string().contains("profil"), "{e}");
    }
}
