//! [`FrankaHand`]: the `Gripper` trait over franka-rs's gripper client.

use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use async_trait::async_trait;
use fastumi_core::device::{DeviceInfo, Gripper, GripperCommand, GripperProfile, Stamped};
use fastumi_core::{Clock, Error, Result};

use crate::config::{FrankaHandConfig, MAX_CONTINUOUS_FORCE_N};
use crate::error::FrankaHandError;

/// The newest state the Hand reported.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandState {
    /// Opening between the fingers (m).
    pub width_m: f64,
    /// The largest opening, estimated by homing (m).
    pub max_width_m: f64,
    /// An object is held.
    pub is_grasped: bool,
    /// The Hand's temperature (deg C).
    pub temperature_c: u16,
    /// The Hand's time (ms).
    pub hand_ms: u64,
}

/// One command for the command thread.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion {
    Move {
        width_m: f64,
        speed_mps: f64,
    },
    Grasp {
        width_m: f64,
        speed_mps: f64,
        force_n: f64,
    },
}

#[derive(Debug, Default)]
struct Status {
    latest: Option<(HandState, Instant)>,
    /// The next command for the command thread (a newer one replaces it).
    pending: Option<Motion>,
    busy: bool,
    /// The first failure of a command or of the state stream, reported by the next call.
    fault: Option<FrankaHandError>,
    /// The last command's outcome: `Some(false)` = the Hand reported it unsuccessful.
    last_outcome: Option<(Motion, bool)>,
    closing: bool,
}

#[derive(Debug)]
struct Shared {
    status: Mutex<Status>,
    wake: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Status> {
        self.status.lock().unwrap_or_else(|p| p.into_inner())
    }
}

struct Link {
    gripper: Arc<franka::Gripper>,
    shared: Arc<Shared>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

/// A Franka Hand.
///
/// Lifecycle: `connect` (opens the link, starts the reader and command threads) ->
/// `activate` (homing) -> `command` | `width` -> `disconnect`. A command before `activate`
/// fails with `NotEnabled`; a width outside `[0, max width]` with `OutOfLimit`.
pub struct FrankaHand {
    config: FrankaHandConfig,
    profile: GripperProfile,
    clock: Arc<dyn Clock>,
    link: Option<Link>,
    activated: bool,
    max_width_m: f64,
}

impl std::fmt::Debug for FrankaHand {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrankaHand")
            .field("address", &self.config.address)
            .field("connected", &self.link.is_some())
            .field("activated", &self.activated)
            .finish()
    }
}

impl FrankaHand {
    /// A Hand at `config.address`, its states stamped on `clock`. Opens nothing.
    pub fn new(config: FrankaHandConfig, clock: Arc<dyn Clock>) -> Result<Self> {
        config.validate()?;
        let profile = config.load_profile()?;
        profile.validate()?;
        Ok(FrankaHand {
            max_width_m: profile.max_width_m,
            config,
            profile,
            clock,
            link: None,
            activated: false,
        })
    }

    fn link(&self) -> Result<&Link> {
        self.link
            .as_ref()
            .ok_or_else(|| Error::not_enabled("Franka Hand", "this call", "connect()"))
    }

    /// The standing fault, if any, as an error (and cleared: it is reported once).
    fn take_fault(&self) -> Result<()> {
        let link = self.link()?;
        match link.shared.lock().fault.take() {
            Some(f) => Err(f.into()),
            None => Ok(()),
        }
    }

    /// The newest state, checked for age.
    pub fn state(&self) -> Result<HandState> {
        let link = self.link()?;
        let (s, at) = link
            .shared
            .lock()
            .latest
            .ok_or_else(|| Error::protocol("Franka Hand", "no gripper state yet"))?;
        let allowed = Duration::from_secs_f64(self.config.state_timeout_s);
        if at.elapsed() > allowed {
            return Err(Error::Timeout {
                op: format!(
                    "Franka Hand state (none for {:.0} ms)",
                    at.elapsed().as_secs_f64() * 1e3
                ),
                after: allowed,
            });
        }
        Ok(s)
    }

