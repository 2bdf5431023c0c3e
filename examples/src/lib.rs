//! What the example programs do, as library functions: the binaries in `examples/` parse
//! their arguments and call these, and `tests/examples_run.rs` calls the same functions
//! against the simulators so the examples cannot rot.
//!
//! - [`handheld`]: record episodes from a rig file (`handheld_record`).
//! - [`xarm6`]: replay an episode on an xArm 6 (`xarm6_replay`).
//! - [`ur5e`]: replay an episode on a UR5e (`ur5e_replay`).
//! - [`fr3`]: replay an episode on a Franka FR3 with the Franka Hand (`fr3_replay`), on the
//!   robot's own clock; its arguments and loop settings are its own.
//!
//! This file holds what the two replay examples share: their arguments, the gripper choice
//! (`--gripper xarm|robotiq|sim`) and its profile, the in-process Robotiq simulator, the
//! loop's kinematics and settings, the replay run itself and its printout.

#![warn(missing_docs)]

pub mod fr3;
pub mod handheld;
pub mod ur5e;
pub mod xarm6;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use async_trait::async_trait;
use fastumi_robotiq::sim::serve_tcp;
use fastumi_robotiq::{RobotiqConfig, RobotiqGripper, RobotiqSim, RobotiqSimSettings, Transport};
use fastumi_sdk::device::RtuTunnel;
use fastumi_sdk::execution::{
    ExecutionConfig, ExecutionReport, Executor, LoopKinematics, ReplayPolicy, Target,
};
use fastumi_sdk::kinematics::Kinematics;
use fastumi_sdk::kinematics::csv::parse_joints;
use fastumi_sdk::sim::{SimCamera, SimGripper};
use fastumi_sdk::{
    Arm, ArmModel, Clock, DeviceInfo, Error, Gripper, GripperCommand, GripperProfile,
    MonotonicClock, Pose, Result, Stamped,
};
use nalgebra::{Translation3, UnitQuaternion};

/// Which gripper a replay example drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GripperChoice {
    /// The SDK's simulated gripper (no device), with the arm's usual gripper profile.
    Sim,
    /// The xArm Gripper, through the xArm controller's tool RS-485 proxy (code 124) on the
    /// arm's own connection. xArm only.
    Xarm,
    /// A Robotiq 2F-85 (`fastumi-robotiq`): the URCap socket on a UR arm, Modbus RTU over
    /// TCP elsewhere.
    Robotiq,
}

impl std::str::FromStr for GripperChoice {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "sim" => Ok(GripperChoice::Sim),
            "xarm" => Ok(GripperChoice::Xarm),
            "robotiq" => Ok(GripperChoice::Robotiq),
            other => Err(format!(
                "--gripper {other:?}: expected xarm, robotiq or sim"
            )),
        }
    }
}

impl GripperChoice {
    /// The profile (from `grippers/profiles/`, shipped in the SDK) whose compensation,
    /// flange-to-TCP offset and largest opening the replay uses. `sim` takes `sim_profile`.
    pub fn profile(self, sim_profile: &str) -> Result<GripperProfile> {
        GripperProfile::by_name(match self {
            GripperChoice::Sim => sim_profile,
            GripperChoice::Xarm => "xarm-gripper",
            GripperChoice::Robotiq => "robotiq-2f85",
        })
    }
}

/// The replay examples' command line.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayArgs {
    /// The arm's address; `None` starts the arm's simulator in-process on loopback.
    pub host: Option<String>,
    /// The gripper.
    pub gripper: GripperChoice,
    /// Where the Robotiq gripper is on the network, when it is not the default for the arm
    /// (the URCap at `host:63352` on UR; no default on xArm: the RTU-over-TCP converter's
    /// `HOST:PORT`). Used with a simulated arm too.
    pub gripper_address: Option<String>,
    /// The serial port of an RS-485 adapter the Robotiq is wired to (Modbus RTU, 115200 8N1),
    /// e.g. `/dev/ttyUSB0`; instead of `gripper_address`. Used with a simulated arm too, so
    /// a real gripper can be tried without an arm. Without either, and without `host`, a
    /// Robotiq simulator is started.
    pub gripper_serial: Option<String>,
    /// An episode file: `.json` (`{"dt_s", "joints", "gripper_width_m"}`) or joint CSV
    /// (what `fastumi ik` writes; replayed at `rate_hz`, gripper open).
    pub episode: Option<PathBuf>,
    /// Rate of a CSV episode's rows (Hz).
    pub rate_hz: f64,
    /// Length of the built-in demonstration (s) when no episode is given.
    pub seconds: f64,
    /// Print the execution report as JSON.
    pub json: bool,
}

