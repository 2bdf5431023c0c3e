//! [`XArmGripper`]: the xArm Gripper over the controller's tool RS-485 proxy.

use std::path::Path;
use std::sync::Arc;

use async_trait::async_trait;
use fastumi_core::{
    Clock, DeviceInfo, DeviceSection, Error, Gripper, GripperCommand, GripperProfile, Result,
    Stamped,
};
use fastumi_xarm::codes::gripper_error_meaning;
use fastumi_xarm::{SharedConnection, TOOL_RS485_HOST_ID, XArmConnection};

use crate::config::XArmGripperConfig;
use crate::registers::{
    self, CURRENT_POSITION, ENABLE, ERROR, GRIPPER_BAUD_RATE, MODE, RESET_ERROR, ReplyError, SPEED,
    TARGET_POSITION,
};

/// The xArm Gripper behind an xArm controller.
///
/// Built on the arm's connection ([`XArmGripper::on_arm_connection`], the normal case) it
/// opens no socket of its own; [`XArmGripper::standalone`] opens one to `host:port` for a
/// gripper driven without the arm backend.
pub struct XArmGripper {
    config: XArmGripperConfig,
    profile: GripperProfile,
    clock: Arc<dyn Clock>,
    conn: Option<SharedConnection>,
    owns_connection: bool,
    connected: bool,
    active: bool,
    speed_set: Option<u16>,
}

impl std::fmt::Debug for XArmGripper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("XArmGripper")
            .field("profile", &self.profile.name)
            .field("owns_connection", &self.owns_connection)
            .field("connected", &self.connected)
            .field("active", &self.active)
            .finish_non_exhaustive()
    }
}

fn resolve_profile(name_or_path: &str) -> Result<GripperProfile> {
    if GripperProfile::built_in_names().contains(&name_or_path) || !Path::new(name_or_path).exists()
    {
        GripperProfile::by_name(name_or_path)
    } else {
        GripperProfile::load(name_or_path)
    }
}

impl XArmGripper {
    /// A gripper that talks through the arm's command connection (get it from
    /// `fastumi_xarm::XArm::connection()` after the arm's `connect`).
    pub fn on_arm_connection(
        config: XArmGripperConfig,
        connection: SharedConnection,
        clock: Arc<dyn Clock>,
    ) -> Result<Self> {
        let mut g = Self::build(config, clock)?;
        g.conn = Some(connection);
        Ok(g)
    }

    /// The gripper a rig file's `[gripper]` section describes (`backend = "xarm-gripper"`),
    /// on the arm's connection.
    pub fn from_rig_section(
        section: &DeviceSection,
        connection: SharedConnection,
        clock: Arc<dyn Clock>,
    ) -> Result<Self> {
        if section.backend != "xarm-gripper" {
            return Err(Error::config(
                "[gripper]",
                format!("backend is {:?}, not \"xarm-gripper\"", section.backend),
            ));
        }
        Self::on_arm_connection(section.settings_as("gripper")?, connection, clock)
    }

    /// A gripper that opens its own connection to `config.host:config.port` on `connect`.
    /// Do not use it next to an arm backend on the same controller: share the arm's instead.
    pub fn standalone(config: XArmGripperConfig, clock: Arc<dyn Clock>) -> Result<Self> {
        if config.host.is_none() {
            return Err(Error::config(
                "xarm-gripper `host`",
                "required without an arm connection to share",
            ));
        }
        let mut g = Self::build(config, clock)?;
        g.owns_connection = true;
        Ok(g)
    }

    /// Like [`on_arm_connection`](Self::on_arm_connection) with an explicit profile.
    pub fn with_profile(
        config: XArmGripperConfig,
        profile: GripperProfile,
        connection: SharedConnection,
        clock: Arc<dyn Clock>,
    ) -> Result<Self> {
        config.validate()?;
        profile.validate()?;
        Ok(XArmGripper {
            config,
            profile,
            clock,
            conn: Some(connection),
            owns_connection: false,
            connected: false,
            active: false,
            speed_set: None,
        })
    }

    fn build(config: XArmGripperConfig, clock: Arc<dyn Clock>) -> Result<Self> {
        config.validate()?;
        let profile = resolve_profile(&config.profile)?;
        profile.validate()?;
        Ok(XArmGripper {
            config,
            profile,
            clock,
            conn: None,
            owns_connection: false,
            connected: false,
            active: false,
            speed_set: None,
        })
    }

    /// The connection in use (the arm's, when shared).
    pub fn connection(&self) -> Option<SharedConnection> {
        self.conn.clone()
    }

    fn device(&self) -> String {
        "xArm Gripper (tool RS-485 slave 8)".into()
    }

    fn conn(&self, op: &str) -> Result<SharedConnection> {
        match (&self.conn, self.connected) {
            (Some(c), true) => Ok(c.clone()),
            _ => Err(Error::not_enabled(self.device(), op, "connect()")),
        }
    }

    fn reply_error(&self, op: &str, e: ReplyError) -> Error {
        match e {
            ReplyError::Exception(code) => Error::protocol(
                self.device(),
                format!("{op}: Modbus exception {code} from the gripper"),
            ),
            ReplyError::Malformed(detail) => {
                Error::protocol(self.device(), format!("{op}: {detail}"))
            }
        }
    }

    async fn read(&self, op: &str, addr: u16, count: u16) -> Result<Vec<u16>> {
        let conn = self.conn(op)?;
        let reply = conn
            .lock()
            .await
            .tool_modbus(TOOL_RS485_HOST_ID, &registers::read_request(addr, count))
            .await?;
        registers::parse_read_reply(&reply, count).map_err(|e| self.reply_error(op, e))
    }

