//! The simulated devices pass their traits' conformance suites, on an auto-advancing
//! simulated clock (so the streams run faster than real time).

#![allow(clippy::unwrap_used)]

use std::sync::Arc;
use std::sync::atomic::Ordering;

use fastumi_sdk::SimClock;
use fastumi_sdk::sim::{
    Scenario, ScenarioConfig, SimArm, SimArmConfig, SimArmFault, SimCamera, SimCameraConfig,
    SimGripper, SimTracker, SimTrackerConfig, handheld_profile, sim6_model,
};
use fastumi_sdk::testing::conformance::{self, Check, ConformanceOptions, Subject};

fn scenario() -> Arc<Scenario> {
    Arc::new(Scenario::new(ScenarioConfig::default()))
}

#[tokio::test(start_paused = true)]
async fn the_sim_tracker_conforms() {
    let report = conformance::tracker(
        || async {
            let t = SimTracker::new(SimTrackerConfig::default(), scenario(), SimClock::auto())?;
            let stall = t.stall_switch();
            Ok(Subject::new(t).with_stall(move || stall.store(true, Ordering::SeqCst)))
        },
        &ConformanceOptions::default(),
    )
    .await;
    report.assert_passed_skipping(&[]);
}

#[tokio::test(start_paused = true)]
async fn the_sim_camera_conforms() {
    // A small frame: the suite checks the stream, not the renderer.
    let config = SimCameraConfig {
        width: 192,
        height: 108,
        ..Default::default()
    };
    let report = conformance::camera(
        || {
            let config = config.clone();
            async move {
                let c = SimCamera::new(config, scenario(), SimClock::auto())?;
                let stall = c.stall_switch();
                Ok(Subject::new(c).with_stall(move || stall.store(true, Ordering::SeqCst)))
            }
        },
        &ConformanceOptions::default().with_samples(8),
    )
    .await;
    report.assert_passed_skipping(&[]);
}

#[tokio::test(start_paused = true)]
async fn the_sim_arm_conforms() {
    let report = conformance::arm(
        || async {
            let arm = SimArm::new(sim6_model(), SimArmConfig::default(), SimClock::auto())?;
            let probe = arm.probe();
            Ok(Subject::new(arm).with_stall(move || probe.inject(Some(SimArmFault::Disconnect))))
        },
        &ConformanceOptions::default(),
    )
    .await;
    report.assert_passed_skipping(&[]);
}

#[tokio::test(start_paused = true)]
async fn the_sim_gripper_conforms() {
    // SimGripper has no fault to inject: the stall check is skipped, and says so.
    let report = conformance::gripper(
        || async {
            Ok(Subject::new(SimGripper::new(
                handheld_profile(),
                SimClock::auto(),
            )?))
        },
        &ConformanceOptions::default(),
    )
    .await;
    report.assert_passed_skipping(&[Check::StallIsAnError]);
}
