//! The execution loop: policy actions in, smooth, safe, compensated joint set-points out.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use serde::Serialize;
use tokio::sync::{mpsc, watch};

use super::action::{ActionChunk, Observation, Target};
use super::compensation::compensate;
use super::config::{CompensationWidth, ExecutionConfig};
use super::ensemble::{Blended, ResolvedAction, ResolvedTarget, Scheduler};
use super::fault::{ExecutionFault, Rejection};
use super::limits::RateMonitor;
use super::policy::{Policy, PolicyOutput};
use super::smoothing::{JointSmoother, StepOutcome};
use crate::clock::{Clock, Timestamp};
use crate::device::{
    Arm, ArmModel, Camera, CompensationProfile, Frame, Gripper, GripperCommand, Stamped,
};
use crate::error::{Error, Result};
use crate::geometry::{Pose, interpolate};

/// Forward and inverse kinematics of an arm to its TCP, as the loop needs them.
///
/// `fastumi_sdk::kinematics::Kinematics` implements it; tests use simpler models.
pub trait TcpKinematics: Send {
    /// Number of joints.
    fn dof(&self) -> usize;
    /// The TCP pose in the base frame for joints `q`.
    fn fk(&self, q: &[f64]) -> Result<Pose>;
    /// Joints that put the TCP at `target`, starting the search at `seed`.
    fn ik(&self, target: &Pose, seed: &[f64]) -> Result<Vec<f64>>;
}

/// Median, 99th percentile and maximum of a sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

impl Percentiles {
    /// Of `values` (any order); zeros when empty.
    pub fn of(values: &[f64]) -> Self {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Percentiles::default();
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Percentiles {
            p50: at(0.5),
            p99: at(0.99),
            max: v[v.len() - 1],
        }
    }
}

/// One control cycle, for replay figures and plots.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleRecord {
    /// Time on the rig clock.
    pub at: Timestamp,
    /// The joint set-point sent.
    pub commanded: Vec<f64>,
    /// The uncompensated TCP target the loop was heading for, when it had one.
    pub desired_tcp: Option<Pose>,
    /// The compensated TCP target given to IK.
    pub compensated_tcp: Option<Pose>,
    /// The gripper width the actions asked for.
    pub gripper_width_m: Option<f64>,
}

/// What a run did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ExecutionReport {
    /// Control cycles run (including braking).
    pub cycles: u64,
    /// The control period (s).
    pub period_s: f64,
    /// Rig time from the first to the last cycle (s).
    pub duration_s: f64,
    /// Chunks received from the policy.
    pub chunks: u64,
    /// Actions dropped because their time had passed when they arrived.
    pub actions_skipped: u64,
    /// Chunks that did not start at the target being followed and were blended in from it
    /// (`ChunkEntryConfig`): each is a late chunk the loop did not jump to.
    pub chunk_entries: u64,
    /// Refused targets, by reason.
    pub rejections: BTreeMap<String, u64>,
    /// Gripper commands sent.
    pub gripper_commands: u64,
    /// Cycles that started more than half a period late.
    pub late_cycles: u64,
    /// The latest start of a cycle after its deadline (s).
    pub max_lateness_s: f64,
    /// Compute time per cycle (targets, compensation, IK, trajectory generation), in µs.
    pub compute_us: Percentiles,
    /// Peak |velocity|, |acceleration|, |jerk| of the commands, per joint.
    pub peak_rates: Vec<[f64; 3]>,
    /// The largest peak-to-limit ratio over all joints: velocity, acceleration, jerk.
    pub peak_ratio: [f64; 3],
    /// The fault that stopped the run, if any.
    pub fault: Option<String>,
    /// Per-cycle trace, when asked for in the config.
    #[serde(skip)]
    pub trace: Vec<CycleRecord>,
    /// Raw per-cycle compute times (µs), for benchmarks.
    #[serde(skip)]
    pub compute_samples_us: Vec<f64>,
}

/// The execution loop over a kinematic model `K`; see [`Executor::run`].
#[derive(Debug)]
pub struct Executor<K> {
    kin: K,
    config: ExecutionConfig,
    approach: Option<Target>,
    report: ExecutionReport,
}

