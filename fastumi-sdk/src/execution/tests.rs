//! The loop against the simulated arm and a mocked arm: completion, every command within
//! the limits, and the stop on each fault.

use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use async_trait::async_trait;
use nalgebra::{Translation3, UnitQuaternion, Vector3};

use super::*;
use crate::clock::{Clock, SimClock, Timestamp, sim_runtime};
use crate::device::{
    Arm, ArmModel, DeviceInfo, Gripper, JointLimits, JointState, MockArm, Stamped,
};
use crate::error::{Error, ErrorKind, Result};
use crate::geometry::Pose;
use crate::sim::{
    SimArm, SimArmConfig, SimArmFault, SimCamera, SimGripper, handheld_profile, sim6_model,
};

/// A test arm whose joints are the TCP: `x, y, z` (m) and a rotation vector (rad).
#[derive(Debug, Clone, Default)]
struct CartesianKin {
    /// IK fails for targets with x above this.
    ik_fails_above_x: Option<f64>,
}

impl TcpKinematics for CartesianKin {
    fn dof(&self) -> usize {
        6
    }
    fn fk(&self, q: &[f64]) -> Result<Pose> {
        Ok(Pose::from_parts(
            Translation3::new(q[0], q[1], q[2]),
            UnitQuaternion::from_scaled_axis(Vector3::new(q[3], q[4], q[5])),
        ))
    }
    fn ik(&self, target: &Pose, _seed: &[f64]) -> Result<Vec<f64>> {
        let t = target.translation.vector;
        if self.ik_fails_above_x.is_some_and(|x| t.x > x) {
            return Err(Error::NoSolution {
                what: "test IK".into(),
                detail: format!("x = {} out of reach", t.x),
            });
        }
        let r = target.rotation.scaled_axis();
        Ok(vec![t.x, t.y, t.z, r.x, r.y, r.z])
    }
}

/// The run ended without a fault and without a refused target (the fault or the
/// refusals are shown otherwise).
pub(super) fn assert_ran_clean(r: &ExecutionReport) {
    assert!(r.fault.is_none(), "{:?}", r.fault);
    assert!(r.rejections.is_empty(), "{:?}", r.rejections);
}

fn start_joints() -> Vec<f64> {
    vec![0.3, 0.0, 0.4, 0.0, 0.0, 0.0]
}

fn sim_arm(clock: SimClock) -> SimArm<SimClock> {
    let cfg = SimArmConfig {
        initial_joints: Some(start_joints()),
        ..Default::default()
    };
    SimArm::new(sim6_model(), cfg, clock).unwrap()
}

/// A policy from a closure, optionally slow.
struct ScriptPolicy<F> {
    f: F,
    calls: Arc<AtomicU32>,
    clock: SimClock,
    /// How long call n (0-based) takes.
    delay: fn(u32) -> Duration,
}

#[async_trait]
impl<F> Policy for ScriptPolicy<F>
where
    F: FnMut(&Observation, u32) -> Result<PolicyOutput> + Send,
{
    async fn infer(&mut self, o: &Observation) -> Result<PolicyOutput> {
        let n = self.calls.fetch_add(1, Ordering::SeqCst);
        self.clock.sleep((self.delay)(n)).await;
        (self.f)(o, n)
    }
}

fn no_delay(_: u32) -> Duration {
    Duration::ZERO
}

/// A TCP path: a 0.15 m move along +x and back with the tool pointing down, then finished.
fn tcp_path_policy(
    clock: SimClock,
    delay: fn(u32) -> Duration,
) -> ScriptPolicy<impl FnMut(&Observation, u32) -> Result<PolicyOutput> + Send> {
    let start = Arc::new(std::sync::Mutex::new(None::<Timestamp>));
    ScriptPolicy {
        calls: Arc::new(AtomicU32::new(0)),
        clock,
        delay,
        f: move |o: &Observation, _n| {
            let t0 = *start.lock().unwrap().get_or_insert(o.time());
            let now = o.time().secs_since(t0);
            if now > 3.0 {
                return Ok(PolicyOutput::Finished);
            }
            let actions = (0..10)
                .map(|k| {
                    let t = now + 0.05 * k as f64;
                    let s = (t / 3.0).clamp(0.0, 1.0);
                    let x = 0.3 + 0.15 * (std::f64::consts::PI * s).sin();
                    Action {
                        at: t0 + Duration::from_secs_f64(t),
                        target: Target::AbsoluteTcp(Pose::from_parts(
                            Translation3::new(x, 0.0, 0.4),
                            UnitQuaternion::identity(),
                        )),
                        gripper_width_m: 0.088 * (1.0 - s),
                    }
                })
                .collect();
            Ok(PolicyOutput::Chunk(ActionChunk {
                observed_at: o.time(),
                reference: None,
                actions,
            }))
        },
    }
}

