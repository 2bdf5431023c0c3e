#![allow(clippy::unwrap_used)]
//! `export_lerobot` over simulated recordings, checked by pyarrow + PyAV + numpy
//! (`validate_lerobot.py`), file rollover, and bad episodes among good ones.

mod common;

use std::path::{Path, PathBuf};

use common::{malformed_episode, sim_episode, tmp};
use fastumi_export::image::ImageSize;
use fastumi_export::{LerobotOptions, Tasks, export_lerobot};
use fastumi_integration_tests::{python_with, run_python};
use fastumi_sdk::convert::{ConvertOptions, ConvertTarget, RelativeMode, public_xarm6_frames};
use fastumi_sdk::episode::WriteOptions;
use fastumi_sdk::geometry::pose_from_xyz_rpy;
use fastumi_sdk::kinematics::trajectory::TrajectoryOptions;
use fastumi_sdk::kinematics::{Kinematics, robots};

const VALIDATE: &str = include_str!("validate_lerobot.py");

fn options(target: ConvertTarget) -> LerobotOptions {
    let model = robots::by_name("xarm6").unwrap();
    let kinematics =
        Kinematics::new(&model, pose_from_xyz_rpy([0.0, 0.0, 0.172], [0.0; 3])).unwrap();
    let convert = ConvertOptions {
        target,
        frames: fastumi_sdk::sim::sim_rig_frames(),
        kinematics,
        gripper_max_width_m: 0.085,
        trajectory: TrajectoryOptions::default(),
        write: WriteOptions::default(),
        relative: RelativeMode::Consecutive,
        copy_images: false,
    };
    let mut o = LerobotOptions::new(
        convert,
        Tasks {
            default: Some("pick up the cube".into()),
            ..Default::default()
        },
    );
    o.size = ImageSize::Native;
    o
}

fn validate(out: &Path, sources: &[&PathBuf]) {
    let Some(py) = python_with(&["pyarrow", "av", "numpy", "h5py"]) else {
        return;
    };
    let list: Vec<String> = sources.iter().map(|p| p.display().to_string()).collect();
    let o = run_python(
        &py,
        VALIDATE,
        &[
            &out.display().to_string(),
            &serde_json::to_string(&list).unwrap(),
            "35",
        ],
    );
    assert!(o.contains("lerobot ok"), "{o}");
    eprintln!("{o}");
}

#[test]
fn a_recorded_session_exports_to_a_dataset_the_python_tools_accept() {
    let dir = tmp("lerobot-good");
    let files: Vec<PathBuf> = [(9usize, 0.5), (5, 2.0), (7, 3.5)]
        .iter()
        .enumerate()
        .map(|(i, (n, t0))| {
            let p = dir.join(format!("episode_{i}.hdf5"));
            sim_episode(&p, *n, *t0, true);
            p
        })
        .collect();
    let mut opts = options(ConvertTarget::Tcp);
    let tasks = dir.join("tasks.json");
    std::fs::write(&tasks, r#"{"episode_1.hdf5": "put the cube in the bowl"}"#).unwrap();
    opts.tasks = Tasks::load(&tasks, Some("pick up the cube".into())).unwrap();
    let out = dir.join("dataset");
    let s = export_lerobot(&files, &out, &opts, &|_| {}).unwrap();
    assert_eq!((s.exported, s.failed, s.frames, s.fps), (3, 0, 21, 20));
    assert_eq!((s.data_files, s.video_files), (1, 1));
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap())
            .unwrap();
    assert_eq!(info["robot_type"], "xarm6");
    assert_eq!(info["total_tasks"], 2);
    assert_eq!(
        info["features"]["observation.state"]["shape"],
        serde_json::json!([8])
    );
    // Nothing is left under a temporary name, and an existing dataset is never overwritten.
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
    assert!(export_lerobot(&files, &out, &opts, &|_| {}).is_err());
    validate(&out, &files.iter().collect::<Vec<_>>());
}

