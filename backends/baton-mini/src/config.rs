//! Settings of the MINI backend, as they appear in a rig file's `[tracker.settings]`.

use std::time::Duration;

use fastumi_core::{Error, Result};
use serde::{Deserialize, Serialize};

/// Which of the device's pose streams the backend delivers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// The 65-byte fast odometry on TCP 9994, 200 Hz, device-stamped (the vendor calls it
    /// "internal beta", IMU-interpolated with more jitter).
    FastOdom,
    /// The pose + twist records (type 26) of stream channel 1, slower (rate UNVERIFIED;
    /// set `stream_rate_hz` to what the unit sends).
    Stream,
}

/// Settings of [`crate::BatonMini`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MiniConfig {
    /// The device's address. The vendor's default is 192.168.1.10 (the host sets its own
    /// address in that subnet by hand); the default here is loopback, for the simulator.
    pub host: String,
    /// Added to `http_port`, `odom_port` and an explicit `heartbeat_port`: the simulator's
    /// `--port-offset`.
    pub port_offset: u16,
    /// Control and stream port (8000).
    pub http_port: u16,
    /// Fast-odometry port (9994).
    pub odom_port: u16,
    /// Heartbeat port; default: the `heartbeatPort` of `GET /System/network`.
    pub heartbeat_port: Option<u16>,
    /// Which pose stream to deliver.
    pub source: PoseSource,
    /// Nominal rate of the fast odometry (Hz).
    pub fast_odom_rate_hz: f64,
    /// Nominal rate of the stream channel's poses (Hz); the device does not say it.
    pub stream_rate_hz: f64,
    /// Send `PUT /Algorithm/enable/4` at start (harmless when it already runs).
    pub enable_algorithm: bool,
    /// Keep the heartbeat (login) going, as the vendor's SDK always does.
    pub heartbeat: bool,
    /// Heartbeat period (s); the SDK's is 5.
    pub heartbeat_period_s: f64,
    /// Periods without a heartbeat reply before the link counts as lost; the SDK's is 3.
    pub heartbeat_misses: u32,
    /// Time to open a socket (s).
    pub connect_timeout_s: f64,
    /// Time for an HTTP reply (s).
    pub http_timeout_s: f64,
    /// `next_sample` fails with a timeout after this long without a pose (s).
    pub sample_timeout_s: f64,
    /// How long `start` and `reset` wait for the algorithm to reach the running state (s).
    pub init_timeout_s: f64,
    /// How long `start` waits for the first status report before going on without one
    /// (poses are then capped at Medium until one arrives) (s).
    pub first_status_timeout_s: f64,
    /// A status report older than this is stale (reports come at 1 Hz) and caps
    /// confidence at Medium (s).
    pub status_stale_s: f64,
    /// A step between consecutive poses faster than this is a jump (m/s): that pose is
    /// Failed and the next `jump_holdoff_s` are Low.
    pub max_speed_mps: f64,
    /// The same for rotation (rad/s).
    pub max_angular_rate_radps: f64,
    /// A change of the reported linear velocity faster than this is a jump (m/s^2).
    pub max_accel_mps2: f64,
    /// How long confidence stays Low after a jump (s).
    pub jump_holdoff_s: f64,
    /// A step counts as a jump only when it exceeds `max_speed_mps` x dt by this much (m),
    /// so noise and timestamp jitter between close samples are not jumps.
    pub jump_min_m: f64,
    /// The same for rotation (rad).
    pub jump_min_rad: f64,
    /// The same for a change of velocity (m/s).
    pub jump_min_mps: f64,
    /// Samples the reader may hold for `next_sample`; when full, new ones are dropped and
    /// counted.
    pub queue_capacity: usize,
}

impl Default for MiniConfig {
    fn default() -> Self {
        MiniConfig {
            host: "127.0.0.1".into(),
            port_offset: 0,
            http_port: 8000,
            odom_port: 9994,
            heartbeat_port: None,
            source: PoseSource::FastOdom,
            fast_odom_rate_hz: 200.0,
            stream_rate_hz: 20.0,
            enable_algorithm: true,
            heartbeat: true,
            heartbeat_period_s: 5.0,
            heartbeat_misses: 3,
            connect_timeout_s: 2.0,
            http_timeout_s: 2.0,
            sample_timeout_s: 0.5,
            init_timeout_s: 15.0,
            first_status_timeout_s: 3.0,
            status_stale_s: 3.5,
            max_speed_mps: 4.0,
            max_angular_rate_radps: 20.0,
            max_accel_mps2: 200.0,
            jump_holdoff_s: 0.2,
            jump_min_m: 0.02,
            jump_min_rad: 0.05,
            jump_min_mps: 0.5,
            queue_capacity: 512,
        }
    }
}

