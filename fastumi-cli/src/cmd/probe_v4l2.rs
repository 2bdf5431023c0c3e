//! `fastumi devices --probe`: the V4L2 capture nodes present, with their formats.

use std::process::ExitCode;

use crate::output::{CmdResult, print_json, print_table};
use crate::registry::Backend;

/// Prints the compiled-in backends and the V4L2 nodes found.
pub fn print(backends: &[Backend], json: bool) -> CmdResult {
    let found = fastumi_v4l2::probe();
    if json {
        print_json(&serde_json::json!({ "backends": backends, "v4l2": found }))?;
        return Ok(ExitCode::SUCCESS);
    }
    if found.is_empty() {
        println!(
            "v4l2: no /dev/video* devices (a UVC capture card appears as /dev/videoN when plugged in; see docs/camera.md)"
        );
        return Ok(ExitCode::SUCCESS);
    }
    let mut rows = Vec::new();
    for d in &found {
        let what = match (&d.error, d.capture) {
            (Some(e), _) => format!("cannot query: {e}"),
            (None, false) => "not a capture node (UVC metadata?)".into(),
            (None, true) if d.formats.is_empty() => "no formats".into(),
            (None, true) => String::new(),
        };
        if !what.is_empty() {
            rows.push(vec![d.path.clone(), d.card.clone(), what, String::new()]);
            continue;
        }
        for f in &d.formats {
            let sizes: Vec<String> = f
                .sizes
                .iter()
                .map(|s| {
                    let fps: Vec<String> = s.fps.iter().map(|r| format!("{r:.0}")).collect();
                    format!("{}x{}@{}", s.width, s.height, fps.join("/"))
                })
                .collect();
            rows.push(vec![
                d.path.clone(),
                d.card.clone(),
                format!(
                    "{} ({}){}",
                    f.fourcc,
                    f.description,
                    if f.supported { "" } else { " unsupported" }
                ),
                sizes.join(" "),
            ]);
        }
    }
    print_table(&["node", "card", "format", "sizes@fps"], &rows);
    Ok(ExitCode::SUCCESS)
}
