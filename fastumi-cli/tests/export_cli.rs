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
    let mcap_topics = json["topics"].as_object().unwrap().clone();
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

    // The same recorded session, its frames as recorded (native size, the default quality),
    // read back by pyarrow + PyAV + numpy (every parquet's schema, every frame decoded at its
    // timestamp, RGB PSNR >= 35 dB, the stats) and the MCAP file by the `mcap` reader.
    if let Some(py) = fastumi_policy::interop::python_from(
        "FASTUMI_PYTHON",
        &["pyarrow", "av", "numpy", "h5py", "mcap"],
    ) {
        let eps: Vec<String> = (0..3).map(|i| format!("eps/episode_{i}.hdf5")).collect();
        let mut args = vec!["export", "lerobot"];
        args.extend(eps.iter().map(String::as_str));
        args.extend(["--out", "native", "--task", "pick up the cube"]);
        args.extend(["--size", "native", "--json"]);
        let (ok, out, err) = fastumi(&args, &dir);
        assert!(ok, "native export failed:\n{out}\n{err}");
        let sources: Vec<String> = eps
            .iter()
            .map(|e| dir.join(e).display().to_string())
            .collect();
        let o = python(
            &py,
            VALIDATE_LEROBOT,
            &[
                &dir.join("native").display().to_string(),
                &serde_json::to_string(&sources).unwrap(),
                "35",
            ],
        );
        assert!(o.contains("lerobot ok"), "{o}");
        eprintln!("{o}");
        // Every topic the exporter said it wrote, with the schema that topic has.
        let want: serde_json::Map<String, serde_json::Value> = mcap_topics
            .iter()
            .map(|(topic, n)| {
                let schema = match topic.as_str() {
                    "/camera/front" => "foxglove.CompressedImage",
                    "/tf" => "foxglove.FrameTransform",
                    "/tracker/pose" | "/tracker/raw" | "/tcp/pose" => "foxglove.PoseInFrame",
                    "/gripper/width" => "fastumi.GripperWidth",
                    "/quality" => "foxglove.Log",
                    other => panic!("a topic this test does not know: {other}"),
                };
                (topic.clone(), serde_json::json!([schema, n]))
            })
            .collect();
        let want = serde_json::Value::Object(want);
        let o = python(
            &py,
            VALIDATE_MCAP,
            &[
                &dir.join("episode_0.mcap").display().to_string(),
                &want.to_string(),
            ],
        );
        assert!(o.contains("mcap ok"), "{o}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

const VALIDATE_LEROBOT: &str = include_str!("../../fastumi-sdk/export/tests/validate_lerobot.py");
const VALIDATE_MCAP: &str = include_str!("../../fastumi-sdk/export/tests/validate_mcap.py");

/// `python -c script args...`: its stdout; panics with its stderr when it fails.
fn python(py: &std::path::Path, script: &str, args: &[&str]) -> String {
    let out = std::process::Command::new(py)
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}
