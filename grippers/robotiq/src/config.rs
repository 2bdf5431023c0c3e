//! The backend's settings: which transport, where, and how the counts map to metres.
//!
//! ```toml
//! [gripper]
//! backend = "robotiq"
//! [gripper.settings]
//! transport = "urcap"            # or "rtu-tcp" (UR tool forwarder) or "rtu-serial"
//! address = "192.168.1.10:63352" # host:port for urcap and rtu-tcp
//! # serial_port = "/dev/ttyUSB0" # for rtu-serial
//! profile = "robotiq-2f85"       # built-in name, or the path of a profile TOML file
//! ```

use std::time::Duration;

use fastumi_core::{Error, Result};
use serde::{Deserialize, Serialize};

use crate::profile::{EncoderRange, ROBOTIQ_2F85};
use crate::registers::{DEFAULT_BAUD_RATE, DEFAULT_SLAVE_ID};

/// How the host reaches the gripper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// Modbus RTU on a serial port (an RS-485 adapter), 8N1.
    RtuSerial,
    /// Modbus RTU bytes, CRC included, over TCP: the UR e-Series tool-communication
    /// forwarder (port 54321).
    RtuTcp,
    /// The Robotiq URCap's ASCII socket on a UR controller (port 63352).
    Urcap,
    /// Modbus RTU through another device's proxy, e.g. an xArm controller's tool RS-485
    /// (code 124): the gripper is built with `RobotiqGripper::over_tunnel`, which takes the
    /// carrier (`fastumi_xarm::XArm::tool_bus`). `baud_rate` is the bus speed it sets.
    Tunnel,
}

impl Transport {
    /// The name used in config files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Transport::RtuSerial => "rtu-serial",
            Transport::RtuTcp => "rtu-tcp",
            Transport::Urcap => "urcap",
            Transport::Tunnel => "tunnel",
        }
    }
}

/// Settings of the `robotiq` gripper backend.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotiqConfig {
    /// The transport.
    pub transport: Transport,
    /// `host:port` for `rtu-tcp` and `urcap`.
    #[serde(default)]
    pub address: Option<String>,
    /// Device path for `rtu-serial`, e.g. `/dev/ttyUSB0`.
    #[serde(default)]
    pub serial_port: Option<String>,
    /// Serial speed for `rtu-serial` (8N1).
    #[serde(default = "default_baud")]
    pub baud_rate: u32,
    /// Modbus slave id (RTU transports).
    #[serde(default = "default_slave")]
    pub slave_id: u8,
    /// A built-in profile name (`robotiq-2f85`, `robotiq-2f140`) or a profile TOML path.
    #[serde(default = "default_profile")]
    pub profile: String,
    /// Position counts at the open and closed stops (see [`EncoderRange`]).
    #[serde(default)]
    pub encoder: EncoderRange,
    /// How long to wait for each reply (s).
    #[serde(default = "default_reply_timeout")]
    pub reply_timeout_s: f64,
    /// How long activation may take (s); hardware takes a few seconds.
    #[serde(default = "default_activation_timeout")]
    pub activation_timeout_s: f64,
    /// Status polling period while waiting (s).
    #[serde(default = "default_poll_period")]
    pub poll_period_s: f64,
    /// Finger speed at rSP = 0 (m/s); rSP = 255 is the profile's `max_speed_mps`.
    #[serde(default = "default_min_speed")]
    pub min_speed_mps: f64,
    /// Grip force at rFR = 0 (N).
    #[serde(default = "default_min_force")]
    pub min_force_n: f64,
    /// Grip force at rFR = 255 (N).
    #[serde(default = "default_max_force")]
    pub max_force_n: f64,
    /// rSP used when a command gives no speed.
    #[serde(default = "default_speed")]
    pub default_speed: u8,
    /// rFR used when a command gives no force.
    #[serde(default = "default_force")]
    pub default_force: u8,
}

