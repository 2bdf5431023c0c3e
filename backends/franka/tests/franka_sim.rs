//! `FrankaArm` against franka-sim (a MuJoCo server of the libfranka protocol) on 127.0.0.1:
//! connect and state, an FR3 episode replayed through the execution loop within every limit,
//! stop mid-motion, a provoked reflex and its explicit recovery, and a server that dies.
//! Skips loudly without franka-sim (`FASTUMI_FRANKA_PYTHON`), fails under CI.
//!
//! Each test starts its own simulator; they run one at a time (a lock), because each
//! simulator keeps a core busy and the host has two.

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use fastumi_core::testing::Patience;
use fastumi_core::{Arm, ArmModel, Clock, ErrorKind, GripperProfile, MonotonicClock, Pose};
use fastumi_franka::sim::{FrankaSim, FrankaSimOptions, python_or_skip};
use fastumi_franka::{FrankaArm, FrankaConfig};
use fastumi_sdk::execution::{ExecutionConfig, Executor, LoopKinematics, ReplayPolicy, Target};
use fastumi_sdk::kinematics::Kinematics;
use fastumi_sdk::kinematics::robots::franka_fr3;
use fastumi_sdk::sim::{SimCamera, SimGripper};
use nalgebra::{Translation3, UnitQuaternion};

static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// franka-sim's hard-coded start pose.
const SIM_START: [f64; 7] = [0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785];

fn start_sim(test: &str, enforce_motion_limits: bool) -> Option<FrankaSim> {
    let python = python_or_skip(test)?;
    let mut o = FrankaSimOptions::new(python);
    o.enforce_motion_limits = enforce_motion_limits;
    Some(FrankaSim::start(&o).unwrap())
}

async fn connected(sim: &FrankaSim) -> FrankaArm {
    let mut arm =
        FrankaArm::new(FrankaConfig::simulator(&sim.robot_address), franka_fr3()).unwrap();
    arm.connect().await.unwrap();
    arm
}

/// Every command's velocity, acceleration and jerk (finite differences in robot time)
/// against the model's limits; returns the worst fraction of each.
fn check_commands(log: &[(u64, [f64; 7])], model: &ArmModel) -> [f64; 3] {
    assert!(log.len() > 3, "only {} commands", log.len());
    let mut worst = [0.0f64; 3];
    let mut at = [(0u64, 0usize); 3];
    let mut v_prev: Option<[f64; 7]> = None;
    let mut a_prev: Option<[f64; 7]> = None;
    for w in log.windows(2) {
        let (t0, q0) = w[0];
        let (t1, q1) = w[1];
        let dt = (t1 - t0) as f64 * 1e-3;
        assert!(dt > 0.0, "two commands for robot time {t1}");
        let mut v = [0.0; 7];
        let mut a = [0.0; 7];
        for j in 0..7 {
            let l = model.limits[j];
            assert!(
                q1[j] >= l.position_min && q1[j] <= l.position_max,
                "joint {} commanded {} outside [{}, {}] at {t1} ms",
                j + 1,
                q1[j],
                l.position_min,
                l.position_max
            );
            let mut note = |k: usize, x: f64| {
                if x > worst[k] {
                    worst[k] = x;
                    at[k] = (t1, j + 1);
                }
            };
            v[j] = (q1[j] - q0[j]) / dt;
            note(0, v[j].abs() / l.velocity);
            if let Some(vp) = v_prev {
                a[j] = (v[j] - vp[j]) / dt;
                note(1, a[j].abs() / l.acceleration);
                if let Some(ap) = a_prev {
                    note(2, ((a[j] - ap[j]) / dt).abs() / l.jerk);
                }
            }
        }
        // A gap (lost robot states) restarts the differences: Franka differentiates per
        // cycle it receives, and the SDK's limits are per unit of time, which holds.
        if t1 - t0 == 1 {
            a_prev = v_prev.map(|_| a);
            v_prev = Some(v);
        } else {
            v_prev = None;
            a_prev = None;
        }
    }
    let start = log[0].0;
    if std::env::var_os("FRANKA_DEBUG_LOG").is_some() {
        for (t, q) in log.iter().take(70).skip(55) {
            eprintln!(
                "{} {:?}",
                t - start,
                q.iter().map(|v| v - log[0].1[0] * 0.0).collect::<Vec<_>>()
            );
        }
    }
    for ((what, w), (t, j)) in ["velocity", "acceleration", "jerk"]
        .iter()
        .zip(worst)
        .zip(at)
    {
        // The SDK's own monitor allows 1e-6 of rounding; so does this check.
        assert!(
            w <= 1.0 + 1e-6,
            "commanded {what} of joint {j} reached {w:.7} of its limit at {} ms into the session",
            t - start
        );
    }
    worst
}

