//! Each example's logic against the simulators, so the examples cannot rot: the same
//! library functions the binaries call, with short episodes.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use fastumi_examples::handheld::{RecordArgs, record};
use fastumi_examples::{GripperChoice, ReplayArgs, ReplayOutcome, ur5e, xarm6};
use fastumi_sdk::ErrorKind;

fn short(gripper: GripperChoice) -> ReplayArgs {
    ReplayArgs {
        gripper,
        seconds: 1.0,
        ..Default::default()
    }
}

/// The loop ran, every command stayed within the model's limits (the executor's own peak
/// ratios), the arm simulator accepted the set-points and the gripper was commanded.
fn check(outcome: &ReplayOutcome, profile: &str) {
    let r = &outcome.report;
    assert_eq!(outcome.profile.name, profile);
    assert!(r.cycles > 50, "{} cycles", r.cycles);
    assert!(r.fault.is_none(), "{:?}", r.fault);
    for (what, ratio) in ["velocity", "acceleration", "jerk"]
        .iter()
        .zip(r.peak_ratio)
    {
        assert!(
            ratio > 0.0 && ratio <= 1.0 + 1e-6,
            "{what} at {ratio} of its limit"
        );
    }
    assert!(
        r.gripper_commands >= 2,
        "{} gripper commands",
        r.gripper_commands
    );
    let sim = outcome.sim.as_ref().unwrap();
    assert!(
        sim.setpoints as f64 >= r.cycles as f64 * 0.5,
        "{sim:?} vs {} cycles",
        r.cycles
    );
    assert_eq!(sim.limit_violations.unwrap_or(0), 0);
    if let Some(w) = sim.final_gripper_width_m {
        assert!((0.0..=outcome.profile.max_width_m).contains(&w), "{w}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn xarm6_replay_runs_with_each_gripper_on_the_simulators() {
    let o = xarm6::replay(&short(GripperChoice::Sim)).await.unwrap();
    check(&o, "xarm-gripper");
    // The xArm Gripper behind the simulator's code 124, on the arm's connection.
    let o = xarm6::replay(&short(GripperChoice::Xarm)).await.unwrap();
    check(&o, "xarm-gripper");
    assert!(o.sim.as_ref().unwrap().final_gripper_width_m.is_some());
    // A Robotiq on the tool RS-485 through code 124: the Robotiq simulator whose requests
    // are counted sits on the xArm simulator's tool bus, reachable no other way.
    let o = xarm6::replay(&short(GripperChoice::Robotiq)).await.unwrap();
    check(&o, "robotiq-2f85");
    assert!(o.sim.as_ref().unwrap().gripper_requests.unwrap() > 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ur5e_replay_runs_with_each_gripper_it_supports_on_the_simulators() {
    let o = ur5e::replay(&short(GripperChoice::Sim)).await.unwrap();
    check(&o, "robotiq-2f85");
    // A Robotiq through the URCap socket.
    let o = ur5e::replay(&short(GripperChoice::Robotiq)).await.unwrap();
    check(&o, "robotiq-2f85");
    assert!(o.sim.as_ref().unwrap().gripper_requests.unwrap() > 2);
    let e = ur5e::replay(&short(GripperChoice::Xarm)).await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Config, "{e}");
    assert!(e.to_string().contains("RS-485"), "{e}");
}

/// `--gripper-serial` drives a Robotiq on a serial port, with the simulated arms too: here
/// the Robotiq simulator served on a pseudo-terminal stands in for an RS-485 adapter.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robotiq_on_a_serial_port_is_driven_with_each_simulated_arm() {
    use fastumi_robotiq::sim::{PtyServer, RobotiqSim, RobotiqSimSettings};
    let clock: std::sync::Arc<dyn fastumi_sdk::Clock> =
        std::sync::Arc::new(fastumi_sdk::MonotonicClock::new());
    let sim = RobotiqSim::new(RobotiqSimSettings::fast(), clock);
    let pty = PtyServer::start(sim.clone()).unwrap();
    let args = ReplayArgs {
        gripper_serial: Some(pty.path().to_string()),
        ..short(GripperChoice::Robotiq)
    };
    let o = xarm6::replay(&args).await.unwrap();
    check(&o, "robotiq-2f85");
    let after_xarm = sim.requests();
    assert!(after_xarm > 2, "{after_xarm} requests on the pty");
    // No Robotiq simulator of the example's own was started.
    assert_eq!(o.sim.as_ref().unwrap().gripper_requests, None);
    let o = ur5e::replay(&args).await.unwrap();
    check(&o, "robotiq-2f85");
    assert!(sim.requests() > after_xarm + 2);
}

#[test]
fn replay_arguments_parse_and_refuse_mistakes() {
    let a = ReplayArgs::parse(
        [
            "--gripper",
            "robotiq",
            "--host",
            "10.0.0.2",
            "--seconds",
            "2",
        ]
        .map(String::from),
        GripperChoice::Xarm,
    )
    .unwrap();
    assert_eq!(a.gripper, GripperChoice::Robotiq);
    assert_eq!(a.host.as_deref(), Some("10.0.0.2"));
    assert_eq!(a.seconds, 2.0);
    assert_eq!(
        ReplayArgs::parse([], GripperChoice::Xarm).unwrap().gripper,
        GripperChoice::Xarm
    );
    let e = ReplayArgs::parse(["--gripper", "hand"].map(String::from), GripperChoice::Sim);
    assert!(e.unwrap_err().contains("xarm, robotiq or sim"));
    assert!(ReplayArgs::parse(["--rate-hz", "0"].map(String::from), GripperChoice::Sim).is_err());
    assert!(ReplayArgs::parse(["--host"].map(String::from), GripperChoice::Sim).is_err());
    let a = ReplayArgs::parse(
        ["--gripper-serial", "/dev/ttyUSB0"].map(String::from),
        GripperChoice::Robotiq,
    )
    .unwrap();
    assert_eq!(a.gripper_serial.as_deref(), Some("/dev/ttyUSB0"));
    let both = ReplayArgs::parse(
        [
            "--gripper-serial",
            "/dev/ttyUSB0",
            "--gripper-address",
            "10.0.0.3:502",
        ]
        .map(String::from),
        GripperChoice::Robotiq,
    );
    assert!(both.unwrap_err().contains("not both"));
    let not_robotiq = ReplayArgs::parse(
        ["--gripper-serial", "/dev/ttyUSB0"].map(String::from),
        GripperChoice::Xarm,
    );
    assert!(not_robotiq.unwrap_err().contains("--gripper robotiq"));
}

#[test]
fn a_serial_port_that_does_not_exist_is_named_in_the_error() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let args = ReplayArgs {
        gripper_serial: Some("/dev/fastumi-no-such-port".into()),
        ..short(GripperChoice::Robotiq)
    };
    let e = rt.block_on(xarm6::replay(&args)).unwrap_err();
    assert!(e.to_string().contains("/dev/fastumi-no-such-port"), "{e}");
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fastumi-examples-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn handheld_record_writes_episodes_from_a_rig_file() {
    let dir = scratch("record");
    let rig = dir.join("rig.toml");
    std::fs::write(
        &rig,
        "name = \"small\"\n[scenario]\nseed = 3\n[tracker]\nbackend = \"sim\"\n\
         [camera]\nbackend = \"sim\"\n[camera.settings]\nwidth = 64\nheight = 48\nrate_hz = 30.0\n",
    )
    .unwrap();
    let args = RecordArgs::parse(
        [
            "--rig",
            rig.to_str().unwrap(),
            "--out",
            dir.join("eps").to_str().unwrap(),
            "--episodes",
            "2",
            "--duration-s",
            "1",
        ]
        .map(String::from),
    )
    .unwrap();
    let mut events = 0;
    let report = record(&args, &mut |_| events += 1).unwrap();
    assert!(report.ended_by.is_none(), "{:?}", report.ended_by);
    assert_eq!(report.episodes.len(), 2);
    assert!(
        report.episodes.iter().all(|e| e.complete && e.steps >= 8),
        "{:?}",
        report.episodes.iter().map(|e| e.steps).collect::<Vec<_>>()
    );
    assert_eq!(report.writes.len(), 2);
    for w in &report.writes {
        assert!(w.error.is_none(), "{:?}", w.error);
        assert!(
            std::fs::metadata(&w.path).unwrap().len() > 1000,
            "{}",
            w.path.display()
        );
    }
    assert!(events >= 4);
    // A rig with a hardware camera is refused, not half-recorded.
    let hw = dir.join("hw.toml");
    std::fs::write(
        &hw,
        "name = \"hw\"\n[tracker]\nbackend = \"sim\"\n[camera]\nbackend = \"gopro\"\n",
    )
    .unwrap();
    let args = RecordArgs {
        rig: Some(hw),
        ..args
    };
    let e = record(&args, &mut |_| {}).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Unsupported, "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fr3_replay_runs_with_the_franka_hand_on_franka_sim() {
    if fastumi_franka::sim::python_or_skip("fr3_replay on franka-sim").is_none() {
        return;
    }
    let args = fastumi_examples::fr3::Fr3Args {
        seconds: 1.0,
        ..Default::default()
    };
    let o = fastumi_examples::fr3::replay(&args).await.unwrap();
    check(&o, "franka-hand");
}

#[test]
fn fr3_arguments_parse_and_refuse_mistakes() {
    use fastumi_examples::fr3::Fr3Args;
    let a = Fr3Args::parse(["--gripper", "sim", "--host", "172.16.0.2"].map(String::from)).unwrap();
    assert!(!a.hand);
    assert_eq!(a.host.as_deref(), Some("172.16.0.2"));
    assert!(Fr3Args::parse(["--gripper", "robotiq"].map(String::from)).is_err());
    assert!(Fr3Args::parse(["--seconds", "0"].map(String::from)).is_err());
}
