//! `fastumi record --rig` with a T265 `.bag` (written by librealsense's own recorder) and
//! the simulated camera, on the real librealsense 2.53.1: the episode holds the recorded
//! poses exactly, counts the recording's frame gaps as poses lost by the device, keeps the
//! extras, runs at the recording's rate, and passes `fastumi check`.
//!
//! Needs `FASTUMI_LIBREALSENSE` (set by `.ci/run`); skips loudly without it, fails under CI.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use fastumi_realsense::Library;
use fastumi_realsense::decode::decode;
use fastumi_realsense::ffi::PoseFrame;
use fastumi_realsense::fixtures::{demo_stream, write_bag};
use fastumi_sdk::episode::{Column, read_episode};
use fastumi_sdk::sim::ScenarioConfig;

fn library() -> Option<(PathBuf, Library)> {
    let var = fastumi_realsense::discovery::ENV_VAR;
    match std::env::var_os(var).map(PathBuf::from) {
        Some(p) => {
            let lib = Library::open(&p).unwrap_or_else(|e| panic!("{var} = {}: {e}", p.display()));
            Some((p, lib))
        }
        None if std::env::var_os("CI").is_some() => {
            panic!("CI is set but {var} is not: .ci/run must fetch librealsense 2.53.1")
        }
        None => {
            eprintln!(
                "SKIPPED: {var} is not set (backends/realsense/scripts/fetch-librealsense.sh)"
            );
            None
        }
    }
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fastumi-t265-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn fastumi(args: &[&str], cwd: &Path, lib: &Path) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_fastumi"))
        .args(args)
        .current_dir(cwd)
        .env(fastumi_realsense::discovery::ENV_VAR, lib)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn column<'a>(ep: &'a fastumi_sdk::episode::Episode, name: &str) -> &'a [f64] {
    match ep.extra.get(name) {
        Some(Column::F64 { data, .. }) => data,
        other => panic!(
            "{name}: {other:?} (have {:?})",
            ep.extra.keys().collect::<Vec<_>>()
        ),
    }
}

