//! [`RobotiqGripper`]: one gripper type over the three transports.

use std::sync::Arc;
use std::time::Duration;

use async_trait::async_trait;
use fastumi_core::device::RtuTunnel;
use fastumi_core::{
    Clock, DeviceInfo, DeviceSection, Error, Gripper, GripperCommand, GripperProfile, Result,
    Stamped, Timestamp,
};
use tokio_modbus::client::Context;
use tokio_modbus::prelude::*;
use tokio_serial::SerialPortBuilderExt;

use crate::config::{RobotiqConfig, Transport};
use crate::error::RobotiqError;
use crate::profile::{EncoderRange, resolve_profile};
use crate::registers::{
    ACTION_REGISTER, ActionRequest, Activation, BLOCK_LEN, FaultClass, ObjectDetection,
    STATUS_REGISTER, Status, fault_info,
};
use crate::urcap::UrcapClient;

/// How a move ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MoveOutcome {
    /// The fingers reached the requested position.
    Reached {
        /// Opening (m).
        width_m: f64,
    },
    /// The fingers stopped on an object (gOBJ 1 or 2) before the requested position.
    ObjectDetected {
        /// Opening where they stopped (m).
        width_m: f64,
        /// True when the contact happened while closing.
        closing: bool,
    },
}

enum Link {
    Rtu(Context),
    Urcap(UrcapClient),
    Tunnel(Arc<dyn RtuTunnel>),
}

/// A Robotiq 2F-85 or 2F-140 on Modbus RTU (serial or TCP) or the URCap socket.
///
/// `command` writes the request and returns once the gripper has taken it (it does not wait
/// for the fingers); [`move_and_wait`](Self::move_and_wait) waits for the motion to end and
/// reports object detection. Every reply is awaited for `reply_timeout_s`; after a timeout
/// the link is re-opened before the next request.
pub struct RobotiqGripper {
    config: RobotiqConfig,
    profile: GripperProfile,
    clock: Arc<dyn Clock>,
    tunnel: Option<Arc<dyn RtuTunnel>>,
    link: Option<Link>,
    connected: bool,
    active: bool,
}

impl std::fmt::Debug for RobotiqGripper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotiqGripper")
            .field("transport", &self.config.transport)
            .field("peer", &self.config.peer())
            .field("profile", &self.profile.name)
            .field("connected", &self.connected)
            .field("active", &self.active)
            .finish()
    }
}

impl RobotiqGripper {
    /// A gripper with `config`, its profile resolved from `config.profile`.
    pub fn new(config: RobotiqConfig, clock: Arc<dyn Clock>) -> Result<Self> {
        let profile = resolve_profile(&config.profile)?;
        Self::with_profile(config, profile, clock)
    }

    /// The gripper a rig file's `[gripper]` section describes (`backend = "robotiq"`).
    pub fn from_rig_section(section: &DeviceSection, clock: Arc<dyn Clock>) -> Result<Self> {
        if section.backend != "robotiq" {
            return Err(Error::config(
                "[gripper]",
                format!("backend is {:?}, not \"robotiq\"", section.backend),
            ));
        }
        Self::new(section.settings_as("gripper")?, clock)
    }

    /// A gripper with an explicit profile (`config.profile` is ignored).
    pub fn with_profile(
        config: RobotiqConfig,
        profile: GripperProfile,
        clock: Arc<dyn Clock>,
    ) -> Result<Self> {
        config.validate()?;
        profile.validate()?;
        Ok(RobotiqGripper {
            config,
            profile,
            clock,
            tunnel: None,
            link: None,
            connected: false,
            active: false,
        })
    }

    /// A gripper on a Modbus RTU bus another device carries, e.g. an xArm's tool RS-485:
    /// `RobotiqGripper::over_tunnel(config, profile, Arc::new(arm.tool_bus()?), clock)`.
    /// `config.transport` becomes [`Transport::Tunnel`]; its address and serial port are
    /// not used, its `baud_rate` is the speed the carrier sets on `connect`.
    pub fn over_tunnel(
        config: RobotiqConfig,
        profile: GripperProfile,
        tunnel: Arc<dyn RtuTunnel>,
        clock: Arc<dyn Clock>,
    ) -> Result<Self> {
        let config = RobotiqConfig {
            transport: Transport::Tunnel,
            address: Some(tunnel.carrier()),
            ..config
        };
        let mut g = Self::with_profile(config, profile, clock)?;
        g.tunnel = Some(tunnel);
        Ok(g)
    }

