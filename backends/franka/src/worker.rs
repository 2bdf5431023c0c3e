//! The 1 kHz thread: it owns the franka-rs session, reads every robot state, and answers each
//! with the set-point the execution loop queued for that robot cycle.
//!
//! franka-rs's `ActiveMotionGenerator` is `!Send` (it holds the robot's control lock), so the
//! `read_once`/`write_once` exchange runs on this one thread, and the async side talks to it
//! through [`Shared`] (the newest state, the set-point queue, the first fault) and requests.
//!
//! Set-points are stamped with the robot time (ms) of the cycle they are for. For each state
//! the thread sends the set-point stamped with that state's time; set-points for cycles the
//! robot skipped (lost states) are dropped, so the commanded path stays on the robot's time
//! line. Nothing here invents motion: before the first set-point and after the last one (at
//! rest) it holds the position; when the queue runs dry while the arm moves (an underrun),
//! or when asked to stop, it brakes to rest through a jerk-limited profile inside the model's
//! limits and reports the underrun as a fault.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

use fastumi_core::device::JointLimits;
use franka::{JointPositions, MoveControllerMode, Robot, RobotMode, RobotState};
use rsruckig::prelude::*;
use tokio::sync::oneshot;

use crate::clock::ClockCore;
use crate::error::FrankaArmError;

/// Joints of a Franka arm.
pub(crate) const DOF: usize = 7;

/// The parts of a robot state the backend uses.
#[derive(Debug, Clone)]
pub struct FrankaState {
    /// Measured joint positions (rad).
    pub q: [f64; DOF],
    /// Desired joint positions, the controller's reference (rad).
    pub q_d: [f64; DOF],
    /// Measured joint velocities (rad/s).
    pub dq: [f64; DOF],
    /// `O_T_EE`, column-major. franka-sim reports link7 here, not the flange.
    pub o_t_ee: [f64; 16],
    /// The robot's time (ms).
    pub robot_ms: u64,
    /// The robot's mode.
    pub mode: RobotMode,
    /// Franka's error flags that are set now.
    pub current_errors: Vec<String>,
    /// `control_command_success_rate` (0 to 1).
    pub success_rate: f64,
    /// When the host received it.
    pub received: Instant,
}

impl FrankaState {
    fn from_robot(s: &RobotState) -> Self {
        FrankaState {
            q: s.q,
            q_d: s.q_d,
            dq: s.dq,
            o_t_ee: s.O_T_EE,
            robot_ms: s.time.as_millis(),
            mode: s.robot_mode,
            current_errors: s
                .current_errors
                .names()
                .into_iter()
                .map(String::from)
                .collect(),
            success_rate: s.control_command_success_rate,
            received: Instant::now(),
        }
    }
}

/// What the thread counted over the session.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StreamStats {
    /// Robot states received.
    pub states: u64,
    /// Robot cycles without a state (gaps in `RobotState::time`), counted in robot time.
    pub lost_states: u64,
    /// Motion commands written.
    pub commands: u64,
    /// Commands that were a queued set-point (not a hold or a brake step).
    pub setpoints_sent: u64,
    /// Queued set-points dropped because the robot skipped their cycle.
    pub setpoints_skipped: u64,
    /// Cycles where the queue had run dry while the arm moved.
    pub underruns: u64,
    /// Sum and count of `control_command_success_rate` over streaming states.
    pub success_rate_sum: f64,
    /// Number of states in `success_rate_sum`.
    pub success_rate_samples: u64,
    /// The longest wall-clock gap between two states (s).
    pub max_state_gap_s: f64,
}

impl StreamStats {
    /// The mean `control_command_success_rate` while streaming, if any state was seen.
    pub fn mean_success_rate(&self) -> Option<f64> {
        (self.success_rate_samples > 0)
            .then(|| self.success_rate_sum / self.success_rate_samples as f64)
    }
}

