//! `fastumi export zarr`: episode files -> one UMI replay buffer, streamed.
//!
//! Episodes are prepared by a small worker pool (read, convert to absolute TCP, read the
//! gripper track, read frames one at a time, centre-crop/resize to RGB) and appended to the
//! store in input order as each finishes. At most `2 * jobs` prepared episodes wait in
//! memory; the full-size frames of an episode are never all held at once.
//!
//! An episode without a gripper track gets its width computed from its own frames, in the
//! same pass that resizes them (each full-size frame is decoded once): the fingertip
//! markers are detected with the `fastumi width` pipeline (`crate::aruco`) and mapped to
//! metres with [`ExportOptions::width_calibration`]. An episode in which no marker is ever
//! seen is left out with an error naming it. Each episode's outcome says where its width
//! came from.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, mpsc};
use std::time::Instant;

use serde::Serialize;
use zarrs::array::Array;
use zarrs::filesystem::FilesystemStore;

use super::{array, center_crop_resize, group, pose6, zerr};
use crate::aruco::pipeline::{MeasuredFrames, roi_for, widths};
use crate::aruco::width::{FrameMarkers, WidthCalibration};
use crate::aruco::{DetectorParams, FingertipTracker, RoiConfig};
use crate::device::PixelFormat;
use crate::episode::{ChannelOrder, EpisodeReader, convert_order};
use crate::error::{Error, Result};
use crate::frames::{FrameSetup, absolute_tcp};

/// Settings of an export.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// Tracker -> base frames (the same as `fastumi convert`'s).
    pub frames: FrameSetup,
    /// Side of the square images (px).
    pub size: u32,
    /// Worker threads preparing episodes (at least 1).
    pub jobs: usize,
    /// Write a `.zarr.zip` (zip of the directory store) instead of a directory.
    pub zip: bool,
    /// For episodes without a gripper track: the calibration that maps marker distance to
    /// width, to compute it from the frames. `None` refuses such episodes.
    pub width_calibration: Option<WidthCalibration>,
}

/// What happened to one episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeOutcome {
    /// The episode file.
    pub input: PathBuf,
    /// Steps written (0 when it failed).
    pub steps: usize,
    /// Where `robot0_gripper_width` came from: `episode` (its gripper track) or
    /// `computed from images (...)` with the detection rates. `None` when it failed first.
    pub width: Option<String>,
    /// Why it was left out.
    pub error: Option<String>,
}

/// What an export did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportSummary {
    /// The store written.
    pub output: PathBuf,
    /// Per episode, in input order.
    pub episodes: Vec<EpisodeOutcome>,
    /// Episodes written.
    pub exported: usize,
    /// Episodes left out.
    pub failed: usize,
    /// Steps written.
    pub steps: usize,
    /// Wall time (s).
    pub elapsed_s: f64,
}

/// Progress of an export, for progress bars.
#[derive(Debug, Clone)]
pub enum ExportEvent {
    /// An episode was prepared or refused (`index` into the inputs).
    EpisodeDone {
        /// Index into the inputs.
        index: usize,
        /// The file.
        path: PathBuf,
        /// Steps (0 on failure).
        steps: usize,
        /// Why it failed.
        error: Option<String>,
    },
}

struct Prepared {
    width_from: String,
    low: Vec<[f32; 7]>,
    start: [f32; 6],
    end: [f32; 6],
    rgb: Vec<u8>,
}

