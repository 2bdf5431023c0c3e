//! Episode conversion for training (the paper's "Data Preparation for Training"): raw
//! tracker poses -> absolute TCP, relative TCP or absolute joint trajectories, written as
//! FastUMI-layout episode files.
//!
//! - `tcp`: `observations/qpos` and `action` (N, 8): TCP pose in the base frame
//!   `[x, y, z, qx, qy, qz, qw]` + normalized gripper opening.
//! - `rel-tcp`: (N, 8): the paper's consecutive relative step from row i to row i + 1
//!   (`p_{i+1} - p_i` in base axes, `R_i^-1 R_{i+1}`), the last row the identity (no
//!   further motion), + gripper.
//! - `joint`: (N, dof + 1): IK joints seeded frame to frame + gripper. An episode with an
//!   unreachable frame is refused (its ranges are in the error): joints that do not reach
//!   the demo are not training data.
//!
//! The gripper column is the episode's measured opening divided by the gripper's largest
//! opening, clipped to [0, 1]. When the episode has no gripper track, the column is 0 and
//! the root attribute `gripper_column` says `missing`; the report says so too.
//! Relative TCP has two modes ([`RelativeMode`]): the paper's consecutive steps, or UMI's
//! convention of poses relative to the first frame of consecutive windows of N frames
//! (`T_ref^-1 T_i`, translation and rotation in the reference frame's axes; every window
//! starts with the identity). The mode is recorded in the root attributes `relative_mode`
//! and `relative_window`.
//!
//! Images are copied chunk for chunk, still compressed, when the write options keep their
//! size and channel order ([`crate::episode::write_with_source_images`]); otherwise (or when
//! [`ConvertOptions::copy_images`] is off) they are decoded and re-encoded. The report's
//! `images` field says which, and why.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::episode::{
    AttrValue, Episode, EpisodeReader, QposLayout, Table, WriteOptions, verbatim_blocker,
    write_episode, write_with_source_images,
};
use crate::error::{Error, Result};
use crate::frames::{
    FrameSetup, FramesConfig, absolute_tcp, relative_consecutive, relative_to_window_start,
};
use crate::geometry::{Pose, pose_to_array};
use crate::kinematics::Kinematics;
use crate::kinematics::trajectory::{TrajectoryOptions, solve_trajectory};

/// What to convert to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ConvertTarget {
    /// Absolute TCP poses + gripper, (N, 8).
    Tcp,
    /// Consecutive relative TCP steps + gripper, (N, 8).
    RelTcp,
    /// Joints + gripper, (N, dof + 1).
    Joint,
}

impl ConvertTarget {
    /// Parses `tcp`, `rel-tcp` or `joint`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "tcp" => Ok(ConvertTarget::Tcp),
            "rel-tcp" | "rel_tcp" => Ok(ConvertTarget::RelTcp),
            "joint" | "joints" => Ok(ConvertTarget::Joint),
            other => Err(Error::config(
                "--to",
                format!("{other:?}: use tcp, rel-tcp or joint"),
            )),
        }
    }

    fn name(self) -> &'static str {
        match self {
            ConvertTarget::Tcp => "tcp",
            ConvertTarget::RelTcp => "rel-tcp",
            ConvertTarget::Joint => "joint",
        }
    }
}

/// The FastUMI public xArm 6 setup's constants (`docs/frames.md`), used when no rig file
/// gives a `[frames]` section: Delta_c2g = (-0.14565, 0, 0.1586) m, start position
/// (0.49643, -0.00588, 0.35984) m, start orientation Euler xyz (179.94725, -89.999981, 0) deg.
pub fn public_xarm6_frames() -> FrameSetup {
    FramesConfig {
        delta_c2g_m: [-0.14565, 0.0, 0.1586],
        tracker_to_gripper_rpy_rad: [0.0; 3],
        start_xyz_m: [0.49643, -0.00588, 0.35984],
        start_rpy_rad: [179.94725f64.to_radians(), (-89.999981f64).to_radians(), 0.0],
        alignment: "from_start_pose".into(),
        alignment_rpy_rad: None,
    }
    .setup()
    .unwrap_or_else(|e| unreachable!("the constants are finite: {e}"))
}

