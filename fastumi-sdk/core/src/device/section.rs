//! The part of a rig file one device reads: its backend's name and settings.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// One device of a rig: which backend drives it and that backend's settings.
///
/// It lives in the core, not beside the rig file in `fastumi-sdk`, because every backend's
/// `from_rig_section` takes one, and a backend must not need the whole SDK to be configured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceSection {
    /// Backend name, e.g. `sim`, `xarm`, `ur`, `robotiq`.
    pub backend: String,
    /// The backend's own settings, parsed by [`DeviceSection::settings_as`].
    #[serde(default)]
    pub settings: toml::Table,
}

impl DeviceSection {
    /// A section for `backend` with no settings (the backend's defaults).
    pub fn new(backend: &str) -> Self {
        DeviceSection {
            backend: backend.to_string(),
            settings: toml::Table::new(),
        }
    }

    /// Parses the settings into the backend's config struct; errors name the section.
    pub fn settings_as<T: DeserializeOwned>(&self, section: &str) -> Result<T> {
        toml::Value::Table(self.settings.clone())
            .try_into()
            .map_err(|e: toml::de::Error| {
                Error::config(
                    format!("[{section}.settings] (backend {})", self.backend),
                    e.to_string(),
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Settings {
        #[allow(dead_code)]
        rate_hz: f64,
    }

    #[test]
    fn a_misspelt_key_is_a_config_error_naming_the_section() {
        let mut s = DeviceSection::new("toy");
        s.settings
            .insert("rate_hz_typo".into(), toml::Value::Float(1.0));
        let e = s.settings_as::<Settings>("tracker").unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::Config);
        assert!(
            e.to_string().contains("[tracker.settings] (backend toy)"),
            "{e}"
        );
    }
}
