//! `fastumi export mcap`: one episode -> one MCAP file for Foxglove (library:
//! `fastumi_export::export_mcap`, docs/export.md).

use std::path::PathBuf;
use std::process::ExitCode;

use fastumi_export::image::ImageSize;
use fastumi_export::{McapOptions, export_mcap};
use fastumi_sdk::convert::{default_frames_for, frames_from_rig_file};

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi export mcap`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The episode file (raw or converted).
    input: PathBuf,
    /// MCAP file to create (must not exist).
    #[arg(long)]
    out: PathBuf,
    /// Rig file whose `[frames]` section gives the TCP of raw episodes (default as
    /// `fastumi convert`).
    #[arg(long)]
    rig: Option<PathBuf>,
    /// Image size: native, WIDTHxHEIGHT or a side.
    #[arg(long, default_value = "native")]
    size: String,
    /// JPEG quality of the camera frames (1..100).
    #[arg(long, default_value_t = 85)]
    jpeg_quality: u8,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// Runs `fastumi export mcap`.
pub fn run(args: Args) -> CmdResult {
    let frames = match &args.rig {
        Some(p) => frames_from_rig_file(p)?,
        None => {
            let (frames, why) = default_frames_for(std::slice::from_ref(&args.input));
            if !args.json {
                eprintln!("frames: {why}; pass --rig for your rig's [frames]");
            }
            frames
        }
    };
    let opts = McapOptions {
        frames,
        size: ImageSize::parse(&args.size)?,
        jpeg_quality: args.jpeg_quality,
        joint_names: Vec::new(),
    };
    let summary = export_mcap(&args.input, &args.out, &opts)?;
    if args.json {
        print_json(&summary)?;
    } else {
        let rows: Vec<Vec<String>> = summary
            .topics
            .iter()
            .map(|(t, n)| vec![t.clone(), n.to_string()])
            .collect();
        print_table(&["topic", "messages"], &rows);
        println!("{} bytes -> {}", summary.bytes, summary.output.display());
    }
    Ok(ExitCode::SUCCESS)
}
