//! [`FrankaArm`]: the `Arm` trait over franka-rs.

use std::sync::Arc;
use std::time::Duration;

use async_trait::async_trait;
use fastumi_core::device::{Arm, ArmModel, DeviceInfo, JointState, Stamped};
use fastumi_core::{Clock, Error, ErrorKind, Result};
use franka::{FciVersion, Robot, RobotMode, RobotOptions, VersionPolicy};
use tokio::sync::oneshot;

use crate::clock::{ClockCore, RobotClock};
use crate::config::FrankaConfig;
use crate::error::FrankaArmError;
use crate::worker::{self, DOF, FrankaState, Request, Shared, StreamStats, WorkerSettings};

/// How long `stop` and `disable` wait for the streaming thread to brake and finish before
/// they preempt the motion with `Robot::stop` (robot time can run slow on a simulator).
const FINISH_TIMEOUT: Duration = Duration::from_secs(5);

/// A live session: the robot, the 1 kHz thread and the way to talk to it.
struct Link {
    robot: Arc<Robot>,
    shared: Arc<Shared>,
    requests: std::sync::mpsc::Sender<Request>,
    thread: Option<std::thread::JoinHandle<()>>,
    server_version: u16,
}

/// A Franka Research 3 arm, streaming joint positions at 1 kHz through franka-rs.
///
/// - `connect` opens the FCI session on a thread of its own (the 1 kHz thread), which
///   reads the robot's state from then on; with `realtime = "enforce"` that fails at once on
///   a kernel without real-time support.
/// - `enable` starts Franka's joint-position motion generator; it refuses while the robot
///   is in reflex or has errors set: call [`FrankaArm::recover`], which runs Franka's
///   automatic error recovery, explicitly. Nothing recovers on its own.
/// - `servo_joints` queues one set-point for the next free robot cycle, `setpoint_lead_ms`
///   ahead of the robot's time. Drive it from a loop on [`FrankaArm::clock`] (the robot's
///   own time), one set-point per robot millisecond; see the crate docs for why.
/// - `stop` brakes to rest within the model's limits and ends the motion; if the thread
///   cannot, it preempts the motion with Franka's own stop.
pub struct FrankaArm {
    config: FrankaConfig,
    model: ArmModel,
    clock: Arc<ClockCore>,
    link: Option<Link>,
    /// The last session's shared state, kept after `disconnect` for its figures.
    last_session: Option<Arc<Shared>>,
    enabled: bool,
    /// The robot time (ms) the next set-point is for.
    next_slot: Option<u64>,
}

impl std::fmt::Debug for FrankaArm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrankaArm")
            .field("address", &self.config.address)
            .field("connected", &self.link.is_some())
            .field("enabled", &self.enabled)
            .finish()
    }
}

impl FrankaArm {
    /// An arm at `config.address` with the kinematic model `model` (7 joints: the SDK's
    /// `franka_fr3`). Opens nothing.
    pub fn new(config: FrankaConfig, model: ArmModel) -> Result<Self> {
        config.validate()?;
        if model.dof() != DOF {
            return Err(Error::config(
                "Franka arm",
                format!(
                    "model {} has {} joints; a Franka arm has 7",
                    model.name,
                    model.dof()
                ),
            ));
        }
        let stall = Duration::from_millis(u64::from(config.state_timeout_ms));
        Ok(FrankaArm {
            config,
            model,
            clock: ClockCore::new(stall),
            link: None,
            last_session: None,
            enabled: false,
            next_slot: None,
        })
    }

    /// The robot's own time, to drive the execution loop with (see the crate docs).
    pub fn clock(&self) -> RobotClock {
        RobotClock::new(self.clock.clone())
    }

    /// The settings.
    pub fn config(&self) -> &FrankaConfig {
        &self.config
    }

    /// The newest robot state, if connected.
    pub fn robot_state(&self) -> Option<FrankaState> {
        self.link.as_ref().and_then(|l| l.shared.latest())
    }