/// Independent check of a command log against the model: positions, and finite-difference
/// velocity, acceleration and jerk between consecutive commands one period apart.
fn assert_within_limits(model: &ArmModel, start: &[f64], log: &[(Timestamp, Vec<f64>)], dt: f64) {
    assert!(!log.is_empty());
    let mut hist: Vec<Vec<f64>> = vec![start.to_vec()];
    for (n, (_, q)) in log.iter().enumerate() {
        hist.push(q.clone());
        let m = hist.len();
        for (i, l) in model.limits.iter().enumerate() {
            assert!(
                q[i] >= l.position_min && q[i] <= l.position_max,
                "command {n} joint {i} position {}",
                q[i]
            );
            let slack = 1.0 + 1e-6;
            let v = (hist[m - 1][i] - hist[m - 2][i]) / dt;
            assert!(
                v.abs() <= l.velocity * slack + 1e-9,
                "command {n} joint {i} v {v}"
            );
            if m >= 3 {
                let a = (hist[m - 1][i] - 2.0 * hist[m - 2][i] + hist[m - 3][i]) / dt / dt;
                assert!(
                    a.abs() <= l.acceleration * slack + 1e-9,
                    "command {n} joint {i} a {a}"
                );
            }
            if m >= 4 {
                let j = (hist[m - 1][i] - 3.0 * hist[m - 2][i] + 3.0 * hist[m - 3][i]
                    - hist[m - 4][i])
                    / dt
                    / dt
                    / dt;
                assert!(
                    j.abs() <= l.jerk * slack + 1e-6,
                    "command {n} joint {i} j {j}"
                );
            }
        }
    }
}

fn config() -> ExecutionConfig {
    ExecutionConfig {
        record_trace: true,
        ..Default::default()
    }
}

struct Outcome {
    result: Result<ExecutionReport>,
    report: ExecutionReport,
    log: Vec<(Timestamp, Vec<f64>)>,
    stops: usize,
    enabled_after: bool,
    gripper_commands: Vec<(Timestamp, f64)>,
}

fn run_sim<P: Policy + 'static>(
    kin: CartesianKin,
    cfg: ExecutionConfig,
    make_policy: impl FnOnce(SimClock) -> P,
    during: impl FnOnce(SimClock, crate::sim::SimArmProbe) + Send + 'static,
) -> Outcome {
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        let clock = SimClock::auto();
        let mut arm = sim_arm(clock.clone());
        let probe = arm.probe();
        let mut gripper = SimGripper::new(handheld_profile(), clock.clone()).unwrap();
        let gprobe = gripper.probe();
        during(clock.clone(), probe.clone());
        let mut exec = Executor::new(kin, cfg).unwrap();
        let policy = make_policy(clock.clone());
        let result = exec
            .run(
                &mut arm,
                &mut gripper,
                None::<SimCamera<SimClock>>,
                policy,
                &clock,
            )
            .await;
        Outcome {
            result,
            report: exec.last_report().clone(),
            log: probe.commands(),
            stops: probe.stops(),
            enabled_after: probe.is_enabled(),
            gripper_commands: gprobe.commands(),
        }
    })
}

#[test]
fn a_tcp_path_runs_to_completion_within_every_limit() {
    let o = run_sim(
        CartesianKin::default(),
        config(),
        |c| tcp_path_policy(c, no_delay),
        |_, _| {},
    );
    let report = o.result.unwrap();
    assert!(report.fault.is_none());
    assert!(report.chunks >= 20, "{}", report.chunks);
    assert_eq!(o.stops, 0);
    assert!(!o.enabled_after, "disabled at the end");
    assert_within_limits(&sim6_model(), &start_joints(), &o.log, 0.004);
    // It went out to x = 0.45 and came back.
    let max_x = o.log.iter().map(|(_, q)| q[0]).fold(f64::MIN, f64::max);
    assert!((max_x - 0.45).abs() < 0.005, "{max_x}");
    let last = &o.log.last().unwrap().1;
    assert!((last[0] - 0.3).abs() < 1e-3, "{last:?}");
    // The gripper closed following the actions, no faster than its command rate.
    assert!(o.gripper_commands.len() > 10);
    let min_gap = o
        .gripper_commands
        .windows(2)
        .map(|w| w[1].0.secs_since(w[0].0))
        .fold(f64::MAX, f64::min);
    assert!(
        min_gap >= 1.0 / handheld_profile().max_command_rate_hz - 1e-9,
        "{min_gap}"
    );
    assert!(report.compute_us.p50 > 0.0);
    assert_eq!(report.trace.len() as u64, report.cycles);
}

