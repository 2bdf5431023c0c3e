//! `fastumi run` end to end on the simulated xArm 6: a local ONNX model, an openpi-protocol
//! server (the Python peer built on openpi-client, `$FASTUMI_OPENPI_PYTHON`), and the
//! refusals that come before anything moves.

#![allow(clippy::unwrap_used)]

mod common;

use common::fastumi;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    common::scratch("run-cli", name)
}

/// Real-time runs on a CI machine shared with other builds: a cycle may start tens of ms
/// late without that being what these tests check (the loop's own tests check deadlines).
fn relaxed_loop(dir: &Path) -> String {
    let p = dir.join("execution.toml");
    std::fs::write(&p, "[safety]\ndeadline_tolerance_periods = 250.0\n").unwrap();
    p.display().to_string()
}

/// The run's JSON report, checked to have run clean on the xArm 6 with `min_chunks` chunks
/// at least.
fn assert_clean_run(ok: bool, stdout: &str, stderr: &str, min_chunks: u64) -> serde_json::Value {
    assert_clean_run_on("xarm6", ok, stdout, stderr, min_chunks)
}

fn assert_clean_run_on(
    robot: &str,
    ok: bool,
    stdout: &str,
    stderr: &str,
    min_chunks: u64,
) -> serde_json::Value {
    assert!(ok, "stdout:\n{stdout}\nstderr:\n{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout).unwrap();
    let e = &v["report"]["execution"];
    assert!(e["fault"].is_null(), "{}", e["fault"]);
    assert!(e["chunks"].as_u64().unwrap() >= min_chunks, "{e}");
    assert_eq!(v["report"]["robot"], robot);
    for r in e["peak_ratio"].as_array().unwrap() {
        assert!(r.as_f64().unwrap() <= 1.0 + 1e-6, "{e}");
    }
    v
}

/// FastUMI's start pose on `robot` with `gripper`'s TCP, as joints.
fn start_joints(robot: fastumi_sdk::ArmModel, gripper: &str) -> Vec<f64> {
    let profile = fastumi_sdk::GripperProfile::by_name(gripper).unwrap();
    fastumi_policy::session::default_start_joints(&robot, &profile).unwrap()
}

/// A runtime for the device simulators a test serves on loopback.
fn simulator_runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap()
}

/// `fastumi run` of the committed demo model for 2 s on `rig` (default: the all-simulated
/// rig), JSON report, with `args`.
fn run_demo(dir: &Path, rig: Option<&Path>, args: &[&str]) -> (bool, String, String) {
    let onnx = dir.join("demo_policy.onnx");
    std::fs::write(&onnx, fastumi_policy::DEMO_POLICY_ONNX).unwrap();
    let loop_config = relaxed_loop(dir);
    let mut all = vec!["run", "--policy", onnx.to_str().unwrap()];
    if let Some(rig) = rig {
        all.extend(["--rig", rig.to_str().unwrap()]);
    }
    all.extend([
        "--duration",
        "2",
        "--execution-config",
        &loop_config,
        "--json",
    ]);
    all.extend_from_slice(args);
    fastumi(&all, dir)
}

