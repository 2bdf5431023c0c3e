//! [`UrArm`]: the RTDE client and the servo program's host side.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use async_trait::async_trait;
use fastumi_core::{
    Arm, ArmModel, Clock, DeviceInfo, Error, JointState, Result, Stamped, Timestamp,
};
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;
use tokio::net::tcp::OwnedWriteHalf;
use tokio::sync::watch;
use tokio::task::JoinHandle;

use fastumi_core::pacing::before_deadline;

use crate::config::UrConfig;
use crate::error::UrError;
use crate::net::{PacketReader, ReadError};
use crate::protocol::{
    PROTOCOL_VERSION, Packet, Reader, RtdeType, SetupReply, TextMessage, Value, decode_data,
    encode_data, encode_setup_outputs, kind,
};
use crate::script::{
    self, CMD_EXIT, CMD_IDLE, CMD_SERVOJ, CMD_STOP, COMMAND_RECIPE, SETPOINT_RECIPE, STATUS_READY,
    STATUS_SERVOING, STATUS_WATCHDOG_STOP, STOP_DECELERATION,
};
use crate::status::{RobotMode, RuntimeState, SafetyMode};

/// The output recipe, in order, with the types the client decodes.
const OUTPUTS: [(&str, RtdeType); 12] = [
    ("timestamp", RtdeType::Double),
    ("actual_q", RtdeType::Vector6d),
    ("actual_qd", RtdeType::Vector6d),
    ("actual_TCP_pose", RtdeType::Vector6d),
    ("target_q", RtdeType::Vector6d),
    ("robot_mode", RtdeType::Int32),
    ("safety_mode", RtdeType::Int32),
    ("runtime_state", RtdeType::Uint32),
    ("robot_status_bits", RtdeType::Uint32),
    ("safety_status_bits", RtdeType::Uint32),
    ("output_int_register_0", RtdeType::Int32),
    ("output_int_register_1", RtdeType::Int32),
];

/// One decoded output data package.
#[derive(Debug, Clone, PartialEq)]
pub struct UrState {
    /// Controller time since it started (s).
    pub timestamp_s: f64,
    /// Actual joint positions (rad).
    pub q: [f64; 6],
    /// Actual joint velocities (rad/s).
    pub qd: [f64; 6],
    /// Actual TCP pose `[x, y, z, rx, ry, rz]` (m, rotation vector in rad).
    pub tcp_pose: [f64; 6],
    /// Target joint positions (rad).
    pub target_q: [f64; 6],
    /// Robot mode.
    pub robot_mode: RobotMode,
    /// Safety mode.
    pub safety_mode: SafetyMode,
    /// Program runtime state.
    pub runtime_state: RuntimeState,
    /// `robot_status_bits`.
    pub robot_status_bits: u32,
    /// `safety_status_bits`.
    pub safety_status_bits: u32,
    /// The servo program's status word (`output_int_register_0`).
    pub program_status: i32,
    /// The last set-point sequence number the program applied (`output_int_register_1`).
    pub applied_seq: i32,
}

fn decode_state(payload: &[u8]) -> std::result::Result<UrState, crate::protocol::DecodeError> {
    let types: Vec<RtdeType> = OUTPUTS.iter().map(|(_, t)| *t).collect();
    let (_, v) = decode_data(payload, &types)?;
    let vec6 = |i: usize| v.get(i).and_then(Value::as_vector6).unwrap_or([0.0; 6]);
    let int = |i: usize| v.get(i).and_then(Value::as_i64).unwrap_or(0);
    Ok(UrState {
        timestamp_s: v.first().and_then(Value::as_f64).unwrap_or(0.0),
        q: vec6(1),
        qd: vec6(2),
        tcp_pose: vec6(3),
        target_q: vec6(4),
        robot_mode: RobotMode::from_code(int(5) as i32),
        safety_mode: SafetyMode::from_code(int(6) as i32),
        runtime_state: RuntimeState::from_code(int(7) as u32),
        robot_status_bits: int(8) as u32,
        safety_status_bits: int(9) as u32,
        program_status: int(10) as i32,
        applied_seq: int(11) as i32,
    })
}

/// Why the reader task gave up on the link.
#[derive(Debug, Clone)]
enum Failure {
    /// The socket closed, failed or went silent.
    Lost(String),
    /// The controller sent bytes that do not decode.
    Malformed {
        context: String,
        source: crate::protocol::DecodeError,
    },
}

