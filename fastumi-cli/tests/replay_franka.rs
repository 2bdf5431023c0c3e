//! `fastumi replay --robot fr3 --arm franka` end to end against franka-sim: a simulated raw
//! recording converted for the FR3 (`fastumi convert --robot franka_fr3` with the FR3 rig's
//! frames and the Hand's TCP), replayed on franka-sim through the execution loop with the
//! Franka Hand; every command the robot received within the limits. Skips loudly without
//! franka-sim (`FASTUMI_FRANKA_PYTHON`), fails under CI.

#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};

use fastumi_franka::sim::{FrankaSim, FrankaSimOptions, python_or_skip};
use fastumi_sdk::episode::{
    ChannelOrder, Episode, GripperTrack, ImageStack, WriteOptions, write_episode,
};
use fastumi_sdk::geometry::Pose;
use fastumi_sdk::sim::{Scenario, ScenarioConfig};

fn tmp(name: &str) -> PathBuf {
    common::scratch("replay-franka", name)
}

/// `fastumi ARGS` in the test's own working directory.
fn fastumi(args: &[&str]) -> (bool, String, String) {
    common::fastumi(args, Path::new("."))
}

/// A raw recording of the simulated scenario at 20 Hz, as the recorder writes it.
fn raw_episode(path: &Path, seconds: f64) {
    let s = Scenario::new(ScenarioConfig::default());
    let n = (seconds * 20.0) as usize + 1;
    let t: Vec<f64> = (0..n).map(|k| k as f64 / 20.0).collect();
    let poses: Vec<Pose> = t.iter().map(|&t| s.pose_at(t)).collect();
    let mut images = ImageStack::new(2, 2, ChannelOrder::Bgr);
    for _ in 0..n {
        images.push(&[0u8; 12]).unwrap();
    }
    let mut ep = Episode::from_poses(images, &poses, t.clone());
    ep.gripper = Some(GripperTrack {
        width_m: t.iter().map(|&t| s.gripper_width_at(t).min(0.08)).collect(),
        detection: vec![3; n],
        source: "simulation".into(),
    });
    write_episode(path, &ep, &WriteOptions::default()).unwrap();
}

#[test]
fn a_converted_fr3_episode_replays_on_franka_sim_within_every_limit() {
    let Some(python) = python_or_skip("fastumi replay --arm franka") else {
        return;
    };
    let dir = tmp("converted");
    let raw = dir.join("raw");
    std::fs::create_dir_all(&raw).unwrap();
    raw_episode(&raw.join("episode_0.hdf5"), 3.0);
    let rig = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/rigs/fr3-franka-hand.toml"
    );
    let tcp = dir.join("tcp");
    let (ok, out, err) = fastumi(&[
        "convert",
        raw.to_str().unwrap(),
        "--robot",
        "franka_fr3",
        "--to",
        "tcp",
        "--rig",
        rig,
        "--tcp-offset-m",
        "0.1034",
        "--gripper-max-width-m",
        "0.08",
        "--out",
        tcp.to_str().unwrap(),
    ]);
    assert!(ok, "convert failed:\n{out}\n{err}");

    let sim = FrankaSim::start(&FrankaSimOptions::new(python)).unwrap();
    let (ok, out, err) = fastumi(&[
        "replay",
        tcp.join("episode_0.hdf5").to_str().unwrap(),
        "--robot",
        "fr3",
        "--gripper",
        "franka-hand",
        "--arm",
        "franka",
        "--address",
        &sim.robot_address,
        "--realtime",
        "ignore",
        "--hand-address",
        &sim.gripper_address,
        "--json",
    ]);
    assert!(ok, "replay failed:\n{out}\n{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(
        v["execution"]["fault"].is_null(),
        "{}",
        v["execution"]["fault"]
    );
    // The episode (3 s) and the approach ran in robot time.
    assert!(
        v["execution"]["duration_s"].as_f64().unwrap() > 3.0,
        "{out}"
    );
    for (i, what) in ["velocity", "acceleration", "jerk"].iter().enumerate() {
        let r = v["command_peak_ratio"][i].as_f64().unwrap();
        assert!(r > 0.0 && r <= 1.0 + 1e-6, "{what} at {r} of its limit");
    }
    assert_eq!(v["underruns"].as_u64(), Some(0), "{out}");
    assert!(
        v["execution"]["gripper_commands"].as_u64().unwrap() >= 1,
        "{out}"
    );
    // Tracking: the commanded TCP follows the compensated demonstration.
    let max_mm = v["tracking_mm"]["max"].as_f64().unwrap();
    assert!(max_mm < 25.0, "tracking max {max_mm} mm");
    let _ = std::fs::remove_dir_all(&dir);
}
