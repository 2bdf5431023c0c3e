//! The only place that reads HDF5 (`hdf5-pure`, pure Rust; writing is in
//! [`super::hdf5_write`], with `rust-hdf5`, which can write an N-D dataset chunk by chunk).
//! Everything above it sees [`Episode`] and [`EpisodeReader`].
//!
//! h5py's numpy bools read back as i8 0/1; this project writes `sim` as a u8
//! (h5py: `np.uint8(0)`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hdf5_pure as h5;

use super::{
    AttrValue, ChannelOrder, Column, Episode, EpisodeMeta, GripperTrack, ImageStack, QposLayout,
    SCHEMA_VERSION, Table, TrackerStream,
};
use crate::device::DeviceInfo;
use crate::error::{Error, Result};
use crate::geometry::{Pose, pose_from_array};

const IMAGES: &str = "observations/images/front";
const QPOS: &str = "observations/qpos";
const ACTION: &str = "action";
const EXT: &str = "fastumi";
const QUATERNION_ORDER: &str = "xyzw";

/// Reads a whole episode, images included.
pub fn read_episode(path: impl AsRef<Path>) -> Result<Episode> {
    EpisodeReader::open(path)?.read_all()
}

/// Width, height, order and count of the images in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageInfo {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Channel order (`bgr` when the file does not say: the public files' order).
    pub order: ChannelOrder,
    /// Number of frames.
    pub frames: usize,
}

/// One dataset of a file, for `fastumi inspect`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DatasetInfo {
    /// Path inside the file.
    pub path: String,
    /// Shape.
    pub shape: Vec<u64>,
    /// Element type (`u8`, `f64`, ...).
    pub dtype: String,
    /// Chunk shape, when chunked.
    pub chunks: Option<Vec<u64>>,
    /// HDF5 filter ids (1 = deflate/gzip, 2 = shuffle).
    pub filters: Vec<u16>,
    /// Attributes, as text.
    pub attrs: BTreeMap<String, String>,
}

/// A lazily read episode file: metadata and tables at open, frames one at a time.
#[derive(Debug)]
pub struct EpisodeReader {
    path: PathBuf,
    file: h5::File,
    images: h5::Dataset,
    info: ImageInfo,
    meta: EpisodeMeta,
}

fn h5err(path: &Path, what: &str, e: impl std::fmt::Display) -> Error {
    Error::invalid_data(format!("{} ({what})", path.display()), e.to_string())
}

fn attr_to_text(v: &h5::AttrValue) -> Option<String> {
    match v {
        h5::AttrValue::String(s)
        | h5::AttrValue::AsciiString(s)
        | h5::AttrValue::VarLenString(s)
        | h5::AttrValue::VarLenAsciiString(s) => Some(s.clone()),
        h5::AttrValue::StringSized { value, .. }
        | h5::AttrValue::AsciiStringSized { value, .. } => Some(value.clone()),
        _ => None,
    }
}

fn attr_to_int(v: &h5::AttrValue) -> Option<i64> {
    Some(match v {
        h5::AttrValue::I8(x) => *x as i64,
        h5::AttrValue::I16(x) => *x as i64,
        h5::AttrValue::I32(x) => *x as i64,
        h5::AttrValue::I64(x) => *x,
        h5::AttrValue::U8(x) => *x as i64,
        h5::AttrValue::U16(x) => *x as i64,
        h5::AttrValue::U32(x) => *x as i64,
        h5::AttrValue::U64(x) => i64::try_from(*x).ok()?,
        _ => return None,
    })
}

fn from_h5_attr(v: &h5::AttrValue) -> Option<AttrValue> {
    if let Some(i) = attr_to_int(v) {
        return Some(AttrValue::Int(i));
    }
    if let Some(s) = attr_to_text(v) {
        return Some(AttrValue::Text(s));
    }
    Some(match v {
        h5::AttrValue::F32(x) => AttrValue::Float(*x as f64),
        h5::AttrValue::F64(x) => AttrValue::Float(*x),
        h5::AttrValue::F64Array(x) => AttrValue::Floats(x.clone()),
        h5::AttrValue::F32Array(x) => AttrValue::Floats(x.iter().map(|&f| f as f64).collect()),
        h5::AttrValue::I64Array(x) => AttrValue::Ints(x.clone()),
        h5::AttrValue::I32Array(x) => AttrValue::Ints(x.iter().map(|&f| f as i64).collect()),
        _ => return None,
    })
}

