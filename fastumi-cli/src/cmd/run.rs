//! `fastumi run`: a learned policy (an openpi-protocol server or a local ONNX model) drives
//! the rig's arm through the execution loop (library: `fastumi_policy::run_policy`); the
//! devices come from the rig file (`crate::run_devices`), simulated by default.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use fastumi_policy::session::{
    RunBounds, default_start_joints, loop_kinematics, run_policy, tcp_kinematics,
};
use fastumi_policy::{
    Adapter, ClientOptions, OnnxPolicy, OpenPiClient, OpenPiPolicy, PolicySpec, PolicyStats,
    RunReport, SimDevices,
};
use fastumi_sdk::config::RigConfig;
use fastumi_sdk::execution::{ExecutionConfig, Policy, ReplaySeries, plot::plot_replay};
use fastumi_sdk::sim::SimRigConfig;
use fastumi_sdk::{Arm, Clock, Gripper, MonotonicClock};
use serde::Serialize;
use tokio::sync::watch;

use crate::output::{CmdResult, print_json, print_table};
use crate::rig_devices::SIM;
use crate::run_devices::open_run_devices;

/// Arguments of `fastumi run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The policy: `ws://HOST:PORT` (an openpi-protocol server) or a `.onnx` model file.
    #[arg(long)]
    policy: String,
    /// Rig file (its [arm], [gripper], [camera]); default: the all-simulated rig.
    #[arg(long)]
    rig: Option<PathBuf>,
    /// Policy description (TOML: names, state and action layouts, rate; docs/policies.md);
    /// default: tcp state and actions at 10 Hz.
    #[arg(long)]
    policy_config: Option<PathBuf>,
    /// Arm model: xarm6, ur5e or fr3 (franka_fr3).
    #[arg(long, default_value = "xarm6")]
    robot: String,
    /// Gripper profile name or file.
    #[arg(long, default_value = "xarm-gripper")]
    gripper: String,
    /// Seconds to run the policy for (the arm then finishes the planned actions and comes
    /// to rest).
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Start joints (rad, comma-separated); default: FastUMI's published start pose.
    #[arg(long, value_delimiter = ',')]
    start_joints: Option<Vec<f64>>,
    /// Execution-loop settings (TOML, `fastumi_sdk::execution::ExecutionConfig`: safety
    /// checks, look-ahead, deadline tolerance); default: the loop's defaults.
    #[arg(long)]
    execution_config: Option<PathBuf>,
    /// Sent as `Authorization: Api-Key <KEY>` to a policy server.
    #[arg(long)]
    api_key: Option<String>,
    /// Write PNG plots (TCP target vs executed, tracking error, joint velocity) into DIR.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Output<'a> {
    report: &'a RunReport,
    plots: &'a [PathBuf],
}

fn is_server(policy: &str) -> bool {
    policy.starts_with("ws://") || policy.starts_with("wss://")
}

