//! `fastumi export lerobot`: episodes -> a LeRobot v3.0 dataset (library:
//! `fastumi_export::export_lerobot`, docs/export.md).

use std::path::PathBuf;
use std::process::ExitCode;

use fastumi_export::image::ImageSize;
use fastumi_export::video::VideoSettings;
use fastumi_export::{ActionMode, LerobotEvent, LerobotOptions, Tasks, export_lerobot};
use fastumi_sdk::convert::{
    ConvertOptions, ConvertTarget, RelativeMode, default_frames_for, episode_files,
    frames_from_rig_file,
};
use fastumi_sdk::episode::WriteOptions;
use fastumi_sdk::geometry::pose_from_xyz_rpy;
use fastumi_sdk::kinematics::trajectory::TrajectoryOptions;
use fastumi_sdk::kinematics::{Kinematics, robots};

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi export lerobot`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Raw episode files, or directories of `*.hdf5` episodes (exported in this order).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Dataset directory to create (must not exist).
    #[arg(long)]
    out: PathBuf,
    /// observation.state: tcp (absolute TCP pose + gripper), rel-tcp or joint, converted
    /// exactly as `fastumi convert --to` does.
    #[arg(long, default_value = "tcp")]
    state: String,
    /// For rel-tcp: consecutive or window (see `fastumi convert`).
    #[arg(long, default_value = "consecutive")]
    relative: String,
    /// Frames per reference window, with --relative window.
    #[arg(long)]
    window: Option<usize>,
    /// action: next-state (the next frame's state; the last repeats) or state.
    #[arg(long, default_value = "next-state")]
    action: String,
    /// Task text of every episode (or of those not in --tasks).
    #[arg(long)]
    task: Option<String>,
    /// JSON file mapping episode file names to task texts.
    #[arg(long)]
    tasks: Option<PathBuf>,
    /// Arm the state is for (robot_type; kinematics for --state joint).
    #[arg(long, default_value = "xarm6")]
    robot: String,
    /// Rig file whose `[frames]` section gives the frames (default as `fastumi convert`).
    #[arg(long)]
    rig: Option<PathBuf>,
    /// Flange-to-TCP distance along the flange's z axis (m).
    #[arg(long, default_value_t = 0.172)]
    tcp_offset_m: f64,
    /// The gripper's largest opening (m), to normalize the gripper column.
    #[arg(long, default_value_t = 0.085)]
    gripper_max_width_m: f64,
    /// Image size: WIDTHxHEIGHT (centre-cropped to its aspect ratio, then resized), a side
    /// for square images, or native.
    #[arg(long, default_value = "224x224")]
    size: String,
    /// Dataset fps (default: the episodes' step rate).
    #[arg(long)]
    fps: Option<u32>,
    /// Video codec. Only av1 (rav1e, LeRobot's default codec) is built in.
    #[arg(long, default_value = "av1")]
    codec: String,
    /// AV1 quantizer 0..255 (lower: better quality, larger files).
    #[arg(long, default_value_t = VideoSettings::default().quantizer)]
    quantizer: u8,
    /// rav1e speed preset 0..10 (10: fastest).
    #[arg(long, default_value_t = VideoSettings::default().speed)]
    speed: u8,
    /// Keyframe interval (frames).
    #[arg(long, default_value_t = VideoSettings::default().gop)]
    gop: u32,
    /// Episodes prepared (read, converted, encoded) in parallel.
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Data parquet files roll over before this size (MB).
    #[arg(long, default_value_t = 100.0)]
    data_file_mb: f64,
    /// Video files roll over before this size (MB).
    #[arg(long, default_value_t = 200.0)]
    video_file_mb: f64,
    /// Print JSON instead of a table (no progress bar).
    #[arg(long)]
    json: bool,
}

/// Runs `fastumi export lerobot`.
pub fn run(args: Args) -> CmdResult {
    if args.codec != "av1" {
        return Err(format!(
            "--codec {:?}: this build encodes av1 only (pure-Rust rav1e); H.264 would need a C encoder",
            args.codec
        )
        .into());
    }
    let target =
        ConvertTarget::parse(&args.state).map_err(|e| e.to_string().replace("--to", "--state"))?;
    let relative = RelativeMode::parse(&args.relative, args.window)?;
    if target != ConvertTarget::RelTcp && (args.window.is_some() || args.relative != "consecutive")
    {
        return Err("--relative and --window apply to --state rel-tcp only".into());
    }
    let action = ActionMode::parse(&args.action)?;
    let size = ImageSize::parse(&args.size)?;
    let model = robots::by_name(&args.robot)?;
    if !args.tcp_offset_m.is_finite() {
        return Err("--tcp-offset-m must be finite".into());
    }
    let kinematics = Kinematics::new(
        &model,
        pose_from_xyz_rpy([0.0, 0.0, args.tcp_offset_m], [0.0; 3]),
    )?;
    let files = episode_files(&args.inputs)?;
    let frames = match &args.rig {
        Some(p) => frames_from_rig_file(p)?,
        None => {
            let (frames, why) = default_frames_for(&files);
            if !args.json {
                eprintln!("frames: {why}; pass --rig for your rig's [frames]");
            }
            frames
        }
    };
    let tasks = match &args.tasks {
        Some(p) => Tasks::load(p, args.task.clone())?,
        None => Tasks {
            default: args.task.clone(),
            ..Default::default()
        },
    };
    if tasks.default.is_none() && tasks.per_episode.is_empty() {
        return Err("give the episodes' task with --task \"...\" or --tasks FILE".into());
    }
    let convert = ConvertOptions {
        target,
        frames,
        kinematics,
        gripper_max_width_m: args.gripper_max_width_m,
        trajectory: TrajectoryOptions::default(),
        write: WriteOptions::default(),
        relative,
        copy_images: false,
    };
    let mut opts = LerobotOptions::new(convert, tasks);
    opts.action = action;
    opts.size = size;
    opts.fps = args.fps;
    opts.video = VideoSettings {
        fps: 0,
        quantizer: args.quantizer,
        speed: args.speed,
        gop: args.gop,
    };
    opts.jobs = args.jobs;
    opts.data_file_mb = args.data_file_mb;
    opts.video_file_mb = args.video_file_mb;

    let bar = crate::output::episode_bar(files.len(), args.json);
    let started = std::time::Instant::now();
    let encoded = std::sync::atomic::AtomicUsize::new(0);
    let summary = export_lerobot(&files, &args.out, &opts, &|e| match e {
        LerobotEvent::Frames { index, done, total } => {
            let all = encoded.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            let rate = all as f64 / started.elapsed().as_secs_f64().max(1e-3);
            let name = files
                .get(index)
                .map(|f| f.display().to_string())
                .unwrap_or_default();
            bar.set_message(format!("{name}: frame {done}/{total}, {rate:.1} frames/s"));
        }
        LerobotEvent::EpisodeDone { path, error, .. } => {
            if let Some(e) = error {
                bar.println(format!("FAILED {}: {e}", path.display()));
            }
            bar.inc(1);
        }
    });
    bar.finish_and_clear();
    let summary = summary?;
    if args.json {
        print_json(&summary)?;
    } else {
        let rows: Vec<Vec<String>> = summary
            .episodes
            .iter()
            .map(|o| {
                vec![
                    o.input.display().to_string(),
                    if o.error.is_some() { "FAILED" } else { "ok" }.into(),
                    o.episode_index.map(|i| i.to_string()).unwrap_or_default(),
                    o.frames.to_string(),
                    o.error.clone().unwrap_or_default(),
                ]
            })
            .collect();
        print_table(
            &["episode", "status", "episode_index", "frames", "error"],
            &rows,
        );
        println!(
            "{} exported ({} frames at {} fps, {} data / {} video files), {} failed, {:.2} s -> {}",
            summary.exported,
            summary.frames,
            summary.fps,
            summary.data_files,
            summary.video_files,
            summary.failed,
            summary.elapsed_s,
            summary.output.display()
        );
    }
    Ok(if summary.failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
