//! The last stage of `fastumi demo`: the committed demo ONNX policy
//! (`fastumi-sdk/policy/models/demo_policy.onnx`, built into the binary) drives the
//! simulated xArm 6 for a few simulated seconds through the execution loop, inference
//! with tract on its own low-priority inference thread (the simulated clock waits for it).

use std::path::{Path, PathBuf};
use std::time::Duration;

use fastumi_policy::onnx_build::{DEMO_GOAL_XYZ_M, DEMO_RATE_HZ};
use fastumi_policy::session::{RunBounds, default_start_joints, tcp_kinematics};
use fastumi_policy::{
    Adapter, OnnxModel, OnnxPolicy, PolicySpec, RunReport, SimDevices, run_on_sim,
};
use fastumi_sdk::execution::{ExecutionConfig, plot::plot_replay};
use fastumi_sdk::kinematics::robots;
use fastumi_sdk::sim::ScenarioConfig;
use fastumi_sdk::{SimClock, sim_runtime};
use serde::Serialize;

/// Simulated seconds the demo policy runs for.
pub const POLICY_SECONDS: f64 = 3.0;

/// The policy stage's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct PolicyRow {
    /// The run's figures, if it ran.
    pub report: Option<RunReport>,
    /// Distance of the TCP from the policy's goal at the start and at the end (mm).
    pub goal_distance_mm: [f64; 2],
    /// The plots written.
    pub plots: Vec<PathBuf>,
    /// Wall time of the stage (s).
    pub wall_s: f64,
    /// Why it failed, if it did.
    pub error: Option<String>,
}

/// Runs the demo policy on the simulated xArm 6 with the xArm Gripper.
pub fn policy_stage(plots: &Path) -> PolicyRow {
    let wall = std::time::Instant::now();
    let run = || -> fastumi_sdk::Result<(RunReport, [f64; 2], Vec<PathBuf>)> {
        let model = robots::by_name("xarm6")?;
        let profile = fastumi_sdk::GripperProfile::by_name("xarm-gripper")?;
        let mut spec = PolicySpec::onnx_default();
        spec.rate_hz = DEMO_RATE_HZ;
        let adapter = Adapter::new(spec, model.dof(), profile.max_width_m)?;
        let onnx = OnnxModel::from_bytes(
            fastumi_policy::DEMO_POLICY_ONNX,
            Path::new("demo_policy.onnx"),
            &adapter,
        )?;
        let policy = OnnxPolicy::new(onnx, adapter);
        let stats = policy.stats();
        let devices = SimDevices {
            start_joints: default_start_joints(&model, &profile)?,
            model: model.clone(),
            profile: profile.clone(),
            camera: None,
            scenario: ScenarioConfig::default(),
        };
        let rt = sim_runtime().map_err(|e| fastumi_sdk::Error::io("starting", "runtime", e))?;
        let (report, series) = rt.block_on(run_on_sim(
            &devices,
            policy,
            &stats,
            "demo_policy.onnx (built in)",
            SimClock::auto(),
            ExecutionConfig::default(),
            RunBounds::for_duration(Duration::from_secs_f64(POLICY_SECONDS)),
        ))?;
        let kin = tcp_kinematics(&model, &profile)?;
        let dist = |q: &[f64]| -> fastumi_sdk::Result<f64> {
            let p = kin.fk(q)?.translation.vector;
            let g = DEMO_GOAL_XYZ_M;
            Ok(((p.x - g[0]).powi(2) + (p.y - g[1]).powi(2) + (p.z - g[2]).powi(2)).sqrt() * 1e3)
        };
        let end = match series.arm_commands.last() {
            Some((_, q)) => dist(q)?,
            None => f64::NAN,
        };
        let d = [dist(&devices.start_joints)?, end];
        let files = plot_replay(plots, &series)?;
        Ok((report, d, files))
    };
    match run() {
        Ok((report, goal_distance_mm, plots)) => PolicyRow {
            report: Some(report),
            goal_distance_mm,
            plots,
            wall_s: wall.elapsed().as_secs_f64(),
            error: None,
        },
        Err(e) => PolicyRow {
            report: None,
            goal_distance_mm: [f64::NAN; 2],
            plots: Vec::new(),
            wall_s: wall.elapsed().as_secs_f64(),
            error: Some(e.to_string()),
        },
    }
}

/// Prints the stage.
pub fn print_stage(p: &PolicyRow) {
    println!(
        "\nRan the demo ONNX policy (a linear feedback law toward a goal 7 cm away, tract on its own low-priority thread) on the simulated xArm 6 for {POLICY_SECONDS:.0} s in {:.1} s of wall time:\n",
        p.wall_s
    );
    match (&p.report, &p.error) {
        (Some(r), _) => {
            super::run::print_report(r);
            println!(
                "\nTCP {:.1} mm from the policy's goal at the start, {:.1} mm at the end.",
                p.goal_distance_mm[0], p.goal_distance_mm[1]
            );
        }
        (None, e) => println!("FAILED: {}", e.clone().unwrap_or_default()),
    }
}
