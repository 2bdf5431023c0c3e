//! `fastumi replay` end to end on a simulated raw recording: figures as JSON, plots, and a
//! demonstration out of reach refused before anything moves.

#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};

use fastumi_sdk::episode::{
    ChannelOrder, Episode, GripperTrack, ImageStack, WriteOptions, write_episode,
};
use fastumi_sdk::geometry::Pose;
use fastumi_sdk::sim::{Scenario, ScenarioConfig};

fn tmp(name: &str) -> PathBuf {
    common::scratch("replay-cli", name)
}

/// `fastumi ARGS` in the test's own working directory.
fn fastumi(args: &[&str]) -> (bool, String, String) {
    common::fastumi(args, Path::new("."))
}

/// A raw recording of the simulated scenario at 20 Hz (tiny images: the replay does not
/// look at them), with its gripper widths.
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
        width_m: t.iter().map(|&t| s.gripper_width_at(t)).collect(),
        detection: vec![3; n],
        source: "simulation".into(),
    });
    write_episode(path, &ep, &WriteOptions::default()).unwrap();
}

const SIM_RIG: &str = r#"
[frames]
delta_c2g_m = [0.0, -0.14565, -0.1586]
tracker_to_gripper_rpy_rad = [3.141592653589793, 0.0, 1.5707963267948966]
start_xyz_m = [0.49643, -0.00588, 0.35984]
start_rpy_rad = [3.1406, -1.5708, 0.0]
"#;

#[test]
fn replay_reports_tracking_peaks_and_compute_as_json_and_writes_plots() {
    let dir = tmp("json");
    let ep = dir.join("episode_0.hdf5");
    raw_episode(&ep, 2.0);
    let rig = dir.join("rig.toml");
    std::fs::write(&rig, SIM_RIG).unwrap();
    let plots = dir.join("plots");
    let (ok, out, err) = fastumi(&[
        "replay",
        ep.to_str().unwrap(),
        "--robot",
        "xarm6",
        "--rig",
        rig.to_str().unwrap(),
        "--plot",
        plots.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "{out}\n{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let r = &v["report"];
    assert_eq!(r["robot"], "xarm6");
    assert!(r["execution"]["fault"].is_null(), "{r}");
    assert!(r["execution"]["cycles"].as_u64().unwrap() > 400, "{r}");
    let p50 = r["tracking_mm"]["p50"].as_f64().unwrap();
    let max = r["tracking_mm"]["max"].as_f64().unwrap();
    // Sane figures, not a tracking target (the SDK tests hold those).
    assert!(p50 > 0.0 && p50 < 15.0 && max >= p50, "{r}");
    for ratio in r["execution"]["peak_ratio"].as_array().unwrap() {
        assert!(ratio.as_f64().unwrap() <= 1.0 + 1e-6, "{r}");
    }
    assert_eq!(r["joints"].as_array().unwrap().len(), 6);
    assert!(r["execution"]["compute_us"]["p99"].as_f64().unwrap() > 0.0);
    let files = v["plots"].as_array().unwrap();
    assert_eq!(files.len(), 3);
    for f in files {
        let f = Path::new(f.as_str().unwrap());
        assert!(
            std::fs::metadata(f).unwrap().len() > 1000,
            "{}",
            f.display()
        );
    }
    // The tables name the same figures.
    let (ok, out, err) = fastumi(&[
        "replay",
        ep.to_str().unwrap(),
        "--robot",
        "xarm6",
        "--rig",
        rig.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("tracking") && out.contains("joint6"), "{out}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_recording_read_with_frames_that_put_it_out_of_reach_is_refused() {
    let dir = tmp("reach");
    let ep = dir.join("episode_0.hdf5");
    raw_episode(&ep, 3.0);
    // Default frames: the public FastUMI constants, whose mount is not the simulated one.
    let (ok, out, err) = fastumi(&["replay", ep.to_str().unwrap(), "--robot", "xarm6"]);
    assert!(!ok, "{out}");
    assert!(err.contains("leaves the arm's reach"), "{err}");
    // An unknown robot is a clear error too.
    let (ok, _, err) = fastumi(&["replay", ep.to_str().unwrap(), "--robot", "nope"]);
    assert!(!ok && err.contains("nope"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