    /// Runs one blocking franka-rs call off the async runtime, bounded by the command timeout.
    async fn blocking<T: Send + 'static>(
        &self,
        op: &'static str,
        f: impl FnOnce(&franka::Gripper) -> franka::FrankaResult<T> + Send + 'static,
    ) -> Result<T> {
        let gripper = self.link()?.gripper.clone();
        let after = Duration::from_secs_f64(self.config.command_timeout_s);
        let task = tokio::task::spawn_blocking(move || f(&gripper));
        match tokio::time::timeout(after, task).await {
            Ok(Ok(r)) => r.map_err(|e| FrankaHandError::from_franka(op, e).into()),
            Ok(Err(e)) => Err(Error::protocol("Franka Hand", format!("{op} task: {e}"))),
            Err(_) => Err(FrankaHandError::Timeout {
                op: op.into(),
                after,
            }
            .into()),
        }
    }

    /// Homing: the fingers close and open to measure the largest opening. `Ok(false)` when
    /// the Hand reports it unsuccessful.
    pub async fn homing(&mut self) -> Result<bool> {
        let ok = self.blocking("homing", |g| g.homing()).await?;
        if ok {
            if let Ok(s) = self.blocking("reading the state", |g| g.read_once()).await {
                if s.max_width.is_finite() && s.max_width > 0.0 {
                    self.max_width_m = s.max_width;
                }
            }
        }
        Ok(ok)
    }

    /// Moves the fingers to `width_m` at `speed_mps` and waits until they stop. `Ok(false)`
    /// when the Hand reports the move unsuccessful.
    pub async fn move_to(&mut self, width_m: f64, speed_mps: f64) -> Result<bool> {
        self.check_width(width_m)?;
        let speed = self.check_speed(speed_mps)?;
        self.blocking("move", move |g| g.move_gripper(width_m, speed))
            .await
    }

    /// Grasps at `width_m` with `force_n` and waits until the fingers stop: `Ok(true)` when
    /// they stopped on an object within the configured epsilons of the width, `Ok(false)`
    /// when they closed on nothing (or the object's width is outside the window).
    pub async fn grasp(&mut self, width_m: f64, speed_mps: f64, force_n: f64) -> Result<bool> {
        self.check_width(width_m)?;
        let speed = self.check_speed(speed_mps)?;
        let force = self.check_force(force_n)?;
        let (ei, eo) = (self.config.epsilon_inner_m, self.config.epsilon_outer_m);
        self.blocking("grasp", move |g| g.grasp(width_m, speed, force, ei, eo))
            .await
    }

    /// Stops a running move or grasp.
    pub async fn stop(&mut self) -> Result<bool> {
        if let Ok(link) = self.link() {
            link.shared.lock().pending = None;
        }
        self.blocking("stop", |g| g.stop()).await
    }

    /// The last command `command` handed over, and whether the Hand reported it successful
    /// (a grasp that closed on nothing is `false`), once it has finished.
    pub fn last_outcome(&self) -> Option<bool> {
        self.link
            .as_ref()
            .and_then(|l| l.shared.lock().last_outcome.map(|(_, ok)| ok))
    }

    /// No command waiting or running.
    pub fn is_idle(&self) -> bool {
        self.link.as_ref().is_some_and(|l| {
            let s = l.shared.lock();
            !s.busy && s.pending.is_none()
        })
    }

    fn check_width(&self, width_m: f64) -> Result<()> {
        if !(width_m.is_finite() && (0.0..=self.max_width_m).contains(&width_m)) {
            return Err(Error::out_of_limit(
                "Franka Hand width (m)",
                width_m,
                format!("[0, {:.4}]", self.max_width_m),
            ));
        }
        Ok(())
    }

    fn check_speed(&self, speed_mps: f64) -> Result<f64> {
        if !(speed_mps.is_finite() && speed_mps > 0.0) {
            return Err(Error::out_of_limit(
                "Franka Hand speed (m/s)",
                speed_mps,
                "> 0",
            ));
        }
        Ok(speed_mps.min(self.profile.max_speed_mps))
    }

    fn check_force(&self, force_n: f64) -> Result<f64> {
        if !(force_n.is_finite() && force_n > 0.0 && force_n <= MAX_CONTINUOUS_FORCE_N) {
            return Err(Error::out_of_limit(
                "Franka Hand grasp force (N)",
                force_n,
                format!("(0, {MAX_CONTINUOUS_FORCE_N}]"),
            ));
        }
        Ok(force_n)
    }
}

fn reader(gripper: Arc<franka::Gripper>, shared: Arc<Shared>) {
    loop {
        if shared.lock().closing {
            return;
        }
        match gripper.read_once() {
            Ok(s) => {
                let state = HandState {
                    width_m: s.width,
                    max_width_m: s.max_width,
                    is_grasped: s.is_grasped,
                    temperature_c: s.temperature,
                    hand_ms: s.time.as_millis(),
                };
                shared.lock().latest = Some((state, Instant::now()));
            }
            Err(e) => {
                let mut st = shared.lock();
                if !st.closing {
                    st.fault
                        .get_or_insert(FrankaHandError::from_franka("reading the state", e));
                }
                return;
            }
        }
    }
}

fn commander(gripper: Arc<franka::Gripper>, shared: Arc<Shared>, eps: (f64, f64)) {
    loop {
        let motion = {
            let mut st = shared.lock();
            loop {
                if st.closing {
                    return;
                }
                if let Some(m) = st.pending.take() {
                    st.busy = true;
                    break m;
                }
                st = shared.wake.wait(st).unwrap_or_else(|p| p.into_inner());
            }
        };
        let r = match motion {
            Motion::Move { width_m, speed_mps } => gripper.move_gripper(width_m, speed_mps),
            Motion::Grasp {
                width_m,
                speed_mps,
                force_n,
            } => gripper.grasp(width_m, speed_mps, force_n, eps.0, eps.1),
        };
        let mut st = shared.lock();
        st.busy = false;
        match r {
            Ok(ok) => st.last_outcome = Some((motion, ok)),
            Err(e) => {
                let op = match motion {
                    Motion::Move { .. } => "move",
                    Motion::Grasp { .. } => "grasp",
                };
                st.fault.get_or_insert(FrankaHandError::from_franka(op, e));
            }
        }
    }
}

