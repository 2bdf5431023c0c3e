//! Nothing recorded is lost: the journal an episode keeps while it records, and the
//! recovery that turns what a killed process left in `.spool/` into episode files.
//!
//! While episode `i` records, next to its `episode_<i>.frames` (see [`super::spool`]):
//! - `episode_<i>.start.json`: written (temp, rename) before the first frame: the episode's
//!   metadata as known at its start and the collection settings (rates, pairing, quality);
//! - `episode_<i>.index`: one 24-byte record per spooled frame, appended by the spool thread
//!   right after the frame's bytes: receipt time (s since the start, f64), camera sequence
//!   (i64), stored size (u32), 4 zero bytes; little-endian;
//! - `episode_<i>.poses`: one 72-byte record per tracker sample: time (f64), the pose
//!   `x y z qx qy qz qw` (7 f64), confidence level (u8), 7 zero bytes; appended through a
//!   small buffer (a few hundred ms of samples).
//!
//! The files are appended with plain writes, no fsync: what was written reaches the kernel,
//! so a killed process (`kill -9`, a crash) loses at most the buffered last poses; a power
//! cut can lose more (the finished episode, by contrast, is fsynced before its `.json`).
//!
//! [`recover_partial`] turns such an episode into a complete spool: the frames that are
//! wholly on disk and in the index are paired with the journalled poses exactly as the
//! recorder pairs them (a step needs poses around it, so the last steps may go), and the
//! episode is marked `complete = false` and `truncated` with the reason. A partial spool
//! that cannot be recovered is reported with the reason and left in place.
//! [`recover_dir`] does that for every partial spool of a directory and writes every
//! complete spool as an episode file (`fastumi recover DIR`); a new [`super::Recorder`]
//! does the same before it records.

use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::sync::{TimedPose, pair};
use super::{CollectConfig, EpisodeWriter, WriteReport, spool};
use crate::device::Confidence;
use crate::episode::{ChannelOrder, Episode, EpisodeMeta, Table, TrackerStream};
use crate::error::{Error, Result};
use crate::geometry::{pose_from_array, pose_to_array};

const FRAME_RECORD: usize = 24;
const POSE_RECORD: usize = 72;

pub(crate) fn start_path(spool: &Path, index: u64) -> PathBuf {
    spool.join(format!("episode_{index}.start.json"))
}

pub(crate) fn index_path(spool: &Path, index: u64) -> PathBuf {
    spool.join(format!("episode_{index}.index"))
}

pub(crate) fn poses_path(spool: &Path, index: u64) -> PathBuf {
    spool.join(format!("episode_{index}.poses"))
}

/// What an episode's journal knows from its start.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct StartRecord {
    pub(crate) meta: EpisodeMeta,
    pub(crate) config: CollectConfig,
    pub(crate) rate_hz: f64,
}

/// Writes `episode_<index>.start.json` (temp, rename).
pub(crate) fn write_start(spool: &Path, index: u64, start: &StartRecord) -> Result<()> {
    let text = serde_json::to_vec(start)
        .map_err(|e| Error::invalid_data("episode journal", e.to_string()))?;
    crate::atomic::write_bytes(start_path(spool, index), &text, false)
}

/// One spooled frame's index record.
pub(crate) fn frame_record(t_s: f64, sequence: i64, stored: u32) -> [u8; FRAME_RECORD] {
    let mut r = [0u8; FRAME_RECORD];
    r[0..8].copy_from_slice(&t_s.to_le_bytes());
    r[8..16].copy_from_slice(&sequence.to_le_bytes());
    r[16..20].copy_from_slice(&stored.to_le_bytes());
    r
}

/// The tracker samples of a recording episode, appended as they arrive.
pub(crate) struct PoseJournal {
    path: PathBuf,
    out: BufWriter<std::fs::File>,
}

impl PoseJournal {
    pub(crate) fn create(spool: &Path, index: u64) -> Result<Self> {
        let path = poses_path(spool, index);
        let file = std::fs::File::create(&path).map_err(|e| Error::io("creating", &path, e))?;
        // 56 samples: about a quarter of a second at 200 Hz reaches the kernel at a time.
        Ok(PoseJournal {
            out: BufWriter::with_capacity(POSE_RECORD * 56, file),
            path,
        })
    }

    pub(crate) fn push(&mut self, p: &TimedPose) -> Result<()> {
        let mut r = [0u8; POSE_RECORD];
        r[0..8].copy_from_slice(&p.t_s.to_le_bytes());
        for (i, v) in pose_to_array(&p.pose).iter().enumerate() {
            r[8 + i * 8..16 + i * 8].copy_from_slice(&v.to_le_bytes());
        }
        r[64] = p.confidence.level();
        self.out
            .write_all(&r)
            .map_err(|e| Error::io("journalling poses to", &self.path, e))
    }
}

