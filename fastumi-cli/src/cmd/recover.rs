//! `fastumi recover DIR`: turns what a stopped or killed `fastumi record` left in
//! `DIR/.spool` into episode files: complete spools are written as they are; episodes cut
//! off mid-recording are recovered up to their last complete step and marked truncated, or
//! reported as lost with the reason (their files are left in place).

use std::path::PathBuf;
use std::process::ExitCode;

use fastumi_sdk::collect::recover::recover_dir;
use fastumi_sdk::episode::WriteOptions;

use crate::output::{CmdResult, print_json};

/// Arguments of `fastumi recover`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The output directory of the interrupted `fastumi record` (`--out`).
    dir: PathBuf,
    /// Deflate level 0-9 of the images, or `none`.
    #[arg(long, default_value = "4")]
    compression: String,
    /// Print JSON instead of lines.
    #[arg(long)]
    json: bool,
}

/// Recovers and writes every spooled episode of `dir`.
pub fn run(args: Args) -> CmdResult {
    if !args.dir.is_dir() {
        return Err(format!("{} is not a directory", args.dir.display()).into());
    }
    let compression = match args.compression.as_str() {
        "none" => None,
        s => match s.parse::<u32>() {
            Ok(l) if l <= 9 => Some(l),
            _ => return Err(format!("--compression {s:?}: expected 0-9 or none").into()),
        },
    };
    let options = WriteOptions {
        compression,
        ..Default::default()
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let report = rt.block_on(recover_dir(&args.dir, options))?;
    let failed = report.writes.iter().filter(|w| w.error.is_some()).count();
    if args.json {
        print_json(&report)?;
    } else {
        for r in &report.recovered {
            println!(
                "episode {}: cut off while recording; recovered {} step(s) up to {:.2} s ({} frames, {} tracker samples on disk), marked truncated",
                r.index, r.steps, r.last_step_s, r.frames, r.poses
            );
        }
        for l in &report.lost {
            println!("episode {}: lost: {}", l.index, l.reason);
        }
        for w in &report.writes {
            match &w.error {
                None => println!(
                    "wrote {} ({} steps, {:.1} s)",
                    w.path.display(),
                    w.steps,
                    w.write_s
                ),
                Some(e) => println!("FAILED {}: {e}", w.path.display()),
            }
        }
        if report.recovered.is_empty() && report.lost.is_empty() && report.writes.is_empty() {
            println!("nothing to recover in {}", args.dir.display());
        }
    }
    Ok(if failed == 0 && report.lost.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
