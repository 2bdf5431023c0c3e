use std::path::PathBuf;

use nalgebra::{Translation3, UnitQuaternion};

use super::*;
use crate::error::ErrorKind;

pub(crate) fn scratch_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fastumi-episode-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub(crate) fn small_episode(n: usize, w: u32, h: u32) -> Episode {
    let mut images = ImageStack::new(w, h, ChannelOrder::Bgr);
    for i in 0..n {
        let frame: Vec<u8> = (0..(w * h * 3) as usize)
            .map(|k| ((k * 7 + i * 13) % 251) as u8)
            .collect();
        images.push(&frame).unwrap();
    }
    let poses: Vec<Pose> = (0..n)
        .map(|i| {
            Pose::from_parts(
                Translation3::new(0.01 * i as f64, 0.02, -0.003 * i as f64),
                UnitQuaternion::from_euler_angles(0.1, 0.02 * i as f64, -0.3),
            )
        })
        .collect();
    let times = (0..n).map(|i| i as f64 / 20.0).collect();
    let mut ep = Episode::from_poses(images, &poses, times);
    ep.frame_sequence = (0..n as i64).map(|i| 3 * i).collect();
    ep.pose_filled = vec![0; n];
    ep.meta.index = Some(4);
    ep.meta.tracker = Some(crate::device::DeviceInfo {
        backend: "sim".into(),
        ..Default::default()
    });
    ep.meta.sync = Some(serde_json::json!({"rate_hz": 20.0}));
    ep.tracker = Some(TrackerStream {
        time_s: vec![0.0, 0.005],
        poses: vec![Pose::identity(), poses[0]],
        confidence: vec![3, 2],
    });
    ep
}

#[test]
fn round_trip_keeps_every_field() {
    let dir = scratch_dir("roundtrip");
    let path = dir.join("episode_0.hdf5");
    let mut ep = small_episode(5, 32, 18);
    ep.set_gripper(vec![0.01, 0.02, 0.03, 0.04, 0.05], vec![3, 1, 0, 2, 3])
        .unwrap();
    ep.extra.insert(
        "marker_px".into(),
        Column::F64 {
            shape: vec![5, 2],
            data: (0..10).map(f64::from).collect(),
        },
    );
    write_episode(&path, &ep, &WriteOptions::default()).unwrap();
    assert!(!super::temp_path(&path).exists());
    let back = read_episode(&path).unwrap();
    assert_eq!(back.images, ep.images);
    assert_eq!(back.step_time_s, ep.step_time_s);
    assert_eq!(back.frame_sequence, ep.frame_sequence);
    assert_eq!(back.gripper, ep.gripper);
    assert_eq!(back.extra, ep.extra);
    assert_eq!(back.meta.index, Some(4));
    assert_eq!(back.meta.sync, ep.meta.sync);
    assert_eq!(back.meta.schema_version, SCHEMA_VERSION);
    assert!(back.meta.complete && !back.meta.sim);
    assert_eq!(back.qpos.layout, QposLayout::Pose);
    for (a, b) in back.poses().unwrap().iter().zip(ep.poses().unwrap()) {
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
        assert!(a.rotation.angle_to(&b.rotation) < 1e-9);
    }
    let t = back.tracker.unwrap();
    assert_eq!(t.confidence, vec![3, 2]);

    let reader = EpisodeReader::open(&path).unwrap();
    assert_eq!(reader.len(), 5);
    assert_eq!(reader.frame(3).unwrap(), ep.images.frame(3).unwrap());
    assert_eq!(reader.frame(5).unwrap_err().kind(), ErrorKind::InvalidData);
}

#[test]
fn rgb_and_resize_options_apply() {
    let dir = scratch_dir("options");
    let path = dir.join("e.hdf5");
    let ep = small_episode(2, 32, 18);
    let opts = WriteOptions {
        order: ChannelOrder::Rgb,
        resize: Some((16, 8)),
        compression: None,
        fsync: false,
    };
    write_episode(&path, &ep, &opts).unwrap();
    let r = EpisodeReader::open(&path).unwrap();
    assert_eq!((r.images().width, r.images().height), (16, 8));
    assert_eq!(r.images().order, ChannelOrder::Rgb);
    let f = r.frame(0).unwrap();
    let mut want = resize_bilinear(ep.images.frame(0).unwrap(), 32, 18, 16, 8);
    convert_order(&mut want, ChannelOrder::Bgr, ChannelOrder::Rgb);
    assert_eq!(f, want);
}

#[test]
fn converted_tables_keep_their_layout() {
    let dir = scratch_dir("converted");
    let path = dir.join("e.hdf5");
    let mut ep = small_episode(3, 16, 8);
    let joints = Table::new(
        7,
        QposLayout::JointsGripper,
        (0..21).map(f64::from).collect(),
    )
    .unwrap();
    ep.qpos = joints.clone();
    ep.action = joints.clone();
    write_episode(&path, &ep, &WriteOptions::default()).unwrap();
    let back = read_episode(&path).unwrap();
    assert_eq!(back.qpos, joints);
    assert!(back.poses().is_err());
}

#[test]
fn inconsistent_episodes_are_refused_before_writing() {
    let dir = scratch_dir("refuse");
    let path = dir.join("e.hdf5");
    let mut ep = small_episode(3, 16, 8);
    ep.step_time_s.pop();
    let e = write_episode(&path, &ep, &WriteOptions::default()).unwrap_err();
    assert!(e.to_string().contains("step_time_s"), "{e}");

    let mut ep = small_episode(3, 16, 8);
    if let Some(v) = ep.qpos.data.get_mut(8) {
        *v = f64::NAN;
    }
    let e = write_episode(&path, &ep, &WriteOptions::default()).unwrap_err();
    assert!(e.to_string().contains("row 1"), "{e}");

    let ep = Episode::from_poses(ImageStack::new(16, 8, ChannelOrder::Bgr), &[], Vec::new());
    assert!(write_episode(&path, &ep, &WriteOptions::default()).is_err());
    assert!(!path.exists());
}

#[test]
fn truncated_and_corrupted_files_give_errors_not_panics() {
    let dir = scratch_dir("corrupt");
    let path = dir.join("good.hdf5");
    write_episode(&path, &small_episode(4, 32, 18), &WriteOptions::default()).unwrap();
    let bytes = std::fs::read(&path).unwrap();

    for (name, data) in [
        ("empty", Vec::new()),
        ("garbage", vec![0x5a; 4096]),
        ("half", bytes[..bytes.len() / 2].to_vec()),
        ("head", bytes[..100].to_vec()),
    ] {
        let p = dir.join(format!("{name}.hdf5"));
        std::fs::write(&p, data).unwrap();
        let Err(e) = read_episode(&p) else {
            panic!("{name}: a damaged file was read without error")
        };
        assert_eq!(e.kind(), ErrorKind::InvalidData, "{name}: {e}");
        assert!(e.to_string().contains(&*p.to_string_lossy()), "{name}: {e}");
    }
    // Flip bytes through the whole file: every outcome is Ok or Err, never a panic.
    for start in (0..bytes.len()).step_by(bytes.len() / 40 + 1) {
        let mut bad = bytes.clone();
        for b in bad.iter_mut().skip(start).take(64) {
            *b ^= 0xa5;
        }
        let p = dir.join("flipped.hdf5");
        std::fs::write(&p, &bad).unwrap();
        if let Ok(r) = EpisodeReader::open(&p) {
            let _ = r.read_all();
            let _ = r.frame(1);
        }
    }
    let missing = read_episode(dir.join("nope.hdf5")).unwrap_err();
    assert_eq!(missing.kind(), ErrorKind::Io);
}