/// Reads one episode and prepares its replay-buffer rows. The gripper width comes from the
/// episode's gripper track (metres), or is computed from its frames (see the module docs).
fn prepare(path: &Path, opts: &ExportOptions) -> Result<Prepared> {
    let ctx = path.display().to_string();
    let reader = EpisodeReader::open(path)?;
    if reader.is_empty() {
        return Err(Error::invalid_data(&ctx, "the episode has no steps"));
    }
    let ep = reader.read_without_images()?;
    let tracker = ep
        .qpos
        .poses()
        .map_err(|e| Error::invalid_data(&ctx, e.to_string()))?;
    let (tcp, _) = absolute_tcp(&opts.frames, &tracker)?;
    let n = tcp.len();
    let info = reader.images();
    if info.frames != n {
        return Err(Error::invalid_data(
            &ctx,
            format!("{} frames for {n} poses", info.frames),
        ));
    }
    let stored = match &ep.gripper {
        Some(g) if g.width_m.len() == n => Some(g.width_m.clone()),
        Some(g) => {
            return Err(Error::invalid_data(
                &ctx,
                format!("gripper track has {} rows for {n} steps", g.width_m.len()),
            ));
        }
        None => None,
    };
    // Marker detection runs on the full-size frames of the resize pass below.
    let mut detector = match (&stored, &opts.width_calibration) {
        (Some(_), _) => None,
        (None, Some(cal)) => {
            cal.validate()
                .map_err(|e| Error::invalid_data(&ctx, format!("width calibration: {e}")))?;
            let roi = roi_for(cal, (info.width, info.height), &RoiConfig::default());
            Some((
                FingertipTracker::new(DetectorParams::default(), cal.marker_ids, roi)?,
                cal,
                Vec::with_capacity(n),
                0usize,
            ))
        }
        (None, None) => {
            return Err(Error::invalid_data(
                &ctx,
                "no gripper width track, and computing it from the images is off (run `fastumi width` on it first)",
            ));
        }
    };
    let format = match info.order {
        ChannelOrder::Bgr => PixelFormat::Bgr8,
        ChannelOrder::Rgb => PixelFormat::Rgb8,
    };
    let side = opts.size as usize;
    let mut rgb = Vec::with_capacity(n * side * side * 3);
    for i in 0..n {
        let f = reader.frame(i)?;
        if let Some((tracker, _, found, full)) = detector.as_mut() {
            let d = tracker
                .detect_pixels(&f, info.width, info.height, format)
                .map_err(|e| Error::invalid_data(format!("{ctx} frame {i}"), e.to_string()))?;
            *full += usize::from(d.full_frame);
            found.push(FrameMarkers {
                fingertips: d.fingertips,
            });
        }
        let mut small = center_crop_resize(&f, info.width, info.height, opts.size)
            .map_err(|e| Error::invalid_data(format!("{ctx} frame {i}"), e.to_string()))?;
        drop(f);
        convert_order(&mut small, info.order, ChannelOrder::Rgb);
        rgb.extend_from_slice(&small);
    }
    let (width_m, width_from) = match (stored, detector) {
        (Some(w), _) => (w, "episode".to_string()),
        (None, Some((_, cal, frames, full))) => {
            let measured = MeasuredFrames {
                frames,
                size: (info.width, info.height),
                full_frame_searches: full,
            };
            let w = widths(&measured, cal).map_err(|e| {
                Error::invalid_data(
                    &ctx,
                    format!(
                        "no gripper width track, and it cannot be computed from the images: {e}"
                    ),
                )
            })?;
            let m = &w.summary;
            let pct = |k: usize| 100.0 * k as f64 / m.frames.max(1) as f64;
            let from = format!(
                "computed from images (both markers {:.0}%, one mirrored {:.0}%, imputed {:.0}%)",
                pct(m.both),
                pct(m.mirrored),
                pct(m.imputed)
            );
            (w.width_m(), from)
        }
        (None, None) => {
            return Err(Error::invalid_data(&ctx, "no gripper width track"));
        }
    };
    if let Some(i) = width_m.iter().position(|w| !w.is_finite()) {
        return Err(Error::invalid_data(
            &ctx,
            format!("gripper width at step {i} is not finite"),
        ));
    }
    let mut low = Vec::with_capacity(n);
    for (p, w) in tcp.iter().zip(&width_m) {
        let a = pose6(p);
        if a.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid_data(&ctx, "a TCP pose is not finite"));
        }
        low.push([a[0], a[1], a[2], a[3], a[4], a[5], *w as f32]);
    }
    let (start, end) = match (tcp.first(), tcp.last()) {
        (Some(s), Some(e)) => (pose6(s), pose6(e)),
        _ => return Err(Error::invalid_data(&ctx, "the episode has no steps")),
    };
    Ok(Prepared {
        width_from,
        low,
        start,
        end,
        rgb,
    })
}

struct Sink {
    store: Arc<FilesystemStore>,
    img: Array<FilesystemStore>,
    size: u64,
    frames: u64,
    low: Vec<[f32; 7]>,
    start: Vec<[f32; 6]>,
    end: Vec<[f32; 6]>,
    ends: Vec<i64>,
}

impl Sink {
    fn new(root: &Path, size: u32) -> Result<Self> {
        zarrs::config::global_config_mut().set_include_zarrs_metadata(false);
        let store = Arc::new(FilesystemStore::new(root).map_err(|e| zerr("store", e))?);
        group(&store, "/")?;
        group(&store, "/data")?;
        group(&store, "/meta")?;
        let s = size as u64;
        let img = array(
            &store,
            "/data/camera0_rgb",
            &[0, s, s, 3],
            &[1, s, s, 3],
            "|u1",
            serde_json::json!({"id": "zlib", "level": 1}),
        )?;
        Ok(Sink {
            store,
            img,
            size: s,
            frames: 0,
            low: Vec::new(),
            start: Vec::new(),
            end: Vec::new(),
            ends: Vec::new(),
        })
    }

