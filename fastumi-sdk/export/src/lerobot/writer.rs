//! The dataset's files: data parquet (rolled over by size), mp4 per camera (rolled over by
//! size), the episodes and tasks parquet, info.json and stats.json.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{Float64Builder, ListBuilder, StringBuilder};
use arrow_array::types::{Float64Type, Int64Type};
use arrow_array::{
    ArrayRef, FixedSizeListArray, Float32Array, Float64Array, Int64Array, ListArray, RecordBatch,
    StringArray,
};
use arrow_schema::{DataType, Field, Schema};
use fastumi_sdk::{Error, Result};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde_json::{Value, json};

use super::prepare::Prepared;
use super::{LerobotOptions, VIDEO_KEY};
use crate::error::ExportError;
use crate::stats::{ImageStats, Stats, VectorStats};
use crate::video::Mp4Writer;

/// LeRobot's path templates, stored verbatim in info.json.
const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";

/// The scalar features every LeRobot dataset has, in info.json order.
const DEFAULT_FEATURES: [(&str, &str); 5] = [
    ("timestamp", "float32"),
    ("frame_index", "int64"),
    ("episode_index", "int64"),
    ("index", "int64"),
    ("task_index", "int64"),
];

fn io(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::io("writing", path, e)
}

/// `(chunk_index, file_index)` of consecutive files: after `chunks_size` files the file
/// index wraps to 0 and the chunk index goes up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct FileIndex {
    chunk: usize,
    file: usize,
}

impl FileIndex {
    fn next(self, chunks_size: usize) -> Self {
        if self.file + 1 >= chunks_size {
            FileIndex {
                chunk: self.chunk + 1,
                file: 0,
            }
        } else {
            FileIndex {
                chunk: self.chunk,
                file: self.file + 1,
            }
        }
    }

    fn rel(self, kind: &str, key: Option<&str>, ext: &str) -> PathBuf {
        let mut p = PathBuf::from(kind);
        if let Some(k) = key {
            p.push(k);
        }
        p.push(format!("chunk-{:03}", self.chunk));
        p.push(format!("file-{:03}.{ext}", self.file));
        p
    }
}

struct DataFile {
    at: FileIndex,
    writer: ArrowWriter<File>,
    rows: u64,
}

/// The current `meta/episodes` parquet; rolls over by size like the data files (LeRobot
/// uses the same limit for both).
struct EpisodesFile {
    at: FileIndex,
    writer: ArrowWriter<File>,
    rows: u64,
}

struct VideoFile {
    at: FileIndex,
    mp4: Mp4Writer,
}

/// Per-episode facts for `meta/episodes` (written as soon as the episode is appended, so
/// nothing per episode stays in memory).
struct EpisodeRow {
    index: usize,
    meta_at: FileIndex,
    task: String,
    length: usize,
    data_at: FileIndex,
    from_index: u64,
    video_at: FileIndex,
    from_frame: u64,
    stats: Vec<(String, Stats, bool)>,
}

/// All of the dataset written so far.
pub struct DatasetWriter {
    root: PathBuf,
    fps: u32,
    names: Vec<String>,
    robot_type: String,
    gop: u32,
    quantizer: u8,
    speed: u8,
    chunks_size: usize,
    data_limit: u64,
    video_limit: u64,
    data_mb: f64,
    video_mb: f64,
    data: Option<DataFile>,
    data_next: FileIndex,
    data_files: usize,
    video: Option<VideoFile>,
    video_next: FileIndex,
    video_files: usize,
    video_size: Option<(u32, u32)>,
    tasks: Vec<String>,
    episodes: usize,
    meta: Option<EpisodesFile>,
    meta_next: FileIndex,
    total_frames: u64,
    state: VectorStats,
    action: VectorStats,
    image: ImageStats,
    scalars: Vec<VectorStats>,
}