/// The frames to use for `files` when no rig file gives them, and why: the simulated rig's
/// mount ([`crate::sim::sim_rig_frames`]) when the first readable episode was recorded with
/// the simulated tracker (its `tracker_info` backend is `sim`), else the public FastUMI
/// xArm 6 constants ([`public_xarm6_frames`]). The two differ in how the tracker sits on the
/// gripper; the public constants read a simulated recording as a retreat toward the robot.
pub fn default_frames_for(files: &[PathBuf]) -> (FrameSetup, &'static str) {
    let simulated = files.iter().find_map(|f| {
        let reader = crate::episode::EpisodeReader::open(f).ok()?;
        Some(
            reader
                .meta()
                .tracker
                .as_ref()
                .is_some_and(|t| t.backend == "sim"),
        )
    });
    if simulated == Some(true) {
        (
            crate::sim::sim_rig_frames(),
            "the simulated rig's mount (the episodes come from the simulated tracker)",
        )
    } else {
        (public_xarm6_frames(), "the public FastUMI xArm 6 constants")
    }
}

/// Reads the `[frames]` section of a rig file (other sections are ignored here).
pub fn frames_from_rig_file(path: &Path) -> Result<FrameSetup> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io("reading", path, e))?;
    let table: toml::Table = toml::from_str(&text)
        .map_err(|e| Error::config(path.display().to_string(), e.to_string()))?;
    let section = table.get("frames").ok_or_else(|| {
        Error::config(
            path.display().to_string(),
            "no [frames] section (see docs/frames.md)",
        )
    })?;
    let cfg: FramesConfig = section.clone().try_into().map_err(|e: toml::de::Error| {
        Error::config(format!("{} [frames]", path.display()), e.to_string())
    })?;
    cfg.setup()
}

/// Settings of a conversion.
#[derive(Debug, Clone)]
pub struct ConvertOptions {
    /// What to write.
    pub target: ConvertTarget,
    /// Tracker -> base frames.
    pub frames: FrameSetup,
    /// Base -> TCP kinematics (needed for `joint`; for the others it only names the arm).
    pub kinematics: Kinematics,
    /// The gripper's largest opening (m), to normalize the gripper column.
    pub gripper_max_width_m: f64,
    /// IK settings for `joint`.
    pub trajectory: TrajectoryOptions,
    /// How to write the files. `resize` or a change of `order` forces the images to be
    /// re-encoded; `compression` applies only to re-encoded images.
    pub write: WriteOptions,
    /// For `rel-tcp`: consecutive steps or window-relative poses.
    pub relative: RelativeMode,
    /// Copy the image chunks as stored when the write options allow it (the default);
    /// `false` always decodes and re-encodes them.
    pub copy_images: bool,
}

/// How `rel-tcp` poses are relative.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RelativeMode {
    /// The paper's step from row i to row i + 1 (`p_{i+1} - p_i` in base axes,
    /// `R_i^-1 R_{i+1}`); the last row is the identity.
    Consecutive,
    /// UMI's convention: each pose relative to the first pose of its window of this many
    /// frames (`T_ref^-1 T_i`); windows are consecutive, the last one may be shorter.
    Window(usize),
}

impl RelativeMode {
    /// Parses `consecutive` or `window` (which needs `window`, the length in frames).
    pub fn parse(mode: &str, window: Option<usize>) -> Result<Self> {
        match (mode, window) {
            ("consecutive", None) => Ok(RelativeMode::Consecutive),
            ("consecutive", Some(_)) => Err(Error::config(
                "--window",
                "only meaningful with --relative window",
            )),
            ("window", Some(0)) => Err(Error::config("--window", "must be at least 1 frame")),
            ("window", Some(n)) => Ok(RelativeMode::Window(n)),
            ("window", None) => Err(Error::config(
                "--relative window",
                "needs --window N (frames per reference window)",
            )),
            (other, _) => Err(Error::config(
                "--relative",
                format!("{other:?}: use consecutive or window"),
            )),
        }
    }
}

