//! Settings of the xArm backend, as they appear in a rig file's `[arm.settings]`.

use std::time::Duration;

use fastumi_core::{Error, Result};
use serde::{Deserialize, Serialize};

/// Which xArm. All speak the same protocol; they differ in axis count and limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum XArmModelKind {
    /// xArm 5 (5 axes).
    Xarm5,
    /// xArm 6 (6 axes).
    Xarm6,
    /// xArm 7 (7 axes).
    Xarm7,
    /// Lite 6 (6 axes, same controller protocol).
    Lite6,
}

impl XArmModelKind {
    /// Number of joints.
    pub fn axes(self) -> usize {
        match self {
            XArmModelKind::Xarm5 => 5,
            XArmModelKind::Xarm6 | XArmModelKind::Lite6 => 6,
            XArmModelKind::Xarm7 => 7,
        }
    }

    /// The arm-type number the controller reports (version string and rich report byte 145).
    pub fn arm_type(self) -> u8 {
        match self {
            XArmModelKind::Xarm5 => 5,
            XArmModelKind::Xarm6 => 6,
            XArmModelKind::Xarm7 => 7,
            XArmModelKind::Lite6 => 9,
        }
    }

    /// The name used in configs and model names.
    pub fn name(self) -> &'static str {
        match self {
            XArmModelKind::Xarm5 => "xarm5",
            XArmModelKind::Xarm6 => "xarm6",
            XArmModelKind::Xarm7 => "xarm7",
            XArmModelKind::Lite6 => "lite6",
        }
    }
}

/// The report socket the client reads joint state from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReportPort {
    /// 30003: 87-byte packets at 100 Hz (the default: the only one fast enough to notice a
    /// lost link within a few control periods and to stamp joint state freshly).
    Real,
    /// 30001: 145-byte packets at 5 Hz, with error and warning codes.
    Normal,
    /// 30002: 245-byte packets at 5 Hz, with the arm's identity.
    Rich,
}

impl ReportPort {
    /// The vendor's port number.
    pub fn vendor_port(self) -> u16 {
        match self {
            ReportPort::Real => 30003,
            ReportPort::Normal => 30001,
            ReportPort::Rich => 30002,
        }
    }
}

/// Settings of [`crate::XArm`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct XArmConfig {
    /// Controller address (IP or host name). `address` is accepted as another name.
    #[serde(alias = "address")]
    pub host: String,
    /// Which arm.
    pub model: XArmModelKind,
    /// Command port (502 on the controller).
    pub command_port: u16,
    /// Which report socket to read joint state from.
    pub report: ReportPort,
    /// Its port; default: the vendor's port for `report`.
    pub report_port: Option<u16>,
    /// Servo-j speed parameter (rad/s); the SDK's default is 20 deg/s.
    pub servo_speed_rad_s: f64,
    /// Servo-j acceleration parameter (rad/s^2); the SDK's default is 500 deg/s^2.
    pub servo_accel_rad_s2: f64,
    /// Streaming period the execution loop should use (s).
    pub control_period_s: f64,
    /// Time to open each socket (s).
    pub connect_timeout_s: f64,
    /// Time to wait for a command's reply (s); the SDK uses 2 s.
    pub reply_timeout_s: f64,
    /// Time to wait for `motion enable` (s); the SDK uses 5 s.
    pub enable_timeout_s: f64,
    /// The report stream's period (s). Default: the controller's nominal period for
    /// `report` (10 ms for the 100 Hz real-time socket, 200 ms for normal and rich).
    /// Set it when the controller is configured for another rate.
    pub report_period_s: Option<f64>,
    /// Report watchdog slack, in report periods: a report is due one period after the
    /// previous one, and the link counts as silent when it has not arrived `slack` periods
    /// after that (deadline = expected arrival + slack x period). Default 1: a stall is
    /// noticed within one report period of the missed report, the arm is stopped and calls
    /// fail with `Timeout`. Raise it on a host that cannot keep a 10 ms rhythm (a loaded
    /// desktop running the simulator next to the loop). A closed or broken socket is seen
    /// at once, whatever this is.
    pub report_slack_periods: f64,
}

