//! Replaying an episode file on the simulated arm: the library call behind `fastumi replay`
//! (and the replay step of `fastumi demo`).

use std::path::Path;

use nalgebra::{Translation3, UnitQuaternion};

use super::arm_kinematics::LoopKinematics;
use super::config::ExecutionConfig;
use super::replay::{DemoEpisode, ReplayReport, ReplaySeries};
// Defined beside the report that carries it, so `replay` needs nothing from this module.
pub use super::replay::StartChoice;
use crate::device::{ArmModel, GripperProfile};
use crate::episode::{AttrValue, Episode, QposLayout, read_episode};
use crate::error::{Error, Result};
use crate::frames::{FrameSetup, absolute_tcp};
use crate::geometry::Pose;
use crate::kinematics::{IkOptions, Kinematics};

/// What [`replay_episode`] needs besides the file.
#[derive(Debug, Clone)]
pub struct EpisodeReplayOptions {
    /// The arm to replay on (its simulated twin).
    pub model: ArmModel,
    /// The gripper on the arm (compensation, TCP offset, largest opening).
    pub profile: GripperProfile,
    /// Frames for raw episodes (tracker poses), converted in memory.
    pub frames: FrameSetup,
    /// The loop's settings; the orientation cone is filled from the demonstration when
    /// `None`.
    pub config: ExecutionConfig,
    /// Half angle of the orientation cone around the demonstrated tool directions (rad).
    pub cone_half_angle_rad: f64,
    /// Sample rate assumed when the file has no step times (public-layout files), Hz.
    pub default_rate_hz: f64,
    /// Where the simulated arm starts. `None`: at the start configuration (the IK solution
    /// of the first pose), so the replay tracks from its first cycle. `Some(q)`: at `q`, and
    /// the loop first moves it to the start configuration (a jerk-limited joint move, the
    /// approach, reported apart from the tracking figures), as a real arm would start.
    pub start_joints: Option<Vec<f64>>,
}

impl EpisodeReplayOptions {
    /// Defaults for `model` and `profile`: FastUMI's public xArm 6 frames, the default loop
    /// configuration, a 0.3 rad cone, 20 Hz for files without step times.
    pub fn new(model: ArmModel, profile: GripperProfile) -> Self {
        EpisodeReplayOptions {
            model,
            profile,
            frames: crate::convert::public_xarm6_frames(),
            config: ExecutionConfig::default(),
            cone_half_angle_rad: 0.3,
            default_rate_hz: 20.0,
            start_joints: None,
        }
    }

    /// The kinematics to the gripper's TCP.
    pub fn kinematics(&self) -> Result<Kinematics> {
        let flange_to_tcp = Pose::from_parts(
            Translation3::new(0.0, 0.0, self.profile.flange_to_tcp_m),
            UnitQuaternion::identity(),
        );
        Kinematics::new(&self.model, flange_to_tcp)
    }
}