    /// The settings in use (including the encoder range after [`calibrate`](Self::calibrate)).
    pub fn config(&self) -> &RobotiqConfig {
        &self.config
    }

    fn peer(&self) -> String {
        format!("{} {}", self.config.transport.name(), self.config.peer())
    }

    // Not an `async fn`: the future must not hold `&self` (the modbus context is not Sync).
    fn open_link(
        &self,
    ) -> impl std::future::Future<Output = std::result::Result<Link, RobotiqError>> + Send + use<>
    {
        open_link(self.config.clone(), self.peer(), self.tunnel.clone())
    }

    /// A fresh link; on a tunnel the carrier first sets the bus to `baud_rate`. (Not an
    /// `async fn`, for the reason above.)
    fn new_link(&self) -> impl std::future::Future<Output = Result<Link>> + Send + use<> {
        let tunnel = self.tunnel.clone();
        let on_tunnel = self.config.transport == Transport::Tunnel;
        let baud_rate = self.config.baud_rate;
        let open = self.open_link();
        async move {
            if on_tunnel {
                tunnel.ok_or_else(no_tunnel)?.open(baud_rate).await?;
            }
            Ok(open.await?)
        }
    }

    async fn link(&mut self, op: &str) -> Result<&mut Link> {
        if !self.connected {
            return Err(Error::not_enabled(self.peer(), op, "connect()"));
        }
        if self.link.is_none() {
            self.link = Some(self.new_link().await?);
        }
        let peer = self.peer();
        self.link
            .as_mut()
            .ok_or_else(|| Error::not_enabled(peer, op, "connect()"))
    }

    /// Runs one request; a failed link is dropped so the next request re-opens it.
    async fn rtu<T, F>(&mut self, op: &str, f: F) -> Result<T>
    where
        F: AsyncFnOnce(&mut Context) -> tokio_modbus::Result<T>,
    {
        let timeout = self.config.reply_timeout();
        let peer = self.peer();
        let Link::Rtu(ctx) = self.link(op).await? else {
            return Err(Error::protocol(&peer, format!("{op} needs an RTU link")));
        };
        let outcome = tokio::time::timeout(timeout, f(ctx)).await;
        let err = match outcome {
            Ok(Ok(Ok(v))) => return Ok(v),
            Ok(Ok(Err(exception))) => {
                // The exchange itself was well formed: the link stays usable.
                return Err(RobotiqError::Exception {
                    op: op.into(),
                    peer,
                    exception: exception.to_string(),
                }
                .into());
            }
            Ok(Err(tokio_modbus::Error::Transport(source))) => RobotiqError::Transport {
                op: op.into(),
                peer,
                source,
            },
            Ok(Err(tokio_modbus::Error::Protocol(p))) => RobotiqError::Protocol {
                op: op.into(),
                peer,
                detail: p.to_string(),
            },
            Err(_) => RobotiqError::Timeout {
                op: op.into(),
                peer,
                after: timeout,
            },
        };
        self.link = None;
        Err(err.into())
    }

    async fn urcap<T, F>(&mut self, op: &str, f: F) -> Result<T>
    where
        F: AsyncFnOnce(&mut UrcapClient) -> std::result::Result<T, RobotiqError>,
    {
        let peer = self.peer();
        let Link::Urcap(client) = self.link(op).await? else {
            return Err(Error::protocol(&peer, format!("{op} needs a URCap link")));
        };
        match f(client).await {
            Ok(v) => Ok(v),
            Err(e) => {
                // A protocol reply is still a complete exchange; anything else desyncs.
                if !matches!(e, RobotiqError::Protocol { .. }) {
                    self.link = None;
                }
                Err(e.into())
            }
        }
    }