#[test]
fn a_slow_policy_does_not_hold_up_the_cycle() {
    // Every inference takes 150 ms: the loop keeps executing the current chunk meanwhile.
    fn slow(_: u32) -> Duration {
        Duration::from_millis(150)
    }
    let o = run_sim(
        CartesianKin::default(),
        config(),
        |c| tcp_path_policy(c, slow),
        |_, _| {},
    );
    let report = o.result.unwrap();
    assert_eq!(report.late_cycles, 0);
    // Each answer is 150 ms late, so the first three 50 ms actions of each chunk are skipped.
    assert!(
        report.actions_skipped >= 3 * (report.chunks - 1),
        "{report:?}"
    );
    assert_within_limits(&sim6_model(), &start_joints(), &o.log, 0.004);
}

/// A feedback law like `fastumi demo`'s policy: each chunk (10 actions, 0.1 s apart, from
/// the observation's time) moves the TCP 15 % further from the observed pose toward a goal
/// 10 cm along +x per action; finished after 4 s.
fn feedback_policy(
    clock: SimClock,
    delay: fn(u32) -> Duration,
) -> ScriptPolicy<impl FnMut(&Observation, u32) -> Result<PolicyOutput> + Send> {
    let start = Arc::new(std::sync::Mutex::new(None::<Timestamp>));
    ScriptPolicy {
        calls: Arc::new(AtomicU32::new(0)),
        clock,
        delay,
        f: move |o: &Observation, _n| {
            let t0 = *start.lock().unwrap().get_or_insert(o.time());
            if o.time().secs_since(t0) > 4.0 {
                return Ok(PolicyOutput::Finished);
            }
            let here = o.tcp.value.translation.vector;
            let goal = Vector3::new(0.4, 0.0, 0.4);
            let actions = (0..10)
                .map(|k| {
                    let c = 1.0 - 0.85f64.powi(k + 1);
                    let p = here + (goal - here) * c;
                    Action {
                        at: o.time() + Duration::from_secs_f64(0.1 * k as f64),
                        target: Target::AbsoluteTcp(Pose::from_parts(
                            p.into(),
                            UnitQuaternion::identity(),
                        )),
                        gripper_width_m: 0.05,
                    }
                })
                .collect();
            Ok(PolicyOutput::Chunk(ActionChunk {
                observed_at: o.time(),
                reference: None,
                actions,
            }))
        },
    }
}

#[test]
fn late_chunks_are_blended_in_not_jumped_to() {
    // Each answer takes 450 ms (an ACT-sized model on 2 cores): the action due when it
    // arrives is 6 cm past the observed pose, beyond the 5 cm step check. The loop blends
    // from the target it follows into the chunk instead of refusing it.
    fn slow(_: u32) -> Duration {
        Duration::from_millis(450)
    }
    let o = run_sim(
        CartesianKin::default(),
        config(),
        |c| feedback_policy(c, slow),
        |_, _| {},
    );
    let report = o.result.unwrap();
    assert_ran_clean(&report);
    assert!(report.chunk_entries >= 1, "{report:?}");
    assert!(report.actions_skipped >= 4 * report.chunks, "{report:?}");
    assert_within_limits(&sim6_model(), &start_joints(), &o.log, 0.004);
    // It got to the goal.
    let last = &o.log.last().unwrap().1;
    assert!((last[0] - 0.4).abs() < 0.005, "{last:?}");
}

#[test]
fn without_the_blend_a_late_chunk_is_a_refused_step() {
    // The same run with blending disabled (every gap beyond the blended range): the
    // step check refuses the jump, which is what the blend exists to avoid.
    fn slow(_: u32) -> Duration {
        Duration::from_millis(450)
    }
    let mut cfg = config();
    cfg.chunk_entry.max_gap_m = 0.0;
    let o = run_sim(
        CartesianKin::default(),
        cfg,
        |c| feedback_policy(c, slow),
        |_, _| {},
    );
    assert!(
        o.report.rejections.contains_key("TCP step too large"),
        "{:?}",
        o.report
    );
    assert!(o.report.fault.is_some());
}

