//! FastUMI episode files: the in-memory [`Episode`] and its HDF5 reader and writer.
//!
//! One HDF5 file per episode, in the layout of the public FastUMI dataset (so h5py and the
//! ACT loaders open it unchanged), plus a `fastumi/` group that old readers ignore and that
//! keeps what the public files lose: every step's time, the full-rate tracker stream, the
//! gripper width, the sync settings and statistics, the quality report and a schema version.
//! The layout is documented in `docs/episode-format.md`; this module is its only
//! implementation.
//!
//! - Write: [`write_episode`] (borrows, copies the images once) or [`write_episode_owned`]
//!   (moves the image buffer into the file builder, no copy). Both write `<name>.tmp`,
//!   fsync it and rename it, so a file with the final name is always complete.
//! - Read everything: [`read_episode`]. Read lazily, one frame at a time:
//!   [`EpisodeReader`]. Both open this project's files and public-layout files written by
//!   h5py (gzip, chunked, numpy bool `sim`), and say what is missing or mis-shaped.
//!
//! ```no_run
//! use fastumi_sdk::episode::{Episode, EpisodeReader, WriteOptions, write_episode};
//! # fn main() -> fastumi_sdk::Result<()> {
//! let reader = EpisodeReader::open("episode_0.hdf5")?;
//! let frame = reader.frame(10)?; // H * W * 3 bytes, in reader.images().order
//! let mut ep: Episode = reader.read_all()?;
//! ep.set_gripper(vec![0.05; ep.len()], vec![3; ep.len()])?;
//! write_episode("episode_0_with_width.hdf5", &ep, &WriteOptions::default())?;
//! # Ok(()) }
//! ```

mod carry;
mod hdf5;
mod hdf5_write;
mod image;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

pub use self::carry::{verbatim_blocker, write_with_source_images};
pub use self::hdf5::{DatasetInfo, EpisodeReader, ImageInfo, read_episode};
pub use self::hdf5_write::{
    FrameSource, StackFrames, write_episode, write_episode_frames, write_episode_owned,
};
pub use self::image::{convert_order, resize_bilinear};
pub use crate::atomic::temp_path;

use crate::device::DeviceInfo;
use crate::error::{Error, Result};
use crate::geometry::{Pose, pose_from_array, pose_to_array};

/// The version of the `fastumi/` extension this build writes. Readers accept files without
/// the extension (public layout) and any version up to this one.
pub const SCHEMA_VERSION: i64 = 1;

/// Order of the three colour channels of each pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ChannelOrder {
    /// Blue, green, red: OpenCV's order and the public FastUMI files'. The default.
    #[default]
    Bgr,
    /// Red, green, blue.
    Rgb,
}

impl ChannelOrder {
    /// The attribute value stored on disk (`bgr` or `rgb`).
    pub fn name(self) -> &'static str {
        match self {
            ChannelOrder::Bgr => "bgr",
            ChannelOrder::Rgb => "rgb",
        }
    }

    /// Parses the attribute value.
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "bgr" | "bgr8" => Ok(ChannelOrder::Bgr),
            "rgb" | "rgb8" => Ok(ChannelOrder::Rgb),
            other => Err(Error::invalid_data(
                "episode channel_order attribute",
                format!("{other:?} (expected \"bgr\" or \"rgb\")"),
            )),
        }
    }
}

/// The images of an episode: `len` frames of `height x width x 3` bytes, contiguous, the
/// on-disk `(N, H, W, 3)` array.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ImageStack {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Channel order of every pixel.
    pub order: ChannelOrder,
    /// `len * height * width * 3` bytes, frame after frame, row-major.
    pub data: Vec<u8>,
}

impl ImageStack {
    /// An empty stack of frames of the given size.
    pub fn new(width: u32, height: u32, order: ChannelOrder) -> Self {
        ImageStack {
            width,
            height,
            order,
            data: Vec::new(),
        }
    }