    /// One request on a tunnel: `pdu` is function code and data; the reply's is returned.
    /// A Modbus exception leaves the link usable; no reply or a malformed one drops it.
    async fn tunneled(&mut self, op: &str, pdu: &[u8]) -> Result<Vec<u8>> {
        let timeout = self.config.reply_timeout();
        let peer = self.peer();
        let slave = self.config.slave_id;
        let Link::Tunnel(t) = self.link(op).await? else {
            return Err(Error::protocol(&peer, format!("{op} needs a tunnel")));
        };
        let t = t.clone();
        let function = pdu.first().copied().unwrap_or_default();
        let mut request = vec![slave];
        request.extend_from_slice(pdu);
        let err = match tokio::time::timeout(timeout, t.transact(&request)).await {
            Err(_) => RobotiqError::Timeout {
                op: op.into(),
                peer,
                after: timeout,
            },
            Ok(Err(e)) => {
                self.link = None;
                return Err(e);
            }
            Ok(Ok(reply)) => match crate::registers::check_reply(slave, function, &reply) {
                Ok(data) => return Ok(data.to_vec()),
                Err(crate::registers::ReplyFault::Exception(code)) => {
                    return Err(RobotiqError::Exception {
                        op: op.into(),
                        peer,
                        exception: format!("code {code}"),
                    }
                    .into());
                }
                Err(crate::registers::ReplyFault::Silent) => RobotiqError::Timeout {
                    op: op.into(),
                    peer,
                    after: timeout,
                },
                Err(crate::registers::ReplyFault::Malformed(detail)) => RobotiqError::Protocol {
                    op: op.into(),
                    peer,
                    detail,
                },
            },
        };
        self.link = None;
        Err(err.into())
    }

    /// Writes the three action registers (function 16).
    async fn write_action_registers(&mut self, regs: [u16; 3]) -> Result<()> {
        if self.config.transport == Transport::Tunnel {
            let pdu = crate::registers::write_registers_pdu(ACTION_REGISTER, &regs);
            let data = self.tunneled("write action registers", &pdu).await?;
            if data.get(..4) != pdu.get(1..5) {
                self.link = None;
                return Err(RobotiqError::Protocol {
                    op: "write action registers".into(),
                    peer: self.peer(),
                    detail: format!("the reply {data:02X?} does not echo the address and count"),
                }
                .into());
            }
            return Ok(());
        }
        self.rtu("write action registers", async |ctx| {
            ctx.write_multiple_registers(ACTION_REGISTER, &regs).await
        })
        .await
    }

    /// Reads the three status registers (function 4).
    async fn read_status_registers(&mut self) -> Result<Vec<u16>> {
        if self.config.transport == Transport::Tunnel {
            let pdu = crate::registers::read_input_pdu(STATUS_REGISTER, BLOCK_LEN);
            let data = self.tunneled("read status registers", &pdu).await?;
            return match crate::registers::registers_of(&data) {
                Some(regs) => Ok(regs),
                None => {
                    self.link = None;
                    Err(RobotiqError::Protocol {
                        op: "read status registers".into(),
                        peer: self.peer(),
                        detail: format!("a byte count that does not match: {data:02X?}"),
                    }
                    .into())
                }
            };
        }
        self.rtu("read status registers", async |ctx| {
            ctx.read_input_registers(STATUS_REGISTER, BLOCK_LEN).await
        })
        .await
    }

    /// Writes an action request.
    async fn write_action(&mut self, a: ActionRequest) -> Result<()> {
        match self.config.transport {
            Transport::Urcap => {
                let mut vars: Vec<(&str, i64)> = Vec::new();
                if a.go_to {
                    vars.extend([
                        ("POS", i64::from(a.position)),
                        ("SPE", i64::from(a.speed)),
                        ("FOR", i64::from(a.force)),
                        ("GTO", 1),
                    ]);
                } else {
                    // GTO first: a reset with GTO still set would raise fault 0x07, and
                    // an activation with it set would start the old move afterwards.
                    vars.extend([("GTO", 0), ("ACT", i64::from(a.activate)), ("ATR", 0)]);
                }
                self.urcap("write action", async |c| {
                    if a.go_to {
                        c.set(&vars).await
                    } else {
                        // One variable per line, as the URCap's own clients do for reset and
                        // activation.
                        for v in &vars {
                            c.set(std::slice::from_ref(v)).await?;
                        }
                        Ok(())
                    }
                })
                .await
            }
            _ => self.write_action_registers(a.to_registers()).await,
        }
    }

