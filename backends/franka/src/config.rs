//! The Franka backend's settings (the `[arm.settings]` table of a rig file).

use serde::{Deserialize, Serialize};

use fastumi_core::{Error, Result};

/// How strictly the 1 kHz thread insists on real-time scheduling; maps to
/// `franka::RealtimeConfig`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Realtime {
    /// libfranka's default and the only setting for hardware: a `PREEMPT_RT` kernel is
    /// required (connect fails at once without one) and the thread runs `SCHED_FIFO`.
    Enforce,
    /// Run on any kernel: for franka-sim. franka-rs still raises the connecting thread to
    /// `SCHED_FIFO` 99 where the process may (as root); where it may not, it runs at normal
    /// priority. Lost cycles then show up as a falling `control_command_success_rate`.
    Ignore,
}

impl From<Realtime> for franka::RealtimeConfig {
    fn from(r: Realtime) -> Self {
        match r {
            Realtime::Enforce => franka::RealtimeConfig::Enforce,
            Realtime::Ignore => franka::RealtimeConfig::Ignore,
        }
    }
}

/// Which of Franka's joint-level controllers tracks the streamed positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Controller {
    /// Franka's joint impedance controller (the usual choice for joint streaming).
    JointImpedance,
    /// Franka's Cartesian impedance controller.
    CartesianImpedance,
}

impl From<Controller> for franka::MoveControllerMode {
    fn from(c: Controller) -> Self {
        match c {
            Controller::JointImpedance => franka::MoveControllerMode::JointImpedance,
            Controller::CartesianImpedance => franka::MoveControllerMode::CartesianImpedance,
        }
    }
}

/// Settings of [`FrankaArm`](crate::FrankaArm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrankaConfig {
    /// The robot's FCI address, `host` or `host:port` (port 1337 when left out). A real
    /// FR3 sits on the control box's LAN port (Franka's docs use 172.16.0.2). Default
    /// `127.0.0.1` (franka-sim on loopback).
    pub address: String,
    /// Real-time scheduling: `enforce` on hardware, `ignore` for a simulator.
    pub realtime: Realtime,
    /// The controller that tracks the streamed joint positions.
    pub controller: Controller,
    /// The set-point pipeline's depth (robot milliseconds): a set-point computed at robot
    /// time `t` is sent with the state of `t + lead`. Deeper tolerates a later execution
    /// loop, shallower reacts sooner. Default 10 ms on hardware.
    pub setpoint_lead_ms: u32,
    /// The longest wall-clock silence between two robot states before the link counts as
    /// late (ms). A real FR3 sends one state per millisecond; franka-sim on a busy host can
    /// pause for tens of milliseconds. Default 20 ms.
    pub state_timeout_ms: u32,
    /// Time allowed for `connect` (TCP connect, version handshake, first state) (s).
    pub connect_timeout_s: f64,
}

impl Default for FrankaConfig {
    fn default() -> Self {
        FrankaConfig {
            address: "127.0.0.1".into(),
            realtime: Realtime::Enforce,
            controller: Controller::JointImpedance,
            setpoint_lead_ms: 10,
            state_timeout_ms: 20,
            connect_timeout_s: 5.0,
        }
    }
}

impl FrankaConfig {
    /// Settings for franka-sim at `address`: real time not required, and a pipeline and a
    /// state watchdog that allow for a simulator sharing the host's cores (it runs at
    /// 0.6-0.9x real time and can pause for tens of milliseconds). The watchdog is longer
    /// than franka-rs's own 1 s UDP timeout, so a simulator that dies is reported as the
    /// lost link it is, not as a late packet.
    pub fn simulator(address: impl Into<String>) -> Self {
        FrankaConfig {
            address: address.into(),
            realtime: Realtime::Ignore,
            setpoint_lead_ms: 60,
            state_timeout_ms: 1500,
            ..Default::default()
        }
    }

