//! `FrankaArm` against the in-crate fake FCI server (franka-rs's wire types), for the faults
//! franka-sim cannot produce: a malformed state datagram and a late one.

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use fastumi_core::testing::Patience;
use fastumi_core::{Arm, ErrorKind};
use fastumi_franka::fake::FakeFci;
use fastumi_franka::{FrankaArm, FrankaConfig, Realtime};
use fastumi_sdk::kinematics::robots::franka_fr3;

const Q: [f64; 7] = [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8];

fn config(fake: &FakeFci, state_timeout_ms: u32) -> FrankaConfig {
    FrankaConfig {
        address: fake.address(),
        realtime: Realtime::Ignore,
        state_timeout_ms,
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connects_to_the_fake_and_reads_its_state() {
    let fake = FakeFci::start(&franka_fr3(), Q).unwrap();
    let mut arm = FrankaArm::new(config(&fake, 1000), franka_fr3()).unwrap();
    arm.connect().await.unwrap();
    let js = arm.joint_state().await.unwrap();
    for (got, want) in js.value.positions.iter().zip(Q) {
        assert!((got - want).abs() < 1e-6);
    }
    arm.disconnect().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_truncated_state_datagram_is_a_protocol_error_naming_it() {
    let fake = FakeFci::start(&franka_fr3(), Q).unwrap();
    let mut arm = FrankaArm::new(config(&fake, 1000), franka_fr3()).unwrap();
    arm.connect().await.unwrap();
    arm.joint_state().await.unwrap();
    fake.truncate_next_state(100);
    let mut p = Patience::new(
        "the malformed state to be reported",
        Duration::from_secs(10),
    );
    let e = loop {
        match arm.joint_state().await {
            Err(e) => break e,
            Ok(_) => p.tick().await.unwrap(),
        }
    };
    assert_eq!(e.kind(), ErrorKind::Protocol, "{e}");
    assert!(e.to_string().contains("incorrect object size"), "{e}");
    // It stays reported (until recover or a new connection), also to enable.
    assert_eq!(arm.enable().await.unwrap_err().kind(), ErrorKind::Protocol);
    let _ = arm.disconnect().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_late_state_is_a_timeout_and_the_stream_recovers_when_states_resume() {
    let fake = FakeFci::start(&franka_fr3(), Q).unwrap();
    let mut arm = FrankaArm::new(config(&fake, 50), franka_fr3()).unwrap();
    arm.connect().await.unwrap();
    arm.joint_state().await.unwrap();
    fake.pause_states(Duration::from_millis(400));
    let mut p = Patience::new("the late state to be reported", Duration::from_secs(10));
    let e = loop {
        match arm.joint_state().await {
            Err(e) => break e,
            Ok(_) => p.tick().await.unwrap(),
        }
    };
    assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
    assert!(e.to_string().contains("no Franka robot state"), "{e}");
    let mut p = Patience::new("states again after the pause", Duration::from_secs(10));
    while arm.joint_state().await.is_err() {
        p.tick().await.unwrap();
    }
    arm.disconnect().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nothing_listening_is_a_connection_error_and_enforced_real_time_is_checked() {
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let c = FrankaConfig {
        address: format!("127.0.0.1:{port}"),
        realtime: Realtime::Ignore,
        ..Default::default()
    };
    let mut arm = FrankaArm::new(c, franka_fr3()).unwrap();
    let e = arm.connect().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Connection, "{e}");
    assert!(e.to_string().contains("refused"), "{e}");
    if !franka::realtime::has_realtime_kernel() {
        let c = FrankaConfig {
            address: format!("127.0.0.1:{port}"),
            realtime: Realtime::Enforce,
            ..Default::default()
        };
        let mut arm = FrankaArm::new(c, franka_fr3()).unwrap();
        let e = arm.connect().await.unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Config, "{e}");
        assert!(e.to_string().contains("realtime"), "{e}");
    }
}