impl Default for ReplayArgs {
    fn default() -> Self {
        ReplayArgs {
            host: None,
            gripper: GripperChoice::Sim,
            gripper_address: None,
            gripper_serial: None,
            episode: None,
            rate_hz: 30.0,
            seconds: 4.0,
            json: false,
        }
    }
}

/// The options both replay examples take, as their top comments list them.
pub const REPLAY_USAGE: &str = "[--host ADDR] [--gripper xarm|robotiq|sim] [--gripper-address HOST:PORT | --gripper-serial PATH] \
     [--episode FILE.json|FILE.csv] [--rate-hz HZ] [--seconds S] [--json]";

impl ReplayArgs {
    /// Parses the arguments after the program name; `gripper` is the default choice.
    pub fn parse(
        args: impl IntoIterator<Item = String>,
        gripper: GripperChoice,
    ) -> std::result::Result<Self, String> {
        let mut a = ReplayArgs {
            gripper,
            ..Default::default()
        };
        let mut it = args.into_iter();
        while let Some(k) = it.next() {
            let mut value = || it.next().ok_or(format!("{k} needs a value"));
            match k.as_str() {
                "--host" => a.host = Some(value()?),
                "--gripper" => a.gripper = value()?.parse()?,
                "--gripper-address" => a.gripper_address = Some(value()?),
                "--gripper-serial" => a.gripper_serial = Some(value()?),
                "--episode" => a.episode = Some(PathBuf::from(value()?)),
                "--rate-hz" => {
                    a.rate_hz = value()?.parse().map_err(|e| format!("--rate-hz: {e}"))?
                }
                "--seconds" => {
                    a.seconds = value()?.parse().map_err(|e| format!("--seconds: {e}"))?
                }
                "--json" => a.json = true,
                "-h" | "--help" => return Err(format!("usage: {REPLAY_USAGE}")),
                other => return Err(format!("unknown argument {other:?}; usage: {REPLAY_USAGE}")),
            }
        }
        if a.gripper_address.is_some() && a.gripper_serial.is_some() {
            return Err("give --gripper-address or --gripper-serial, not both".into());
        }
        if a.gripper != GripperChoice::Robotiq
            && (a.gripper_address.is_some() || a.gripper_serial.is_some())
        {
            return Err(
                "--gripper-address and --gripper-serial locate a Robotiq: add --gripper robotiq"
                    .into(),
            );
        }
        if !(a.rate_hz.is_finite() && a.rate_hz > 0.0 && a.rate_hz <= 1000.0) {
            return Err(format!("--rate-hz must be in (0, 1000], got {}", a.rate_hz));
        }
        if !(a.seconds.is_finite() && (0.2..=600.0).contains(&a.seconds)) {
            return Err(format!(
                "--seconds must be in [0.2, 600], got {}",
                a.seconds
            ));
        }
        Ok(a)
    }
}

/// A joint-space episode: time step, joints, gripper widths.
#[derive(Debug, Clone, PartialEq)]
pub struct JointEpisode {
    /// Time between rows (s).
    pub dt_s: f64,
    /// One joint vector per row (rad).
    pub joints: Vec<Vec<f64>>,
    /// One gripper opening per row (m).
    pub widths_m: Vec<f64>,
}

