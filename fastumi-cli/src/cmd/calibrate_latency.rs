//! `fastumi calibrate-latency`: the camera's latency relative to the tracker, from ~20 s of
//! waving the handheld in front of a printed ArUco marker (docs/camera.md). Prints the
//! rig-file line; `--write` puts it into the rig file's `[timing]`.

use std::path::PathBuf;
use std::process::ExitCode;

use fastumi_sdk::config::set_camera_latency_line;
use fastumi_sdk::latency::{LatencyConfig, LatencyEstimate, estimate, record};
use fastumi_sdk::sim::SimRigConfig;
use fastumi_sdk::{Clock, MonotonicClock, RigConfig, SimClock, sim_runtime};

use crate::output::{CmdResult, print_json};
use crate::rig_devices;

/// Arguments of `fastumi calibrate-latency`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig file whose camera and tracker are calibrated (and, with --write, updated).
    #[arg(long)]
    rig: PathBuf,
    /// How long to record (s): wave for all of it.
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
    /// The printed marker's id (DICT_4X4_50).
    #[arg(long, default_value_t = 7)]
    marker_id: usize,
    /// Lens scale (px per radian off the centre); default width / 2.2. Only its order of
    /// magnitude matters.
    #[arg(long)]
    focal_px: Option<f64>,
    /// Largest latency searched (s).
    #[arg(long, default_value_t = 0.4)]
    max_lag: f64,
    /// Write the result into the rig file's `[timing]` (other lines are kept).
    #[arg(long)]
    write: bool,
    /// `sim` (default for an all-simulated rig: faster than real time) or `real`.
    #[arg(long)]
    clock: Option<String>,
    /// Print the estimate as JSON.
    #[arg(long)]
    json: bool,
}

async fn run_on<K: Clock + Clone + 'static>(
    rig: &RigConfig,
    clock: K,
    a: &Args,
) -> Result<LatencyEstimate, Box<dyn std::error::Error + Send + Sync>> {
    let sim_cfg = SimRigConfig::from_rig(rig)?;
    let (mut tracker, mut camera) = rig_devices::open_recording_devices(rig, &sim_cfg, &clock)?;
    tracker.start().await?;
    camera.start().await?;
    eprintln!(
        "recording {:.0} s: wave the handheld left-right and up-down in front of marker {} (keep it in view)",
        a.seconds, a.marker_id
    );
    let rec = record(
        &mut *tracker,
        &mut *camera,
        &clock,
        a.seconds,
        a.marker_id,
        a.focal_px,
    )
    .await;
    let _ = camera.stop().await;
    let _ = tracker.stop().await;
    let rec = rec?;
    eprintln!(
        "marker found in {} of {} frames; {} tracker samples",
        rec.bearings.len(),
        rec.frames,
        rec.orientations.len()
    );
    let cfg = LatencyConfig {
        max_lag_s: a.max_lag,
        ..Default::default()
    };
    Ok(estimate(&rec, &cfg)?)
}

/// Runs the calibration.
pub fn run(a: Args) -> CmdResult {
    let rig = RigConfig::load(&a.rig)?;
    // A rig's GoPro is put into its recording mode for the calibration too, so the latency
    // measured is the one recordings will have.
    let (rig, camera_control) = crate::camera_control::split(rig)?;
    let _camera_awake = crate::camera_control::prepare(camera_control.as_ref())?;
    let all_sim = rig_devices::all_simulated(&rig);
    let clock = a
        .clock
        .clone()
        .unwrap_or_else(|| if all_sim { "sim" } else { "real" }.into());
    let mut est = match clock.as_str() {
        "sim" if !all_sim => {
            return Err("--clock sim needs an all-simulated rig".into());
        }
        "sim" => sim_runtime()?.block_on(async { run_on(&rig, SimClock::auto(), &a).await })?,
        "real" => tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?
            .block_on(async { run_on(&rig, MonotonicClock::new(), &a).await })?,
        other => return Err(format!("--clock {other:?}: expected sim or real").into()),
    };
    // Tracker stamps were used as received; the loop corrects them by tracker_latency_s,
    // so the camera's correction is relative to the corrected tracker time.
    let tracker_latency = rig.timing.map_or(0.0, |t| t.tracker_latency_s);
    est.latency_s += tracker_latency;
    if a.json {
        print_json(&est)?;
    } else {
        let segs: Vec<String> = est
            .segment_latencies_s
            .iter()
            .map(|s| format!("{:.1}", s * 1e3))
            .collect();
        println!(
            "camera latency relative to the tracker: {:.1} ms +/- {:.1} ms (peak correlation {:.3}; segments {} ms; {:.1} s compared)",
            est.latency_s * 1e3,
            est.std_error_s * 1e3,
            est.correlation,
            segs.join(", "),
            est.span_s
        );
        println!("[timing]\n{}", est.toml_line());
    }
    if a.write {
        let text = std::fs::read_to_string(&a.rig)
            .map_err(|e| fastumi_sdk::Error::io("reading", &a.rig, e))?;
        let updated = set_camera_latency_line(&text, &est.toml_line());
        // Never write a rig file that would not load.
        RigConfig::from_toml_str(&updated, &a.rig.display().to_string())?;
        let tmp = a.rig.with_extension("toml.tmp");
        std::fs::write(&tmp, &updated).map_err(|e| fastumi_sdk::Error::io("writing", &tmp, e))?;
        std::fs::rename(&tmp, &a.rig).map_err(|e| fastumi_sdk::Error::io("renaming", &a.rig, e))?;
        eprintln!("wrote [timing] camera_latency_s into {}", a.rig.display());
    }
    Ok(ExitCode::SUCCESS)
}
