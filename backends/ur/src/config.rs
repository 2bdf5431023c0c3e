//! The UR backend's settings (the `[arm.settings]` table of a rig file).

use serde::{Deserialize, Serialize};

use fastumi_core::{Error, Result};

/// Settings of [`UrArm`](crate::UrArm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UrConfig {
    /// Controller address. Default 127.0.0.1 (the simulator).
    pub host: String,
    /// RTDE port.
    pub rtde_port: u16,
    /// Port the servo program is sent to: 30003 (real-time, what ur_rtde uses) or 30002
    /// (secondary).
    pub script_port: u16,
    /// Output frequency (Hz). Default: the controller's rate, 500 Hz on e-Series (major
    /// version > 3) and 125 Hz on CB3.
    pub frequency_hz: Option<f64>,
    /// Servo period (s): the `t` of every `servoj` and the trait's control period.
    /// Default: one output period.
    pub servo_period_s: Option<f64>,
    /// `servoj` lookahead time (s), 0.03 to 0.2: longer smooths more and lags more.
    pub lookahead_time_s: f64,
    /// `servoj` gain, 100 to 2000: higher follows the set-point more stiffly.
    pub gain: f64,
    /// Time allowed for a TCP connection (s).
    pub connect_timeout_s: f64,
    /// Time allowed for the reply to a setup request (s).
    pub reply_timeout_s: f64,
    /// Output-stream watchdog slack, in output periods (1 / `frequency_hz`): a data
    /// package is due one period after the previous one, and the link counts as lost when
    /// none has come `slack` periods after that (deadline = expected arrival + slack x
    /// period). Default 1: a silent stream is noticed within one period of the missed
    /// package, and the arm is stopped. Raise it on a host that cannot keep the rhythm (the
    /// simulator on a loaded desktop). A closed socket is noticed at once, whatever this is.
    pub stream_slack_periods: f64,
    /// Time allowed for the servo program to start after it is sent (s).
    pub program_start_timeout_s: f64,
    /// The program stops the arm when set-points stop for this long (s).
    pub watchdog_s: f64,
}

impl Default for UrConfig {
    fn default() -> Self {
        UrConfig {
            host: "127.0.0.1".into(),
            rtde_port: 30004,
            script_port: 30003,
            frequency_hz: None,
            servo_period_s: None,
            lookahead_time_s: 0.1,
            gain: 300.0,
            connect_timeout_s: 2.0,
            reply_timeout_s: 1.0,
            stream_slack_periods: 1.0,
            program_start_timeout_s: 5.0,
            watchdog_s: 0.1,
        }
    }
}

impl UrConfig {
    /// Reads settings from TOML text.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self> {
        let c: UrConfig =
            toml::from_str(text).map_err(|e| Error::config(source_name, e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Reads the settings of a rig's `[arm]` section whose backend is `ur`.
    pub fn from_rig_section(arm: &fastumi_core::DeviceSection) -> Result<Self> {
        if arm.backend != "ur" {
            return Err(Error::config(
                "[arm]",
                format!("backend is {:?}, not \"ur\"", arm.backend),
            ));
        }
        let c: UrConfig = arm.settings_as("arm")?;
        c.validate()?;
        Ok(c)
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<()> {
        let bad = |detail: String| Err(Error::config("UR settings", detail));
        if !(0.03..=0.2).contains(&self.lookahead_time_s) {
            return bad(format!(
                "lookahead_time_s = {} must lie in [0.03, 0.2]",
                self.lookahead_time_s
            ));
        }
        if !(100.0..=2000.0).contains(&self.gain) {
            return bad(format!("gain = {} must lie in [100, 2000]", self.gain));
        }
        if let Some(f) = self.frequency_hz {
            if !(f.is_finite() && f > 0.0 && f <= 500.0) {
                return bad(format!("frequency_hz = {f} must lie in (0, 500]"));
            }
        }
        if let Some(p) = self.servo_period_s {
            if !(p.is_finite() && (0.002..=0.1).contains(&p)) {
                return bad(format!("servo_period_s = {p} must lie in [0.002, 0.1]"));
            }
        }
        for (name, v) in [
            ("connect_timeout_s", self.connect_timeout_s),
            ("reply_timeout_s", self.reply_timeout_s),
            ("program_start_timeout_s", self.program_start_timeout_s),
            ("watchdog_s", self.watchdog_s),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 60.0) {
                return bad(format!("{name} = {v} must lie in (0, 60]"));
            }
        }
        let slack = self.stream_slack_periods;
        if !(slack.is_finite() && slack > 0.0 && slack <= 10_000.0) {
            return bad(format!(
                "stream_slack_periods = {slack} must lie in (0, 10000]"
            ));
        }
        if self.host.trim().is_empty() {
            return bad("host is empty".into());
        }
        Ok(())
    }

    /// These settings aimed at a simulator whose ports are `offset` above the standard ones.
    pub fn with_port_offset(mut self, offset: u16) -> Self {
        self.rtde_port = self.rtde_port.saturating_add(offset);
        self.script_port = self.script_port.saturating_add(offset);
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checked_in_ur5e_rig_file_parses() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../examples/rigs/ur5e-robotiq.toml"
        );
        let rig = fastumi_sdk::RigConfig::load(path).unwrap();
        let c = UrConfig::from_rig_section(rig.arm.as_ref().unwrap()).unwrap();
        assert_eq!((c.host.as_str(), c.rtde_port), ("127.0.0.1", 30004));
    }

    #[test]
    fn toml_parses_rejects_unknown_keys_and_bad_ranges() {
        let c = UrConfig::from_toml_str("host = \"10.0.0.2\"\ngain = 500.0\n", "t").unwrap();
        assert_eq!(
            (c.host.as_str(), c.gain, c.rtde_port),
            ("10.0.0.2", 500.0, 30004)
        );
        let e = UrConfig::from_toml_str("hots = \"x\"\n", "t").unwrap_err();
        assert!(e.to_string().contains("hots"), "{e}");
        let e = UrConfig::from_toml_str("lookahead_time_s = 0.5\n", "t").unwrap_err();
        assert!(e.to_string().contains("lookahead_time_s"), "{e}");
        let e = UrConfig::from_toml_str("gain = 50.0\n", "t").unwrap_err();
        assert!(e.to_string().contains("gain"), "{e}");
    }
}