/// What one conversion did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConvertReport {
    /// The episode read.
    pub input: PathBuf,
    /// The file written.
    pub output: PathBuf,
    /// Converted to.
    pub target: ConvertTarget,
    /// Rows.
    pub rows: usize,
    /// Columns of qpos/action.
    pub columns: usize,
    /// `episode` (measured opening) or `missing` (the column is 0).
    pub gripper_column: String,
    /// Angle between the first TCP orientation and the configured start orientation.
    pub start_mismatch_rad: f64,
    /// For `joint`: the largest joint step between frames (rad).
    pub largest_joint_step: Option<f64>,
    /// For `joint`: frames flagged as joint jumps.
    pub joint_jumps: Option<usize>,
    /// For `rel-tcp`: the relative mode used.
    pub relative: Option<RelativeMode>,
    /// `copied` (chunks copied as stored) or `re-encoded: <why>`.
    pub images: String,
}

/// An episode's rows converted to a target, before anything is written: what
/// [`convert_episode`] stores as `qpos`/`action`, and what other exports (LeRobot) use as
/// their state, so every output of one episode carries the same numbers.
#[derive(Debug, Clone)]
pub struct ConvertedSteps {
    /// The converted rows (pose + gripper, or joints + gripper).
    pub table: Table,
    /// Number of rows.
    pub rows: usize,
    /// `episode` (the gripper column is the measured opening) or `missing` (it is 0).
    pub gripper_column: &'static str,
    /// The tracker -> base converter that was used.
    pub converter: crate::frames::TcpConverter,
    /// For `joint`: the largest joint step between frames (rad).
    pub largest_joint_step: Option<f64>,
    /// For `joint`: frames flagged as joint jumps.
    pub joint_jumps: Option<usize>,
    /// For `rel-tcp`: the relative mode used.
    pub relative: Option<RelativeMode>,
}

/// Converts the rows of `ep` (read with or without images) as `opts.target` says;
/// `context` names the episode in errors.
pub fn convert_steps(ep: &Episode, context: &str, opts: &ConvertOptions) -> Result<ConvertedSteps> {
    if !(opts.gripper_max_width_m.is_finite() && opts.gripper_max_width_m > 0.0) {
        return Err(Error::config(
            "gripper max width",
            format!("{} m must be > 0", opts.gripper_max_width_m),
        ));
    }
    if ep.is_empty() {
        return Err(Error::invalid_data(context, "the episode has no steps"));
    }
    let tracker = ep
        .qpos
        .poses()
        .map_err(|e| Error::invalid_data(context, e.to_string()))?;
    let (tcp, converter) = absolute_tcp(&opts.frames, &tracker)?;
    let n = tcp.len();
    let (gripper, gripper_column) = match &ep.gripper {
        Some(g) if g.width_m.len() == n => (
            g.width_m
                .iter()
                .map(|w| (w / opts.gripper_max_width_m).clamp(0.0, 1.0))
                .map(|v| if v.is_finite() { v } else { 0.0 })
                .collect::<Vec<_>>(),
            "episode",
        ),
        _ => (vec![0.0; n], "missing"),
    };
    let mut relative = None;
    let mut largest_joint_step = None;
    let mut joint_jumps = None;
    let pose_rows = |poses: &[Pose]| -> Vec<f64> {
        poses
            .iter()
            .zip(&gripper)
            .flat_map(|(p, g)| {
                let mut row = pose_to_array(p).to_vec();
                row.push(*g);
                row
            })
            .collect()
    };
    let table = match opts.target {
        ConvertTarget::Tcp => Table::new(8, QposLayout::PoseGripper, pose_rows(&tcp))?,
        ConvertTarget::RelTcp => {
            relative = Some(opts.relative);
            let poses = match opts.relative {
                RelativeMode::Consecutive => {
                    let mut steps: Vec<Pose> = relative_consecutive(&tcp)
                        .iter()
                        .map(|s| s.as_pose())
                        .collect();
                    steps.push(Pose::identity());
                    steps
                }
                RelativeMode::Window(w) => relative_to_window_start(&tcp, w)?,
            };
            Table::new(8, QposLayout::PoseGripper, pose_rows(&poses))?
        }
        ConvertTarget::Joint => {
            let traj = solve_trajectory(&opts.kinematics, &tcp, &opts.trajectory)?;
            if traj.solved != n {
                return Err(Error::NoSolution {
                    what: format!("{context}: joint trajectory on {}", opts.kinematics.name()),
                    detail: format!(
                        "{} of {n} frames unreachable (index ranges {:?}), {} invalid; check the [frames] setup and the TCP offset",
                        traj.unreachable, traj.unreachable_ranges, traj.invalid
                    ),
                });
            }
            largest_joint_step = Some(traj.largest_joint_step);
            joint_jumps = Some(traj.jumps);
            let dof = opts.kinematics.dof();
            let data = traj
                .frames
                .iter()
                .zip(&gripper)
                .flat_map(|(f, g)| {
                    let mut row = f.joints.clone();
                    row.push(*g);
                    row
                })
                .collect();
            Table::new(dof + 1, QposLayout::JointsGripper, data)?
        }
    };
    Ok(ConvertedSteps {
        table,
        rows: n,
        gripper_column,
        converter,
        largest_joint_step,
        joint_jumps,
        relative,
    })
}

