//! [`XArm`]: the [`Arm`] implementation over the controller's TCP protocol.

use std::sync::Arc;
use std::time::Duration;

use async_trait::async_trait;
use fastumi_core::{
    Arm, ArmModel, Clock, DeviceInfo, Error, JointState, Pose, Result, Stamped, Timestamp,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use tokio::net::TcpStream;

use crate::codes::{cmd, mode, set_state, state, state_name};
use crate::config::XArmConfig;
use crate::connection::{CommandKind, SharedConnection, TOOL_RS485_HOST_ID, XArmConnection};
use crate::error::XArmError;
use crate::protocol::{
    self, PROTOCOL_PRIVATE_V3, Report, VERSION_LEN, VersionInfo, get_f32s, parse_version,
};
use crate::report::{ReportReader, Watchdog};

/// An xArm (5, 6, 7 or Lite 6) driven over its controller's TCP protocol: commands on port
/// 502, joint state from a report socket (30003 by default).
///
/// Streaming follows the controller's servo mode: `enable` sends motion enable (all axes),
/// set mode 1 (servo) and set state 0; each `servo_joints` is one servo-j (code 29).
/// `joint_state` answers from the newest report without a round trip, and fails when the
/// report stream broke (kind `Connection`, seen as soon as the socket reports it) or went
/// silent (kind `Timeout`): the reader expects a report every report period and gives up
/// `report_slack_periods` after the expected arrival (one period by default). Either stops
/// the arm at once, from the reader, without waiting for the next call.
#[derive(Debug)]
pub struct XArm<C> {
    config: XArmConfig,
    model: ArmModel,
    clock: C,
    peer: String,
    conn: Option<SharedConnection>,
    reader: Option<ReportReader>,
    version: Option<VersionInfo>,
    enabled: bool,
}

impl<C: Clock + Clone + 'static> XArm<C> {
    /// An arm with `config`, whose kinematics are `model` (its joint count must match the
    /// configured model), stamping joint state with `clock`. Nothing is opened yet.
    pub fn new(config: XArmConfig, model: ArmModel, clock: C) -> Result<Self> {
        config.validate()?;
        if model.dof() != config.model.axes() {
            return Err(Error::config(
                "xarm settings",
                format!(
                    "model {} has {} joints but the arm model {} has {}",
                    config.model.name(),
                    config.model.axes(),
                    model.name,
                    model.dof()
                ),
            ));
        }
        let peer = format!("{}:{}", config.host, config.command_port);
        Ok(XArm {
            config,
            model,
            clock,
            peer,
            conn: None,
            reader: None,
            version: None,
            enabled: false,
        })
    }

    /// An arm with `config` and the SDK's built-in model of `config.model`
    /// (`crate::model::builtin_model`, with the `sim` feature).
    #[cfg(feature = "sim")]
    pub fn from_config(config: XArmConfig, clock: C) -> Result<Self> {
        let model = crate::model::builtin_model(config.model)?;
        Self::new(config, model, clock)
    }

    /// The settings.
    pub fn config(&self) -> &XArmConfig {
        &self.config
    }

    /// The command connection, to share with devices behind this controller (the xArm
    /// Gripper). `None` before `connect`.
    pub fn connection(&self) -> Option<SharedConnection> {
        self.conn.clone()
    }

    /// What code 1 answered at connect.
    pub fn version(&self) -> Option<&VersionInfo> {
        self.version.as_ref()
    }

    fn conn(&self, op: &str) -> Result<SharedConnection> {
        self.conn
            .clone()
            .ok_or_else(|| Error::not_enabled(format!("xArm {}", self.peer), op, "connect()"))
    }

    async fn command(
        &self,
        op: &str,
        code: u8,
        params: &[u8],
        kind: CommandKind,
    ) -> Result<Vec<u8>> {
        let conn = self.conn(op)?;
        let mut c = conn.lock().await;
        Ok(c.command(code, params, kind, None).await?)
    }

    async fn command_expect(&self, op: &str, code: u8, n: usize) -> Result<Vec<u8>> {
        let conn = self.conn(op)?;
        let mut c = conn.lock().await;
        Ok(c.command_expect(code, &[], n).await?)
    }

    /// The controller's error and warning codes (code 15); 0 means none.
    pub async fn error_warning(&self) -> Result<(u8, u8)> {
        let conn = self.conn("read errors")?;
        let mut c = conn.lock().await;
        Ok(c.error_warning().await?)
    }

    /// Clears the controller's error and warning (codes 16, 17). The arm stays disabled:
    /// call `enable` again to move.
    pub async fn clear_errors(&mut self) -> Result<()> {
        self.enabled = false;
        let conn = self.conn("clear errors")?;
        let mut c = conn.lock().await;
        c.request(cmd::CLEAN_ERROR, &[], None).await?;
        c.request(cmd::CLEAN_WARN, &[], None).await?;
        Ok(())
    }

    /// The robot state (code 13), see [`crate::codes::state`].
    pub async fn robot_state(&self) -> Result<u8> {
        let d = self.command_expect("read state", cmd::GET_STATE, 1).await?;
        Ok(d.first().copied().unwrap_or(0))
    }

    /// Joint positions asked on the command socket (code 42), in rad.
    pub async fn query_joints(&self) -> Result<Vec<f64>> {
        let d = self
            .command_expect("read joints", cmd::GET_JOINT_POS, 28)
            .await?;
        let q: [f32; 7] = get_f32s(&d, 0).ok_or_else(|| short(&self.peer, "code 42"))?;
        Ok(q.iter()
            .take(self.model.dof())
            .map(|v| f64::from(*v))
            .collect())
    }

    /// The TCP pose in the base frame (code 41), in m.
    pub async fn tcp_pose(&self) -> Result<Pose> {
        let d = self
            .command_expect("read TCP pose", cmd::GET_TCP_POSE, 24)
            .await?;
        let p: [f32; 6] = get_f32s(&d, 0).ok_or_else(|| short(&self.peer, "code 41"))?;
        let p = p.map(f64::from);
        if p.iter().any(|v| !v.is_finite()) {
            return Err(Error::protocol(
                format!("xArm {}", self.peer),
                format!("TCP pose {p:?} is not finite"),
            ));
        }
        Ok(Isometry3::from_parts(
            Translation3::new(p[0] / 1000.0, p[1] / 1000.0, p[2] / 1000.0),
            UnitQuaternion::from_euler_angles(p[3], p[4], p[5]),
        ))
    }

    /// The tool RS-485 as a Modbus RTU bus for a gripper backend, on this arm's connection
    /// (code 124; see [`XArmToolBus`](crate::XArmToolBus)). Needs `connect()` first.
    pub fn tool_bus(&self) -> Result<crate::XArmToolBus> {
        let conn = self.conn("reach the tool RS-485")?;
        Ok(crate::XArmToolBus::new(
            conn,
            Arc::new(self.clock.clone()),
            self.peer.clone(),
        ))
    }

    /// One Modbus RTU exchange on the tool RS-485 (code 124, host id 9): `rtu_frame` without
    /// CRC; the reply without CRC, from the slave id on.
    pub async fn tool_modbus(&self, rtu_frame: &[u8]) -> Result<Vec<u8>> {
        let conn = self.conn("tool RS-485")?;
        let mut c = conn.lock().await;
        Ok(c.tool_modbus(TOOL_RS485_HOST_ID, rtu_frame).await?)
    }

    /// The newest report, if the stream is healthy; otherwise the error that explains why
    /// not (and the arm is marked disabled).
    fn fresh_report(&mut self, op: &str) -> Result<(Report, Timestamp)> {
        let Some(reader) = &self.reader else {
            return Err(Error::not_enabled(
                format!("xArm {}", self.peer),
                op,
                "connect()",
            ));
        };
        let feed = reader.feed();
        if let Some(f) = &feed.failure {
            let e = f.clone();
            drop(feed);
            self.enabled = false;
            return Err(e.into());
        }
        let Some((report, at)) = feed.latest.clone() else {
            return Err(Error::Timeout {
                op: format!("first report from xArm {}", self.peer),
                after: XArmConfig::secs(self.config.reply_timeout_s),
            });
        };
        drop(feed);
        let age = self.clock.now().saturating_since(at);
        let limit = self.config.report_deadline();
        if age > limit {
            self.enabled = false;
            return Err(Error::Timeout {
                op: format!(
                    "report stream of xArm {} (port {}, last report {:.1} ms ago)",
                    self.config.host,
                    self.config.report_port(),
                    age.as_secs_f64() * 1e3
                ),
                after: limit,
            });
        }
        if let Some(code) = report.status.as_ref().map(|s| s.error).filter(|&c| c != 0) {
            self.enabled = false;
            return Err(XArmError::Controller {
                peer: self.peer.clone(),
                code,
            }
            .into());
        }
        Ok((report, at))
    }

    /// What the report reader has seen: for monitoring and for measuring how fast a
    /// silent stream is noticed. `None` before `connect`.
    pub fn report_watchdog(&self) -> Option<ReportWatchdog> {
        let reader = self.reader.as_ref()?;
        let f = reader.feed();
        Some(ReportWatchdog {
            reports: f.count,
            last_report_at: f.latest.as_ref().map(|(_, at)| *at),
            failed_at: f.failed_at,
            failure: f.failure.clone().map(Error::from),
            period: XArmConfig::secs(self.config.report_period()),
            deadline: self.config.report_deadline(),
        })
    }

    async fn best_effort_stop(&self) {
        if let Some(conn) = &self.conn {
            if let Ok(mut c) = tokio::time::timeout(Duration::from_millis(200), conn.lock()).await {
                let _ = c
                    .request(
                        cmd::SET_STATE,
                        &[set_state::STOP],
                        Some(Duration::from_millis(200)),
                    )
                    .await;
            }
        }
    }
}

