//! The Robotiq client passes the `Gripper` conformance suite against its simulator, on
//! Modbus RTU over TCP (the UR tool forwarder's transport).

#![allow(clippy::unwrap_used)]

use std::sync::Arc;

use fastumi_core::testing::conformance::{self, ConformanceOptions, Subject};
use fastumi_core::{MonotonicClock, Result};
use fastumi_robotiq::sim::serve_rtu_tcp;
use fastumi_robotiq::{
    RobotiqConfig, RobotiqGripper, RobotiqSim, RobotiqSimSettings, Transport, robotiq_2f85,
};
use tokio::net::TcpListener;

/// Stops the simulator's server task with the subject.
struct Server(tokio::task::JoinHandle<()>);

impl Drop for Server {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// A fresh simulator served on a free port and a client of it; the stall injector makes the
/// simulated gripper stop answering.
async fn fresh() -> Result<Subject<RobotiqGripper>> {
    let clock = Arc::new(MonotonicClock::new());
    let sim = RobotiqSim::new(RobotiqSimSettings::fast(), clock.clone());
    let listener = TcpListener::bind("127.0.0.1:0")
        .await
        .map_err(|e| fastumi_core::Error::io("binding", "127.0.0.1:0", e))?;
    let address = listener
        .local_addr()
        .map_err(|e| fastumi_core::Error::io("reading the address of", "127.0.0.1:0", e))?
        .to_string();
    let served = sim.clone();
    let server = tokio::spawn(async move {
        let _ = serve_rtu_tcp(listener, served, std::future::pending()).await;
    });
    let mut config = RobotiqConfig::new(Transport::RtuTcp, &address);
    config.reply_timeout_s = 0.3;
    config.activation_timeout_s = 2.0;
    config.poll_period_s = 0.005;
    let gripper = RobotiqGripper::with_profile(config, robotiq_2f85()?, clock)?;
    Ok(Subject::new(gripper)
        .keeping(Server(server))
        .with_stall(move || sim.set_silent(true)))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_robotiq_client_conforms_to_the_gripper_suite() {
    conformance::gripper(fresh, &ConformanceOptions::default())
        .await
        .assert_passed();
}