async fn wait_at_rest(arm: &mut FrankaArm, what: &str) {
    let mut p = Patience::new(what.to_string(), Duration::from_secs(20));
    // The newest state, also while a fault is reported (joint_state then fails).
    while !arm.robot_state().unwrap().dq.iter().all(|x| x.abs() < 0.01) {
        p.tick().await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connects_reads_the_state_and_refuses_motion_before_enable() {
    let _one = ONE_AT_A_TIME.lock().await;
    let Some(sim) = start_sim("franka-sim connect", false) else {
        return;
    };
    let mut arm =
        FrankaArm::new(FrankaConfig::simulator(&sim.robot_address), franka_fr3()).unwrap();
    let e = arm.joint_state().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NotEnabled);
    arm.connect().await.unwrap();
    assert!(arm.info().unwrap().firmware.unwrap().contains("10"));
    let js = arm.joint_state().await.unwrap();
    for (q, want) in js.value.positions.iter().zip(SIM_START) {
        assert!((q - want).abs() < 0.01, "{:?}", js.value.positions);
    }
    let s = arm.robot_state().unwrap();
    assert_eq!(s.mode, franka::RobotMode::Idle);
    assert!(s.current_errors.is_empty());
    let e = arm.servo_joints(&SIM_START).await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NotEnabled);
    // The robot clock runs on the simulator's time.
    let clock = arm.clock();
    let t0 = clock.now();
    clock.sleep(Duration::from_millis(200)).await;
    assert!(clock.now().saturating_since(t0) >= Duration::from_millis(200));
    arm.disconnect().await.unwrap();
}

/// A 4 cm square in a horizontal plane below the FR3's start pose, converted the way
/// `fastumi convert --robot fr3` converts a demonstration: TCP poses at 30 Hz, which the loop
/// turns into joints by IK. The loop approaches the first pose from the simulator's start.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_fr3_episode_replays_through_the_execution_loop_within_every_limit() {
    let _one = ONE_AT_A_TIME.lock().await;
    let Some(sim) = start_sim("franka-sim replay", false) else {
        return;
    };
    let model = franka_fr3();
    let profile = GripperProfile::by_name("franka-hand").unwrap();
    let tcp = Pose::from_parts(
        Translation3::new(0.0, 0.0, profile.flange_to_tcp_m),
        UnitQuaternion::identity(),
    );
    let kin = LoopKinematics::new(Kinematics::new(&model, tcp).unwrap());
    // Where the demonstration starts: 0.45 m ahead, 0.30 m up, tool straight down.
    let start = Pose::from_parts(
        Translation3::new(0.45, 0.0, 0.30),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
    );
    let rate_hz = 30.0;
    let corners = [
        (0.0, 0.0),
        (0.04, 0.0),
        (0.04, 0.04),
        (0.0, 0.04),
        (0.0, 0.0),
    ];
    let per_side = 30;
    let mut poses = Vec::new();
    for w in corners.windows(2) {
        for k in 0..per_side {
            let s = k as f64 / per_side as f64;
            let (x, y) = (
                w[0].0 + (w[1].0 - w[0].0) * s,
                w[0].1 + (w[1].1 - w[0].1) * s,
            );
            poses.push(Translation3::new(x, y, 0.0) * start);
        }
    }
    poses.push(start);
    let widths = vec![profile.max_width_m; poses.len()];
    let policy = ReplayPolicy::from_tcp_poses(
        &poses,
        &widths,
        1.0 / rate_hz,
        Duration::from_millis(500),
        Duration::from_millis(50),
    )
    .unwrap();

    let mut arm = connected(&sim).await;
    let clock = arm.clock();
    let mut config = ExecutionConfig::default();
    // The loop may fall behind the robot by up to the set-point pipeline, less a margin.
    config.safety.deadline_tolerance_periods = arm.config().loop_deadline_tolerance_periods();
    config.limit_fraction = fastumi_franka::RECOMMENDED_LIMIT_FRACTION;
    config.record_trace = true;
    let mut exec = Executor::new(kin, config)
        .unwrap()
        .with_approach(Target::AbsoluteTcp(start));
    let mut gripper = SimGripper::new(profile.clone(), MonotonicClock::new()).unwrap();
    let report = exec
        .run(
            &mut arm,
            &mut gripper,
            None::<SimCamera<MonotonicClock>>,
            policy,
            &clock,
        )
        .await
        .unwrap();
    assert!(report.fault.is_none(), "{:?}", report.fault);
    // The whole episode (4 s at 30 Hz) plus the approach ran in robot time.
    assert!(report.duration_s > 4.0, "{}", report.duration_s);
    let stats = arm.stats();
    assert_eq!(stats.underruns, 0, "{stats:?}");
    assert!(
        stats.setpoints_sent as f64 >= 0.95 * report.cycles as f64,
        "{stats:?} vs {} cycles",
        report.cycles
    );
    let worst = check_commands(&arm.command_log(), &model);
    eprintln!(
        "replay: {} cycles, {:.2} s robot time, worst v/a/j {:.3}/{:.3}/{:.3} of the limits, {stats:?}",
        report.cycles, report.duration_s, worst[0], worst[1], worst[2]
    );
    // The arm tracked it: the measured TCP ends near the demonstration's last pose.
    arm.connect().await.unwrap();
    let q = arm.joint_state().await.unwrap().value.positions;
    let here = exec.kinematics().kinematics.fk(&q).unwrap();
    let off_mm = (here.translation.vector - start.translation.vector).norm() * 1e3;
    assert!(off_mm < 5.0, "TCP ended {off_mm:.1} mm from the last pose");
    arm.disconnect().await.unwrap();
}