    /// Reads and decodes the gripper status.
    pub async fn status(&mut self) -> Result<Status> {
        match self.config.transport {
            Transport::Urcap => {
                self.urcap("read status", async |c| {
                    let mut v = [0i64; 7];
                    for (slot, name) in v
                        .iter_mut()
                        .zip(["ACT", "GTO", "STA", "OBJ", "FLT", "PRE", "POS"])
                    {
                        *slot = c.get(name).await?;
                    }
                    let [act, gto, sta, obj, flt, pre, pos] = v;
                    let byte = |x: i64| x.clamp(0, 255) as u8;
                    Ok(Status {
                        activated: act != 0,
                        go_to: gto != 0,
                        activation: Activation::from_bits(byte(sta)),
                        object: ObjectDetection::from_bits(byte(obj)),
                        fault: byte(flt) & 0x0F,
                        controller_fault: 0,
                        requested_position: byte(pre),
                        position: byte(pos),
                        current: 0,
                    })
                })
                .await
            }
            _ => {
                let regs = self.read_status_registers().await?;
                match regs.as_slice() {
                    [a, b, c] => Ok(Status::from_registers([*a, *b, *c])),
                    other => Err(RobotiqError::Protocol {
                        op: "read status registers".into(),
                        peer: self.peer(),
                        detail: format!("{} registers instead of 3", other.len()),
                    }
                    .into()),
                }
            }
        }
    }

    /// The status, or the fault it reports as an error.
    async fn checked_status(&mut self, tolerate: &[u8]) -> Result<Status> {
        let s = self.status().await?;
        if s.fault != 0 && !tolerate.contains(&s.fault) {
            return Err(RobotiqError::fault(&self.peer(), s.fault).into());
        }
        Ok(s)
    }

    async fn wait_for(
        &mut self,
        what: &str,
        timeout_s: f64,
        tolerate: &[u8],
        done: impl Fn(&Status) -> bool,
    ) -> Result<Status> {
        let after = Duration::from_secs_f64(timeout_s);
        let deadline: Timestamp = self.clock.now() + after;
        let period = Duration::from_secs_f64(self.config.poll_period_s);
        loop {
            let s = self.checked_status(tolerate).await?;
            if done(&s) {
                return Ok(s);
            }
            if self.clock.now() >= deadline {
                return Err(Error::Timeout {
                    op: format!("robotiq {what} ({})", self.peer()),
                    after,
                });
            }
            self.clock.sleep(period).await;
        }
    }

    fn width_of(&self, count: u8) -> f64 {
        self.config.encoder.width_m(count, self.profile.max_width_m)
    }

    fn speed_count(&self, speed_mps: Option<f64>) -> u8 {
        let Some(v) = speed_mps.filter(|v| v.is_finite()) else {
            return self.config.default_speed;
        };
        let (lo, hi) = (self.config.min_speed_mps, self.profile.max_speed_mps);
        if hi <= lo {
            return 255;
        }
        ((v - lo) / (hi - lo) * 255.0).round().clamp(0.0, 255.0) as u8
    }

    fn force_count(&self, force_n: Option<f64>) -> u8 {
        let Some(f) = force_n.filter(|v| v.is_finite()) else {
            return self.config.default_force;
        };
        let (lo, hi) = (self.config.min_force_n, self.config.max_force_n);
        ((f - lo) / (hi - lo) * 255.0).round().clamp(0.0, 255.0) as u8
    }

    fn require_active(&self, op: &str) -> Result<()> {
        if self.active {
            Ok(())
        } else {
            Err(Error::not_enabled(self.peer(), op, "activate()"))
        }
    }

