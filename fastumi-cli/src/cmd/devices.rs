//! `fastumi devices`: the backends compiled in.

use std::process::ExitCode;

use crate::output::{CmdResult, print_json, print_table};
use crate::registry::backends;

/// Arguments of `fastumi devices`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also look for connected devices: V4L2 capture nodes with their formats, sizes and
    /// rates.
    #[arg(long)]
    probe: bool,
}

/// Lists the backends.
pub fn run(args: Args) -> CmdResult {
    let list = backends();
    if args.probe {
        return super::probe_v4l2::print(&list, args.json);
    }
    if args.json {
        print_json(&list)?;
    } else {
        let rows: Vec<Vec<String>> = list
            .iter()
            .map(|b| {
                vec![
                    b.family.to_string(),
                    b.name.to_string(),
                    b.crate_name.to_string(),
                    b.description.to_string(),
                ]
            })
            .collect();
        print_table(&["family", "backend", "crate", "description"], &rows);
    }
    Ok(ExitCode::SUCCESS)
}