/// Reads an episode file for an arm with `dof` joints: JSON with `dt_s`, `joints` and
/// `gripper_width_m`, or joint CSV rows replayed at `rate_hz` with the gripper at
/// `open_width_m`.
pub fn load_episode(
    path: &std::path::Path,
    dof: usize,
    rate_hz: f64,
    open_width_m: f64,
) -> Result<JointEpisode> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| Error::io("reading", &name, e))?;
    let episode = if path.extension().is_some_and(|e| e == "json") {
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| Error::invalid_data(&name, e.to_string()))?;
        let dt_s = v["dt_s"]
            .as_f64()
            .ok_or_else(|| Error::invalid_data(&name, "dt_s missing or not a number"))?;
        let joints: Vec<Vec<f64>> = serde_json::from_value(v["joints"].clone())
            .map_err(|e| Error::invalid_data(&name, format!("joints: {e}")))?;
        let widths_m: Vec<f64> = serde_json::from_value(v["gripper_width_m"].clone())
            .map_err(|e| Error::invalid_data(&name, format!("gripper_width_m: {e}")))?;
        JointEpisode {
            dt_s,
            joints,
            widths_m,
        }
    } else {
        let joints: Vec<Vec<f64>> = parse_joints(&text, &name, dof)?
            .into_iter()
            .map(|(_, q)| q)
            .collect();
        JointEpisode {
            dt_s: 1.0 / rate_hz,
            widths_m: vec![open_width_m; joints.len()],
            joints,
        }
    };
    if !(episode.dt_s.is_finite() && episode.dt_s > 0.0) {
        return Err(Error::invalid_data(
            &name,
            format!("dt_s = {} must be > 0", episode.dt_s),
        ));
    }
    if let Some((i, q)) = episode
        .joints
        .iter()
        .enumerate()
        .find(|(_, q)| q.len() != dof)
    {
        return Err(Error::invalid_data(
            &name,
            format!("row {i} has {} joints, the arm has {dof}", q.len()),
        ));
    }
    if episode.joints.is_empty() {
        return Err(Error::invalid_data(&name, "no rows"));
    }
    Ok(episode)
}

/// The loop's kinematics: the SDK's solver for `model`, to the TCP of `profile` (the
/// flange-to-TCP offset along the flange's z).
pub fn loop_kinematics(model: &ArmModel, profile: &GripperProfile) -> Result<LoopKinematics> {
    let flange_to_tcp = Pose::from_parts(
        Translation3::new(0.0, 0.0, profile.flange_to_tcp_m),
        UnitQuaternion::identity(),
    );
    Ok(LoopKinematics::new(Kinematics::new(model, flange_to_tcp)?))
}

/// How long the loop may fall behind on a simulator before it stops: the simulator and the
/// loop share this machine's cores, and a busy desktop (or a CI host running tests side by
/// side) can hold a thread for a few hundred ms. The arm simulators' watchdogs allow as much.
pub const SIM_STALL_ALLOWANCE: Duration = Duration::from_millis(500);

/// The loop's settings for an arm with `control_period`. On a simulator the deadline
/// tolerance is raised to [`SIM_STALL_ALLOWANCE`]; on hardware the default (2 periods)
/// stands.
pub fn execution_config(simulated: bool, control_period: Duration) -> ExecutionConfig {
    let mut c = ExecutionConfig::default();
    if simulated && !control_period.is_zero() {
        c.safety.deadline_tolerance_periods =
            (SIM_STALL_ALLOWANCE.as_secs_f64() / control_period.as_secs_f64()).max(2.0);
    }
    c
}

/// The gripper a replay example drives, whichever was chosen.
pub enum ExampleGripper {
    /// The SDK's simulated gripper.
    Sim(SimGripper<MonotonicClock>),
    /// The xArm Gripper on the arm's connection.
    Xarm(fastumi_gripper_xarm::XArmGripper),
    /// A Robotiq gripper.
    Robotiq(RobotiqGripper),
}

impl std::fmt::Debug for ExampleGripper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExampleGripper::Sim(_) => f.write_str("ExampleGripper::Sim"),
            ExampleGripper::Xarm(g) => write!(f, "ExampleGripper::Xarm({g:?})"),
            ExampleGripper::Robotiq(g) => write!(f, "ExampleGripper::Robotiq({g:?})"),
        }
    }
}

macro_rules! each_gripper {
    ($self:ident, $g:ident => $e:expr) => {
        match $self {
            ExampleGripper::Sim($g) => $e,
            ExampleGripper::Xarm($g) => $e,
            ExampleGripper::Robotiq($g) => $e,
        }
    };
}

#[async_trait]
impl Gripper for ExampleGripper {
    fn info(&self) -> Result<DeviceInfo> {
        each_gripper!(self, g => g.info())
    }
    fn profile(&self) -> Result<GripperProfile> {
        each_gripper!(self, g => g.profile())
    }
    async fn connect(&mut self) -> Result<()> {
        each_gripper!(self, g => g.connect().await)
    }
    async fn activate(&mut self) -> Result<()> {
        each_gripper!(self, g => g.activate().await)
    }
    async fn disconnect(&mut self) -> Result<()> {
        each_gripper!(self, g => g.disconnect().await)
    }
    async fn width(&mut self) -> Result<Stamped<f64>> {
        each_gripper!(self, g => g.width().await)
    }
    async fn command(&mut self, command: GripperCommand) -> Result<()> {
        each_gripper!(self, g => g.command(command).await)
    }
}