    /// Sends a go-to request in raw counts and checks that the gripper took it.
    pub async fn go_to_counts(&mut self, position: u8, speed: u8, force: u8) -> Result<()> {
        self.require_active("go_to")?;
        self.write_action(ActionRequest::go_to(position, speed, force))
            .await?;
        self.checked_status(&[]).await.map(|_| ())
    }

    /// Waits until the current motion ends (gPR echoes the request and gOBJ != 0).
    pub async fn wait_settled(&mut self, position: u8, timeout_s: f64) -> Result<Status> {
        self.wait_for("motion", timeout_s, &[], |s| {
            s.requested_position == position && s.object.settled()
        })
        .await
    }

    /// Moves to a width and waits until the fingers stop, reporting object detection.
    pub async fn move_and_wait(
        &mut self,
        command: GripperCommand,
        timeout_s: f64,
    ) -> Result<MoveOutcome> {
        self.command(command).await?;
        let target = self
            .config
            .encoder
            .count_for(command.width_m, self.profile.max_width_m);
        let s = self.wait_settled(target, timeout_s).await?;
        let width_m = self.width_of(s.position);
        Ok(match s.object {
            ObjectDetection::ContactClosing => MoveOutcome::ObjectDetected {
                width_m,
                closing: true,
            },
            ObjectDetection::ContactOpening => MoveOutcome::ObjectDetected {
                width_m,
                closing: false,
            },
            _ => MoveOutcome::Reached { width_m },
        })
    }

    /// Measures the encoder range the way public drivers do: open fully, then close fully,
    /// slowly and with the least force, and record where the fingers stopped. Nothing may be
    /// between the fingers. The measured range replaces the configured one and is returned.
    pub async fn calibrate(&mut self, timeout_s: f64) -> Result<EncoderRange> {
        self.go_to_counts(0, 64, 1).await?;
        let open = self.wait_settled(0, timeout_s).await?;
        self.go_to_counts(255, 64, 1).await?;
        let closed = self.wait_settled(255, timeout_s).await?;
        if closed.object.object_detected() || open.object.object_detected() {
            return Err(Error::invalid_data(
                format!("robotiq calibration ({})", self.peer()),
                "the fingers stopped on an object: clear the gripper and retry",
            ));
        }
        let range = EncoderRange {
            open_count: open.position,
            closed_count: closed.position,
        };
        range.validate()?;
        self.config.encoder = range;
        Ok(range)
    }
}

#[async_trait]
impl Gripper for RobotiqGripper {
    fn info(&self) -> Result<DeviceInfo> {
        let model = if self.profile.max_width_m > 0.1 {
            "2F-140"
        } else {
            "2F-85"
        };
        Ok(DeviceInfo {
            backend: "robotiq".into(),
            vendor: "Robotiq".into(),
            model: format!("{model} ({} via {})", self.profile.name, self.peer()),
            serial: None,
            firmware: None,
        })
    }

    fn profile(&self) -> Result<GripperProfile> {
        Ok(self.profile.clone())
    }

    async fn connect(&mut self) -> Result<()> {
        self.link = Some(self.new_link().await?);
        self.connected = true;
        self.active = false;
        Ok(())
    }

    /// Reset (rACT = 0), wait for gSTA = 0, set rACT, wait for gSTA = 3. A major fault is
    /// cleared by this sequence, since it is the rising edge on rACT the manual asks for.
    async fn activate(&mut self) -> Result<()> {
        if !self.connected {
            return Err(Error::not_enabled(self.peer(), "activate", "connect()"));
        }
        self.active = false;
        let timeout_s = self.config.activation_timeout_s;
        self.write_action(ActionRequest::RESET).await?;
        // A latched fault is still shown until the reset has been taken: tolerate them here.
        let all_faults: Vec<u8> = (1..=15).collect();
        self.wait_for("reset", timeout_s, &all_faults, |s| {
            !s.activated && s.activation == Activation::Reset
        })
        .await?;
        self.write_action(ActionRequest::ACTIVATE).await?;
        // 0x05 "action delayed: activation must complete first" is expected meanwhile.
        self.wait_for("activation", timeout_s, &[0x05], |s| {
            s.activation == Activation::Completed
        })
        .await?;
        self.active = true;
        Ok(())
    }

