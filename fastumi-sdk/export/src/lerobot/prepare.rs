//! One episode made ready for the dataset, in a worker thread: rows converted and checked,
//! frames streamed from the file through resize and the encoder.

use std::path::{Path, PathBuf};

use fastumi_sdk::convert::{ConvertTarget, convert_steps};
use fastumi_sdk::episode::{Episode, EpisodeReader, QposLayout};
use fastumi_sdk::{Error, Result};

use super::{ActionMode, LerobotOptions};
use crate::image::{crop_resize, rgb_to_yuv420, to_rgb};
use crate::stats::ImageStats;
use crate::video::{Av1Encoder, EncodedVideo, VideoSettings};

/// An episode ready to be appended.
pub struct Prepared {
    pub path: PathBuf,
    pub task: String,
    pub frames: usize,
    /// Row-major, `frames * dim`.
    pub state: Vec<f32>,
    pub action: Vec<f32>,
    pub dim: usize,
    pub video: EncodedVideo,
    pub image_stats: ImageStats,
}

/// The names of the state's components (`names` in info.json).
pub fn state_names(convert: &fastumi_sdk::convert::ConvertOptions) -> Vec<String> {
    let mut names: Vec<String> = match convert.target {
        ConvertTarget::Tcp | ConvertTarget::RelTcp => ["x", "y", "z", "qx", "qy", "qz", "qw"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        ConvertTarget::Joint => convert.kinematics.joint_names().to_vec(),
    };
    names.push("gripper".into());
    names
}

/// The step rate of an episode (Hz): its sync statistics' `rate_hz`, else the median
/// spacing of its step times.
pub fn episode_rate_hz(ep: &Episode) -> Option<f64> {
    let from_sync = ep
        .meta
        .sync
        .as_ref()
        .and_then(|s| s.get("rate_hz"))
        .and_then(|v| v.as_f64())
        .filter(|r| r.is_finite() && *r > 0.0);
    from_sync.or_else(|| {
        let mut d: Vec<f64> = ep.step_time_s.windows(2).map(|w| w[1] - w[0]).collect();
        d.retain(|x| x.is_finite() && *x > 0.0);
        d.sort_by(f64::total_cmp);
        d.get(d.len() / 2).map(|m| 1.0 / m)
    })
}

/// The dataset fps when none is given: the first readable episode's rate, rounded.
pub fn first_rate(paths: &[PathBuf]) -> Result<u32> {
    for p in paths {
        let Ok(reader) = EpisodeReader::open(p) else {
            continue;
        };
        let Ok(ep) = reader.read_without_images() else {
            continue;
        };
        if let Some(r) = episode_rate_hz(&ep) {
            let fps = r.round();
            if (1.0..=1000.0).contains(&fps) {
                return Ok(fps as u32);
            }
        }
    }
    Err(Error::config(
        "--fps",
        "no episode says its step rate (no sync statistics or step times); pass --fps",
    ))
}

fn named(path: &Path, e: Error) -> Error {
    let name = path.display().to_string();
    if e.to_string().contains(&name) {
        e
    } else {
        Error::invalid_data(name, e.to_string())
    }
}

/// Reads, converts and encodes one episode; errors name the episode.
pub fn prepare(
    path: &Path,
    opts: &LerobotOptions,
    video: &VideoSettings,
    progress: &dyn Fn(usize, usize),
) -> Result<Prepared> {
    prepare_inner(path, opts, video, progress).map_err(|e| named(path, e))
}

fn prepare_inner(
    path: &Path,
    opts: &LerobotOptions,
    settings: &VideoSettings,
    progress: &dyn Fn(usize, usize),
) -> Result<Prepared> {
    let ctx = path.display().to_string();
    let bad = |detail: String| Error::invalid_data(&ctx, detail);
    let task = opts.tasks.of(path)?;
    let reader = EpisodeReader::open(path)?;
    let info = reader.images();
    let ep = reader.read_without_images()?;
    let n = ep.len();
    if n == 0 {
        return Err(bad("the episode has no steps".into()));
    }
    if info.frames == 0 {
        return Err(bad(format!(
            "the episode has no images ({n} steps, 0 frames)"
        )));
    }
    if info.frames != n {
        return Err(bad(format!(
            "{} frames for {n} steps (observations/qpos rows)",
            info.frames
        )));
    }
    if ep.action.rows() != n {
        return Err(bad(format!(
            "{} action rows for {n} steps",
            ep.action.rows()
        )));
    }
    if ep.qpos.layout != QposLayout::Pose {
        return Err(bad(format!(
            "observations/qpos is already converted ({}); export the raw episode",
            ep.qpos.layout.name()
        )));
    }
    match &ep.gripper {
        None => {
            return Err(bad(
                "no gripper width track (run `fastumi width` on the episode first)".into(),
            ));
        }
        Some(g) if g.width_m.len() != n => {
            return Err(bad(format!(
                "gripper width track has {} rows for {n} steps",
                g.width_m.len()
            )));
        }
        Some(g) => {
            if let Some(i) = g.width_m.iter().position(|w| !w.is_finite()) {
                return Err(bad(format!("gripper width at step {i} is not finite")));
            }
        }
    }
    if let Some(rate) = episode_rate_hz(&ep) {
        let fps = settings.fps as f64;
        if (rate - fps).abs() > 0.01 * fps {
            return Err(bad(format!(
                "recorded at {rate:.3} Hz, the dataset is {fps} fps (export it separately or pass --fps)"
            )));
        }
    }
    let steps = convert_steps(&ep, &ctx, &opts.convert)?;
    let dim = steps.table.columns;
    let mut state = Vec::with_capacity(n * dim);
    for (i, v) in steps.table.data.iter().enumerate() {
        if !v.is_finite() {
            return Err(bad(format!(
                "converted state row {}, column {} is {v}",
                i / dim,
                i % dim
            )));
        }
        state.push(*v as f32);
    }
    let action = match opts.action {
        ActionMode::State => state.clone(),
        ActionMode::NextState => {
            let mut a = state.get(dim..).unwrap_or(&[]).to_vec();
            a.extend_from_slice(state.get((n - 1) * dim..).unwrap_or(&[]));
            a
        }
    };
    let (w, h) = opts.size.resolve(info.width, info.height);
    if w % 2 != 0 || h % 2 != 0 {
        return Err(bad(format!(
            "{w}x{h} images: AV1 yuv420p needs an even width and height (pass --size)"
        )));
    }
    let mut encoder = Av1Encoder::new(w, h, settings)?;
    let mut image_stats = ImageStats::default();
    for i in 0..n {
        let frame = reader.frame(i)?;
        let mut rgb = crop_resize(frame, info.width, info.height, w, h)
            .map_err(|e| bad(format!("frame {i}: {e}")))?;
        to_rgb(&mut rgb, info.order);
        image_stats.push(&rgb);
        let yuv = rgb_to_yuv420(&rgb, w as usize, h as usize)?;
        drop(rgb);
        encoder.push(&yuv)?;
        progress(i + 1, n);
    }
    let video = encoder.finish()?;
    if video.samples.len() != n {
        return Err(bad(format!(
            "the encoder returned {} frames for {n}",
            video.samples.len()
        )));
    }
    Ok(Prepared {
        path: path.to_path_buf(),
        task,
        frames: n,
        state,
        action,
        dim,
        video,
        image_stats,
    })
}
