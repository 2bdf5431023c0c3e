//! `fastumi replay EPISODE --robot fr3 --arm franka --address HOST`: the episode replayed on
//! a Franka FR3 (or franka-sim) through the SDK's execution loop, driven by the robot's own
//! clock (`FrankaArm::clock`), with the Franka Hand (`--hand-address`) or the simulated
//! gripper. The loop first approaches the episode's start configuration from wherever the
//! arm is, within the limits; every command the robot received is checked afterwards.

use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use fastumi_franka::{FrankaArm, FrankaConfig, Realtime};
use fastumi_franka_hand::{FrankaHand, FrankaHandConfig};
use fastumi_sdk::convert::frames_from_rig_file;
use fastumi_sdk::execution::{
    EpisodeReplayOptions, ExecutionReport, Executor, LoopKinematics, Percentiles, ReplayPolicy,
    Target, choose_start, demo_from_episode,
};
use fastumi_sdk::kinematics::IkOptions;
use fastumi_sdk::sim::{SimCamera, SimGripper};
use fastumi_sdk::{Arm, Gripper, MonotonicClock};
use serde::Serialize;

use super::replay::{Args, model_by_name, profile_by_name};
use crate::output::{CmdResult, print_json, print_table};

/// What a Franka replay reports.
#[derive(Debug, Serialize)]
struct FrankaReplay {
    episode: String,
    execution: ExecutionReport,
    /// TCP position error, FK of each command against the compensated target (mm).
    tracking_mm: Percentiles,
    /// Peak |velocity|, |acceleration|, |jerk| of the commands the robot received over
    /// their limits (finite differences in robot time).
    command_peak_ratio: [f64; 3],
    lost_states: u64,
    command_success_rate: Option<f64>,
    underruns: u64,
    start_branches: (usize, usize),
}

fn gripper_for(
    args: &Args,
    profile: &fastumi_sdk::GripperProfile,
    clock: Arc<dyn fastumi_sdk::Clock>,
) -> fastumi_sdk::Result<Box<dyn Gripper>> {
    Ok(match &args.hand_address {
        Some(addr) => Box::new(FrankaHand::new(
            FrankaHandConfig {
                address: addr.clone(),
                profile: profile.name.clone(),
                ..Default::default()
            },
            clock,
        )?),
        None => Box::new(SimGripper::new(profile.clone(), MonotonicClock::new())?),
    })
}

fn peak_ratios(log: &[(u64, [f64; 7])], model: &fastumi_sdk::ArmModel) -> [f64; 3] {
    // Finite differences assume uniform steps: acceleration needs two consecutive 1 ms
    // windows, jerk three. Across a skipped robot cycle the chain restarts (velocity over the
    // gap is still checked, as an average); an acceleration that does not exist yet is not
    // taken as zero, which made every restart look like a jerk of a / 1 ms.
    let mut worst = [0.0f64; 3];
    let mut prev: Option<([f64; 7], Option<[f64; 7]>)> = None;
    for w in log.windows(2) {
        let dt_ms = w[1].0.saturating_sub(w[0].0);
        let dt = dt_ms.max(1) as f64 * 1e-3;
        let mut v = [0.0; 7];
        for (j, vj) in v.iter_mut().enumerate() {
            *vj = (w[1].1[j] - w[0].1[j]) / dt;
            worst[0] = worst[0].max(vj.abs() / model.limits[j].velocity);
        }
        let mut acc = None;
        if dt_ms == 1
            && let Some((vp, ap)) = prev
        {
            let mut a = [0.0; 7];
            for j in 0..7 {
                let l = model.limits[j];
                a[j] = (v[j] - vp[j]) / dt;
                worst[1] = worst[1].max(a[j].abs() / l.acceleration);
                if let Some(ap) = ap {
                    worst[2] = worst[2].max(((a[j] - ap[j]) / dt).abs() / l.jerk);
                }
            }
            acc = Some(a);
        }
        prev = (dt_ms == 1).then_some((v, acc));
    }
    worst
}

