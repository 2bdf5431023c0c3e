//! Spool files: an episode's retained frames streamed to disk during acquisition, and its
//! step table when it ends, so an episode waiting for compression costs disk, not memory.
//!
//! An episode `i` spooled in `<out>/.spool/` is two files:
//! - `episode_<i>.frames`: every retained frame, 3-channel pixels, one after another
//!   (written as they arrive, through a small queue, by the episode's spool thread),
//!   each either raw or as one LZ4 block ([`SpoolCodec`]; the block sizes are in the
//!   `.json`);
//! - `episode_<i>.json`: everything else (metadata, step table, tracker stream, which
//!   spooled frames became steps, frame size and channel order), floats stored as their
//!   bit patterns so nothing is rounded. It is written (temp, fsync, rename) only after the
//!   frames file is fsynced, so its presence means the spool is complete and durable.
//!
//! The writer thread loads one spooled episode, writes `episode_<i>.hdf5` and deletes the
//! spool. Complete spools left by an interrupted session are picked up by the next
//! [`Recorder`](super::Recorder) in the same directory.

use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use bytes::Bytes;
use serde::{Deserialize, Serialize};

use super::recover::{self, PoseJournal};
use super::sync::TimedPose;
use crate::episode::{
    ChannelOrder, Episode, EpisodeMeta, FrameSource, ImageStack, QposLayout, Table, TrackerStream,
};
use crate::error::{Error, Result};
use crate::geometry::{pose_from_array, pose_to_array};

/// The spool directory inside an output directory.
pub fn spool_dir(out_dir: &Path) -> PathBuf {
    out_dir.join(".spool")
}

pub(crate) fn frames_path(spool: &Path, index: u64) -> PathBuf {
    spool.join(format!("episode_{index}.frames"))
}

pub(crate) fn geometry_path(spool: &Path, index: u64) -> PathBuf {
    spool.join(format!("episode_{index}.geometry"))
}

/// Size and channel order of a recording episode's frames, written with its first frame.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub(crate) struct Geometry {
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) order: ChannelOrder,
}

fn meta_path(spool: &Path, index: u64) -> PathBuf {
    spool.join(format!("episode_{index}.json"))
}

/// Indices of the complete spools in `spool` (those with their `.json`), ascending, and of
/// the frame files without one (an episode interrupted before it ended: not recoverable).
pub fn list_spools(spool: &Path) -> (Vec<u64>, Vec<u64>) {
    let mut complete = Vec::new();
    let mut frames = Vec::new();
    if let Ok(rd) = std::fs::read_dir(spool) {
        for e in rd.filter_map(|e| e.ok()) {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(rest) = name.strip_prefix("episode_") else {
                continue;
            };
            if let Some(i) = rest.strip_suffix(".json").and_then(|s| s.parse().ok()) {
                complete.push(i);
            } else if let Some(i) = rest.strip_suffix(".frames").and_then(|s| s.parse().ok()) {
                frames.push(i);
            }
        }
    }
    complete.sort_unstable();
    frames.retain(|i| !complete.contains(i));
    frames.sort_unstable();
    (complete, frames)
}

/// How spooled frames are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SpoolCodec {
    /// Raw pixels: no CPU, the most disk (124 MB per data-second at 1080p and 20 Hz).
    #[default]
    Raw,
    /// One LZ4 block per frame (`lz4_flex`, pure Rust): CPU on the spool thread (beside
    /// acquisition, not in its way), less disk written and read back.
    Lz4,
}

/// Frames in a finished spool file: how many, and the stored size of each when the codec
/// is not raw.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub(crate) struct Spooled {
    pub(crate) frames: u64,
    pub(crate) codec: SpoolCodec,
    pub(crate) stored: Vec<u32>,
}

fn encode(
    codec: SpoolCodec,
    frame: &[u8],
    scratch: &mut Vec<u8>,
    stored: &mut Vec<u32>,
) -> Result<usize> {
    match codec {
        SpoolCodec::Raw => Ok(frame.len()),
        SpoolCodec::Lz4 => {
            let max = lz4_flex::block::get_maximum_output_size(frame.len());
            if scratch.len() < max {
                scratch.resize(max, 0);
            }
            let n = lz4_flex::block::compress_into(frame, scratch)
                .map_err(|e| Error::invalid_data("spool LZ4 encoder", e.to_string()))?;
            let len = u32::try_from(n).map_err(|_| {
                Error::invalid_data("spool", format!("a {n}-byte compressed frame"))
            })?;
            stored.push(len);
            Ok(n)
        }
    }
}

