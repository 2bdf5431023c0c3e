//! `FrankaHand` against franka-sim's gripper server on 127.0.0.1: homing, a move, a grasp of
//! an object with a force, a grasp that closes on nothing, stop, and commands through the
//! `Gripper` trait. Skips loudly without franka-sim (`FASTUMI_FRANKA_PYTHON`), fails under CI.

#![allow(clippy::unwrap_used)]

use std::sync::Arc;
use std::time::Duration;

use fastumi_core::testing::Patience;
use fastumi_core::{ErrorKind, Gripper, GripperCommand, MonotonicClock};
use fastumi_franka::sim::{FrankaSim, FrankaSimOptions, python_or_skip};
use fastumi_franka_hand::{FrankaHand, FrankaHandConfig};

static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

fn start(test: &str, object_width_m: Option<f64>) -> Option<FrankaSim> {
    let python = python_or_skip(test)?;
    let mut o = FrankaSimOptions::new(python);
    o.gripper_object_width_m = object_width_m;
    Some(FrankaSim::start(&o).unwrap())
}

fn hand(sim: &FrankaSim) -> FrankaHand {
    let config = FrankaHandConfig {
        address: sim.gripper_address.clone(),
        ..Default::default()
    };
    FrankaHand::new(config, Arc::new(MonotonicClock::new())).unwrap()
}

async fn wait_width(h: &mut FrankaHand, want_m: f64, what: &str) {
    let mut p = Patience::new(what.to_string(), Duration::from_secs(10));
    while (h.width().await.unwrap().value - want_m).abs() > 0.002 {
        p.tick().await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn homing_move_and_grasp_nothing() {
    let _one = ONE_AT_A_TIME.lock().await;
    let Some(sim) = start("franka-sim hand", None) else {
        return;
    };
    let mut h = hand(&sim);
    let e = h.command(GripperCommand::width(0.04)).await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NotEnabled);
    h.connect().await.unwrap();
    assert!(h.info().unwrap().firmware.is_some());
    h.activate().await.unwrap();
    assert!((h.state().unwrap().max_width_m - 0.08).abs() < 1e-6);
    assert!(h.move_to(0.02, 0.05).await.unwrap());
    wait_width(&mut h, 0.02, "the fingers at 20 mm").await;
    // Nothing between the fingers: the grasp runs, reports no object, and closes.
    assert!(!h.grasp(0.03, 0.05, 20.0).await.unwrap());
    wait_width(&mut h, 0.0, "the fingers closed").await;
    assert!(!h.state().unwrap().is_grasped);
    // Out of range and bad force are refused before anything is sent.
    assert_eq!(
        h.move_to(0.09, 0.05).await.unwrap_err().kind(),
        ErrorKind::OutOfLimit
    );
    assert_eq!(
        h.grasp(0.02, 0.05, 500.0).await.unwrap_err().kind(),
        ErrorKind::OutOfLimit
    );
    h.stop().await.unwrap();
    h.disconnect().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_grasp_with_force_holds_an_object_and_trait_commands_do_not_block() {
    let _one = ONE_AT_A_TIME.lock().await;
    let Some(sim) = start("franka-sim hand grasp", Some(0.03)) else {
        return;
    };
    let mut h = hand(&sim);
    h.connect().await.unwrap();
    h.activate().await.unwrap();
    assert!(h.grasp(0.03, 0.05, 30.0).await.unwrap());
    wait_width(&mut h, 0.03, "the fingers on the object").await;
    let mut p = Patience::new(
        "the Hand to report the object held",
        Duration::from_secs(10),
    );
    while !h.state().unwrap().is_grasped {
        p.tick().await.unwrap();
    }

    // Through the trait: a move, handed over without waiting for the fingers.
    h.command(GripperCommand::width(0.07)).await.unwrap();
    wait_width(&mut h, 0.07, "the fingers open again").await;
    let mut p = Patience::new("the move to finish", Duration::from_secs(10));
    while !h.is_idle() {
        p.tick().await.unwrap();
    }
    assert_eq!(h.last_outcome(), Some(true));
    // A command with a force is a grasp.
    h.command(GripperCommand {
        width_m: 0.03,
        speed_mps: Some(0.05),
        force_n: Some(20.0),
    })
    .await
    .unwrap();
    let mut p = Patience::new("the grasp to finish", Duration::from_secs(10));
    while !h.is_idle() || h.last_outcome().is_none() {
        p.tick().await.unwrap();
    }
    assert_eq!(h.last_outcome(), Some(true));
    let e = h.command(GripperCommand::width(-0.01)).await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::OutOfLimit);
    h.disconnect().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nothing_listening_is_a_connection_error() {
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let config = FrankaHandConfig {
        address: format!("127.0.0.1:{port}"),
        ..Default::default()
    };
    let mut h = FrankaHand::new(config, Arc::new(MonotonicClock::new())).unwrap();
    let e = h.connect().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Connection, "{e}");
}