impl Failure {
    fn to_error(&self, addr: &str) -> UrError {
        match self {
            Failure::Lost(reason) => UrError::ConnectionLost {
                addr: addr.to_string(),
                reason: reason.clone(),
            },
            Failure::Malformed { context, source } => UrError::Decode {
                context: context.clone(),
                source: source.clone(),
            },
        }
    }
}

#[derive(Debug, Default)]
struct LinkState {
    latest: Option<Stamped<UrState>>,
    packages: u64,
    lost: Option<Failure>,
    /// Set by `disconnect`: the close that follows is expected.
    closing: bool,
    last_error_message: Option<String>,
    /// The servo program is (or may be) moving the arm: a lost link must stop it.
    servoing: bool,
    /// When the reader gave up on the link.
    failed_at: Option<Timestamp>,
}

/// The output-stream watchdog's view of the link (see [`UrArm::stream_watchdog`]).
#[derive(Debug)]
pub struct StreamWatchdog {
    /// Data packages received since `connect`.
    pub packages: u64,
    /// When the newest one arrived (the arm's clock).
    pub last_package_at: Option<Timestamp>,
    /// When the reader gave up on the link (and stopped the arm if it was servoing).
    pub failed_at: Option<Timestamp>,
    /// Why it gave up.
    pub failure: Option<Error>,
    /// The output period the watchdog expects.
    pub period: Duration,
    /// Allowed time between packages (expected arrival + slack).
    pub deadline: Duration,
}

/// When the output stream counts as silent, and how to stop the arm then.
#[derive(Debug, Clone)]
struct Watchdog {
    period: Duration,
    deadline: Duration,
    first_within: Duration,
    script_addr: String,
    connect_timeout: Duration,
}

struct Link {
    addr: String,
    writer: OwnedWriteHalf,
    state: Arc<Mutex<LinkState>>,
    updates: watch::Receiver<u64>,
    reader: JoinHandle<()>,
    setpoint_recipe: u8,
    command_recipe: u8,
    version: [u32; 4],
}

impl Drop for Link {
    fn drop(&mut self) {
        self.reader.abort();
    }
}

impl Link {
    fn lock(&self) -> MutexGuard<'_, LinkState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// A UR arm over RTDE; see the crate docs.
pub struct UrArm {
    config: UrConfig,
    model: ArmModel,
    clock: Arc<dyn Clock>,
    link: Option<Link>,
    enabled: bool,
    seq: i32,
    /// The last set-points sent (newest last, at most 3) for the rate checks.
    recent: Vec<Vec<f64>>,
}

impl std::fmt::Debug for UrArm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UrArm")
            .field("host", &self.config.host)
            .field("connected", &self.link.is_some())
            .field("enabled", &self.enabled)
            .finish()
    }
}

async fn read_reply(
    reader: &mut PacketReader<tokio::net::tcp::OwnedReadHalf>,
    expected: u8,
    timeout: Duration,
    addr: &str,
) -> std::result::Result<Packet, UrError> {
    let op = format!("request {:?}", char::from(expected));
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        let p = tokio::time::timeout_at(deadline, reader.next())
            .await
            .map_err(|_| UrError::Timeout {
                op: op.clone(),
                after: timeout,
            })?
            .map_err(|e| read_error(e, addr))?;
        if p.kind == expected {
            return Ok(p);
        }
        match p.kind {
            kind::TEXT_MESSAGE => {
                log_message(&p.payload);
            }
            // Data may still arrive from an earlier start; it is not the answer.
            kind::DATA_PACKAGE => {}
            other => {
                return Err(UrError::Protocol {
                    request: op,
                    detail: format!("got packet type {other} instead"),
                });
            }
        }
    }
}

fn read_error(e: ReadError, addr: &str) -> UrError {
    if let Some(source) = e.truncation() {
        return UrError::Decode {
            context: "reply".into(),
            source,
        };
    }
    match e {
        ReadError::Framing(source) => UrError::Decode {
            context: "packet header".into(),
            source,
        },
        other => UrError::ConnectionLost {
            addr: addr.to_string(),
            reason: other.to_string(),
        },
    }
}

fn log_message(payload: &[u8]) -> Option<TextMessage> {
    match TextMessage::decode(payload) {
        Ok(m) => {
            match m.level {
                0 | 1 => tracing::error!("UR controller ({}): {}", m.source, m.message),
                2 => tracing::warn!("UR controller ({}): {}", m.source, m.message),
                _ => tracing::info!("UR controller ({}): {}", m.source, m.message),
            }
            Some(m)
        }
        Err(e) => {
            tracing::warn!("undecodable text message from the controller: {e}");
            None
        }
    }
}