#[test]
fn relative_targets_compose_onto_the_observed_pose() {
    let o = run_sim(
        CartesianKin::default(),
        config(),
        |clock| ScriptPolicy {
            calls: Arc::new(AtomicU32::new(0)),
            clock,
            delay: no_delay,
            f: |o: &Observation, n| {
                if n > 0 {
                    return Ok(PolicyOutput::Finished);
                }
                // Turn the tool 0.1 rad about z and move 3 cm along the *reference's* x.
                let rel = Pose::from_parts(
                    Translation3::new(0.03, 0.0, 0.0),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1),
                );
                let actions = (1..=20)
                    .map(|k| Action {
                        at: o.time() + Duration::from_millis(50 * k),
                        target: Target::RelativeTcp(rel),
                        gripper_width_m: 0.05,
                    })
                    .collect();
                Ok(PolicyOutput::Chunk(ActionChunk {
                    observed_at: o.time(),
                    reference: Some(Pose::from_parts(
                        Translation3::new(0.3, 0.0, 0.4),
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.2),
                    )),
                    actions,
                }))
            },
        },
        |_, _| {},
    );
    o.result.unwrap();
    let last = &o.log.last().unwrap().1;
    // The offset is along the reference's x, which is turned 0.2 rad from the world's.
    let (want_x, want_y) = (0.3 + 0.03 * 0.2f64.cos(), 0.03 * 0.2f64.sin());
    assert!(
        (last[0] - want_x).abs() < 1e-6 && (last[1] - want_y).abs() < 1e-6,
        "{last:?}"
    );
    let r = UnitQuaternion::from_scaled_axis(Vector3::new(last[3], last[4], last[5]));
    assert!((r.angle() - 0.3).abs() < 1e-6);
}

fn fault_of(o: &Outcome) -> ExecutionFault {
    let e = o.result.as_ref().unwrap_err();
    ExecutionFault::of(e)
        .unwrap_or_else(|| panic!("not an execution fault: {e}"))
        .clone()
}

/// After a fault while moving: braked within the limits, then `stop`, then disabled.
fn assert_braked(o: &Outcome) {
    assert_within_limits(&sim6_model(), &start_joints(), &o.log, 0.004);
    let n = o.log.len();
    assert!(n >= 2);
    let (a, b) = (&o.log[n - 2].1, &o.log[n - 1].1);
    let v = a
        .iter()
        .zip(b)
        .map(|(x, y)| ((y - x) / 0.004).abs())
        .fold(0.0, f64::max);
    assert!(v < 1e-6, "at rest at the end, v = {v}");
    assert_eq!(o.stops, 1);
    assert!(!o.enabled_after);
}

#[test]
fn a_stalled_policy_stops_the_arm_within_its_limits() {
    // The third inference never comes back in time.
    fn stall(n: u32) -> Duration {
        if n == 5 {
            Duration::from_secs(30)
        } else {
            Duration::ZERO
        }
    }
    let o = run_sim(
        CartesianKin::default(),
        config(),
        |c| tcp_path_policy(c, stall),
        |_, _| {},
    );
    let f = fault_of(&o);
    assert!(matches!(f, ExecutionFault::PolicyStalled { .. }), "{f}");
    assert_eq!(o.result.as_ref().unwrap_err().kind(), ErrorKind::Timeout);
    assert_braked(&o);
    assert!(o.report.fault.as_deref().unwrap_or("").contains("stalled"));
}

#[test]
fn an_arm_that_stops_answering_is_a_fault_naming_the_arm() {
    let o = run_sim(
        CartesianKin::default(),
        config(),
        |c| tcp_path_policy(c, no_delay),
        |clock, probe| {
            tokio::spawn(async move {
                clock.sleep(Duration::from_millis(700)).await;
                probe.inject(Some(SimArmFault::Disconnect));
            });
        },
    );
    let f = fault_of(&o);
    assert!(
        matches!(
            f,
            ExecutionFault::Arm {
                kind: ErrorKind::Connection,
                ..
            }
        ),
        "{f}"
    );
    assert_eq!(o.stops, 1);
    // No command after the link died.
    let last_t = o.log.last().unwrap().0;
    assert!(last_t <= Timestamp::from_secs_f64(0.701), "{last_t}");
}

#[test]
fn ik_failure_stops_the_arm() {
    let kin = CartesianKin {
        ik_fails_above_x: Some(0.4),
    };
    let o = run_sim(kin, config(), |c| tcp_path_policy(c, no_delay), |_, _| {});
    let f = fault_of(&o);
    assert!(matches!(f, ExecutionFault::IkFailed(_)), "{f}");
    assert_eq!(o.result.as_ref().unwrap_err().kind(), ErrorKind::NoSolution);
    assert_braked(&o);
    assert!(o.log.iter().all(|(_, q)| q[0] < 0.4 + 0.02));
}

