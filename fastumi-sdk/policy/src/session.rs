//! Running a learned policy on an arm: the library call behind `fastumi run` and the policy
//! stage of `fastumi demo`.
//!
//! [`run_policy`] hands the policy to the SDK's execution loop (temporal ensembling,
//! compensation, safety checks, IK, jerk-limited trajectory generation, rate monitor),
//! bounded by a duration and a stop signal ([`Bounded`]), and reports like
//! `fastumi replay`: tracking of the policy's (compensated) targets, peak joint rates
//! against the limits, refusals, faults, and the policy's own latency. [`run_on_sim`] does
//! it with the simulated arm, gripper and (when the policy looks at images) camera.

use std::sync::Arc;
use std::time::Duration;

use async_trait::async_trait;
use fastumi_sdk::clock::{Clock, Timestamp};
use fastumi_sdk::device::{Arm, ArmModel, Camera, Gripper, GripperProfile};
use fastumi_sdk::execution::{
    ExecutionConfig, ExecutionFault, ExecutionReport, Executor, LoopKinematics, Observation,
    Percentiles, Policy, PolicyOutput, ReplaySeries, TcpKinematics,
};
use fastumi_sdk::geometry::Pose;
use fastumi_sdk::kinematics::{IkOptions, Kinematics};
use fastumi_sdk::sim::{
    Scenario, ScenarioConfig, SimArm, SimArmConfig, SimCamera, SimCameraConfig, SimGripper,
};
use nalgebra::{Translation3, UnitQuaternion};
use serde::Serialize;
use tokio::sync::watch;

use crate::error::Result;
use crate::stats::PolicyStats;

/// A policy that says it is finished once `duration` (rig clock, from its first
/// observation) has passed or the stop signal is raised; a pending inference is abandoned
/// when the signal comes. The loop then executes what it already has and brings the arm
/// to rest.
pub struct Bounded<P> {
    inner: P,
    duration: Option<Duration>,
    start: Option<Timestamp>,
    stop: watch::Receiver<bool>,
}

impl<P> Bounded<P> {
    /// `inner`, for at most `duration`, until `stop` turns true.
    pub fn new(inner: P, duration: Option<Duration>, stop: watch::Receiver<bool>) -> Self {
        Bounded {
            inner,
            duration,
            start: None,
            stop,
        }
    }
}

#[async_trait]
impl<P: Policy> Policy for Bounded<P> {
    async fn infer(&mut self, obs: &Observation) -> fastumi_sdk::Result<PolicyOutput> {
        let start = *self.start.get_or_insert(obs.time());
        let over = self
            .duration
            .is_some_and(|d| obs.time().saturating_since(start) >= d);
        if over || *self.stop.borrow() {
            return Ok(PolicyOutput::Finished);
        }
        let mut stop = self.stop.clone();
        let stopped = async move {
            // A stop signal whose sender is gone can never be raised.
            if stop.wait_for(|s| *s).await.is_err() {
                std::future::pending::<()>().await;
            }
        };
        tokio::select! {
            r = self.inner.infer(obs) => r,
            _ = stopped => Ok(PolicyOutput::Finished),
        }
    }
}

/// What a policy run did.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// Arm model.
    pub robot: String,
    /// Gripper profile.
    pub gripper: String,
    /// What ran (`ws://...` or the model file).
    pub policy: String,
    /// Inferences that produced a chunk.
    pub inferences: usize,
    /// Observations answered "not yet" (no camera frame or gripper reading yet).
    pub not_ready: u64,
    /// Inference latency, observation in to chunk out (ms).
    pub latency_ms: Percentiles,
    /// TCP position error between the policy's (compensated) target and FK of the
    /// commanded joints, per cycle with a TCP target (mm).
    pub tracking_mm: Percentiles,
    /// TCP orientation error, same cycles (deg).
    pub tracking_deg: Percentiles,
    /// The loop's report (chunks, refusals, peaks, compute time, the fault if any).
    pub execution: ExecutionReport,
}

/// Bounds of a run.
#[derive(Debug, Clone)]
pub struct RunBounds {
    /// Stop asking the policy after this long (rig clock); `None`: until it finishes.
    pub duration: Option<Duration>,
    /// Raised to stop (Ctrl-C).
    pub stop: watch::Receiver<bool>,
}

impl RunBounds {
    /// A run of `duration` that nothing else stops.
    pub fn for_duration(duration: Duration) -> Self {
        let (tx, stop) = watch::channel(false);
        // The receiver reads the last value after the sender is gone.
        drop(tx);
        RunBounds {
            duration: Some(duration),
            stop,
        }
    }
}

/// The IK options of the loop: seeded solves only (a restart could jump branches), with the
/// iterations `fastumi replay` uses so poses near the wrist singularity converge.
pub fn loop_kinematics(kinematics: Kinematics) -> LoopKinematics {
    LoopKinematics {
        kinematics,
        options: IkOptions {
            max_iterations: 60,
            max_restarts: 0,
            ..IkOptions::default()
        },
    }
}

/// The kinematics of `model` to the TCP of `profile`.
pub fn tcp_kinematics(model: &ArmModel, profile: &GripperProfile) -> Result<Kinematics> {
    let flange_to_tcp = Pose::from_parts(
        Translation3::new(0.0, 0.0, profile.flange_to_tcp_m),
        UnitQuaternion::identity(),
    );
    Kinematics::new(model, flange_to_tcp)
}