    fn session(&self) -> Option<&Arc<Shared>> {
        self.link
            .as_ref()
            .map(|l| &l.shared)
            .or(self.last_session.as_ref())
    }

    /// What the 1 kHz thread counted in the current session (or the last one, after
    /// `disconnect`).
    pub fn stats(&self) -> StreamStats {
        self.session().map(|s| s.stats()).unwrap_or_default()
    }

    /// Every joint command the 1 kHz thread wrote in the current (or last) session (holds, set-points and
    /// brake steps alike), with the robot time (ms) of the cycle it answered: what the robot
    /// was asked to do, for checking against the limits.
    pub fn command_log(&self) -> Vec<(u64, [f64; 7])> {
        self.session().map(|s| s.commands()).unwrap_or_default()
    }

    /// Per streamed robot cycle of the current (or last) session, the 1 kHz thread's time
    /// from a state's arrival to its command's dispatch (µs).
    pub fn cycle_compute_us(&self) -> Vec<f32> {
        self.session().map(|s| s.cycle_us()).unwrap_or_default()
    }

    /// Wall-clock gaps between consecutive states while streaming (ms), current or last
    /// session.
    pub fn state_gaps_ms(&self) -> Vec<f32> {
        self.session()
            .map(|s| s.state_gaps_ms())
            .unwrap_or_default()
    }

    /// Runs Franka's automatic error recovery (after a reflex), and clears the fault this
    /// backend recorded. Never called by the backend itself. Needs a connected arm that is
    /// not enabled (`stop` or `disable` first).
    pub async fn recover(&mut self) -> Result<()> {
        if self.enabled {
            return Err(Error::not_enabled(
                "Franka arm",
                "recover",
                "stop() or disable() first",
            ));
        }
        let link = self.link()?;
        let (tx, rx) = oneshot::channel();
        link.requests
            .send(Request::Recover { reply: tx })
            .map_err(|_| gone(&link.shared))?;
        match tokio::time::timeout(Duration::from_secs(10), rx).await {
            Ok(Ok(r)) => r.map_err(Error::from),
            Ok(Err(_)) => Err(gone(&link.shared)),
            Err(_) => Err(Error::Timeout {
                op: "Franka automatic error recovery".into(),
                after: Duration::from_secs(10),
            }),
        }
    }

    fn link(&self) -> Result<&Link> {
        self.link
            .as_ref()
            .ok_or_else(|| Error::not_enabled("Franka arm", "this call", "connect()"))
    }

    /// The recorded fault, or a lost or silent link, as an error.
    fn health(&self, op: &'static str) -> Result<FrankaState> {
        let link = self.link()?;
        if let Some(f) = link.shared.fault() {
            return Err(f.into());
        }
        if !link.shared.is_alive() {
            return Err(gone(&link.shared));
        }
        let s = link
            .shared
            .latest()
            .ok_or_else(|| Error::protocol("Franka arm", "no robot state yet"))?;
        let allowed = Duration::from_millis(u64::from(self.config.state_timeout_ms));
        let silent = s.received.elapsed();
        if silent > allowed {
            return Err(FrankaArmError::LateState {
                op,
                silent,
                allowed,
            }
            .into());
        }
        Ok(s)
    }

    async fn finish_motion(&mut self) -> Result<()> {
        let Some(link) = self.link.as_ref() else {
            return Ok(());
        };
        self.enabled = false;
        self.next_slot = None;
        if !link.shared.is_streaming() {
            return Ok(());
        }
        let (tx, rx) = oneshot::channel();
        let sent = link.requests.send(Request::Stop { reply: tx }).is_ok();
        let finished = sent
            && matches!(
                tokio::time::timeout(FINISH_TIMEOUT, rx).await,
                Ok(Ok(Ok(())))
            );
        if !finished && link.shared.is_streaming() {
            // The thread could not brake and finish (a stalled link): Franka's own stop.
            let robot = link.robot.clone();
            let r = tokio::task::spawn_blocking(move || robot.stop())
                .await
                .map_err(|e| Error::protocol("Franka arm", format!("stop task: {e}")))?;
            r.map_err(|e| Error::from(FrankaArmError::from_franka("stop", e)))?;
        }
        Ok(())
    }
}

