//! `fastumi export lerobot`: episode files -> one LeRobot v3.0 dataset directory.
//!
//! Layout and conventions (those of lerobot 0.6.1's writer):
//!
//! | path | content |
//! |---|---|
//! | `meta/info.json` | `codebase_version` v3.0, fps, robot_type, features, path templates |
//! | `meta/stats.json` | per feature: min/max/mean/std/count/q01..q99; images per channel, /255 |
//! | `meta/tasks.parquet` | `task_index`, `task`, with pandas metadata naming `task` the index |
//! | `meta/episodes/chunk-CCC/file-FFF.parquet` | one row per episode (ranges, video times, stats), rolled over by size |
//! | `data/chunk-CCC/file-FFF.parquet` | frames, one row group per episode |
//! | `videos/<key>/chunk-CCC/file-FFF.mp4` | AV1 yuv420p, episodes one after another |
//!
//! Each episode is prepared by a worker (read, convert with [`fastumi_sdk::convert`]'s
//! code, frames read one at a time, resized, encoded) and written in input order as it
//! finishes; at most `2 * jobs` prepared episodes (their compressed video and rows) wait
//! in memory. `timestamp` is `frame_index / fps` exactly, and an episode's
//! `from_timestamp` is its first frame's index in its mp4 over fps, so LeRobot's 1e-4 s
//! frame lookup holds for every frame. Data and video files roll over by size as LeRobot's
//! do, and so does `meta/episodes`. The dataset is written under a temporary name and
//! renamed when complete.

mod prepare;
mod writer;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex, mpsc};
use std::time::Instant;

use fastumi_sdk::convert::{ConvertOptions, ConvertTarget};
use fastumi_sdk::{Error, Result};
use serde::Serialize;

use crate::image::ImageSize;
use crate::video::VideoSettings;

pub use prepare::episode_rate_hz;

/// What `action` holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionMode {
    /// The next frame's state; the last frame repeats its own (the usual UMI -> LeRobot
    /// port: absolute targets one step ahead).
    NextState,
    /// The frame's own state (what FastUMI's converted files store as `action`).
    State,
}

impl ActionMode {
    /// Parses `next-state` or `state`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "next-state" => Ok(ActionMode::NextState),
            "state" => Ok(ActionMode::State),
            other => Err(Error::config(
                "--action",
                format!("{other:?}: use next-state or state"),
            )),
        }
    }
}

/// The task text of each episode.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Tasks {
    /// For episodes not in `per_episode`.
    pub default: Option<String>,
    /// By episode file name (e.g. `episode_3.hdf5`) or full path as given.
    pub per_episode: BTreeMap<String, String>,
}

impl Tasks {
    /// Reads a JSON object `{"episode_0.hdf5": "pick up the cup", ...}`.
    pub fn load(path: &Path, default: Option<String>) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io("reading", path, e))?;
        let per_episode: BTreeMap<String, String> = serde_json::from_str(&text).map_err(|e| {
            Error::config(
                path.display().to_string(),
                format!("{e} (expected a JSON object of episode file name -> task text)"),
            )
        })?;
        if let Some((k, _)) = per_episode.iter().find(|(_, v)| v.trim().is_empty()) {
            return Err(Error::config(
                path.display().to_string(),
                format!("{k}: empty task"),
            ));
        }
        Ok(Tasks {
            default,
            per_episode,
        })
    }

    /// The task of `episode`, or an error naming it.
    pub fn of(&self, episode: &Path) -> Result<String> {
        let name = episode
            .file_name()
            .map(|n| n.to_string_lossy().into_owned());
        let full = episode.display().to_string();
        self.per_episode
            .get(&full)
            .or_else(|| name.as_ref().and_then(|n| self.per_episode.get(n)))
            .or(self.default.as_ref())
            .cloned()
            .ok_or_else(|| {
                Error::invalid_data(
                    full,
                    "no task for this episode (give --task or list it in --tasks)",
                )
            })
    }
}

/// Settings of a LeRobot export.
#[derive(Debug, Clone)]
pub struct LerobotOptions {
    /// State conversion (target `tcp`, `rel-tcp` or `joint`, frames, kinematics, gripper
    /// normalization): the same as `fastumi convert`'s.
    pub convert: ConvertOptions,
    /// What `action` holds.
    pub action: ActionMode,
    /// Task text per episode.
    pub tasks: Tasks,
    /// Exported image size.
    pub size: ImageSize,
    /// Dataset fps; `None` takes the first readable episode's step rate. Every episode
    /// must be recorded at this rate (within 1%).
    pub fps: Option<u32>,
    /// Encoder settings (`fps` is overwritten with the dataset's).
    pub video: VideoSettings,
    /// `robot_type` in info.json.
    pub robot_type: String,
    /// Episodes prepared in parallel (at least 1).
    pub jobs: usize,
    /// A data parquet file rolls over before reaching this size (LeRobot: 100 MB).
    pub data_file_mb: f64,
    /// A video file rolls over before reaching this size (LeRobot: 200 MB).
    pub video_file_mb: f64,
    /// Files per chunk directory (LeRobot: 1000).
    pub chunks_size: usize,
}