#[async_trait]
impl Gripper for FrankaHand {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(DeviceInfo {
            backend: crate::error::BACKEND.into(),
            vendor: "Franka Robotics".into(),
            model: "Franka Hand".into(),
            serial: None,
            firmware: self
                .link
                .as_ref()
                .map(|l| format!("gripper server version {}", l.gripper.server_version())),
        })
    }

    fn profile(&self) -> Result<GripperProfile> {
        Ok(self.profile.clone())
    }

    async fn connect(&mut self) -> Result<()> {
        if self.link.is_some() {
            return Ok(());
        }
        let address = self.config.socket_address();
        let addr = address.clone();
        let after = Duration::from_secs_f64(self.config.connect_timeout_s);
        let task = tokio::task::spawn_blocking(move || franka::Gripper::new(&addr));
        let gripper = match tokio::time::timeout(after, task).await {
            Ok(Ok(Ok(g))) => Arc::new(g),
            Ok(Ok(Err(e))) => {
                return Err(match FrankaHandError::from_franka("connect", e) {
                    FrankaHandError::Network { message, .. } => Error::Connection {
                        device: format!("Franka Hand at {address}"),
                        reason: message,
                    },
                    other => other.into(),
                });
            }
            Ok(Err(e)) => return Err(Error::protocol("Franka Hand", format!("connect task: {e}"))),
            Err(_) => {
                return Err(Error::Timeout {
                    op: format!("connecting to the Franka Hand at {address}"),
                    after,
                });
            }
        };
        let shared = Arc::new(Shared {
            status: Mutex::new(Status::default()),
            wake: Condvar::new(),
        });
        let eps = (self.config.epsilon_inner_m, self.config.epsilon_outer_m);
        let spawn = |name: &str, f: Box<dyn FnOnce() + Send>| {
            std::thread::Builder::new()
                .name(name.into())
                .spawn(f)
                .map_err(|e| Error::io("starting", format!("the Franka Hand {name} thread"), e))
        };
        let (g1, s1) = (gripper.clone(), shared.clone());
        let (g2, s2) = (gripper.clone(), shared.clone());
        let threads = vec![
            spawn("hand-reader", Box::new(move || reader(g1, s1)))?,
            spawn("hand-commands", Box::new(move || commander(g2, s2, eps)))?,
        ];
        self.link = Some(Link {
            gripper,
            shared,
            threads,
        });
        // Wait for the first state so `width` works right away.
        let t0 = Instant::now();
        while self.link()?.shared.lock().latest.is_none() {
            self.take_fault()?;
            if t0.elapsed() > after {
                return Err(Error::Timeout {
                    op: "the Franka Hand's first state".into(),
                    after,
                });
            }
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
        Ok(())
    }

    async fn activate(&mut self) -> Result<()> {
        self.take_fault()?;
        if !self.homing().await? {
            return Err(FrankaHandError::HomingUnsuccessful.into());
        }
        self.activated = true;
        Ok(())
    }

    async fn disconnect(&mut self) -> Result<()> {
        self.activated = false;
        if let Some(link) = self.link.take() {
            {
                let mut st = link.shared.lock();
                st.closing = true;
                st.pending = None;
            }
            link.shared.wake.notify_all();
            // The reader's read_once returns with the next state (or its timeout); the
            // command thread after its command finishes. Neither holds the caller up.
            drop(link.threads);
        }
        Ok(())
    }

    async fn width(&mut self) -> Result<Stamped<f64>> {
        self.take_fault()?;
        let s = self.state()?;
        Ok(Stamped {
            host: self.clock.now(),
            device_s: Some(s.hand_ms as f64 * 1e-3),
            value: s.width_m,
        })
    }

    async fn command(&mut self, command: GripperCommand) -> Result<()> {
        if !self.activated {
            return Err(Error::not_enabled("Franka Hand", "command", "activate()"));
        }
        self.take_fault()?;
        self.check_width(command.width_m)?;
        let speed_mps = self.check_speed(command.speed_mps.unwrap_or(self.config.speed_mps))?;
        let motion = match command.force_n {
            Some(f) => Motion::Grasp {
                width_m: command.width_m,
                speed_mps,
                force_n: self.check_force(f)?,
            },
            None => Motion::Move {
                width_m: command.width_m,
                speed_mps,
            },
        };
        let link = self.link()?;
        link.shared.lock().pending = Some(motion);
        link.shared.wake.notify_all();
        Ok(())
    }
}

impl Drop for FrankaHand {
    fn drop(&mut self) {
        if let Some(link) = &self.link {
            link.shared.lock().closing = true;
            link.shared.wake.notify_all();
        }
    }
}