/// A request from the async side.
pub(crate) enum Request {
    /// Start joint-position streaming.
    Start {
        controller: MoveControllerMode,
        reply: oneshot::Sender<Result<(), FrankaArmError>>,
    },
    /// Brake to rest (if moving), finish the motion, go back to reading.
    Stop {
        reply: oneshot::Sender<Result<(), FrankaArmError>>,
    },
    /// Franka's automatic error recovery.
    Recover {
        reply: oneshot::Sender<Result<(), FrankaArmError>>,
    },
    /// Leave: finish any motion and close the session.
    Shutdown,
}

/// What the thread and the async side share.
#[derive(Debug)]
pub(crate) struct Shared {
    latest: Mutex<Option<FrankaState>>,
    queue: Mutex<VecDeque<(u64, [f64; DOF])>>,
    fault: Mutex<Option<FrankaArmError>>,
    stats: Mutex<StreamStats>,
    streaming: AtomicBool,
    alive: AtomicBool,
    /// Every command written, with its robot time, up to [`COMMAND_LOG_CAP`] entries.
    commands: Mutex<Vec<(u64, [f64; DOF])>>,
    /// Per streamed cycle, the time from the state's arrival to the command's dispatch (µs),
    /// up to [`COMMAND_LOG_CAP`] entries.
    cycle_us: Mutex<Vec<f32>>,
    /// Wall-clock gaps between streamed states (ms), capped like the others.
    gaps_ms: Mutex<Vec<f32>>,
    pub(crate) clock: Arc<ClockCore>,
}

/// The command log keeps at most this many commands (about 5 minutes at 1 kHz, 17 MB).
pub const COMMAND_LOG_CAP: usize = 300_000;

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Shared {
    pub(crate) fn new(clock: Arc<ClockCore>) -> Arc<Self> {
        Arc::new(Shared {
            latest: Mutex::new(None),
            queue: Mutex::new(VecDeque::new()),
            fault: Mutex::new(None),
            stats: Mutex::new(StreamStats::default()),
            streaming: AtomicBool::new(false),
            alive: AtomicBool::new(true),
            commands: Mutex::new(Vec::new()),
            cycle_us: Mutex::new(Vec::new()),
            gaps_ms: Mutex::new(Vec::new()),
            clock,
        })
    }

    pub(crate) fn latest(&self) -> Option<FrankaState> {
        lock(&self.latest).clone()
    }

    pub(crate) fn fault(&self) -> Option<FrankaArmError> {
        lock(&self.fault).clone()
    }

    pub(crate) fn clear_fault(&self) {
        *lock(&self.fault) = None;
    }

    /// Keeps the first fault: later ones are usually its consequences.
    pub(crate) fn set_fault(&self, e: FrankaArmError) {
        tracing::warn!("{e}");
        lock(&self.fault).get_or_insert(e);
    }

    pub(crate) fn commands(&self) -> Vec<(u64, [f64; DOF])> {
        lock(&self.commands).clone()
    }

    pub(crate) fn state_gaps_ms(&self) -> Vec<f32> {
        lock(&self.gaps_ms).clone()
    }

    pub(crate) fn cycle_us(&self) -> Vec<f32> {
        lock(&self.cycle_us).clone()
    }

    fn log_cycle(&self, since: Instant) {
        let mut c = lock(&self.cycle_us);
        if c.len() < COMMAND_LOG_CAP {
            c.push(since.elapsed().as_secs_f32() * 1e6);
        }
    }

    fn log_command(&self, robot_ms: u64, q: [f64; DOF]) {
        let mut c = lock(&self.commands);
        if c.len() < COMMAND_LOG_CAP {
            c.push((robot_ms, q));
        }
    }

    pub(crate) fn stats(&self) -> StreamStats {
        *lock(&self.stats)
    }

    pub(crate) fn is_streaming(&self) -> bool {
        self.streaming.load(Ordering::Acquire)
    }

    pub(crate) fn is_alive(&self) -> bool {
        self.alive.load(Ordering::Acquire)
    }

    /// The state read right after connecting.
    pub(crate) fn publish_first(&self, s: &RobotState) {
        self.publish(s, false);
    }

    /// The session ended before the loop ran.
    pub(crate) fn mark_dead(&self) {
        self.alive.store(false, Ordering::Release);
        self.clock.end_session();
    }

    pub(crate) fn push_setpoint(&self, robot_ms: u64, q: [f64; DOF]) {
        lock(&self.queue).push_back((robot_ms, q));
    }

    pub(crate) fn clear_setpoints(&self) {
        lock(&self.queue).clear();
    }

    fn publish(&self, s: &RobotState, streaming: bool) {
        let snap = FrankaState::from_robot(s);
        let mut st = lock(&self.stats);
        if let Some(prev) = lock(&self.latest).as_ref() {
            let gap_ms = snap.robot_ms.saturating_sub(prev.robot_ms);
            st.lost_states += gap_ms.saturating_sub(1);
            let gap_s = snap.received.duration_since(prev.received).as_secs_f64();
            st.max_state_gap_s = st.max_state_gap_s.max(gap_s);
            if streaming {
                let mut g = lock(&self.gaps_ms);
                if g.len() < COMMAND_LOG_CAP {
                    g.push((gap_s * 1e3) as f32);
                }
            }
        }
        st.states += 1;
        if streaming {
            st.success_rate_sum += snap.success_rate;
            st.success_rate_samples += 1;
        }
        drop(st);
        let robot_ms = snap.robot_ms;
        *lock(&self.latest) = Some(snap);
        self.clock.publish(robot_ms);
    }

    /// The set-point for robot time `now_ms`, dropping older ones. `None` when there is none
    /// for this cycle (the queue is empty, or its first entry is for a later cycle).
    fn take_setpoint(&self, now_ms: u64) -> Option<[f64; DOF]> {
        let mut q = lock(&self.queue);
        let mut skipped = 0;
        while q.front().is_some_and(|(t, _)| *t < now_ms) {
            q.pop_front();
            skipped += 1;
        }
        let found = match q.front() {
            Some((t, _)) if *t == now_ms => q.pop_front().map(|(_, p)| p),
            _ => None,
        };
        drop(q);
        if skipped > 0 {
            lock(&self.stats).setpoints_skipped += skipped;
        }
        found
    }
}