/// A demonstration (base-frame TCP poses and widths) from an episode in memory:
/// `--to tcp` files (N, 8) as they are, `--to joint` files (N, dof + 1) through FK, raw
/// files (tracker poses, N, 7) through `frames::absolute_tcp` with `opts.frames`.
pub fn demo_from_episode(
    ep: &Episode,
    kin: &Kinematics,
    opts: &EpisodeReplayOptions,
    context: &str,
) -> Result<DemoEpisode> {
    let n = ep.len();
    if n < 2 {
        return Err(Error::invalid_data(
            context,
            format!("{n} steps: a replay needs at least 2"),
        ));
    }
    let converted = match ep.meta.attrs.get("converted_to") {
        Some(AttrValue::Text(t)) => Some(t.as_str()),
        _ => None,
    };
    let max_w = opts.profile.max_width_m;
    let table = &ep.qpos;
    let normalized_widths = |col: usize| -> Result<Vec<f64>> {
        let c = table.column(col).ok_or_else(|| {
            Error::invalid_data(context, format!("qpos has no column {col} (gripper)"))
        })?;
        Ok(c.iter()
            .map(|g| {
                if g.is_finite() {
                    g.clamp(0.0, 1.0) * max_w
                } else {
                    max_w
                }
            })
            .collect())
    };
    let (tcp, widths_m) = match (table.layout, converted) {
        (_, Some("rel-tcp")) => {
            return Err(Error::invalid_data(
                context,
                "a rel-tcp file holds steps, not poses: replay the tcp or joint conversion",
            ));
        }
        (QposLayout::PoseGripper, _) => (table.poses()?, normalized_widths(7)?),
        (QposLayout::JointsGripper, _) => {
            let dof = kin.dof();
            if table.columns != dof + 1 {
                return Err(Error::invalid_data(
                    context,
                    format!(
                        "{} columns: a joint file for {} needs {}",
                        table.columns,
                        kin.name(),
                        dof + 1
                    ),
                ));
            }
            let mut tcp = Vec::with_capacity(n);
            for i in 0..n {
                let row = table
                    .row(i)
                    .ok_or_else(|| Error::invalid_data(context, format!("no qpos row {i}")))?;
                let q = row.get(..dof).unwrap_or(row);
                tcp.push(
                    kin.fk(q)
                        .map_err(|e| Error::invalid_data(context, format!("row {i}: {e}")))?,
                );
            }
            (tcp, normalized_widths(dof)?)
        }
        (QposLayout::Pose, _) => {
            let tracker = table.poses()?;
            let (tcp, _) = absolute_tcp(&opts.frames, &tracker)?;
            let widths = match &ep.gripper {
                Some(g) if g.width_m.len() == n => g
                    .width_m
                    .iter()
                    .map(|w| {
                        if w.is_finite() {
                            w.clamp(0.0, max_w)
                        } else {
                            max_w
                        }
                    })
                    .collect(),
                _ => vec![max_w; n],
            };
            (tcp, widths)
        }
        (QposLayout::Other, _) => {
            return Err(Error::invalid_data(
                context,
                format!(
                    "qpos has {} columns in no known layout (7 raw pose, 8 tcp + gripper, dof + 1 joints + gripper)",
                    table.columns
                ),
            ));
        }
    };
    let dt_s = step_period(&ep.step_time_s).unwrap_or(1.0 / opts.default_rate_hz);
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(Error::invalid_data(
            context,
            format!("step period {dt_s} s"),
        ));
    }
    Ok(DemoEpisode {
        dt_s,
        tcp,
        widths_m,
    })
}

/// The median step of increasing step times, when there are at least two.
fn step_period(t: &[f64]) -> Option<f64> {
    let mut d: Vec<f64> = t
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    d.get(d.len() / 2).copied()
}

/// How far a seeded IK chain from one start configuration got along a demonstration.
struct Chain {
    start: Vec<f64>,
    /// Index of the first sample it could not solve, with the error.
    failed_at: Option<(usize, String)>,
    min_margin_rad: f64,
}

/// Follows `targets` with IK seeded by the previous solution, as the loop does, from `start`.
fn chain_from(
    kin: &Kinematics,
    model: &ArmModel,
    targets: &[Pose],
    start: &[f64],
    o: &IkOptions,
) -> Chain {
    let margin = |q: &[f64]| {
        q.iter()
            .zip(&model.limits)
            .map(|(v, l)| (v - l.position_min).min(l.position_max - v))
            .fold(f64::INFINITY, f64::min)
    };
    let mut q = start.to_vec();
    let mut min_margin_rad = margin(&q);
    for (i, t) in targets.iter().enumerate() {
        match kin.ik(t, &q, o) {
            Ok(sol) => {
                q = sol.joints;
                min_margin_rad = min_margin_rad.min(margin(&q));
            }
            Err(e) => {
                return Chain {
                    start: start.to_vec(),
                    failed_at: Some((i, e.to_string())),
                    min_margin_rad,
                };
            }
        }
    }
    Chain {
        start: start.to_vec(),
        failed_at: None,
        min_margin_rad,
    }
}