fn data_schema(dim: usize) -> Arc<Schema> {
    let item = Arc::new(Field::new("item", DataType::Float32, true));
    Arc::new(Schema::new(vec![
        Field::new(
            "observation.state",
            DataType::FixedSizeList(item.clone(), dim as i32),
            true,
        ),
        Field::new("action", DataType::FixedSizeList(item, dim as i32), true),
        Field::new("timestamp", DataType::Float32, true),
        Field::new("frame_index", DataType::Int64, true),
        Field::new("episode_index", DataType::Int64, true),
        Field::new("index", DataType::Int64, true),
        Field::new("task_index", DataType::Int64, true),
    ]))
}

fn props() -> WriterProperties {
    WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build()
}

fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let file = File::create(path).map_err(io(path))?;
    let mut w =
        ArrowWriter::try_new(file, batch.schema(), Some(props())).map_err(ExportError::from)?;
    w.write(batch).map_err(ExportError::from)?;
    w.close().map_err(ExportError::from)?;
    Ok(())
}

impl DatasetWriter {
    /// Starts a dataset under `root` (created; must not exist).
    pub fn new(root: &Path, fps: u32, names: Vec<String>, opts: &LerobotOptions) -> Result<Self> {
        std::fs::create_dir_all(root.join("meta")).map_err(io(root))?;
        let mb = |m: f64| (m * 1024.0 * 1024.0) as u64;
        Ok(DatasetWriter {
            root: root.to_path_buf(),
            fps,
            state: VectorStats::new(names.len()),
            action: VectorStats::new(names.len()),
            names,
            robot_type: opts.robot_type.clone(),
            gop: opts.video.gop,
            quantizer: opts.video.quantizer,
            speed: opts.video.speed,
            chunks_size: opts.chunks_size,
            data_limit: mb(opts.data_file_mb),
            video_limit: mb(opts.video_file_mb),
            data_mb: opts.data_file_mb,
            video_mb: opts.video_file_mb,
            data: None,
            data_next: FileIndex::default(),
            data_files: 0,
            video: None,
            video_next: FileIndex::default(),
            video_files: 0,
            video_size: None,
            tasks: Vec::new(),
            episodes: 0,
            meta: None,
            meta_next: FileIndex::default(),
            total_frames: 0,
            image: ImageStats::default(),
            scalars: (0..DEFAULT_FEATURES.len())
                .map(|_| VectorStats::new(1))
                .collect(),
        })
    }