async fn send_packet(
    w: &mut OwnedWriteHalf,
    kind: u8,
    payload: Vec<u8>,
    addr: &str,
) -> std::result::Result<(), UrError> {
    let bytes = Packet::new(kind, payload)
        .to_bytes()
        .map_err(|source| UrError::Decode {
            context: "outgoing packet".into(),
            source,
        })?;
    w.write_all(&bytes)
        .await
        .map_err(|e| UrError::ConnectionLost {
            addr: addr.to_string(),
            reason: format!("send failed: {e}"),
        })
}

fn check_setup(
    reply: &Packet,
    names: &[&str],
    request: &str,
) -> std::result::Result<(u8, Vec<RtdeType>), UrError> {
    let r = SetupReply::decode(&reply.payload).map_err(|source| UrError::Decode {
        context: format!("{request} reply"),
        source,
    })?;
    let problems: Vec<String> = names
        .iter()
        .zip(
            r.types
                .iter()
                .map(String::as_str)
                .chain(std::iter::repeat("")),
        )
        .filter(|(_, t)| RtdeType::from_name(t).is_err())
        .map(|(n, t)| format!("{n}: {}", if t.is_empty() { "no type" } else { t }))
        .collect();
    if !problems.is_empty() || r.recipe_id == 0 {
        return Err(UrError::Refused {
            request: request.to_string(),
            detail: if problems.is_empty() {
                "recipe id 0".into()
            } else {
                problems.join(", ")
            },
        });
    }
    let types = r
        .types
        .iter()
        .filter_map(|t| RtdeType::from_name(t).ok())
        .collect();
    Ok((r.recipe_id, types))
}

impl UrArm {
    /// An arm of `model` at the address in `config`, stamping states with `clock`.
    pub fn new(config: UrConfig, model: ArmModel, clock: impl Clock + 'static) -> Result<Self> {
        config.validate()?;
        if model.dof() != 6 {
            return Err(Error::config(
                "UR arm model",
                format!("{} has {} joints; UR arms have 6", model.name, model.dof()),
            ));
        }
        Ok(UrArm {
            config,
            model,
            clock: Arc::new(clock),
            link: None,
            enabled: false,
            seq: 0,
            recent: Vec::new(),
        })
    }

    /// A UR5e at the address in `config`, with the SDK's built-in model (`sim` feature).
    #[cfg(feature = "sim")]
    pub fn ur5e(config: UrConfig, clock: impl Clock + 'static) -> Result<Self> {
        Self::new(config, fastumi_sdk::kinematics::robots::ur5e(), clock)
    }

    /// The settings.
    pub fn config(&self) -> &UrConfig {
        &self.config
    }

    fn frequency_hz(&self) -> f64 {
        match (self.config.frequency_hz, &self.link) {
            (Some(f), _) => f,
            (None, Some(l)) if l.version[0] <= 3 => 125.0,
            _ => 500.0,
        }
    }

    fn servo_period_s(&self) -> f64 {
        self.config
            .servo_period_s
            .unwrap_or_else(|| 1.0 / self.frequency_hz())
    }

    fn link(&self, op: &str) -> Result<&Link> {
        self.link
            .as_ref()
            .ok_or_else(|| Error::not_enabled("UR arm", op, "connect()"))
    }

    /// The controller version (major, minor, bugfix, build), once connected.
    pub fn controller_version(&self) -> Option<[u32; 4]> {
        self.link.as_ref().map(|l| l.version)
    }

    /// The newest output package, if any arrived.
    pub fn latest(&self) -> Option<Stamped<UrState>> {
        self.link.as_ref().and_then(|l| l.lock().latest.clone())
    }

    /// The sequence number of the last set-point sent.
    pub fn last_seq(&self) -> i32 {
        self.seq
    }