/// What the spool thread hands back when its queue closes.
struct Written {
    frames: u64,
    stored: Vec<u32>,
    file: std::fs::File,
}

/// Streams an episode's frames to its spool file on a thread of its own (encoding and
/// writing run beside acquisition, on another core): frames wait in a small queue; when
/// it is full, [`push`](Self::push) waits in a blocking job, which on the simulated
/// runtime holds the clock, so a slow disk shows as low throughput, never as drops.
pub(crate) struct FrameSpool {
    path: PathBuf,
    spool: PathBuf,
    index: u64,
    tx: Option<std::sync::mpsc::SyncSender<(Bytes, f64, i64)>>,
    thread: Option<std::thread::JoinHandle<Result<Written>>>,
    codec: SpoolCodec,
    /// The crash-recovery journal's tracker samples (see [`super::recover`]).
    poses: Option<PoseJournal>,
    geometry_written: bool,
}

impl FrameSpool {
    /// Creates `episode_<index>.frames`; at most `queue` frames wait for the disk.
    pub(crate) fn create(
        spool: &Path,
        index: u64,
        queue: usize,
        codec: SpoolCodec,
    ) -> Result<Self> {
        std::fs::create_dir_all(spool).map_err(|e| Error::io("creating", spool, e))?;
        let path = frames_path(spool, index);
        let mut file = std::fs::File::create(&path).map_err(|e| Error::io("creating", &path, e))?;
        let ipath = recover::index_path(spool, index);
        let mut index_file =
            std::fs::File::create(&ipath).map_err(|e| Error::io("creating", &ipath, e))?;
        let (tx, rx) = std::sync::mpsc::sync_channel::<(Bytes, f64, i64)>(queue.max(1));
        let p = path.clone();
        let thread = std::thread::Builder::new()
            .name("frame-spool".into())
            .spawn(move || {
                let (mut scratch, mut stored, mut frames) = (Vec::new(), Vec::new(), 0u64);
                // Ends when the recorder closes the queue; an error ends it early, which
                // the recorder sees as a closed queue and then from `finish`.
                for (frame, t_s, sequence) in rx {
                    let n = encode(codec, &frame, &mut scratch, &mut stored)?;
                    let bytes: &[u8] = match codec {
                        SpoolCodec::Raw => &frame,
                        SpoolCodec::Lz4 => scratch.get(..n).unwrap_or_default(),
                    };
                    file.write_all(bytes)
                        .map_err(|e| Error::io("spooling frames to", &p, e))?;
                    // After the frame's bytes: a record names only a frame wholly written.
                    let size = u32::try_from(n).unwrap_or(u32::MAX);
                    index_file
                        .write_all(&recover::frame_record(t_s, sequence, size))
                        .map_err(|e| Error::io("spooling frames to", &ipath, e))?;
                    frames += 1;
                }
                Ok(Written {
                    frames,
                    stored,
                    file,
                })
            })
            .map_err(|e| Error::io("starting the spool thread for", &path, e))?;
        Ok(FrameSpool {
            path,
            spool: spool.to_path_buf(),
            index,
            tx: Some(tx),
            thread: Some(thread),
            codec,
            poses: None,
            geometry_written: false,
        })
    }

    /// Starts the crash-recovery journal (see [`super::recover`]): what is known at the
    /// episode's start, and the file its tracker samples go to.
    pub(crate) fn begin_journal(&mut self, start: &recover::StartRecord) -> Result<()> {
        recover::write_start(&self.spool, self.index, start)?;
        self.poses = Some(PoseJournal::create(&self.spool, self.index)?);
        Ok(())
    }

    /// Journals one tracker sample. Best effort: a journal that cannot be written (full
    /// disk) is dropped, which only costs the recovery of this episode if the process dies
    /// before it ends; the frames and the finished episode do not depend on it.
    pub(crate) fn journal_pose(&mut self, p: &TimedPose) {
        if let Some(j) = self.poses.as_mut()
            && j.push(p).is_err()
        {
            self.poses = None;
        }
    }

