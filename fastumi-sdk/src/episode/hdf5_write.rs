//! The only place that writes HDF5: episodes are written with `rust-hdf5` (pure Rust), one
//! image chunk at a time, so the memory a write needs does not depend on the episode's
//! length (one frame, its compressed chunk, and the tables).
//!
//! Why this crate and not `hdf5-pure` (which still reads every file, see [`super::hdf5`]):
//! `hdf5-pure` lays a file out completely before it emits a byte, so a compressed N-D
//! dataset must be whole in memory when the file is written; its appends grow rank-1
//! datasets only, and its call that takes pre-compressed chunks is crate-private.
//! `rust-hdf5` writes a chunk as soon as it is given one (`H5Dataset::write_chunk`, which
//! runs the dataset's filter pipeline) and fixes up the chunk index when the file is
//! closed. The layout is the public one: `(N, H, W, 3)` u8, chunks `(1, H, W, 3)`, deflate
//! (h5py's "gzip") at the configured level, fixed shape.
//!
//! Frames come from a [`FrameSource`]: an in-memory [`ImageStack`] or a spooled episode on
//! disk (the recorder's writer thread), read one frame at a time in step order.

use std::path::Path;

use rust_hdf5 as h5;

use super::image::{convert_order, resize_bilinear};
use super::{
    AttrValue, ChannelOrder, Column, Episode, ImageStack, QposLayout, SCHEMA_VERSION, Table,
    WriteOptions, temp_path,
};
use crate::error::{Error, Result};
use crate::geometry::pose_to_array;

const QUATERNION_ORDER: &str = "xyzw";
const POSE_COLUMNS: &str = "x,y,z,qx,qy,qz,qw";

/// The frames of an episode, handed to the writer one at a time in step order.
///
/// # Implementing this trait
/// `read_frame(i, out)` is called once for each `i` in `0..len()`, ascending; it replaces
/// the contents of `out` with frame `i`: `height * width * 3` bytes in [`order`](Self::order).
/// An error (a truncated or corrupt source) ends the write; the partial file is removed.
pub trait FrameSource {
    /// Frame width (px).
    fn width(&self) -> u32;
    /// Frame height (px).
    fn height(&self) -> u32;
    /// Channel order of the frames as read.
    fn order(&self) -> ChannelOrder;
    /// Number of frames.
    fn len(&self) -> usize;
    /// True when there is no frame.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Puts frame `i` into `out` (see the trait docs).
    fn read_frame(&mut self, i: usize, out: &mut Vec<u8>) -> Result<()>;
}

/// An [`ImageStack`] in memory as a [`FrameSource`].
#[derive(Debug)]
pub struct StackFrames<'a>(pub &'a ImageStack);

impl FrameSource for StackFrames<'_> {
    fn width(&self) -> u32 {
        self.0.width
    }
    fn height(&self) -> u32 {
        self.0.height
    }
    fn order(&self) -> ChannelOrder {
        self.0.order
    }
    fn len(&self) -> usize {
        self.0.len()
    }
    fn read_frame(&mut self, i: usize, out: &mut Vec<u8>) -> Result<()> {
        let f = self.0.frame(i).ok_or_else(|| {
            Error::invalid_data("episode images", format!("frame {i} of {}", self.0.len()))
        })?;
        out.clear();
        out.extend_from_slice(f);
        Ok(())
    }
}

/// Writes `episode` to `path` (the file appears under its final name only when complete:
/// `<path>.tmp`, fsync unless `options.fsync` is off, rename, directory fsync).
pub fn write_episode(
    path: impl AsRef<Path>,
    episode: &Episode,
    options: &WriteOptions,
) -> Result<()> {
    episode.validate()?;
    write_episode_frames(path, episode, &mut StackFrames(&episode.images), options)
}

/// Same as [`write_episode`]; kept for callers that own their episode (the writer no longer
/// copies the images, so there is nothing to save by moving them).
pub fn write_episode_owned(
    path: impl AsRef<Path>,
    episode: Episode,
    options: &WriteOptions,
) -> Result<()> {
    write_episode(path, &episode, options)
}

/// Writes an episode whose frames come from `frames` (its own `images` are ignored: they
/// may be empty), one frame in memory at a time. The tables must have one row per frame.
pub fn write_episode_frames(
    path: impl AsRef<Path>,
    episode: &Episode,
    frames: &mut dyn FrameSource,
    options: &WriteOptions,
) -> Result<()> {
    let path = path.as_ref();
    let n = frames.len();
    if n == 0 {
        return Err(Error::invalid_data(
            format!("episode for {}", path.display()),
            "no step to write (HDF5 files of this layout need at least one frame)",
        ));
    }
    episode.validate_for_frames(frames.width(), frames.height(), n)?;
    let (w, h) = match options.resize {
        Some((0, _)) | Some((_, 0)) => {
            return Err(Error::config(
                "episode write options",
                format!("resize to {:?}", options.resize),
            ));
        }
        Some(size) => size,
        None => (frames.width(), frames.height()),
    };
    let tmp = temp_path(path);
    crate::atomic::write_with(path, &tmp, options.fsync, |tmp| {
        let file = h5::H5File::create(tmp).map_err(|e| h5err(tmp, "creating", e))?;
        let result = fill(&file, episode, frames, options, (w, h)).map_err(|e| match e {
            Failure::Ours(e) => e,
            Failure::H5(e) => h5err(tmp, "writing", e),
        });
        // Closing writes the chunk index and the superblock: its error matters too.
        let closed = file.close().map_err(|e| h5err(tmp, "closing", e));
        result.and(closed)
    })
}