impl MiniConfig {
    /// Parses a TOML table (a rig file's `[tracker.settings]`).
    pub fn from_toml(text: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| Error::config("baton-mini settings", e.to_string()))
    }

    /// Checks every number is usable.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("fast_odom_rate_hz", self.fast_odom_rate_hz),
            ("stream_rate_hz", self.stream_rate_hz),
            ("heartbeat_period_s", self.heartbeat_period_s),
            ("connect_timeout_s", self.connect_timeout_s),
            ("http_timeout_s", self.http_timeout_s),
            ("sample_timeout_s", self.sample_timeout_s),
            ("init_timeout_s", self.init_timeout_s),
            ("status_stale_s", self.status_stale_s),
            ("max_speed_mps", self.max_speed_mps),
            ("max_angular_rate_radps", self.max_angular_rate_radps),
            ("max_accel_mps2", self.max_accel_mps2),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::config(
                    "baton-mini settings",
                    format!("{name} = {v} must be a positive number"),
                ));
            }
        }
        for (name, v) in [
            ("first_status_timeout_s", self.first_status_timeout_s),
            ("jump_holdoff_s", self.jump_holdoff_s),
            ("jump_min_m", self.jump_min_m),
            ("jump_min_rad", self.jump_min_rad),
            ("jump_min_mps", self.jump_min_mps),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::config(
                    "baton-mini settings",
                    format!("{name} = {v} must be >= 0"),
                ));
            }
        }
        if self.host.trim().is_empty() {
            return Err(Error::config("baton-mini settings", "host is empty"));
        }
        if self.heartbeat_misses == 0 || self.queue_capacity == 0 {
            return Err(Error::config(
                "baton-mini settings",
                "heartbeat_misses and queue_capacity must be at least 1",
            ));
        }
        for (name, p) in [("http_port", self.http_port), ("odom_port", self.odom_port)] {
            self.shifted(name, p)?;
        }
        if let Some(p) = self.heartbeat_port {
            self.shifted("heartbeat_port", p)?;
        }
        Ok(())
    }

    fn shifted(&self, name: &str, port: u16) -> Result<u16> {
        port.checked_add(self.port_offset).ok_or_else(|| {
            Error::config(
                "baton-mini settings",
                format!("{name} {port} + port_offset {} > 65535", self.port_offset),
            )
        })
    }

    /// `host:port` of the control port.
    pub fn http_addr(&self) -> String {
        format!(
            "{}:{}",
            self.host,
            self.http_port.saturating_add(self.port_offset)
        )
    }

    /// `host:port` of the fast-odometry port.
    pub fn odom_addr(&self) -> String {
        format!(
            "{}:{}",
            self.host,
            self.odom_port.saturating_add(self.port_offset)
        )
    }

    /// The nominal rate of the chosen source (Hz).
    pub fn rate_hz(&self) -> f64 {
        match self.source {
            PoseSource::FastOdom => self.fast_odom_rate_hz,
            PoseSource::Stream => self.stream_rate_hz,
        }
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
    fn settings_parse_with_defaults_and_reject_misspelt_keys() {
        let c = MiniConfig::from_toml("host = \"192.168.1.10\"\nsource = \"stream\"\n").unwrap();
        assert_eq!(c.http_addr(), "192.168.1.10:8000");
        assert_eq!(c.odom_addr(), "192.168.1.10:9994");
        assert_eq!(c.rate_hz(), 20.0);
        assert!(c.validate().is_ok());
        let e = MiniConfig::from_toml("hots = \"x\"").unwrap_err();
        assert!(e.to_string().contains("hots"), "{e}");
        let c = MiniConfig {
            port_offset: 60000,
            ..Default::default()
        };
        let e = c.validate().unwrap_err();
        assert!(e.to_string().contains("port_offset"), "{e}");
        let c = MiniConfig {
            sample_timeout_s: f64::NAN,
            ..Default::default()
        };
        assert!(c.validate().is_err());
        let c = MiniConfig::from_toml("port_offset = 10000").unwrap();
        assert_eq!(c.http_addr(), "127.0.0.1:18000");
        assert_eq!(c.rate_hz(), 200.0);
    }

    #[test]
    fn the_checked_in_rig_file_parses() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../examples/rigs/mini-gopro.toml"
        );
        let rig = fastumi_sdk::RigConfig::load(path).unwrap();
        assert_eq!(rig.tracker.backend, "baton-mini");
        let c: MiniConfig = rig.tracker.settings_as("tracker").unwrap();
        c.validate().unwrap();
        assert_eq!(c.source, PoseSource::FastOdom);
    }
}