/// The joints the replay starts from: of the IK solutions of the demonstration's first
/// (compensated) pose on every branch found (solves from the middle of the ranges,
/// perturbed seeds, and each solution's wrist flipped), the one whose seeded IK chain
/// (what the loop does every cycle) carries through every sample of the demonstration with
/// the largest margin to the joint limits.
///
/// The loop's IK is seeded by continuity, so the start branch decides the whole replay: a
/// start picked for its own margin alone (as this did before) can run into a joint limit
/// seconds later. When no start carries through, this fails before anything moves, naming
/// the first sample that no branch reaches (a demonstration outside the arm's reach, often
/// the wrong `[frames]` for the recording): frames are never skipped.
pub fn choose_start(demo: &DemoEpisode, opts: &EpisodeReplayOptions) -> Result<StartChoice> {
    let kin = opts.kinematics()?;
    let targets: Vec<Pose> = demo
        .tcp
        .iter()
        .zip(&demo.widths_m)
        .map(|(p, w)| super::compensation::compensate(p, *w, &opts.profile.compensation))
        .collect();
    let first = targets
        .first()
        .ok_or_else(|| Error::invalid_data("demo episode", "no poses"))?;
    let mid: Vec<f64> = opts
        .model
        .limits
        .iter()
        .map(|l| 0.5 * (l.position_min + l.position_max))
        .collect();
    let mut starts: Vec<Vec<f64>> = Vec::new();
    let mut last_err = None;
    // Solutions closer than 1 mrad on every joint are the same branch.
    let add = |q: Vec<f64>, starts: &mut Vec<Vec<f64>>| {
        let known = starts
            .iter()
            .any(|s| s.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-3));
        if !known {
            starts.push(q);
        }
    };
    for r in 0..8u64 {
        let o = IkOptions {
            restart_seed: 0x5EED + r,
            ..IkOptions::default()
        };
        let seed = if r == 0 {
            mid.clone()
        } else {
            perturbed(&mid, &opts.model, r)
        };
        match kin.ik(first, &seed, &o) {
            Ok(sol) => add(sol.joints, &mut starts),
            Err(e) => last_err = Some(e),
        }
    }
    // The other wrist branch of each solution (joint 4 and 6 half a turn, joint 5 mirrored).
    if opts.model.dof() == 6 {
        let found = starts.clone();
        for q in found {
            let mut f = q.clone();
            let flip = |v: f64, i: usize| {
                let l = &opts.model.limits[i];
                let a = v + std::f64::consts::PI;
                if a <= l.position_max {
                    a
                } else {
                    v - std::f64::consts::PI
                }
            };
            f[3] = flip(q[3], 3);
            f[4] = -q[4];
            f[5] = flip(q[5], 5);
            let o = IkOptions {
                max_restarts: 0,
                ..IkOptions::default()
            };
            if let Ok(sol) = kin.ik(first, &f, &o) {
                add(sol.joints, &mut starts);
            }
        }
    }
    if starts.is_empty() {
        return Err(Error::NoSolution {
            what: format!("the demonstration's start pose on {}", opts.model.name),
            detail: last_err.map(|e| e.to_string()).unwrap_or_default(),
        });
    }
    let chain_opts = loop_ik_options();
    let chains: Vec<Chain> = starts
        .iter()
        .map(|q| chain_from(&kin, &opts.model, &targets, q, &chain_opts))
        .collect();
    let feasible = chains.iter().filter(|c| c.failed_at.is_none()).count();
    let best = chains
        .iter()
        .filter(|c| c.failed_at.is_none())
        .max_by(|a, b| a.min_margin_rad.total_cmp(&b.min_margin_rad));
    match best {
        Some(c) => Ok(StartChoice {
            joints: c.start.clone(),
            candidates: chains.len(),
            feasible,
            min_margin_rad: c.min_margin_rad,
        }),
        None => {
            // The chain that got farthest names the sample no branch reaches.
            let far = chains
                .iter()
                .filter_map(|c| c.failed_at.as_ref())
                .max_by_key(|(i, _)| *i);
            let (i, why) = far.cloned().unwrap_or((0, String::new()));
            let p = targets
                .get(i)
                .map(|p| p.translation.vector)
                .unwrap_or_default();
            Err(Error::NoSolution {
                what: format!(
                    "a replay of the demonstration on {}: it leaves the arm's reach at sample {i} (t = {:.2} s, TCP ({:.3}, {:.3}, {:.3}) m) from every one of {} start configurations",
                    opts.model.name,
                    i as f64 * demo.dt_s,
                    p.x,
                    p.y,
                    p.z,
                    chains.len()
                ),
                detail: format!(
                    "nothing was moved; check the [frames] the episode was converted with (--rig) and the start pose. Farthest chain: {why}"
                ),
            })
        }
    }
}

