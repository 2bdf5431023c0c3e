//! The tool RS-485 as a Modbus RTU bus for any device on the flange: its speed (tool
//! registers through codes 127/128) and [`XArmToolBus`], an
//! `fastumi_core::device::RtuTunnel` over code 124 on the arm's own connection.

use std::sync::Arc;
use std::time::Duration;

use async_trait::async_trait;
use fastumi_core::device::RtuTunnel;
use fastumi_core::{Clock, Error, Result};

use crate::codes::cmd;
use crate::connection::{CommandKind, SharedConnection, TOOL_RS485_HOST_ID, XArmConnection};

/// Tool register holding the RS-485 baud index (read with code 128, written with 127).
pub const TOOL_BAUD_REGISTER: u16 = 0x0A0B;
/// Tool register that reboots the tool board (after a baud change).
pub const TOOL_SOFT_REBOOT: u16 = 0x0607;
/// The controller's baud table: the index is what the baud register holds (the vendor
/// SDK's list; 2 000 000, index 11, is the xArm Gripper's speed, 115 200, index 5, the
/// Robotiq's).
pub const TOOL_BAUD_RATES: [u32; 13] = [
    4800, 9600, 19200, 38400, 57600, 115_200, 230_400, 460_800, 921_600, 1_000_000, 1_500_000,
    2_000_000, 2_500_000,
];

/// The baud index of `baud_rate`, if the controller offers it.
pub fn baud_index(baud_rate: u32) -> Option<i32> {
    TOOL_BAUD_RATES
        .iter()
        .position(|b| *b == baud_rate)
        .and_then(|i| i32::try_from(i).ok())
}

/// Reads a tool register (code 128).
pub async fn read_tool_register(c: &mut XArmConnection, addr: u16) -> Result<i32> {
    let a = addr.to_be_bytes();
    let data = c
        .command(
            cmd::TOOL_REG_READ16,
            &[TOOL_RS485_HOST_ID, a[0], a[1]],
            CommandKind::Plain,
            None,
        )
        .await?;
    match data.get(..4) {
        Some(b) => Ok(i32::from_be_bytes([b[0], b[1], b[2], b[3]])),
        None => Err(Error::protocol(
            c.peer(),
            format!(
                "tool register 0x{addr:04X}: {} data bytes, 4 expected",
                data.len()
            ),
        )),
    }
}

/// Writes a tool register (code 127) at `addr` as given (the baud register is written at
/// its address with bit 12 set, read without: the vendor SDK's convention).
pub async fn write_tool_register(c: &mut XArmConnection, addr: u16, value: f32) -> Result<()> {
    let a = addr.to_be_bytes();
    let mut p = vec![TOOL_RS485_HOST_ID, a[0], a[1]];
    // Sic: the value travels as an f32, little-endian.
    p.extend_from_slice(&value.to_le_bytes());
    c.command(cmd::TOOL_REG_WRITE16, &p, CommandKind::Plain, None)
        .await?;
    Ok(())
}

/// Sets the tool RS-485 to `baud_rate` if it runs at another speed, as the vendor SDK does:
/// write the index, wait 300 ms, reboot the tool board, wait 1 s, read it back. `device`
/// names who asked, for the messages.
pub async fn ensure_tool_baud(
    conn: &SharedConnection,
    clock: &dyn Clock,
    baud_rate: u32,
    device: &str,
) -> Result<()> {
    let Some(wanted) = baud_index(baud_rate) else {
        return Err(Error::config(
            device,
            format!("the xArm tool RS-485 offers no {baud_rate} baud (one of {TOOL_BAUD_RATES:?})"),
        ));
    };
    let index = read_tool_register(&mut *conn.lock().await, TOOL_BAUD_REGISTER).await?;
    if index == wanted {
        return Ok(());
    }
    tracing::info!(
        index,
        wanted,
        "setting the tool RS-485 to {baud_rate} baud for {device}"
    );
    write_tool_register(
        &mut *conn.lock().await,
        TOOL_BAUD_REGISTER | 0x1000,
        wanted as f32,
    )
    .await?;
    clock.sleep(Duration::from_millis(300)).await;
    write_tool_register(&mut *conn.lock().await, TOOL_SOFT_REBOOT, 1.0).await?;
    clock.sleep(Duration::from_secs(1)).await;
    let index = read_tool_register(&mut *conn.lock().await, TOOL_BAUD_REGISTER).await?;
    if index != wanted {
        return Err(Error::DeviceFault {
            device: device.into(),
            code: i64::from(index),
            meaning: format!(
                "the tool RS-485 baud index did not change to {wanted} ({baud_rate} baud)"
            ),
        });
    }
    Ok(())
}

/// The tool RS-485 reached through code 124 on a connection shared with the arm (no second
/// socket): hand it to a gripper backend that speaks Modbus RTU, e.g.
/// `fastumi_robotiq::RobotiqGripper::over_tunnel`.
#[derive(Clone)]
pub struct XArmToolBus {
    conn: SharedConnection,
    clock: Arc<dyn Clock>,
    peer: String,
}

impl std::fmt::Debug for XArmToolBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("XArmToolBus")
            .field("peer", &self.peer)
            .finish()
    }
}

impl XArmToolBus {
    /// The tool bus behind `conn` (sleeping on `clock` during a baud change).
    pub fn new(conn: SharedConnection, clock: Arc<dyn Clock>, peer: impl Into<String>) -> Self {
        XArmToolBus {
            conn,
            clock,
            peer: peer.into(),
        }
    }
}

#[async_trait]
impl RtuTunnel for XArmToolBus {
    async fn open(&self, baud_rate: u32) -> Result<()> {
        ensure_tool_baud(&self.conn, self.clock.as_ref(), baud_rate, &self.carrier()).await
    }

    async fn transact(&self, request: &[u8]) -> Result<Vec<u8>> {
        let mut c = self.conn.lock().await;
        Ok(c.tool_modbus(TOOL_RS485_HOST_ID, request).await?)
    }

    fn carrier(&self) -> String {
        format!("xArm {} tool RS-485", self.peer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_baud_table_matches_the_vendor_indices() {
        assert_eq!(baud_index(2_000_000), Some(11));
        assert_eq!(baud_index(115_200), Some(5));
        assert_eq!(baud_index(12_345), None);
    }
}