    /// Bytes per frame.
    pub fn frame_bytes(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    /// Number of frames (0 for a stack with a zero frame size).
    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.frame_bytes()).unwrap_or(0)
    }

    /// True when there is no frame.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Frame `i`, or `None` past the end.
    pub fn frame(&self, i: usize) -> Option<&[u8]> {
        let n = self.frame_bytes();
        let start = i.checked_mul(n)?;
        self.data.get(start..start.checked_add(n)?)
    }

    /// Appends one frame, which must have exactly [`frame_bytes`](Self::frame_bytes) bytes.
    pub fn push(&mut self, frame: &[u8]) -> Result<()> {
        if frame.len() != self.frame_bytes() || self.frame_bytes() == 0 {
            return Err(Error::invalid_data(
                "episode image",
                format!(
                    "frame of {} bytes, expected {}x{}x3 = {}",
                    frame.len(),
                    self.width,
                    self.height,
                    self.frame_bytes()
                ),
            ));
        }
        self.data.extend_from_slice(frame);
        Ok(())
    }
}

/// What the columns of `observations/qpos` and `action` mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum QposLayout {
    /// 7 columns `[x, y, z, qx, qy, qz, qw]`: the raw tracker (or TCP) pose. Raw files.
    #[default]
    Pose,
    /// 8 columns: the pose, then the normalized gripper opening in `[0, 1]`.
    PoseGripper,
    /// `n + 1` columns: `n` joint angles (rad), then the normalized gripper opening.
    JointsGripper,
    /// Anything else; the reader keeps the numbers without interpreting them.
    Other,
}

impl QposLayout {
    /// The attribute value stored on disk.
    pub fn name(self) -> &'static str {
        match self {
            QposLayout::Pose => "pose_xyz_qxyzw",
            QposLayout::PoseGripper => "pose_xyz_qxyzw_gripper",
            QposLayout::JointsGripper => "joints_gripper",
            QposLayout::Other => "other",
        }
    }

    /// Parses the attribute value; unknown names are `Other`.
    pub fn parse(s: &str) -> Self {
        match s {
            "pose_xyz_qxyzw" => QposLayout::Pose,
            "pose_xyz_qxyzw_gripper" => QposLayout::PoseGripper,
            "joints_gripper" => QposLayout::JointsGripper,
            _ => QposLayout::Other,
        }
    }

    /// What a file without the attribute most likely holds, from its column count: 7 is
    /// a pose (raw files), 8 pose + gripper (converted TCP files).
    pub fn guess(columns: usize) -> Self {
        match columns {
            7 => QposLayout::Pose,
            8 => QposLayout::PoseGripper,
            _ => QposLayout::Other,
        }
    }
}

/// A row-major `(rows, columns)` table of f64: `observations/qpos`, `action`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    /// Number of columns.
    pub columns: usize,
    /// What the columns mean.
    pub layout: QposLayout,
    /// `rows * columns` values.
    pub data: Vec<f64>,
}

impl Table {
    /// A table from row-major data; fails when `data` is not a whole number of rows.
    pub fn new(columns: usize, layout: QposLayout, data: Vec<f64>) -> Result<Self> {
        if columns == 0 || data.len() % columns != 0 {
            return Err(Error::invalid_data(
                "episode table",
                format!("{} values do not make rows of {columns}", data.len()),
            ));
        }
        Ok(Table {
            columns,
            layout,
            data,
        })
    }

    /// A 7-column pose table.
    pub fn from_poses(poses: &[Pose]) -> Self {
        Table {
            columns: 7,
            layout: QposLayout::Pose,
            data: poses.iter().flat_map(pose_to_array).collect(),
        }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.data.len().checked_div(self.columns).unwrap_or(0)
    }

    /// Row `i`, or `None` past the end.
    pub fn row(&self, i: usize) -> Option<&[f64]> {
        let start = i.checked_mul(self.columns)?;
        self.data.get(start..start.checked_add(self.columns)?)
    }

