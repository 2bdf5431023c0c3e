//! `fastumi export mcap`: one episode -> one MCAP file that Foxglove opens.
//!
//! | topic | schema | per |
//! |---|---|---|
//! | `/camera/front` | `foxglove.CompressedImage` (JPEG) | step |
//! | `/tf` | `foxglove.FrameTransform`: `tracker_world -> tracker` and `base -> tcp` per step, `base -> tracker_world` once | step |
//! | `/tracker/pose` | `foxglove.PoseInFrame` in `tracker_world` | step |
//! | `/tracker/raw` | `foxglove.PoseInFrame`, the full-rate tracker stream (when stored) | sample |
//! | `/tcp/pose` | `foxglove.PoseInFrame` in `base` | step |
//! | `/joint_states` | `fastumi.JointState` (converted joint episodes) | step |
//! | `/gripper/width` | `fastumi.GripperWidth` (when the episode has a width track) | step |
//! | `/quality` | `foxglove.Log`: incomplete recording, re-filled poses, quality flags and verdict | event |
//!
//! Times are episode time: the log and publish times (and each message's `timestamp`) are
//! the seconds since the episode's start, so the timeline starts at 0. A raw episode's TCP
//! comes from the same frames conversion as `fastumi convert` (the `frames` option); a
//! converted `tcp` episode's qpos already is the TCP, a `joint` one gives joint states.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use base64::Engine;
use fastumi_sdk::episode::{ChannelOrder, EpisodeReader, QposLayout};
use fastumi_sdk::frames::{FrameSetup, absolute_tcp};
use fastumi_sdk::{Error, Pose, Result};
use mcap::records::MessageHeader;
use serde::Serialize;
use serde_json::{Value, json};

use crate::error::ExportError;
use crate::image::{ImageSize, crop_resize};
use crate::schemas;

/// Settings of an MCAP export.
#[derive(Debug, Clone)]
pub struct McapOptions {
    /// Tracker -> base frames for the TCP of raw episodes (as `fastumi convert`'s).
    pub frames: FrameSetup,
    /// Image size in the file.
    pub size: ImageSize,
    /// JPEG quality 1..=100.
    pub jpeg_quality: u8,
    /// Joint names for converted joint episodes (default `joint1..`).
    pub joint_names: Vec<String>,
}

impl Default for McapOptions {
    fn default() -> Self {
        McapOptions {
            frames: fastumi_sdk::convert::public_xarm6_frames(),
            size: ImageSize::Native,
            jpeg_quality: 85,
            joint_names: Vec::new(),
        }
    }
}

/// What was written.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct McapSummary {
    /// The episode read.
    pub input: PathBuf,
    /// The file written.
    pub output: PathBuf,
    /// Messages per topic.
    pub topics: BTreeMap<String, u64>,
    /// Bytes written.
    pub bytes: u64,
}