impl LerobotOptions {
    /// LeRobot's defaults around the given conversion and tasks.
    pub fn new(convert: ConvertOptions, tasks: Tasks) -> Self {
        LerobotOptions {
            robot_type: convert.kinematics.name().to_string(),
            convert,
            action: ActionMode::NextState,
            tasks,
            size: ImageSize::Fixed {
                width: 224,
                height: 224,
            },
            fps: None,
            video: VideoSettings::default(),
            jobs: 2,
            data_file_mb: 100.0,
            video_file_mb: 200.0,
            chunks_size: 1000,
        }
    }
}

/// The camera's feature key (LeRobot's `observation.images.<name>`).
pub const VIDEO_KEY: &str = "observation.images.front";

/// What happened to one episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeOutcome {
    /// The episode file.
    pub input: PathBuf,
    /// Its `episode_index` in the dataset (None when left out).
    pub episode_index: Option<usize>,
    /// Frames written.
    pub frames: usize,
    /// PSNR (dB) of the decoded video (YUV) against the frames that were encoded.
    pub video_psnr_db: Option<f64>,
    /// Why it was left out.
    pub error: Option<String>,
}

/// What an export did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LerobotSummary {
    /// The dataset directory.
    pub output: PathBuf,
    /// Per input, in input order.
    pub episodes: Vec<EpisodeOutcome>,
    /// Episodes written.
    pub exported: usize,
    /// Episodes left out.
    pub failed: usize,
    /// Frames written.
    pub frames: usize,
    /// PSNR (dB) of all decoded video (YUV) against the frames that were encoded.
    pub video_psnr_db: f64,
    /// Video bytes (the samples of every mp4).
    pub video_bytes: u64,
    /// Dataset fps.
    pub fps: u32,
    /// Data parquet files and mp4 files written.
    pub data_files: usize,
    /// Mp4 files written.
    pub video_files: usize,
    /// Wall time (s).
    pub elapsed_s: f64,
}

/// Progress, for progress bars (called from worker threads).
#[derive(Debug, Clone)]
pub enum LerobotEvent {
    /// `done` of `total` frames of input `index` encoded.
    Frames {
        /// Index into the inputs.
        index: usize,
        /// Frames encoded so far.
        done: usize,
        /// Frames of the episode.
        total: usize,
    },
    /// Input `index` was prepared or refused.
    EpisodeDone {
        /// Index into the inputs.
        index: usize,
        /// The file.
        path: PathBuf,
        /// Frames (0 on failure).
        frames: usize,
        /// Why it failed.
        error: Option<String>,
    },
}

/// Exports `paths` (in this order) to the dataset directory `out`. An episode that cannot
/// be read, converted or encoded is left out with an error naming it; the others are
/// written. Fails when `out` exists, nothing could be exported or a file cannot be written.
pub fn export_lerobot(
    paths: &[PathBuf],
    out: &Path,
    opts: &LerobotOptions,
    progress: &(dyn Fn(LerobotEvent) + Sync),
) -> Result<LerobotSummary> {
    let t0 = Instant::now();
    if paths.is_empty() {
        return Err(Error::invalid_data("episode list", "no episode files"));
    }
    if out.exists() {
        return Err(Error::config(
            "--out",
            format!("{} already exists", out.display()),
        ));
    }
    if !(opts.data_file_mb > 0.0 && opts.video_file_mb > 0.0 && opts.chunks_size > 0) {
        return Err(Error::config(
            "file sizes",
            "data/video file sizes and chunks size must be > 0",
        ));
    }
    let fps = match opts.fps {
        Some(0) => return Err(Error::config("--fps", "must be > 0")),
        Some(f) => f,
        None => prepare::first_rate(paths)?,
    };
    let mut video = opts.video;
    video.fps = fps;
    // The dataset appears under `out` only when complete (fastumi_sdk::atomic).
    let mut result = None;
    fastumi_sdk::atomic::write_dir_with(out, |partial| {
        result = Some(export_into(paths, partial, opts, video, progress)?);
        Ok(())
    })?;
    let (outcomes, quality, files) =
        result.ok_or_else(|| Error::invalid_data("export", "the dataset was not written"))?;
    let exported = outcomes.iter().filter(|o| o.error.is_none()).count();
    Ok(LerobotSummary {
        output: out.to_path_buf(),
        frames: outcomes.iter().map(|o| o.frames).sum(),
        failed: outcomes.len() - exported,
        exported,
        episodes: outcomes,
        fps,
        video_psnr_db: if quality.1 == 0 {
            f64::NAN
        } else {
            10.0 * (255.0f64 * 255.0 / (quality.0 / quality.1 as f64).max(1e-12)).log10()
        },
        video_bytes: quality.2,
        data_files: files.0,
        video_files: files.1,
        elapsed_s: t0.elapsed().as_secs_f64(),
    })
}