    fn append(&mut self, p: Prepared) -> Result<()> {
        let key = "/data/camera0_rgb";
        let n = p.low.len() as u64;
        let s = self.size;
        self.img
            .set_shape(vec![self.frames + n, s, s, 3])
            .map_err(|e| zerr(key, e))?;
        let frame = (s * s * 3) as usize;
        for (i, f) in p.rgb.chunks_exact(frame).enumerate() {
            self.img
                .store_chunk(&[self.frames + i as u64, 0, 0, 0], f)
                .map_err(|e| zerr(key, e))?;
        }
        self.img.store_metadata().map_err(|e| zerr(key, e))?;
        self.frames += n;
        self.start.extend(std::iter::repeat_n(p.start, p.low.len()));
        self.end.extend(std::iter::repeat_n(p.end, p.low.len()));
        self.low.extend(p.low);
        self.ends.push(self.frames as i64);
        Ok(())
    }

    fn finish(self) -> Result<()> {
        let n = self.frames;
        let zlib = serde_json::json!({"id": "zlib", "level": 1});
        let col = |r: std::ops::Range<usize>| -> Vec<f32> {
            self.low
                .iter()
                .flat_map(|row| row.get(r.clone()).unwrap_or(&[]).to_vec())
                .collect()
        };
        let start: Vec<f32> = self.start.iter().flatten().copied().collect();
        let end: Vec<f32> = self.end.iter().flatten().copied().collect();
        for (key, cols, data) in [
            ("/data/robot0_eef_pos", 3, col(0..3)),
            ("/data/robot0_eef_rot_axis_angle", 3, col(3..6)),
            ("/data/robot0_gripper_width", 1, col(6..7)),
            ("/data/robot0_demo_start_pose", 6, start),
            ("/data/robot0_demo_end_pose", 6, end),
        ] {
            let a = array(
                &self.store,
                key,
                &[n, cols],
                &[n, cols],
                "<f4",
                zlib.clone(),
            )?;
            a.store_chunk(&[0, 0], data.as_slice())
                .map_err(|e| zerr(key, e))?;
        }
        let e = self.ends.len() as u64;
        let ee = array(
            &self.store,
            "/meta/episode_ends",
            &[e],
            &[e],
            "<i8",
            serde_json::Value::Null,
        )?;
        ee.store_chunk(&[0], self.ends.as_slice())
            .map_err(|e| zerr("/meta/episode_ends", e))
    }
}

/// Zips the directory store `dir` into `out` (deflate; entry names relative to `dir`,
/// `/`-separated: what zarr-python's `ZipStore` reads).
pub fn zip_directory_store(dir: &Path, out: &Path) -> Result<()> {
    use std::io::Write;
    let file = std::fs::File::create(out).map_err(|e| Error::io("creating", out, e))?;
    let mut zw = zip::ZipWriter::new(std::io::BufWriter::new(file));
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .large_file(true);
    let zipped =
        |e: zip::result::ZipError| Error::invalid_data(out.display().to_string(), e.to_string());
    let mut stack = vec![dir.to_path_buf()];
    let mut files = Vec::new();
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).map_err(|e| Error::io("listing", &d, e))? {
            let p = entry.map_err(|e| Error::io("listing", &d, e))?.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                files.push(p);
            }
        }
    }
    files.sort();
    for p in files {
        let rel = p.strip_prefix(dir).unwrap_or(&p);
        let name: Vec<String> = rel
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        zw.start_file(name.join("/"), opts).map_err(zipped)?;
        let bytes = std::fs::read(&p).map_err(|e| Error::io("reading", &p, e))?;
        zw.write_all(&bytes)
            .map_err(|e| Error::io("writing", out, e))?;
    }
    let mut w = zw.finish().map_err(zipped)?;
    w.flush().map_err(|e| Error::io("writing", out, e))
}