#[test]
fn a_target_beyond_a_joint_limit_stops_the_arm() {
    // sim6 joint 3 is limited to +-3.1416: a TCP z of 3.5 is beyond it. Keep the step check
    // out of the way so the limit check is what fires.
    let mut cfg = config();
    cfg.safety.max_tcp_step_m = 100.0;
    cfg.safety.workspace_max_m = [10.0; 3];
    cfg.safety.max_joint_jump_rad = 100.0;
    let o = run_sim(
        CartesianKin::default(),
        cfg,
        |clock| ScriptPolicy {
            calls: Arc::new(AtomicU32::new(0)),
            clock,
            delay: no_delay,
            f: |o: &Observation, _| {
                Ok(PolicyOutput::Chunk(ActionChunk {
                    observed_at: o.time(),
                    reference: None,
                    actions: (1..=50)
                        .map(|k| Action {
                            at: o.time() + Duration::from_millis(20 * k),
                            target: Target::Joints(vec![0.3, 0.0, 3.5, 0.0, 0.0, 0.0]),
                            gripper_width_m: 0.05,
                        })
                        .collect(),
                }))
            },
        },
        |_, _| {},
    );
    let f = fault_of(&o);
    assert!(
        matches!(&f, ExecutionFault::LimitWouldBeCrossed(m) if m.contains("joint 3")),
        "{f}"
    );
    assert_eq!(o.stops, 1);
}

/// A chunk that holds one target from 20 ms to 1 s after the observation.
fn hold_policy(
    clock: SimClock,
    target: Target,
) -> ScriptPolicy<impl FnMut(&Observation, u32) -> Result<PolicyOutput> + Send> {
    ScriptPolicy {
        calls: Arc::new(AtomicU32::new(0)),
        clock,
        delay: no_delay,
        f: move |o: &Observation, _| {
            Ok(PolicyOutput::Chunk(ActionChunk {
                observed_at: o.time(),
                reference: None,
                actions: (1..=50)
                    .map(|k| Action {
                        at: o.time() + Duration::from_millis(20 * k),
                        target: target.clone(),
                        gripper_width_m: 0.05,
                    })
                    .collect(),
            }))
        },
    }
}

#[test]
fn each_safety_check_refuses_its_targets_and_too_many_stop_the_arm() {
    let pose = |x: f64, y: f64, z: f64, r: UnitQuaternion<f64>| {
        Pose::from_parts(Translation3::new(x, y, z), r)
    };
    let down = UnitQuaternion::identity();
    let inverted = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let cases: Vec<(Rejection, ExecutionConfig, Target)> = vec![
        (
            Rejection::Workspace,
            config(),
            Target::AbsoluteTcp(pose(0.3, 0.0, 1.5, down)),
        ),
        (
            Rejection::TcpStep,
            config(),
            Target::AbsoluteTcp(pose(0.5, 0.0, 0.4, down)),
        ),
        (
            Rejection::OrientationCone,
            {
                let mut c = config();
                c.safety.orientation_cone = Some(OrientationCone {
                    directions: vec![[0.0, 0.0, 1.0]],
                    half_angle_rad: 0.5,
                });
                c.safety.max_tcp_rotation_step_rad = 10.0;
                c
            },
            Target::AbsoluteTcp(pose(0.3, 0.0, 0.4, inverted)),
        ),
        (
            Rejection::BranchJump,
            {
                let mut c = config();
                c.safety.max_tcp_rotation_step_rad = 10.0;
                c
            },
            // The same tool axis reached with a wrist turned 2 rad: a different branch.
            Target::Joints(vec![0.3, 0.0, 0.4, 0.0, 0.0, 2.0]),
        ),
    ];
    for (why, cfg, target) in cases {
        let o = run_sim(
            CartesianKin::default(),
            cfg,
            |c| hold_policy(c, target.clone()),
            |_, _| {},
        );
        let f = fault_of(&o);
        assert!(
            matches!(f, ExecutionFault::TooManyRejections { reason, .. } if reason == why),
            "{why:?}: {f}"
        );
        assert_eq!(
            o.report.rejections.get(why.name()).copied(),
            Some(26),
            "{why:?}"
        );
        // Nothing was executed: the arm held its start pose.
        assert!(
            o.log.iter().all(|(_, q)| q == &start_joints()),
            "{why:?} moved the arm"
        );
        assert_eq!(o.stops, 1);
    }
}

/// Wraps the simulated arm and stalls one `servo_joints` call, as a preempted host would.
struct StallingArm {
    inner: SimArm<SimClock>,
    clock: SimClock,
    calls: u32,
    stall_at: u32,
}

