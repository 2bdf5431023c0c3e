//! The FR3 client passes the `Arm` conformance suite against franka-sim (MuJoCo behind the
//! libfranka protocol) on 127.0.0.1, each check on a simulator of its own. Skips loudly
//! without franka-sim (`FASTUMI_FRANKA_PYTHON`), fails under CI.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use fastumi_core::Result;
use fastumi_core::testing::EVENTUALLY;
use fastumi_core::testing::conformance::{self, ConformanceOptions, Subject};
use fastumi_franka::sim::{FrankaSim, FrankaSimOptions, python_or_skip};
use fastumi_franka::{FrankaArm, FrankaConfig};
use fastumi_sdk::kinematics::robots::franka_fr3;

/// A fresh franka-sim and a client of it; the stall injector kills the simulator, so the
/// client's state stream ends mid-session.
async fn fresh(python: PathBuf) -> Result<Subject<FrankaArm>> {
    let sim = FrankaSim::start(&FrankaSimOptions::new(python))?;
    let arm = FrankaArm::new(FrankaConfig::simulator(&sim.robot_address), franka_fr3())?;
    let sim = Arc::new(Mutex::new(sim));
    let killing = sim.clone();
    Ok(Subject::new(arm).keeping(sim).with_stall(move || {
        if let Ok(mut s) = killing.lock() {
            s.kill();
        }
    }))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fr3_client_conforms_to_the_arm_suite() {
    let Some(python) = python_or_skip("FR3 conformance") else {
        return;
    };
    // The factory runs under the call bound: a fresh franka-sim (Python and MuJoCo) takes
    // seconds to come up on a loaded two-core host, so calls get 30 s; stalls and motions
    // keep the default bounds.
    let options =
        ConformanceOptions::default().with_bounds(Duration::from_secs(30), EVENTUALLY, EVENTUALLY);
    conformance::arm(move || fresh(python.clone()), &options)
        .await
        .assert_passed();
}