enum Event {
    Image(usize),
    Json(&'static str, Value),
}

fn stamp(t: f64) -> Value {
    let ns = (t.max(0.0) * 1e9).round() as u64;
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn pose_json(p: &Pose) -> (Value, Value) {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    (
        json!({"x": t.x, "y": t.y, "z": t.z}),
        json!({"x": q.x, "y": q.y, "z": q.z, "w": q.w}),
    )
}

fn pose_in_frame(t: f64, frame: &str, p: &Pose) -> Value {
    let (position, orientation) = pose_json(p);
    json!({"timestamp": stamp(t), "frame_id": frame, "pose": {"position": position, "orientation": orientation}})
}

fn transform(t: f64, parent: &str, child: &str, p: &Pose) -> Value {
    let (translation, rotation) = pose_json(p);
    json!({"timestamp": stamp(t), "parent_frame_id": parent, "child_frame_id": child,
           "translation": translation, "rotation": rotation})
}

fn log(t: f64, level: u8, message: String) -> Value {
    json!({"timestamp": stamp(t), "level": level, "message": message, "name": "fastumi.quality", "file": "", "line": 0})
}

/// Exports one episode to `out` (written under a temporary name, renamed when complete).
pub fn export_mcap(input: &Path, out: &Path, opts: &McapOptions) -> Result<McapSummary> {
    if out.exists() {
        return Err(Error::config(
            "--out",
            format!("{} already exists", out.display()),
        ));
    }
    let ctx = input.display().to_string();
    let bad = |detail: String| Error::invalid_data(&ctx, detail);
    let reader = EpisodeReader::open(input)?;
    let info = reader.images();
    let ep = reader.read_without_images()?;
    let n = ep.len();
    if n == 0 {
        return Err(bad("the episode has no steps".into()));
    }
    if info.frames != n {
        return Err(bad(format!(
            "{} frames for {n} steps (observations/qpos rows)",
            info.frames
        )));
    }
    let rate = crate::lerobot::episode_rate_hz(&ep).unwrap_or(30.0);
    let times: Vec<f64> = if ep.step_time_s.len() == n {
        let t0 = ep.step_time_s.first().copied().unwrap_or(0.0);
        ep.step_time_s.iter().map(|t| t - t0).collect()
    } else {
        (0..n).map(|i| i as f64 / rate).collect()
    };
    if let Some(i) = times.iter().position(|t| !t.is_finite()) {
        return Err(bad(format!("step time {i} is not finite")));
    }
    let mut events: Vec<(f64, Event)> = Vec::new();
    for (i, t) in times.iter().enumerate() {
        events.push((*t, Event::Image(i)));
    }
    match ep.qpos.layout {
        QposLayout::Pose => {
            let tracker = ep.qpos.poses().map_err(|e| bad(e.to_string()))?;
            let (tcp, conv) = absolute_tcp(&opts.frames, &tracker)?;
            events.push((
                0.0,
                Event::Json(
                    "/tf",
                    transform(0.0, "base", "tracker_world", conv.base_from_world()),
                ),
            ));
            for ((t, p), c) in times.iter().zip(&tracker).zip(&tcp) {
                events.push((
                    *t,
                    Event::Json("/tf", transform(*t, "tracker_world", "tracker", p)),
                ));
                events.push((
                    *t,
                    Event::Json("/tracker/pose", pose_in_frame(*t, "tracker_world", p)),
                ));
                events.push((*t, Event::Json("/tf", transform(*t, "base", "tcp", c))));
                events.push((*t, Event::Json("/tcp/pose", pose_in_frame(*t, "base", c))));
            }
        }
        QposLayout::PoseGripper => {
            let tcp = ep.qpos.poses().map_err(|e| bad(e.to_string()))?;
            let relative = ep.meta.attrs.contains_key("relative_mode");
            let (topic, parent) = if relative {
                ("/tcp/relative", "tcp_reference")
            } else {
                ("/tcp/pose", "base")
            };
            for (t, c) in times.iter().zip(&tcp) {
                if !relative {
                    events.push((*t, Event::Json("/tf", transform(*t, "base", "tcp", c))));
                }
                events.push((*t, Event::Json(topic, pose_in_frame(*t, parent, c))));
            }
        }
        QposLayout::JointsGripper => {
            let dof = ep.qpos.columns.saturating_sub(1);
            let names: Vec<String> = match ep.meta.attrs.get("joint_names") {
                Some(fastumi_sdk::episode::AttrValue::Text(s)) => {
                    s.split(',').map(str::to_string).collect()
                }
                _ if opts.joint_names.len() == dof => opts.joint_names.clone(),
                _ => (1..=dof).map(|j| format!("joint{j}")).collect(),
            };
            for (i, t) in times.iter().enumerate() {
                let row = ep.qpos.row(i).unwrap_or(&[]);
                let (joints, grip) = row.split_at(dof.min(row.len()));
                if let Some(v) = row.iter().find(|v| !v.is_finite()) {
                    return Err(bad(format!("joint row {i} holds {v}")));
                }
                events.push((
                    *t,
                    Event::Json(
                        "/joint_states",
                        json!({
                    "timestamp": stamp(*t), "name": names, "position": joints,
                    "gripper_opening": grip.first().copied().unwrap_or(0.0)}),
                    ),
                ));
            }
        }
        QposLayout::Other => {
            return Err(bad(format!(
                "observations/qpos has {} columns of unknown meaning",
                ep.qpos.columns
            )));
        }
    }
    if let Some(s) = &ep.tracker {
        let t0 = ep.step_time_s.first().copied().unwrap_or(0.0);
        for (t, p) in s.time_s.iter().zip(&s.poses) {
            let t = t - t0;
            if t.is_finite() && t >= 0.0 {
                events.push((
                    t,
                    Event::Json("/tracker/raw", pose_in_frame(t, "tracker_world", p)),
                ));
            }
        }
    }
    if let Some(g) = &ep.gripper {
        if g.width_m.len() != n || g.detection.len() != n {
            return Err(bad(format!(
                "gripper width track has {} rows for {n} steps",
                g.width_m.len()
            )));
        }
        for ((t, w), d) in times.iter().zip(&g.width_m).zip(&g.detection) {
            if w.is_finite() {
                events.push((
                    *t,
                    Event::Json(
                        "/gripper/width",
                        json!({"timestamp": stamp(*t), "width_m": w,
                    "left_marker_seen": d & 1 != 0, "right_marker_seen": d & 2 != 0}),
                    ),
                ));
            }
        }
    }
    // Quality flags as log lines at the time they start.
    if !ep.meta.complete {
        let why = ep
            .meta
            .incomplete_reason
            .clone()
            .unwrap_or_else(|| "no reason recorded".into());
        events.push((
            0.0,
            Event::Json(
                "/quality",
                log(0.0, 3, format!("recording incomplete: {why}")),
            ),
        ));
    }
    let mut start = None;
    for (i, f) in ep.pose_filled.iter().chain(std::iter::once(&0)).enumerate() {
        match (start, *f != 0) {
            (None, true) => start = Some(i),
            (Some(s), false) => {
                let t = times.get(s).copied().unwrap_or(0.0);
                events.push((
                    t,
                    Event::Json(
                        "/quality",
                        log(
                            t,
                            3,
                            format!("poses re-filled by interpolation at steps {s}..{}", i - 1),
                        ),
                    ),
                ));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(q) = &ep.meta.quality {
        for f in q
            .get("flags")
            .and_then(|f| f.as_array())
            .into_iter()
            .flatten()
        {
            let t = f.get("start_s").and_then(Value::as_f64).unwrap_or(0.0);
            let kind = f.get("kind").and_then(Value::as_str).unwrap_or("flag");
            let peak = f.get("peak").and_then(Value::as_f64).unwrap_or(f64::NAN);
            let limit = f.get("limit").and_then(Value::as_f64).unwrap_or(f64::NAN);
            let end = f.get("end_s").and_then(Value::as_f64).unwrap_or(t);
            events.push((
                t,
                Event::Json(
                    "/quality",
                    log(
                        t,
                        3,
                        format!("{kind} flag {t:.3}..{end:.3} s: peak {peak:.4}, limit {limit:.4}"),
                    ),
                ),
            ));
        }
        let passed = q.get("passed").and_then(Value::as_bool);
        let failures: Vec<String> = q
            .get("failures")
            .and_then(|f| f.as_array())
            .into_iter()
            .flatten()
            .filter_map(|v| v.as_str().map(str::to_string))
            .collect();
        match passed {
            Some(true) => events.push((
                0.0,
                Event::Json("/quality", log(0.0, 2, "quality check passed".into())),
            )),
            Some(false) => events.push((
                0.0,
                Event::Json(
                    "/quality",
                    log(
                        0.0,
                        4,
                        format!("quality check failed: {}", failures.join("; ")),
                    ),
                ),
            )),
            None => {}
        }
    }
    events.sort_by(|a, b| a.0.total_cmp(&b.0));

    // The file appears under `out` only when complete (fastumi_sdk::atomic).
    let mut topics = BTreeMap::new();
    fastumi_sdk::atomic::write_with(out, &fastumi_sdk::atomic::temp_path(out), true, |tmp| {
        topics = write_file(tmp, &reader, info, opts, &events)?;
        Ok(())
    })?;
    let bytes = std::fs::metadata(out).map(|m| m.len()).unwrap_or(0);
    Ok(McapSummary {
        input: input.to_path_buf(),
        output: out.to_path_buf(),
        topics,
        bytes,
    })
}

fn write_file(
    path: &Path,
    reader: &EpisodeReader,
    info: fastumi_sdk::episode::ImageInfo,
    opts: &McapOptions,
    events: &[(f64, Event)],
) -> Result<BTreeMap<String, u64>> {
    let file = File::create(path).map_err(|e| Error::io("creating", path, e))?;
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .profile("")
        .library(concat!("fastumi-export ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(ExportError::from)?;
    let topics: [(&str, &str, Value); 9] = [
        (
            "/camera/front",
            "foxglove.CompressedImage",
            schemas::compressed_image(),
        ),
        ("/tf", "foxglove.FrameTransform", schemas::frame_transform()),
        (
            "/tracker/pose",
            "foxglove.PoseInFrame",
            schemas::pose_in_frame(),
        ),
        (
            "/tracker/raw",
            "foxglove.PoseInFrame",
            schemas::pose_in_frame(),
        ),
        (
            "/tcp/pose",
            "foxglove.PoseInFrame",
            schemas::pose_in_frame(),
        ),
        (
            "/tcp/relative",
            "foxglove.PoseInFrame",
            schemas::pose_in_frame(),
        ),
        (
            "/joint_states",
            "fastumi.JointState",
            schemas::joint_state(),
        ),
        (
            "/gripper/width",
            "fastumi.GripperWidth",
            schemas::gripper_width(),
        ),
        ("/quality", "foxglove.Log", schemas::log()),
    ];
    // Only topics that get messages get a channel.
    let used: std::collections::BTreeSet<&str> = events
        .iter()
        .map(|(_, e)| match e {
            Event::Image(_) => "/camera/front",
            Event::Json(t, _) => *t,
        })
        .collect();
    let mut channels: BTreeMap<&str, u16> = BTreeMap::new();
    for (topic, name, schema) in &topics {
        if !used.contains(topic) {
            continue;
        }
        let data = serde_json::to_vec(schema).map_err(ExportError::from)?;
        let sid = w
            .add_schema(name, "jsonschema", &data)
            .map_err(ExportError::from)?;
        let cid = w
            .add_channel(sid, topic, "json", &BTreeMap::new())
            .map_err(ExportError::from)?;
        channels.insert(topic, cid);
    }
    let (out_w, out_h) = opts.size.resolve(info.width, info.height);
    if out_w > u16::MAX as u32 || out_h > u16::MAX as u32 {
        return Err(Error::config(
            "--size",
            "images larger than 65535 px do not fit a JPEG",
        ));
    }
    let b64 = base64::engine::general_purpose::STANDARD;
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    for (seq, (t, e)) in events.iter().enumerate() {
        let (topic, body) = match e {
            Event::Image(i) => {
                let frame = reader.frame(*i)?;
                let frame = crop_resize(frame, info.width, info.height, out_w, out_h)?;
                let mut jpeg = Vec::new();
                let color = match info.order {
                    ChannelOrder::Bgr => jpeg_encoder::ColorType::Bgr,
                    ChannelOrder::Rgb => jpeg_encoder::ColorType::Rgb,
                };
                jpeg_encoder::Encoder::new(&mut jpeg, opts.jpeg_quality.clamp(1, 100))
                    .encode(&frame, out_w as u16, out_h as u16, color)
                    .map_err(ExportError::from)?;
                let msg = json!({"timestamp": stamp(*t), "frame_id": "camera", "format": "jpeg", "data": b64.encode(&jpeg)});
                (
                    "/camera/front",
                    serde_json::to_vec(&msg).map_err(ExportError::from)?,
                )
            }
            Event::Json(topic, v) => (*topic, serde_json::to_vec(v).map_err(ExportError::from)?),
        };
        let Some(&channel_id) = channels.get(topic) else {
            continue;
        };
        let ns = (t.max(0.0) * 1e9).round() as u64;
        w.write_to_known_channel(
            &MessageHeader {
                channel_id,
                sequence: seq as u32,
                log_time: ns,
                publish_time: ns,
            },
            &body,
        )
        .map_err(ExportError::from)?;
        *counts.entry(topic.to_string()).or_default() += 1;
    }
    w.finish().map_err(ExportError::from)?;
    let file = w
        .into_inner()
        .into_inner()
        .map_err(|e| Error::io("writing", path, e.into_error()))?;
    file.sync_all().map_err(|e| Error::io("syncing", path, e))?;
    Ok(counts)
}
