//! `fastumi export lerobot` and `fastumi export mcap` end to end on a session that
//! `fastumi record` wrote with the simulated rig (small frames, so it stays fast): the
//! dataset and MCAP files are written, `--jobs` runs several workers, and a bad episode
//! among good ones is named while the others are still exported.

#![allow(clippy::unwrap_used)]

mod common;

use common::fastumi;
use std::path::PathBuf;

const RIG: &str = r#"
name = "export-cli"
[tracker]
backend = "sim"
[camera]
backend = "sim"
[camera.settings]
width = 320
height = 180
[gripper]
backend = "sim"
"#;

fn tmp(name: &str) -> PathBuf {
    common::scratch("export-cli", name)
}

#[test]
fn a_recorded_session_exports_to_lerobot_and_mcap_and_a_bad_episode_is_named() {
    let dir = tmp("session");
    std::fs::write(dir.join("rig.toml"), RIG).unwrap();
    let (ok, out, err) = fastumi(
        &[
            "record",
            "--rig",
            "rig.toml",
            "--out",
            "eps",
            "--episodes",
            "3",
            "--fixed-steps",
            "8",
            "--clock",
            "sim",
        ],
        &dir,
    );
    assert!(ok, "record failed:\n{out}\n{err}");
    // The handheld rig has no width sensor: the width comes from the fingertip markers.
    let (ok, out, err) = fastumi(
        &[
            "width",
            "eps/episode_0.hdf5",
            "eps/episode_1.hdf5",
            "eps/episode_2.hdf5",
        ],
        &dir,
    );
    assert!(ok, "width failed:\n{out}\n{err}");

    // A file that is not an episode, among the good ones.
    std::fs::write(dir.join("eps/episode_9.hdf5"), b"not an hdf5 file").unwrap();
    let (ok, out, err) = fastumi(
        &[
            "export",
            "lerobot",
            "eps",
            "--out",
            "dataset",
            "--task",
            "pick up the cube",
            "--size",
            "64x48",
            "--jobs",
            "2",
            "--json",
        ],
        &dir,
    );
    assert!(
        !ok,
        "a bad episode must make the command fail:\n{out}\n{err}"
    );
    let json: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(json["exported"], 3, "{json}");
    assert_eq!(json["failed"], 1, "{json}");
    let bad = json["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["error"].is_string())
        .unwrap();
    assert!(
        bad["input"].as_str().unwrap().ends_with("episode_9.hdf5")
            && bad["error"].as_str().unwrap().contains("episode_9.hdf5"),
        "{bad}"
    );
    assert_eq!(json["frames"], 24, "{json}");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("dataset/meta/info.json")).unwrap())
            .unwrap();
    assert_eq!(info["total_episodes"], 3);
    assert!(
        dir.join("dataset/videos/observation.images.front/chunk-000/file-000.mp4")
            .is_file()
    );

    // The human-readable form names the episode too, and the dataset is never overwritten.
    let (ok, out, err) = fastumi(
        &[
            "export", "lerobot", "eps", "--out", "dataset", "--task", "x",
        ],
        &dir,
    );
    assert!(!ok);
    assert!(
        format!("{out}{err}").contains("already exists"),
        "{out}\n{err}"
    );

    let (ok, out, err) = fastumi(
        &[
            "export",
            "mcap",
            "eps/episode_0.hdf5",
            "--out",
            "episode_0.mcap",
            "--size",
            "64x48",
            "--json",
        ],
        &dir,
    );
    assert!(ok, "mcap failed:\n{out}\n{err}");
    let json: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(json["topics"]["/camera/front"], 8, "{json}");
    let (ok, out, err) = fastumi(
        &["export", "mcap", "eps/episode_9.hdf5", "--out", "bad.mcap"],
        &dir,
    );
    assert!(!ok);
    assert!(
        format!("{out}{err}").contains("episode_9.hdf5"),
        "{out}\n{err}"
    );
    assert!(!dir.join("bad.mcap").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