/// Runs `policy` (whose figures `stats` collects) on the devices through the execution
/// loop. A fault during the run is not an `Err`: the loop stops the arm and the report
/// names the fault (`execution.fault`); errors are for a run that could not start.
#[allow(clippy::too_many_arguments)]
pub async fn run_policy<A, G, C, P, Ck>(
    arm: &mut A,
    gripper: &mut G,
    camera: Option<C>,
    policy: P,
    stats: &PolicyStats,
    label: &str,
    clock: &Ck,
    kin: LoopKinematics,
    mut config: ExecutionConfig,
    bounds: RunBounds,
) -> Result<(RunReport, ReplaySeries)>
where
    A: Arm,
    G: Gripper,
    C: Camera + 'static,
    P: Policy + 'static,
    Ck: Clock,
{
    config.record_trace = true;
    let model = arm.model()?;
    let profile = gripper.profile()?;
    let mut exec = Executor::new(kin, config)?;
    let policy = Bounded::new(policy, bounds.duration, bounds.stop);
    let result = exec.run(arm, gripper, camera, policy, clock).await;
    let report = exec.last_report().clone();
    match result {
        Err(e) if report.fault.is_none() => return Err(e),
        Err(e) => tracing::warn!(
            "policy run stopped by a fault ({}): {e}",
            ExecutionFault::of(&e).map(|f| f.name()).unwrap_or("?")
        ),
        Ok(_) => {}
    }
    let kin = exec.kinematics();
    let mut series = ReplaySeries::default();
    let mut deg = Vec::new();
    let t0 = report.trace.first().map(|r| r.at).unwrap_or_default();
    let mut prev: Option<&Vec<f64>> = None;
    for rec in &report.trace {
        series.arm_commands.push((rec.at, rec.commanded.clone()));
        if let Some(want) = rec.compensated_tcp {
            let got = kin.fk(&rec.commanded)?;
            series.t_s.push(rec.at.secs_since(t0));
            series.demo_xyz.push(want.translation.vector.into());
            series.executed_xyz.push(got.translation.vector.into());
            series
                .error_mm
                .push((got.translation.vector - want.translation.vector).norm() * 1e3);
            deg.push(got.rotation.angle_to(&want.rotation).to_degrees());
            series.velocity_ratio.push(match prev {
                Some(p) => rec
                    .commanded
                    .iter()
                    .zip(p)
                    .zip(&model.limits)
                    .map(|((a, b), l)| (a - b).abs() / report.period_s / l.velocity)
                    .collect(),
                None => vec![0.0; model.dof()],
            });
        }
        prev = Some(&rec.commanded);
    }
    let mut execution = report;
    execution.trace.clear();
    Ok((
        RunReport {
            robot: model.name.clone(),
            gripper: profile.name.clone(),
            policy: label.to_string(),
            inferences: stats.inferences(),
            not_ready: stats.not_ready_count(),
            latency_ms: stats.latency_ms(),
            tracking_mm: Percentiles::of(&series.error_mm),
            tracking_deg: Percentiles::of(&deg),
            execution,
        },
        series,
    ))
}

/// The simulated devices of a run.
#[derive(Debug, Clone)]
pub struct SimDevices {
    /// The arm model.
    pub model: ArmModel,
    /// The gripper.
    pub profile: GripperProfile,
    /// Where the arm starts (joints).
    pub start_joints: Vec<f64>,
    /// The camera, when the policy looks at images.
    pub camera: Option<SimCameraConfig>,
    /// What the simulated camera films.
    pub scenario: ScenarioConfig,
}

/// The joints that put the TCP of `profile` on `model` at FastUMI's published xArm 6 start
/// pose (`fastumi_sdk::convert::public_xarm6_frames`), where runs start by default.
pub fn default_start_joints(model: &ArmModel, profile: &GripperProfile) -> Result<Vec<f64>> {
    let kin = tcp_kinematics(model, profile)?;
    let start = fastumi_sdk::convert::public_xarm6_frames().start_pose;
    let mid: Vec<f64> = model
        .limits
        .iter()
        .map(|l| 0.5 * (l.position_min + l.position_max))
        .collect();
    let sol = kin.ik(&start, &mid, &IkOptions::default()).map_err(|e| {
        fastumi_sdk::Error::NoSolution {
            what: format!("FastUMI's start pose on {}", model.name),
            detail: format!("{e}; give the start joints instead"),
        }
    })?;
    Ok(sol.joints)
}

/// [`run_policy`] on a simulated arm, gripper and (if configured) camera, on `clock`.
pub async fn run_on_sim<P, Ck>(
    devices: &SimDevices,
    policy: P,
    stats: &PolicyStats,
    label: &str,
    clock: Ck,
    config: ExecutionConfig,
    bounds: RunBounds,
) -> Result<(RunReport, ReplaySeries)>
where
    P: Policy + 'static,
    Ck: Clock + Clone + 'static,
{
    let arm_cfg = SimArmConfig {
        initial_joints: Some(devices.start_joints.clone()),
        control_period_s: fastumi_sdk::kinematics::robots::control_period_s(&devices.model.name),
        ..Default::default()
    };
    let mut arm = SimArm::new(devices.model.clone(), arm_cfg, clock.clone())?;
    let mut gripper = SimGripper::new(devices.profile.clone(), clock.clone())?;
    let camera = match &devices.camera {
        Some(c) => Some(SimCamera::new(
            c.clone(),
            Arc::new(Scenario::new(devices.scenario.clone())),
            clock.clone(),
        )?),
        None => None,
    };
    let kin = loop_kinematics(tcp_kinematics(&devices.model, &devices.profile)?);
    run_policy(
        &mut arm,
        &mut gripper,
        camera,
        policy,
        stats,
        label,
        &clock,
        kin,
        config,
        bounds,
    )
    .await
}