/// What drives the next cycle's decisions; kept apart from the devices for borrowing.
struct Cycle {
    model: ArmModel,
    smoother: JointSmoother,
    monitor: RateMonitor,
    scheduler: Scheduler,
    profile: CompensationProfile,
    max_width_m: f64,
    gripper_period: Duration,
    measured_width: Option<Stamped<f64>>,
    desired_width: Option<f64>,
    /// The width of the pose recorded in the trace this cycle.
    trace_width: Option<f64>,
    last_width_cmd: Option<f64>,
    last_gripper_io: Option<Timestamp>,
    consecutive_rejections: u32,
    desired_tcp: Option<Pose>,
    compensated_tcp: Option<Pose>,
    /// The previous joint target and when it was set, for the target's velocity.
    last_joint_target: Option<(Timestamp, Vec<f64>)>,
    /// The previous accepted TCP target (compensated) and its joints: what the step and
    /// branch checks compare a new target with, and the IK seed. A step limit bounds jumps
    /// in the policy's output; the generator's lag behind a moving target is not a jump.
    last_accepted: Option<(Pose, Vec<f64>)>,
    /// A chunk arrived since the last accepted target: measure its gap at the next one.
    fresh_chunk: bool,
    /// The blend from the target followed before a chunk arrived into that chunk.
    entry: Option<Entry>,
}

/// Where a late chunk is blended in from, and over how long.
#[derive(Debug, Clone)]
struct Entry {
    from: EntryFrom,
    start: Timestamp,
    duration_s: f64,
}

#[derive(Debug, Clone)]
enum EntryFrom {
    /// The compensated TCP target followed before the chunk.
    Tcp(Pose),
    /// The joint target followed before the chunk.
    Joints(Vec<f64>),
}

impl Entry {
    /// How far into the blend `now` is, in (0, 1); `None` once it is over.
    fn progress(&self, now: Timestamp) -> Option<f64> {
        let s = now.secs_since(self.start) / self.duration_s;
        (s < 1.0).then_some(s.max(0.0))
    }
}

/// Waits for a cycle's deadline: sleeps, and with `spin_s > 0` sleeps only until `spin_s`
/// before it, lets the tasks queued on this worker run, then busy-waits on host time (see
/// `ExecutionConfig::spin_wait_s`). The final `sleep_until` returns at once on a real-time
/// clock; on a simulated one it keeps the cycle on the clock's own time line.
async fn wait_until<Ck: Clock>(clock: &Ck, deadline: Timestamp, spin_s: f64) {
    if spin_s > 0.0 {
        let spin = Duration::from_secs_f64(spin_s);
        let now = clock.now();
        if deadline.saturating_since(now) > spin {
            clock.sleep_until(deadline - spin).await;
        }
        tokio::task::yield_now().await;
        let until = Instant::now() + deadline.saturating_since(clock.now());
        while Instant::now() < until {
            std::hint::spin_loop();
        }
    }
    clock.sleep_until(deadline).await;
}

fn arm_fault(op: &'static str) -> impl Fn(Error) -> ExecutionFault {
    move |e| ExecutionFault::Arm {
        op,
        kind: e.kind(),
        detail: e.to_string(),
    }
}

fn gripper_fault(op: &'static str) -> impl Fn(Error) -> ExecutionFault {
    move |e| ExecutionFault::Gripper {
        op,
        kind: e.kind(),
        detail: e.to_string(),
    }
}

impl<K: TcpKinematics> Executor<K> {
    /// A loop with kinematics `kin` (which must include the flange-to-TCP offset).
    pub fn new(kin: K, config: ExecutionConfig) -> Result<Self> {
        config.validate()?;
        Ok(Executor {
            kin,
            config,
            approach: None,
            report: ExecutionReport::default(),
        })
    }

    /// Before the policy starts, move to `target` (a joint-space move within the limits,
    /// without the step check), so a replay can start where its demonstration starts.
    pub fn with_approach(mut self, target: Target) -> Self {
        self.approach = Some(target);
        self
    }

    /// The kinematics.
    pub fn kinematics(&self) -> &K {
        &self.kin
    }

    /// The report of the last run, also after it failed.
    pub fn last_report(&self) -> &ExecutionReport {
        &self.report
    }