    /// The output period (s) the watchdog expects.
    fn output_period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.frequency_hz())
    }

    /// Allowed time between output packages: one period to the expected arrival plus
    /// `stream_slack_periods` periods.
    pub fn stream_deadline(&self) -> Duration {
        self.output_period()
            .mul_f64(1.0 + self.config.stream_slack_periods)
    }

    /// What the output-stream reader has seen: for monitoring, and for measuring how fast
    /// a silent stream is noticed. `None` before `connect`.
    pub fn stream_watchdog(&self) -> Option<StreamWatchdog> {
        let link = self.link.as_ref()?;
        let s = link.lock();
        Some(StreamWatchdog {
            packages: s.packages,
            last_package_at: s.latest.as_ref().map(|l| l.host),
            failed_at: s.failed_at,
            failure: s.lost.as_ref().map(|f| f.to_error(&link.addr).into()),
            period: self.output_period(),
            deadline: self.stream_deadline(),
        })
    }

    fn set_servoing(&self, on: bool) {
        if let Some(l) = &self.link {
            l.lock().servoing = on;
        }
    }

    /// The newest state, failing if the link is lost or silent past the watchdog deadline.
    fn fresh_state(&self, op: &str) -> std::result::Result<Stamped<UrState>, Error> {
        let link = self.link(op)?;
        let s = link.lock();
        if let Some(failure) = &s.lost {
            return Err(failure.to_error(&link.addr).into());
        }
        let Some(latest) = s.latest.clone() else {
            return Err(UrError::ConnectionLost {
                addr: link.addr.clone(),
                reason: "no data package received yet".into(),
            }
            .into());
        };
        let age = self.clock.now().secs_since(latest.host);
        let deadline = self.stream_deadline().as_secs_f64();
        if age > deadline {
            return Err(UrError::ConnectionLost {
                addr: link.addr.clone(),
                reason: silence_reason(age, self.output_period(), deadline),
            }
            .into());
        }
        Ok(latest)
    }

    /// Waits until the newest state satisfies `done`.
    async fn wait_for(
        &mut self,
        op: &str,
        timeout: Duration,
        done: impl Fn(&UrState) -> bool,
    ) -> Result<Stamped<UrState>> {
        let deadline = tokio::time::Instant::now() + timeout;
        let link = self.link(op)?;
        let mut updates = link.updates.clone();
        loop {
            let s = self.fresh_state(op);
            if let Ok(s) = &s {
                if done(&s.value) {
                    return Ok(s.clone());
                }
            }
            if s.is_err() && self.link.as_ref().is_some_and(|l| l.lock().lost.is_some()) {
                return s;
            }
            match tokio::time::timeout_at(deadline, updates.changed()).await {
                Ok(Ok(())) => {}
                Ok(Err(_)) => return self.fresh_state(op),
                Err(_) => {
                    return Err(UrError::Timeout {
                        op: op.to_string(),
                        after: timeout,
                    }
                    .into());
                }
            }
        }
    }

    /// Waits until the program reports it applied set-point `seq`, and returns that state:
    /// one servo round trip (used by the latency benchmark).
    pub async fn wait_applied(&mut self, seq: i32, timeout: Duration) -> Result<Stamped<UrState>> {
        self.wait_for("wait for set-point echo", timeout, |s| s.applied_seq == seq)
            .await
    }

    async fn send_command(&mut self, cmd: i32) -> Result<()> {
        let link = self
            .link
            .as_mut()
            .ok_or_else(|| Error::not_enabled("UR arm", "send a command", "connect()"))?;
        let payload = encode_data(link.command_recipe, &[Value::Int32(cmd)]);
        let addr = link.addr.clone();
        send_packet(&mut link.writer, kind::DATA_PACKAGE, payload, &addr).await?;
        Ok(())
    }

    /// Sends `text` to the script port.
    async fn send_script(&self, text: &str) -> std::result::Result<(), UrError> {
        let addr = format!("{}:{}", self.config.host, self.config.script_port);
        let timeout = Duration::from_secs_f64(self.config.connect_timeout_s);
        let mut s = tokio::time::timeout(timeout, TcpStream::connect(&addr))
            .await
            .map_err(|_| UrError::Timeout {
                op: format!("connect to the script port {addr}"),
                after: timeout,
            })?
            .map_err(|e| UrError::Connect {
                addr: addr.clone(),
                reason: e.to_string(),
            })?;
        let io = |e: std::io::Error| UrError::ConnectionLost {
            addr: addr.clone(),
            reason: format!("sending the script: {e}"),
        };
        s.write_all(text.as_bytes()).await.map_err(io)?;
        s.shutdown().await.map_err(io)?;
        Ok(())
    }

    /// Best effort to bring the arm to rest when the RTDE link is gone: a bare `stopj` on
    /// the script port replaces the servo program (whose watchdog stops the arm anyway).
    async fn stop_without_rtde(&self) {
        let addr = format!("{}:{}", self.config.host, self.config.script_port);
        let timeout = Duration::from_secs_f64(self.config.connect_timeout_s);
        send_stopj(&addr, timeout).await;
    }

    /// Checks the set-point against position, velocity, acceleration and jerk limits,
    /// relative to the previous set-points one servo period apart.
    fn check_rates(&self, q: &[f64]) -> Result<()> {
        let dt = self.servo_period_s();
        for (i, l) in self.model.limits.iter().enumerate() {
            let mut h: Vec<f64> = self
                .recent
                .iter()
                .filter_map(|p| p.get(i).copied())
                .collect();
            h.push(q.get(i).copied().unwrap_or(0.0));
            let n = h.len();
            let name = self
                .model
                .joint_names
                .get(i)
                .map(String::as_str)
                .unwrap_or("?");
            let d = |k: usize| h.get(n.wrapping_sub(k)).copied().unwrap_or(0.0);
            let checks = [
                (2, "velocity (rad/s)", l.velocity, (d(1) - d(2)) / dt),
                (
                    3,
                    "acceleration (rad/s^2)",
                    l.acceleration,
                    (d(1) - 2.0 * d(2) + d(3)) / (dt * dt),
                ),
                (
                    4,
                    "jerk (rad/s^3)",
                    l.jerk,
                    (d(1) - 3.0 * d(2) + 3.0 * d(3) - d(4)) / (dt * dt * dt),
                ),
            ];
            for (needed, what, limit, value) in checks {
                if n >= needed && value.abs() > limit * (1.0 + 1e-6) + 1e-9 {
                    return Err(Error::out_of_limit(
                        format!("joint {} ({name}) {what}", i + 1),
                        value,
                        format!("<= {limit}"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The error for a state in which the arm cannot move, if any.
    fn motion_blocker(&self, s: &UrState) -> Option<UrError> {
        if !s.safety_mode.allows_motion() {
            return Some(UrError::Safety(s.safety_mode));
        }
        if s.program_status == STATUS_WATCHDOG_STOP {
            return Some(UrError::Watchdog(self.config.watchdog_s));
        }
        if s.runtime_state != RuntimeState::Playing || s.program_status <= 0 {
            let message = self
                .link
                .as_ref()
                .and_then(|l| l.lock().last_error_message.clone());
            return Some(UrError::ProgramStopped {
                runtime_state: s.runtime_state.code(),
                message,
            });
        }
        None
    }
}

/// Why a silent output stream counts as lost, in words that name it.
fn silence_reason(age_s: f64, period: Duration, deadline_s: f64) -> String {
    let p = period.as_secs_f64();
    format!(
        "the RTDE output stream went silent: no data package for {:.1} ms, one expected \
         every {:.1} ms (deadline = expected arrival + {:.1} periods)",
        age_s * 1e3,
        p * 1e3,
        deadline_s / p.max(1e-9) - 1.0
    )
}

/// `stopj` on the script port, replacing whatever program runs. Best effort.
async fn send_stopj(addr: &str, timeout: Duration) {
    let cmd = format!("stopj({STOP_DECELERATION})\n");
    let r = async {
        let mut s = tokio::time::timeout(timeout, TcpStream::connect(addr))
            .await
            .map_err(|_| format!("connect to {addr} timed out"))?
            .map_err(|e| format!("connect to {addr}: {e}"))?;
        s.write_all(cmd.as_bytes())
            .await
            .map_err(|e| format!("send to {addr}: {e}"))?;
        s.shutdown().await.map_err(|e| format!("close {addr}: {e}"))
    }
    .await;
    if let Err(e) = r {
        tracing::error!("could not send stopj after losing RTDE: {e}");
    }
}

fn spawn_reader(
    mut reader: PacketReader<tokio::net::tcp::OwnedReadHalf>,
    state: Arc<Mutex<LinkState>>,
    updates: watch::Sender<u64>,
    clock: Arc<dyn Clock>,
    watchdog: Watchdog,
) -> JoinHandle<()> {
    tokio::spawn(async move {
        // Returns whether the arm must be stopped (the program was servoing).
        let fail = |failure: Failure| {
            let mut st = state.lock().unwrap_or_else(|p| p.into_inner());
            if st.closing {
                tracing::debug!("UR link closed: {failure:?}");
            } else {
                tracing::error!("UR link lost: {failure:?}");
            }
            st.lost = Some(failure);
            st.failed_at = Some(clock.now());
            let stop = st.servoing && !st.closing;
            drop(st);
            updates.send_modify(|n| *n += 1);
            stop
        };
        let mut due = std::time::Instant::now() + watchdog.first_within;
        let mut allowed = watchdog.first_within;
        loop {
            let p = match before_deadline(due, reader.next()).await {
                None => {
                    let reason = silence_reason(
                        allowed.as_secs_f64(),
                        watchdog.period,
                        watchdog.deadline.as_secs_f64(),
                    );
                    if fail(Failure::Lost(reason)) {
                        send_stopj(&watchdog.script_addr, watchdog.connect_timeout).await;
                    }
                    return;
                }
                Some(Err(ReadError::Framing(source))) => {
                    if fail(Failure::Malformed {
                        context: "packet header".into(),
                        source,
                    }) {
                        send_stopj(&watchdog.script_addr, watchdog.connect_timeout).await;
                    }
                    return;
                }
                Some(Err(e)) => {
                    let stop = match e.truncation() {
                        Some(source) => fail(Failure::Malformed {
                            context: "data stream".into(),
                            source,
                        }),
                        None => fail(Failure::Lost(e.to_string())),
                    };
                    if stop {
                        send_stopj(&watchdog.script_addr, watchdog.connect_timeout).await;
                    }
                    return;
                }
                Some(Ok(p)) => p,
            };
            match p.kind {
                kind::DATA_PACKAGE => match decode_state(&p.payload) {
                    Ok(s) => {
                        due = std::time::Instant::now() + watchdog.deadline;
                        allowed = watchdog.deadline;
                        let host: Timestamp = clock.now();
                        let stamped = Stamped::new(host, s.clone()).with_device_time(s.timestamp_s);
                        let mut st = state.lock().unwrap_or_else(|p| p.into_inner());
                        st.latest = Some(stamped);
                        st.packages += 1;
                        drop(st);
                        updates.send_modify(|n| *n += 1);
                    }
                    Err(source) => {
                        if fail(Failure::Malformed {
                            context: "data package".into(),
                            source,
                        }) {
                            send_stopj(&watchdog.script_addr, watchdog.connect_timeout).await;
                        }
                        return;
                    }
                },
                kind::TEXT_MESSAGE => {
                    if let Some(m) = log_message(&p.payload) {
                        if m.level <= 1 {
                            state
                                .lock()
                                .unwrap_or_else(|p| p.into_inner())
                                .last_error_message = Some(m.message);
                        }
                    }
                }
                // Late answers to pause/start and the like carry nothing the loop needs.
                _ => {}
            }
        }
    })
}

#[async_trait]
impl Arm for UrArm {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(DeviceInfo {
            backend: "ur".into(),
            vendor: "Universal Robots".into(),
            model: self.model.name.clone(),
            serial: None,
            firmware: self.link.as_ref().map(|l| {
                format!(
                    "{}.{}.{}.{}",
                    l.version[0], l.version[1], l.version[2], l.version[3]
                )
            }),
        })
    }

    fn model(&self) -> Result<ArmModel> {
        Ok(self.model.clone())
    }

    fn control_period(&self) -> Result<Duration> {
        Ok(Duration::from_secs_f64(self.servo_period_s()))
    }

    async fn connect(&mut self) -> Result<()> {
        if self.link.is_some() {
            return Ok(());
        }
        let addr = format!("{}:{}", self.config.host, self.config.rtde_port);
        let connect_timeout = Duration::from_secs_f64(self.config.connect_timeout_s);
        let reply_timeout = Duration::from_secs_f64(self.config.reply_timeout_s);
        let stream = tokio::time::timeout(connect_timeout, TcpStream::connect(&addr))
            .await
            .map_err(|_| UrError::Timeout {
                op: format!("connect to {addr}"),
                after: connect_timeout,
            })?
            .map_err(|e| UrError::Connect {
                addr: addr.clone(),
                reason: e.to_string(),
            })?;
        let _ = stream.set_nodelay(true);
        let (r, mut w) = stream.into_split();
        let mut reader = PacketReader::new(r);

        send_packet(
            &mut w,
            kind::REQUEST_PROTOCOL_VERSION,
            PROTOCOL_VERSION.to_be_bytes().to_vec(),
            &addr,
        )
        .await?;
        let p = read_reply(
            &mut reader,
            kind::REQUEST_PROTOCOL_VERSION,
            reply_timeout,
            &addr,
        )
        .await?;
        if p.payload.first() != Some(&1) {
            return Err(UrError::Refused {
                request: "protocol version 2".into(),
                detail: format!("answer {:?}", p.payload),
            }
            .into());
        }

        send_packet(&mut w, kind::GET_CONTROLLER_VERSION, vec![], &addr).await?;
        let p = read_reply(
            &mut reader,
            kind::GET_CONTROLLER_VERSION,
            reply_timeout,
            &addr,
        )
        .await?;
        let mut r = Reader::new(&p.payload);
        let mut version = [0u32; 4];
        for v in &mut version {
            *v = r
                .u32("controller version")
                .map_err(|source| UrError::Decode {
                    context: "controller version".into(),
                    source,
                })?;
        }
        // Borrow the version for frequency_hz() before the link exists.
        let frequency = match self.config.frequency_hz {
            Some(f) => f,
            None if version[0] <= 3 => 125.0,
            None => 500.0,
        };

        let names: Vec<&str> = OUTPUTS.iter().map(|(n, _)| *n).collect();
        send_packet(
            &mut w,
            kind::SETUP_OUTPUTS,
            encode_setup_outputs(frequency, &names),
            &addr,
        )
        .await?;
        let p = read_reply(&mut reader, kind::SETUP_OUTPUTS, reply_timeout, &addr).await?;
        let (_, types) = check_setup(&p, &names, "output recipe")?;
        let expected: Vec<RtdeType> = OUTPUTS.iter().map(|(_, t)| *t).collect();
        if types != expected {
            return Err(UrError::Protocol {
                request: "output recipe".into(),
                detail: format!("types {types:?}, expected {expected:?}"),
            }
            .into());
        }

        let recipe = |names: &'static [&'static str]| {
            let payload = names.join(",").into_bytes();
            (names, payload)
        };
        let (sp_names, sp_payload) = recipe(&SETPOINT_RECIPE);
        send_packet(&mut w, kind::SETUP_INPUTS, sp_payload, &addr).await?;
        let p = read_reply(&mut reader, kind::SETUP_INPUTS, reply_timeout, &addr).await?;
        let (setpoint_recipe, _) = check_setup(&p, sp_names, "set-point input recipe")?;
        let (cmd_names, cmd_payload) = recipe(&COMMAND_RECIPE);
        send_packet(&mut w, kind::SETUP_INPUTS, cmd_payload, &addr).await?;
        let p = read_reply(&mut reader, kind::SETUP_INPUTS, reply_timeout, &addr).await?;
        let (command_recipe, _) = check_setup(&p, cmd_names, "command input recipe")?;

        send_packet(&mut w, kind::START, vec![], &addr).await?;
        let p = read_reply(&mut reader, kind::START, reply_timeout, &addr).await?;
        if p.payload.first() != Some(&1) {
            return Err(UrError::Refused {
                request: "start".into(),
                detail: format!("answer {:?}", p.payload),
            }
            .into());
        }

        let state = Arc::new(Mutex::new(LinkState::default()));
        let (tx, rx) = watch::channel(0u64);
        let period = Duration::from_secs_f64(1.0 / frequency);
        let watchdog = Watchdog {
            period,
            deadline: period.mul_f64(1.0 + self.config.stream_slack_periods),
            first_within: reply_timeout,
            script_addr: format!("{}:{}", self.config.host, self.config.script_port),
            connect_timeout,
        };
        let reader = spawn_reader(reader, state.clone(), tx, self.clock.clone(), watchdog);
        self.link = Some(Link {
            addr: addr.clone(),
            writer: w,
            state,
            updates: rx,
            reader,
            setpoint_recipe,
            command_recipe,
            version,
        });
        self.wait_for("first data package", reply_timeout, |_| true)
            .await?;
        self.send_command(CMD_IDLE).await?;
        tracing::info!(%addr, ?version, frequency, "connected to UR controller");
        Ok(())
    }

    async fn enable(&mut self) -> Result<()> {
        let s = self.fresh_state("enable")?;
        if !s.value.safety_mode.allows_motion() {
            return Err(UrError::Safety(s.value.safety_mode).into());
        }
        if s.value.robot_mode != RobotMode::Running {
            return Err(Error::DeviceFault {
                device: "UR controller".into(),
                code: i64::from(s.value.robot_mode.code()),
                meaning: format!(
                    "robot mode is {}: power the arm on and release the brakes first",
                    s.value.robot_mode.meaning()
                ),
            });
        }
        self.send_command(CMD_IDLE).await?;
        let timeout = Duration::from_secs_f64(self.config.program_start_timeout_s);
        let ours_running = s.value.runtime_state == RuntimeState::Playing
            && matches!(
                s.value.program_status,
                STATUS_READY | STATUS_SERVOING | STATUS_WATCHDOG_STOP
            );
        if ours_running {
            // Our program already runs (enable after stop or a watchdog stop): reuse it.
            // Sending it again would restart it under a stream that has already begun.
            self.wait_for("servo program ready", timeout, |s| {
                s.runtime_state == RuntimeState::Playing
                    && matches!(s.program_status, STATUS_READY | STATUS_SERVOING)
            })
            .await?;
        } else {
            // Nothing runs, or a paused or foreign program: replace it. A paused program
            // reports PAUSED, so only the new one can satisfy the wait.
            self.send_script(&script::program()).await?;
            self.wait_for("servo program start", timeout, |s| {
                s.runtime_state == RuntimeState::Playing && s.program_status == STATUS_READY
            })
            .await?;
        }
        self.enabled = true;
        self.set_servoing(true);
        self.recent.clear();
        Ok(())
    }

    async fn disable(&mut self) -> Result<()> {
        if !self.enabled {
            return Ok(());
        }
        self.enabled = false;
        self.recent.clear();
        self.set_servoing(false);
        self.send_command(CMD_EXIT).await?;
        let timeout = Duration::from_secs_f64(self.config.reply_timeout_s);
        self.wait_for("servo program end", timeout, |s| s.program_status <= 0)
            .await?;
        Ok(())
    }

    async fn disconnect(&mut self) -> Result<()> {
        let was_enabled = self.enabled;
        if was_enabled {
            if let Err(e) = self.disable().await {
                tracing::warn!("disable before disconnect: {e}");
            }
        }
        if let Some(mut link) = self.link.take() {
            let addr = link.addr.clone();
            link.lock().closing = true;
            let _ = send_packet(&mut link.writer, kind::PAUSE, vec![], &addr).await;
            let _ = link.writer.shutdown().await;
            // Wait for the controller to close its side: only then has it released this
            // connection's input registers, so a reconnect right away does not find them
            // IN_USE.
            let timeout = Duration::from_secs_f64(self.config.reply_timeout_s);
            let mut updates = link.updates.clone();
            let closed = tokio::time::timeout(timeout, async {
                while link.lock().lost.is_none() {
                    if updates.changed().await.is_err() {
                        break;
                    }
                }
            })
            .await;
            if closed.is_err() {
                tracing::warn!("{addr} did not close the RTDE connection within {timeout:?}");
            }
        }
        self.enabled = false;
        Ok(())
    }

    async fn joint_state(&mut self) -> Result<Stamped<JointState>> {
        let s = self.fresh_state("joint_state")?;
        Ok(Stamped {
            host: s.host,
            device_s: s.device_s,
            value: JointState {
                positions: s.value.q.to_vec(),
                velocities: Some(s.value.qd.to_vec()),
            },
        })
    }

    async fn servo_joints(&mut self, positions: &[f64]) -> Result<()> {
        if !self.enabled {
            return Err(Error::not_enabled("UR arm", "servo_joints", "enable()"));
        }
        let s = match self.fresh_state("servo_joints") {
            Ok(s) => s,
            Err(e) => {
                self.enabled = false;
                self.stop_without_rtde().await;
                return Err(e);
            }
        };
        if let Some(blocker) = self.motion_blocker(&s.value) {
            self.enabled = false;
            self.recent.clear();
            return Err(blocker.into());
        }
        self.model.check_positions(positions)?;
        if self.recent.is_empty() {
            // A stream starts from where the arm is.
            self.recent.push(s.value.q.to_vec());
        }
        self.check_rates(positions)?;
        self.seq = self.seq.wrapping_add(1);
        let t = self.servo_period_s();
        let mut values = vec![Value::Int32(CMD_SERVOJ), Value::Int32(self.seq)];
        values.extend(positions.iter().map(|&x| Value::Double(x)));
        values.extend([
            Value::Double(t),
            Value::Double(self.config.lookahead_time_s),
            Value::Double(self.config.gain),
            Value::Double(self.config.watchdog_s),
        ]);
        let link = self
            .link
            .as_mut()
            .ok_or_else(|| Error::not_enabled("UR arm", "servo_joints", "connect()"))?;
        let payload = encode_data(link.setpoint_recipe, &values);
        let addr = link.addr.clone();
        if let Err(e) = send_packet(&mut link.writer, kind::DATA_PACKAGE, payload, &addr).await {
            self.enabled = false;
            self.stop_without_rtde().await;
            return Err(e.into());
        }
        self.recent.push(positions.to_vec());
        if self.recent.len() > 3 {
            self.recent.remove(0);
        }
        Ok(())
    }

    async fn stop(&mut self) -> Result<()> {
        self.link("stop")?;
        self.recent.clear();
        let lost = self.fresh_state("stop").is_err();
        if lost {
            self.enabled = false;
            self.stop_without_rtde().await;
            return Ok(());
        }
        if let Err(e) = self.send_command(CMD_STOP).await {
            self.stop_without_rtde().await;
            return Err(e);
        }
        Ok(())
    }
}