    /// Queues a frame (receipt time `t_s` since the episode's start, camera `sequence`,
    /// frame size and order `shape`); waits only when the queue is full (the disk is
    /// behind).
    pub(crate) async fn push(
        &mut self,
        frame: Bytes,
        t_s: f64,
        sequence: i64,
        shape: Option<(u32, u32, ChannelOrder)>,
    ) -> Result<()> {
        if !self.geometry_written
            && let Some((width, height, order)) = shape
        {
            let g = Geometry {
                width,
                height,
                order,
            };
            let text = serde_json::to_vec(&g)
                .map_err(|e| Error::invalid_data("spool geometry", e.to_string()))?;
            crate::atomic::write_bytes(geometry_path(&self.spool, self.index), &text, false)?;
            self.geometry_written = true;
        }
        let Some(tx) = self.tx.as_ref() else {
            return Err(Error::invalid_data("spool", "already finished"));
        };
        match tx.try_send((frame, t_s, sequence)) {
            Ok(()) => return Ok(()),
            Err(std::sync::mpsc::TrySendError::Full(frame)) => {
                let tx = tx.clone();
                let sent = tokio::task::spawn_blocking(move || tx.send(frame).is_ok())
                    .await
                    .map_err(|e| Error::invalid_data("spool writer", e.to_string()))?;
                if sent {
                    return Ok(());
                }
            }
            Err(std::sync::mpsc::TrySendError::Disconnected(_)) => {}
        }
        // The thread stopped: its error says why.
        self.tx = None;
        match self.join().await? {
            Ok(_) => Err(Error::invalid_data("spool", "the spool thread stopped")),
            Err(e) => Err(e),
        }
    }

    async fn join(&mut self) -> Result<Result<Written>> {
        let Some(t) = self.thread.take() else {
            return Err(Error::invalid_data("spool", "the spool thread is gone"));
        };
        tokio::task::spawn_blocking(move || t.join())
            .await
            .map_err(|e| Error::invalid_data("spool writer", e.to_string()))?
            .map_err(|_| Error::invalid_data("spool writer", "the spool thread panicked"))
    }

    /// Writes what is queued, fsyncs the file and says what it holds.
    pub(crate) async fn finish(mut self) -> Result<Spooled> {
        self.tx = None;
        // The journal is not needed once the episode ends normally (its `.json` says it all).
        self.poses = None;
        let written = self.join().await??;
        let path = self.path.clone();
        let file = written.file;
        tokio::task::spawn_blocking(move || {
            file.sync_all().map_err(|e| Error::io("syncing", &path, e))
        })
        .await
        .map_err(|e| Error::invalid_data("spool writer", e.to_string()))??;
        Ok(Spooled {
            frames: written.frames,
            codec: self.codec,
            stored: written.stored,
        })
    }
}