    /// Appends one episode; returns its `episode_index`. An episode whose image size or
    /// state width differs from the first one's is refused (one dataset, one shape).
    pub fn append(&mut self, p: Prepared) -> Result<usize> {
        let ctx = p.path.display().to_string();
        let dim = self.names.len();
        if p.dim != dim {
            return Err(Error::invalid_data(
                &ctx,
                format!("state of {} columns, the dataset has {dim}", p.dim),
            ));
        }
        let size = (p.video.width, p.video.height);
        if *self.video_size.get_or_insert(size) != size {
            return Err(Error::invalid_data(
                &ctx,
                format!(
                    "{}x{} images, the dataset has {:?}",
                    size.0, size.1, self.video_size
                ),
            ));
        }
        let episode_index = self.episodes;
        let task_index = match self.tasks.iter().position(|t| *t == p.task) {
            Some(i) => i,
            None => {
                self.tasks.push(p.task.clone());
                self.tasks.len() - 1
            }
        };
        let n = p.frames;
        let from_index = self.total_frames;

        // Data parquet: roll over when this episode would take the file to the limit.
        let estimate = match &self.data {
            Some(d) if d.rows > 0 => d.writer.bytes_written() as u64 / d.rows * n as u64,
            _ => 64 * n as u64,
        };
        if let Some(d) = &self.data
            && d.rows > 0
            && d.writer.bytes_written() as u64 + estimate >= self.data_limit
        {
            self.close_data()?;
        }
        if self.data.is_none() {
            let at = self.data_next;
            self.data_next = at.next(self.chunks_size);
            let path = self.root.join(at.rel("data", None, "parquet"));
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir).map_err(io(dir))?;
            }
            let file = File::create(&path).map_err(io(&path))?;
            let writer = ArrowWriter::try_new(file, data_schema(dim), Some(props()))
                .map_err(ExportError::from)?;
            self.data = Some(DataFile {
                at,
                writer,
                rows: 0,
            });
            self.data_files += 1;
        }
        let timestamps: Vec<f32> = (0..n)
            .map(|i| (i as f64 / self.fps as f64) as f32)
            .collect();
        let item = Arc::new(Field::new("item", DataType::Float32, true));
        let list = |v: &[f32]| -> Result<ArrayRef> {
            Ok(Arc::new(
                FixedSizeListArray::try_new(
                    item.clone(),
                    dim as i32,
                    Arc::new(Float32Array::from(v.to_vec())),
                    None,
                )
                .map_err(ExportError::from)?,
            ))
        };
        let frame_index: Vec<i64> = (0..n as i64).collect();
        let global: Vec<i64> = (0..n as i64).map(|i| from_index as i64 + i).collect();
        let batch = RecordBatch::try_new(
            data_schema(dim),
            vec![
                list(&p.state)?,
                list(&p.action)?,
                Arc::new(Float32Array::from(timestamps.clone())),
                Arc::new(Int64Array::from(frame_index.clone())),
                Arc::new(Int64Array::from(vec![episode_index as i64; n])),
                Arc::new(Int64Array::from(global.clone())),
                Arc::new(Int64Array::from(vec![task_index as i64; n])),
            ],
        )
        .map_err(ExportError::from)?;
        let data = self
            .data
            .as_mut()
            .ok_or_else(|| Error::invalid_data("dataset", "no data file"))?;
        data.writer.write(&batch).map_err(ExportError::from)?;
        // One row group per episode, as LeRobot writes them.
        data.writer.flush().map_err(ExportError::from)?;
        data.rows += n as u64;
        let data_at = data.at;

        // Video: roll over by size, or when the codec configuration changes.
        let roll = match &self.video {
            Some(v) => {
                v.mp4.frames() > 0
                    && (v.mp4.bytes() + p.video.bytes() >= self.video_limit
                        || !v.mp4.accepts(&p.video))
            }
            None => false,
        };
        if roll {
            self.close_video()?;
        }
        if self.video.is_none() {
            let at = self.video_next;
            self.video_next = at.next(self.chunks_size);
            let path = self.root.join(at.rel("videos", Some(VIDEO_KEY), "mp4"));
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir).map_err(io(dir))?;
            }
            self.video = Some(VideoFile {
                at,
                mp4: Mp4Writer::create(&path, self.fps)?,
            });
            self.video_files += 1;
        }
        let v = self
            .video
            .as_mut()
            .ok_or_else(|| Error::invalid_data("dataset", "no video file"))?;
        let from_frame = v.mp4.frames();
        v.mp4.append(&p.video)?;
        let video_at = v.at;

        // Statistics: the episode's own (meta/episodes) and the dataset's (stats.json).
        let mut state = VectorStats::new(dim);
        let mut action = VectorStats::new(dim);
        for (s, a) in p.state.chunks_exact(dim).zip(p.action.chunks_exact(dim)) {
            state.push(s);
            action.push(a);
        }
        let mut scalars: Vec<VectorStats> = (0..DEFAULT_FEATURES.len())
            .map(|_| VectorStats::new(1))
            .collect();
        for i in 0..n {
            let row = [
                timestamps[i],
                frame_index[i] as f32,
                episode_index as f32,
                global[i] as f32,
                task_index as f32,
            ];
            for (s, v) in scalars.iter_mut().zip(row) {
                s.push(&[v]);
            }
        }
        let mut stats = vec![
            ("observation.state".to_string(), state.compute(), false),
            ("action".to_string(), action.compute(), false),
            (VIDEO_KEY.to_string(), p.image_stats.compute(), true),
        ];
        for ((name, _), s) in DEFAULT_FEATURES.iter().zip(&scalars) {
            stats.push((name.to_string(), s.compute(), false));
        }
        self.state.merge(&state);
        self.action.merge(&action);
        self.image.merge(&p.image_stats);
        for (all, s) in self.scalars.iter_mut().zip(&scalars) {
            all.merge(s);
        }
        self.total_frames += n as u64;
        self.episodes += 1;
        self.write_episode(EpisodeRow {
            index: episode_index,
            meta_at: FileIndex::default(),
            task: p.task,
            length: n,
            data_at,
            from_index,
            video_at,
            from_frame,
            stats,
        })?;
        Ok(episode_index)
    }

    fn close_data(&mut self) -> Result<()> {
        if let Some(d) = self.data.take() {
            let file = d.writer.into_inner().map_err(ExportError::from)?;
            file.sync_all()
                .map_err(|e| Error::io("syncing", &self.root, e))?;
        }
        Ok(())
    }

    fn close_video(&mut self) -> Result<()> {
        if let Some(v) = self.video.take() {
            v.mp4.finish()?;
        }
        Ok(())
    }

    /// Closes the data and video files and writes the metadata; returns the number of data
    /// and video files.
    pub fn finish(mut self) -> Result<(usize, usize)> {
        self.close_data()?;
        self.close_video()?;
        self.close_episodes()?;
        self.write_tasks()?;
        self.write_info()?;
        self.write_stats()?;
        Ok((self.data_files, self.video_files))
    }

    /// Writes one episode's `meta/episodes` row, first closing the current file when the
    /// row would take it to the data file limit.
    fn write_episode(&mut self, mut row: EpisodeRow) -> Result<()> {
        let size = |m: &EpisodesFile| m.writer.bytes_written() + m.writer.in_progress_size();
        if let Some(m) = &self.meta
            && m.rows > 0
            && (size(m) as u64 + size(m) as u64 / m.rows) >= self.data_limit
        {
            self.close_episodes()?;
        }
        let at = match &self.meta {
            Some(m) => m.at,
            None => self.meta_next,
        };
        row.meta_at = at;
        let batch = self.episode_batch(std::slice::from_ref(&row))?;
        if self.meta.is_none() {
            self.meta_next = at.next(self.chunks_size);
            let path = self.root.join(at.rel("meta/episodes", None, "parquet"));
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir).map_err(io(dir))?;
            }
            let file = File::create(&path).map_err(io(&path))?;
            // Row groups of at most 64 episodes: little buffered, little footer per episode.
            let props = WriterProperties::builder()
                .set_compression(Compression::SNAPPY)
                .set_max_row_group_size(64)
                .build();
            let writer = ArrowWriter::try_new(file, batch.schema(), Some(props))
                .map_err(ExportError::from)?;
            self.meta = Some(EpisodesFile {
                at,
                writer,
                rows: 0,
            });
        }
        let m = self
            .meta
            .as_mut()
            .ok_or_else(|| Error::invalid_data("dataset", "no episodes file"))?;
        m.writer.write(&batch).map_err(ExportError::from)?;
        m.rows += 1;
        Ok(())
    }

    fn close_episodes(&mut self) -> Result<()> {
        if let Some(m) = self.meta.take() {
            let file = m.writer.into_inner().map_err(ExportError::from)?;
            file.sync_all()
                .map_err(|e| Error::io("syncing", &self.root, e))?;
        }
        Ok(())
    }

    fn episode_batch(&self, rows: &[EpisodeRow]) -> Result<RecordBatch> {
        let fps = self.fps as f64;
        let ints = |f: &dyn Fn(&EpisodeRow) -> i64| -> ArrayRef {
            Arc::new(Int64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
        };
        let floats = |f: &dyn Fn(&EpisodeRow) -> f64| -> ArrayRef {
            Arc::new(Float64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
        };
        let mut tasks = ListBuilder::new(StringBuilder::new());
        for e in rows {
            tasks.values().append_value(&e.task);
            tasks.append(true);
        }
        let vk = format!("videos/{VIDEO_KEY}");
        let mut cols: Vec<(String, ArrayRef)> = vec![
            ("episode_index".into(), ints(&|e| e.index as i64)),
            ("tasks".into(), Arc::new(tasks.finish())),
            ("length".into(), ints(&|e| e.length as i64)),
            ("data/chunk_index".into(), ints(&|e| e.data_at.chunk as i64)),
            ("data/file_index".into(), ints(&|e| e.data_at.file as i64)),
            ("dataset_from_index".into(), ints(&|e| e.from_index as i64)),
            (
                "dataset_to_index".into(),
                ints(&|e| (e.from_index + e.length as u64) as i64),
            ),
            (
                format!("{vk}/chunk_index"),
                ints(&|e| e.video_at.chunk as i64),
            ),
            (
                format!("{vk}/file_index"),
                ints(&|e| e.video_at.file as i64),
            ),
            // Exact multiples of 1/fps: the frame index in the file over fps.
            (
                format!("{vk}/from_timestamp"),
                floats(&|e| e.from_frame as f64 / fps),
            ),
            (
                format!("{vk}/to_timestamp"),
                floats(&|e| (e.from_frame + e.length as u64) as f64 / fps),
            ),
            (
                "meta/episodes/chunk_index".into(),
                ints(&|e| e.meta_at.chunk as i64),
            ),
            (
                "meta/episodes/file_index".into(),
                ints(&|e| e.meta_at.file as i64),
            ),
        ];
        let features = rows.first().map(|e| e.stats.len()).unwrap_or(0);
        for f in 0..features {
            let Some((name, first, image)) = rows.first().and_then(|e| e.stats.get(f)) else {
                continue;
            };
            let per_episode: Vec<&Stats> = rows
                .iter()
                .filter_map(|e| e.stats.get(f).map(|s| &s.1))
                .collect();
            for (k, (stat, _)) in first.values().into_iter().enumerate() {
                let values: Vec<&[f64]> = per_episode
                    .iter()
                    .map(|s| s.values().get(k).map_or(&[][..], |v| v.1))
                    .collect();
                let array: ArrayRef = if *image {
                    // (C, 1, 1) per episode.
                    let mut b =
                        ListBuilder::new(ListBuilder::new(ListBuilder::new(Float64Builder::new())));
                    for v in &values {
                        for x in v.iter() {
                            let ch = b.values();
                            ch.values().values().append_value(*x);
                            ch.values().append(true);
                            ch.append(true);
                        }
                        b.append(true);
                    }
                    Arc::new(b.finish())
                } else {
                    Arc::new(ListArray::from_iter_primitive::<Float64Type, _, _>(
                        values.iter().map(|v| Some(v.iter().map(|x| Some(*x)))),
                    ))
                };
                cols.push((format!("stats/{name}/{stat}"), array));
            }
            let counts = ListArray::from_iter_primitive::<Int64Type, _, _>(
                per_episode.iter().map(|s| Some([Some(s.count as i64)])),
            );
            cols.push((format!("stats/{name}/count"), Arc::new(counts)));
        }
        Ok(RecordBatch::try_from_iter(cols).map_err(ExportError::from)?)
    }

    fn write_tasks(&self) -> Result<()> {
        // pandas writes the task strings as the DataFrame's index; without this metadata
        // LeRobot reads the tasks back as row numbers.
        let pandas = json!({
            "index_columns": ["task"],
            "column_indexes": [{
                "name": null, "field_name": null, "pandas_type": "unicode",
                "numpy_type": "object", "metadata": {"encoding": "UTF-8"}
            }],
            "columns": [
                {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
                {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
            ],
            "creator": {"library": "fastumi-export", "version": env!("CARGO_PKG_VERSION")},
            "pandas_version": "2.2.3"
        });
        let schema = Schema::new(vec![
            Field::new("task_index", DataType::Int64, true),
            Field::new("task", DataType::Utf8, true),
        ])
        .with_metadata([("pandas".to_string(), pandas.to_string())].into());
        let batch = RecordBatch::try_new(
            Arc::new(schema),
            vec![
                Arc::new(Int64Array::from(
                    (0..self.tasks.len() as i64).collect::<Vec<_>>(),
                )),
                Arc::new(StringArray::from(self.tasks.clone())),
            ],
        )
        .map_err(ExportError::from)?;
        write_parquet(&self.root.join("meta/tasks.parquet"), &batch)
    }

    fn write_info(&self) -> Result<()> {
        let dim = self.names.len();
        let (w, h) = self.video_size.unwrap_or((0, 0));
        let mut features = serde_json::Map::new();
        for key in ["observation.state", "action"] {
            features.insert(
                key.into(),
                json!({"dtype": "float32", "shape": [dim], "names": self.names}),
            );
        }
        features.insert(
            VIDEO_KEY.into(),
            json!({
                "dtype": "video",
                "shape": [h, w, 3],
                "names": ["height", "width", "channels"],
                "info": {
                    "video.height": h,
                    "video.width": w,
                    "video.codec": "av1",
                    "video.pix_fmt": "yuv420p",
                    "video.is_depth_map": false,
                    "video.fps": self.fps,
                    "video.channels": 3,
                    "video.g": self.gop,
                    "video.crf": null,
                    "video.preset": null,
                    "video.encoder": format!("rav1e (speed {}, quantizer {})", self.speed, self.quantizer),
                    "has_audio": false,
                    "is_depth_map": false
                }
            }),
        );
        for (name, dtype) in DEFAULT_FEATURES {
            features.insert(
                name.into(),
                json!({"dtype": dtype, "shape": [1], "names": null}),
            );
        }
        let e = self.episodes;
        let info = json!({
            "codebase_version": "v3.0",
            "robot_type": self.robot_type,
            "total_episodes": e,
            "total_frames": self.total_frames,
            "total_tasks": self.tasks.len(),
            "chunks_size": self.chunks_size,
            "data_files_size_in_mb": mb_json(self.data_mb),
            "video_files_size_in_mb": mb_json(self.video_mb),
            "fps": self.fps,
            "splits": {"train": format!("0:{e}")},
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH,
            "features": Value::Object(features),
        });
        write_json(&self.root.join("meta/info.json"), &info)
    }

    fn write_stats(&self) -> Result<()> {
        let mut m = serde_json::Map::new();
        m.insert(
            "observation.state".into(),
            self.state.compute().to_json(false),
        );
        m.insert("action".into(), self.action.compute().to_json(false));
        m.insert(VIDEO_KEY.into(), self.image.compute().to_json(true));
        for ((name, _), s) in DEFAULT_FEATURES.iter().zip(&self.scalars) {
            m.insert(name.to_string(), s.compute().to_json(false));
        }
        write_json(&self.root.join("meta/stats.json"), &Value::Object(m))
    }
}

/// LeRobot stores the limits as integers; a fractional one (tests) stays a float.
fn mb_json(mb: f64) -> Value {
    if mb.fract() == 0.0 && mb >= 0.0 && mb < u32::MAX as f64 {
        json!(mb as u64)
    } else {
        json!(mb)
    }
}

fn write_json(path: &Path, v: &Value) -> Result<()> {
    let text = serde_json::to_string_pretty(v).map_err(ExportError::from)?;
    std::fs::write(path, text).map_err(io(path))
}