/// The last commands and when (robot ms) they were sent: position, velocity and
/// acceleration by finite differences, for holding and braking.
#[derive(Debug, Clone)]
struct History {
    q: [[f64; DOF]; 3],
    t_ms: [u64; 3],
}

impl History {
    fn at_rest(q: [f64; DOF], t_ms: u64) -> Self {
        History {
            q: [q; 3],
            t_ms: [t_ms.saturating_sub(2), t_ms.saturating_sub(1), t_ms],
        }
    }

    fn push(&mut self, q: [f64; DOF], t_ms: u64) {
        self.q = [self.q[1], self.q[2], q];
        self.t_ms = [self.t_ms[1], self.t_ms[2], t_ms];
    }

    fn last(&self) -> [f64; DOF] {
        self.q[2]
    }

    fn velocity_acceleration(&self) -> ([f64; DOF], [f64; DOF]) {
        let dt = |a: u64, b: u64| (b.saturating_sub(a).max(1)) as f64 * 1e-3;
        let (dt1, dt2) = (
            dt(self.t_ms[0], self.t_ms[1]),
            dt(self.t_ms[1], self.t_ms[2]),
        );
        let mut v = [0.0; DOF];
        let mut a = [0.0; DOF];
        for j in 0..DOF {
            let v1 = (self.q[1][j] - self.q[0][j]) / dt1;
            let v2 = (self.q[2][j] - self.q[1][j]) / dt2;
            v[j] = v2;
            a[j] = (v2 - v1) / (0.5 * (dt1 + dt2));
        }
        (v, a)
    }

