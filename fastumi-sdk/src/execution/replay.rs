//! Replaying a converted demonstration on the simulated arm, with the figures that say how
//! well it went: TCP tracking error, peak joint rates against the limits, compute time.

use std::time::Duration;

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::Serialize;

use super::config::{ExecutionConfig, OrientationCone};
use super::executor::{ExecutionReport, Executor, Percentiles, TcpKinematics};
use super::limits::RateMonitor;
use super::policy::ReplayPolicy;
use crate::clock::{SimClock, sim_runtime};
use crate::device::{ArmModel, GripperProfile};
use crate::error::{Error, Result};
use crate::geometry::Pose;
use crate::sim::{Scenario, ScenarioConfig, SimArm, SimArmConfig, SimCamera, SimGripper};

/// A demonstration in the robot's base frame: TCP poses and gripper widths at a fixed rate.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoEpisode {
    /// Time between samples (s).
    pub dt_s: f64,
    /// TCP poses in the base frame.
    pub tcp: Vec<Pose>,
    /// Gripper openings (m).
    pub widths_m: Vec<f64>,
}

/// The rotation from the tracker's world axes (T265: +X right, +Y up, +Z back) to a robot
/// base (x forward, y left, z up).
pub fn base_from_tracker_world() -> UnitQuaternion<f64> {
    // Columns: the base-frame coordinates of the tracker world's X, Y, Z axes.
    let m = Matrix3::new(0.0, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// The rotation from the TCP frame (z along the approach direction, i.e. the device's
/// forward -Z) to the tracker body frame.
pub fn tracker_body_from_tcp() -> UnitQuaternion<f64> {
    // TCP x = -body Y, TCP y = -body X, TCP z = -body Z (right-handed).
    let m = Matrix3::new(0.0, -1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

impl DemoEpisode {
    /// A demonstration generated from the simulated scenario, standing in for a converted
    /// episode: `seconds` of the scripted pick-and-place at `rate_hz`, its tracker poses
    /// re-expressed in the robot base frame with the first pose placed at `start_tcp`.
    /// Frames: `base_T_tcp(t) = start_tcp * tcp_T_body * world_T_body(0)^-1 * world_T_body(t) * body_T_tcp`.
    pub fn from_scenario(
        scenario: &ScenarioConfig,
        seconds: f64,
        rate_hz: f64,
        start_tcp: Pose,
    ) -> Result<Self> {
        if !(seconds.is_finite() && seconds > 0.0 && rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(Error::config(
                "demo episode",
                format!("seconds {seconds} and rate {rate_hz} Hz must be > 0"),
            ));
        }
        let s = Scenario::new(scenario.clone());
        let body_tcp = Pose::from_parts(Vector3::zeros().into(), tracker_body_from_tcp());
        let first = s.pose_at(0.0);
        let n = (seconds * rate_hz).floor() as usize + 1;
        let mut tcp = Vec::with_capacity(n);
        let mut widths_m = Vec::with_capacity(n);
        for k in 0..n {
            let t = k as f64 / rate_hz;
            let rel = body_tcp.inverse() * first.inverse() * s.pose_at(t) * body_tcp;
            tcp.push(start_tcp * rel);
            widths_m.push(s.gripper_width_at(t));
        }
        Ok(DemoEpisode {
            dt_s: 1.0 / rate_hz,
            tcp,
            widths_m,
        })
    }

    /// Length (s).
    pub fn duration_s(&self) -> f64 {
        self.tcp.len().saturating_sub(1) as f64 * self.dt_s
    }

    /// A cone around the demonstrated tool directions (every `stride`-th sample).
    pub fn orientation_cone(&self, half_angle_rad: f64, stride: usize) -> OrientationCone {
        let directions = self
            .tcp
            .iter()
            .step_by(stride.max(1))
            .map(|p| {
                let z = p.rotation * Vector3::z();
                [z.x, z.y, z.z]
            })
            .collect();
        OrientationCone {
            directions,
            half_angle_rad,
        }
    }
}

/// Peak rate of one joint against its limit.
#[derive(Debug, Clone, Serialize)]
pub struct JointPeaks {
    /// Joint name.
    pub joint: String,
    /// Peak |velocity| (rad/s) and limit.
    pub velocity: [f64; 2],
    /// Peak |acceleration| (rad/s^2) and limit.
    pub acceleration: [f64; 2],
    /// Peak |jerk| (rad/s^3) and limit.
    pub jerk: [f64; 2],
}

/// The start configuration `episode_replay::replay_demo` picked, and why.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StartChoice {
    /// Joints at the demonstration's first (compensated) pose.
    pub joints: Vec<f64>,
    /// Distinct start configurations (IK branches) tried.
    pub candidates: usize,
    /// How many of them carry IK through the whole demonstration.
    pub feasible: usize,
    /// Smallest distance of any joint to its position limit along the demonstration, from
    /// the chosen start (rad).
    pub min_margin_rad: f64,
}

/// The figures of a replay.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    /// Robot model.
    pub robot: String,
    /// Gripper profile.
    pub gripper: String,
    /// Episode length (s).
    pub episode_s: f64,
    /// TCP position error between the (compensated) demonstration and FK of the commanded
    /// joints, per cycle (mm).
    pub tracking_mm: Percentiles,
    /// Median of the same (mm), for convenience.
    pub tracking_mm_median: f64,
    /// TCP orientation error (deg).
    pub tracking_deg: Percentiles,
    /// Largest compensation shift applied (mm).
    pub compensation_mm_max: f64,
    /// Per-joint peaks against limits over every cycle (the approach included).
    pub joints: Vec<JointPeaks>,
    /// Per-joint peaks over the tracking cycles only (after the approach), from finite
    /// differences of the commanded positions: what following the demonstration needed.
    pub tracking_joints: Vec<JointPeaks>,
    /// Time of the largest position error from the first tracked cycle (s).
    pub tracking_max_at_s: f64,
    /// The start configuration, when `episode_replay::replay_demo` chose it.
    pub start: Option<StartChoice>,
    /// The move to the start configuration, when the arm started elsewhere (its cycles are
    /// not in the tracking figures).
    pub approach: Option<ApproachReport>,
    /// The loop's own report.
    pub execution: ExecutionReport,
}

/// The approach: the jerk-limited joint move from where the arm was to the start
/// configuration, before the demonstration starts.
#[derive(Debug, Clone, Serialize)]
pub struct ApproachReport {
    /// Control cycles until the arm settled at the start configuration.
    pub cycles: u64,
    /// Their duration (s).
    pub duration_s: f64,
    /// Largest joint travel (rad).
    pub max_joint_travel_rad: f64,
    /// Distance of the TCP from the demonstration's first (compensated) pose when the
    /// approach began (mm).
    pub start_distance_mm: f64,
    /// The same when the approach ended (mm).
    pub end_distance_mm: f64,
}

/// What [`replay_on_sim`] returns besides the figures: the per-cycle series, for plots.
#[derive(Debug, Clone, Default)]
pub struct ReplaySeries {
    /// Time from the first cycle (s).
    pub t_s: Vec<f64>,
    /// Demonstrated (compensated) TCP position per cycle (m).
    pub demo_xyz: Vec<[f64; 3]>,
    /// FK of the commanded joints per cycle (m).
    pub executed_xyz: Vec<[f64; 3]>,
    /// Position error per cycle (mm).
    pub error_mm: Vec<f64>,
    /// Joint velocity over its limit, per cycle and joint (finite differences).
    pub velocity_ratio: Vec<Vec<f64>>,
    /// Every joint set-point the simulated arm received, as its probe recorded them.
    pub arm_commands: Vec<(crate::clock::Timestamp, Vec<f64>)>,
}

/// Replays `demo` on a simulated arm of `model` with kinematics `kin` (which includes the
/// gripper's flange-to-TCP offset) and a simulated gripper of `profile`, on a simulated
/// clock (faster than real time). The arm starts at the IK solution of the first pose
/// (seeded with `seed`).
pub fn replay_on_sim<K: TcpKinematics + 'static>(
    kin: K,
    model: &ArmModel,
    seed: &[f64],
    profile: &GripperProfile,
    demo: &DemoEpisode,
    config: ExecutionConfig,
) -> Result<(ReplayReport, ReplaySeries)> {
    let start_target = first_target(demo, profile)?;
    let q0 = kin.ik(&start_target, seed)?;
    replay_on_sim_from(kin, model, None, &q0, profile, demo, config)
}

/// The demonstration's first pose, compensated for the gripper's opening there: where the
/// TCP must be when tracking begins.
fn first_target(demo: &DemoEpisode, profile: &GripperProfile) -> Result<Pose> {
    let first = demo
        .tcp
        .first()
        .ok_or_else(|| Error::invalid_data("demo episode", "no poses"))?;
    let first_w = demo
        .widths_m
        .first()
        .copied()
        .unwrap_or(profile.max_width_m);
    Ok(super::compensation::compensate(
        first,
        first_w,
        &profile.compensation,
    ))
}

/// Like [`replay_on_sim`], with the start configuration given: `first_joints` must put the
/// TCP at the demonstration's first (compensated) pose. With `initial_joints`, the
/// simulated arm starts there and the loop first moves it to `first_joints` within the
/// limits (the approach, reported in [`ReplayReport::approach`] and left out of the
/// tracking figures); without, it starts at `first_joints`.
///
/// A fault during the run is not an `Err`: the loop stops the arm, and the figures up to the
/// stop come back with the fault named in `report.execution.fault`. Errors are for a
/// replay that could not start (bad start joints, a simulator that refused its settings).
pub fn replay_on_sim_from<K: TcpKinematics + 'static>(
    kin: K,
    model: &ArmModel,
    initial_joints: Option<&[f64]>,
    first_joints: &[f64],
    profile: &GripperProfile,
    demo: &DemoEpisode,
    mut config: ExecutionConfig,
) -> Result<(ReplayReport, ReplaySeries)> {
    let start_target = first_target(demo, profile)?;
    model.check_positions(first_joints)?;
    let at_first = kin.fk(first_joints)?;
    let off_mm = (at_first.translation.vector - start_target.translation.vector).norm() * 1e3;
    if off_mm > 1.0 {
        return Err(Error::invalid_data(
            "replay start configuration",
            format!("puts the TCP {off_mm:.1} mm from the demonstration's first pose"),
        ));
    }
    let q0 = first_joints.to_vec();
    let initial = match initial_joints {
        Some(q) => {
            model.check_positions(q)?;
            q.to_vec()
        }
        None => q0.clone(),
    };
    let approach_from = initial_joints.map(|q| q.to_vec());
    config.record_trace = true;
    let config_tolerance = config.limit_tolerance;
    let policy = ReplayPolicy::from_tcp_poses(
        &demo.tcp,
        &demo.widths_m,
        demo.dt_s,
        Duration::from_millis(500),
        Duration::from_millis(50),
    )?;
    let rt = sim_runtime().map_err(|e| Error::io("starting", "simulation runtime", e))?;
    let (result, report, exec, arm_commands) = rt.block_on(async {
        let clock = SimClock::auto();
        let arm_cfg = SimArmConfig {
            initial_joints: Some(initial.clone()),
            control_period_s: crate::kinematics::robots::control_period_s(&model.name),
            ..Default::default()
        };
        let mut arm = SimArm::new(model.clone(), arm_cfg, clock.clone())?;
        let probe = arm.probe();
        let mut gripper = SimGripper::new(profile.clone(), clock.clone())?;
        let mut exec = Executor::new(kin, config)?;
        if approach_from.is_some() {
            exec = exec.with_approach(super::action::Target::Joints(q0.clone()));
        }
        let r = exec
            .run(
                &mut arm,
                &mut gripper,
                None::<SimCamera<SimClock>>,
                policy,
                &clock,
            )
            .await;
        let report = exec.last_report().clone();
        Ok::<_, Error>((r, report, exec, probe.commands()))
    })?;
    // A fault during the run (the loop stopped the arm and named it in the report) still
    // gives the figures up to the stop; anything else (the setup failed) is the error.
    if let Err(e) = result {
        if report.fault.is_none() {
            return Err(e);
        }
        tracing::warn!("replay stopped by a fault: {e}");
    }
    let kin = exec.kinematics();
    let mut series = ReplaySeries {
        arm_commands,
        ..Default::default()
    };
    let mut rot_deg = Vec::new();
    let mut comp_mm_max: f64 = 0.0;
    let t0 = report.trace.first().map(|r| r.at).unwrap_or_default();
    let dt = report.period_s;
    let mut prev: Option<&Vec<f64>> = None;
    for rec in &report.trace {
        let (Some(want), Some(desired)) = (rec.compensated_tcp, rec.desired_tcp) else {
            prev = Some(&rec.commanded);
            continue;
        };
        let got = kin.fk(&rec.commanded)?;
        let e = (got.translation.vector - want.translation.vector).norm() * 1e3;
        series.t_s.push(rec.at.secs_since(t0));
        series.demo_xyz.push(want.translation.vector.into());
        series.executed_xyz.push(got.translation.vector.into());
        series.error_mm.push(e);
        rot_deg.push(got.rotation.angle_to(&want.rotation).to_degrees());
        comp_mm_max =
            comp_mm_max.max((want.translation.vector - desired.translation.vector).norm() * 1e3);
        series.velocity_ratio.push(match prev {
            Some(p) => rec
                .commanded
                .iter()
                .zip(p)
                .zip(&model.limits)
                .map(|((a, b), l)| (a - b).abs() / dt / l.velocity)
                .collect(),
            None => vec![0.0; model.dof()],
        });
        prev = Some(&rec.commanded);
    }
    let tracking_mm = Percentiles::of(&series.error_mm);
    let tracking_max_at_s = series
        .error_mm
        .iter()
        .zip(&series.t_s)
        .max_by(|a, b| a.0.total_cmp(b.0))
        .map(|(_, t)| *t)
        .unwrap_or(0.0);
    let approach = match &approach_from {
        Some(from) => {
            let settled = report.trace.iter().position(|r| {
                r.commanded
                    .iter()
                    .zip(&q0)
                    .all(|(a, b)| (a - b).abs() < 1e-6)
            });
            let end = settled.unwrap_or(report.trace.len().saturating_sub(1));
            let distance = |q: &[f64]| -> Result<f64> {
                Ok((kin.fk(q)?.translation.vector - start_target.translation.vector).norm() * 1e3)
            };
            let end_q = report
                .trace
                .get(end)
                .map(|r| r.commanded.clone())
                .unwrap_or_else(|| from.clone());
            Some(ApproachReport {
                cycles: end as u64 + 1,
                duration_s: (end as f64 + 1.0) * report.period_s,
                max_joint_travel_rad: from
                    .iter()
                    .zip(&q0)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max),
                start_distance_mm: distance(from)?,
                end_distance_mm: distance(&end_q)?,
            })
        }
        None => None,
    };
    let tracking_from = match &approach {
        Some(a) => a.cycles as usize,
        None => 0,
    };
    // The loop's own limit monitor, run again over the tracking cycles alone: every command
    // already passed it in the loop, so a refusal here would be a bug worth surfacing.
    let mut monitor = RateMonitor::new(&model.limits, report.period_s, config_tolerance);
    for rec in report.trace.iter().skip(tracking_from) {
        monitor.check(&rec.commanded)?;
    }
    let peaks_of = |peaks: &[[f64; 3]]| -> Vec<JointPeaks> {
        model
            .joint_names
            .iter()
            .zip(&model.limits)
            .zip(peaks)
            .map(|((name, l), p)| JointPeaks {
                joint: name.clone(),
                velocity: [p[0], l.velocity],
                acceleration: [p[1], l.acceleration],
                jerk: [p[2], l.jerk],
            })
            .collect()
    };
    let tracking_joints = peaks_of(monitor.peaks());
    let joints = peaks_of(&report.peak_rates);
    let mut execution = report;
    execution.trace.clear();
    Ok((
        ReplayReport {
            robot: model.name.clone(),
            gripper: profile.name.clone(),
            episode_s: demo.duration_s(),
            tracking_mm_median: tracking_mm.p50,
            tracking_mm,
            tracking_deg: Percentiles::of(&rot_deg),
            compensation_mm_max: comp_mm_max,
            joints,
            tracking_joints,
            tracking_max_at_s,
            start: None,
            approach,
            execution,
        },
        series,
    ))
}
