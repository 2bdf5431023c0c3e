//! `fastumi gopro`: Open GoPro HTTP control of a camera over USB.

use std::process::ExitCode;

use fastumi_gopro::{GoPro, GoProControlConfig, settings};
use fastumi_sdk::MonotonicClock;
use serde::Serialize;

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi gopro`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The camera's serial number (its USB address is 172.2X.1YZ.51 from the last digits).
    #[arg(long, global = true)]
    serial: Option<String>,
    /// `ip:port` instead of the serial (e.g. the simulator's).
    #[arg(long, global = true)]
    address: Option<String>,
    /// Print JSON.
    #[arg(long, global = true)]
    json: bool,
    #[command(subcommand)]
    what: What,
}

#[derive(Debug, clap::Subcommand)]
enum What {
    /// Camera info and state (busy, encoding, the rig's settings).
    Status,
    /// Claim wired control and set the rig's settings, e.g.
    /// `set --resolution 1080 --fps 60 --lens linear --hypersmooth off`.
    Set {
        /// Video resolution (`1080`, `2.7K`, `4K`, ... or `#<id>`).
        #[arg(long)]
        resolution: Option<String>,
        /// Frame rate (`60`, `30`, ...).
        #[arg(long)]
        fps: Option<String>,
        /// Lens (`linear`, `wide`, ...).
        #[arg(long)]
        lens: Option<String>,
        /// Hypersmooth (`off`, `low`, ...).
        #[arg(long)]
        hypersmooth: Option<String>,
    },
    /// Start or stop recording to the SD card.
    Shutter {
        /// `start` or `stop`.
        action: String,
    },
    /// Webcam mode: `start [--res 12] [--fov 4]`, `stop`, `status`.
    Webcam {
        /// `start`, `stop` or `status`.
        action: String,
        /// Resolution: 7 = 720p, 12 = 1080p.
        #[arg(long)]
        res: Option<u32>,
        /// Field of view: 0 wide, 2 narrow, 3 superview, 4 linear.
        #[arg(long)]
        fov: Option<u32>,
    },
}

#[derive(Serialize)]
struct Status {
    address: String,
    info: serde_json::Value,
    state: fastumi_gopro::CameraState,
}

/// Runs the chosen command.
pub fn run(args: Args) -> CmdResult {
    let mut config = GoProControlConfig {
        serial: args.serial.clone(),
        address: args.address.clone(),
        ..Default::default()
    };
    if let What::Set {
        resolution,
        fps,
        lens,
        hypersmooth,
    } = &args.what
    {
        config.resolution = resolution.clone();
        config.fps = fps.clone();
        config.lens = lens.clone();
        config.hypersmooth = hypersmooth.clone();
    }
    let gopro = GoPro::new(config, MonotonicClock::new())?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        match &args.what {
            What::Status => {
                let s = Status {
                    address: gopro.addr().to_string(),
                    info: gopro.info().await?,
                    state: gopro.state().await?,
                };
                print_status(&s, args.json)?;
            }
            What::Set { .. } => {
                let state = gopro.prepare().await?;
                let s = Status {
                    address: gopro.addr().to_string(),
                    info: gopro.info().await?,
                    state,
                };
                print_status(&s, args.json)?;
            }
            What::Shutter { action } => match action.as_str() {
                "start" => gopro.shutter(true).await?,
                "stop" => gopro.shutter(false).await?,
                other => return Err(format!("shutter {other:?}: expected start or stop").into()),
            },
            What::Webcam { action, res, fov } => match action.as_str() {
                "start" => gopro.webcam_start(*res, *fov).await?,
                "stop" => gopro.webcam_stop().await?,
                "status" => {
                    let w = gopro.webcam_status().await?;
                    if args.json {
                        print_json(&w)?;
                    } else {
                        println!("webcam status {} error {}", w.status, w.error);
                    }
                }
                other => {
                    return Err(format!("webcam {other:?}: expected start, stop or status").into());
                }
            },
        }
        Ok::<_, Box<dyn std::error::Error + Send + Sync>>(())
    })?;
    Ok(ExitCode::SUCCESS)
}

fn print_status(s: &Status, json: bool) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    if json {
        print_json(s)?;
        return Ok(());
    }
    let field = |k: &str| {
        s.info
            .get(k)
            .and_then(|v| v.as_str())
            .unwrap_or("?")
            .to_string()
    };
    println!(
        "{} (serial {}, firmware {}) at {}",
        field("model_name"),
        field("serial_number"),
        field("firmware_version"),
        s.address
    );
    println!(
        "busy {}  encoding {}  USB controlled {}",
        s.state.busy,
        s.state.encoding,
        s.state
            .usb_controlled
            .map(|b| b.to_string())
            .unwrap_or_else(|| "?".into())
    );
    let rows: Vec<Vec<String>> = s
        .state
        .settings
        .iter()
        .map(|(id, opt, name)| vec![settings::setting_name(*id), format!("{name} (#{opt})")])
        .collect();
    print_table(&["setting", "value"], &rows);
    Ok(())
}