/// An error of ours (a frame source, a conversion) or of the HDF5 crate.
enum Failure {
    Ours(Error),
    H5(h5::Hdf5Error),
}

impl From<h5::Hdf5Error> for Failure {
    fn from(e: h5::Hdf5Error) -> Self {
        Failure::H5(e)
    }
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        Failure::Ours(e)
    }
}

/// An I/O error of the HDF5 crate (a full disk) stays an I/O error naming the file.
fn h5err(path: &Path, op: &'static str, e: h5::Hdf5Error) -> Error {
    match e {
        h5::Hdf5Error::Io(io) => Error::io(op, path, io),
        other => Error::invalid_data(
            format!("HDF5 writer for {}", path.display()),
            other.to_string(),
        ),
    }
}

fn text_attr(ds: &h5::H5Dataset, name: &str, value: &str) -> std::result::Result<(), Failure> {
    ds.new_attr::<h5::VarLenUnicode>()
        .shape(())
        .create(name)?
        .write_string(value)?;
    Ok(())
}

fn f64_dataset(
    g: &h5::H5Group,
    name: &str,
    shape: &[usize],
    data: &[f64],
) -> std::result::Result<h5::H5Dataset, Failure> {
    let ds = g.new_dataset::<f64>().shape(shape).create(name)?;
    if !data.is_empty() {
        ds.write_raw(data)?;
    }
    Ok(ds)
}

fn u8_dataset(
    g: &h5::H5Group,
    name: &str,
    shape: &[usize],
    data: &[u8],
) -> std::result::Result<h5::H5Dataset, Failure> {
    let ds = g.new_dataset::<u8>().shape(shape).create(name)?;
    if !data.is_empty() {
        ds.write_raw(data)?;
    }
    Ok(ds)
}

fn i64_dataset(
    g: &h5::H5Group,
    name: &str,
    shape: &[usize],
    data: &[i64],
) -> std::result::Result<h5::H5Dataset, Failure> {
    let ds = g.new_dataset::<i64>().shape(shape).create(name)?;
    if !data.is_empty() {
        ds.write_raw(data)?;
    }
    Ok(ds)
}

fn table(g: &h5::H5Group, name: &str, t: &Table, units: bool) -> std::result::Result<(), Failure> {
    let ds = f64_dataset(g, name, &[t.rows(), t.columns], &t.data)?;
    text_attr(&ds, "layout", t.layout.name())?;
    if matches!(t.layout, QposLayout::Pose | QposLayout::PoseGripper) {
        text_attr(&ds, "columns", POSE_COLUMNS)?;
        text_attr(&ds, "quaternion_order", QUATERNION_ORDER)?;
        if units {
            text_attr(&ds, "units", "m")?;
        }
    }
    Ok(())
}

fn json<T: serde::Serialize>(what: &str, v: &T) -> Result<String> {
    serde_json::to_string(v)
        .map_err(|e| Error::invalid_data("episode metadata", format!("{what}: {e}")))
}