/// Streams a cosine on joint 4 from the robot clock, one set-point per robot millisecond.
async fn stream_cosine(arm: &mut FrankaArm, from: &[f64], robot_ms: u64) {
    let clock = arm.clock();
    let t0 = clock.now();
    for k in 0..robot_ms {
        clock.sleep_until(t0 + Duration::from_millis(k)).await;
        let t = k as f64 * 1e-3;
        let mut q = from.to_vec();
        q[3] += 0.05 * (1.0 - (std::f64::consts::TAU * 0.5 * t).cos());
        arm.servo_joints(&q).await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stop_mid_motion_brakes_to_rest_within_the_limits() {
    let _one = ONE_AT_A_TIME.lock().await;
    let Some(sim) = start_sim("franka-sim stop", false) else {
        return;
    };
    let model = franka_fr3();
    let mut arm = connected(&sim).await;
    arm.enable().await.unwrap();
    let from = arm.joint_state().await.unwrap().value.positions;
    // 400 ms in, joint 4 moves at about 0.15 rad/s.
    stream_cosine(&mut arm, &from, 400).await;
    arm.stop().await.unwrap();
    let e = arm.servo_joints(&from).await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NotEnabled);
    wait_at_rest(&mut arm, "the arm at rest after stop").await;
    let log = arm.command_log();
    let worst = check_commands(&log, &model);
    // It was moving when stopped, and the last commands hold still.
    let moving = log.windows(2).any(|w| (w[1].1[3] - w[0].1[3]).abs() > 1e-4);
    assert!(moving);
    let last = log.last().unwrap().1;
    let before = log[log.len() - 2].1;
    assert!(
        (last[3] - before[3]).abs() < 1e-6,
        "still moving at the end: {before:?} {last:?}"
    );
    eprintln!(
        "stop: worst v/a/j {:.3}/{:.3}/{:.3}",
        worst[0], worst[1], worst[2]
    );
    // A stopped arm enables again.
    arm.enable().await.unwrap();
    arm.disconnect().await.unwrap();
}

/// The FR3 lowers each joint's velocity limit near the ends of its range (Franka's
/// position-based velocity limits), a bound the SDK's model does not carry: driving joint 6
/// toward its lower end at 1 rad/s, smoothly and inside every limit the model knows, makes
/// franka-sim (with motion limits enforced) abort the motion with a reflex.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_provoked_reflex_is_a_device_fault_and_recovery_is_an_explicit_call() {
    let _one = ONE_AT_A_TIME.lock().await;
    let Some(sim) = start_sim("franka-sim reflex", true) else {
        return;
    };
    let mut arm = connected(&sim).await;
    arm.enable().await.unwrap();
    let from = arm.joint_state().await.unwrap().value.positions;
    let clock = arm.clock();
    let t0 = clock.now();
    let (v_max, ramp_s) = (1.0, 1.0);
    let mut travelled = 0.0;
    let mut k = 0u64;
    let e = loop {
        clock.sleep_until(t0 + Duration::from_millis(k)).await;
        let t = k as f64 * 1e-3;
        let v = if t < ramp_s {
            v_max * 0.5 * (1.0 - (std::f64::consts::PI * t / ramp_s).cos())
        } else {
            v_max
        };
        travelled += v * 1e-3;
        let mut q = from.clone();
        q[5] -= travelled;
        assert!(
            q[5] > 0.56,
            "no reflex before joint 6 reached {:.3} rad",
            q[5]
        );
        if let Err(e) = arm.servo_joints(&q).await {
            break e;
        }
        k += 1;
    };
    assert_eq!(e.kind(), ErrorKind::DeviceFault, "{e}");
    assert!(e.to_string().contains("reflex"), "{e}");
    eprintln!("reflex after {k} ms: {e}");
    // Nothing recovers on its own: enabling again is refused until recover().
    arm.stop().await.unwrap();
    let e = arm.enable().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::DeviceFault, "{e}");
    arm.recover().await.unwrap();
    let mut p = Patience::new("idle after recovery", Duration::from_secs(10));
    while arm.robot_state().unwrap().mode != franka::RobotMode::Idle {
        p.tick().await.unwrap();
    }
    arm.enable().await.unwrap();
    let from = arm.joint_state().await.unwrap().value.positions;
    stream_cosine(&mut arm, &from, 100).await;
    arm.disconnect().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_simulator_that_dies_mid_motion_is_a_lost_connection() {
    let _one = ONE_AT_A_TIME.lock().await;
    let Some(mut sim) = start_sim("franka-sim killed", false) else {
        return;
    };
    let mut arm = connected(&sim).await;
    arm.enable().await.unwrap();
    let q = arm.joint_state().await.unwrap().value.positions;
    for _ in 0..50 {
        arm.servo_joints(&q).await.unwrap();
    }
    sim.kill();
    let mut p = Patience::new("the lost link to be reported", Duration::from_secs(10));
    let e = loop {
        match arm.servo_joints(&q).await {
            Err(e) => break e,
            Ok(()) => p.tick().await.unwrap(),
        }
    };
    assert_eq!(e.kind(), ErrorKind::Connection, "{e}");
    let e = arm.joint_state().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Connection, "{e}");
    // The clock stops sleeping once the link is gone.
    arm.clock().sleep(Duration::from_secs(3600)).await;
    let _ = arm.disconnect().await;
}