/// The IK options of the loop (and of [`choose_start`]'s chains): seeded solves only (a
/// restart could jump branches), with more iterations than `IkOptions::realtime` so poses
/// near the wrist singularity converge.
fn loop_ik_options() -> IkOptions {
    IkOptions {
        max_iterations: 60,
        max_restarts: 0,
        ..IkOptions::default()
    }
}

/// Replays a demonstration on the simulated arm of `opts.model`, from the start
/// configuration [`choose_start`] picks (the arm starts there, or approaches it from
/// `opts.start_joints`), then the loop streams the rest.
pub fn replay_demo(
    demo: &DemoEpisode,
    opts: &EpisodeReplayOptions,
) -> Result<(ReplayReport, ReplaySeries)> {
    let start = choose_start(demo, opts)?;
    let kin = opts.kinematics()?;
    let mut config = opts.config.clone();
    // Look at least two samples of the demonstration ahead: its linear interpolation turns
    // at every sample, and a jerk-limited joint asked to arrive one sample ahead overshoots
    // each turn (a 20 Hz recording: 62 mm peak at 50 ms, 5 mm at 100 ms).
    config.lookahead_s = config.lookahead_s.max(2.0 * demo.dt_s);
    if config.safety.orientation_cone.is_none() {
        config.safety.orientation_cone = Some(demo.orientation_cone(opts.cone_half_angle_rad, 5));
    }
    let loop_kin = LoopKinematics {
        kinematics: kin,
        options: loop_ik_options(),
    };
    let (mut report, series) = super::replay::replay_on_sim_from(
        loop_kin,
        &opts.model,
        opts.start_joints.as_deref(),
        &start.joints,
        &opts.profile,
        demo,
        config,
    )?;
    report.start = Some(start);
    Ok((report, series))
}

/// `q` moved by a deterministic spread (a quarter of each range, signs by `r`'s bits),
/// clamped into the ranges: seeds for other IK branches.
fn perturbed(q: &[f64], model: &ArmModel, r: u64) -> Vec<f64> {
    q.iter()
        .zip(&model.limits)
        .enumerate()
        .map(|(i, (v, l))| {
            let sign = if (r >> (i % 6)) & 1 == 1 { 1.0 } else { -1.0 };
            (v + sign * 0.25 * (l.position_max - l.position_min))
                .clamp(l.position_min, l.position_max)
        })
        .collect()
}

