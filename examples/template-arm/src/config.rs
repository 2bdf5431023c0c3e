//! The backend's settings, as a rig file's `[arm.settings]` gives them.

use fastumi_core::{DeviceSection, Error, Result};
use serde::Deserialize;

// doc:begin config
/// Where the controller is and how long to wait for it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TemplateConfig {
    /// Controller address.
    pub host: String,
    /// Controller port.
    pub port: u16,
    /// Longest wait for the TCP connection (s).
    pub connect_timeout_s: f64,
    /// Longest wait for any reply (s); a silent controller is a `Timeout` after it.
    pub reply_timeout_s: f64,
}

impl Default for TemplateConfig {
    fn default() -> Self {
        TemplateConfig {
            host: "127.0.0.1".into(),
            port: 7100,
            connect_timeout_s: 1.0,
            reply_timeout_s: 0.2,
        }
    }
}

impl TemplateConfig {
    /// Reads and checks the settings of a rig file's `[arm]` section.
    pub fn from_rig_section(section: &DeviceSection) -> Result<Self> {
        let c: TemplateConfig = section.settings_as("arm")?;
        c.validate()?;
        Ok(c)
    }

    /// Rejects timeouts that are not finite and positive.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("connect_timeout_s", self.connect_timeout_s),
            ("reply_timeout_s", self.reply_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::config(
                    "template arm settings",
                    format!("{name} = {v}"),
                ));
            }
        }
        Ok(())
    }
}
// doc:end config

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checked_in_example_parses_and_a_typo_names_itself() {
        let text = include_str!("../template-arm.toml");
        let mut section = DeviceSection::new("template");
        section.settings = toml::from_str(text).unwrap_or_default();
        let c = TemplateConfig::from_rig_section(&section);
        assert_eq!(c.ok().map(|c| c.port), Some(7100));
        section
            .settings
            .insert("reply_timeout".into(), toml::Value::Float(1.0));
        let e = TemplateConfig::from_rig_section(&section).err();
        assert!(e.is_some_and(|e| e.to_string().contains("reply_timeout")));
    }
}