    async fn write(&self, op: &str, addr: u16, words: &[u16]) -> Result<()> {
        let conn = self.conn(op)?;
        let reply = conn
            .lock()
            .await
            .tool_modbus(TOOL_RS485_HOST_ID, &registers::write_request(addr, words))
            .await?;
        registers::parse_write_reply(&reply, addr, words.len() as u16)
            .map_err(|e| self.reply_error(op, e))
    }

    /// The gripper's error register (0 = none).
    pub async fn error_code(&self) -> Result<u16> {
        match self.read("read error", ERROR, 1).await?.as_slice() {
            [e] => Ok(*e),
            _ => Err(Error::protocol(self.device(), "error register: no value")),
        }
    }

    /// Clears the gripper's error (register 0x0109).
    pub async fn reset_error(&self) -> Result<()> {
        self.write("reset error", RESET_ERROR, &[1]).await
    }

    async fn check_error(&self) -> Result<()> {
        match self.error_code().await? {
            0 => Ok(()),
            code => Err(Error::DeviceFault {
                device: self.device(),
                code: i64::from(code),
                meaning: gripper_error_meaning(code),
            }),
        }
    }

    /// The finger position register (0 closed .. 850 open by default).
    pub async fn position(&self) -> Result<i32> {
        match self
            .read("read position", CURRENT_POSITION, 2)
            .await?
            .as_slice()
        {
            [hi, lo] => {
                let (h, l) = (hi.to_be_bytes(), lo.to_be_bytes());
                Ok(i32::from_be_bytes([h[0], h[1], l[0], l[1]]))
            }
            _ => Err(Error::protocol(self.device(), "position: no value")),
        }
    }

    /// The vendor SDK's bus check: the tool RS-485 must run at 2 Mbaud (index 11).
    async fn check_baud(&self) -> Result<()> {
        let conn = self.conn("check the tool bus speed")?;
        fastumi_xarm::tool_bus::ensure_tool_baud(
            &conn,
            self.clock.as_ref(),
            GRIPPER_BAUD_RATE,
            &self.device(),
        )
        .await
    }

    fn speed_value(&self, speed_mps: Option<f64>) -> u16 {
        match speed_mps.filter(|v| v.is_finite() && *v > 0.0) {
            None => self.config.default_speed,
            Some(v) => {
                let f = (v / self.profile.max_speed_mps).clamp(0.0, 1.0);
                ((f * f64::from(self.config.max_speed)).round() as u16).max(1)
            }
        }
    }
}

#[async_trait]
impl Gripper for XArmGripper {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(DeviceInfo {
            backend: "xarm-gripper".into(),
            vendor: "UFactory".into(),
            model: format!("xArm Gripper ({})", self.profile.name),
            serial: None,
            firmware: None,
        })
    }

    fn profile(&self) -> Result<GripperProfile> {
        Ok(self.profile.clone())
    }

    async fn connect(&mut self) -> Result<()> {
        if self.owns_connection && self.conn.is_none() {
            let host = self.config.host.clone().unwrap_or_default();
            let c = XArmConnection::connect(
                &host,
                self.config.port,
                self.config.reply_timeout(),
                self.config.reply_timeout(),
            )
            .await?;
            self.conn = Some(Arc::new(tokio::sync::Mutex::new(c)));
        }
        if self.conn.is_none() {
            return Err(Error::not_enabled(
                self.device(),
                "connect",
                "the arm's connect() (the gripper shares its connection)",
            ));
        }
        self.connected = true;
        self.active = false;
        Ok(())
    }

    /// Bus check, error check and reset, enable, position mode, speed.
    async fn activate(&mut self) -> Result<()> {
        if !self.connected {
            return Err(Error::not_enabled(self.device(), "activate", "connect()"));
        }
        self.active = false;
        if self.config.check_baud {
            self.check_baud().await?;
        }
        if self.error_code().await? != 0 {
            self.reset_error().await?;
            self.check_error().await?;
        }
        self.write("enable", ENABLE, &[1]).await?;
        self.write("set position mode", MODE, &[0]).await?;
        let speed = self.config.default_speed;
        self.write("set speed", SPEED, &[speed]).await?;
        self.speed_set = Some(speed);
        self.active = true;
        Ok(())
    }

    async fn disconnect(&mut self) -> Result<()> {
        if self.owns_connection {
            self.conn = None;
        }
        self.connected = false;
        self.active = false;
        Ok(())
    }

    /// The opening from the position register; a gripper error is a `DeviceFault`.
    async fn width(&mut self) -> Result<Stamped<f64>> {
        self.check_error().await?;
        let p = self.position().await?;
        Ok(Stamped::new(
            self.clock.now(),
            self.config.width_m(p, self.profile.max_width_m),
        ))
    }

    async fn command(&mut self, command: GripperCommand) -> Result<()> {
        if !self.active {
            return Err(Error::not_enabled(self.device(), "command", "activate()"));
        }
        let max = self.profile.max_width_m;
        if !(command.width_m.is_finite() && (0.0..=max).contains(&command.width_m)) {
            return Err(Error::out_of_limit(
                "xArm Gripper width (m)",
                command.width_m,
                format!("[0, {max}]"),
            ));
        }
        let speed = self.speed_value(command.speed_mps);
        if self.speed_set != Some(speed) {
            self.write("set speed", SPEED, &[speed]).await?;
            self.speed_set = Some(speed);
        }
        let target = self.config.position_for(command.width_m, max);
        self.write(
            "set target position",
            TARGET_POSITION,
            &registers::split_i32(target),
        )
        .await?;
        self.check_error().await
    }
}