    /// Runs `policy` on `arm` and `gripper` (and `camera`, for observations) at the arm's
    /// control period until the policy says it is finished and the arm is at rest.
    ///
    /// Lifecycle: it connects and enables the arm, connects and activates the gripper, starts
    /// the camera in a task of its own, and at the end disables and disconnects the arm and
    /// disconnects the gripper. On a fault it first brings the arm to rest within its limits
    /// (braking through the trajectory generator, then `Arm::stop`), then returns the error;
    /// [`ExecutionFault::of`] names which fault it was.
    pub async fn run<A, G, C, P, Ck>(
        &mut self,
        arm: &mut A,
        gripper: &mut G,
        camera: Option<C>,
        policy: P,
        clock: &Ck,
    ) -> Result<ExecutionReport>
    where
        A: Arm,
        G: Gripper,
        C: Camera + 'static,
        P: Policy + 'static,
        Ck: Clock,
    {
        self.report = ExecutionReport::default();
        let model = arm.model()?;
        let period = arm.control_period()?;
        if period.is_zero() {
            return Err(Error::config("arm", "control period is zero"));
        }
        if self.kin.dof() != model.dof() {
            return Err(Error::config(
                "execution",
                format!(
                    "kinematics has {} joints, arm {} has {}",
                    self.kin.dof(),
                    model.name,
                    model.dof()
                ),
            ));
        }
        let gripper_profile = gripper.profile()?;
        gripper_profile.validate()?;
        self.report.period_s = period.as_secs_f64();

        arm.connect().await.map_err(arm_fault("connect"))?;
        if let Err(e) = arm.enable().await {
            let _ = arm.disconnect().await;
            return Err(arm_fault("enable")(e).into());
        }
        let gripper_up = match gripper.connect().await {
            Ok(()) => gripper.activate().await,
            Err(e) => Err(e),
        };
        if let Err(e) = gripper_up {
            let _ = gripper.disconnect().await;
            let _ = arm.disable().await;
            let _ = arm.disconnect().await;
            return Err(gripper_fault("activate")(e).into());
        }

        // Policy and camera each run in a task of their own so a slow answer or a frame
        // wait never holds up a control cycle.
        let (obs_tx, mut obs_rx) = mpsc::channel::<Observation>(1);
        let (ans_tx, mut ans_rx) = mpsc::channel::<Result<PolicyOutput>>(1);
        let policy_task = tokio::spawn(async move {
            let mut policy = policy;
            while let Some(o) = obs_rx.recv().await {
                let answer = policy.infer(&o).await;
                if ans_tx.send(answer).await.is_err() {
                    break;
                }
            }
        });
        let (frame_tx, frame_rx) = watch::channel::<Option<Stamped<Frame>>>(None);
        let camera_task = camera.map(|mut cam| {
            tokio::spawn(async move {
                if let Err(e) = cam.start().await {
                    tracing::warn!("camera did not start: {e}");
                    return;
                }
                loop {
                    tokio::select! {
                        _ = frame_tx.closed() => break,
                        f = cam.next_frame() => match f {
                            Ok(f) => { frame_tx.send_replace(Some(f)); }
                            Err(e) => { tracing::warn!("camera stopped delivering: {e}"); break; }
                        }
                    }
                }
                let _ = cam.stop().await;
            })
        });

        let outcome = async {
            let start = arm.joint_state().await.map_err(arm_fault("joint_state"))?;
            let smoother = JointSmoother::new(
                &model.limits,
                period.as_secs_f64(),
                &start.value.positions,
                self.config.position_margin_rad,
                self.config.limit_fraction,
            )
            .map_err(|e| ExecutionFault::LimitWouldBeCrossed(format!("at start: {e}")))?;
            let mut monitor = RateMonitor::new(
                &model.limits,
                period.as_secs_f64(),
                self.config.limit_tolerance,
            );
            monitor
                .check(&start.value.positions)
                .map_err(|e| ExecutionFault::LimitWouldBeCrossed(format!("at start: {e}")))?;
            let mut cycle = Cycle {
                model: model.clone(),
                smoother,
                monitor,
                scheduler: Scheduler::new(self.config.ensemble),
                profile: gripper_profile.compensation,
                max_width_m: gripper_profile.max_width_m,
                gripper_period: Duration::from_secs_f64(1.0 / gripper_profile.max_command_rate_hz),
                measured_width: None,
                desired_width: None,
                trace_width: None,
                last_width_cmd: None,
                last_gripper_io: None,
                consecutive_rejections: 0,
                desired_tcp: None,
                compensated_tcp: None,
                last_joint_target: None,
                last_accepted: None,
                fresh_chunk: false,
                entry: None,
            };
            let r = self
                .cycles(
                    &mut cycle,
                    arm,
                    gripper,
                    clock,
                    period,
                    &obs_tx,
                    &mut ans_rx,
                    &frame_rx,
                )
                .await;
            Ok::<_, ExecutionFault>((r, cycle))
        }
        .await;

        drop(obs_tx);
        policy_task.abort();
        if let Some(t) = camera_task {
            drop(frame_rx);
            let _ = t.await;
        }

        let fault = match outcome {
            Ok((Ok(()), cycle)) => {
                self.finish_report(&cycle);
                None
            }
            Ok((Err(fault), mut cycle)) => {
                if !matches!(fault, ExecutionFault::Arm { .. }) {
                    self.brake(&mut cycle, arm, clock, period).await;
                }
                self.finish_report(&cycle);
                Some(fault)
            }
            Err(fault) => Some(fault),
        };
        if let Some(f) = &fault {
            tracing::warn!("execution stopped: {f}");
            let _ = arm.stop().await;
            self.report.fault = Some(f.to_string());
        }
        let disabled = arm.disable().await;
        let disconnected = arm.disconnect().await;
        let _ = gripper.disconnect().await;
        if let Some(f) = fault {
            return Err(f.into());
        }
        disabled?;
        disconnected?;
        Ok(self.report.clone())
    }