fn fill(
    file: &h5::H5File,
    ep: &Episode,
    frames: &mut dyn FrameSource,
    opts: &WriteOptions,
    (w, h): (u32, u32),
) -> std::result::Result<(), Failure> {
    let root = file.root_group();
    root.set_attr_numeric("sim", &u8::from(ep.meta.sim))?;
    for (k, v) in &ep.meta.attrs {
        if k == "sim" {
            continue;
        }
        match v {
            AttrValue::Int(i) => root.set_attr_numeric(k, i)?,
            AttrValue::Float(f) => root.set_attr_numeric(k, f)?,
            AttrValue::Text(s) => root.set_attr_string(k, s)?,
            AttrValue::Floats(v) => root.set_attr_array_numeric(k, v)?,
            AttrValue::Ints(v) => root.set_attr_array_numeric(k, v)?,
        }
    }

    let n = frames.len();
    let obs = root.create_group("observations")?;
    let imgs = obs.create_group("images")?;
    let (wu, hu) = (w as usize, h as usize);
    let mut builder = imgs
        .new_dataset::<u8>()
        .shape([n, hu, wu, 3])
        .chunk(&[1, hu, wu, 3]);
    if let Some(level) = opts.compression {
        builder = builder.deflate(level.min(9));
    }
    let images = builder.create("front")?;
    text_attr(&images, "channel_order", opts.order.name())?;
    let (sw, sh, sorder) = (frames.width(), frames.height(), frames.order());
    let mut frame = Vec::with_capacity(sw as usize * sh as usize * 3);
    for i in 0..n {
        frames.read_frame(i, &mut frame)?;
        if frame.len() != sw as usize * sh as usize * 3 {
            return Err(Failure::Ours(Error::invalid_data(
                "episode frame source",
                format!("frame {i}: {} bytes, expected {sw}x{sh}x3", frame.len()),
            )));
        }
        if (w, h) != (sw, sh) {
            frame = resize_bilinear(&frame, sw, sh, w, h);
        }
        convert_order(&mut frame, sorder, opts.order);
        images.write_chunk(i, &frame)?;
    }
    drop(frame);

    table(&obs, "qpos", &ep.qpos, true)?;
    if let Some(g) = &ep.gripper {
        // Next to qpos so a human browsing the file finds it; old readers ignore it.
        let ds = f64_dataset(&obs, "gripper_width_m", &[g.width_m.len()], &g.width_m)?;
        text_attr(&ds, "units", "m")?;
    }
    table(&root, "action", &ep.action, false)?;

    let m = &ep.meta;
    let ext = root.create_group("fastumi")?;
    ext.set_attr_numeric("schema_version", &SCHEMA_VERSION)?;
    ext.set_attr_string("writer", concat!("fastumi-sdk ", env!("CARGO_PKG_VERSION")))?;
    ext.set_attr_numeric("complete", &u8::from(m.complete))?;
    ext.set_attr_string(
        "incomplete_reason",
        m.incomplete_reason.as_deref().unwrap_or(""),
    )?;
    if let Some(i) = m.index {
        ext.set_attr_numeric("index", &(i as i64))?;
    }
    ext.set_attr_numeric("start_time_s", &m.start_time_s)?;
    ext.set_attr_string("channel_order", opts.order.name())?;
    ext.set_attr_string("quaternion_order", QUATERNION_ORDER)?;
    ext.set_attr_string("pose_columns", POSE_COLUMNS)?;
    if let Some(t) = &m.tracker {
        ext.set_attr_string("tracker_info", &json("tracker info", t)?)?;
    }
    if let Some(c) = &m.camera {
        ext.set_attr_string("camera_info", &json("camera info", c)?)?;
    }
    if let Some(s) = &m.sync {
        ext.set_attr_string("sync", &json("sync", s)?)?;
    }
    if let Some(q) = &m.quality {
        ext.set_attr_string("quality", &json("quality", q)?)?;
    }
    if let Some(t) = &m.truncated {
        ext.set_attr_numeric("truncated", &1u8)?;
        ext.set_attr_string("truncated_reason", t)?;
    }
    if !ep.step_time_s.is_empty() {
        let ds = f64_dataset(
            &ext,
            "step_time_s",
            &[ep.step_time_s.len()],
            &ep.step_time_s,
        )?;
        text_attr(&ds, "units", "s since episode start")?;
    }
    if !ep.frame_sequence.is_empty() {
        i64_dataset(
            &ext,
            "frame_sequence",
            &[ep.frame_sequence.len()],
            &ep.frame_sequence,
        )?;
    }
    if !ep.pose_filled.is_empty() {
        u8_dataset(
            &ext,
            "pose_filled",
            &[ep.pose_filled.len()],
            &ep.pose_filled,
        )?;
    }
    if let Some(g) = &ep.gripper {
        let gg = ext.create_group("gripper")?;
        gg.set_attr_string("source", &g.source)?;
        f64_dataset(&gg, "width_m", &[g.width_m.len()], &g.width_m)?;
        let ds = u8_dataset(&gg, "detection", &[g.detection.len()], &g.detection)?;
        text_attr(&ds, "bits", "bit0 left marker seen, bit1 right marker seen")?;
    }
    if let Some(t) = &ep.tracker
        && !t.is_empty()
    {
        let tg = ext.create_group("tracker")?;
        f64_dataset(&tg, "time_s", &[t.len()], &t.time_s)?;
        let poses: Vec<f64> = t.poses.iter().flat_map(pose_to_array).collect();
        let ds = f64_dataset(&tg, "pose", &[t.len(), 7], &poses)?;
        text_attr(&ds, "columns", POSE_COLUMNS)?;
        let ds = u8_dataset(&tg, "confidence", &[t.len()], &t.confidence)?;
        text_attr(&ds, "levels", "0 failed, 1 low, 2 medium, 3 high")?;
    }
    if !ep.extra.is_empty() {
        let xg = ext.create_group("extra")?;
        for (name, col) in &ep.extra {
            match col {
                Column::F64 { shape, data } => f64_dataset(&xg, name, shape, data)?,
                Column::U8 { shape, data } => u8_dataset(&xg, name, shape, data)?,
                Column::I64 { shape, data } => i64_dataset(&xg, name, shape, data)?,
            };
        }
    }
    Ok(())
}