/// Converts one episode file into `out_dir` (same file name).
pub fn convert_episode(
    input: &Path,
    out_dir: &Path,
    opts: &ConvertOptions,
) -> Result<ConvertReport> {
    let reader = EpisodeReader::open(input)?;
    let ep = reader.read_without_images()?;
    let context = input.display().to_string();
    let steps = convert_steps(&ep, &context, opts)?;
    let table = steps.table;
    let mut report = ConvertReport {
        input: input.to_path_buf(),
        output: out_dir.join(input.file_name().unwrap_or_default()),
        target: opts.target,
        rows: steps.rows,
        columns: 0,
        gripper_column: steps.gripper_column.into(),
        start_mismatch_rad: steps.converter.start_mismatch_rad(),
        largest_joint_step: steps.largest_joint_step,
        joint_jumps: steps.joint_jumps,
        relative: steps.relative,
        images: String::new(),
    };
    let converter = steps.converter;
    report.columns = table.columns;
    let mut attrs = std::collections::BTreeMap::new();
    attrs.insert(
        "converted_to".into(),
        AttrValue::Text(opts.target.name().into()),
    );
    attrs.insert(
        "robot".into(),
        AttrValue::Text(opts.kinematics.name().into()),
    );
    attrs.insert(
        "gripper_column".into(),
        AttrValue::Text(steps.gripper_column.into()),
    );
    attrs.insert(
        "flange_to_tcp".into(),
        AttrValue::Floats(pose_to_array(opts.kinematics.flange_to_tcp()).to_vec()),
    );
    attrs.insert(
        "base_from_tracker_world".into(),
        AttrValue::Floats(pose_to_array(converter.base_from_world()).to_vec()),
    );
    if opts.target == ConvertTarget::Joint {
        attrs.insert(
            "joint_names".into(),
            AttrValue::Text(opts.kinematics.joint_names().join(",")),
        );
    }
    if let Some(mode) = report.relative {
        let (name, window) = match mode {
            RelativeMode::Consecutive => ("consecutive", 1),
            RelativeMode::Window(w) => ("window", w as i64),
        };
        attrs.insert("relative_mode".into(), AttrValue::Text(name.into()));
        attrs.insert("relative_window".into(), AttrValue::Int(window));
    }
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io("creating", out_dir, e))?;
    if report.output == input {
        return Err(Error::config(
            "--out",
            format!("{} would overwrite its input", report.output.display()),
        ));
    }
    let blocker = if opts.copy_images {
        verbatim_blocker(&reader, &opts.write)
    } else {
        Some("re-encoding asked for".into())
    };
    let blocker = match blocker {
        None => match write_with_source_images(
            input,
            &report.output,
            &table,
            &table,
            &attrs,
            opts.write.fsync,
        ) {
            Ok(()) => None,
            // A layout the copy cannot reproduce (the HDF5 crate refuses some objects,
            // e.g. shared datatypes): the frames are still readable, so re-encode them.
            Err(e) => Some(format!("the chunks could not be copied ({e})")),
        },
        Some(why) => Some(why),
    };
    match blocker {
        None => report.images = "copied".into(),
        Some(why) => {
            let mut full = reader.read_all()?;
            full.qpos = table.clone();
            full.action = table;
            full.meta.attrs.extend(attrs);
            write_episode(&report.output, &full, &opts.write)?;
            report.images = format!("re-encoded: {why}");
        }
    }
    Ok(report)
}