    fn finish_report(&mut self, cycle: &Cycle) {
        self.report.compute_us = Percentiles::of(&self.report.compute_samples_us);
        self.report.peak_rates = cycle.monitor.peaks().to_vec();
        self.report.peak_ratio = cycle.monitor.peak_ratio();
        self.report.actions_skipped = cycle.scheduler.skipped();
    }

    /// Decelerates through the trajectory generator until at rest (or a command is refused).
    async fn brake<A: Arm, Ck: Clock>(
        &mut self,
        cycle: &mut Cycle,
        arm: &mut A,
        clock: &Ck,
        period: Duration,
    ) {
        cycle.smoother.brake();
        let mut deadline = clock.now();
        let most = (5.0 / period.as_secs_f64()).ceil() as u64;
        // Once at rest, hold the position for two more cycles so the controller sees the
        // stream end with zero velocity before `stop`.
        let mut hold = 2;
        for _ in 0..most {
            if cycle.smoother.step().is_err() {
                break;
            }
            if cycle.monitor.check(cycle.smoother.position()).is_err() {
                break;
            }
            deadline = deadline + period;
            clock.sleep_until(deadline).await;
            if arm.servo_joints(cycle.smoother.position()).await.is_err() {
                break;
            }
            self.report.cycles += 1;
            if cycle.smoother.is_stopped() {
                if hold == 0 {
                    break;
                }
                hold -= 1;
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    async fn cycles<A: Arm, G: Gripper, Ck: Clock>(
        &mut self,
        cycle: &mut Cycle,
        arm: &mut A,
        gripper: &mut G,
        clock: &Ck,
        period: Duration,
        obs_tx: &mpsc::Sender<Observation>,
        ans_rx: &mut mpsc::Receiver<Result<PolicyOutput>>,
        frame_rx: &watch::Receiver<Option<Stamped<Frame>>>,
    ) -> std::result::Result<(), ExecutionFault> {
        let dt = period.as_secs_f64();
        let cfg = self.config.clone();
        let t0 = clock.now();
        let mut k: u64 = 0;
        // The request in flight: when it was sent and the TCP pose it observed.
        let mut pending: Option<(Timestamp, Pose)> = None;
        let mut last_request: Option<Timestamp> = None;
        let mut policy_finished_at: Option<Timestamp> = None;
        let mut approaching = match self.approach.clone() {
            Some(target) => {
                let q = self.approach_joints(cycle, &target)?;
                cycle
                    .smoother
                    .set_target(&q)
                    .map_err(|e| ExecutionFault::LimitWouldBeCrossed(e.to_string()))?;
                true
            }
            None => false,
        };
        loop {
            let deadline = t0 + Duration::from_nanos((period.as_nanos() as u64).saturating_mul(k));
            wait_until(clock, deadline, cfg.spin_wait_s).await;
            let now = clock.now();
            let late_s = now.secs_since(deadline);
            let tolerance_s = cfg.safety.deadline_tolerance_periods * dt;
            self.report.max_lateness_s = self.report.max_lateness_s.max(late_s);
            if late_s > 0.5 * dt {
                self.report.late_cycles += 1;
            }
            if late_s > tolerance_s {
                return Err(ExecutionFault::DeadlineMissed {
                    late_s,
                    tolerance_s,
                });
            }
            let js = arm.joint_state().await.map_err(arm_fault("joint_state"))?;

            // Answers from the policy.
            match ans_rx.try_recv() {
                Ok(Ok(PolicyOutput::Chunk(chunk))) => {
                    let observed_tcp = pending.map(|(_, p)| p);
                    pending = None;
                    let resolved = self.resolve(&chunk, observed_tcp, cycle.model.dof())?;
                    cycle.scheduler.push(resolved, now);
                    cycle.fresh_chunk = true;
                    self.report.chunks += 1;
                }
                Ok(Ok(PolicyOutput::Finished)) => {
                    pending = None;
                    policy_finished_at.get_or_insert(now);
                }
                Ok(Err(e)) => return Err(ExecutionFault::PolicyFailed(e.to_string())),
                Err(mpsc::error::TryRecvError::Empty) => {}
                Err(mpsc::error::TryRecvError::Disconnected) => {
                    if policy_finished_at.is_none() {
                        return Err(ExecutionFault::PolicyFailed(
                            "the policy task ended without finishing".into(),
                        ));
                    }
                }
            }
            if let Some((since, _)) = pending {
                let waited_s = now.secs_since(since);
                if waited_s > cfg.safety.policy_stall_timeout_s {
                    return Err(ExecutionFault::PolicyStalled {
                        waited_s,
                        timeout_s: cfg.safety.policy_stall_timeout_s,
                    });
                }
            }
            let due = last_request.is_none_or(|t| now.secs_since(t) >= cfg.replan_period_s);
            if !approaching && policy_finished_at.is_none() && pending.is_none() && due {
                let tcp = self
                    .kin
                    .fk(&js.value.positions)
                    .map_err(|e| ExecutionFault::IkFailed(format!("FK of measured joints: {e}")))?;
                let obs = Observation {
                    tcp: Stamped::new(js.host, tcp),
                    joints: js.clone(),
                    gripper_width_m: cycle.measured_width.clone(),
                    frame: frame_rx.borrow().clone(),
                };
                if obs_tx.try_send(obs).is_ok() {
                    pending = Some((now, tcp));
                    last_request = Some(now);
                }
            }

            let compute = Instant::now();
            if !approaching {
                let query = now + Duration::from_secs_f64(cfg.lookahead_s);
                cycle.scheduler.expire(now);
                match cycle.scheduler.target_at(query) {
                    Some(b) => self.apply(cycle, b, now, dt)?,
                    None => {
                        // Nothing ahead: come to rest at the last target rather than sail
                        // on at its velocity.
                        if cycle.last_joint_target.take().is_some() {
                            let q = cycle.smoother.target().to_vec();
                            cycle
                                .smoother
                                .set_target(&q)
                                .map_err(|e| ExecutionFault::LimitWouldBeCrossed(e.to_string()))?;
                        }
                    }
                }
            }
            let outcome = cycle
                .smoother
                .step()
                .map_err(|e| ExecutionFault::LimitWouldBeCrossed(e.to_string()))?;

            cycle
                .monitor
                .check(cycle.smoother.position())
                .map_err(|e| ExecutionFault::LimitWouldBeCrossed(e.to_string()))?;
            self.report
                .compute_samples_us
                .push(compute.elapsed().as_secs_f64() * 1e6);
            arm.servo_joints(cycle.smoother.position())
                .await
                .map_err(arm_fault("servo_joints"))?;
            self.report.cycles += 1;
            self.report.duration_s = now.secs_since(t0);
            if cfg.record_trace && !approaching {
                // What the demonstration asks for now (the control target is ahead), for the
                // trace: worked out after the command went out, not before it.
                let here = cycle.scheduler.target_at(now);
                cycle.desired_tcp = None;
                cycle.compensated_tcp = None;
                cycle.trace_width = None;
                if let Some(Blended {
                    target: ResolvedTarget::Tcp(p),
                    gripper_width_m,
                    ..
                }) = here
                {
                    let w = self.compensation_width(cycle, gripper_width_m);
                    cycle.desired_tcp = Some(p);
                    cycle.compensated_tcp = Some(compensate(&p, w, &cycle.profile));
                    // The width that belongs to this pose, not the look-ahead target's.
                    cycle.trace_width = Some(gripper_width_m);
                }
            }
            if cfg.record_trace {
                self.report.trace.push(CycleRecord {
                    at: now,
                    commanded: cycle.smoother.position().to_vec(),
                    desired_tcp: cycle.desired_tcp,
                    compensated_tcp: cycle.compensated_tcp,
                    gripper_width_m: cycle.trace_width,
                });
            }

            self.gripper_io(cycle, gripper, now).await?;

            if approaching && outcome == StepOutcome::Settled {
                approaching = false;
            }
            if let Some(done_at) = policy_finished_at {
                let drained = cycle.scheduler.horizon_end().is_none_or(|e| e < now);
                if drained
                    && (outcome == StepOutcome::Settled
                        || now.secs_since(done_at) > cfg.settle_timeout_s)
                {
                    return Ok(());
                }
            }
            k += 1;
        }
    }

    fn approach_joints(
        &self,
        cycle: &Cycle,
        target: &Target,
    ) -> std::result::Result<Vec<f64>, ExecutionFault> {
        let seed = cycle.smoother.position().to_vec();
        let q = match target {
            Target::Joints(q) => q.clone(),
            Target::AbsoluteTcp(p) | Target::RelativeTcp(p) => {
                let p = match target {
                    Target::RelativeTcp(_) => {
                        let here = self
                            .kin
                            .fk(&seed)
                            .map_err(|e| ExecutionFault::IkFailed(e.to_string()))?;
                        here * p
                    }
                    _ => *p,
                };
                let c = compensate(&p, cycle.max_width_m, &cycle.profile);
                self.kin
                    .ik(&c, &seed)
                    .map_err(|e| ExecutionFault::IkFailed(format!("approach target: {e}")))?
            }
        };
        self.check_joint_range(cycle, &q)?;
        Ok(q)
    }

    /// Relative targets composed onto their reference, every target in the base frame.
    fn resolve(
        &self,
        chunk: &ActionChunk,
        observed_tcp: Option<Pose>,
        dof: usize,
    ) -> std::result::Result<Vec<ResolvedAction>, ExecutionFault> {
        chunk
            .validate(dof)
            .map_err(|e| ExecutionFault::PolicyFailed(e.to_string()))?;
        chunk
            .actions
            .iter()
            .map(|a| {
                let target = match &a.target {
                    Target::AbsoluteTcp(p) => ResolvedTarget::Tcp(*p),
                    Target::RelativeTcp(rel) => {
                        let reference = chunk.reference.or(observed_tcp).ok_or_else(|| {
                            ExecutionFault::PolicyFailed(
                                "relative action without a reference pose".into(),
                            )
                        })?;
                        ResolvedTarget::Tcp(reference * rel)
                    }
                    Target::Joints(q) => ResolvedTarget::Joints(q.clone()),
                };
                Ok(ResolvedAction {
                    at: a.at,
                    target,
                    gripper_width_m: a.gripper_width_m,
                })
            })
            .collect()
    }

    fn check_joint_range(
        &self,
        cycle: &Cycle,
        q: &[f64],
    ) -> std::result::Result<(), ExecutionFault> {
        let m = self.config.position_margin_rad;
        for (i, (&v, l)) in q.iter().zip(&cycle.model.limits).enumerate() {
            if !(v.is_finite() && v >= l.position_min + m && v <= l.position_max - m) {
                return Err(ExecutionFault::LimitWouldBeCrossed(format!(
                    "joint {} ({}) target {v:.4} rad is outside [{:.4}, {:.4}] less a margin of {m} rad",
                    i + 1,
                    cycle
                        .model
                        .joint_names
                        .get(i)
                        .map(String::as_str)
                        .unwrap_or("?"),
                    l.position_min,
                    l.position_max
                )));
            }
        }
        Ok(())
    }

    fn reject(
        &mut self,
        cycle: &mut Cycle,
        why: Rejection,
    ) -> std::result::Result<(), ExecutionFault> {
        *self
            .report
            .rejections
            .entry(why.name().to_string())
            .or_default() += 1;
        cycle.consecutive_rejections += 1;
        if cycle.consecutive_rejections > self.config.safety.max_consecutive_rejections {
            return Err(ExecutionFault::TooManyRejections {
                reason: why,
                count: cycle.consecutive_rejections,
            });
        }
        Ok(())
    }

    /// The checks that need only the TCP pose the arm would go to.
    fn tcp_rejection(&self, tcp: &Pose, current: &Pose) -> Option<Rejection> {
        let s = &self.config.safety;
        let p = tcp.translation.vector;
        if (0..3).any(|i| p[i] < s.workspace_min_m[i] || p[i] > s.workspace_max_m[i]) {
            return Some(Rejection::Workspace);
        }
        if let Some(cone) = &s.orientation_cone {
            let z = tcp.rotation * Vector3::z();
            let inside = cone.directions.iter().any(|d| {
                let d = Vector3::from(*d);
                let n = d.norm();
                n > 0.0 && z.dot(&d) / n >= cone.half_angle_rad.cos()
            });
            if !inside {
                return Some(Rejection::OrientationCone);
            }
        }
        if (tcp.translation.vector - current.translation.vector).norm() > s.max_tcp_step_m
            || tcp.rotation.angle_to(&current.rotation) > s.max_tcp_rotation_step_rad
        {
            return Some(Rejection::TcpStep);
        }
        None
    }

    /// Turns a blended target into a joint target for the smoother, or refuses it.
    fn apply(
        &mut self,
        cycle: &mut Cycle,
        b: Blended,
        now: Timestamp,
        dt: f64,
    ) -> std::result::Result<(), ExecutionFault> {
        // The reference for the step and branch checks, and the IK seed: the previous
        // accepted target; before any, the current command.
        let (current_tcp, seed) = match &cycle.last_accepted {
            Some((tcp, q)) => (*tcp, q.clone()),
            None => {
                let seed = cycle.smoother.position().to_vec();
                let tcp = self.kin.fk(&seed).map_err(|e| {
                    ExecutionFault::IkFailed(format!("FK of the current command: {e}"))
                })?;
                (tcp, seed)
            }
        };
        let (q, desired, compensated) = match &b.target {
            ResolvedTarget::Tcp(desired) => {
                let w = self.compensation_width(cycle, b.gripper_width_m);
                let mut c = compensate(desired, w, &cycle.profile);
                if cycle.fresh_chunk {
                    cycle.fresh_chunk = false;
                    let e = &self.config.chunk_entry;
                    let gap_m = (c.translation.vector - current_tcp.translation.vector).norm();
                    let gap_rad = c.rotation.angle_to(&current_tcp.rotation);
                    let blend = (gap_m > e.threshold_m || gap_rad > e.threshold_rad)
                        && gap_m <= e.max_gap_m
                        && gap_rad <= e.max_gap_rad;
                    if blend {
                        cycle.entry = Some(Entry {
                            from: EntryFrom::Tcp(current_tcp),
                            start: now,
                            duration_s: (gap_m / e.speed_m_s).max(gap_rad / e.speed_rad_s),
                        });
                        self.report.chunk_entries += 1;
                    }
                }
                if let Some(entry) = &cycle.entry {
                    match (&entry.from, entry.progress(now)) {
                        (EntryFrom::Tcp(from), Some(s)) => c = interpolate(from, &c, s),
                        _ => cycle.entry = None,
                    }
                }
                if let Some(why) = self.tcp_rejection(&c, &current_tcp) {
                    return self.reject(cycle, why);
                }
                let q = self
                    .kin
                    .ik(&c, &seed)
                    .map_err(|e| ExecutionFault::IkFailed(e.to_string()))?;
                (q, Some(*desired), Some(c))
            }
            ResolvedTarget::Joints(q) => {
                let mut q = q.clone();
                if cycle.fresh_chunk {
                    cycle.fresh_chunk = false;
                    let e = &self.config.chunk_entry;
                    let gap = q
                        .iter()
                        .zip(&seed)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                    if gap > e.threshold_rad && gap <= e.max_gap_rad {
                        cycle.entry = Some(Entry {
                            from: EntryFrom::Joints(seed.clone()),
                            start: now,
                            duration_s: gap / e.speed_rad_s,
                        });
                        self.report.chunk_entries += 1;
                    }
                }
                if let Some(entry) = &cycle.entry {
                    match (&entry.from, entry.progress(now)) {
                        (EntryFrom::Joints(from), Some(s)) if from.len() == q.len() => {
                            for (v, f) in q.iter_mut().zip(from) {
                                *v = f + (*v - f) * s;
                            }
                        }
                        _ => cycle.entry = None,
                    }
                }
                let q = &q;
                let tcp = self
                    .kin
                    .fk(q)
                    .map_err(|e| ExecutionFault::IkFailed(format!("FK of a joint target: {e}")))?;
                if let Some(why) = self.tcp_rejection(&tcp, &current_tcp) {
                    return self.reject(cycle, why);
                }
                (q.clone(), None, None)
            }
        };
        let accepted_tcp = match compensated {
            Some(c) => c,
            None => self
                .kin
                .fk(&q)
                .map_err(|e| ExecutionFault::IkFailed(format!("FK of a joint target: {e}")))?,
        };
        let _ = (&desired, &compensated);
        let jump = q
            .iter()
            .zip(&seed)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if jump > self.config.safety.max_joint_jump_rad {
            return self.reject(cycle, Rejection::BranchJump);
        }
        self.check_joint_range(cycle, &q)?;
        // The target's own velocity, from the previous cycle's target, so a streamed path is
        // followed without stopping at each sample.
        let qd = match &cycle.last_joint_target {
            Some((t, prev)) if now.secs_since(*t) > 0.0 && now.secs_since(*t) <= 1.5 * dt => {
                let h = now.secs_since(*t);
                q.iter().zip(prev).map(|(a, b)| (a - b) / h).collect()
            }
            _ => vec![0.0; q.len()],
        };
        cycle
            .smoother
            .set_moving_target(&q, &qd, Some(self.config.lookahead_s))
            .map_err(|e| ExecutionFault::LimitWouldBeCrossed(e.to_string()))?;
        cycle.last_accepted = Some((accepted_tcp, q.clone()));
        cycle.last_joint_target = Some((now, q));
        cycle.consecutive_rejections = 0;
        if !self.config.record_trace {
            cycle.desired_tcp = desired;
            cycle.compensated_tcp = compensated;
        }
        cycle.desired_width = Some(b.gripper_width_m);
        Ok(())
    }

    fn compensation_width(&self, cycle: &Cycle, commanded_m: f64) -> f64 {
        match self.config.compensation_width {
            CompensationWidth::Measured => cycle
                .measured_width
                .as_ref()
                .map(|m| m.value)
                .unwrap_or(commanded_m),
            CompensationWidth::Commanded => commanded_m,
        }
    }

    /// Reads the gripper and sends it a new width, no faster than it accepts commands.
    async fn gripper_io<G: Gripper>(
        &mut self,
        cycle: &mut Cycle,
        gripper: &mut G,
        now: Timestamp,
    ) -> std::result::Result<(), ExecutionFault> {
        if cycle
            .last_gripper_io
            .is_some_and(|t| now.saturating_since(t) < cycle.gripper_period)
        {
            return Ok(());
        }
        cycle.last_gripper_io = Some(now);
        if self.config.compensation_width == CompensationWidth::Measured {
            cycle.measured_width = Some(gripper.width().await.map_err(gripper_fault("width"))?);
        }
        if let Some(w) = cycle.desired_width {
            let w = w.clamp(0.0, cycle.max_width_m);
            let changed = cycle
                .last_width_cmd
                .is_none_or(|last| (last - w).abs() > self.config.gripper_deadband_m);
            if changed {
                gripper
                    .command(GripperCommand::width(w))
                    .await
                    .map_err(gripper_fault("command"))?;
                cycle.last_width_cmd = Some(w);
                self.report.gripper_commands += 1;
            }
        }
        Ok(())
    }
}
