//! The camera-control block a rig file's camera section can carry:
//!
//! ```toml
//! [camera.settings.gopro]
//! serial = "C3461324698789"     # -> 172.27.189.51:8080 over USB
//! resolution = "1080"
//! fps = "60"
//! lens = "linear"
//! hypersmooth = "off"
//! ```
//!
//! It is a separate struct so any camera backend's config (the V4L2 capture of the HDMI
//! output, the simulated camera) can embed it or have it stripped before parsing its own.

use std::net::Ipv4Addr;
use std::time::Duration;

use fastumi_core::{Error, Result};
use serde::{Deserialize, Serialize};

use crate::error::GoProError;

/// Open GoPro HTTP control of one camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoProControlConfig {
    /// The camera's serial number: its USB address is 172.2X.1YZ.51 from the last three
    /// digits X, Y, Z.
    pub serial: Option<String>,
    /// `ip:port` instead of the serial (the simulator, or the WiFi AP's 10.5.5.9:8080).
    pub address: Option<String>,
    /// HTTP port with `serial`.
    pub port: u16,
    /// Time for one request (s).
    pub timeout_s: f64,
    /// How long to wait while the camera is busy or encoding before a command (s).
    pub ready_timeout_s: f64,
    /// Keep-alive period (s); the spec asks for 3.
    pub keep_alive_s: f64,
    /// Video resolution by name (`"1080"`, `"2.7K"`, `"4K"`, or `#<id>`).
    pub resolution: Option<String>,
    /// Frame rate by name (`"60"`, `"30"`, ...).
    pub fps: Option<String>,
    /// Lens by name (`"linear"`, `"wide"`, ...).
    pub lens: Option<String>,
    /// Hypersmooth by name (`"off"` for FastUMI: stabilisation would move the image
    /// against the tracker).
    pub hypersmooth: Option<String>,
}

impl Default for GoProControlConfig {
    fn default() -> Self {
        GoProControlConfig {
            serial: None,
            address: None,
            port: 8080,
            timeout_s: 3.0,
            ready_timeout_s: 10.0,
            keep_alive_s: 3.0,
            resolution: None,
            fps: None,
            lens: None,
            hypersmooth: None,
        }
    }
}

/// The camera's USB address from its serial number: the last three digits X, Y, Z give
/// 172.2X.1YZ.51 (serial ...789 -> 172.27.189.51).
pub fn usb_address(serial: &str) -> std::result::Result<Ipv4Addr, GoProError> {
    let digits: Vec<u8> = serial
        .trim()
        .bytes()
        .rev()
        .take(3)
        .map(|b| b.wrapping_sub(b'0'))
        .collect();
    match digits.as_slice() {
        [z, y, x] if *x <= 9 && *y <= 9 && *z <= 9 => {
            Ok(Ipv4Addr::new(172, 20 + x, 100 + 10 * y + z, 51))
        }
        _ => Err(GoProError::BadSerial(serial.to_string())),
    }
}

impl GoProControlConfig {
    /// `ip:port` of the camera.
    pub fn addr(&self) -> Result<String> {
        match (&self.address, &self.serial) {
            (Some(a), _) => Ok(a.clone()),
            (None, Some(s)) => Ok(format!("{}:{}", usb_address(s)?, self.port)),
            (None, None) => Err(Error::config(
                "gopro settings",
                "give the camera's serial (or address = \"ip:port\")",
            )),
        }
    }

    /// Checks the numbers and that an address can be formed.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("timeout_s", self.timeout_s),
            ("ready_timeout_s", self.ready_timeout_s),
            ("keep_alive_s", self.keep_alive_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::config(
                    "gopro settings",
                    format!("{name} = {v} must be positive"),
                ));
            }
        }
        self.addr().map(|_| ())
    }

    /// The (setting, option) pairs to apply, in order; names are checked here.
    pub fn wanted(&self) -> Result<Vec<(u32, u32)>> {
        use crate::settings::*;
        let mut out = Vec::new();
        for (setting, v) in [
            (VIDEO_RESOLUTION, &self.resolution),
            (FRAMES_PER_SECOND, &self.fps),
            (VIDEO_LENS, &self.lens),
            (HYPERSMOOTH, &self.hypersmooth),
        ] {
            if let Some(name) = v {
                let id =
                    option_id(setting, name).map_err(|e| Error::config("gopro settings", e))?;
                out.push((setting, id));
            }
        }
        Ok(out)
    }

    pub(crate) fn secs(v: f64) -> Duration {
        Duration::from_secs_f64(if v.is_finite() {
            v.clamp(0.0, 3600.0)
        } else {
            0.0
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_usb_address_comes_from_the_last_three_digits() {
        assert_eq!(
            usb_address("C3461324698789").unwrap(),
            Ipv4Addr::new(172, 27, 189, 51)
        );
        assert_eq!(usb_address("000").unwrap(), Ipv4Addr::new(172, 20, 100, 51));
        assert!(usb_address("C34613246987X9").is_err());
        assert!(usb_address("12").is_err());
        let c = GoProControlConfig {
            serial: Some("C3461324698789".into()),
            ..Default::default()
        };
        assert_eq!(c.addr().unwrap(), "172.27.189.51:8080");
        assert!(GoProControlConfig::default().validate().is_err());
    }

    #[test]
    fn the_block_parses_and_names_become_ids() {
        let c: GoProControlConfig = toml::from_str(
            "serial = \"123\"\nresolution = \"1080\"\nfps = \"60\"\nlens = \"linear\"\nhypersmooth = \"off\"",
        )
        .unwrap();
        assert_eq!(
            c.wanted().unwrap(),
            vec![(2, 9), (3, 5), (121, 4), (135, 0)]
        );
        let e = toml::from_str::<GoProControlConfig>("serail = \"1\"").unwrap_err();
        assert!(e.to_string().contains("serail"));
        let bad = GoProControlConfig {
            fps: Some("59".into()),
            ..c
        };
        assert!(
            bad.wanted()
                .unwrap_err()
                .to_string()
                .contains("frames per second")
        );
    }
}