/// The largest joint travel (rad) from `start` to `now`.
fn travel(now: &[f64], start: &[f64]) -> f64 {
    now.iter()
        .zip(start)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

#[test]
fn an_onnx_model_drives_the_simulated_xarm6() {
    let dir = tmp("onnx");
    let (ok, out, err) = run_demo(&dir, None, &[]);
    let v = assert_clean_run(ok, &out, &err, 5);
    assert!(v["report"]["inferences"].as_u64().unwrap() >= 5);
}

#[test]
fn an_openpi_server_drives_the_simulated_xarm6_with_camera_images() {
    let Some(python) = fastumi_policy::interop::python_from(
        "FASTUMI_OPENPI_PYTHON",
        &["openpi_client", "websockets"],
    ) else {
        return;
    };
    let dir = tmp("openpi");
    // A small simulated camera keeps real-time rendering cheap on a loaded machine.
    let rig = dir.join("rig.toml");
    std::fs::write(
        &rig,
        "name = \"run-test\"\n[camera]\nbackend = \"sim\"\n[camera.settings]\nwidth = 640\nheight = 360\nrate_hz = 30.0\nformat = \"bgr8\"\n",
    )
    .unwrap();
    // Each chunk moves 2 mm per step along x from where the arm is.
    let server = fastumi_policy::interop::openpi_server(
        &python,
        &["--mode", "chunk", "--horizon", "10", "--step", "0.002"],
    );
    let url = format!("ws://127.0.0.1:{}", server.port);
    let (ok, out, err) = fastumi(
        &[
            "run",
            "--policy",
            &url,
            "--rig",
            rig.to_str().unwrap(),
            "--duration",
            "2",
            "--execution-config",
            &relaxed_loop(&dir),
            "--json",
        ],
        &dir,
    );
    let v = assert_clean_run(ok, &out, &err, 3);
    assert!(
        v["report"]["tracking_mm"]["p50"].as_f64().unwrap() < 10.0,
        "{v}"
    );

    // The server's error stops the arm, named.
    let failing = fastumi_policy::interop::openpi_server(&python, &["--mode", "error"]);
    let url = format!("ws://127.0.0.1:{}", failing.port);
    let (ok, out, err) = fastumi(
        &[
            "run",
            "--policy",
            &url,
            "--rig",
            rig.to_str().unwrap(),
            "--duration",
            "2",
            "--execution-config",
            &relaxed_loop(&dir),
            "--json",
        ],
        &dir,
    );
    assert!(!ok, "{out}");
    let v: serde_json::Value =
        serde_json::from_str(&out).unwrap_or_else(|_| panic!("{out}\n{err}"));
    let fault = v["report"]["execution"]["fault"].as_str().unwrap();
    assert!(
        fault.contains("reported an error") && fault.contains("ValueError"),
        "{fault}"
    );
}

#[test]
fn a_missing_model_or_one_with_other_inputs_is_refused_before_anything_moves() {
    let dir = tmp("refused");
    let (ok, _, err) = fastumi(
        &["run", "--policy", "missing.onnx", "--duration", "1"],
        &dir,
    );
    assert!(!ok);
    assert!(
        err.contains("missing.onnx") && err.contains("no such file"),
        "{err}"
    );
    let model = dir.join("demo_policy.onnx");
    std::fs::write(&model, fastumi_policy::DEMO_POLICY_ONNX).unwrap();
    let cfg = dir.join("policy.toml");
    std::fs::write(&cfg, "rate_hz = 10.0\n[state]\nkey = \"obs\"\nparts = [\"tcp\", \"gripper\"]\n[action]\nlayout = \"tcp\"\n").unwrap();
    let (ok, out, err) = fastumi(
        &[
            "run",
            "--policy",
            model.to_str().unwrap(),
            "--policy-config",
            cfg.to_str().unwrap(),
            "--duration",
            "1",
        ],
        &dir,
    );
    assert!(!ok);
    assert!(
        err.contains("\"obs\"") && err.contains("\"state\""),
        "{err}"
    );
    // Nothing ran: no report.
    assert!(!out.contains("cycles"), "{out}");
}

#[test]
fn a_rig_naming_the_xarm_backend_drives_the_xarm_controller_simulator() {
    use fastumi_sdk::sim::SimArmConfig;
    use fastumi_xarm::sim::{XArmSimConfig, XArmSimulator};
    let model = fastumi_sdk::kinematics::robots::xarm6();
    let start = start_joints(model.clone(), "xarm-gripper");
    let rt = simulator_runtime();
    // The controller simulator on loopback, speaking the xArm wire protocol; the arm
    // starts at FastUMI's start pose, where the demo policy's goal is 8 cm away.
    let sim = rt
        .block_on(XArmSimulator::start(
            XArmSimConfig {
                arm: SimArmConfig {
                    initial_joints: Some(start.clone()),
                    ..Default::default()
                },
                ..XArmSimConfig::any_ports()
            },
            model,
            fastumi_sdk::MonotonicClock::new(),
        ))
        .unwrap();
    let a = sim.addrs();
    let dir = tmp("xarm");
    let rig = dir.join("rig.toml");
    std::fs::write(
        &rig,
        format!(
            "name = \"run-xarm\"\n[camera]\nbackend = \"sim\"\n\
             [arm]\nbackend = \"xarm\"\n[arm.settings]\nhost = \"127.0.0.1\"\nmodel = \"xarm6\"\n\
             command_port = {}\nreport_port = {}\nreport_slack_periods = 49.0\n\
             [gripper]\nbackend = \"xarm-gripper\"\n",
            a.command.port(),
            a.real.port()
        ),
    )
    .unwrap();
    let (ok, out, err) = run_demo(&dir, Some(&rig), &[]);
    let v = assert_clean_run(ok, &out, &err, 5);
    assert!(
        v["report"]["execution"]["gripper_commands"]
            .as_u64()
            .unwrap()
            >= 1,
        "{v}"
    );
    // The simulated controller's own joints moved: the commands went over the wire.
    let now = sim.arm_probe().positions();
    assert!(travel(&now, &start) > 0.01, "joints {now:?} from {start:?}");

    // A backend `fastumi run` cannot drive is refused by name before anything connects.
    std::fs::write(
        &rig,
        "name = \"run-ur\"\n[camera]\nbackend = \"sim\"\n[arm]\nbackend = \"kuka\"\n",
    )
    .unwrap();
    let (ok, _, err) = run_demo(&dir, Some(&rig), &[]);
    assert!(!ok);
    assert!(
        err.contains("\"kuka\"") && err.contains("fastumi run"),
        "{err}"
    );
    drop(rt);
}

#[test]
fn a_rig_naming_ur_and_robotiq_drives_their_simulators() {
    use fastumi_robotiq::{RobotiqSim, RobotiqSimSettings};
    use fastumi_sdk::sim::SimArmConfig;
    use fastumi_ur::sim::{UrSimConfig, UrSimulator};
    let start = start_joints(fastumi_sdk::kinematics::robots::ur5e(), "robotiq-2f85");
    let rt = simulator_runtime();
    // The UR controller simulator (RTDE, script interfaces) and a Robotiq 2F-85 behind its
    // URCap socket, both on loopback; the arm starts at FastUMI's start pose.
    let ur = rt
        .block_on(UrSimulator::start(UrSimConfig {
            arm: SimArmConfig {
                initial_joints: Some(start.clone()),
                ..Default::default()
            },
            ..UrSimConfig::ephemeral()
        }))
        .unwrap();
    let gripper = RobotiqSim::new(
        RobotiqSimSettings::fast(),
        std::sync::Arc::new(fastumi_sdk::MonotonicClock::new()),
    );
    let listener = rt
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .unwrap();
    let urcap = listener.local_addr().unwrap();
    rt.spawn(fastumi_robotiq::sim::serve_urcap(
        listener,
        gripper.clone(),
        std::future::pending(),
    ));
    let a = ur.addrs();
    let dir = tmp("ur");
    let rig = dir.join("rig.toml");
    let rig_text = format!(
        "name = \"run-ur\"\n[camera]\nbackend = \"sim\"\n\
         [arm]\nbackend = \"ur\"\n[arm.settings]\nhost = \"127.0.0.1\"\n\
         rtde_port = {}\nscript_port = {}\nstream_slack_periods = 200.0\n\
         [gripper]\nbackend = \"robotiq\"\n[gripper.settings]\ntransport = \"urcap\"\n\
         address = \"{urcap}\"\n",
        a.rtde.port(),
        a.realtime.port()
    );
    std::fs::write(&rig, &rig_text).unwrap();
    let run = |robot: &str, gripper: &str| {
        run_demo(&dir, Some(&rig), &["--robot", robot, "--gripper", gripper])
    };
    // The loop must plan with the arm's own model and the gripper's own profile.
    let (ok, _, err) = run("xarm6", "robotiq-2f85");
    assert!(!ok);
    assert!(err.contains("--robot ur5e"), "{err}");
    let (ok, _, err) = run("ur5e", "xarm-gripper");
    assert!(!ok);
    assert!(err.contains("--gripper robotiq-2f85"), "{err}");

    let (ok, out, err) = run("ur5e", "robotiq-2f85");
    let v = assert_clean_run_on("ur5e", ok, &out, &err, 5);
    assert!(
        v["report"]["execution"]["gripper_commands"]
            .as_u64()
            .unwrap()
            >= 1,
        "{v}"
    );
    // The commands went over the wire: the controller's joints moved, the gripper was
    // asked to move.
    let status = rt.block_on(ur.status());
    assert!(
        travel(&status.q, &start) > 0.01,
        "joints {:?} from {start:?}",
        status.q
    );
    assert_eq!(status.limit_violations, 0);
    assert!(gripper.requests() > 0);
    drop(rt);
}

#[test]
fn a_rig_naming_the_franka_drives_franka_sim_with_the_hand_on_robot_time() {
    use fastumi_franka::sim::{FrankaSim, FrankaSimOptions, python_or_skip};
    let Some(python) = python_or_skip("fastumi run on a Franka") else {
        return;
    };
    let sim = FrankaSim::start(&FrankaSimOptions::new(python)).unwrap();
    let dir = tmp("franka");
    let rig = dir.join("rig.toml");
    // franka-sim's settings (as `FrankaConfig::simulator`): no real-time kernel, a deeper
    // set-point pipeline and a longer state watchdog for a simulator sharing the cores.
    std::fs::write(
        &rig,
        format!(
            "name = \"run-fr3\"\n[camera]\nbackend = \"sim\"\n\
             [arm]\nbackend = \"franka\"\n[arm.settings]\naddress = \"{}\"\n\
             realtime = \"ignore\"\nsetpoint_lead_ms = 60\nstate_timeout_ms = 1500\n\
             [gripper]\nbackend = \"franka-hand\"\n[gripper.settings]\naddress = \"{}\"\n",
            sim.robot_address, sim.gripper_address
        ),
    )
    .unwrap();
    let (ok, out, err) = run_demo(
        &dir,
        Some(&rig),
        &["--robot", "fr3", "--gripper", "franka-hand"],
    );
    let v = assert_clean_run_on("franka_fr3", ok, &out, &err, 5);
    let e = &v["report"]["execution"];
    // A 1 ms loop on robot time (the run's policy time), the Hand commanded.
    assert!(
        (e["period_s"].as_f64().unwrap() - 0.001).abs() < 1e-9,
        "{e}"
    );
    assert!(e["duration_s"].as_f64().unwrap() >= 2.0, "{e}");
    assert!(e["gripper_commands"].as_u64().unwrap() >= 1, "{e}");
    eprintln!(
        "franka-sim: {} cycles, {} chunks, {} s of robot time, tracking p50 {} mm",
        e["cycles"], e["chunks"], e["duration_s"], v["report"]["tracking_mm"]["p50"]
    );
}