fn default_baud() -> u32 {
    DEFAULT_BAUD_RATE
}
fn default_slave() -> u8 {
    DEFAULT_SLAVE_ID
}
fn default_profile() -> String {
    ROBOTIQ_2F85.into()
}
fn default_reply_timeout() -> f64 {
    0.5
}
fn default_activation_timeout() -> f64 {
    10.0
}
fn default_poll_period() -> f64 {
    0.02
}
fn default_min_speed() -> f64 {
    0.020
}
fn default_min_force() -> f64 {
    20.0
}
fn default_max_force() -> f64 {
    235.0
}
fn default_speed() -> u8 {
    255
}
fn default_force() -> u8 {
    128
}

impl RobotiqConfig {
    /// Defaults for `transport` with the given address (or serial path).
    pub fn new(transport: Transport, address_or_path: &str) -> Self {
        let (address, serial_port) = match transport {
            Transport::RtuSerial => (None, Some(address_or_path.to_string())),
            _ => (Some(address_or_path.to_string()), None),
        };
        RobotiqConfig {
            transport,
            address,
            serial_port,
            baud_rate: default_baud(),
            slave_id: default_slave(),
            profile: default_profile(),
            encoder: EncoderRange::default(),
            reply_timeout_s: default_reply_timeout(),
            activation_timeout_s: default_activation_timeout(),
            poll_period_s: default_poll_period(),
            min_speed_mps: default_min_speed(),
            min_force_n: default_min_force(),
            max_force_n: default_max_force(),
            default_speed: default_speed(),
            default_force: default_force(),
        }
    }

    /// Checks the settings; errors name the key.
    pub fn validate(&self) -> Result<()> {
        let bad = |key: &str, detail: String| Error::config(format!("robotiq `{key}`"), detail);
        match self.transport {
            Transport::RtuSerial if self.serial_port.is_none() => {
                return Err(bad(
                    "serial_port",
                    "required for transport rtu-serial".into(),
                ));
            }
            Transport::RtuTcp | Transport::Urcap if self.address.is_none() => {
                return Err(bad(
                    "address",
                    format!("required for transport {}", self.transport.name()),
                ));
            }
            _ => {}
        }
        for (key, v) in [
            ("reply_timeout_s", self.reply_timeout_s),
            ("activation_timeout_s", self.activation_timeout_s),
            ("poll_period_s", self.poll_period_s),
            ("max_force_n", self.max_force_n),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(key, format!("must be finite and > 0, got {v}")));
            }
        }
        if !(self.min_speed_mps.is_finite() && self.min_speed_mps >= 0.0) {
            return Err(bad("min_speed_mps", "must be finite and >= 0".into()));
        }
        if !(self.min_force_n.is_finite() && (0.0..self.max_force_n).contains(&self.min_force_n)) {
            return Err(bad(
                "min_force_n",
                "must be >= 0 and below max_force_n".into(),
            ));
        }
        self.encoder.validate()
    }

    /// The per-reply timeout.
    pub fn reply_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.reply_timeout_s)
    }

    /// Where the link goes, for messages.
    pub fn peer(&self) -> String {
        match self.transport {
            Transport::RtuSerial => self.serial_port.clone().unwrap_or_default(),
            _ => self.address.clone().unwrap_or_default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_example_rig_settings_parse_and_typos_are_named() {
        let c: RobotiqConfig = toml::from_str(
            "transport = \"urcap\"\naddress = \"127.0.0.1:63352\"\nprofile = \"robotiq-2f140\"\n",
        )
        .unwrap();
        assert_eq!(c.transport, Transport::Urcap);
        assert_eq!(c.slave_id, 9);
        c.validate().unwrap();
        let e = toml::from_str::<RobotiqConfig>("transport = \"rtu-tcp\"\nadress = \"x\"\n")
            .unwrap_err();
        assert!(e.to_string().contains("adress"), "{e}");
        let c: RobotiqConfig = toml::from_str("transport = \"rtu-serial\"\n").unwrap();
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("serial_port")
        );
    }
}