    /// The first limit `next` (for robot time `t_ms`) would break, by finite differences
    /// with the last three commands: `(joint, what, value, limit)`.
    fn violation(
        &self,
        next: &[f64; DOF],
        t_ms: u64,
        limits: &[JointLimits],
    ) -> Option<(usize, &'static str, f64, f64)> {
        let mut h = self.clone();
        h.push(*next, t_ms);
        let (v, a) = h.velocity_acceleration();
        let (_, a_prev) = self.velocity_acceleration();
        let dt = (t_ms.saturating_sub(self.t_ms[2]).max(1)) as f64 * 1e-3;
        // Tolerance for rounding, the same as the SDK's rate monitor.
        let tol = 1.0 + 1e-6;
        for (j, l) in limits.iter().enumerate().take(DOF) {
            let jerk = (a[j] - a_prev[j]) / dt;
            for (what, value, limit) in [
                ("velocity (rad/s)", v[j], l.velocity),
                ("acceleration (rad/s^2)", a[j], l.acceleration),
                ("jerk (rad/s^3)", jerk, l.jerk),
            ] {
                if value.is_nan() || value.abs() > limit * tol {
                    return Some((j + 1, what, value, limit));
                }
            }
        }
        None
    }

    /// Holding the last position is as good as continuous: the step to zero velocity it
    /// implies needs at most 1 % of each joint's acceleration and jerk limits.
    fn is_at_rest(&self, limits: &[JointLimits]) -> bool {
        let (v, a) = self.velocity_acceleration();
        let dt = 1e-3;
        limits.iter().enumerate().take(DOF).all(|(j, l)| {
            let accel = v[j] / dt;
            let jerk = (accel + a[j]) / dt;
            accel.abs() <= 0.01 * l.acceleration && jerk.abs() <= 0.01 * l.jerk
        })
    }
}

/// A jerk-limited stop from the commanded state, inside the model's limits (at 90 %).
struct Brake {
    otg: Ruckig<DOF, ThrowErrorHandler>,
    input: InputParameter<DOF>,
    output: OutputParameter<DOF>,
    done: bool,
}

impl Brake {
    fn new(h: &History, limits: &[JointLimits]) -> Self {
        let (v, a) = h.velocity_acceleration();
        let mut input = InputParameter::<DOF>::new(None);
        input.control_interface = ControlInterface::Velocity;
        input.synchronization = Synchronization::None;
        let q = h.last();
        for j in 0..DOF {
            let l = limits.get(j).copied().unwrap_or(JointLimits {
                position_min: -2.7,
                position_max: 2.7,
                velocity: 2.0,
                acceleration: 10.0,
                jerk: 5000.0,
            });
            input.current_position[j] = q[j];
            input.current_velocity[j] = v[j].clamp(-l.velocity, l.velocity);
            input.current_acceleration[j] = a[j].clamp(-l.acceleration, l.acceleration);
            input.target_velocity[j] = 0.0;
            input.target_acceleration[j] = 0.0;
            input.max_velocity[j] = l.velocity;
            input.max_acceleration[j] = 0.9 * l.acceleration;
            input.max_jerk[j] = 0.9 * l.jerk;
        }
        Brake {
            otg: Ruckig::new(None, 0.001),
            input,
            output: OutputParameter::new(None),
            done: false,
        }
    }

    /// The next position; holds once at rest.
    fn step(&mut self, hold: [f64; DOF]) -> [f64; DOF] {
        if self.done {
            return hold;
        }
        match self.otg.update(&self.input, &mut self.output) {
            Ok(RuckigResult::Working) => {}
            Ok(_) => self.done = true,
            Err(e) => {
                // The profile could not be computed (a state outside the limits): hold, and
                // let the robot's own checks judge it.
                tracing::warn!("Franka brake profile failed ({e}); holding");
                self.done = true;
                return hold;
            }
        }
        self.output.pass_to_input(&mut self.input);
        let mut q = [0.0; DOF];
        for (j, v) in q.iter_mut().enumerate() {
            *v = self.output.new_position[j];
        }
        q
    }

    fn is_done(&self) -> bool {
        self.done
    }
}

/// Settings the thread needs.
#[derive(Debug, Clone)]
pub(crate) struct WorkerSettings {
    pub limits: Vec<JointLimits>,
    pub lead_ms: u32,
}

