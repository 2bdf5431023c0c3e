//! `fastumi calibrate-width` and `fastumi width` end to end on simulated recordings: a frame
//! directory for calibration, an episode file for the width column.

#![allow(clippy::unwrap_used)]

mod common;

use common::fastumi;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use fastumi_sdk::SimClock;
use fastumi_sdk::aruco::frames::write_pnm;
use fastumi_sdk::aruco::width::WidthCalibration;
use fastumi_sdk::episode::{
    ChannelOrder, Episode, EpisodeReader, ImageStack, WriteOptions, read_episode, write_episode,
};
use fastumi_sdk::sim::{Scenario, ScenarioConfig, SimCamera, SimCameraConfig};

const W: u32 = 640;
const H: u32 = 360;

fn camera(scenario: ScenarioConfig) -> SimCamera<SimClock> {
    let config = SimCameraConfig {
        width: W,
        height: H,
        ..SimCameraConfig::default()
    };
    SimCamera::new(
        config,
        Arc::new(Scenario::new(scenario)),
        SimClock::manual(),
    )
    .unwrap()
}

fn tmp(name: &str) -> PathBuf {
    common::scratch("width-cli", name)
}

fn sim_episode(path: &Path, frames: usize) -> Vec<f64> {
    let cam = camera(ScenarioConfig {
        seed: 3,
        ..ScenarioConfig::default()
    });
    let mut images = ImageStack::new(W, H, ChannelOrder::Bgr);
    let times: Vec<f64> = (0..frames).map(|i| i as f64 * 0.1).collect();
    for &t in &times {
        images.push(&cam.render(t)).unwrap();
    }
    let scenario = Scenario::new(ScenarioConfig::default());
    let poses: Vec<_> = times.iter().map(|&t| scenario.pose_at(t)).collect();
    let ep = Episode::from_poses(images, &poses, times.clone());
    write_episode(
        path,
        &ep,
        &WriteOptions {
            compression: Some(1),
            fsync: false,
            ..WriteOptions::default()
        },
    )
    .unwrap();
    times.iter().map(|&t| cam.ground_truth_width(t)).collect()
}

#[test]
fn calibrate_on_a_frame_directory_then_width_of_an_episode() {
    let dir = tmp("ok");
    let frames = dir.join("calib");
    std::fs::create_dir_all(&frames).unwrap();
    let cam = camera(ScenarioConfig {
        object_width_m: 0.0,
        ..ScenarioConfig::default()
    });
    for i in 0..60 {
        let data = cam.render(i as f64 / 6.0);
        write_pnm(
            frames.join(format!("{i:04}.ppm")),
            W,
            H,
            cam.config().format,
            &data,
        )
        .unwrap();
    }
    let (ok, out, err) = fastumi(&["calibrate-width", "calib", "--profile", "rig.toml"], &dir);
    assert!(ok, "{out}\n{err}");
    assert!(
        out.contains("d_min =") && out.contains("histogram"),
        "{out}"
    );
    let cal = WidthCalibration::load(dir.join("rig.toml")).unwrap();
    assert!((cal.d_min_px - cam.config().d_min()).abs() < 1.0, "{cal:?}");
    assert!((cal.d_max_px - cam.config().d_max()).abs() < 1.0, "{cal:?}");
    assert_eq!(cal.image_size, Some([W, H]));

    let ep = dir.join("episode_0.hdf5");
    let truth = sim_episode(&ep, 40);
    let (ok, out, err) = fastumi(
        &["width", "episode_0.hdf5", "--profile", "rig.toml", "--json"],
        &dir,
    );
    assert!(ok, "{out}\n{err}");
    let json: serde_json::Value = serde_json::from_str(&out).unwrap();
    let e = &json[0];
    assert_eq!(e["summary"]["both"], 40, "{}", e["summary"]);
    assert_eq!(e["samples"][0]["source"], "both");
    assert!(e["samples"][5]["d_px"].as_f64().unwrap() > 0.0);
    // The width went into the file, with detection flags (3 = both markers seen).
    let back = read_episode(&ep).unwrap();
    let g = back.gripper.unwrap();
    assert_eq!(g.source, "aruco_dict_4x4_50");
    assert!(g.detection.iter().all(|&f| f == 3));
    let worst = g
        .width_m
        .iter()
        .zip(&truth)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.02 * cal.g_max_m, "worst width error {worst} m");

    // Overrides apply; the table summary names the rates.
    let (ok, out, _) = fastumi(
        &[
            "width",
            "episode_0.hdf5",
            "--d-min",
            "0",
            "--d-max",
            "1000",
            "--g-max",
            "1",
            "--no-store",
        ],
        &dir,
    );
    assert!(ok);
    assert!(
        out.contains("40 (100.0%)") && out.contains("d_min 0.0 px, d_max 1000.0 px"),
        "{out}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_recordings_fail_with_a_message_naming_the_problem() {
    let dir = tmp("bad");
    // A gripper that never opens.
    let frames = dir.join("stuck");
    std::fs::create_dir_all(&frames).unwrap();
    let cam = camera(ScenarioConfig::default());
    for i in 0..20 {
        // 4.0 .. 5.0 s: the jaws stay closed on the object.
        let data = cam.render(4.0 + i as f64 * 0.05);
        write_pnm(
            frames.join(format!("{i:04}.ppm")),
            W,
            H,
            cam.config().format,
            &data,
        )
        .unwrap();
    }
    let (ok, _, err) = fastumi(&["calibrate-width", "stuck", "--dry-run"], &dir);
    assert!(!ok);
    assert!(err.contains("never opens"), "{err}");
    // Frames of another size in the middle of a directory.
    write_pnm(
        frames.join("0010b.pgm"),
        8,
        8,
        fastumi_sdk::PixelFormat::Gray8,
        &[0; 64],
    )
    .unwrap();
    let (ok, _, err) = fastumi(&["width", "stuck", "--no-store"], &dir);
    assert!(!ok);
    assert!(err.contains("0010b.pgm") && err.contains("8x8"), "{err}");
    // Something that is not an episode.
    std::fs::write(dir.join("episode_9.hdf5"), b"not hdf5").unwrap();
    let (ok, _, err) = fastumi(&["width", "episode_9.hdf5"], &dir);
    assert!(!ok && err.contains("episode_9.hdf5"), "{err}");
    // A directory with no images, and a missing path.
    std::fs::create_dir_all(dir.join("empty")).unwrap();
    let (ok, _, err) = fastumi(&["calibrate-width", "empty"], &dir);
    assert!(!ok && err.contains("no .png"), "{err}");
    let (ok, _, err) = fastumi(&["width", "nope.hdf5"], &dir);
    assert!(!ok && err.contains("nope.hdf5"), "{err}");
    let _ = EpisodeReader::open(dir.join("episode_9.hdf5")).unwrap_err();
    std::fs::remove_dir_all(&dir).unwrap();
}
