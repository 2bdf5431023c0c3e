//! A Modbus RTU bus reached through another device: an arm controller's tool RS-485 (the
//! xArm's code 124) carries a gripper's RTU requests, adding and checking the CRC itself.
//!
//! Two sides, so that a gripper crate and an arm crate need not know each other:
//! [`RtuTunnel`] is what a gripper backend talks through (the arm backend implements it),
//! and [`RtuSlave`] is what a gripper simulator offers to an arm simulator's tool bus.
//! Frames on both are the RTU frame without its CRC: slave id, function code, data.

use async_trait::async_trait;

use crate::error::Result;

/// A Modbus RTU bus carried by another device (client side).
#[async_trait]
pub trait RtuTunnel: Send + Sync {
    /// Makes the bus ready for a device at `baud_rate` (an arm controller sets its tool
    /// RS-485 to that speed if it runs at another).
    async fn open(&self, baud_rate: u32) -> Result<()>;
    /// Sends one request (slave id, function, data; no CRC) and returns the reply in the
    /// same form. An empty reply means no device answered.
    async fn transact(&self, request: &[u8]) -> Result<Vec<u8>>;
    /// Who carries the bus, for messages, e.g. `xArm 192.168.1.222:502 tool RS-485`.
    fn carrier(&self) -> String;
}

/// A device on a simulated RTU bus (simulator side).
pub trait RtuSlave: Send + Sync {
    /// The slave id it answers to.
    fn slave_id(&self) -> u8;
    /// The bus speed it runs at; on another speed it hears nothing.
    fn baud_rate(&self) -> u32;
    /// The reply to `request` (addressed to [`slave_id`](Self::slave_id)), or `None` when
    /// the device stays silent (a fault injected in the simulator).
    fn answer(&self, request: &[u8]) -> Option<Vec<u8>>;
}
