//! The Franka Hand passes the `Gripper` conformance suite against franka-sim's gripper
//! server on 127.0.0.1, each check on a simulator of its own. Skips loudly without
//! franka-sim (`FASTUMI_FRANKA_PYTHON`), fails under CI.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use fastumi_core::testing::EVENTUALLY;
use fastumi_core::testing::conformance::{self, ConformanceOptions, Subject};
use fastumi_core::{MonotonicClock, Result};
use fastumi_franka::sim::{FrankaSim, FrankaSimOptions, python_or_skip};
use fastumi_franka_hand::{FrankaHand, FrankaHandConfig};

/// A fresh franka-sim and a Hand client of it; the stall injector kills the simulator, so
/// the Hand's link ends mid-session.
async fn fresh(python: PathBuf) -> Result<Subject<FrankaHand>> {
    let sim = FrankaSim::start(&FrankaSimOptions::new(python))?;
    let config = FrankaHandConfig {
        address: sim.gripper_address.clone(),
        ..Default::default()
    };
    let hand = FrankaHand::new(config, Arc::new(MonotonicClock::new()))?;
    let sim = Arc::new(Mutex::new(sim));
    let killing = sim.clone();
    Ok(Subject::new(hand).keeping(sim).with_stall(move || {
        if let Ok(mut s) = killing.lock() {
            s.kill();
        }
    }))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_franka_hand_conforms_to_the_gripper_suite() {
    let Some(python) = python_or_skip("Franka Hand conformance") else {
        return;
    };
    // The factory runs under the call bound: a fresh franka-sim (Python and MuJoCo) takes
    // seconds to come up on a loaded two-core host, so calls get 30 s; stalls and motions
    // keep the default bounds.
    let options =
        ConformanceOptions::default().with_bounds(Duration::from_secs(30), EVENTUALLY, EVENTUALLY);
    conformance::gripper(move || fresh(python.clone()), &options)
        .await
        .assert_passed();
}
