//! `fastumi export zarr`: episodes -> UMI replay buffer (library:
//! `fastumi_sdk::umi_zarr::export_episodes`, docs/export.md); `export lerobot` and
//! `export mcap` live in their own modules.

use std::path::PathBuf;
use std::process::ExitCode;

use fastumi_sdk::RigConfig;
use fastumi_sdk::aruco::width::WidthCalibration;
use fastumi_sdk::convert::{default_frames_for, episode_files};
use fastumi_sdk::umi_zarr::{ExportEvent, ExportOptions, export_episodes};

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi export`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// What to export to.
    #[command(subcommand)]
    format: Format,
}

/// Export formats.
#[derive(Debug, clap::Subcommand)]
enum Format {
    /// UMI's replay-buffer layout (Zarr v2), for Diffusion Policy / UMI training.
    Zarr(ZarrArgs),
    /// A LeRobot v3.0 dataset (parquet + AV1 mp4), for LeRobot training.
    Lerobot(super::export_lerobot::Args),
    /// One MCAP file per episode, for Foxglove.
    Mcap(super::export_mcap::Args),
}

/// Arguments of `fastumi export zarr`.
#[derive(Debug, clap::Args)]
struct ZarrArgs {
    /// Episode files, or directories of `*.hdf5` episodes (exported in this order).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output store (a directory, or a file with --zip).
    #[arg(long)]
    out: PathBuf,
    /// Write a `.zarr.zip` instead of a directory store.
    #[arg(long)]
    zip: bool,
    /// Arm the poses are for (names the base frame; checked to exist).
    #[arg(long, default_value = "xarm6")]
    robot: String,
    /// Rig file whose `[frames]` section gives the frames (default: the public FastUMI
    /// xArm 6 constants, as `fastumi convert`).
    #[arg(long)]
    rig: Option<PathBuf>,
    /// Side of the square images (px).
    #[arg(long, default_value_t = 224)]
    size: u32,
    /// Episodes prepared in parallel.
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Profile file whose `[gripper_width]` calibration computes the width of episodes that
    /// have no gripper track (default: the --rig file's `[gripper_width]`, else the public
    /// tooling's numbers).
    #[arg(long)]
    profile: Option<PathBuf>,
    /// Refuse episodes without a gripper track instead of computing their width from the
    /// images.
    #[arg(long)]
    require_width: bool,
    /// Print JSON instead of a table (no progress bar).
    #[arg(long)]
    json: bool,
}

/// Runs `fastumi export`.
pub fn run(args: Args) -> CmdResult {
    let args = match args.format {
        Format::Zarr(a) => a,
        Format::Lerobot(a) => return super::export_lerobot::run(a),
        Format::Mcap(a) => return super::export_mcap::run(a),
    };
    fastumi_sdk::kinematics::robots::by_name(&args.robot)?;
    let rig = args.rig.as_ref().map(RigConfig::load).transpose()?;
    let frames = match (&rig, &args.rig) {
        (Some(rig), Some(p)) => match &rig.frames {
            Some(f) => Some(f.setup()?),
            None => {
                return Err(
                    format!("{}: no [frames] section (see docs/frames.md)", p.display()).into(),
                );
            }
        },
        _ => None,
    };
    let width_calibration = if args.require_width {
        None
    } else if let Some(p) = &args.profile {
        Some(WidthCalibration::load(p)?)
    } else if let Some(cal) = rig.as_ref().and_then(|r| r.gripper_width.clone()) {
        Some(cal)
    } else {
        if !args.json {
            eprintln!(
                "note: episodes without a gripper track get their width from the images with the public \
                 tooling's calibration (d_min 140 px, d_max 566 px at 1920 px); pass --profile for your rig's"
            );
        }
        Some(WidthCalibration::default())
    };
    let files = episode_files(&args.inputs)?;
    let frames = match frames {
        Some(f) => f,
        None => {
            let (frames, why) = default_frames_for(&files);
            if !args.json {
                eprintln!("frames: {why}; pass --rig for your rig's [frames]");
            }
            frames
        }
    };
    let bar = crate::output::episode_bar(files.len(), args.json);
    let opts = ExportOptions {
        frames,
        size: args.size,
        jobs: args.jobs,
        zip: args.zip,
        width_calibration,
    };
    let summary = export_episodes(&files, &args.out, &opts, &|e| match e {
        ExportEvent::EpisodeDone {
            path, steps, error, ..
        } => {
            let name = path.display();
            match error {
                None => bar.set_message(format!("{name}: {steps} steps")),
                Some(e) => bar.println(format!("FAILED {name}: {e}")),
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
                    o.steps.to_string(),
                    o.width.clone().unwrap_or_default(),
                    o.error.clone().unwrap_or_default(),
                ]
            })
            .collect();
        print_table(
            &["episode", "status", "steps", "gripper width", "error"],
            &rows,
        );
        println!(
            "{} exported ({} steps), {} failed, {:.2} s -> {}",
            summary.exported,
            summary.steps,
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
