//! `fastumi convert` end to end: the window-relative TCP flag, and images copied as stored.

#![allow(clippy::unwrap_used)]

mod common;

use common::fastumi;
use std::path::{Path, PathBuf};

use fastumi_sdk::episode::{
    AttrValue, ChannelOrder, Episode, ImageStack, WriteOptions, read_episode, write_episode,
};
use fastumi_sdk::geometry::{Pose, pose_from_xyz_rpy, translation_distance};

fn tmp(name: &str) -> PathBuf {
    common::scratch("convert-cli", name)
}

fn episode(path: &Path, n: usize) {
    let mut images = ImageStack::new(12, 8, ChannelOrder::Bgr);
    for i in 0..n {
        images.push(&[i as u8; 12 * 8 * 3]).unwrap();
    }
    let poses: Vec<Pose> = (0..n)
        .map(|i| pose_from_xyz_rpy([0.005 * i as f64, 0.0, 0.0], [0.0, 0.0, 0.01 * i as f64]))
        .collect();
    let ep = Episode::from_poses(images, &poses, (0..n).map(|i| i as f64 / 20.0).collect());
    let opts = WriteOptions {
        fsync: false,
        ..WriteOptions::default()
    };
    write_episode(path, &ep, &opts).unwrap();
}

#[test]
fn window_relative_conversion_from_the_command_line() {
    let dir = tmp("window");
    episode(&dir.join("episode_0.hdf5"), 7);
    let (ok, out, err) = fastumi(
        &[
            "convert",
            "episode_0.hdf5",
            "--robot",
            "xarm6",
            "--to",
            "rel-tcp",
            "--relative",
            "window",
            "--window",
            "3",
            "--out",
            "rel",
            "--json",
        ],
        &dir,
    );
    assert!(ok, "{out}\n{err}");
    let json: serde_json::Value = serde_json::from_str(&out).unwrap();
    let r = &json[0]["ok"];
    assert_eq!(r["images"], "copied", "{r}");
    assert_eq!(r["relative"]["window"], 3, "{r}");
    let ep = read_episode(dir.join("rel/episode_0.hdf5")).unwrap();
    assert_eq!(
        ep.meta.attrs.get("relative_window"),
        Some(&AttrValue::Int(3))
    );
    let rel = ep.qpos.poses().unwrap();
    for i in [0, 3, 6] {
        assert!(
            translation_distance(&rel[i], &Pose::identity()) < 1e-12,
            "row {i}"
        );
    }
    assert!(translation_distance(&rel[1], &Pose::identity()) > 1e-3);
    assert_eq!(ep.images.frame(4).unwrap()[0], 4);

    // The consecutive default, and images re-encoded on request.
    let (ok, out, err) = fastumi(
        &[
            "convert",
            "episode_0.hdf5",
            "--robot",
            "xarm6",
            "--to",
            "rel-tcp",
            "--out",
            "c",
            "--reencode-images",
        ],
        &dir,
    );
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("re-encoded"), "{out}");
    let ep = read_episode(dir.join("c/episode_0.hdf5")).unwrap();
    assert!(
        matches!(ep.meta.attrs.get("relative_mode"), Some(AttrValue::Text(t)) if t == "consecutive")
    );

    // A window without the window mode, or on another target: refused with a reason.
    for args in [
        &["--to", "rel-tcp", "--window", "3"][..],
        &["--to", "rel-tcp", "--relative", "window"][..],
        &["--to", "tcp", "--relative", "window", "--window", "3"][..],
    ] {
        let mut all = vec![
            "convert",
            "episode_0.hdf5",
            "--robot",
            "xarm6",
            "--out",
            "x",
        ];
        all.extend_from_slice(args);
        let (ok, _, err) = fastumi(&all, &dir);
        assert!(!ok, "{args:?}");
        assert!(err.contains("window") || err.contains("relative"), "{err}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
