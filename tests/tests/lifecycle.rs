//! The lifecycle order generic code must follow, checked with mockall mocks of the traits:
//! connect before enable before streaming set-points, and a stop when the arm faults.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use fastumi_sdk::mock::{MockArm, MockCamera, MockGripper, MockPoseTracker};
use fastumi_sdk::sim::sim6_model;
use fastumi_sdk::survey::survey;
use fastumi_sdk::{
    Confidence, DeviceInfo, Error, ErrorKind, Frame, JointState, PixelFormat, Pose, PoseSample,
    SimClock, Stamped, Timestamp, sim_runtime,
};
use mockall::Sequence;

fn info() -> DeviceInfo {
    DeviceInfo {
        backend: "mock".into(),
        model: "mock".into(),
        ..Default::default()
    }
}

/// A tracker and camera that deliver on a 5 ms / 16 ms schedule without waiting.
fn streams() -> (MockPoseTracker, MockCamera) {
    let mut tracker = MockPoseTracker::new();
    tracker.expect_start().returning(|| Ok(()));
    tracker.expect_stop().returning(|| Ok(()));
    tracker.expect_info().returning(|| Ok(info()));
    tracker.expect_nominal_rate_hz().returning(|| Ok(200.0));
    let k = Arc::new(AtomicU64::new(0));
    tracker.expect_next_sample().returning(move || {
        let i = k.fetch_add(1, Ordering::SeqCst);
        Ok(Stamped::new(
            Timestamp::from_nanos(i * 5_000_000),
            PoseSample {
                pose: Pose::identity(),
                linear_velocity: None,
                angular_velocity: None,
                confidence: Confidence::High,
                extra: Vec::new(),
            },
        ))
    });
    let mut camera = MockCamera::new();
    camera.expect_start().returning(|| Ok(()));
    camera.expect_stop().returning(|| Ok(()));
    camera.expect_info().returning(|| Ok(info()));
    camera.expect_nominal_rate_hz().returning(|| Ok(60.0));
    let k = Arc::new(AtomicU64::new(0));
    camera.expect_next_frame().returning(move || {
        let i = k.fetch_add(1, Ordering::SeqCst);
        Ok(Stamped::new(
            Timestamp::from_nanos(i * 16_000_000),
            Frame {
                width: 2,
                height: 1,
                format: PixelFormat::Gray8,
                sequence: i,
                data: vec![0u8, 1].into(),
            },
        ))
    });
    (tracker, camera)
}

fn gripper() -> MockGripper {
    let mut g = MockGripper::new();
    g.expect_connect().returning(|| Ok(()));
    g.expect_activate().returning(|| Ok(()));
    g.expect_profile()
        .returning(|| Ok(fastumi_sdk::sim::handheld_profile()));
    g.expect_command().returning(|_| Ok(()));
    g.expect_width()
        .returning(|| Ok(Stamped::new(Timestamp::ZERO, 0.05)));
    g.expect_info().returning(|| Ok(info()));
    g
}

#[test]
fn survey_connects_then_enables_then_streams_then_stops() {
    let (mut tracker, mut camera) = streams();
    let mut gripper = gripper();
    let mut arm = MockArm::new();
    let mut seq = Sequence::new();
    arm.expect_connect()
        .times(1)
        .in_sequence(&mut seq)
        .returning(|| Ok(()));
    arm.expect_enable()
        .times(1)
        .in_sequence(&mut seq)
        .returning(|| Ok(()));
    arm.expect_control_period()
        .times(1)
        .in_sequence(&mut seq)
        .returning(|| Ok(Duration::from_millis(4)));
    arm.expect_joint_state()
        .times(1)
        .in_sequence(&mut seq)
        .returning(|| {
            Ok(Stamped::new(
                Timestamp::ZERO,
                JointState {
                    positions: vec![0.0; 6],
                    velocities: None,
                },
            ))
        });
    // 20 ms at 4 ms: set-points at 0, 4, 8, 12, 16 and 20 ms.
    arm.expect_servo_joints()
        .times(6)
        .in_sequence(&mut seq)
        .returning(|_| Ok(()));
    arm.expect_stop()
        .times(1)
        .in_sequence(&mut seq)
        .returning(|| Ok(()));
    arm.expect_disable()
        .times(1)
        .in_sequence(&mut seq)
        .returning(|| Ok(()));
    arm.expect_model().returning(|| Ok(sim6_model()));
    arm.expect_info().returning(|| Ok(info()));

    let rt = sim_runtime().unwrap();
    let report = rt
        .block_on(async {
            let clock = SimClock::auto();
            survey(
                &mut tracker,
                &mut camera,
                &mut arm,
                &mut gripper,
                &clock,
                Duration::from_millis(20),
            )
            .await
        })
        .unwrap();
    assert_eq!(report.arm_setpoints, 6);
    assert_eq!(report.tracker.count, 5);
}

#[test]
fn an_arm_fault_stops_the_arm_and_surfaces_the_error() {
    let (mut tracker, mut camera) = streams();
    let mut gripper = gripper();
    let mut arm = MockArm::new();
    arm.expect_connect().returning(|| Ok(()));
    arm.expect_enable().returning(|| Ok(()));
    arm.expect_control_period()
        .returning(|| Ok(Duration::from_millis(4)));
    arm.expect_joint_state().returning(|| {
        Ok(Stamped::new(
            Timestamp::ZERO,
            JointState {
                positions: vec![0.0; 6],
                velocities: None,
            },
        ))
    });
    let calls = Arc::new(AtomicU64::new(0));
    arm.expect_servo_joints().returning(move |_| {
        if calls.fetch_add(1, Ordering::SeqCst) >= 2 {
            Err(Error::Connection {
                device: "mock arm".into(),
                reason: "controller stopped answering".into(),
            })
        } else {
            Ok(())
        }
    });
    arm.expect_stop().times(1).returning(|| Ok(()));
    arm.expect_disable().times(1).returning(|| Ok(()));
    let rt = sim_runtime().unwrap();
    let e = rt
        .block_on(async {
            let clock = SimClock::auto();
            survey(
                &mut tracker,
                &mut camera,
                &mut arm,
                &mut gripper,
                &clock,
                Duration::from_millis(40),
            )
            .await
        })
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Connection);
}

#[test]
fn enabling_before_connecting_is_refused_by_the_simulated_arm() {
    let rt = sim_runtime().unwrap();
    rt.block_on(async {
        use fastumi_sdk::Arm;
        let clock = SimClock::auto();
        let mut arm =
            fastumi_sdk::sim::SimArm::new(sim6_model(), Default::default(), clock).unwrap();
        let e = arm.enable().await.unwrap_err();
        assert_eq!(e.kind(), ErrorKind::NotEnabled);
        assert!(e.to_string().contains("connect()"), "{e}");
    });
}
