//! The xArm client passes the `Arm` conformance suite against its controller simulator.

#![allow(clippy::unwrap_used)]

use std::sync::Arc;

use fastumi_core::testing::conformance::{self, ConformanceOptions, Subject};
use fastumi_core::{MonotonicClock, Result};
use fastumi_sdk::kinematics::robots::xarm6;
use fastumi_xarm::sim::{XArmSimConfig, XArmSimulator};
use fastumi_xarm::{XArm, XArmConfig};

/// A fresh simulator and a client of it; the stall injector silences the report stream.
async fn fresh() -> Result<Subject<XArm<MonotonicClock>>> {
    let sim = Arc::new(
        XArmSimulator::start(XArmSimConfig::any_ports(), xarm6(), MonotonicClock::new()).await?,
    );
    let a = sim.addrs();
    let config = XArmConfig {
        command_port: a.command.port(),
        report_port: Some(a.real.port()),
        // Two busy cores: a 100 ms scheduling gap is no fault of the link (as in loopback.rs).
        report_slack_periods: 49.0,
        ..Default::default()
    };
    let arm = XArm::new(config, xarm6(), MonotonicClock::new())?;
    let stalling = sim.clone();
    Ok(Subject::new(arm)
        .keeping(sim)
        .with_stall(move || stalling.stall_reports(true)))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_xarm_client_conforms_to_the_arm_suite() {
    conformance::arm(fresh, &ConformanceOptions::default())
        .await
        .assert_passed();
}