    /// Reads settings from TOML text.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self> {
        let c: FrankaConfig =
            toml::from_str(text).map_err(|e| Error::config(source_name, e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Reads a rig's `[arm]` section whose backend is `franka`.
    pub fn from_rig_section(arm: &fastumi_core::DeviceSection) -> Result<Self> {
        if arm.backend != "franka" {
            return Err(Error::config(
                "[arm]",
                format!("arm backend is {:?}, not \"franka\"", arm.backend),
            ));
        }
        let c: FrankaConfig = arm.settings_as("arm")?;
        c.validate()?;
        Ok(c)
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<()> {
        let bad = |detail: String| Err(Error::config("Franka settings", detail));
        if self.address.trim().is_empty() {
            return bad("address is empty".into());
        }
        if !(1..=500).contains(&self.setpoint_lead_ms) {
            return bad(format!(
                "setpoint_lead_ms = {} must lie in [1, 500]",
                self.setpoint_lead_ms
            ));
        }
        if !(2..=10_000).contains(&self.state_timeout_ms) {
            return bad(format!(
                "state_timeout_ms = {} must lie in [2, 10000]",
                self.state_timeout_ms
            ));
        }
        if !(self.connect_timeout_s.is_finite()
            && self.connect_timeout_s > 0.0
            && self.connect_timeout_s <= 60.0)
        {
            return bad(format!(
                "connect_timeout_s = {} must lie in (0, 60]",
                self.connect_timeout_s
            ));
        }
        Ok(())
    }

    /// How many 1 ms periods an execution loop on [`FrankaArm::clock`](crate::FrankaArm::clock)
    /// may fall behind the robot before it must stop (its `deadline_tolerance_periods`): the
    /// set-point pipeline's depth less 5 cycles, so the loop notices before the 1 kHz thread
    /// runs out of set-points.
    pub fn loop_deadline_tolerance_periods(&self) -> f64 {
        f64::from(self.setpoint_lead_ms.saturating_sub(5).max(1))
    }

    /// `host:port`, with the FCI port added when the address has none.
    pub fn socket_address(&self) -> String {
        with_default_port(&self.address, franka::wire::ROBOT_COMMAND_PORT)
    }
}

/// `address` with `:port` added when it has no port of its own (IPv6 literals in brackets
/// keep theirs).
pub(crate) fn with_default_port(address: &str, port: u16) -> String {
    let a = address.trim();
    let has_port = if let Some(rest) = a.strip_prefix('[') {
        rest.contains("]:")
    } else {
        a.matches(':').count() == 1
    };
    if has_port {
        a.to_string()
    } else if a.contains(':') && !a.starts_with('[') {
        format!("[{a}]:{port}")
    } else {
        format!("{a}:{port}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checked_in_rig_file_parses() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../examples/rigs/fr3-franka-hand.toml"
        );
        let rig = fastumi_sdk::RigConfig::load(std::path::Path::new(path)).unwrap();
        let c = FrankaConfig::from_rig_section(rig.arm.as_ref().unwrap()).unwrap();
        assert_eq!(c.realtime, Realtime::Enforce);
        assert_eq!(c.socket_address(), "172.16.0.2:1337");
    }

    #[test]
    fn unknown_fields_and_bad_ranges_are_config_errors() {
        let e = FrankaConfig::from_toml_str("adress = \"x\"", "t").unwrap_err();
        assert_eq!(e.kind(), fastumi_core::ErrorKind::Config);
        assert!(e.to_string().contains("adress"), "{e}");
        let e = FrankaConfig::from_toml_str("setpoint_lead_ms = 0", "t").unwrap_err();
        assert!(e.to_string().contains("setpoint_lead_ms"), "{e}");
        let e = FrankaConfig::from_toml_str("realtime = \"sometimes\"", "t").unwrap_err();
        assert!(e.to_string().contains("sometimes"), "{e}");
    }

    #[test]
    fn the_fci_port_is_added_only_when_missing() {
        assert_eq!(with_default_port("172.16.0.2", 1337), "172.16.0.2:1337");
        assert_eq!(with_default_port("127.0.0.1:4000", 1337), "127.0.0.1:4000");
        assert_eq!(with_default_port("::1", 1337), "[::1]:1337");
        assert_eq!(with_default_port("[::1]:9", 1337), "[::1]:9");
    }
}