fn gone(shared: &Shared) -> Error {
    match shared.fault() {
        Some(f) => f.into(),
        None => FrankaArmError::WorkerGone("the session was closed".into()).into(),
    }
}

#[async_trait]
impl Arm for FrankaArm {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(DeviceInfo {
            backend: crate::error::BACKEND.into(),
            vendor: "Franka Robotics".into(),
            model: "FR3".into(),
            serial: None,
            firmware: self
                .link
                .as_ref()
                .map(|l| format!("FCI server version {}", l.server_version)),
        })
    }

    fn model(&self) -> Result<ArmModel> {
        Ok(self.model.clone())
    }

    fn control_period(&self) -> Result<Duration> {
        Ok(Duration::from_millis(1))
    }

    async fn connect(&mut self) -> Result<()> {
        if let Some(link) = &self.link {
            if link.shared.is_alive() {
                return Ok(());
            }
            self.disconnect().await?;
        }
        let address = self.config.socket_address();
        let options = RobotOptions::new(self.config.realtime.into())
            .with_version(VersionPolicy::Exact(FciVersion::V10));
        let shared = Shared::new(self.clock.clone());
        let settings = WorkerSettings {
            limits: self.model.limits.clone(),
            lead_ms: self.config.setpoint_lead_ms,
        };
        let (req_tx, req_rx) = std::sync::mpsc::channel();
        let (up_tx, up_rx) =
            oneshot::channel::<std::result::Result<(Arc<Robot>, u16), FrankaArmError>>();
        let thread_shared = shared.clone();
        let addr = address.clone();
        self.clock.begin_session();
        // The session lives on this thread: franka-rs raises the thread that connects to
        // real-time priority (where allowed), and the 1 kHz exchange must run there.
        let thread = std::thread::Builder::new()
            .name("franka-1khz".into())
            .spawn(move || {
                let connected = Robot::with_options(&addr, options)
                    .map_err(|e| FrankaArmError::from_franka("connect", e))
                    .and_then(|robot| {
                        let first = robot.read_once().map_err(|e| {
                            FrankaArmError::from_franka("reading the first state", e)
                        })?;
                        Ok((Arc::new(robot), first))
                    });
                let robot = match connected {
                    Ok((robot, first)) => {
                        thread_shared.publish_first(&first);
                        let v = robot.server_version();
                        if up_tx.send(Ok((robot.clone(), v))).is_err() {
                            // Nobody waits any more (connect timed out): close at once.
                            thread_shared.mark_dead();
                            return;
                        }
                        robot
                    }
                    Err(e) => {
                        let _ = up_tx.send(Err(e));
                        thread_shared.mark_dead();
                        return;
                    }
                };
                worker::run(robot, thread_shared, req_rx, settings);
            })
            .map_err(|e| Error::io("starting", "the Franka 1 kHz thread", e))?;
        let timeout = Duration::from_secs_f64(self.config.connect_timeout_s);
        let up = match tokio::time::timeout(timeout, up_rx).await {
            Ok(Ok(r)) => r,
            Ok(Err(_)) => Err(FrankaArmError::WorkerGone("ended while connecting".into())),
            Err(_) => {
                self.clock.end_session();
                return Err(Error::Timeout {
                    op: format!("connecting to the Franka arm at {address}"),
                    after: timeout,
                });
            }
        };
        match up {
            Ok((robot, server_version)) => {
                tracing::info!(
                    "connected to Franka at {address}, FCI server version {server_version}"
                );
                self.link = Some(Link {
                    robot,
                    shared,
                    requests: req_tx,
                    thread: Some(thread),
                    server_version,
                });
                self.enabled = false;
                self.next_slot = None;
                Ok(())
            }
            Err(e) => {
                self.clock.end_session();
                let _ = thread.join();
                Err(match e {
                    FrankaArmError::Network { message, .. } => Error::Connection {
                        device: format!("Franka arm at {address}"),
                        reason: message,
                    },
                    other => other.into(),
                })
            }
        }
    }

    async fn enable(&mut self) -> Result<()> {
        let s = self.health("enable")?;
        if self.enabled {
            return Ok(());
        }
        if s.mode == RobotMode::Reflex || !s.current_errors.is_empty() {
            return Err(FrankaArmError::Reflex {
                mode: s.mode.to_string(),
                errors: s.current_errors,
            }
            .into());
        }
        let link = self.link()?;
        let (tx, rx) = oneshot::channel();
        link.requests
            .send(Request::Start {
                controller: self.config.controller.into(),
                reply: tx,
            })
            .map_err(|_| gone(&link.shared))?;
        let timeout = Duration::from_secs_f64(self.config.connect_timeout_s);
        match tokio::time::timeout(timeout, rx).await {
            Ok(Ok(r)) => r.map_err(Error::from)?,
            Ok(Err(_)) => return Err(gone(&link.shared)),
            Err(_) => {
                return Err(Error::Timeout {
                    op: "starting Franka's joint position motion".into(),
                    after: timeout,
                });
            }
        }
        self.enabled = true;
        self.next_slot = None;
        Ok(())
    }

    async fn disable(&mut self) -> Result<()> {
        self.finish_motion().await
    }

    async fn disconnect(&mut self) -> Result<()> {
        let stopped = self.finish_motion().await;
        if let Some(mut link) = self.link.take() {
            self.last_session = Some(link.shared.clone());
            let _ = link.requests.send(Request::Shutdown);
            if let Some(t) = link.thread.take() {
                let _ = tokio::task::spawn_blocking(move || t.join()).await;
            }
        }
        self.clock.end_session();
        stopped
    }

    async fn joint_state(&mut self) -> Result<Stamped<JointState>> {
        let s = self.health("reading the joint state")?;
        let host = RobotClock::new(self.clock.clone()).now();
        Ok(Stamped {
            host,
            device_s: Some(s.robot_ms as f64 * 1e-3),
            value: JointState {
                positions: s.q.to_vec(),
                velocities: Some(s.dq.to_vec()),
            },
        })
    }

    async fn servo_joints(&mut self, positions: &[f64]) -> Result<()> {
        if !self.enabled {
            return Err(Error::not_enabled("Franka arm", "servo_joints", "enable()"));
        }
        let s = self.health("streaming")?;
        if !self.link()?.shared.is_streaming() {
            self.enabled = false;
            return Err(gone(&self.link()?.shared));
        }
        self.model.check_positions(positions)?;
        let mut q = [0.0; DOF];
        q.copy_from_slice(positions);
        let lead = u64::from(self.config.setpoint_lead_ms);
        let slot = self.next_slot.unwrap_or(s.robot_ms + lead);
        // A caller faster than the robot (a loop on the wall clock against a slow simulator)
        // waits here for the robot to catch up, so the queue never grows past two leads.
        if slot > s.robot_ms + 2 * lead {
            let clock = self.clock();
            let ahead_ms = slot - (s.robot_ms + 2 * lead);
            let deadline = clock.now() + Duration::from_millis(ahead_ms);
            clock.sleep_until(deadline).await;
            self.health("streaming")?;
        }
        self.link()?.shared.push_setpoint(slot, q);
        self.next_slot = Some(slot + 1);
        Ok(())
    }

    async fn stop(&mut self) -> Result<()> {
        match self.finish_motion().await {
            Err(e) if e.kind() == ErrorKind::NotEnabled => Ok(()),
            other => other,
        }
    }
}

impl Drop for FrankaArm {
    fn drop(&mut self) {
        if let Some(link) = self.link.take() {
            // The thread brakes any motion to rest before it closes the session.
            let _ = link.requests.send(Request::Shutdown);
        }
    }
}