/// The report reader's view of the stream (see [`XArm::report_watchdog`]).
#[derive(Debug)]
pub struct ReportWatchdog {
    /// Reports received since `connect`.
    pub reports: u64,
    /// When the newest report arrived (the arm's clock).
    pub last_report_at: Option<Timestamp>,
    /// When the reader gave up on the stream (and stopped the arm), if it did.
    pub failed_at: Option<Timestamp>,
    /// Why it gave up.
    pub failure: Option<Error>,
    /// The report period the watchdog expects.
    pub period: Duration,
    /// Allowed time between reports (expected arrival + slack).
    pub deadline: Duration,
}

fn short(peer: &str, what: &str) -> Error {
    Error::protocol(format!("xArm {peer}"), format!("{what} reply too short"))
}

#[async_trait]
impl<C: Clock + Clone + 'static> Arm for XArm<C> {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(DeviceInfo {
            backend: "xarm".into(),
            vendor: "UFactory".into(),
            model: self.config.model.name().into(),
            serial: self.version.as_ref().and_then(|v| v.serial.clone()),
            firmware: self
                .version
                .as_ref()
                .and_then(|v| v.firmware)
                .map(|(a, b, c)| format!("{a}.{b}.{c}")),
        })
    }

    fn model(&self) -> Result<ArmModel> {
        Ok(self.model.clone())
    }

    fn control_period(&self) -> Result<Duration> {
        Ok(XArmConfig::secs(self.config.control_period_s))
    }

    async fn connect(&mut self) -> Result<()> {
        // Connecting again while the link is healthy keeps it: a gripper reached through this
        // arm's tool RS-485 holds the same connection, and a second socket would fight it.
        let healthy = self.conn.is_some()
            && self
                .reader
                .as_ref()
                .is_some_and(|r| r.feed().failure.is_none());
        if healthy {
            return Ok(());
        }
        let cfg = &self.config;
        let connect_timeout = XArmConfig::secs(cfg.connect_timeout_s);
        let mut conn = XArmConnection::connect(
            &cfg.host,
            cfg.command_port,
            connect_timeout,
            XArmConfig::secs(cfg.reply_timeout_s),
        )
        .await?;
        let report_peer = format!("{}:{}", cfg.host, cfg.report_port());
        let stream = tokio::time::timeout(
            connect_timeout,
            TcpStream::connect((cfg.host.as_str(), cfg.report_port())),
        )
        .await
        .map_err(|_| Error::Timeout {
            op: format!("connect to xArm report socket {report_peer}"),
            after: connect_timeout,
        })?
        .map_err(|e| Error::Connection {
            device: format!("xArm report socket {report_peer}"),
            reason: e.to_string(),
        })?;
        // A standing error or warning must not stop the connect (it is read and cleared
        // afterwards), so the version reply's state byte is not checked here.
        let reply = conn.request(cmd::GET_VERSION, &[], None).await?;
        let data = reply.reply_data();
        let version = parse_version(data.get(..VERSION_LEN).unwrap_or(data), conn.peer())?;
        if version.firmware.is_some_and(|v| v >= (1, 8, 6)) {
            conn.set_protocol(PROTOCOL_PRIVATE_V3);
        }
        if let Some(axis) = version.axis.filter(|&a| usize::from(a) != cfg.model.axes()) {
            return Err(Error::config(
                "xarm settings",
                format!(
                    "model = {} ({} axes), but the controller at {} reports {axis} axes ({})",
                    cfg.model.name(),
                    cfg.model.axes(),
                    self.peer,
                    version.text
                ),
            ));
        }
        // Like the vendor's SDK: a warning left from before is logged and cleared, an error
        // stays for `enable` to report (and `clear_errors` to clear).
        let (err, warn) = conn.error_warning().await?;
        if warn != 0 {
            tracing::warn!(peer = %self.peer, warn, meaning = %crate::codes::warning_meaning(warn),
                "clearing a warning left on the controller");
            conn.request(cmd::CLEAN_WARN, &[], None).await?;
        }
        if err != 0 {
            tracing::warn!(peer = %self.peer, err, meaning = %crate::codes::error_meaning(err),
                "the controller has an error; enable() will refuse until clear_errors()");
        }
        tracing::info!(peer = %self.peer, version = %version.text, "xArm connected");
        let shared: SharedConnection = Arc::new(tokio::sync::Mutex::new(conn));
        let wait = XArmConfig::secs(cfg.reply_timeout_s);
        let watchdog = Watchdog {
            period: XArmConfig::secs(cfg.report_period()),
            deadline: cfg.report_deadline(),
            first_within: wait,
        };
        let mut reader = ReportReader::start(
            stream,
            report_peer.clone(),
            self.clock.clone(),
            shared.clone(),
            watchdog,
        );
        if !reader.wait_past(0, wait).await {
            return Err(Error::Timeout {
                op: format!("first report from {report_peer}"),
                after: wait,
            });
        }
        self.version = Some(version);
        self.conn = Some(shared);
        self.reader = Some(reader);
        self.fresh_report("connect")?;
        Ok(())
    }

    async fn enable(&mut self) -> Result<()> {
        let conn = self.conn("enable")?;
        self.fresh_report("enable")?;
        let mut c = conn.lock().await;
        let (err, _) = c.error_warning().await?;
        if err != 0 {
            return Err(XArmError::Controller {
                peer: self.peer.clone(),
                code: err,
            }
            .into());
        }
        let enable_timeout = XArmConfig::secs(self.config.enable_timeout_s);
        c.command(
            cmd::MOTION_ENABLE,
            &[8, 1],
            CommandKind::Plain,
            Some(enable_timeout),
        )
        .await?;
        // Firmware >= 1.10.0 takes a second byte (collision-detection parameter, 0).
        let new_set_mode = self
            .version
            .as_ref()
            .and_then(|v| v.firmware)
            .is_none_or(|v| v >= (1, 10, 0));
        let params: &[u8] = if new_set_mode {
            &[mode::SERVO, 0]
        } else {
            &[mode::SERVO]
        };
        c.command(cmd::SET_MODE, params, CommandKind::Plain, None)
            .await?;
        c.command(
            cmd::SET_STATE,
            &[set_state::MOTION],
            CommandKind::Plain,
            None,
        )
        .await?;
        let deadline = self.clock.now() + enable_timeout;
        loop {
            let d = c.command_expect(cmd::GET_STATE, &[], 1).await?;
            let s = d.first().copied().unwrap_or(0);
            if s == state::READY || s == state::MOVING {
                break;
            }
            if self.clock.now() > deadline {
                return Err(Error::not_enabled(
                    format!("xArm {}", self.peer),
                    format!("enable (the controller stays {})", state_name(s)),
                    "clearing the controller's stop condition",
                ));
            }
            drop(c);
            self.clock.sleep(Duration::from_millis(20)).await;
            c = conn.lock().await;
        }
        self.enabled = true;
        Ok(())
    }

    async fn disable(&mut self) -> Result<()> {
        self.enabled = false;
        let conn = self.conn("disable")?;
        let mut c = conn.lock().await;
        c.command(cmd::SET_STATE, &[set_state::STOP], CommandKind::Plain, None)
            .await?;
        c.command(cmd::MOTION_ENABLE, &[8, 0], CommandKind::Plain, None)
            .await?;
        Ok(())
    }

    async fn disconnect(&mut self) -> Result<()> {
        self.enabled = false;
        self.reader = None;
        self.conn = None;
        Ok(())
    }

    async fn joint_state(&mut self) -> Result<Stamped<JointState>> {
        let (report, at) = match self.fresh_report("joint_state") {
            Ok(r) => r,
            Err(e) => {
                self.best_effort_stop().await;
                return Err(e);
            }
        };
        let positions = report
            .joints_rad
            .iter()
            .take(self.model.dof())
            .map(|v| f64::from(*v))
            .collect();
        Ok(Stamped::new(
            at,
            JointState {
                positions,
                velocities: None,
            },
        ))
    }

    async fn servo_joints(&mut self, positions: &[f64]) -> Result<()> {
        if !self.enabled {
            return Err(Error::not_enabled(
                format!("xArm {}", self.peer),
                "servo_joints",
                "enable()",
            ));
        }
        if let Err(e) = self.fresh_report("servo_joints") {
            self.best_effort_stop().await;
            return Err(e);
        }
        self.model.check_positions(positions)?;
        let params = protocol::servo_j_params(
            positions,
            self.config.servo_speed_rad_s,
            self.config.servo_accel_rad_s2,
            0.0,
        );
        let r = self
            .command("servo_joints", cmd::SERVO_J, &params, CommandKind::Motion)
            .await;
        if let Err(e) = &r {
            tracing::warn!(peer = %self.peer, error = %e, "servo-j failed; the arm is stopped");
            self.enabled = false;
            self.best_effort_stop().await;
        }
        r.map(|_| ())
    }

    async fn stop(&mut self) -> Result<()> {
        self.enabled = false;
        let conn = self.conn("stop")?;
        let mut c = conn.lock().await;
        c.request(cmd::SET_STATE, &[set_state::STOP], None).await?;
        Ok(())
    }
}