/// Runs the session on `robot` until [`Request::Shutdown`], the requests' sender is dropped,
/// or the link is lost.
pub(crate) fn run(
    robot: Arc<Robot>,
    shared: Arc<Shared>,
    requests: std::sync::mpsc::Receiver<Request>,
    settings: WorkerSettings,
) {
    'session: loop {
        loop {
            match requests.try_recv() {
                Ok(Request::Start { controller, reply }) => {
                    let outcome = stream(&robot, &shared, &requests, controller, reply, &settings);
                    shared.streaming.store(false, Ordering::Release);
                    shared.clear_setpoints();
                    match outcome {
                        StreamEnd::Finished => {}
                        StreamEnd::Refused(e) => {
                            if matches!(e, FrankaArmError::Network { .. }) {
                                shared.set_fault(e);
                                break 'session;
                            }
                        }
                        StreamEnd::Shutdown => break 'session,
                        StreamEnd::Failed(e) => {
                            let lost = matches!(e, FrankaArmError::Network { .. });
                            shared.set_fault(e);
                            if lost {
                                break 'session;
                            }
                        }
                    }
                }
                Ok(Request::Stop { reply }) => {
                    let _ = reply.send(Ok(()));
                }
                Ok(Request::Recover { reply }) => {
                    let r = robot
                        .automatic_error_recovery()
                        .map_err(|e| FrankaArmError::from_franka("automatic error recovery", e));
                    if r.is_ok() {
                        shared.clear_fault();
                    }
                    let _ = reply.send(r);
                }
                Ok(Request::Shutdown) | Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    break 'session;
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => break,
            }
        }
        match robot.read_once() {
            Ok(s) => shared.publish(&s, false),
            Err(e) => {
                let e = FrankaArmError::from_franka("reading the robot state", e);
                let lost = matches!(e, FrankaArmError::Network { .. });
                shared.set_fault(e);
                if lost {
                    break 'session;
                }
            }
        }
    }
    shared.alive.store(false, Ordering::Release);
    shared.clock.end_session();
}

enum StreamEnd {
    Finished,
    Shutdown,
    Refused(FrankaArmError),
    Failed(FrankaArmError),
}

/// The first set-point starts where the execution loop measured the arm (`q`), while the
/// robot's motion generator starts at its own reference (`q_d`); the two differ by the
/// tracking error at rest. A jump between them would be a velocity discontinuity, so the
/// difference is blended out over [`Blend::DURATION_MS`] with a quintic smoothstep (its
/// peak velocity is 1.9 x offset / T, acceleration 5.8 x offset / T^2, jerk 60 x offset /
/// T^3: for the largest offset accepted, 0.01 rad over 0.25 s, that is 0.08 rad/s,
/// 0.9 rad/s^2 and 38 rad/s^3, added to the stream's own rates).
struct Blend {
    start_ms: u64,
    offset: [f64; DOF],
    refusal: Option<FrankaArmError>,
}

impl Blend {
    const DURATION_MS: u64 = 250;
    /// Larger offsets mean the stream does not start where the robot is.
    const MAX_OFFSET_RAD: f64 = 0.01;

    fn new(reference: [f64; DOF], first: [f64; DOF], now_ms: u64) -> Self {
        let mut offset = [0.0; DOF];
        let mut refusal = None;
        for j in 0..DOF {
            offset[j] = reference[j] - first[j];
            if (offset[j].is_nan() || offset[j].abs() > Self::MAX_OFFSET_RAD) && refusal.is_none() {
                refusal = Some(FrankaArmError::InvalidArgument {
                    op: "the first set-point",
                    message: format!(
                        "joint {} set-point {:.4} rad is {:.4} rad from the robot's desired position {:.4} rad (at most {} rad): the stream must start where the arm is",
                        j + 1,
                        first[j],
                        offset[j].abs(),
                        reference[j],
                        Self::MAX_OFFSET_RAD
                    ),
                });
            }
        }
        Blend {
            start_ms: now_ms,
            offset,
            refusal,
        }
    }

    fn apply(&self, q: [f64; DOF], now_ms: u64) -> [f64; DOF] {
        let tau = (now_ms.saturating_sub(self.start_ms) as f64 / Self::DURATION_MS as f64).min(1.0);
        let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        let mut out = q;
        for (o, e) in out.iter_mut().zip(self.offset) {
            *o += e * (1.0 - s);
        }
        out
    }
}