    /// The rows as poses, for pose layouts (columns 0..7 are `[x, y, z, qx, qy, qz, qw]`);
    /// fails on another layout, a non-finite value or a non-unit quaternion, naming the row.
    pub fn poses(&self) -> Result<Vec<Pose>> {
        if !matches!(self.layout, QposLayout::Pose | QposLayout::PoseGripper) || self.columns < 7 {
            return Err(Error::invalid_data(
                "episode qpos",
                format!(
                    "layout {} with {} columns holds no poses",
                    self.layout.name(),
                    self.columns
                ),
            ));
        }
        (0..self.rows())
            .map(|i| {
                let row = self.row(i).unwrap_or(&[]);
                let mut a = [0.0; 7];
                for (dst, src) in a.iter_mut().zip(row) {
                    *dst = *src;
                }
                pose_from_array(&a)
                    .map_err(|e| Error::invalid_data("episode qpos", format!("row {i}: {e}")))
            })
            .collect()
    }

    /// Column `c` as a vector, or `None` if there is no such column.
    pub fn column(&self, c: usize) -> Option<Vec<f64>> {
        (c < self.columns).then(|| {
            self.data
                .chunks_exact(self.columns)
                .filter_map(|r| r.get(c).copied())
                .collect()
        })
    }
}

/// The gripper opening per step, measured from the fingertip markers (issue 5) or another
/// source.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GripperTrack {
    /// Opening (m) per step; interpolated where no marker was seen.
    pub width_m: Vec<f64>,
    /// Per step: bit 0 = left marker seen, bit 1 = right marker seen (0 = filled in).
    pub detection: Vec<u8>,
    /// How the width was obtained, e.g. `aruco_dict_4x4_50`.
    pub source: String,
}

/// The tracker's full-rate stream during the episode (what sub-sampling throws away).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrackerStream {
    /// Host time of each sample, seconds since the episode's start.
    pub time_s: Vec<f64>,
    /// Each pose.
    pub poses: Vec<Pose>,
    /// Each confidence level (0 Failed .. 3 High).
    pub confidence: Vec<u8>,
}

impl TrackerStream {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }
    /// True when there is no sample.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }
}

/// An extra per-episode array stored as `fastumi/extra/<name>` (row-major), for data this
/// schema has no field for yet.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// f64 values with their shape.
    F64 {
        /// Dimensions (product = `data.len()`).
        shape: Vec<usize>,
        /// Values.
        data: Vec<f64>,
    },
    /// u8 values (flags) with their shape.
    U8 {
        /// Dimensions (product = `data.len()`).
        shape: Vec<usize>,
        /// Values.
        data: Vec<u8>,
    },
    /// i64 values with their shape.
    I64 {
        /// Dimensions (product = `data.len()`).
        shape: Vec<usize>,
        /// Values.
        data: Vec<i64>,
    },
}

/// An attribute value of this schema (a subset of what HDF5 holds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AttrValue {
    /// Integer (h5py bools and enums read as 0/1).
    Int(i64),
    /// Float.
    Float(f64),
    /// Text.
    Text(String),
    /// Float array.
    Floats(Vec<f64>),
    /// Integer array.
    Ints(Vec<i64>),
}

/// Where an episode came from and how it was recorded.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeMeta {
    /// Root attribute `sim`: true for simulated data. Written as a u8 (h5py sees
    /// `np.uint8`, so `not bool(f.attrs["sim"])` holds for real data).
    pub sim: bool,
    /// Schema version of the `fastumi/` group; 0 for a public-layout file without it.
    pub schema_version: i64,
    /// False when recording was cut short; `incomplete_reason` says why.
    pub complete: bool,
    /// Why the episode is incomplete (tracker stopped, camera stalled, disk full, Ctrl-C).
    pub incomplete_reason: Option<String>,
    /// Episode index in its session.
    pub index: Option<u64>,
    /// Rig-clock time of the episode's start (s).
    pub start_time_s: f64,
    /// The tracker that recorded it.
    pub tracker: Option<DeviceInfo>,
    /// The camera that recorded it.
    pub camera: Option<DeviceInfo>,
    /// Sync settings and statistics (JSON object), see `collect::SyncStats`.
    pub sync: Option<serde_json::Value>,
    /// Quality report (JSON object), see `quality::QualityReport`.
    pub quality: Option<serde_json::Value>,
    /// Other root attributes found in or destined for the file.
    pub attrs: BTreeMap<String, AttrValue>,
    /// Set when the episode was recovered from the spool of a recording cut off (the
    /// process died): why, and up to where (`fastumi/` attributes `truncated = 1` and
    /// `truncated_reason`). Such an episode is also `complete = false`.
    #[serde(default)]
    pub truncated: Option<String>,
}