/// Runs the policy and prints the report.
pub fn run(args: Args) -> CmdResult {
    if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= 24.0 * 3600.0) {
        return Err(format!("--duration must be in (0, 86400] s, got {}", args.duration).into());
    }
    let rig = match &args.rig {
        Some(p) => RigConfig::load(p)?,
        None => RigConfig::default(),
    };
    crate::run_devices::check_camera(&rig)?;
    let sim = SimRigConfig::from_rig(&rig)?;
    let real_arm = rig.arm.as_ref().is_some_and(|a| a.backend != SIM);
    if real_arm && args.start_joints.is_some() {
        return Err(
            "--start-joints sets where a simulated arm starts; a real arm starts where it is"
                .into(),
        );
    }
    let model = super::replay::model_by_name(&args.robot)?;
    let profile = super::replay::profile_by_name(&args.gripper)?;
    let server = is_server(&args.policy);
    let spec = match &args.policy_config {
        Some(p) => PolicySpec::load(p)?,
        None if server => PolicySpec::openpi_default(),
        None => PolicySpec::onnx_default(),
    };
    let start_joints = match &args.start_joints {
        Some(q) => {
            model.check_positions(q)?;
            q.clone()
        }
        None => default_start_joints(&model, &profile)?,
    };
    let devices = SimDevices {
        camera: spec.image.is_some().then(|| sim.camera.clone()),
        scenario: sim.scenario.clone(),
        model: model.clone(),
        profile: profile.clone(),
        start_joints,
    };
    let adapter = Adapter::new(spec, model.dof(), profile.max_width_m)?;
    let config = match &args.execution_config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).map_err(|e| fastumi_sdk::Error::io("reading", p, e))?;
            let c: ExecutionConfig = toml::from_str(&text)
                .map_err(|e| fastumi_sdk::Error::config(p.display().to_string(), e.to_string()))?;
            c.validate()?;
            c
        }
        None => ExecutionConfig::default(),
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let (stop_tx, stop_rx) = watch::channel(false);
    let bounds = RunBounds {
        duration: Some(Duration::from_secs_f64(args.duration)),
        stop: stop_rx,
    };
    let (report, series) = rt.block_on(async {
        // Everything that can refuse (the model, the server) is checked here, before the
        // arm is connected.
        let label = args.policy.clone();
        if server {
            let client = OpenPiClient::connect(
                &args.policy,
                ClientOptions {
                    api_key: args.api_key.clone(),
                    ..Default::default()
                },
            )
            .await?;
            if !args.json {
                eprintln!(
                    "connected to {}; server metadata: {}",
                    args.policy,
                    client.metadata()
                );
            }
            let policy = OpenPiPolicy::new(client, adapter);
            let stats = policy.stats();
            drive(
                &rig, &sim, &devices, policy, stats, &label, config, bounds, stop_tx, args.json,
            )
            .await
        } else {
            let policy = OnnxPolicy::load(Path::new(&args.policy), adapter)?;
            if !args.json {
                eprintln!(
                    "loaded {} (actions {:?})",
                    args.policy,
                    policy.model().output_shape()
                );
            }
            let stats = policy.stats();
            drive(
                &rig, &sim, &devices, policy, stats, &label, config, bounds, stop_tx, args.json,
            )
            .await
        }
    })?;
    let plots = match &args.plot {
        Some(dir) => plot_replay(dir, &series)?,
        None => Vec::new(),
    };
    if args.json {
        print_json(&Output {
            report: &report,
            plots: &plots,
        })?;
    } else {
        println!(
            "\nRan {} on the {} ({}) with {} ({}):\n",
            report.policy,
            report.robot,
            backend_label(rig.arm.as_ref()),
            report.gripper,
            backend_label(rig.gripper.as_ref())
        );
        print_report(&report);
        for p in &plots {
            println!("plot: {}", p.display());
        }
    }
    Ok(if report.execution.fault.is_none() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn backend_label(section: Option<&fastumi_sdk::config::DeviceSection>) -> String {
    match section.map_or(SIM, |s| s.backend.as_str()) {
        SIM => "simulated".into(),
        b => format!("backend {b}"),
    }
}

#[allow(clippy::too_many_arguments)]
/// The run, with Ctrl-C raising the stop signal and a progress line every second.
async fn drive<P: Policy + 'static>(
    rig: &RigConfig,
    sim_rig: &SimRigConfig,
    devices: &SimDevices,
    policy: P,
    stats: PolicyStats,
    label: &str,
    mut config: ExecutionConfig,
    bounds: RunBounds,
    stop_tx: watch::Sender<bool>,
    quiet: bool,
) -> fastumi_sdk::Result<(RunReport, ReplaySeries)> {
    let clock = MonotonicClock::new();
    let ctrl_c = tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            eprintln!(
                "\nCtrl-C: stopping (the arm finishes the planned actions and comes to rest)"
            );
            let _ = stop_tx.send(true);
        }
    });
    let progress = {
        let stats = stats.clone();
        let clock = clock.clone();
        tokio::spawn(async move {
            if quiet {
                return;
            }
            let mut tick = tokio::time::interval(Duration::from_secs(1));
            tick.tick().await;
            loop {
                tick.tick().await;
                let l = stats.latency_ms();
                eprintln!(
                    "t {:6.1} s  chunks {:4}  inference last {:7.2} ms, p50 {:7.2} ms, p99 {:7.2} ms",
                    clock.now().as_secs_f64(),
                    stats.inferences(),
                    stats.last_ms().unwrap_or(f64::NAN),
                    l.p50,
                    l.p99
                );
            }
        })
    };
    let r = async {
        let mut d = open_run_devices(rig, sim_rig, devices, devices.camera.is_some(), &clock)
            .await
            .map_err(|e| fastumi_sdk::Error::config("rig", e))?;
        if !quiet {
            eprintln!(
                "devices: arm {}, gripper {}, camera {}",
                d.backends[0], d.backends[1], d.backends[2]
            );
        }
        let model = d.arm.model()?;
        let profile = d.gripper.profile()?;
        let kin = loop_kinematics(tcp_kinematics(&model, &profile)?);
        if let Some(n) = d.loop_needs {
            let s = &mut config.safety;
            s.deadline_tolerance_periods = s
                .deadline_tolerance_periods
                .max(n.min_deadline_tolerance_periods);
            config.limit_fraction = config.limit_fraction.min(n.max_limit_fraction);
        }
        // The loop on the arm's clock when it has one of its own (a Franka's robot time),
        // else on the host's; the camera stays on the host's.
        let loop_clock: std::sync::Arc<dyn Clock> = d
            .loop_clock
            .take()
            .unwrap_or_else(|| std::sync::Arc::new(clock.clone()));
        run_policy(
            &mut d.arm,
            &mut d.gripper,
            d.camera,
            policy,
            &stats,
            label,
            &loop_clock,
            kin,
            config,
            bounds,
        )
        .await
    }
    .await;
    progress.abort();
    ctrl_c.abort();
    r
}

