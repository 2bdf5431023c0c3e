//! The MINI client passes the `PoseTracker` conformance suite against the simulator, over
//! 127.0.0.1.

#![allow(clippy::unwrap_used)]

use std::sync::Arc;

use fastumi_baton_mini::sim::{MiniFault, MiniPorts, MiniSimConfig, MiniSimulator};
use fastumi_baton_mini::{BatonMini, MiniConfig};
use fastumi_core::testing::conformance::{self, ConformanceOptions, Subject};
use fastumi_core::{MonotonicClock, Result};

/// A fresh simulator on free ports and a client of it; the stall injector makes the
/// simulator stop sending poses and status reports while its sockets stay open.
async fn fresh() -> Result<Subject<BatonMini<MonotonicClock>>> {
    let clock = MonotonicClock::new();
    let sim = Arc::new(
        MiniSimulator::start(
            MiniSimConfig {
                ports: MiniPorts::ANY,
                ..MiniSimConfig::default()
            },
            clock.clone(),
        )
        .await?,
    );
    let config = MiniConfig {
        heartbeat_period_s: 0.05,
        sample_timeout_s: 0.3,
        ..sim.client_config()
    };
    let mini = BatonMini::new(config, clock)?;
    let stalling = sim.clone();
    Ok(Subject::new(mini)
        .keeping(sim)
        // Longer than any check runs: the stream must not come back within the fault bound.
        .with_stall(move || stalling.inject(MiniFault::Stall(600.0))))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_mini_conforms_to_the_tracker_suite() {
    conformance::tracker(fresh, &ConformanceOptions::default())
        .await
        .assert_passed();
}