impl Default for XArmConfig {
    fn default() -> Self {
        XArmConfig {
            host: "127.0.0.1".into(),
            model: XArmModelKind::Xarm6,
            command_port: 502,
            report: ReportPort::Real,
            report_port: None,
            servo_speed_rad_s: 20f64.to_radians(),
            servo_accel_rad_s2: 500f64.to_radians(),
            control_period_s: 0.004,
            connect_timeout_s: 2.0,
            reply_timeout_s: 2.0,
            enable_timeout_s: 5.0,
            report_period_s: None,
            report_slack_periods: 1.0,
        }
    }
}

impl XArmConfig {
    /// Parses a TOML table (a rig file's `[arm.settings]`).
    pub fn from_toml(text: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| Error::config("xarm settings", e.to_string()))
    }

    /// Checks every duration is positive and finite.
    pub fn validate(&self) -> Result<()> {
        let checks = [
            ("servo_speed_rad_s", self.servo_speed_rad_s),
            ("servo_accel_rad_s2", self.servo_accel_rad_s2),
            ("control_period_s", self.control_period_s),
            ("connect_timeout_s", self.connect_timeout_s),
            ("reply_timeout_s", self.reply_timeout_s),
            ("enable_timeout_s", self.enable_timeout_s),
            ("report_period_s", self.report_period()),
            ("report_slack_periods", self.report_slack_periods),
        ];
        for (name, v) in checks {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::config(
                    "xarm settings",
                    format!("{name} = {v} must be a positive number"),
                ));
            }
        }
        if self.host.trim().is_empty() {
            return Err(Error::config("xarm settings", "host is empty"));
        }
        Ok(())
    }

    /// The report port in use.
    pub fn report_port(&self) -> u16 {
        self.report_port
            .unwrap_or_else(|| self.report.vendor_port())
    }

    /// The report period in use (s): `report_period_s`, or the nominal one of the port.
    pub fn report_period(&self) -> f64 {
        self.report_period_s.unwrap_or(match self.report {
            ReportPort::Real => 0.01,
            ReportPort::Normal | ReportPort::Rich => 0.2,
        })
    }

    /// How long after the previous report the link counts as silent:
    /// `(1 + report_slack_periods) x report period` (the expected arrival plus the slack).
    pub fn report_deadline(&self) -> Duration {
        Self::secs(self.report_period() * (1.0 + self.report_slack_periods))
    }

    pub(crate) fn secs(v: f64) -> Duration {
        Duration::from_secs_f64(v.clamp(0.0, 3600.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_parse_with_defaults_and_reject_misspelt_keys() {
        let c = XArmConfig::from_toml("host = \"10.0.0.5\"\nmodel = \"xarm7\"\n").unwrap();
        assert_eq!(c.host, "10.0.0.5");
        assert_eq!(c.model.axes(), 7);
        assert_eq!(c.report_port(), 30003);
        let c = XArmConfig::from_toml("address = \"10.0.0.6\"\nreport = \"rich\"").unwrap();
        assert_eq!(c.host, "10.0.0.6");
        assert_eq!(c.report_port(), 30002);
        let e = XArmConfig::from_toml("hots = \"x\"").unwrap_err();
        assert!(e.to_string().contains("hots"), "{e}");
        let c = XArmConfig {
            reply_timeout_s: 0.0,
            ..Default::default()
        };
        assert!(c.validate().is_err());
        assert!(XArmConfig::default().validate().is_ok());
        // The watchdog deadline: one period to the expected report, one more of slack.
        let d = XArmConfig::default();
        assert_eq!(d.report_deadline(), Duration::from_millis(20));
        let slow = XArmConfig {
            report: ReportPort::Normal,
            report_slack_periods: 0.5,
            ..Default::default()
        };
        assert_eq!(slow.report_deadline(), Duration::from_millis(300));
        let bad = XArmConfig {
            report_slack_periods: -1.0,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn the_checked_in_rig_file_parses() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../examples/rigs/xarm6-xarm-gripper.toml"
        );
        let rig = fastumi_sdk::RigConfig::load(path).unwrap();
        let arm = rig.arm.unwrap();
        assert_eq!(arm.backend, "xarm");
        let c: XArmConfig = arm.settings_as("arm").unwrap();
        assert_eq!(c.model, XArmModelKind::Xarm6);
    }
}