/// Prints the figures of a run as tables.
pub fn print_report(r: &RunReport) {
    let e = &r.execution;
    let rows = vec![
        vec![
            "run".to_string(),
            format!(
                "{:.2} s, {} cycles of {:.1} ms, {} chunks, {} faults{}",
                e.duration_s,
                e.cycles,
                e.period_s * 1e3,
                e.chunks,
                usize::from(e.fault.is_some()),
                e.fault
                    .as_ref()
                    .map(|f| format!(" ({f})"))
                    .unwrap_or_default()
            ),
        ],
        vec![
            "inference".into(),
            format!(
                "{} inferences, latency p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; {} observations not ready yet",
                r.inferences, r.latency_ms.p50, r.latency_ms.p99, r.latency_ms.max, r.not_ready
            ),
        ],
        vec![
            "tracking".into(),
            format!(
                "policy target vs executed: position median {:.2} mm, p99 {:.2} mm, max {:.2} mm; orientation median {:.3} deg, max {:.2} deg",
                r.tracking_mm.p50,
                r.tracking_mm.p99,
                r.tracking_mm.max,
                r.tracking_deg.p50,
                r.tracking_deg.max
            ),
        ],
        vec![
            "compute".into(),
            format!(
                "per cycle p50 {:.1} us, p99 {:.1} us, max {:.1} us",
                e.compute_us.p50, e.compute_us.p99, e.compute_us.max
            ),
        ],
        vec![
            "peaks".into(),
            format!(
                "worst joint at {:.3} of its velocity, {:.3} of its acceleration, {:.3} of its jerk limit",
                e.peak_ratio[0], e.peak_ratio[1], e.peak_ratio[2]
            ),
        ],
        vec![
            "safety".into(),
            format!(
                "{} refused targets{}, {} actions skipped (late), {} late cycles, {} gripper commands",
                e.rejections.values().sum::<u64>(),
                if e.rejections.is_empty() {
                    String::new()
                } else {
                    format!(" {:?}", e.rejections)
                },
                e.actions_skipped,
                e.late_cycles,
                e.gripper_commands
            ),
        ],
    ];
    print_table(&["", "figures"], &rows);
}