    async fn disconnect(&mut self) -> Result<()> {
        if let Some(Link::Rtu(mut ctx)) = self.link.take() {
            let _ = ctx.disconnect().await;
        }
        self.connected = false;
        self.active = false;
        Ok(())
    }

    /// The opening from gPO; a reported fault is an error of kind `DeviceFault`.
    async fn width(&mut self) -> Result<Stamped<f64>> {
        let s = self.checked_status(&[]).await?;
        Ok(Stamped::new(self.clock.now(), self.width_of(s.position)))
    }

    async fn command(&mut self, command: GripperCommand) -> Result<()> {
        self.require_active("command")?;
        let max = self.profile.max_width_m;
        if !(command.width_m.is_finite() && (0.0..=max).contains(&command.width_m)) {
            return Err(Error::out_of_limit(
                "robotiq gripper width (m)",
                command.width_m,
                format!("[0, {max}]"),
            ));
        }
        let position = self.config.encoder.count_for(command.width_m, max);
        let speed = self.speed_count(command.speed_mps);
        let force = self.force_count(command.force_n);
        self.go_to_counts(position, speed, force).await
    }
}

/// The error for a tunnel transport without a carrier.
fn no_tunnel() -> Error {
    Error::config(
        "robotiq `transport = \"tunnel\"`",
        "needs the carrier: build the gripper with RobotiqGripper::over_tunnel (e.g. with XArm::tool_bus())",
    )
}

async fn open_link(
    config: RobotiqConfig,
    peer: String,
    tunnel: Option<Arc<dyn RtuTunnel>>,
) -> std::result::Result<Link, RobotiqError> {
    let timeout = config.reply_timeout();
    let transport_err = |source| RobotiqError::Transport {
        op: "connect".into(),
        peer: peer.clone(),
        source,
    };
    let slave = Slave(config.slave_id);
    match config.transport {
        Transport::Tunnel => match tunnel {
            Some(t) => Ok(Link::Tunnel(t)),
            None => Err(RobotiqError::Protocol {
                op: "connect".into(),
                peer,
                detail: no_tunnel().to_string(),
            }),
        },
        Transport::Urcap => {
            let address = config.address.clone().unwrap_or_default();
            Ok(Link::Urcap(UrcapClient::connect(&address, timeout).await?))
        }
        Transport::RtuTcp => {
            let address = config.address.clone().unwrap_or_default();
            let stream =
                match tokio::time::timeout(timeout, tokio::net::TcpStream::connect(&address)).await
                {
                    Ok(s) => s.map_err(transport_err)?,
                    Err(_) => {
                        return Err(RobotiqError::Timeout {
                            op: "connect".into(),
                            peer,
                            after: timeout,
                        });
                    }
                };
            let _ = stream.set_nodelay(true);
            Ok(Link::Rtu(tokio_modbus::client::rtu::attach_slave(
                stream, slave,
            )))
        }
        Transport::RtuSerial => {
            let path = config.serial_port.clone().unwrap_or_default();
            let port = tokio_serial::new(&path, config.baud_rate)
                .data_bits(tokio_serial::DataBits::Eight)
                .parity(tokio_serial::Parity::None)
                .stop_bits(tokio_serial::StopBits::One)
                .open_native_async()
                .map_err(|e| transport_err(std::io::Error::other(e)))?;
            // A reply that came after an earlier timeout may still sit in the input buffer:
            // it must not be read as the answer to the next request.
            tokio_serial::SerialPort::clear(&port, tokio_serial::ClearBuffer::Input)
                .map_err(|e| transport_err(std::io::Error::other(e)))?;
            Ok(Link::Rtu(tokio_modbus::client::rtu::attach_slave(
                port, slave,
            )))
        }
    }
}

/// Whether a fault code needs re-activation before the gripper moves again.
pub fn needs_reactivation(code: u8) -> bool {
    fault_info(code).0 == FaultClass::Major
}
