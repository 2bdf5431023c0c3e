//! The template client passes the Arm conformance suite against the template simulator.

use std::sync::Arc;

use fastumi_core::MonotonicClock;
use fastumi_core::testing::conformance::{self, ConformanceOptions, Subject};
use fastumi_template_arm::sim::TemplateSimulator;
use fastumi_template_arm::{TemplateArm, TemplateConfig, template_model};

// doc:begin conformance
/// A fresh simulator and a client of it, for each check of the suite.
async fn fresh() -> fastumi_core::Result<Subject<TemplateArm<MonotonicClock>>> {
    let sim = Arc::new(TemplateSimulator::start(vec![0.0, 0.5]).await?);
    let config = TemplateConfig {
        port: sim.addr().port(),
        // Two busy cores: give the loopback replies room.
        reply_timeout_s: 0.5,
        ..TemplateConfig::default()
    };
    let arm = TemplateArm::new(config, template_model(), MonotonicClock::new())?;
    let silencer = sim.clone();
    Ok(Subject::new(arm)
        .keeping(sim)
        .with_stall(move || silencer.set_silent(true)))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_template_arm_conforms_to_the_arm_suite() {
    conformance::arm(fresh, &ConformanceOptions::default())
        .await
        .assert_passed();
}
// doc:end conformance