/// Runs the replay; `args` is `fastumi replay`'s.
pub fn run(
    args: &Args,
    episode: &Path,
    robot: &str,
    gripper: &str,
    rig: Option<&Path>,
    json: bool,
) -> CmdResult {
    let model = model_by_name(robot)?;
    if model.name != "franka_fr3" {
        return Err(format!("--arm franka drives an FR3: use --robot fr3, not {robot}").into());
    }
    let address = args
        .address
        .clone()
        .ok_or("--arm franka needs --address HOST (the FCI address, or franka-sim's)")?;
    let realtime = match args.realtime.as_str() {
        "enforce" => Realtime::Enforce,
        "ignore" => Realtime::Ignore,
        other => return Err(format!("--realtime {other:?}: expected enforce or ignore").into()),
    };
    let profile = profile_by_name(gripper)?;
    let mut opts = EpisodeReplayOptions::new(model.clone(), profile.clone());
    if let Some(rig) = rig {
        opts.frames = frames_from_rig_file(rig)?;
    }
    let config = if realtime == Realtime::Ignore {
        FrankaConfig {
            address,
            ..FrankaConfig::simulator("")
        }
    } else {
        FrankaConfig {
            address,
            ..Default::default()
        }
    };

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let out = rt.block_on(async {
        let mut arm = FrankaArm::new(config, model.clone())?;
        arm.connect().await?;
        let here = arm.joint_state().await?.value.positions;
        opts.start_joints = Some(here);
        let ep = fastumi_sdk::episode::read_episode(episode)?;
        let kin = opts.kinematics()?;
        let demo = demo_from_episode(&ep, &kin, &opts, &episode.display().to_string())?;
        let start = choose_start(&demo, &opts)?;
        let mut config = opts.config.clone();
        config.lookahead_s = config.lookahead_s.max(2.0 * demo.dt_s);
        config.safety.orientation_cone = Some(demo.orientation_cone(opts.cone_half_angle_rad, 5));
        config.safety.deadline_tolerance_periods = arm.config().loop_deadline_tolerance_periods();
        config.limit_fraction = fastumi_franka::RECOMMENDED_LIMIT_FRACTION;
        config.record_trace = true;
        let policy = ReplayPolicy::from_tcp_poses(
            &demo.tcp,
            &demo.widths_m,
            demo.dt_s,
            Duration::from_millis(500),
            Duration::from_millis(50),
        )?;
        let loop_kin = LoopKinematics {
            kinematics: kin,
            options: IkOptions {
                max_iterations: 60,
                max_restarts: 0,
                ..IkOptions::default()
            },
        };
        let clock = arm.clock();
        let mut hand = gripper_for(args, &profile, Arc::new(clock.clone()))?;
        let mut exec =
            Executor::new(loop_kin, config)?.with_approach(Target::Joints(start.joints.clone()));
        let result = exec
            .run(
                &mut arm,
                &mut hand,
                None::<SimCamera<MonotonicClock>>,
                policy,
                &clock,
            )
            .await;
        let report = exec.last_report().clone();
        if let Err(e) = &result {
            if report.fault.is_none() {
                return Err(fastumi_sdk::Error::invalid_data("replay", e.to_string()));
            }
        }
        let kin = &exec.kinematics().kinematics;
        let mut err = Vec::new();
        for rec in &report.trace {
            if let Some(want) = rec.compensated_tcp {
                let got = kin.fk(&rec.commanded)?;
                err.push((got.translation.vector - want.translation.vector).norm() * 1e3);
            }
        }
        let stats = arm.stats();
        Ok::<_, fastumi_sdk::Error>(FrankaReplay {
            episode: episode.display().to_string(),
            tracking_mm: Percentiles::of(&err),
            command_peak_ratio: peak_ratios(&arm.command_log(), &model),
            lost_states: stats.lost_states,
            command_success_rate: stats.mean_success_rate(),
            underruns: stats.underruns,
            start_branches: (start.feasible, start.candidates),
            execution: report,
        })
    })?;
    if json {
        print_json(&out)?;
    } else {
        let e = &out.execution;
        print_table(
            &["", "figures"],
            &[
                vec![
                    "replay".into(),
                    format!(
                        "{} on the Franka FR3, {} cycles of 1 ms robot time ({:.2} s), {}",
                        out.episode,
                        e.cycles,
                        e.duration_s,
                        e.fault.clone().unwrap_or_else(|| "no fault".into())
                    ),
                ],
                vec![
                    "tracking".into(),
                    format!(
                        "commanded TCP vs target: median {:.2} mm, p99 {:.2} mm, max {:.2} mm",
                        out.tracking_mm.p50, out.tracking_mm.p99, out.tracking_mm.max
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
                    "commands".into(),
                    format!(
                        "as the robot received them: peak velocity {:.3}, acceleration {:.3}, jerk {:.3} of the limits",
                        out.command_peak_ratio[0],
                        out.command_peak_ratio[1],
                        out.command_peak_ratio[2]
                    ),
                ],
                vec![
                    "link".into(),
                    format!(
                        "{} lost states, command success rate {}, {} underruns",
                        out.lost_states,
                        out.command_success_rate
                            .map(|r| format!("{r:.4}"))
                            .unwrap_or_else(|| "-".into()),
                        out.underruns
                    ),
                ],
                vec![
                    "start".into(),
                    format!(
                        "{} of {} start branches carry IK through the episode",
                        out.start_branches.0, out.start_branches.1
                    ),
                ],
            ],
        );
    }
    Ok(if out.execution.fault.is_none() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Joint 0 at constant acceleration `a` (rad/s²), one command per ms, with the robot
    /// cycle at `skip` missing; from `flip` on the acceleration is `-a`.
    fn log(a: f64, skip: u64, flip: u64) -> Vec<(u64, [f64; 7])> {
        let mut q = [0.0; 7];
        let (mut v, mut out) = (0.0, Vec::new());
        for t in 0..60u64 {
            let acc = if t >= flip { -a } else { a };
            v += acc * 1e-3;
            q[0] += v * 1e-3;
            if t != skip {
                out.push((t, q));
            }
        }
        out
    }

    #[test]
    fn a_skipped_robot_cycle_is_no_jerk_and_a_real_jerk_is_caught() {
        let model = super::super::replay::model_by_name("fr3").unwrap();
        let a = 0.5 * model.limits[0].acceleration;
        let smooth = peak_ratios(&log(a, 30, u64::MAX), &model);
        assert!((smooth[1] - 0.5).abs() < 0.01, "{smooth:?}");
        assert!(
            smooth[2] < 0.01,
            "a skipped cycle read as a jerk: {smooth:?}"
        );
        // Reversing the acceleration within one ms is a jerk of 2a / 1 ms.
        let jerky = peak_ratios(&log(a, 30, 45), &model);
        let want = 2.0 * a / 1e-3 / model.limits[0].jerk;
        assert!(
            (jerky[2] - want).abs() < 0.01 * want,
            "{jerky:?}, want {want}"
        );
    }
}