/// One episode in memory.
///
/// Invariant checked by [`Episode::validate`] (and so by the writer): `images`, `qpos`,
/// `action` and every per-step field have the same number of steps.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Episode {
    /// Provenance and status.
    pub meta: EpisodeMeta,
    /// `observations/images/front`.
    pub images: ImageStack,
    /// `observations/qpos`.
    pub qpos: Table,
    /// `action` (a copy of qpos in raw files).
    pub action: Table,
    /// Time of each step, seconds since the episode's start (`fastumi/step_time_s`);
    /// empty in public-layout files.
    pub step_time_s: Vec<f64>,
    /// Camera sequence number of each retained frame (`fastumi/frame_sequence`).
    pub frame_sequence: Vec<i64>,
    /// Per step: 1 where the pose was re-filled by interpolation because the tracker's
    /// confidence was too low (`fastumi/pose_filled`).
    pub pose_filled: Vec<u8>,
    /// The gripper opening, once known (`fastumi/gripper/...`).
    pub gripper: Option<GripperTrack>,
    /// The full-rate tracker stream (`fastumi/tracker/...`).
    pub tracker: Option<TrackerStream>,
    /// Extra arrays (`fastumi/extra/<name>`).
    pub extra: BTreeMap<String, Column>,
}

impl Episode {
    /// A raw episode: images, poses (stored as both qpos and action) and step times.
    pub fn from_poses(images: ImageStack, poses: &[Pose], step_time_s: Vec<f64>) -> Self {
        let qpos = Table::from_poses(poses);
        Episode {
            meta: EpisodeMeta {
                schema_version: SCHEMA_VERSION,
                complete: true,
                ..Default::default()
            },
            images,
            action: qpos.clone(),
            qpos,
            step_time_s,
            ..Default::default()
        }
    }

    /// Number of steps (rows of qpos).
    pub fn len(&self) -> usize {
        self.qpos.rows()
    }

    /// True when there is no step.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The qpos rows as poses (pose layouts only).
    pub fn poses(&self) -> Result<Vec<Pose>> {
        self.qpos.poses()
    }

    /// Duration from the first to the last step (s), from the step times when present.
    pub fn duration_s(&self) -> Option<f64> {
        match (self.step_time_s.first(), self.step_time_s.last()) {
            (Some(a), Some(b)) => Some(b - a),
            _ => None,
        }
    }

    /// Stores a gripper track (`width_m` and detection flags, one per step).
    pub fn set_gripper(&mut self, width_m: Vec<f64>, detection: Vec<u8>) -> Result<()> {
        let n = self.len();
        if width_m.len() != n || detection.len() != n {
            return Err(Error::invalid_data(
                "episode gripper track",
                format!(
                    "{} widths and {} flags for {n} steps",
                    width_m.len(),
                    detection.len()
                ),
            ));
        }
        self.gripper = Some(GripperTrack {
            width_m,
            detection,
            source: self.gripper.take().map(|g| g.source).unwrap_or_default(),
        });
        Ok(())
    }