/// One joint-position motion, until stopped or failed. Set-points start arriving `lead_ms`
/// after the first state; until then, and whenever the arm is at rest with nothing queued,
/// the position is held.
fn stream(
    robot: &Robot,
    shared: &Shared,
    requests: &std::sync::mpsc::Receiver<Request>,
    controller: MoveControllerMode,
    started: oneshot::Sender<Result<(), FrankaArmError>>,
    settings: &WorkerSettings,
) -> StreamEnd {
    let op = "joint position streaming";
    let fail = |e, started: oneshot::Sender<Result<(), FrankaArmError>>| {
        let e = FrankaArmError::from_franka(op, e);
        let _ = started.send(Err(e.clone()));
        // Refused at the start: the caller hears it from `enable`; no standing fault.
        StreamEnd::Refused(e)
    };
    shared.clear_setpoints();
    let mut motion = match robot.start_joint_position_control(controller) {
        Ok(m) => m,
        Err(e) => return fail(e, started),
    };
    let (mut state, _) = match motion.read_once() {
        Ok(s) => s,
        Err(e) => return fail(e, started),
    };
    shared.publish(&state, true);
    shared.streaming.store(true, Ordering::Release);
    let _ = started.send(Ok(()));
    let mut history = History::at_rest(state.q_d, state.time.as_millis());
    let mut blend: Option<Blend> = None;
    let mut arrived = Instant::now();
    let mut brake: Option<Brake> = None;
    let mut stop_reply: Option<oneshot::Sender<Result<(), FrankaArmError>>> = None;
    let mut shutting_down = false;
    loop {
        while let Ok(req) = requests.try_recv() {
            match req {
                Request::Stop { reply } => {
                    stop_reply = Some(reply);
                    brake.get_or_insert_with(|| Brake::new(&history, &settings.limits));
                }
                Request::Shutdown => {
                    shutting_down = true;
                    brake.get_or_insert_with(|| Brake::new(&history, &settings.limits));
                }
                Request::Start { reply, .. } => {
                    let _ = reply.send(Err(FrankaArmError::InvalidOperation {
                        op: "enable",
                        message: "a motion is already running".into(),
                    }));
                }
                Request::Recover { reply } => {
                    let _ = reply.send(Err(FrankaArmError::InvalidOperation {
                        op: "automatic error recovery",
                        message: "stop the motion first".into(),
                    }));
                }
            }
        }
        let now_ms = state.time.as_millis();
        let command = match brake.as_mut() {
            Some(b) => {
                // Set-points still queued are not sent any more.
                shared.clear_setpoints();
                b.step(history.last())
            }
            None => match shared.take_setpoint(now_ms) {
                Some(q) => {
                    lock(&shared.stats).setpoints_sent += 1;
                    let b = blend.get_or_insert_with(|| Blend::new(history.last(), q, now_ms));
                    let refusal = b.refusal.take().or_else(|| {
                        let next = b.apply(q, now_ms);
                        history.violation(&next, now_ms, &settings.limits).map(
                            |(joint, what, value, limit)| FrankaArmError::LimitExceeded {
                                robot_ms: now_ms,
                                joint,
                                what,
                                value,
                                limit,
                            },
                        )
                    });
                    match refusal {
                        Some(e) => {
                            shared.set_fault(e);
                            brake
                                .insert(Brake::new(&history, &settings.limits))
                                .step(history.last())
                        }
                        None => b.apply(q, now_ms),
                    }
                }
                None if history.is_at_rest(&settings.limits) => history.last(),
                None => {
                    lock(&shared.stats).underruns += 1;
                    shared.set_fault(FrankaArmError::Underrun {
                        robot_ms: now_ms,
                        lead_ms: settings.lead_ms,
                    });
                    let b = brake.insert(Brake::new(&history, &settings.limits));
                    b.step(history.last())
                }
            },
        };
        let finishing =
            (stop_reply.is_some() || shutting_down) && brake.as_ref().is_some_and(Brake::is_done);
        let result = if finishing {
            motion.write_once(&franka::motion_finished(JointPositions::new(command)), None)
        } else {
            motion.write_once(&JointPositions::new(command), None)
        };
        shared.log_cycle(arrived);
        lock(&shared.stats).commands += 1;
        shared.log_command(now_ms, command);
        if let Err(e) = result {
            let e = FrankaArmError::from_franka(op, e);
            if let Some(reply) = stop_reply.take() {
                let _ = reply.send(Err(e.clone()));
            }
            return StreamEnd::Failed(e);
        }
        if finishing {
            if let Some(reply) = stop_reply.take() {
                let _ = reply.send(Ok(()));
            }
            return if shutting_down {
                StreamEnd::Shutdown
            } else {
                StreamEnd::Finished
            };
        }
        history.push(command, now_ms);
        state = match motion.read_once() {
            Ok((s, _)) => {
                arrived = Instant::now();
                s
            }
            Err(e) => {
                let e = FrankaArmError::from_franka(op, e);
                if let Some(reply) = stop_reply.take() {
                    let _ = reply.send(Err(e.clone()));
                }
                return StreamEnd::Failed(e);
            }
        };
        shared.publish(&state, true);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Vec<JointLimits> {
        vec![
            JointLimits {
                position_min: -2.7,
                position_max: 2.7,
                velocity: 2.62,
                acceleration: 10.0,
                jerk: 5000.0,
            };
            DOF
        ]
    }

    #[test]
    fn the_brake_stops_a_moving_command_within_the_limits() {
        let mut h = History::at_rest([0.0; DOF], 100);
        // Moving at 1 rad/s, accelerating at 5 rad/s^2, on every joint.
        let mut q = 0.0;
        let mut v: f64 = 0.9;
        for t in 101..=110 {
            v += 5.0e-3;
            q += v * 1e-3;
            h.push([q; DOF], t);
        }
        let l = limits();
        let mut b = Brake::new(&h, &l);
        let mut prev = h.clone();
        let mut peaks = [0.0f64; 3];
        let mut steps = 0;
        let mut holds = 0;
        // Brake, then hold three cycles as the thread does: the stop into the hold counts.
        while holds < 3 && steps < 5000 {
            if b.is_done() {
                holds += 1;
            }
            let (_, a_before) = prev.velocity_acceleration();
            let cmd = b.step(prev.last());
            prev.push(cmd, 111 + steps);
            let (v, a) = prev.velocity_acceleration();
            peaks[0] = peaks[0].max(v[0].abs());
            peaks[1] = peaks[1].max(a[0].abs());
            peaks[2] = peaks[2].max(((a[0] - a_before[0]) / 1e-3).abs());
            steps += 1;
        }
        assert!(b.is_done(), "braking did not finish in 5 s");
        assert!(prev.is_at_rest(&l), "not at rest after the holds");
        assert!(peaks[0] <= 2.62, "{peaks:?}");
        // Finite differences of the sampled profile, the step into braking and the hold
        // included, as the robot sees them.
        assert!(peaks[1] <= 10.0, "{peaks:?}");
        assert!(peaks[2] <= 5000.0, "{peaks:?}");
        // 0.92 rad/s at 9 rad/s^2 and 4500 rad/s^3 stops in about 0.1 s.
        assert!(steps < 200, "{steps} steps");
    }

    #[test]
    fn set_points_for_skipped_cycles_are_dropped_and_later_ones_kept() {
        let shared = Shared::new(ClockCore::new(std::time::Duration::from_secs(1)));
        for t in 10..15 {
            shared.push_setpoint(t, [t as f64; DOF]);
        }
        assert_eq!(shared.take_setpoint(9), None);
        assert_eq!(shared.take_setpoint(12), Some([12.0; DOF]));
        assert_eq!(shared.stats().setpoints_skipped, 2);
        assert_eq!(shared.take_setpoint(13), Some([13.0; DOF]));
        assert_eq!(shared.take_setpoint(20), None);
        assert_eq!(shared.stats().setpoints_skipped, 3);
    }
}