/// The 1 kHz thread's own guards: a loop that stops sending while the arm moves (an
/// underrun) is braked to rest within the limits and told `Timeout`; a set-point over the
/// model's limits is never sent (`OutOfLimit`), and the arm is braked instead.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_underrun_and_a_set_point_over_the_limits_are_braked_within_the_limits() {
    let _one = ONE_AT_A_TIME.lock().await;
    let Some(sim) = start_sim("franka-sim guards", false) else {
        return;
    };
    let model = franka_fr3();
    let mut arm = connected(&sim).await;
    arm.enable().await.unwrap();
    let from = arm.joint_state().await.unwrap().value.positions;
    stream_cosine(&mut arm, &from, 400).await;
    // The loop goes quiet mid-motion.
    let mut p = Patience::new("the underrun", Duration::from_secs(20));
    while arm.stats().underruns == 0 {
        p.tick().await.unwrap();
    }
    let e = arm.servo_joints(&from).await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
    assert!(e.to_string().contains("braked to rest"), "{e}");
    wait_at_rest(&mut arm, "the arm at rest after the underrun").await;
    check_commands(&arm.command_log(), &model);
    arm.stop().await.unwrap();
    arm.recover().await.unwrap();

    arm.enable().await.unwrap();
    let q = arm.joint_state().await.unwrap().value.positions;
    for _ in 0..20 {
        arm.servo_joints(&q).await.unwrap();
    }
    let mut jumped = q.clone();
    jumped[3] += 0.3;
    let clock = arm.clock();
    let mut p = Patience::new("the refusal", Duration::from_secs(20));
    let e = loop {
        match arm.servo_joints(&jumped).await {
            Err(e) => break e,
            Ok(()) => {
                clock.sleep(Duration::from_millis(1)).await;
                p.tick().await.unwrap();
            }
        }
    };
    assert_eq!(e.kind(), ErrorKind::OutOfLimit, "{e}");
    assert!(e.to_string().contains("joint 4 velocity"), "{e}");
    let log = arm.command_log();
    // Within a motion (consecutive robot cycles, a lost state allowed) no command stepped
    // joint 4 by more than 1 mrad: the 0.3 rad jump was not sent. Between two motions the
    // log jumps to the new motion's start (the robot's reference after recovery).
    assert!(
        log.windows(2)
            .filter(|w| w[1].0 - w[0].0 <= 2)
            .all(|w| (w[1].1[3] - w[0].1[3]).abs() < 1e-3),
        "the jump was sent"
    );
    check_commands(&log, &model);
    arm.disconnect().await.unwrap();
}