    /// Checks that every per-step field has one entry per step and that poses are finite
    /// unit quaternions; the message names the field and the row.
    pub fn validate(&self) -> Result<()> {
        if self.images.frame_bytes() != 0 && self.images.data.len() % self.images.frame_bytes() != 0
        {
            return Err(Error::invalid_data(
                "episode",
                format!(
                    "image buffer of {} bytes is not a whole number of {}x{}x3 frames",
                    self.images.data.len(),
                    self.images.width,
                    self.images.height
                ),
            ));
        }
        self.validate_for_frames(self.images.width, self.images.height, self.images.len())
    }

    /// [`validate`](Self::validate) for an episode whose `frames` frames of
    /// `width x height` are elsewhere (a spool on disk): every table must have one row per
    /// frame.
    pub fn validate_for_frames(&self, width: u32, height: u32, frames: usize) -> Result<()> {
        let n = self.len();
        let bad = |what: &str, got: usize| {
            Err(Error::invalid_data(
                "episode",
                format!("{what} has {got} entries for {n} steps (qpos rows)"),
            ))
        };
        if width == 0 || height == 0 {
            return Err(Error::invalid_data(
                "episode",
                format!("image size {width}x{height} is empty"),
            ));
        }
        if frames != n {
            return bad("observations/images/front", frames);
        }
        if self.action.rows() != n {
            return bad("action", self.action.rows());
        }
        for (what, len) in [
            ("step_time_s", self.step_time_s.len()),
            ("frame_sequence", self.frame_sequence.len()),
            ("pose_filled", self.pose_filled.len()),
        ] {
            if len != 0 && len != n {
                return bad(what, len);
            }
        }
        if let Some(g) = &self.gripper {
            if g.width_m.len() != n {
                return bad("gripper width_m", g.width_m.len());
            }
            if g.detection.len() != n {
                return bad("gripper detection", g.detection.len());
            }
        }
        if let Some(t) = &self.tracker
            && (t.poses.len() != t.time_s.len() || t.confidence.len() != t.time_s.len())
        {
            return Err(Error::invalid_data(
                "episode tracker stream",
                format!(
                    "{} times, {} poses, {} confidences",
                    t.time_s.len(),
                    t.poses.len(),
                    t.confidence.len()
                ),
            ));
        }
        for (name, table) in [("observations/qpos", &self.qpos), ("action", &self.action)] {
            if let Some(i) = table.data.iter().position(|v| !v.is_finite()) {
                return Err(Error::invalid_data(
                    name,
                    format!(
                        "row {}, column {} is {}",
                        i / table.columns.max(1),
                        i % table.columns.max(1),
                        table.data.get(i).copied().unwrap_or(f64::NAN)
                    ),
                ));
            }
            if matches!(table.layout, QposLayout::Pose | QposLayout::PoseGripper) {
                table
                    .poses()
                    .map_err(|e| Error::invalid_data(name, e.to_string()))?;
            }
        }
        for (name, col) in &self.extra {
            let (shape, len) = match col {
                Column::F64 { shape, data } => (shape, data.len()),
                Column::U8 { shape, data } => (shape, data.len()),
                Column::I64 { shape, data } => (shape, data.len()),
            };
            if shape.iter().product::<usize>() != len {
                return Err(Error::invalid_data(
                    "episode extra column",
                    format!("{name}: shape {shape:?} does not hold {len} values"),
                ));
            }
        }
        Ok(())
    }
}

/// How an episode is written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WriteOptions {
    /// Deflate ("gzip" in h5py) level 0..=9 for the images, `None` for no compression.
    /// The public files use 4. Level 1 is about 2.5x faster than 4 for 15% larger files.
    pub compression: Option<u32>,
    /// Channel order written to disk; frames are converted if the episode holds the other.
    pub order: ChannelOrder,
    /// Resize every frame to `(width, height)` (bilinear) before writing.
    pub resize: Option<(u32, u32)>,
    /// Whether to fsync the file and its directory before the rename (durability).
    pub fsync: bool,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions {
            compression: Some(4),
            order: ChannelOrder::Bgr,
            resize: None,
            fsync: true,
        }
    }
}

#[cfg(test)]
mod tests;