/// Per-input outcomes; squared error, samples compared and bytes of the video; data and
/// video files written.
type Written = (Vec<EpisodeOutcome>, (f64, u64, u64), (usize, usize));

/// Writes the dataset into `partial` (removed by the caller on error).
fn export_into(
    paths: &[PathBuf],
    partial: &Path,
    opts: &LerobotOptions,
    video: VideoSettings,
    progress: &(dyn Fn(LerobotEvent) + Sync),
) -> Result<Written> {
    let fps = video.fps;
    let names = prepare::state_names(&opts.convert);
    let mut sink = writer::DatasetWriter::new(partial, fps, names, opts)?;
    let jobs = opts.jobs.max(1);
    let window = 2 * jobs;
    let next = AtomicUsize::new(0);
    let consumed = (Mutex::new(0usize), Condvar::new());
    let (tx, rx) = mpsc::channel::<(usize, Result<prepare::Prepared>)>();
    let mut outcomes: Vec<EpisodeOutcome> = paths
        .iter()
        .map(|p| EpisodeOutcome {
            input: p.clone(),
            episode_index: None,
            frames: 0,
            video_psnr_db: None,
            error: None,
        })
        .collect();
    let mut write_error = None;
    // Squared error, samples compared, video bytes.
    let mut quality = (0.0f64, 0u64, 0u64);
    std::thread::scope(|s| {
        for _ in 0..jobs.min(paths.len()) {
            let tx = tx.clone();
            let (next, consumed, video) = (&next, &consumed, &video);
            s.spawn(move || {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(path) = paths.get(i) else { break };
                    {
                        // Run at most `window` episodes ahead of the writer: bounded memory.
                        let (m, cv) = consumed;
                        let mut c = m.lock().unwrap_or_else(|e| e.into_inner());
                        while i >= *c + window {
                            c = cv.wait(c).unwrap_or_else(|e| e.into_inner());
                        }
                    }
                    let r = prepare::prepare(path, opts, video, &|done, total| {
                        progress(LerobotEvent::Frames {
                            index: i,
                            done,
                            total,
                        })
                    });
                    if tx.send((i, r)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut pending: BTreeMap<usize, Result<prepare::Prepared>> = BTreeMap::new();
        let mut want = 0usize;
        for (i, r) in rx.iter() {
            let (frames, error) = match &r {
                Ok(p) => (p.frames, None),
                Err(e) => (0, Some(e.to_string())),
            };
            progress(LerobotEvent::EpisodeDone {
                index: i,
                path: paths.get(i).cloned().unwrap_or_default(),
                frames,
                error,
            });
            pending.insert(i, r);
            while let Some(r) = pending.remove(&want) {
                if let Some(o) = outcomes.get_mut(want) {
                    match r {
                        Ok(p) if write_error.is_none() => {
                            let frames = p.frames;
                            let psnr = p.video.yuv_psnr_db();
                            let (se, n, bytes) =
                                (p.video.squared_error, p.video.compared, p.video.bytes());
                            match sink.append(p) {
                                Ok(index) => {
                                    o.frames = frames;
                                    o.episode_index = Some(index);
                                    o.video_psnr_db = Some(psnr);
                                    quality.0 += se;
                                    quality.1 += n;
                                    quality.2 += bytes;
                                }
                                Err(e) => {
                                    o.error = Some(e.to_string());
                                    write_error = Some(e);
                                }
                            }
                        }
                        Ok(_) => o.error = Some("not written: the dataset failed earlier".into()),
                        Err(e) => o.error = Some(e.to_string()),
                    }
                }
                want += 1;
                let (m, cv) = &consumed;
                *m.lock().unwrap_or_else(|e| e.into_inner()) = want;
                cv.notify_all();
            }
        }
    });
    if let Some(e) = write_error {
        return Err(e);
    }
    if outcomes.iter().all(|o| o.error.is_some()) {
        let first = outcomes
            .iter()
            .find_map(|o| {
                o.error
                    .as_ref()
                    .map(|e| format!("{}: {e}", o.input.display()))
            })
            .unwrap_or_default();
        return Err(Error::invalid_data(
            "export",
            format!("no episode could be exported ({first})"),
        ));
    }
    let files = sink.finish()?;
    Ok((outcomes, quality, files))
}

/// Whether the state of `target` is a pose (so `names` are pose axes) or joints.
pub fn is_pose_target(target: ConvertTarget) -> bool {
    matches!(target, ConvertTarget::Tcp | ConvertTarget::RelTcp)
}