/// Reads an episode file (`fastumi convert --to tcp` or `--to joint` output, or a raw
/// recording) and replays it on the simulated arm; see [`demo_from_episode`].
pub fn replay_episode(
    path: &Path,
    opts: &EpisodeReplayOptions,
) -> Result<(ReplayReport, ReplaySeries)> {
    let ep = read_episode(path)?;
    let kin = opts.kinematics()?;
    let demo = demo_from_episode(&ep, &kin, opts, &path.display().to_string())?;
    replay_demo(&demo, opts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::{ChannelOrder, GripperTrack, ImageStack};
    use crate::execution::tests::assert_ran_clean;
    use crate::kinematics::robots;
    use crate::sim::{Scenario, ScenarioConfig};

    /// A raw episode as the recorder writes it: the simulated scenario's tracker poses and
    /// gripper widths at `rate_hz` (tiny images: the replay does not look at them).
    fn simulated_episode(seconds: f64, rate_hz: f64) -> Episode {
        let s = Scenario::new(ScenarioConfig::default());
        let n = (seconds * rate_hz) as usize + 1;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / rate_hz).collect();
        let poses: Vec<Pose> = t.iter().map(|&t| s.pose_at(t)).collect();
        let mut images = ImageStack::new(2, 2, ChannelOrder::Bgr);
        for _ in 0..n {
            images.push(&[0u8; 12]).unwrap();
        }
        let mut ep = Episode::from_poses(images, &poses, t.clone());
        ep.gripper = Some(GripperTrack {
            width_m: t.iter().map(|&t| s.gripper_width_at(t)).collect(),
            detection: vec![3; n],
            source: "simulation".into(),
        });
        ep
    }

    /// Checks every command the simulated arm received (from its probe, apart from the
    /// loop's own monitor): position, and velocity/acceleration/jerk by finite differences
    /// one control period apart. Returns the peak ratios to the limits (v, a, j).
    fn assert_commands_within_limits(series: &ReplaySeries, model: &ArmModel, dt: f64) -> [f64; 3] {
        let cmds = &series.arm_commands;
        assert!(cmds.len() > 200, "{} commands", cmds.len());
        let tol = 1.0 + 1e-6;
        let mut prev: Vec<Vec<f64>> = Vec::new();
        let mut peak = [0.0f64; 3];
        for (_, q) in cmds {
            for (v, l) in q.iter().zip(&model.limits) {
                assert!(*v >= l.position_min && *v <= l.position_max, "{q:?}");
            }
            prev.push(q.clone());
            let k = prev.len();
            for (j, l) in model.limits.iter().enumerate() {
                let x = |i: usize| prev[k - 1 - i][j];
                if k >= 2 {
                    let v = (x(0) - x(1)) / dt;
                    peak[0] = peak[0].max(v.abs() / l.velocity);
                }
                if k >= 3 {
                    let a = (x(0) - 2.0 * x(1) + x(2)) / (dt * dt);
                    peak[1] = peak[1].max(a.abs() / l.acceleration);
                }
                if k >= 4 {
                    let jk = (x(0) - 3.0 * x(1) + 3.0 * x(2) - x(3)) / (dt * dt * dt);
                    peak[2] = peak[2].max(jk.abs() / l.jerk);
                }
            }
        }
        assert!(peak.iter().all(|p| *p <= tol), "peak ratios v/a/j {peak:?}");
        assert!(peak[0] > 0.0, "the arm moved");
        peak
    }

    /// The demo's recording rate and length: 20 Hz, 3 s.
    const DEMO_RATE_HZ: f64 = 20.0;
    const DEMO_SECONDS: f64 = 3.0;

    #[test]
    fn a_demo_length_simulated_episode_replays_on_the_xarm6_end_to_end_within_every_limit() {
        let profile = GripperProfile::by_name("xarm-gripper").unwrap();
        let model = robots::xarm6();
        let mut opts = EpisodeReplayOptions::new(model.clone(), profile);
        opts.frames = crate::sim::sim_rig_frames();
        let kin = opts.kinematics().unwrap();
        let ep = simulated_episode(DEMO_SECONDS, DEMO_RATE_HZ);
        let demo = demo_from_episode(&ep, &kin, &opts, "sim").unwrap();
        let (report, series) = replay_demo(&demo, &opts).unwrap();
        assert_ran_clean(&report.execution);
        // The whole episode was tracked: from its start to its end on the rig clock.
        let tracked = series.t_s.last().copied().unwrap() - series.t_s[0];
        assert!(tracked > DEMO_SECONDS - 0.1, "tracked {tracked} s");
        let peak = assert_commands_within_limits(&series, &model, report.execution.period_s);
        let start = report.start.as_ref().unwrap();
        assert!(start.feasible >= 1 && start.candidates >= start.feasible);
        eprintln!(
            "xarm6 demo-length replay: tracking mm {:?} (max at {:.2} s), deg {:?}, peaks v/a/j {peak:?}, start {start:?}",
            report.tracking_mm, report.tracking_max_at_s, report.tracking_deg
        );
        // About 1.1 mm median and 3.6 mm at worst when this was written (48 mm before each
        // joint got a generator of its own and the look-ahead two samples: see
        // docs/execution.md).
        assert!(report.tracking_mm.p50 < 1.5, "{:?}", report.tracking_mm);
        assert!(report.tracking_mm.max < 10.0, "{:?}", report.tracking_mm);
        assert!(report.tracking_deg.max < 5.0, "{:?}", report.tracking_deg);
    }

    #[test]
    fn a_demonstration_out_of_reach_is_refused_before_anything_moves() {
        // The same recording read with the public xArm 6 constants, whose mount does not
        // match the simulated tracker's: the reach becomes a retreat over the base.
        let profile = GripperProfile::by_name("xarm-gripper").unwrap();
        let opts = EpisodeReplayOptions::new(robots::xarm6(), profile);
        let kin = opts.kinematics().unwrap();
        let ep = simulated_episode(DEMO_SECONDS, DEMO_RATE_HZ);
        let demo = demo_from_episode(&ep, &kin, &opts, "sim").unwrap();
        let err = replay_demo(&demo, &opts).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("leaves the arm's reach at sample"), "{msg}");
        assert!(msg.contains("nothing was moved"), "{msg}");
    }

    #[test]
    fn an_arm_away_from_the_first_pose_approaches_it_first_and_the_approach_is_reported_apart() {
        let profile = GripperProfile::by_name("xarm-gripper").unwrap();
        let model = robots::xarm6();
        let mut opts = EpisodeReplayOptions::new(model.clone(), profile);
        opts.frames = crate::sim::sim_rig_frames();
        let kin = opts.kinematics().unwrap();
        let demo =
            demo_from_episode(&simulated_episode(1.0, DEMO_RATE_HZ), &kin, &opts, "sim").unwrap();
        let start = choose_start(&demo, &opts).unwrap();
        // Half a radian away on every joint (inside the ranges).
        let away: Vec<f64> = start
            .joints
            .iter()
            .zip(&model.limits)
            .map(|(q, l)| (q - 0.5).clamp(l.position_min + 0.05, l.position_max - 0.05))
            .collect();
        opts.start_joints = Some(away);
        let (report, series) = replay_demo(&demo, &opts).unwrap();
        assert!(
            report.execution.fault.is_none(),
            "{:?}",
            report.execution.fault
        );
        let a = report.approach.as_ref().unwrap();
        assert!(a.start_distance_mm > 50.0, "{a:?}");
        assert!(a.end_distance_mm < 0.01, "{a:?}");
        assert!(a.cycles > 10 && a.max_joint_travel_rad > 0.4, "{a:?}");
        assert_commands_within_limits(&series, &model, report.execution.period_s);
        // Peaks over the tracking cycles alone: never above those over every cycle, and the
        // approach (every joint moving 0.5 rad at once) dominates the velocity of some joint.
        assert_eq!(report.tracking_joints.len(), report.joints.len());
        for (t, all) in report.tracking_joints.iter().zip(&report.joints) {
            assert!(t.velocity[0] <= all.velocity[0] + 1e-9, "{t:?} {all:?}");
            assert!(t.jerk[0] <= all.jerk[0] + 1e-9, "{t:?} {all:?}");
        }
        assert!(
            report
                .tracking_joints
                .iter()
                .zip(&report.joints)
                .any(|(t, all)| t.velocity[0] < all.velocity[0] * 0.9),
            "{:?}",
            report.tracking_joints
        );
        // The tracking figures start after the approach: no start transient in them.
        assert!(report.tracking_mm.p50 < 2.0, "{:?}", report.tracking_mm);
        assert!(
            series.t_s[0] >= a.duration_s - 1e-9,
            "{} vs {a:?}",
            series.t_s[0]
        );
    }

    #[test]
    fn a_converted_simulated_episode_replays_on_the_xarm6_within_every_limit() {
        let profile = GripperProfile::by_name("xarm-gripper").unwrap();
        let model = robots::xarm6();
        let mut opts = EpisodeReplayOptions::new(model.clone(), profile);
        opts.frames = crate::sim::sim_rig_frames();
        let kin = opts.kinematics().unwrap();
        let ep = simulated_episode(1.0, 50.0);
        let demo = demo_from_episode(&ep, &kin, &opts, "sim").unwrap();
        // Converted from FastUMI's published start pose.
        let p0 = demo.tcp[0].translation.vector;
        assert!((p0 - nalgebra::Vector3::new(0.49643, -0.00588, 0.35984)).norm() < 1e-6);
        let (report, series) = replay_demo(&demo, &opts).unwrap();
        assert_ran_clean(&report.execution);
        let peak = assert_commands_within_limits(&series, &model, report.execution.period_s);
        // Tracking error, demonstration (compensated) vs FK of the executed joints.
        eprintln!(
            "xarm6 replay: tracking mm {:?}, deg {:?}, compensation max {:.2} mm, peaks v/a/j {peak:?}, compute us {:?}",
            report.tracking_mm,
            report.tracking_deg,
            report.compensation_mm_max,
            report.execution.compute_us
        );
        assert!(report.tracking_mm.p50 < 1.0, "{:?}", report.tracking_mm);
        assert!(report.tracking_mm.max < 10.0, "{:?}", report.tracking_mm);
        assert!(report.tracking_deg.max < 2.0, "{:?}", report.tracking_deg);
    }
}