/// Why a partial spool could not be recovered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lost {
    /// Episode index.
    pub index: u64,
    /// Why.
    pub reason: String,
}

/// What recovering one cut-off episode gave.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recovered {
    /// Episode index.
    pub index: u64,
    /// Steps recovered.
    pub steps: usize,
    /// Frames that were on disk and in the index.
    pub frames: usize,
    /// Tracker samples in the journal.
    pub poses: usize,
    /// Time of the last recovered step (s since the episode's start).
    pub last_step_s: f64,
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    let mut a = [0u8; 8];
    if let Some(s) = b.get(at..at + 8) {
        a.copy_from_slice(s);
    }
    f64::from_le_bytes(a)
}

fn read_all(path: &Path) -> Result<Vec<u8>> {
    let mut v = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut v))
        .map_err(|e| Error::io("reading", path, e))?;
    Ok(v)
}

/// Turns the partial spool of episode `index` (frames and journal, no `.json`: its recording
/// was cut off) into a complete spool, marked truncated; the writer then writes it like any
/// other. An error says why it cannot be recovered (the files are left as they are).
pub fn recover_partial(spool_dir: &Path, index: u64) -> Result<Recovered> {
    let sp = start_path(spool_dir, index);
    let what = |reason: String| Error::invalid_data(format!("spool of episode {index}"), reason);
    if !sp.exists() {
        return Err(what(format!(
            "no journal ({} is missing: recorded by an earlier version, or cut off before its first frame)",
            sp.display()
        )));
    }
    let start: StartRecord = serde_json::from_slice(&read_all(&sp)?)
        .map_err(|e| what(format!("{}: {e}", sp.display())))?;
    let cfg = &start.config;
    let (width, height, order) = frame_geometry(spool_dir, index)?;
    let fb = width as u64 * height as u64 * 3;
    let frames_file = spool::frames_path(spool_dir, index);
    let on_disk = std::fs::metadata(&frames_file)
        .map_err(|e| Error::io("reading", &frames_file, e))?
        .len();
    // Frames whose index record and whole stored bytes are on disk.
    let index_bytes = read_all(&index_path(spool_dir, index))?;
    let mut frame_t = Vec::new();
    let mut frame_seq = Vec::new();
    let mut stored = Vec::new();
    let mut end = 0u64;
    for r in index_bytes.chunks_exact(FRAME_RECORD) {
        let t = f64_at(r, 0);
        let mut s8 = [0u8; 8];
        s8.copy_from_slice(&r[8..16]);
        let mut s4 = [0u8; 4];
        s4.copy_from_slice(&r[16..20]);
        let n = match cfg.spool_codec {
            spool::SpoolCodec::Raw => fb,
            spool::SpoolCodec::Lz4 => u64::from(u32::from_le_bytes(s4)),
        };
        if !t.is_finite() || end + n > on_disk {
            break;
        }
        end += n;
        frame_t.push(t);
        frame_seq.push(i64::from_le_bytes(s8));
        stored.push(u32::from_le_bytes(s4));
    }
    let pose_bytes = read_all(&poses_path(spool_dir, index)).unwrap_or_default();
    let mut poses = Vec::new();
    for r in pose_bytes.chunks_exact(POSE_RECORD) {
        let mut a = [0.0; 7];
        for (i, v) in a.iter_mut().enumerate() {
            *v = f64_at(r, 8 + i * 8);
        }
        let t = f64_at(r, 0);
        // A torn or corrupt record ends the journal: what follows it cannot be trusted.
        let Ok(pose) = pose_from_array(&a) else { break };
        if !t.is_finite() {
            break;
        }
        poses.push(TimedPose {
            t_s: t,
            pose,
            confidence: Confidence::from_level(r[64]),
        });
    }
    poses.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));

    let mut kept = Vec::new();
    let mut step_poses = Vec::new();
    let mut step_t = Vec::new();
    let mut seqs = Vec::new();
    let mut filled = Vec::new();
    for (i, &t) in frame_t.iter().enumerate() {
        let Some(p) = pair(
            t,
            &poses,
            cfg.pairing,
            cfg.quality.min_confidence,
            cfg.max_span_s,
        ) else {
            continue;
        };
        // A frame after the last journalled pose is not bracketed: the recorder would have
        // waited for the next sample, which never came.
        if poses.last().is_none_or(|l| l.t_s < t) {
            continue;
        }
        kept.push(i as u64);
        step_poses.push(p.pose);
        step_t.push(t);
        seqs.push(frame_seq.get(i).copied().unwrap_or(-1));
        filled.push(u8::from(p.filled));
    }
    if kept.is_empty() {
        return Err(what(format!(
            "no step can be recovered: {} frame(s) on disk, {} tracker sample(s) journalled, none paired",
            frame_t.len(),
            poses.len()
        )));
    }
    let last_step_s = step_t.last().copied().unwrap_or(0.0);
    let reason = format!(
        "recording cut off (the recording process stopped); recovered {} step(s) up to {last_step_s:.2} s from the spool",
        kept.len()
    );
    let qpos = Table::from_poses(&step_poses);
    let mut meta = start.meta.clone();
    meta.complete = false;
    meta.incomplete_reason = Some(reason.clone());
    meta.truncated = Some(reason);
    meta.sync = Some(serde_json::json!({
        "rate_hz": start.rate_hz,
        "frames_retained": frame_t.len(),
        "poses_received": poses.len(),
        "recovered": true,
    }));
    let mut ep = Episode {
        meta,
        action: qpos.clone(),
        qpos,
        step_time_s: step_t,
        frame_sequence: seqs,
        pose_filled: filled,
        tracker: Some(TrackerStream {
            time_s: poses.iter().map(|p| p.t_s).collect(),
            poses: poses.iter().map(|p| p.pose).collect(),
            confidence: poses.iter().map(|p| p.confidence.level()).collect(),
        }),
        ..Default::default()
    };
    let quality = crate::quality::assess(&ep, &cfg.quality)?;
    ep.meta.quality = serde_json::to_value(&quality).ok();
    // Cut the frames file to the frames recovered, so the spool is consistent.
    let file = std::fs::OpenOptions::new()
        .write(true)
        .open(&frames_file)
        .map_err(|e| Error::io("opening", &frames_file, e))?;
    file.set_len(end)
        .and_then(|()| file.sync_all())
        .map_err(|e| Error::io("truncating", &frames_file, e))?;
    let n = frame_t.len() as u64;
    let rec = Recovered {
        index,
        steps: kept.len(),
        frames: frame_t.len(),
        poses: poses.len(),
        last_step_s,
    };
    spool::write_meta(
        spool_dir,
        index,
        &ep,
        (width, height, order),
        spool::Spooled {
            frames: n,
            codec: cfg.spool_codec,
            stored: match cfg.spool_codec {
                spool::SpoolCodec::Raw => Vec::new(),
                spool::SpoolCodec::Lz4 => stored,
            },
        },
        kept,
    )?;
    Ok(rec)
}