/// A Robotiq simulator served in-process on a free loopback port until dropped.
#[derive(Debug)]
pub struct RobotiqSimHandle {
    /// The simulated gripper (to inspect after a run).
    pub sim: RobotiqSim,
    /// Where it listens.
    pub addr: std::net::SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
}

impl RobotiqSimHandle {
    /// Starts a Robotiq 2F-85 simulator speaking `transport` (`rtu-tcp` or `urcap`) on
    /// 127.0.0.1, moving ten times faster than hardware.
    pub async fn start(transport: Transport) -> Result<Self> {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .map_err(|e| Error::io("binding", "127.0.0.1:0 for the Robotiq simulator", e))?;
        let addr = listener
            .local_addr()
            .map_err(|e| Error::io("reading the address of", "the Robotiq simulator", e))?;
        let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
        let sim = RobotiqSim::new(RobotiqSimSettings::fast(), clock);
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let served = sim.clone();
        tokio::spawn(async move {
            let stop = async move {
                let _ = rx.await;
            };
            if let Err(e) = serve_tcp(transport, listener, served, stop).await {
                tracing::warn!("Robotiq simulator ended: {e}");
            }
        });
        Ok(RobotiqSimHandle {
            sim,
            addr,
            stop: Some(tx),
        })
    }
}

impl Drop for RobotiqSimHandle {
    fn drop(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
    }
}

/// A Robotiq 2F-85 over `transport` at `address` with the shipped 2F-85 profile.
/// The Robotiq a replay drives, and the simulator started for it if any.
///
/// An explicit `--gripper-serial` (Modbus RTU on that port) or `--gripper-address` (with
/// `network`: RTU over TCP on an xArm, the URCap socket on a UR) is used as given, with a
/// simulated arm too. Otherwise a Robotiq simulator speaking `network` is started when the
/// arm is simulated (no `host`), and on hardware `default_address(host)` is used; `None`
/// there is a configuration error naming both options.
pub async fn locate_robotiq(
    args: &ReplayArgs,
    network: Transport,
    default_address: impl Fn(&str) -> Option<String>,
) -> Result<(RobotiqGripper, Option<RobotiqSimHandle>)> {
    if let Some(path) = &args.gripper_serial {
        return Ok((robotiq_gripper(Transport::RtuSerial, path)?, None));
    }
    if let Some(address) = &args.gripper_address {
        return Ok((robotiq_gripper(network, address)?, None));
    }
    match &args.host {
        None => {
            let h = RobotiqSimHandle::start(network).await?;
            let g = robotiq_gripper(network, &h.addr.to_string())?;
            Ok((g, Some(h)))
        }
        Some(host) => match default_address(host) {
            Some(a) => Ok((robotiq_gripper(network, &a)?, None)),
            None => Err(robotiq_location_missing()),
        },
    }
}

/// The error for a Robotiq on hardware without a location.
fn robotiq_location_missing() -> Error {
    Error::config(
        "--gripper robotiq",
        "give --gripper-address HOST:PORT or --gripper-serial PATH",
    )
}

/// A Robotiq 2F-85 with its shipped profile on a bus `tunnel` carries (an xArm's tool
/// RS-485: `XArm::tool_bus`).
pub fn robotiq_over_tunnel(tunnel: Arc<dyn RtuTunnel>) -> Result<RobotiqGripper> {
    let profile = GripperChoice::Robotiq.profile("")?;
    let config = RobotiqConfig {
        profile: profile.name.clone(),
        ..RobotiqConfig::new(Transport::Tunnel, "")
    };
    RobotiqGripper::over_tunnel(config, profile, tunnel, Arc::new(MonotonicClock::new()))
}

/// A Robotiq 2F-85 with its shipped profile on `transport` at `address` (a path for
/// `rtu-serial`).
pub fn robotiq_gripper(transport: Transport, address: &str) -> Result<RobotiqGripper> {
    let profile = GripperChoice::Robotiq.profile("")?;
    let config = RobotiqConfig {
        profile: profile.name.clone(),
        ..RobotiqConfig::new(transport, address)
    };
    RobotiqGripper::with_profile(config, profile, Arc::new(MonotonicClock::new()))
}