#[test]
fn data_and_video_files_roll_over_by_size_and_chunks_fill_up() {
    let dir = tmp("lerobot-rollover");
    let files: Vec<PathBuf> = (0..3)
        .map(|i| {
            let p = dir.join(format!("episode_{i}.hdf5"));
            sim_episode(&p, 4 + i, 0.5 + i as f64, true);
            p
        })
        .collect();
    let mut opts = options(ConvertTarget::RelTcp);
    // Limits below one episode's size: every episode starts new files; two files a chunk.
    opts.data_file_mb = 1e-6;
    opts.video_file_mb = 1e-6;
    opts.chunks_size = 2;
    opts.action = fastumi_export::ActionMode::State;
    opts.jobs = 3;
    let out = dir.join("dataset");
    let s = export_lerobot(&files, &out, &opts, &|_| {}).unwrap();
    assert_eq!((s.exported, s.data_files, s.video_files), (3, 3, 3));
    for rel in [
        "data/chunk-000/file-000.parquet",
        "data/chunk-000/file-001.parquet",
        "data/chunk-001/file-000.parquet",
        "videos/observation.images.front/chunk-001/file-000.mp4",
        // meta/episodes rolls over by the data file limit, as LeRobot's does.
        "meta/episodes/chunk-000/file-001.parquet",
        "meta/episodes/chunk-001/file-000.parquet",
    ] {
        assert!(out.join(rel).is_file(), "{rel}");
    }
    validate(&out, &files.iter().collect::<Vec<_>>());
}

#[test]
fn bad_episodes_are_named_and_the_others_still_exported() {
    let dir = tmp("lerobot-bad");
    let good0 = dir.join("episode_0.hdf5");
    let no_images = dir.join("episode_1.hdf5");
    let mismatched = dir.join("episode_2.hdf5");
    let no_width = dir.join("episode_3.hdf5");
    let good4 = dir.join("episode_4.hdf5");
    sim_episode(&good0, 6, 0.5, true);
    malformed_episode(&no_images, None, 6);
    malformed_episode(&mismatched, Some(5), 7);
    sim_episode(&no_width, 6, 1.0, false);
    sim_episode(&good4, 4, 2.0, true);
    let files = vec![
        good0.clone(),
        no_images.clone(),
        mismatched.clone(),
        no_width.clone(),
        good4.clone(),
    ];
    let out = dir.join("dataset");
    let events = std::sync::Mutex::new(0usize);
    let opts = options(ConvertTarget::Tcp);
    let s = export_lerobot(&files, &out, &opts, &|e| {
        if matches!(e, fastumi_export::LerobotEvent::EpisodeDone { .. }) {
            *events.lock().unwrap() += 1;
        }
    })
    .unwrap();
    assert_eq!((s.exported, s.failed, s.frames), (2, 3, 10));
    assert_eq!(*events.lock().unwrap(), 5);
    let err = |i: usize| s.episodes[i].error.clone().unwrap_or_default();
    for (i, path, what) in [
        (1, &no_images, "observations/images/front"),
        (2, &mismatched, "7 rows for 5 frames"),
        (3, &no_width, "no gripper width track"),
    ] {
        let e = err(i);
        assert!(e.contains(&path.display().to_string()), "{e}");
        assert!(e.contains(what), "{e}");
    }
    assert_eq!(s.episodes[4].episode_index, Some(1));
    validate(&out, &[&good0, &good4]);

    // Nothing exportable: an error, and no dataset (nor a partial one) left behind.
    let none = dir.join("none");
    let e = export_lerobot(std::slice::from_ref(&no_width), &none, &opts, &|_| {}).unwrap_err();
    assert!(e.to_string().contains("no gripper width track"), "{e}");
    assert!(!none.exists());
    assert!(
        std::fs::read_dir(&dir)
            .unwrap()
            .all(|e| { !e.unwrap().file_name().to_string_lossy().ends_with(".tmp") })
    );
}

#[test]
fn the_state_is_the_same_conversion_as_fastumi_convert() {
    let dir = tmp("lerobot-same-as-convert");
    let ep = dir.join("episode_0.hdf5");
    sim_episode(&ep, 6, 0.5, true);
    let opts = options(ConvertTarget::Tcp);
    let conv_dir = dir.join("converted");
    fastumi_sdk::convert::convert_episode(&ep, &conv_dir, &opts.convert).unwrap();
    let converted = fastumi_sdk::episode::read_episode(conv_dir.join("episode_0.hdf5")).unwrap();
    let out = dir.join("dataset");
    export_lerobot(std::slice::from_ref(&ep), &out, &opts, &|_| {}).unwrap();
    let file = std::fs::File::open(out.join("data/chunk-000/file-000.parquet")).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let mut state = Vec::new();
    for batch in reader {
        let batch = batch.unwrap();
        let col = batch.column_by_name("observation.state").unwrap();
        let list = col
            .as_any()
            .downcast_ref::<arrow_array::FixedSizeListArray>()
            .unwrap();
        let values = list
            .values()
            .as_any()
            .downcast_ref::<arrow_array::Float32Array>()
            .unwrap();
        state.extend(values.values().iter().copied());
    }
    let want: Vec<f32> = converted.qpos.data.iter().map(|v| *v as f32).collect();
    assert_eq!(state, want);
    let _ = public_xarm6_frames();
}