#[derive(Serialize, Deserialize)]
struct SpoolMeta {
    meta: EpisodeMeta,
    width: u32,
    height: u32,
    order: ChannelOrder,
    /// Frames in the `.frames` file.
    frames: u64,
    /// How they are stored (absent in spools of earlier versions: raw).
    #[serde(default)]
    codec: SpoolCodec,
    /// Stored size of each frame when compressed (bytes).
    #[serde(default)]
    stored: Vec<u32>,
    /// Which of them are the episode's steps, ascending.
    kept: Vec<u64>,
    qpos_columns: usize,
    qpos_layout: QposLayout,
    qpos: Vec<u64>,
    action_columns: usize,
    action: Vec<u64>,
    step_time_s: Vec<u64>,
    frame_sequence: Vec<i64>,
    pose_filled: Vec<u8>,
    tracker_time_s: Vec<u64>,
    tracker_poses: Vec<[u64; 7]>,
    tracker_confidence: Vec<u8>,
    /// `Episode::extra` (the tracker's per-sample extras), absent in earlier spools.
    #[serde(default)]
    extra: Vec<super::extra::SpoolColumn>,
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn unbits(v: &[u64]) -> Vec<f64> {
    v.iter().map(|&b| f64::from_bits(b)).collect()
}

/// Completes the spool of `ep` (whose images are empty: they are in the frames file, of
/// which `kept` are the steps): writes `episode_<index>.json` durably.
pub(crate) fn write_meta(
    spool: &Path,
    index: u64,
    ep: &Episode,
    frame: (u32, u32, ChannelOrder),
    spooled: Spooled,
    kept: Vec<u64>,
) -> Result<()> {
    let tracker = ep.tracker.clone().unwrap_or_default();
    let m = SpoolMeta {
        meta: ep.meta.clone(),
        width: frame.0,
        height: frame.1,
        order: frame.2,
        frames: spooled.frames,
        codec: spooled.codec,
        stored: spooled.stored,
        kept,
        qpos_columns: ep.qpos.columns,
        qpos_layout: ep.qpos.layout,
        qpos: bits(&ep.qpos.data),
        action_columns: ep.action.columns,
        action: bits(&ep.action.data),
        step_time_s: bits(&ep.step_time_s),
        frame_sequence: ep.frame_sequence.clone(),
        pose_filled: ep.pose_filled.clone(),
        tracker_time_s: bits(&tracker.time_s),
        tracker_poses: tracker
            .poses
            .iter()
            .map(|p| pose_to_array(p).map(f64::to_bits))
            .collect(),
        tracker_confidence: tracker.confidence,
        extra: super::extra::to_spool(&ep.extra),
    };
    let path = meta_path(spool, index);
    let tmp = path.with_extension("json.tmp");
    let text =
        serde_json::to_vec(&m).map_err(|e| Error::invalid_data("spool metadata", e.to_string()))?;
    let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io("creating", &tmp, e))?;
    f.write_all(&text)
        .and_then(|()| f.sync_all())
        .map_err(|e| Error::io("writing", &tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| Error::io("renaming", &tmp, e))?;
    if let Ok(d) = std::fs::File::open(spool) {
        let _ = d.sync_all();
    }
    // Complete and durable: the crash-recovery journal has done its job.
    remove_journal(spool, index);
    Ok(())
}

/// The steps' frames of a complete spool, read from disk one at a time (the writer's
/// [`FrameSource`]): what lets an episode of any length be written in the memory of one
/// frame.
#[derive(Debug)]
pub struct SpoolFrames {
    path: PathBuf,
    file: std::fs::File,
    /// Where each spooled frame starts and how long it is stored.
    spans: Vec<(u64, u64)>,
    /// Which spooled frames are the steps, in order.
    kept: Vec<u64>,
    codec: SpoolCodec,
    width: u32,
    height: u32,
    order: ChannelOrder,
    packed: Vec<u8>,
}

impl FrameSource for SpoolFrames {
    fn width(&self) -> u32 {
        self.width
    }
    fn height(&self) -> u32 {
        self.height
    }
    fn order(&self) -> ChannelOrder {
        self.order
    }
    fn len(&self) -> usize {
        self.kept.len()
    }
    fn read_frame(&mut self, i: usize, out: &mut Vec<u8>) -> Result<()> {
        let fb = self.width as usize * self.height as usize * 3;
        let bad = |what: String| Error::invalid_data(self.path.display().to_string(), what);
        let k = *self
            .kept
            .get(i)
            .ok_or_else(|| bad(format!("step {i} of {}", self.kept.len())))?;
        let &(at, n) = usize::try_from(k)
            .ok()
            .and_then(|k| self.spans.get(k))
            .ok_or_else(|| bad(format!("step frame {k} of {} frames", self.spans.len())))?;
        self.file
            .seek(SeekFrom::Start(at))
            .map_err(|e| Error::io("reading", &self.path, e))?;
        out.resize(fb, 0);
        match self.codec {
            SpoolCodec::Raw => self
                .file
                .read_exact(out)
                .map_err(|e| Error::io("reading", &self.path, e))?,
            SpoolCodec::Lz4 => {
                let n = usize::try_from(n).map_err(|_| bad(format!("frame {k}: {n} bytes")))?;
                self.packed.resize(n, 0);
                self.file
                    .read_exact(&mut self.packed)
                    .map_err(|e| Error::io("reading", &self.path, e))?;
                let got = lz4_flex::block::decompress_into(&self.packed, out)
                    .map_err(|e| bad(format!("spooled frame {k}: {e}")))?;
                if got != fb {
                    return Err(bad(format!(
                        "spooled frame {k}: {got} bytes, expected {fb}"
                    )));
                }
            }
        }
        Ok(())
    }
}

/// Where each of `frames` spooled frames starts and how long it is stored, checked against
/// the frames file's size.
fn frame_spans(
    codec: SpoolCodec,
    frames: u64,
    stored: &[u32],
    frame_bytes: u64,
) -> std::result::Result<Vec<(u64, u64)>, String> {
    match codec {
        SpoolCodec::Raw => Ok((0..frames)
            .map(|k| (k.saturating_mul(frame_bytes), frame_bytes))
            .collect()),
        SpoolCodec::Lz4 => {
            if stored.len() as u64 != frames {
                return Err(format!("{} stored sizes for {frames} frames", stored.len()));
            }
            let mut at = 0u64;
            Ok(stored
                .iter()
                .map(|&n| {
                    let span = (at, u64::from(n));
                    at += u64::from(n);
                    span
                })
                .collect())
        }
    }
}

/// Opens a complete spooled episode: everything but the pixels (its `images` has the frame
/// size and no data), and its steps' frames as a [`SpoolFrames`].
pub fn open(spool: &Path, index: u64) -> Result<(Episode, SpoolFrames)> {
    let path = meta_path(spool, index);
    let text = std::fs::read(&path).map_err(|e| Error::io("reading", &path, e))?;
    let m: SpoolMeta = serde_json::from_slice(&text)
        .map_err(|e| Error::invalid_data(path.display().to_string(), e.to_string()))?;
    let fpath = frames_path(spool, index);
    let fb = m.width as u64 * m.height as u64 * 3;
    let file = std::fs::File::open(&fpath).map_err(|e| Error::io("opening", &fpath, e))?;
    let size = file
        .metadata()
        .map_err(|e| Error::io("reading", &fpath, e))?
        .len();
    let spans = frame_spans(m.codec, m.frames, &m.stored, fb)
        .map_err(|e| Error::invalid_data(path.display().to_string(), e))?;
    let expected = spans.last().map(|(a, n)| a + n).unwrap_or(0);
    if size != expected {
        return Err(Error::invalid_data(
            fpath.display().to_string(),
            format!(
                "{size} bytes, expected {expected} ({} frames of {fb} bytes, {:?})",
                m.frames, m.codec
            ),
        ));
    }
    if let Some(&k) = m.kept.iter().find(|&&k| k >= m.frames) {
        return Err(Error::invalid_data(
            path.display().to_string(),
            format!("step frame {k} of {} frames", m.frames),
        ));
    }
    let poses = m
        .tracker_poses
        .iter()
        .map(|b| pose_from_array(&b.map(f64::from_bits)))
        .collect::<Result<Vec<_>>>()?;
    let ep = Episode {
        meta: m.meta,
        images: ImageStack::new(m.width, m.height, m.order),
        qpos: Table::new(m.qpos_columns, m.qpos_layout, unbits(&m.qpos))?,
        action: Table::new(m.action_columns, m.qpos_layout, unbits(&m.action))?,
        step_time_s: unbits(&m.step_time_s),
        frame_sequence: m.frame_sequence,
        pose_filled: m.pose_filled,
        tracker: Some(TrackerStream {
            time_s: unbits(&m.tracker_time_s),
            poses,
            confidence: m.tracker_confidence,
        }),
        extra: super::extra::from_spool(m.extra),
        ..Default::default()
    };
    ep.validate_for_frames(m.width, m.height, m.kept.len())?;
    let frames = SpoolFrames {
        path: fpath,
        file,
        spans,
        kept: m.kept,
        codec: m.codec,
        width: m.width,
        height: m.height,
        order: m.order,
        packed: Vec::new(),
    };
    Ok((ep, frames))
}

/// Loads a complete spooled episode, images included (only its steps' frames).
pub fn load(spool: &Path, index: u64) -> Result<Episode> {
    let (mut ep, mut frames) = open(spool, index)?;
    let mut frame = Vec::new();
    for i in 0..frames.len() {
        frames.read_frame(i, &mut frame)?;
        ep.images.data.extend_from_slice(&frame);
    }
    ep.validate()?;
    Ok(ep)
}

/// Deletes a spool (after its HDF5 file is in place, or when it holds nothing), journal
/// included.
pub(crate) fn remove(spool: &Path, index: u64) {
    let _ = std::fs::remove_file(meta_path(spool, index));
    let _ = std::fs::remove_file(frames_path(spool, index));
    remove_journal(spool, index);
}

/// Deletes the crash-recovery journal of an episode whose spool is complete.
pub(crate) fn remove_journal(spool: &Path, index: u64) {
    let _ = std::fs::remove_file(recover::start_path(spool, index));
    let _ = std::fs::remove_file(recover::index_path(spool, index));
    let _ = std::fs::remove_file(recover::poses_path(spool, index));
    let _ = std::fs::remove_file(geometry_path(spool, index));
}
