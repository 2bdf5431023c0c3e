//! The UR client passes the `Arm` conformance suite against its controller simulator.

#![allow(clippy::unwrap_used)]

use std::sync::Arc;

use fastumi_core::testing::conformance::{self, ConformanceOptions, Subject};
use fastumi_core::{MonotonicClock, Result};
use fastumi_sdk::kinematics::robots::ur5e;
use fastumi_ur::sim::{UrFault, UrSimConfig, UrSimulator};
use fastumi_ur::{UrArm, UrConfig};

/// A fresh simulator and a client of it; the stall injector silences the RTDE output.
async fn fresh() -> Result<Subject<UrArm>> {
    let sim = Arc::new(UrSimulator::start(UrSimConfig::ephemeral()).await?);
    let a = sim.addrs();
    let config = UrConfig {
        rtde_port: a.rtde.port(),
        script_port: a.realtime.port(),
        // Loopback on a shared two-core machine: allow scheduling hiccups (as in loopback.rs).
        stream_slack_periods: 249.0,
        watchdog_s: 0.5,
        ..UrConfig::default()
    };
    let arm = UrArm::new(config, ur5e(), MonotonicClock::new())?;
    let stalling = sim.clone();
    Ok(Subject::new(arm).keeping(sim).with_stall(move || {
        let sim = stalling.clone();
        tokio::spawn(async move { sim.inject(UrFault::StallOutput(true)).await });
    }))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ur_client_conforms_to_the_arm_suite() {
    conformance::arm(fresh, &ConformanceOptions::default())
        .await
        .assert_passed();
}