/// Converts every file of `files` into `out_dir` with up to `jobs` worker threads (at least
/// one), each episode on its own: one that fails does not stop the others. Memory stays
/// bounded by `jobs` episodes in flight, whatever the number of files. `on_done` is called
/// from the worker as each episode finishes (for a progress bar); the results come back in
/// the order of `files`.
pub fn convert_episodes(
    files: &[PathBuf],
    out_dir: &Path,
    opts: &ConvertOptions,
    jobs: usize,
    on_done: &(dyn Fn(&Path, &Result<ConvertReport>) + Sync),
) -> Vec<Result<ConvertReport>> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};
    // Outputs are named after their inputs: a second input of the same name (from another
    // folder) would overwrite the first one's output, so it is refused up front.
    let mut seen: std::collections::HashMap<std::ffi::OsString, &Path> = Default::default();
    let clash: Vec<Option<String>> = files
        .iter()
        .map(|f| {
            let name = f.file_name()?.to_os_string();
            match seen.get(&name) {
                Some(first) => Some(format!(
                    "its output would overwrite that of {} (same file name); convert them into different --out folders",
                    first.display()
                )),
                None => {
                    seen.insert(name, f.as_path());
                    None
                }
            }
        })
        .collect();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<ConvertReport>>>> =
        Mutex::new((0..files.len()).map(|_| None).collect());
    let workers = jobs.clamp(1, files.len().max(1));
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(file) = files.get(i) else { break };
                    let result = match clash.get(i).cloned().flatten() {
                        Some(why) => Err(Error::invalid_data(file.display().to_string(), why)),
                        None => convert_episode(file, out_dir, opts),
                    };
                    on_done(file, &result);
                    if let Ok(mut slots) = results.lock() {
                        if let Some(slot) = slots.get_mut(i) {
                            *slot = Some(result);
                        }
                    }
                }
            });
        }
    });
    let slots = match results.into_inner() {
        Ok(slots) => slots,
        Err(poisoned) => poisoned.into_inner(),
    };
    slots
        .into_iter()
        .zip(files)
        .map(|(slot, file)| {
            slot.unwrap_or_else(|| {
                Err(Error::invalid_data(
                    file.display().to_string(),
                    "its conversion did not finish (a worker stopped early)",
                ))
            })
        })
        .collect()
}