/// The frame size and order of a partial spool, written with its first frame
/// (`episode_<i>.geometry`): the camera's info does not say what its frames turned out to be.
fn frame_geometry(spool_dir: &Path, index: u64) -> Result<(u32, u32, ChannelOrder)> {
    let p = spool::geometry_path(spool_dir, index);
    let text = read_all(&p)?;
    let g: spool::Geometry = serde_json::from_slice(&text)
        .map_err(|e| Error::invalid_data(p.display().to_string(), e.to_string()))?;
    if g.width == 0 || g.height == 0 {
        return Err(Error::invalid_data(
            p.display().to_string(),
            format!("frame size {}x{}", g.width, g.height),
        ));
    }
    Ok((g.width, g.height, g.order))
}

/// What [`recover_dir`] did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RecoverReport {
    /// Cut-off episodes turned into (truncated) complete spools.
    pub recovered: Vec<Recovered>,
    /// Cut-off episodes that could not be recovered (their files are left in place).
    pub lost: Vec<Lost>,
    /// Every episode file written (or failed), from complete and recovered spools.
    pub writes: Vec<WriteReport>,
}

/// Recovers every cut-off episode in `out_dir/.spool` ([`recover_partial`]) and writes every
/// complete spool as `out_dir/episode_<i>.hdf5` (a spool whose file already exists was
/// written before the process stopped: it is removed).
pub async fn recover_dir(
    out_dir: &Path,
    options: crate::episode::WriteOptions,
) -> Result<RecoverReport> {
    let spool_dir = spool::spool_dir(out_dir);
    let mut report = RecoverReport::default();
    let (_, partial) = spool::list_spools(&spool_dir);
    for i in partial {
        match recover_partial(&spool_dir, i) {
            Ok(r) => report.recovered.push(r),
            Err(e) => report.lost.push(Lost {
                index: i,
                reason: e.to_string(),
            }),
        }
    }
    let (complete, _) = spool::list_spools(&spool_dir);
    let mut writer = EpisodeWriter::spawn(options, spool_dir.clone())?;
    for i in complete {
        let path = out_dir.join(format!("episode_{i}.hdf5"));
        if path.exists() {
            spool::remove(&spool_dir, i);
        } else {
            writer.submit(i, path)?;
        }
    }
    report.writes = writer.close().await?;
    Ok(report)
}
