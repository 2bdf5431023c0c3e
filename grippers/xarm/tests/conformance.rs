//! The xArm Gripper passes the `Gripper` conformance suite against the xArm controller
//! simulator's gripper (code 124), on a connection of its own.

#![allow(clippy::unwrap_used)]

use std::sync::Arc;

use fastumi_core::testing::conformance::{self, ConformanceOptions, Subject};
use fastumi_core::{MonotonicClock, Result};
use fastumi_gripper_xarm::{XArmGripper, XArmGripperConfig};
use fastumi_sdk::sim::sim6_model;
use fastumi_xarm::sim::{XArmSimConfig, XArmSimulator};

/// A fresh controller simulator and a standalone gripper client of it; the stall injector
/// drops the controller's connections (the gripper then has no link to answer on).
async fn fresh() -> Result<Subject<XArmGripper>> {
    let sim = Arc::new(
        XArmSimulator::start(
            XArmSimConfig::any_ports(),
            sim6_model(),
            MonotonicClock::new(),
        )
        .await?,
    );
    let config = XArmGripperConfig {
        host: Some("127.0.0.1".into()),
        port: sim.addrs().command.port(),
        ..Default::default()
    };
    let gripper = XArmGripper::standalone(config, Arc::new(MonotonicClock::new()))?;
    let dropping = sim.clone();
    Ok(Subject::new(gripper)
        .keeping(sim)
        .with_stall(move || dropping.drop_connections()))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_xarm_gripper_conforms_to_the_gripper_suite() {
    conformance::gripper(fresh, &ConformanceOptions::default())
        .await
        .assert_passed();
}
