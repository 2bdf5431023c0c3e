//! Recorded YUYV and MJPEG byte streams through the V4L2 backend and `fastumi record` into
//! episodes that pass `fastumi check`; `fastumi calibrate-latency --write` on the simulated
//! rig; and, only where a capture card is plugged in, the real device.

#![allow(clippy::unwrap_used)]

mod common;

use common::fastumi;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    common::scratch("v4l2-cli", name)
}

fn record_stream(format: &str, extra: &[&str]) {
    let dir = tmp(format);
    let stream = dir.join("stream.bin");
    let mut args = vec![
        "v4l2",
        "stream",
        "--format",
        format,
        "--width",
        "320",
        "--height",
        "180",
        "--seconds",
        "1.0",
        "--drop-every",
        "25",
        "--out",
        stream.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let (ok, _, err) = fastumi(&args, &dir);
    assert!(ok, "{err}");
    let rig = dir.join("rig.toml");
    std::fs::write(
        &rig,
        format!(
            "name = \"replay-{format}\"\n[scenario]\ncycle_s = 2.0\n[tracker]\nbackend = \"sim\"\n\
             [camera]\nbackend = \"v4l2\"\n[camera.settings]\nreplay = {:?}\nconvert_threads = 2\n\
             [timing]\ncamera_latency_s = 0.02\n",
            stream.display().to_string()
        ),
    )
    .unwrap();
    let (ok, out, err) = fastumi(
        &[
            "record",
            "--rig",
            "rig.toml",
            "--episodes",
            "1",
            "--duration",
            "1.5s",
            "--no-validate",
            "--out",
            "eps",
            "--json",
        ],
        &dir,
    );
    assert!(ok, "record failed:\n{out}\n{err}");
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    let ep = &report["episodes"][0];
    assert_eq!(ep["complete"], true, "{ep}");
    let sync = &ep["sync"];
    // Every 25th frame is missing from the recording: the loop sees the gaps.
    assert!(sync["frames_skipped"].as_u64().unwrap() >= 2, "{sync}");
    assert!(ep["steps"].as_u64().unwrap() >= 20, "{ep}");
    let (ok, out, err) = fastumi(&["check", "eps/episode_0.hdf5"], &dir);
    assert!(ok, "check failed:\n{out}\n{err}");
    let (ok, out, err) = fastumi(&["inspect", "eps/episode_0.hdf5", "--json"], &dir);
    assert!(ok, "{err}");
    assert!(
        out.contains("v4l2"),
        "the camera's device info is stored: {out}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_recorded_yuyv_stream_records_episodes_that_pass_check() {
    record_stream("yuyv", &[]);
}

#[test]
fn a_recorded_mjpeg_stream_without_huffman_tables_records_episodes_that_pass_check() {
    // Every 20th frame cut short as well: skipped, not fatal.
    record_stream("mjpeg", &["--corrupt-every", "20"]);
}

#[test]
fn calibrate_latency_recovers_the_simulated_latency_and_writes_it_into_the_rig() {
    let dir = tmp("latency");
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/rigs/sim-latency.toml");
    let rig = dir.join("rig.toml");
    std::fs::copy(&src, &rig).unwrap();
    let (ok, out, err) = fastumi(
        &[
            "calibrate-latency",
            "--rig",
            "rig.toml",
            "--seconds",
            "8",
            "--write",
        ],
        &dir,
    );
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("[timing]\ncamera_latency_s = "), "{out}");
    let text = std::fs::read_to_string(&rig).unwrap();
    let rig = fastumi_sdk::RigConfig::from_toml_str(&text, "rig.toml").unwrap();
    let got = rig.timing.unwrap().camera_latency_s;
    assert!((got - 0.125).abs() < 0.005, "wrote {got} s: {out}");
    // The rest of the file is untouched.
    assert!(
        text.starts_with("# The simulated latency calibration"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn probe_lists_v4l2_devices_or_says_there_are_none() {
    let (ok, out, err) = fastumi(&["devices", "--probe"], &std::env::temp_dir());
    assert!(ok, "{err}");
    let nodes = fastumi_v4l2::device::video_nodes();
    if nodes.is_empty() {
        assert!(out.contains("no /dev/video* devices"), "{out}");
    } else {
        assert!(nodes.iter().all(|n| out.contains(n.as_str())), "{out}");
    }
}

/// The real-device test: runs only where a capture card is plugged in.
#[test]
fn a_real_capture_card_delivers_frames() {
    let nodes = fastumi_v4l2::device::video_nodes();
    let capture: Vec<_> = fastumi_v4l2::probe()
        .into_iter()
        .filter(|d| d.capture)
        .collect();
    if capture.is_empty() {
        eprintln!(
            "SKIPPED a_real_capture_card_delivers_frames: no V4L2 capture device ({} /dev/video* nodes)",
            nodes.len()
        );
        return;
    }
    let d = &capture[0];
    let (ok, out, err) = fastumi(&["devices", "--probe"], &std::env::temp_dir());
    assert!(ok, "{err}");
    assert!(out.contains(&d.path), "{out}");
    let fmt = d
        .formats
        .iter()
        .find(|f| f.supported && !f.sizes.is_empty())
        .expect("a YUYV or MJPG format with discrete sizes");
    let size = &fmt.sizes[0];
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        use fastumi_sdk::Camera;
        let cfg = fastumi_v4l2::V4l2Config {
            device: Some(d.path.clone()),
            format: if fmt.fourcc == "MJPG" {
                fastumi_v4l2::CaptureFormat::Mjpeg
            } else {
                fastumi_v4l2::CaptureFormat::Yuyv
            },
            width: size.width,
            height: size.height,
            fps: size.fps.first().copied().unwrap_or(30.0).round() as u32,
            timeout_s: 3.0,
            ..Default::default()
        };
        let mut cam =
            fastumi_v4l2::V4l2Camera::open(cfg, 0.0, fastumi_sdk::MonotonicClock::new()).unwrap();
        cam.start().await.unwrap();
        let mut last = None;
        for _ in 0..10 {
            let f = cam.next_frame().await.unwrap();
            f.value.validate().unwrap();
            if let Some(prev) = last {
                assert!(f.host >= prev, "stamps go back");
            }
            last = Some(f.host);
        }
        cam.stop().await.unwrap();
        eprintln!("{}: {:?}", d.path, cam.stats());
    });
}