#[async_trait]
impl Arm for StallingArm {
    fn info(&self) -> Result<DeviceInfo> {
        self.inner.info()
    }
    fn model(&self) -> Result<ArmModel> {
        self.inner.model()
    }
    fn control_period(&self) -> Result<Duration> {
        self.inner.control_period()
    }
    async fn connect(&mut self) -> Result<()> {
        self.inner.connect().await
    }
    async fn enable(&mut self) -> Result<()> {
        self.inner.enable().await
    }
    async fn disable(&mut self) -> Result<()> {
        self.inner.disable().await
    }
    async fn disconnect(&mut self) -> Result<()> {
        self.inner.disconnect().await
    }
    async fn joint_state(&mut self) -> Result<Stamped<JointState>> {
        self.inner.joint_state().await
    }
    async fn servo_joints(&mut self, q: &[f64]) -> Result<()> {
        self.calls += 1;
        if self.calls == self.stall_at {
            self.clock.sleep(Duration::from_millis(30)).await;
        }
        self.inner.servo_joints(q).await
    }
    async fn stop(&mut self) -> Result<()> {
        self.inner.stop().await
    }
}

#[test]
fn a_missed_deadline_beyond_the_tolerance_stops_the_arm() {
    let rt = sim_runtime().unwrap();
    let (result, stops, log) = rt.block_on(async {
        let clock = SimClock::auto();
        let inner = sim_arm(clock.clone());
        let probe = inner.probe();
        let mut arm = StallingArm {
            inner,
            clock: clock.clone(),
            calls: 0,
            stall_at: 100,
        };
        let mut gripper = SimGripper::new(handheld_profile(), clock.clone()).unwrap();
        let mut exec = Executor::new(CartesianKin::default(), config()).unwrap();
        let r = exec
            .run(
                &mut arm,
                &mut gripper,
                None::<SimCamera<SimClock>>,
                tcp_path_policy(clock.clone(), no_delay),
                &clock,
            )
            .await;
        (r, probe.stops(), probe.commands())
    });
    let e = result.unwrap_err();
    let f = ExecutionFault::of(&e).unwrap();
    assert!(
        matches!(f, ExecutionFault::DeadlineMissed { late_s, .. } if *late_s > 0.02),
        "{f}"
    );
    assert_eq!(stops, 1);
    assert_within_limits(&sim6_model(), &start_joints(), &log, 0.004);
}

#[test]
fn a_policy_error_or_malformed_chunk_is_a_policy_fault() {
    let o = run_sim(
        CartesianKin::default(),
        config(),
        |clock| ScriptPolicy {
            calls: Arc::new(AtomicU32::new(0)),
            clock,
            delay: no_delay,
            f: |o: &Observation, _| {
                Ok(PolicyOutput::Chunk(ActionChunk {
                    observed_at: o.time(),
                    reference: None,
                    actions: vec![Action {
                        at: o.time(),
                        target: Target::Joints(vec![0.0; 5]),
                        gripper_width_m: 0.0,
                    }],
                }))
            },
        },
        |_, _| {},
    );
    let f = fault_of(&o);
    assert!(
        matches!(&f, ExecutionFault::PolicyFailed(m) if m.contains("wrong size")),
        "{f}"
    );
}

fn mock_model() -> ArmModel {
    let mut m = sim6_model();
    m.limits = vec![
        JointLimits {
            position_min: -3.0,
            position_max: 3.0,
            velocity: 3.0,
            acceleration: 10.0,
            jerk: 100.0,
        };
        6
    ];
    m
}

fn mock_arm(
    seq: &mut mockall::Sequence,
    fail_servo_after: Option<u32>,
    clock: SimClock,
) -> MockArm {
    let mut arm = MockArm::new();
    arm.expect_model().returning(|| Ok(mock_model()));
    arm.expect_control_period()
        .returning(|| Ok(Duration::from_millis(4)));
    arm.expect_connect()
        .times(1)
        .in_sequence(seq)
        .returning(|| Ok(()));
    arm.expect_enable()
        .times(1)
        .in_sequence(seq)
        .returning(|| Ok(()));
    arm.expect_joint_state().returning(move || {
        Ok(Stamped::new(
            clock.now(),
            JointState {
                positions: start_joints(),
                velocities: None,
            },
        ))
    });
    let count = Arc::new(AtomicU32::new(0));
    arm.expect_servo_joints().returning(move |_| {
        let n = count.fetch_add(1, Ordering::SeqCst);
        match fail_servo_after {
            Some(k) if n >= k => Err(Error::Connection {
                device: "mock arm".into(),
                reason: "no answer".into(),
            }),
            _ => Ok(()),
        }
    });
    arm
}

