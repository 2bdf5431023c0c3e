#![allow(clippy::unwrap_used)]
//! `export_mcap` read back by the Python `mcap` reader, every schema and count checked.

mod common;

use std::collections::BTreeMap;

use common::{sim_episode, tmp};
use fastumi_export::{McapOptions, export_mcap};
use fastumi_integration_tests::{python_with, run_python};
use fastumi_sdk::episode::{QposLayout, Table, TrackerStream, WriteOptions, write_episode};
use serde_json::json;

const VALIDATE: &str = include_str!("validate_mcap.py");

fn check(path: &std::path::Path, want: &BTreeMap<String, (String, u64)>) {
    let Some(py) = python_with(&["mcap"]) else {
        return;
    };
    let want: BTreeMap<&String, serde_json::Value> =
        want.iter().map(|(t, (s, n))| (t, json!([s, n]))).collect();
    let o = run_python(
        &py,
        VALIDATE,
        &[
            &path.display().to_string(),
            &serde_json::to_string(&want).unwrap(),
        ],
    );
    assert!(o.contains("mcap ok"), "{o}");
}

#[test]
fn a_raw_episode_becomes_images_poses_width_and_quality_logs() {
    let dir = tmp("mcap-raw");
    let path = dir.join("episode_0.hdf5");
    let mut ep = sim_episode(&path, 8, 0.5, true);
    // A full-rate stream, two re-filled stretches and a quality report with one flag.
    ep.tracker = Some(TrackerStream {
        time_s: (0..20).map(|i| i as f64 / 50.0).collect(),
        poses: (0..20).map(|_| fastumi_sdk::Pose::identity()).collect(),
        confidence: vec![3; 20],
    });
    ep.pose_filled = vec![0, 1, 1, 0, 0, 1, 0, 0];
    ep.meta.quality = Some(json!({"passed": false, "failures": ["too fast"],
        "flags": [{"kind": "speed", "start_s": 0.1, "end_s": 0.2, "peak": 2.0, "limit": 1.5}]}));
    write_episode(
        &path,
        &ep,
        &WriteOptions {
            fsync: false,
            ..Default::default()
        },
    )
    .unwrap();
    let out = dir.join("episode_0.mcap");
    let s = export_mcap(
        &path,
        &out,
        &McapOptions {
            frames: fastumi_sdk::sim::sim_rig_frames(),
            ..Default::default()
        },
    )
    .unwrap();
    let want: BTreeMap<String, (String, u64)> = [
        ("/camera/front", "foxglove.CompressedImage", 8),
        // base -> tracker_world once, then tracker_world -> tracker and base -> tcp per step.
        ("/tf", "foxglove.FrameTransform", 1 + 2 * 8),
        ("/tracker/pose", "foxglove.PoseInFrame", 8),
        ("/tracker/raw", "foxglove.PoseInFrame", 20),
        ("/tcp/pose", "foxglove.PoseInFrame", 8),
        ("/gripper/width", "fastumi.GripperWidth", 8),
        // Two re-filled stretches, one flag, the verdict.
        ("/quality", "foxglove.Log", 4),
    ]
    .iter()
    .map(|(t, s, n)| (t.to_string(), (s.to_string(), *n)))
    .collect();
    let counts: BTreeMap<String, u64> = want.iter().map(|(t, (_, n))| (t.clone(), *n)).collect();
    assert_eq!(s.topics, counts);
    assert!(
        export_mcap(&path, &out, &McapOptions::default()).is_err(),
        "never overwrites"
    );
    check(&out, &want);
}

#[test]
fn a_converted_joint_episode_gives_joint_states() {
    let dir = tmp("mcap-joint");
    let path = dir.join("episode_0.hdf5");
    let mut ep = sim_episode(&path, 5, 0.5, false);
    let rows: Vec<f64> = (0..5)
        .flat_map(|i| [0.1 * i as f64, -0.2, 0.3, 0.0, 0.5, 1.0, 0.4])
        .collect();
    ep.qpos = Table::new(7, QposLayout::JointsGripper, rows).unwrap();
    ep.action = ep.qpos.clone();
    ep.meta.attrs.insert(
        "joint_names".into(),
        fastumi_sdk::episode::AttrValue::Text("j1,j2,j3,j4,j5,j6".into()),
    );
    write_episode(
        &path,
        &ep,
        &WriteOptions {
            fsync: false,
            ..Default::default()
        },
    )
    .unwrap();
    let out = dir.join("joint.mcap");
    let s = export_mcap(&path, &out, &McapOptions::default()).unwrap();
    let want: BTreeMap<String, (String, u64)> = [
        ("/camera/front", "foxglove.CompressedImage", 5),
        ("/joint_states", "fastumi.JointState", 5),
    ]
    .iter()
    .map(|(t, s, n)| (t.to_string(), (s.to_string(), *n)))
    .collect();
    assert_eq!(s.topics.len(), 2, "{:?}", s.topics);
    check(&out, &want);
}

#[test]
fn an_episode_whose_lengths_disagree_is_refused_by_name() {
    let dir = tmp("mcap-bad");
    let path = dir.join("episode_9.hdf5");
    common::malformed_episode(&path, Some(3), 5);
    let out = dir.join("bad.mcap");
    let e = export_mcap(&path, &out, &McapOptions::default()).unwrap_err();
    assert!(
        e.to_string().contains("episode_9.hdf5") && e.to_string().contains("5 rows for 3 frames"),
        "{e}"
    );
    assert!(!out.exists());
}