#[test]
fn a_t265_recording_records_episodes_that_pass_check() {
    let Some((lib_path, lib)) = library() else {
        return;
    };
    let dir = tmp("record");
    // A 6 s cycle: the simulated operator starts the episode at 6.1 s on the rig clock.
    let scenario = ScenarioConfig {
        cycle_s: 6.0,
        ..Default::default()
    };
    let mut poses = demo_stream(&scenario, 200.0, 9.5);
    // Gaps inside the episode (device time 6.5 s and 6.8 s): 1 + 3 poses never recorded.
    // The recording's time 0 is the rig clock's time at its first pose, a moment after the
    // clock starts (loading the library, resolving the file): up to about a second late,
    // the episode (rig time 6.1..8.1 s) still spans both gaps.
    let gap = |n: i32| n == 1301 || (1361..=1363).contains(&n);
    poses.retain(|p| !gap(p.frame_number));
    let bag = write_bag(&lib, &dir.join("demo.bag"), 200, &poses, &[]).unwrap();
    let rig = dir.join("rig.toml");
    std::fs::write(
        &rig,
        format!(
            "name = \"t265-test\"\n[scenario]\ncycle_s = 6.0\n\
             [tracker]\nbackend = \"t265\"\n[tracker.settings]\nbag = {:?}\n\
             [camera]\nbackend = \"sim\"\n[camera.settings]\nwidth = 640\nheight = 360\nrate_hz = 20.0\nformat = \"bgr8\"\n",
            bag.display().to_string()
        ),
    )
    .unwrap();
    let out = dir.join("episodes");
    let (ok, stdout, stderr) = fastumi(
        &[
            "record",
            "--rig",
            rig.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--episodes",
            "1",
            "--duration",
            "2s",
            "--json",
        ],
        &dir,
        &lib_path,
    );
    assert!(ok, "record failed:\n{stdout}\n{stderr}");
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let e = &report["episodes"][0];
    assert_eq!(e["complete"], true, "{e}");
    assert_eq!(e["quality"]["passed"], true, "{e}");
    assert_eq!(e["sync"]["poses_dropped"], 0, "{e}");
    assert_eq!(e["sync"]["poses_lost_by_device"], 4, "{e}");

    let ep = read_episode(out.join("episode_0.hdf5")).unwrap();
    assert_eq!(ep.meta.tracker.as_ref().unwrap().backend, "t265");
    let stream = ep.tracker.as_ref().unwrap();
    let frames = column(&ep, "tracker_frame_number");
    let dropped = column(&ep, "tracker_dropped_before");
    let mapper = column(&ep, "tracker_mapper_confidence");
    assert_eq!(frames.len(), stream.len());
    assert!(stream.len() > 350, "{} poses in 2 s", stream.len());
    assert_eq!(dropped.iter().sum::<f64>(), 4.0);
    for i in 0..stream.len() {
        let n = frames[i] as i32;
        let p = poses.iter().find(|p| p.frame_number == n).unwrap();
        let expected = decode(&PoseFrame {
            number: n as u64,
            timestamp_ms: p.timestamp_ms,
            domain: 2,
            pose: p.pose,
        })
        .unwrap();
        // Translations exactly; quaternions to the last bit or two, which reading a file
        // back (pose_from_array re-normalizes) may change.
        assert_eq!(
            stream.poses[i].translation, expected.pose.translation,
            "frame {n}"
        );
        let dq = (stream.poses[i].rotation.coords - expected.pose.rotation.coords).amax();
        assert!(
            dq <= 4.0 * f64::EPSILON,
            "frame {n}: quaternion differs by {dq}"
        );
        assert_eq!(stream.confidence[i], 3);
        assert_eq!(mapper[i], f64::from(p.pose.mapper_confidence));
        if i > 0 {
            // The recording's own rate: 5 ms per frame number, exactly, across the gaps too.
            let steps = frames[i] - frames[i - 1];
            assert_eq!(steps, 1.0 + dropped[i], "frame {n}");
            let dt = stream.time_s[i] - stream.time_s[i - 1];
            assert!((dt - 0.005 * steps).abs() < 1e-6, "frame {n}: dt {dt}");
        }
    }

    let (ok, stdout, stderr) = fastumi(
        &["check", out.join("episode_0.hdf5").to_str().unwrap()],
        &dir,
        &lib_path,
    );
    assert!(ok, "check failed:\n{stdout}\n{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_broken_recording_or_an_absent_library_is_a_clear_error() {
    let dir = tmp("broken");
    let rig = |settings: &str| {
        let p = dir.join(format!("rig-{}.toml", settings.len()));
        std::fs::write(
            &p,
            format!("[tracker]\nbackend = \"t265\"\n[tracker.settings]\n{settings}\n[camera]\nbackend = \"sim\"\n"),
        )
        .unwrap();
        p
    };
    let missing_lib = rig("library = \"/nonexistent/librealsense2.so.2.53\"");
    let (ok, _out, err) = fastumi(
        &[
            "record",
            "--rig",
            missing_lib.to_str().unwrap(),
            "--episodes",
            "1",
            "--duration",
            "1s",
        ],
        &dir,
        Path::new(""),
    );
    assert!(!ok);
    assert!(
        err.contains("/nonexistent/librealsense2.so.2.53") && err.contains("2.53.1"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let Some((lib_path, _)) = library() else {
        return;
    };
    let foreign = dir.join("foreign.bag");
    std::fs::write(&foreign, b"PK\x03\x04 not a rosbag at all").unwrap();
    let r = rig(&format!("bag = {:?}", foreign.display().to_string()));
    let (ok, _out, err) = fastumi(
        &[
            "record",
            "--rig",
            r.to_str().unwrap(),
            "--episodes",
            "1",
            "--duration",
            "1s",
        ],
        &dir,
        &lib_path,
    );
    assert!(!ok);
    assert!(
        err.contains("foreign.bag") && err.contains("cannot be played"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