fn attr_display(v: &h5::AttrValue) -> String {
    match from_h5_attr(v) {
        Some(AttrValue::Int(i)) => i.to_string(),
        Some(AttrValue::Float(f)) => f.to_string(),
        Some(AttrValue::Text(s)) => s,
        Some(AttrValue::Floats(v)) => format!("{v:?}"),
        Some(AttrValue::Ints(v)) => format!("{v:?}"),
        None => format!("{v:?}"),
    }
}

fn dtype_name(d: &h5::DType) -> String {
    d.to_string()
}

impl EpisodeReader {
    /// Opens a file without reading its images; checks the public layout (root `sim`,
    /// `observations/images/front` u8 (N,H,W,3), `observations/qpos` (N,C), `action` (N,C))
    /// and names what is missing or mis-shaped.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        if !path.is_file() {
            return Err(Error::io(
                "opening",
                &path,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such episode file"),
            ));
        }
        let file = h5::File::open_streaming(&path)
            .map_err(|e| h5err(&path, "not a readable HDF5 file", e))?;
        // A streaming open reads lazily, so a truncated file is caught here rather than by
        // reading past its end later.
        let on_disk = std::fs::metadata(&path)
            .map_err(|e| Error::io("reading", &path, e))?
            .len();
        let declared = file.superblock().eof_address;
        if on_disk < declared {
            return Err(h5err(
                &path,
                "truncated file",
                format!("the superblock declares {declared} bytes, the file has {on_disk}"),
            ));
        }
        let images = file
            .dataset(IMAGES)
            .map_err(|e| h5err(&path, &format!("missing dataset {IMAGES}"), e))?;
        let shape = images.shape().map_err(|e| h5err(&path, IMAGES, e))?;
        let dtype = images.dtype().map_err(|e| h5err(&path, IMAGES, e))?;
        if dtype != h5::DType::U8 {
            return Err(h5err(&path, IMAGES, format!("dtype {dtype}, expected u8")));
        }
        let [n, h, w, c] = shape[..] else {
            return Err(h5err(
                &path,
                IMAGES,
                format!("shape {shape:?}, expected (N, H, W, 3)"),
            ));
        };
        if c != 3 || h == 0 || w == 0 || h > u32::MAX as u64 || w > u32::MAX as u64 {
            return Err(h5err(
                &path,
                IMAGES,
                format!("shape {shape:?}, expected (N, H, W, 3)"),
            ));
        }
        let root_attrs = file
            .root()
            .attrs()
            .map_err(|e| h5err(&path, "root attributes", e))?;
        let img_attrs = images.attrs().unwrap_or_default();
        let ext_attrs = file
            .group(EXT)
            .ok()
            .and_then(|g| g.attrs().ok())
            .unwrap_or_default();
        let order = match img_attrs
            .get("channel_order")
            .or_else(|| ext_attrs.get("channel_order"))
            .and_then(attr_to_text)
        {
            Some(s) => ChannelOrder::parse(&s).map_err(|e| h5err(&path, IMAGES, e))?,
            None => ChannelOrder::Bgr,
        };
        let Some(sim) = root_attrs.get("sim") else {
            return Err(h5err(&path, "root attribute", "missing attribute `sim`"));
        };
        let sim = attr_to_int(sim).ok_or_else(|| {
            h5err(
                &path,
                "root attribute sim",
                format!("{sim:?} is not a bool/integer"),
            )
        })? != 0;
        let mut meta = EpisodeMeta {
            sim,
            complete: true,
            ..Default::default()
        };
        for (k, v) in &root_attrs {
            if k != "sim"
                && let Some(a) = from_h5_attr(v)
            {
                meta.attrs.insert(k.clone(), a);
            }
        }
        if !ext_attrs.is_empty() {
            let int = |k: &str| ext_attrs.get(k).and_then(attr_to_int);
            let txt = |k: &str| ext_attrs.get(k).and_then(attr_to_text);
            meta.schema_version = int("schema_version").unwrap_or(0);
            if meta.schema_version > SCHEMA_VERSION {
                return Err(h5err(
                    &path,
                    "fastumi/ schema_version",
                    format!(
                        "version {} is newer than this reader's {SCHEMA_VERSION}",
                        meta.schema_version
                    ),
                ));
            }
            if let Some(q) = txt("quaternion_order")
                && q != QUATERNION_ORDER
            {
                return Err(h5err(
                    &path,
                    "fastumi/ quaternion_order",
                    format!("{q:?}, only \"xyzw\" is defined"),
                ));
            }
            meta.complete = int("complete").is_none_or(|c| c != 0);
            meta.incomplete_reason = txt("incomplete_reason").filter(|s| !s.is_empty());
            if int("truncated").is_some_and(|t| t != 0) {
                meta.truncated = Some(txt("truncated_reason").unwrap_or_default());
            }
            meta.index = int("index").and_then(|i| u64::try_from(i).ok());
            meta.start_time_s = ext_attrs
                .get("start_time_s")
                .and_then(|v| match v {
                    h5::AttrValue::F64(f) => Some(*f),
                    _ => None,
                })
                .unwrap_or(0.0);
            let json = |k: &str| -> Result<Option<serde_json::Value>> {
                txt(k)
                    .map(|s| {
                        serde_json::from_str(&s)
                            .map_err(|e| h5err(&path, &format!("fastumi/ attribute {k}"), e))
                    })
                    .transpose()
            };
            let device = |k: &str| -> Result<Option<DeviceInfo>> {
                json(k)?
                    .map(|v| {
                        serde_json::from_value(v)
                            .map_err(|e| h5err(&path, &format!("fastumi/ attribute {k}"), e))
                    })
                    .transpose()
            };
            meta.tracker = device("tracker_info")?;
            meta.camera = device("camera_info")?;
            meta.sync = json("sync")?;
            meta.quality = json("quality")?;
        }
        let info = ImageInfo {
            width: w as u32,
            height: h as u32,
            order,
            frames: usize::try_from(n).map_err(|e| h5err(&path, IMAGES, e))?,
        };
        Ok(EpisodeReader {
            path,
            file,
            images,
            info,
            meta,
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of frames (steps).
    pub fn len(&self) -> usize {
        self.info.frames
    }

    /// True when the file holds no frame.
    pub fn is_empty(&self) -> bool {
        self.info.frames == 0
    }

    /// Image size, order and count.
    pub fn images(&self) -> ImageInfo {
        self.info
    }

    /// Root attributes and the `fastumi/` metadata (defaults for public-layout files).
    pub fn meta(&self) -> &EpisodeMeta {
        &self.meta
    }

    /// Frame `i`: `H * W * 3` bytes in [`ImageInfo::order`]. Decodes only that frame's chunk.
    pub fn frame(&self, i: usize) -> Result<Vec<u8>> {
        if i >= self.info.frames {
            return Err(Error::invalid_data(
                format!("{} ({IMAGES})", self.path.display()),
                format!("frame {i} requested, the file has {}", self.info.frames),
            ));
        }
        let bytes = self
            .images
            .read_u8_rows(i as u64, 1)
            .map_err(|e| h5err(&self.path, &format!("{IMAGES} frame {i}"), e))?;
        let want = self.info.width as usize * self.info.height as usize * 3;
        if bytes.len() != want {
            return Err(h5err(
                &self.path,
                &format!("{IMAGES} frame {i}"),
                format!("{} bytes, expected {want}", bytes.len()),
            ));
        }
        Ok(bytes)
    }

    fn table(&self, name: &str, rows_expected: Option<usize>) -> Result<Table> {
        let ds = self
            .file
            .dataset(name)
            .map_err(|e| h5err(&self.path, &format!("missing dataset {name}"), e))?;
        let shape = ds.shape().map_err(|e| h5err(&self.path, name, e))?;
        let [rows, cols] = shape[..] else {
            return Err(h5err(
                &self.path,
                name,
                format!("shape {shape:?}, expected (N, C)"),
            ));
        };
        if let Some(n) = rows_expected
            && rows as usize != n
        {
            return Err(h5err(
                &self.path,
                name,
                format!("{rows} rows for {n} frames"),
            ));
        }
        let dtype = ds.dtype().map_err(|e| h5err(&self.path, name, e))?;
        if !matches!(dtype, h5::DType::F64 | h5::DType::F32) {
            return Err(h5err(
                &self.path,
                name,
                format!("dtype {dtype}, expected f64"),
            ));
        }
        let data = ds.read_f64().map_err(|e| h5err(&self.path, name, e))?;
        let layout = ds
            .attrs()
            .ok()
            .and_then(|a| a.get("layout").and_then(attr_to_text))
            .map(|s| QposLayout::parse(&s))
            .unwrap_or_else(|| QposLayout::guess(cols as usize));
        Table::new(cols as usize, layout, data).map_err(|e| h5err(&self.path, name, e))
    }

    /// `observations/qpos`, checked to have one row per frame.
    pub fn qpos(&self) -> Result<Table> {
        self.table(QPOS, Some(self.len()))
    }

    /// `action`, checked to have one row per frame.
    pub fn action(&self) -> Result<Table> {
        self.table(ACTION, Some(self.len()))
    }

    fn f64s(&self, name: &str) -> Result<Option<Vec<f64>>> {
        match self.file.dataset(name) {
            Ok(ds) => ds
                .read_f64()
                .map(Some)
                .map_err(|e| h5err(&self.path, name, e)),
            Err(_) => Ok(None),
        }
    }
    fn u8s(&self, name: &str) -> Result<Option<Vec<u8>>> {
        match self.file.dataset(name) {
            Ok(ds) => ds
                .read_u8()
                .map(Some)
                .map_err(|e| h5err(&self.path, name, e)),
            Err(_) => Ok(None),
        }
    }
    fn i64s(&self, name: &str) -> Result<Option<Vec<i64>>> {
        match self.file.dataset(name) {
            Ok(ds) => ds
                .read_i64()
                .map(Some)
                .map_err(|e| h5err(&self.path, name, e)),
            Err(_) => Ok(None),
        }
    }

    /// Everything but the pixels: `images` has the size and order and an empty buffer.
    /// What quality checks and conversions that do not look at images need.
    pub fn read_without_images(&self) -> Result<Episode> {
        let qpos = self.qpos()?;
        let action = self.action()?;
        let n = self.len();
        let per_step = |name: &str, len: usize| -> Result<()> {
            if len != n {
                return Err(h5err(
                    &self.path,
                    name,
                    format!("{len} entries for {n} frames"),
                ));
            }
            Ok(())
        };
        let step_time_s = self.f64s("fastumi/step_time_s")?.unwrap_or_default();
        if !step_time_s.is_empty() {
            per_step("fastumi/step_time_s", step_time_s.len())?;
        }
        let frame_sequence = self.i64s("fastumi/frame_sequence")?.unwrap_or_default();
        if !frame_sequence.is_empty() {
            per_step("fastumi/frame_sequence", frame_sequence.len())?;
        }
        let pose_filled = self.u8s("fastumi/pose_filled")?.unwrap_or_default();
        if !pose_filled.is_empty() {
            per_step("fastumi/pose_filled", pose_filled.len())?;
        }
        let gripper = match self.f64s("fastumi/gripper/width_m")? {
            Some(width_m) => {
                per_step("fastumi/gripper/width_m", width_m.len())?;
                let detection = self
                    .u8s("fastumi/gripper/detection")?
                    .unwrap_or_else(|| vec![0; n]);
                per_step("fastumi/gripper/detection", detection.len())?;
                let source = self
                    .file
                    .group("fastumi/gripper")
                    .ok()
                    .and_then(|g| g.attrs().ok())
                    .and_then(|a| a.get("source").and_then(attr_to_text))
                    .unwrap_or_default();
                Some(GripperTrack {
                    width_m,
                    detection,
                    source,
                })
            }
            None => None,
        };
        let tracker = match self.f64s("fastumi/tracker/time_s")? {
            Some(time_s) => {
                let raw = self.f64s("fastumi/tracker/pose")?.unwrap_or_default();
                let confidence = self.u8s("fastumi/tracker/confidence")?.unwrap_or_default();
                if raw.len() != time_s.len() * 7 || confidence.len() != time_s.len() {
                    return Err(h5err(
                        &self.path,
                        "fastumi/tracker",
                        format!(
                            "{} times, {} pose values (want 7 each), {} confidences",
                            time_s.len(),
                            raw.len(),
                            confidence.len()
                        ),
                    ));
                }
                let poses = raw
                    .chunks_exact(7)
                    .enumerate()
                    .map(|(i, r)| {
                        let mut a = [0.0; 7];
                        a.copy_from_slice(r);
                        pose_from_array(&a).map_err(|e| {
                            h5err(&self.path, "fastumi/tracker/pose", format!("row {i}: {e}"))
                        })
                    })
                    .collect::<Result<Vec<Pose>>>()?;
                Some(TrackerStream {
                    time_s,
                    poses,
                    confidence,
                })
            }
            None => None,
        };
        let mut extra = BTreeMap::new();
        if let Ok(g) = self.file.group("fastumi/extra") {
            for name in g.datasets().unwrap_or_default() {
                let p = format!("fastumi/extra/{name}");
                let Ok(ds) = self.file.dataset(&p) else {
                    continue;
                };
                let shape: Vec<usize> = ds
                    .shape()
                    .map_err(|e| h5err(&self.path, &p, e))?
                    .iter()
                    .map(|&d| d as usize)
                    .collect();
                let col = match ds.dtype().map_err(|e| h5err(&self.path, &p, e))? {
                    h5::DType::U8 => Column::U8 {
                        shape,
                        data: ds.read_u8().map_err(|e| h5err(&self.path, &p, e))?,
                    },
                    h5::DType::I64 | h5::DType::I32 => Column::I64 {
                        shape,
                        data: ds.read_i64().map_err(|e| h5err(&self.path, &p, e))?,
                    },
                    _ => Column::F64 {
                        shape,
                        data: ds.read_f64().map_err(|e| h5err(&self.path, &p, e))?,
                    },
                };
                extra.insert(name, col);
            }
        }
        Ok(Episode {
            meta: self.meta.clone(),
            images: ImageStack::new(self.info.width, self.info.height, self.info.order),
            qpos,
            action,
            step_time_s,
            frame_sequence,
            pose_filled,
            gripper,
            tracker,
            extra,
        })
    }

    /// The whole episode, images included, checked with [`Episode::validate`].
    pub fn read_all(&self) -> Result<Episode> {
        let mut ep = self.read_without_images()?;
        let data = self
            .images
            .read_u8()
            .map_err(|e| h5err(&self.path, IMAGES, e))?;
        ep.images.data = data;
        ep.validate()
            .map_err(|e| h5err(&self.path, "episode contents", e))?;
        Ok(ep)
    }

    /// Every dataset of the file with shape, dtype, chunks, filters and attributes, and the
    /// attributes of the root and of each group (as datasets with an empty shape and dtype
    /// `group`).
    pub fn layout(&self) -> Result<Vec<DatasetInfo>> {
        let mut out = Vec::new();
        let mut stack = vec![(String::new(), self.file.root())];
        while let Some((prefix, group)) = stack.pop() {
            let attrs = group
                .attrs()
                .unwrap_or_default()
                .iter()
                .map(|(k, v)| (k.clone(), attr_display(v)))
                .collect();
            out.push(DatasetInfo {
                path: if prefix.is_empty() {
                    "/".into()
                } else {
                    prefix.clone()
                },
                shape: Vec::new(),
                dtype: "group".into(),
                chunks: None,
                filters: Vec::new(),
                attrs,
            });
            for name in group
                .datasets()
                .map_err(|e| h5err(&self.path, "listing datasets", e))?
            {
                let p = if prefix.is_empty() {
                    name.clone()
                } else {
                    format!("{prefix}/{name}")
                };
                let ds = self
                    .file
                    .dataset(&p)
                    .map_err(|e| h5err(&self.path, &p, e))?;
                out.push(DatasetInfo {
                    shape: ds.shape().map_err(|e| h5err(&self.path, &p, e))?,
                    dtype: ds
                        .dtype()
                        .map(|d| dtype_name(&d))
                        .unwrap_or_else(|e| format!("unknown ({e})")),
                    chunks: ds.chunk_shape().ok().flatten(),
                    filters: ds.filters(),
                    attrs: ds
                        .attrs()
                        .unwrap_or_default()
                        .iter()
                        .map(|(k, v)| (k.clone(), attr_display(v)))
                        .collect(),
                    path: p,
                });
            }
            for name in group
                .groups()
                .map_err(|e| h5err(&self.path, "listing groups", e))?
            {
                let p = if prefix.is_empty() {
                    name.clone()
                } else {
                    format!("{prefix}/{name}")
                };
                let g = self.file.group(&p).map_err(|e| h5err(&self.path, &p, e))?;
                stack.push((p, g));
            }
        }
        out.sort_by(|a, b| a.path.cmp(&b.path));
        Ok(out)
    }
}