/// What a simulated run left in the simulators, for the printout and the tests.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SimCheck {
    /// Set-points the arm simulator accepted.
    pub setpoints: u64,
    /// Set-points the arm simulator refused for crossing a limit (UR only).
    pub limit_violations: Option<usize>,
    /// Requests the Robotiq simulator answered.
    pub gripper_requests: Option<u64>,
    /// The gripper's opening in the simulator at the end (m).
    pub final_gripper_width_m: Option<f64>,
}

/// How a replay went.
#[derive(Debug)]
pub struct ReplayOutcome {
    /// The execution loop's report.
    pub report: ExecutionReport,
    /// The profile the compensation used.
    pub profile: GripperProfile,
    /// What the simulators saw (`None` on hardware).
    pub sim: Option<SimCheck>,
}

/// Replays `episode` through the execution loop on `arm` with `gripper`: the loop first
/// approaches the episode's first joints from wherever the arm is, then follows the rows.
pub async fn run_replay<A: Arm>(
    arm: &mut A,
    gripper: &mut ExampleGripper,
    model: &ArmModel,
    episode: &JointEpisode,
    simulated: bool,
) -> Result<ExecutionReport> {
    let first = episode
        .joints
        .first()
        .cloned()
        .ok_or_else(|| Error::invalid_data("episode", "no rows"))?;
    let policy = ReplayPolicy::from_joints(
        &episode.joints,
        &episode.widths_m,
        episode.dt_s,
        Duration::from_millis(500),
        Duration::from_millis(100),
    )?;
    let profile = gripper.profile()?;
    let kin = loop_kinematics(model, &profile)?;
    let period = arm.control_period().unwrap_or(Duration::from_millis(4));
    let mut exec = Executor::new(kin, execution_config(simulated, period))?
        .with_approach(Target::Joints(first));
    let clock = MonotonicClock::new();
    let r = exec
        .run(
            arm,
            gripper,
            None::<SimCamera<MonotonicClock>>,
            policy,
            &clock,
        )
        .await;
    let report = exec.last_report().clone();
    match r {
        Ok(_) => Ok(report),
        Err(e) => {
            eprintln!("{}", summary_line(&report));
            Err(e)
        }
    }
}

fn summary_line(report: &ExecutionReport) -> String {
    format!(
        "{} cycles at {:.1} ms over {:.2} s; {} late; {} gripper commands; peak velocity/acceleration/jerk at {:.0}%/{:.0}%/{:.0}% of the limits",
        report.cycles,
        report.period_s * 1e3,
        report.duration_s,
        report.late_cycles,
        report.gripper_commands,
        report.peak_ratio[0] * 100.0,
        report.peak_ratio[1] * 100.0,
        report.peak_ratio[2] * 100.0,
    )
}

/// Prints the outcome: one summary line (or the report as JSON) and the simulators' view.
pub fn print_outcome(outcome: &ReplayOutcome, json: bool) -> Result<()> {
    if json {
        let v = serde_json::json!({
            "profile": outcome.profile.name,
            "report": outcome.report,
            "simulator": outcome.sim,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&v)
                .map_err(|e| Error::invalid_data("report", e.to_string()))?
        );
        return Ok(());
    }
    println!(
        "gripper profile {} (compensation d_open {:.1} mm, d_close {:.1} mm, TCP {:.0} mm from the flange)",
        outcome.profile.name,
        outcome.profile.compensation.d_open_m * 1e3,
        outcome.profile.compensation.d_close_m * 1e3,
        outcome.profile.flange_to_tcp_m * 1e3
    );
    println!("{}", summary_line(&outcome.report));
    if let Some(s) = &outcome.sim {
        println!(
            "simulator: {} set-points accepted{}{}{}",
            s.setpoints,
            s.limit_violations
                .map(|n| format!(", {n} limit violations"))
                .unwrap_or_default(),
            s.gripper_requests
                .map(|n| format!(", {n} gripper requests"))
                .unwrap_or_default(),
            s.final_gripper_width_m
                .map(|w| format!(", gripper at {:.1} mm", w * 1e3))
                .unwrap_or_default(),
        );
    }
    Ok(())
}

/// The `main` of an example: runs `body` on a multi-threaded runtime and turns its error
/// into a message and a failure exit code.
pub fn run_main<F>(body: F) -> std::process::ExitCode
where
    F: std::future::Future<Output = Result<()>>,
{
    let rt = match tokio::runtime::Runtime::new() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the runtime: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    match rt.block_on(body) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