#[test]
fn mocked_arm_sees_the_lifecycle_in_order() {
    let rt = sim_runtime().unwrap();
    let mut arm = rt.block_on(async {
        let clock = SimClock::auto();
        let mut seq = mockall::Sequence::new();
        let mut arm = mock_arm(&mut seq, None, clock.clone());
        arm.expect_stop().times(0);
        arm.expect_disable()
            .times(1)
            .in_sequence(&mut seq)
            .returning(|| Ok(()));
        arm.expect_disconnect()
            .times(1)
            .in_sequence(&mut seq)
            .returning(|| Ok(()));
        let mut gripper = SimGripper::new(handheld_profile(), clock.clone()).unwrap();
        let mut exec = Executor::new(CartesianKin::default(), config()).unwrap();
        exec.run(
            &mut arm,
            &mut gripper,
            None::<SimCamera<SimClock>>,
            tcp_path_policy(clock.clone(), no_delay),
            &clock,
        )
        .await
        .unwrap();
        arm
    });
    arm.checkpoint();
}

#[test]
fn mocked_arm_is_stopped_then_disabled_on_a_fault() {
    let rt = sim_runtime().unwrap();
    let (e, mut arm) = rt.block_on(async {
        let clock = SimClock::auto();
        let mut seq = mockall::Sequence::new();
        let mut arm = mock_arm(&mut seq, Some(50), clock.clone());
        arm.expect_stop()
            .times(1)
            .in_sequence(&mut seq)
            .returning(|| Ok(()));
        arm.expect_disable()
            .times(1)
            .in_sequence(&mut seq)
            .returning(|| Ok(()));
        arm.expect_disconnect()
            .times(1)
            .in_sequence(&mut seq)
            .returning(|| Ok(()));
        let mut gripper = SimGripper::new(handheld_profile(), clock.clone()).unwrap();
        let mut exec = Executor::new(CartesianKin::default(), config()).unwrap();
        let e = exec
            .run(
                &mut arm,
                &mut gripper,
                None::<SimCamera<SimClock>>,
                tcp_path_policy(clock.clone(), no_delay),
                &clock,
            )
            .await
            .unwrap_err();
        (e, arm)
    });
    assert!(
        matches!(
            ExecutionFault::of(&e),
            Some(ExecutionFault::Arm {
                op: "servo_joints",
                ..
            })
        ),
        "{e}"
    );
    arm.checkpoint();
}

#[test]
fn a_gripper_that_fails_to_activate_leaves_the_arm_disabled() {
    struct DeadGripper;
    #[async_trait]
    impl Gripper for DeadGripper {
        fn info(&self) -> Result<DeviceInfo> {
            Ok(DeviceInfo::default())
        }
        fn profile(&self) -> Result<crate::device::GripperProfile> {
            Ok(handheld_profile())
        }
        async fn connect(&mut self) -> Result<()> {
            Ok(())
        }
        async fn activate(&mut self) -> Result<()> {
            Err(Error::DeviceFault {
                device: "g".into(),
                code: 5,
                meaning: "activation timeout".into(),
            })
        }
        async fn disconnect(&mut self) -> Result<()> {
            Ok(())
        }
        async fn width(&mut self) -> Result<Stamped<f64>> {
            Ok(Stamped::new(Timestamp::ZERO, 0.0))
        }
        async fn command(&mut self, _: crate::device::GripperCommand) -> Result<()> {
            Ok(())
        }
    }
    let rt = sim_runtime().unwrap();
    let e = rt.block_on(async {
        let clock = SimClock::auto();
        let mut seq = mockall::Sequence::new();
        let mut arm = mock_arm(&mut seq, None, clock.clone());
        arm.expect_disable()
            .times(1)
            .in_sequence(&mut seq)
            .returning(|| Ok(()));
        arm.expect_disconnect()
            .times(1)
            .in_sequence(&mut seq)
            .returning(|| Ok(()));
        let mut exec = Executor::new(CartesianKin::default(), config()).unwrap();
        exec.run(
            &mut arm,
            &mut DeadGripper,
            None::<SimCamera<SimClock>>,
            tcp_path_policy(clock.clone(), no_delay),
            &clock,
        )
        .await
        .unwrap_err()
    });
    assert!(
        matches!(ExecutionFault::of(&e), Some(ExecutionFault::Gripper { .. })),
        "{e}"
    );
}

