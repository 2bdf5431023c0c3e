//! Grippers: the xArm Gripper, the Robotiq 2F-85/140, the handheld parallel gripper, a
//! simulator.

use async_trait::async_trait;
use serde::{Deserialize, Serialize};

use super::{DeviceInfo, Stamped};
use crate::error::{Error, Result};

/// The parameters of the paper's dynamic error-compensation for a gripper whose fingertips
/// do not move parallel: as the jaws close, the fingertips move forward along the TCP's
/// local z, by `d_close_m` at closed and `d_open_m` at fully open (`w_max_m`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompensationProfile {
    /// Compensation distance when fully open (m).
    pub d_open_m: f64,
    /// Compensation distance when fully closed (m).
    pub d_close_m: f64,
    /// The opening at which `d_open_m` applies (m), normally the gripper's maximum width.
    pub w_max_m: f64,
}

impl CompensationProfile {
    /// No compensation: a parallel gripper.
    pub fn none(w_max_m: f64) -> Self {
        CompensationProfile {
            d_open_m: 0.0,
            d_close_m: 0.0,
            w_max_m,
        }
    }

    /// The paper's compensation distance for a width `w_m`:
    /// `d = d_close - (d_close - d_open) / W_max * W`, with `W` clipped to `[0, W_max]`.
    pub fn distance_m(&self, w_m: f64) -> f64 {
        let w = if w_m.is_finite() {
            w_m.clamp(0.0, self.w_max_m)
        } else {
            self.w_max_m
        };
        self.d_close_m - (self.d_close_m - self.d_open_m) / self.w_max_m * w
    }
}

/// What a gripper is, for the SDK: its stroke, its compensation and where its TCP sits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperProfile {
    /// Profile name, e.g. `xarm-gripper`.
    pub name: String,
    /// Largest opening between the fingertips (m).
    pub max_width_m: f64,
    /// Distance from the arm's flange to the TCP (between the fingertips) along the flange's
    /// z axis (m).
    pub flange_to_tcp_m: f64,
    /// Dynamic error-compensation parameters.
    pub compensation: CompensationProfile,
    /// Fastest opening/closing speed (m/s).
    pub max_speed_mps: f64,
    /// Most commands per second the gripper accepts.
    pub max_command_rate_hz: f64,
}

impl GripperProfile {
    /// Checks that the numbers make sense.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            self.max_width_m,
            self.max_speed_mps,
            self.max_command_rate_hz,
            self.compensation.w_max_m,
        ];
        let finite = [
            self.flange_to_tcp_m,
            self.compensation.d_open_m,
            self.compensation.d_close_m,
        ];
        if positive.iter().all(|v| v.is_finite() && *v > 0.0)
            && finite.iter().all(|v| v.is_finite())
        {
            Ok(())
        } else {
            Err(Error::config(
                format!("gripper profile {}", self.name),
                "widths, speeds and rates must be finite and > 0; offsets finite",
            ))
        }
    }
}

/// A width command with optional speed and force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperCommand {
    /// Target opening (m).
    pub width_m: f64,
    /// Speed (m/s), where the gripper supports it.
    pub speed_mps: Option<f64>,
    /// Grip force (N), where the gripper supports it.
    pub force_n: Option<f64>,
}

impl GripperCommand {
    /// A width command at the gripper's default speed and force.
    pub fn width(width_m: f64) -> Self {
        GripperCommand {
            width_m,
            speed_mps: None,
            force_n: None,
        }
    }
}

/// A gripper that opens to a commanded width.
///
/// Lifecycle: `connect` -> `activate` -> (`command` | `width`)* -> `disconnect`.
///
/// # Implementing this trait
/// - Widths are metres between the fingertips; convert the vendor's units with the profile.
/// - `command` before `activate` fails with `ErrorKind::NotEnabled`; a width outside
///   `[0, max_width_m]` fails with `ErrorKind::OutOfLimit`.
/// - Vendor fault codes map to `ErrorKind::DeviceFault` with the code and its meaning.
#[cfg_attr(any(test, feature = "mock"), mockall::automock)]
#[async_trait]
pub trait Gripper: Send {
    /// What the device says about itself.
    fn info(&self) -> Result<DeviceInfo>;
    /// The gripper's profile.
    fn profile(&self) -> Result<GripperProfile>;
    /// Opens the link.
    async fn connect(&mut self) -> Result<()>;
    /// Runs the activation (homing) sequence.
    async fn activate(&mut self) -> Result<()>;
    /// Closes the link.
    async fn disconnect(&mut self) -> Result<()>;
    /// The current opening (m).
    async fn width(&mut self) -> Result<Stamped<f64>>;
    /// Moves to a width.
    async fn command(&mut self, command: GripperCommand) -> Result<()>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compensation_is_d_open_when_open_and_d_close_when_closed() {
        let c = CompensationProfile {
            d_open_m: 0.0,
            d_close_m: 0.01,
            w_max_m: 0.085,
        };
        assert_eq!(c.distance_m(0.085), 0.0);
        assert_eq!(c.distance_m(0.0), 0.01);
        assert!((c.distance_m(0.0425) - 0.005).abs() < 1e-15);
        // Out-of-range widths clip rather than extrapolate.
        assert_eq!(c.distance_m(0.2), 0.0);
        assert_eq!(c.distance_m(-1.0), 0.01);
    }
}