/// The episode files named by `inputs` (see [`crate::quality::episode_files`]: files as
/// given, directories searched one level deep, naturally sorted); an error when there are none.
pub fn episode_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let out = crate::quality::episode_files(inputs)?;
    if out.is_empty() {
        return Err(Error::invalid_data(
            "episode list",
            "no episode files found",
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_frames_follow_the_tracker_that_recorded_the_episodes() {
        let dir =
            std::env::temp_dir().join(format!("fastumi-convert-frames-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let plain = small_episode(3, &dir, false);
        let (_, why) = default_frames_for(std::slice::from_ref(&plain));
        assert!(why.contains("public"), "{why}");
        let mut ep = read_episode(&plain).unwrap();
        ep.meta.tracker = Some(crate::device::DeviceInfo {
            backend: "sim".into(),
            vendor: "FastUMI SDK".into(),
            model: "SimTracker".into(),
            serial: None,
            firmware: None,
        });
        let sim = dir.join("sim.hdf5");
        write_episode(&sim, &ep, &WriteOptions::default()).unwrap();
        // An unreadable file first is passed over; the first readable one decides.
        let junk = dir.join("junk.hdf5");
        std::fs::write(&junk, b"junk").unwrap();
        let (frames, why) = default_frames_for(&[junk, sim]);
        assert!(why.contains("simulated"), "{why}");
        // The first sample is the start pose under any frames: compare a reach (body -Z).
        let path = [
            Pose::identity(),
            pose_from_xyz_rpy([0.0, 0.0, -0.1], [0.0; 3]),
        ];
        let tcp = |f: &FrameSetup| crate::frames::absolute_tcp(f, &path).unwrap().0[1];
        let (got, sim_tcp) = (tcp(&frames), tcp(&crate::sim::sim_rig_frames()));
        let public_tcp = tcp(&public_xarm6_frames());
        assert!(translation_distance(&got, &sim_tcp) < 1e-12);
        assert!(translation_distance(&got, &public_tcp) > 0.05);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn many_episodes_convert_in_parallel_in_order_and_a_bad_one_does_not_stop_the_others() {
        let dir = std::env::temp_dir().join(format!("fastumi-convert-many-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut files = Vec::new();
        for i in 0..4 {
            let sub = dir.join(format!("in{i}"));
            std::fs::create_dir_all(&sub).unwrap();
            let made = small_episode(6 + i, &sub, true);
            let named = dir.join(format!("episode_{i}.hdf5"));
            std::fs::rename(&made, &named).unwrap();
            files.push(named);
        }
        let broken = dir.join("broken.hdf5");
        std::fs::write(&broken, b"not an hdf5 file").unwrap();
        files.insert(2, broken.clone());
        // The same name from another folder would overwrite an output: refused, named.
        let twin = dir.join("in0").join("episode_0.hdf5");
        std::fs::copy(&files[0], &twin).unwrap();
        files.push(twin);
        let kinematics = crate::kinematics::Kinematics::new(&xarm6(), Pose::identity()).unwrap();
        let opts = ConvertOptions {
            target: ConvertTarget::Tcp,
            frames: public_xarm6_frames(),
            kinematics,
            gripper_max_width_m: 0.085,
            trajectory: crate::kinematics::trajectory::TrajectoryOptions::default(),
            write: crate::episode::WriteOptions::default(),
            relative: RelativeMode::Consecutive,
            copy_images: true,
        };
        let done = std::sync::atomic::AtomicUsize::new(0);
        let results = convert_episodes(&files, &dir.join("out"), &opts, 2, &|_, _| {
            done.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        });
        assert_eq!(done.load(std::sync::atomic::Ordering::SeqCst), files.len());
        assert_eq!(results.len(), files.len());
        let last = results.last().unwrap().as_ref().unwrap_err().to_string();
        assert!(last.contains("episode_0.hdf5"), "{last}");
        for (i, r) in results.iter().enumerate().take(files.len() - 1) {
            if i == 2 {
                let e = r.as_ref().unwrap_err().to_string();
                assert!(e.contains("broken.hdf5"), "{e}");
            } else {
                let rows = r.as_ref().unwrap().rows;
                let expected = 6 + if i < 2 { i } else { i - 1 };
                assert_eq!(rows, expected, "results come back in input order");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
    use crate::episode::{ChannelOrder, Episode, ImageStack, read_episode};
    use crate::geometry::{pose_from_xyz_rpy, translation_distance};
    use crate::kinematics::robots::xarm6;

    fn small_episode(n: usize, dir: &Path, with_gripper: bool) -> PathBuf {
        let mut images = ImageStack::new(8, 6, ChannelOrder::Bgr);
        for i in 0..n {
            images.push(&[i as u8; 8 * 6 * 3]).unwrap();
        }
        // Tracker moves 1 cm per step along its +X and yaws a little.
        let poses: Vec<Pose> = (0..n)
            .map(|i| pose_from_xyz_rpy([0.01 * i as f64, 0.0, 0.0], [0.0, 0.0, 0.01 * i as f64]))
            .collect();
        let mut ep = Episode::from_poses(images, &poses, (0..n).map(|i| i as f64 * 0.05).collect());
        if with_gripper {
            ep.set_gripper((0..n).map(|i| 0.004 * i as f64).collect(), vec![3; n])
                .unwrap();
        }
        let path = dir.join("episode_0.hdf5");
        write_episode(
            &path,
            &ep,
            &WriteOptions {
                fsync: false,
                ..WriteOptions::default()
            },
        )
        .unwrap();
        path
    }

    fn opts(target: ConvertTarget) -> ConvertOptions {
        let start = pose_from_xyz_rpy([0.35, 0.0, 0.25], [std::f64::consts::PI, 0.0, 0.0]);
        ConvertOptions {
            target,
            frames: FrameSetup::paper(nalgebra::Vector3::new(0.0, 0.0, 0.1), start),
            kinematics: Kinematics::new(&xarm6(), pose_from_xyz_rpy([0.0, 0.0, 0.17], [0.0; 3]))
                .unwrap(),
            gripper_max_width_m: 0.085,
            trajectory: TrajectoryOptions::default(),
            write: WriteOptions {
                fsync: false,
                ..WriteOptions::default()
            },
            relative: RelativeMode::Consecutive,
            copy_images: true,
        }
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("fastumi-convert-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn tcp_joint_and_relative_files_have_the_fastumi_layouts() {
        let dir = tmp("layouts");
        let input = small_episode(12, &dir, true);
        let out = dir.join("out");
        let r = convert_episode(&input, &out.join("tcp"), &opts(ConvertTarget::Tcp)).unwrap();
        assert_eq!(
            (r.rows, r.columns, r.gripper_column.as_str()),
            (12, 8, "episode")
        );
        let ep = read_episode(&r.output).unwrap();
        assert_eq!(ep.qpos.columns, 8);
        let tcp = ep.qpos.poses().unwrap();
        let start = opts(ConvertTarget::Tcp).frames.start_pose;
        assert!(translation_distance(&tcp[0], &start) < 1e-9);
        // The gripper centre turned upside down (roll pi): tracker +X is base +X.
        assert!((tcp[3].translation.vector.x - tcp[0].translation.vector.x - 0.03).abs() < 0.002);
        assert!((ep.qpos.row(5).unwrap()[7] - 0.02 / 0.085).abs() < 1e-9);
        assert_eq!(ep.images.len(), 12);

        let r = convert_episode(&input, &out.join("joint"), &opts(ConvertTarget::Joint)).unwrap();
        assert_eq!(r.columns, 7);
        let ep = read_episode(&r.output).unwrap();
        let k = opts(ConvertTarget::Joint).kinematics;
        for (i, want) in tcp.iter().enumerate() {
            let row = ep.qpos.row(i).unwrap();
            let got = k.fk(&row[..6]).unwrap();
            assert!(translation_distance(&got, want) < 1e-4);
        }

        let r = convert_episode(&input, &out.join("rel"), &opts(ConvertTarget::RelTcp)).unwrap();
        let rel = read_episode(&r.output).unwrap().qpos.poses().unwrap();
        assert!(
            (rel[0].translation.vector - (tcp[1].translation.vector - tcp[0].translation.vector))
                .norm()
                < 1e-9
        );
        assert!(translation_distance(&rel[11], &Pose::identity()) < 1e-12);
    }

    #[test]
    fn a_missing_gripper_is_stated_and_an_unreachable_demo_refused() {
        let dir = tmp("missing");
        let input = small_episode(5, &dir, false);
        let r = convert_episode(&input, &dir.join("o"), &opts(ConvertTarget::Tcp)).unwrap();
        assert_eq!(r.gripper_column, "missing");
        let ep = read_episode(&r.output).unwrap();
        assert!(
            matches!(ep.meta.attrs.get("gripper_column"), Some(AttrValue::Text(t)) if t == "missing")
        );
        let mut far = opts(ConvertTarget::Joint);
        far.frames.start_pose.translation.vector.x = 3.0;
        far.trajectory.ik.max_restarts = 2;
        let e = convert_episode(&input, &dir.join("j"), &far).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::NoSolution);
        assert!(e.to_string().contains("unreachable"), "{e}");
        assert!(ConvertTarget::parse("quaternions").is_err());
    }

    #[test]
    fn images_are_copied_unless_a_resize_or_reencoding_is_asked_for() {
        let dir = tmp("images");
        let input = small_episode(6, &dir, true);
        let src = read_episode(&input).unwrap();
        let r = convert_episode(&input, &dir.join("copy"), &opts(ConvertTarget::Tcp)).unwrap();
        assert_eq!(r.images, "copied");
        let copied = read_episode(&r.output).unwrap();
        assert_eq!(copied.images, src.images);
        assert_eq!(copied.qpos.columns, 8);
        assert_eq!(copied.action, copied.qpos);
        assert_eq!(copied.gripper, src.gripper);
        assert!(
            matches!(copied.meta.attrs.get("converted_to"), Some(AttrValue::Text(t)) if t == "tcp")
        );

        let mut resize = opts(ConvertTarget::Tcp);
        resize.write.resize = Some((4, 3));
        let r = convert_episode(&input, &dir.join("resized"), &resize).unwrap();
        assert!(r.images.starts_with("re-encoded: resize"), "{}", r.images);
        assert_eq!(read_episode(&r.output).unwrap().images.width, 4);

        let mut forced = opts(ConvertTarget::Tcp);
        forced.copy_images = false;
        let r = convert_episode(&input, &dir.join("forced"), &forced).unwrap();
        assert!(r.images.starts_with("re-encoded"), "{}", r.images);
        let reencoded = read_episode(&r.output).unwrap();
        assert_eq!(reencoded.images, src.images);
        assert_eq!(reencoded.qpos, copied.qpos);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn window_relative_poses_start_each_window_at_the_identity_and_invert() {
        let dir = tmp("window");
        let input = small_episode(10, &dir, true);
        let abs = convert_episode(&input, &dir.join("abs"), &opts(ConvertTarget::Tcp)).unwrap();
        let tcp = read_episode(&abs.output).unwrap().qpos.poses().unwrap();
        let mut o = opts(ConvertTarget::RelTcp);
        o.relative = RelativeMode::Window(4);
        let r = convert_episode(&input, &dir.join("rel"), &o).unwrap();
        assert_eq!(r.relative, Some(RelativeMode::Window(4)));
        let ep = read_episode(&r.output).unwrap();
        assert!(
            matches!(ep.meta.attrs.get("relative_mode"), Some(AttrValue::Text(t)) if t == "window")
        );
        assert_eq!(
            ep.meta.attrs.get("relative_window"),
            Some(&AttrValue::Int(4))
        );
        let rel = ep.qpos.poses().unwrap();
        for (i, p) in rel.iter().enumerate() {
            let reference = tcp[i - i % 4];
            if i % 4 == 0 {
                assert!(translation_distance(p, &Pose::identity()) < 1e-12);
                assert!(p.rotation.angle() < 1e-12);
            }
            // Back to absolute: T_ref T_rel = T_i.
            let back = reference * p;
            assert!(translation_distance(&back, &tcp[i]) < 1e-9);
            assert!(back.rotation.angle_to(&tcp[i].rotation) < 1e-9);
        }
        // The window's translation is in the reference frame's axes: the TCP is upside
        // down (roll pi) and moves along base +X, which is its own +X too.
        assert!(
            (rel[3].translation.vector.x - 0.03).abs() < 0.002,
            "{}",
            rel[3]
        );
        assert!(RelativeMode::parse("window", None).is_err());
        assert!(RelativeMode::parse("window", Some(0)).is_err());
        assert!(RelativeMode::parse("consecutive", Some(3)).is_err());
        assert_eq!(
            RelativeMode::parse("window", Some(16)).unwrap(),
            RelativeMode::Window(16)
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