#[test]
fn a_replayed_demonstration_tracks_closely_and_every_command_is_within_limits() {
    let start = Pose::from_parts(Translation3::new(0.3, 0.0, 0.4), UnitQuaternion::identity());
    let demo = DemoEpisode::from_scenario(&crate::sim::ScenarioConfig::default(), 6.0, 50.0, start)
        .unwrap();
    let profile = crate::device::GripperProfile::by_name("xarm-gripper").unwrap();
    let mut cfg = ExecutionConfig::default();
    cfg.safety.orientation_cone = Some(demo.orientation_cone(0.3, 10));
    let (report, series) = replay_on_sim(
        CartesianKin::default(),
        &sim6_model(),
        &start_joints(),
        &profile,
        &demo,
        cfg,
    )
    .unwrap();
    assert_ran_clean(&report.execution);
    assert!(series.error_mm.len() > 1000);
    // The compensation moved the target by up to d_close (1 cm for the xArm Gripper)...
    assert!(report.compensation_mm_max > 5.0 && report.compensation_mm_max <= 10.0 + 1e-9);
    // ...and the arm followed the compensated demonstration: median 0.54 mm, peak 5.8 mm
    // when this was written (1.7 and 33 mm while the joints shared one generator without
    // synchronization, which dropped the minimum duration: see docs/execution.md).
    eprintln!("sim6 replay: tracking mm {:?}", report.tracking_mm);
    assert!(report.tracking_mm.p50 < 1.5, "{:?}", report.tracking_mm);
    assert!(report.tracking_mm.max < 15.0, "{:?}", report.tracking_mm);
    for j in &report.joints {
        assert!(j.velocity[0] <= j.velocity[1] * (1.0 + 1e-6), "{j:?}");
        assert!(
            j.acceleration[0] <= j.acceleration[1] * (1.0 + 1e-6),
            "{j:?}"
        );
        assert!(j.jerk[0] <= j.jerk[1] * (1.0 + 1e-6), "{j:?}");
    }
}

#[test]
fn a_replay_stopped_by_a_fault_still_reports_its_figures_and_names_the_fault() {
    let start = Pose::from_parts(Translation3::new(0.3, 0.0, 0.4), UnitQuaternion::identity());
    let demo = DemoEpisode::from_scenario(&crate::sim::ScenarioConfig::default(), 4.0, 50.0, start)
        .unwrap();
    let profile = crate::device::GripperProfile::by_name("xarm-gripper").unwrap();
    let mut cfg = ExecutionConfig::default();
    cfg.safety.orientation_cone = Some(demo.orientation_cone(0.3, 10));
    // The demonstration reaches well past x = 0.33 m: those targets are refused, and a run
    // of refusals is a fault.
    cfg.safety.workspace_max_m[0] = 0.33;
    let (report, series) = replay_on_sim(
        CartesianKin::default(),
        &sim6_model(),
        &start_joints(),
        &profile,
        &demo,
        cfg,
    )
    .unwrap();
    let fault = report.execution.fault.clone().expect("the replay faulted");
    assert!(!report.execution.rejections.is_empty(), "{fault}");
    assert!(
        fault.contains("refused") && fault.contains("workspace"),
        "{fault}"
    );
    // The figures up to the stop are there, and the stop stayed inside the limits.
    assert!(!series.error_mm.is_empty());
    assert!(report.episode_s > 0.0);
    for j in &report.joints {
        assert!(j.velocity[0] <= j.velocity[1] * (1.0 + 1e-6), "{j:?}");
        assert!(
            j.acceleration[0] <= j.acceleration[1] * (1.0 + 1e-6),
            "{j:?}"
        );
        assert!(j.jerk[0] <= j.jerk[1] * (1.0 + 1e-6), "{j:?}");
    }
}

#[test]
fn spinning_before_each_deadline_keeps_the_cycles_on_the_clock() {
    let spin = ExecutionConfig {
        spin_wait_s: 0.0002,
        ..config()
    };
    let plain = run_sim(
        CartesianKin::default(),
        config(),
        |c| tcp_path_policy(c, no_delay),
        |_, _| {},
    );
    let spun = run_sim(
        CartesianKin::default(),
        spin,
        |c| tcp_path_policy(c, no_delay),
        |_, _| {},
    );
    let (a, b) = (plain.result.unwrap(), spun.result.unwrap());
    assert!(b.fault.is_none(), "{:?}", b.fault);
    assert_eq!(b.late_cycles, 0);
    // The same cycles on the same (simulated) deadlines: spinning changes how the loop
    // waits, never when a cycle runs or what it commands.
    assert_eq!(a.cycles, b.cycles);
    assert_eq!(plain.log.len(), spun.log.len());
    for ((ta, qa), (tb, qb)) in plain.log.iter().zip(&spun.log) {
        assert_eq!(ta, tb);
        assert_eq!(qa, qb);
    }
    assert_within_limits(&sim6_model(), &start_joints(), &spun.log, 0.004);
}

#[test]
fn a_spin_wait_outside_zero_to_one_second_is_refused() {
    for bad in [-0.001, f64::NAN, 1.5] {
        let c = ExecutionConfig {
            spin_wait_s: bad,
            ..Default::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("spin_wait_s"), "{e}");
    }
    let ok = ExecutionConfig {
        spin_wait_s: 0.004,
        ..Default::default()
    };
    ok.validate().unwrap();
}