/// Exports `paths` (episode files, in this order) to `out`. An episode that cannot be read
/// or converted is left out and reported; the others are written. Fails only when the
/// output cannot be written or no episode could be exported.
pub fn export_episodes(
    paths: &[PathBuf],
    out: &Path,
    opts: &ExportOptions,
    progress: &(dyn Fn(ExportEvent) + Sync),
) -> Result<ExportSummary> {
    let t0 = Instant::now();
    if opts.size == 0 {
        return Err(Error::config("--size", "must be > 0"));
    }
    if paths.is_empty() {
        return Err(Error::invalid_data("episode list", "no episode files"));
    }
    if out.exists() {
        return Err(Error::config(
            "--out",
            format!("{} already exists", out.display()),
        ));
    }
    // The store is built under a temporary name and renamed to `out` only when complete
    // (see `crate::atomic`), so a crash never leaves a store that looks finished.
    let dir_store = if opts.zip {
        let mut name = out.as_os_str().to_owned();
        name.push(".partial-dir");
        PathBuf::from(name)
    } else {
        crate::atomic::temp_path(out)
    };
    if dir_store.exists() {
        // Left by a run that died: it was never the output.
        std::fs::remove_dir_all(&dir_store).map_err(|e| Error::io("removing", &dir_store, e))?;
    }
    let mut sink = Sink::new(&dir_store, opts.size)?;
    let jobs = opts.jobs.max(1);
    let window = 2 * jobs;
    let next = AtomicUsize::new(0);
    // How many episodes the writer has consumed: workers do not run further ahead than
    // `window`, which bounds the prepared episodes in memory.
    let consumed = (Mutex::new(0usize), Condvar::new());
    let (tx, rx) = mpsc::channel::<(usize, Result<Prepared>)>();
    let mut outcomes: Vec<EpisodeOutcome> = paths
        .iter()
        .map(|p| EpisodeOutcome {
            input: p.clone(),
            steps: 0,
            width: None,
            error: None,
        })
        .collect();
    let mut write_error = None;
    std::thread::scope(|s| {
        for _ in 0..jobs.min(paths.len()) {
            let tx = tx.clone();
            let (next, consumed) = (&next, &consumed);
            s.spawn(move || {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(path) = paths.get(i) else { break };
                    {
                        let (m, cv) = consumed;
                        let mut c = m.lock().unwrap_or_else(|e| e.into_inner());
                        while i >= *c + window {
                            c = cv.wait(c).unwrap_or_else(|e| e.into_inner());
                        }
                    }
                    let r = prepare(path, opts);
                    if tx.send((i, r)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut pending: BTreeMap<usize, Result<Prepared>> = BTreeMap::new();
        let mut want = 0usize;
        for (i, r) in rx.iter() {
            let (steps, error) = match &r {
                Ok(p) => (p.low.len(), None),
                Err(e) => (0, Some(e.to_string())),
            };
            progress(ExportEvent::EpisodeDone {
                index: i,
                path: paths.get(i).cloned().unwrap_or_default(),
                steps,
                error,
            });
            pending.insert(i, r);
            while let Some(r) = pending.remove(&want) {
                if let Some(o) = outcomes.get_mut(want) {
                    match r {
                        Ok(p) if write_error.is_none() => {
                            let steps = p.low.len();
                            o.width = Some(p.width_from.clone());
                            match sink.append(p) {
                                Ok(()) => o.steps = steps,
                                Err(e) => {
                                    o.error = Some(e.to_string());
                                    write_error = Some(e);
                                }
                            }
                        }
                        Ok(_) => o.error = Some("not written: the store failed earlier".into()),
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
        let _ = std::fs::remove_dir_all(&dir_store);
        return Err(e);
    }
    let exported = outcomes.iter().filter(|o| o.error.is_none()).count();
    if exported == 0 {
        let _ = std::fs::remove_dir_all(&dir_store);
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
    if let Err(e) = sink.finish() {
        let _ = std::fs::remove_dir_all(&dir_store);
        return Err(e);
    }
    if opts.zip {
        let tmp = crate::atomic::temp_path(out);
        let zipped =
            crate::atomic::write_with(out, &tmp, true, |tmp| zip_directory_store(&dir_store, tmp));
        let _ = std::fs::remove_dir_all(&dir_store);
        zipped?;
    } else {
        std::fs::rename(&dir_store, out).map_err(|e| Error::io("renaming into place", out, e))?;
        crate::atomic::sync_parent(out);
    }
    Ok(ExportSummary {
        output: out.to_path_buf(),
        steps: outcomes.iter().map(|o| o.steps).sum(),
        failed: outcomes.len() - exported,
        exported,
        episodes: outcomes,
        elapsed_s: t0.elapsed().as_secs_f64(),
    })
}
