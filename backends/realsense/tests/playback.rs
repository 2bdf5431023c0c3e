//! Recordings written by librealsense's recorder, played back through `T265Tracker` on the
//! real librealsense 2.53.1: every pose, confidence, frame number, drop and stamp exactly.

mod common;

use std::time::Duration;

use fastumi_core::{Confidence, ErrorKind, MonotonicClock, PoseTracker, SimClock};
use fastumi_realsense::decode::decode;
use fastumi_realsense::ffi::{PoseFrame, count_bag_frames};
use fastumi_realsense::fixtures::{SyntheticPose, demo_stream, write_bag};
use fastumi_realsense::{T265Config, T265Tracker, keys};
use fastumi_sdk::sim::ScenarioConfig;

fn extra(s: &fastumi_core::PoseSample, name: &str) -> f64 {
    s.extra
        .iter()
        .find(|(k, _)| *k == name)
        .map(|(_, v)| *v)
        .unwrap_or(f64::NAN)
}

fn bag_config(path: &std::path::Path) -> T265Config {
    T265Config {
        bag: Some(path.to_path_buf()),
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recording_plays_back_exactly_with_its_gaps_as_drops() {
    let Some(lib) = common::library() else { return };
    let dir = common::temp_dir("exact");
    let mut poses = demo_stream(&ScenarioConfig::default(), 200.0, 2.0);
    // Gaps: frame 101 and frames 201..=203 never recorded.
    poses.retain(|p| p.frame_number != 101 && !(201..=203).contains(&p.frame_number));
    // A confidence drop, to see it arrive.
    for p in poses
        .iter_mut()
        .filter(|p| (50..60).contains(&p.frame_number))
    {
        p.pose.tracker_confidence = 1;
    }
    let bag = write_bag(&lib, &dir.join("exact.bag"), 200, &poses, &[]).unwrap();
    assert_eq!(count_bag_frames(&lib, &bag).unwrap().0, poses.len() as u64);

    let clock = SimClock::manual();
    let mut t = T265Tracker::with_library(bag_config(&bag), lib.clone(), clock.clone()).unwrap();
    assert!(t.is_playback());
    let info = t.info().unwrap();
    assert_eq!(info.backend, "t265");
    assert_eq!(info.model, fastumi_realsense::fixtures::DEVICE_NAME);
    assert_eq!(t.nominal_rate_hz().unwrap(), 200.0);
    t.start().await.unwrap();
    let mut got = Vec::new();
    loop {
        // Pacing waits for the rig clock: move it along as a real one would.
        let next = t.next_sample();
        tokio::pin!(next);
        let s = loop {
            tokio::select! {
                s = &mut next => break s,
                () = tokio::task::yield_now() => clock.advance(Duration::from_millis(5)),
            }
        };
        match s {
            Ok(s) => got.push(s),
            Err(e) => {
                assert_eq!(e.kind(), ErrorKind::Connection, "{e}");
                assert!(e.to_string().contains("end of recording"), "{e}");
                assert!(
                    e.to_string()
                        .contains(&format!("after {} poses", poses.len())),
                    "{e}"
                );
                break;
            }
        }
    }
    assert_eq!(got.len(), poses.len());
    let first_host = got[0].host;
    let mut dropped = 0.0;
    for (s, p) in got.iter().zip(&poses) {
        let expected = decode(&PoseFrame {
            number: p.frame_number as u64,
            timestamp_ms: p.timestamp_ms,
            domain: 2,
            pose: p.pose,
        })
        .unwrap();
        assert_eq!(s.value.pose, expected.pose, "frame {}", p.frame_number);
        assert_eq!(s.value.confidence, expected.confidence);
        assert_eq!(extra(&s.value, "frame_number"), p.frame_number as f64);
        assert_eq!(
            extra(&s.value, "mapper_confidence"),
            f64::from(p.pose.mapper_confidence)
        );
        assert_eq!(
            extra(&s.value, "accel_y_mps2"),
            f64::from(p.pose.acceleration.y)
        );
        assert_eq!(s.value.linear_velocity, expected.linear_velocity);
        assert_eq!(s.device_s, Some(p.timestamp_ms / 1000.0));
        // Paced by device time on the rig clock: exactly the recording's rate.
        let offset_ns = ((p.timestamp_ms - poses[0].timestamp_ms) * 1e6).round() as u64;
        assert_eq!(s.host.as_nanos() - first_host.as_nanos(), offset_ns);
        dropped += extra(&s.value, keys::DROPPED_BEFORE);
        let expect_drop = match p.frame_number {
            102 => 1.0,
            204 => 3.0,
            _ => 0.0,
        };
        assert_eq!(
            extra(&s.value, keys::DROPPED_BEFORE),
            expect_drop,
            "frame {}",
            p.frame_number
        );
    }
    assert_eq!(dropped, 4.0);
    assert_eq!(t.poses_lost(), 4);
    assert_eq!(
        got.iter()
            .filter(|s| s.value.confidence == Confidence::Low)
            .count(),
        10
    );
    t.stop().await.unwrap();
    let e = t.next_sample().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NotEnabled, "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reset_restarts_the_recording_and_relocalizations_are_counted() {
    let Some(lib) = common::library() else { return };
    let dir = common::temp_dir("reset");
    let poses: Vec<SyntheticPose> = demo_stream(&ScenarioConfig::default(), 200.0, 1.0);
    let bag = write_bag(&lib, &dir.join("reset.bag"), 200, &poses, &[20, 120]).unwrap();
    let mut t = T265Tracker::with_library(bag_config(&bag), lib, MonotonicClock::new()).unwrap();
    t.start().await.unwrap();
    let mut relocalized = 0.0;
    for _ in 0..50 {
        let s = t.next_sample().await.unwrap();
        relocalized += extra(&s.value, keys::RELOCALIZED);
    }
    // The playback raises the recorded notifications as it reads them (ahead of the
    // poses around which they were recorded): the count is what a recording keeps.
    assert_eq!(relocalized, 2.0);
    assert_eq!(t.relocalizations(), 2);
    t.reset().await.unwrap();
    let s = t.next_sample().await.unwrap();
    assert_eq!(
        extra(&s.value, "frame_number"),
        1.0,
        "a new run from the start"
    );
    assert_eq!(extra(&s.value, keys::DROPPED_BEFORE), 0.0);
    t.stop().await.unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn truncated_and_foreign_files_and_a_missing_device_are_clear_errors() {
    let Some(lib) = common::library() else { return };
    let dir = common::temp_dir("faults");
    let poses = demo_stream(&ScenarioConfig::default(), 200.0, 1.0);
    let good = write_bag(&lib, &dir.join("good.bag"), 200, &poses, &[]).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let open = |path: &std::path::Path| {
        T265Tracker::with_library(bag_config(path), lib.clone(), MonotonicClock::new())
    };
    // Cut at several places: the header, the middle of the chunks, just before the index.
    for cut in [10, 300, bytes.len() / 2, bytes.len() - 200] {
        let p = dir.join(format!("cut-{cut}.bag"));
        std::fs::write(&p, &bytes[..cut]).unwrap();
        match open(&p) {
            Err(e) => {
                assert!(e.to_string().contains(&format!("cut-{cut}.bag")), "{e}");
                assert!(
                    matches!(e.kind(), ErrorKind::InvalidData | ErrorKind::Protocol),
                    "{e}"
                );
            }
            // A cut that librealsense can still index plays what it can, then ends cleanly.
            Ok(mut t) => {
                t.start().await.unwrap();
                let mut n = 0;
                let end = loop {
                    match t.next_sample().await {
                        Ok(_) => n += 1,
                        Err(e) => break e,
                    }
                };
                assert!(n <= poses.len());
                assert!(
                    matches!(end.kind(), ErrorKind::Connection | ErrorKind::Timeout),
                    "cut at {cut}: {end}"
                );
            }
        }
    }
    let foreign = dir.join("foreign.bag");
    std::fs::write(&foreign, b"\x89HDF\r\n\x1a\nan episode, not a recording").unwrap();
    let e = open(&foreign).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidData, "{e}");
    assert!(
        e.to_string().contains("foreign.bag") && e.to_string().contains("cannot be played"),
        "{e}"
    );
    let e = open(&dir.join("absent.bag")).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Config, "{e}");
    assert!(e.to_string().contains("absent.bag"), "{e}");
    // No T265 on this machine: the live path says so and what to check.
    let e = T265Tracker::with_library(T265Config::default(), lib.clone(), MonotonicClock::new())
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Connection, "{e}");
    assert!(e.to_string().contains("no RealSense device"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_example_rig_file_parses_into_the_settings() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/rigs/t265-gopro.toml");
    let rig = fastumi_sdk::RigConfig::load(&path).unwrap();
    assert_eq!(rig.tracker.backend, "t265");
    let cfg: T265Config = rig.tracker.settings_as("tracker").unwrap();
    cfg.validate().unwrap();
    assert!(!cfg.pose_jumping, "continuous pose by default");
    assert_eq!(
        cfg,
        T265Config::default(),
        "the example spells out the defaults"
    );
    let bad = fastumi_sdk::RigConfig::from_toml_str(
        "[tracker]\nbackend = \"t265\"\n[tracker.settings]\npose_jumpin = true\n",
        "t.toml",
    )
    .unwrap();
    let e = bad
        .tracker
        .settings_as::<T265Config>("tracker")
        .unwrap_err();
    assert!(e.to_string().contains("pose_jumpin"), "{e}");
    let e = T265Config {
        mapping: false,
        ..Default::default()
    }
    .validate()
    .unwrap_err();
    assert!(e.to_string().contains("relocalization"), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dropping_a_tracker_whose_playback_waits_for_room_does_not_hang() {
    let Some(lib) = common::library() else { return };
    let dir = common::temp_dir("drop");
    let poses = demo_stream(&ScenarioConfig::default(), 200.0, 2.0);
    let bag = write_bag(&lib, &dir.join("drop.bag"), 200, &poses, &[]).unwrap();
    // A queue of 8: librealsense's thread soon waits for the reader, which then goes away.
    let cfg = T265Config {
        queue_capacity: 8,
        ..bag_config(&bag)
    };
    let mut t = T265Tracker::with_library(cfg.clone(), lib.clone(), MonotonicClock::new()).unwrap();
    t.start().await.unwrap();
    t.next_sample().await.unwrap();
    drop(t);
    // And an explicit stop in the same state, then a fresh start plays from the beginning.
    let mut t = T265Tracker::with_library(cfg, lib, MonotonicClock::new()).unwrap();
    t.start().await.unwrap();
    t.next_sample().await.unwrap();
    t.stop().await.unwrap();
    t.start().await.unwrap();
    let s = t.next_sample().await.unwrap();
    assert_eq!(extra(&s.value, "frame_number"), 1.0);
    t.stop().await.unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
