//! `fastumi bench franka`: the 1 kHz exchange against franka-sim, with the idle simulator's
//! own figures measured in the same run as the baseline.
//!
//! 1. **Baseline**: a bare franka-rs read loop (`Robot::read_once`, no motion) for the same
//!    time: how many states the simulator delivers, how many robot cycles it skips, and the
//!    wall-clock gaps between states. Anything the streaming run loses beyond this is ours.
//! 2. **Streaming**: `FrankaArm` enabled, one set-point per robot millisecond from a loop on
//!    the robot's clock ([`smooth_wave`] on joint 4): the 1 kHz thread's cycle
//!    compute (state arrival to command sent), lost states, underruns, and Franka's
//!    `control_command_success_rate` as the simulator reports it.

use std::time::{Duration, Instant};

use fastumi_core::device::{Arm, ArmModel};
use fastumi_core::{Clock, Error, Result};
use serde::Serialize;

use crate::sim::{FrankaSim, FrankaSimOptions};
use crate::{FrankaArm, FrankaConfig};

/// Median, 99th percentile and maximum.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Spread {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

impl Spread {
    /// Of `v` (any order); zeros when empty.
    pub fn of(v: &[f64]) -> Self {
        let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Spread::default();
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Spread {
            p50: at(0.5),
            p99: at(0.99),
            max: v[v.len() - 1],
        }
    }
}

/// One phase's figures.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Phase {
    /// Wall-clock length (s).
    pub wall_s: f64,
    /// Robot time covered (s).
    pub robot_s: f64,
    /// States received.
    pub states: u64,
    /// Robot cycles without a state.
    pub lost_states: u64,
    /// Lost states per 1000 robot cycles.
    pub lost_per_1000: f64,
    /// Wall-clock gap between consecutive states (ms).
    pub state_gap_ms: Spread,
    /// The 1 kHz thread's state-to-command time (µs); streaming only.
    pub cycle_compute_us: Option<Spread>,
    /// The loop's `servo_joints` call (µs); streaming only.
    pub servo_call_us: Option<Spread>,
    /// Mean `control_command_success_rate` while streaming.
    pub command_success_rate: Option<f64>,
    /// Cycles the set-point queue ran dry while moving.
    pub underruns: u64,
    /// Set-points dropped because the robot skipped their cycle.
    pub setpoints_skipped: u64,
}

/// The whole run.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// The idle simulator, a bare read loop.
    pub baseline: Phase,
    /// Streaming through `FrankaArm`.
    pub streaming: Phase,
    /// Robot time over wall time in the streaming phase.
    pub real_time_factor: f64,
}

/// Runs both phases for `seconds` of robot time each against a franka-sim started here.
pub fn run(python: std::path::PathBuf, model: ArmModel, seconds: f64) -> Result<BenchReport> {
    if !(seconds.is_finite() && (0.5..=600.0).contains(&seconds)) {
        return Err(Error::config(
            "bench franka",
            format!("--seconds {seconds} must lie in [0.5, 600]"),
        ));
    }
    let sim = FrankaSim::start(&FrankaSimOptions::new(python))?;
    let baseline = baseline(&sim.robot_address, seconds)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| Error::io("starting", "the benchmark runtime", e))?;
    let streaming = rt.block_on(streaming(&sim.robot_address, model, seconds))?;
    let real_time_factor = if streaming.wall_s > 0.0 {
        streaming.robot_s / streaming.wall_s
    } else {
        0.0
    };
    Ok(BenchReport {
        baseline,
        streaming,
        real_time_factor,
    })
}

fn baseline(address: &str, seconds: f64) -> Result<Phase> {
    let robot = franka::Robot::new(address, franka::RealtimeConfig::Ignore)
        .map_err(|e| Error::from(crate::FrankaArmError::from_franka("connect", e)))?;
    let read = |op| {
        robot
            .read_once()
            .map_err(|e| Error::from(crate::FrankaArmError::from_franka(op, e)))
    };
    let first = read("reading")?;
    let t0 = first.time.as_millis();
    let mut last = t0;
    let mut last_at = Instant::now();
    let wall0 = last_at;
    let mut gaps = Vec::new();
    let (mut states, mut lost) = (1u64, 0u64);
    while (last - t0) as f64 * 1e-3 < seconds {
        let s = read("reading")?;
        let now = Instant::now();
        let t = s.time.as_millis();
        lost += t.saturating_sub(last).saturating_sub(1);
        gaps.push(now.duration_since(last_at).as_secs_f64() * 1e3);
        last = t.max(last);
        last_at = now;
        states += 1;
    }
    let robot_s = (last - t0) as f64 * 1e-3;
    Ok(Phase {
        wall_s: wall0.elapsed().as_secs_f64(),
        robot_s,
        states,
        lost_states: lost,
        lost_per_1000: lost as f64 / (robot_s * 1e3).max(1.0) * 1e3,
        state_gap_ms: Spread::of(&gaps),
        ..Default::default()
    })
}

/// Joint 4's excursion at `t` (s): `A (1 - cos wt)^2`, 0.5 Hz, up to 0.1 rad. It starts and
/// ends each period at rest with zero acceleration, so the stream can stop after any whole
/// period without a jump (peak 0.2 rad/s, 0.75 rad/s^2).
pub fn smooth_wave(t: f64) -> f64 {
    let c = 1.0 - (std::f64::consts::TAU * 0.5 * t).cos();
    0.025 * c * c
}

async fn streaming(address: &str, model: ArmModel, seconds: f64) -> Result<Phase> {
    let mut arm = FrankaArm::new(FrankaConfig::simulator(address), model)?;
    arm.connect().await?;
    arm.enable().await?;
    let from = arm.joint_state().await?.value.positions;
    let clock = arm.clock();
    let t0 = clock.now();
    let wall0 = Instant::now();
    // Whole periods of the wave (2 s), so the stream ends at rest.
    let cycles = ((seconds / 2.0).ceil() * 2000.0) as u64;
    let mut servo_us = Vec::with_capacity(cycles as usize);
    for k in 0..cycles {
        clock.sleep_until(t0 + Duration::from_millis(k)).await;
        let t = k as f64 * 1e-3;
        let mut q = from.clone();
        q[3] += smooth_wave(t);
        let call = Instant::now();
        arm.servo_joints(&q).await?;
        servo_us.push(call.elapsed().as_secs_f64() * 1e6);
    }
    // Let the pipeline drain before stopping, so every set-point was sent.
    clock
        .sleep(Duration::from_millis(
            u64::from(arm.config().setpoint_lead_ms) + 5,
        ))
        .await;
    let wall_s = wall0.elapsed().as_secs_f64();
    let robot_s = clock.now().saturating_since(t0).as_secs_f64();
    arm.stop().await?;
    let stats = arm.stats();
    let compute: Vec<f64> = arm.cycle_compute_us().into_iter().map(f64::from).collect();
    let gaps: Vec<f64> = arm.state_gaps_ms().into_iter().map(f64::from).collect();
    arm.disconnect().await?;
    let states = stats.states;
    Ok(Phase {
        wall_s,
        robot_s,
        states,
        lost_states: stats.lost_states,
        lost_per_1000: stats.lost_states as f64 / (robot_s * 1e3).max(1.0) * 1e3,
        state_gap_ms: Spread::of(&gaps),
        cycle_compute_us: Some(Spread::of(&compute)),
        servo_call_us: Some(Spread::of(&servo_us)),
        command_success_rate: stats.mean_success_rate(),
        underruns: stats.underruns,
        setpoints_skipped: stats.setpoints_skipped,
    })
}
