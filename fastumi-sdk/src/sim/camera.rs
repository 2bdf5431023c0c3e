//! A simulated wrist camera: a GoPro-like fisheye view with the two fingertip markers.
//!
//! Each frame shows a textured table scene inside the fisheye circle (black margins around
//! it, as the GoPro's fisheye images have), shifted as the hand moves, and at the bottom the
//! two fingertip markers: real ArUco `DICT_4X4_50` markers (ids 0 and 1 by default) on white
//! fingertip pads, whose centre distance follows the scenario's gripper opening linearly
//! between `d_min_px` (closed) and `d_max_px` (open). So the width pipeline can be checked
//! against ground truth: [`SimCamera::ground_truth_width`].
//!
//! Rendering is cheap by design (a row copy of a pre-rendered texture plus two small marker
//! patches), so a simulated 1080p60 stream costs a few milliseconds per frame and leaves the
//! pipeline, not the simulator, as what a benchmark measures.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use async_trait::async_trait;
use bytes::Bytes;
use serde::{Deserialize, Serialize};

use super::rng::SimRng;
use super::scenario::Scenario;
use crate::aruco::{MARKER_CELLS, marker_cells};
use crate::clock::{Clock, Timestamp};
use crate::device::{Camera, DeviceInfo, Frame, PixelFormat, Stamped};
use crate::error::{Error, Result};

/// The public FastUMI tooling's marker distance when closed, at 1920 px image width.
pub const D_MIN_PX_1920: f64 = 140.0;
/// The public FastUMI tooling's marker distance when fully open, at 1920 px image width.
pub const D_MAX_PX_1920: f64 = 566.0;

/// Settings of [`SimCamera`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimCameraConfig {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Frame rate (Hz).
    pub rate_hz: f64,
    /// Pixel layout: `bgr8`, `rgb8`, `gray8` or `yuyv`.
    pub format: PixelFormat,
    /// Texture seed.
    pub seed: u64,
    /// Marker ids on the left and right fingertip.
    pub marker_ids: [usize; 2],
    /// Marker side (px, black border included); default 6% of the width.
    pub marker_size_px: Option<f64>,
    /// Marker centre distance when closed (px); default 140 px scaled to the width.
    pub d_min_px: Option<f64>,
    /// Marker centre distance when fully open (px); default 566 px scaled to the width.
    pub d_max_px: Option<f64>,
    /// Delay between exposure and arrival on the host (s): a frame stamped at `t` shows
    /// the scene at `t - latency_s`, as a capture card's frames do (`fastumi
    /// calibrate-latency` measures it).
    pub latency_s: f64,
    /// A marker fixed in the world that the handheld looks at: the target of
    /// `fastumi calibrate-latency` (with the scenario's `motion = "wave"`).
    pub world_marker: Option<WorldMarker>,
    /// Every `drop_every`-th frame never arrives (a gap in the sequence numbers), as when
    /// a capture card's driver drops frames.
    pub drop_every: Option<u64>,
    /// Stop delivering at this time (s), to simulate a stalled capture card.
    pub stall_at_s: Option<f64>,
    /// How long `next_frame` waits before reporting a stalled stream (s).
    pub timeout_s: f64,
}

impl Default for SimCameraConfig {
    fn default() -> Self {
        SimCameraConfig {
            width: 1920,
            height: 1080,
            rate_hz: 60.0,
            format: PixelFormat::Bgr8,
            seed: 1,
            marker_ids: [0, 1],
            marker_size_px: None,
            d_min_px: None,
            d_max_px: None,
            latency_s: 0.0,
            world_marker: None,
            drop_every: None,
            stall_at_s: None,
            timeout_s: 0.5,
        }
    }
}

impl SimCameraConfig {
    fn scale(&self) -> f64 {
        self.width as f64 / 1920.0
    }
    /// The marker side in pixels.
    pub fn marker_size(&self) -> f64 {
        self.marker_size_px.unwrap_or(0.06 * self.width as f64)
    }
    /// The closed marker distance in pixels.
    pub fn d_min(&self) -> f64 {
        self.d_min_px.unwrap_or(D_MIN_PX_1920 * self.scale())
    }
    /// The open marker distance in pixels.
    pub fn d_max(&self) -> f64 {
        self.d_max_px.unwrap_or(D_MAX_PX_1920 * self.scale())
    }
    /// The image row of the marker centres.
    pub fn marker_row(&self) -> f64 {
        self.height as f64 - 0.95 * self.marker_size()
    }
}

/// A printed ArUco marker fixed in the world, seen through an equidistant fisheye lens
/// (image distance from the centre = `focal_px` x angle off the axis).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldMarker {
    /// `DICT_4X4_50` id (not one of the fingertip ids).
    pub id: usize,
    /// Centre in the tracker's world frame (m); default half a metre ahead of the start.
    pub position_m: [f64; 3],
    /// Side, black border included (m).
    pub side_m: f64,
    /// Pixels per radian off the image centre; default width / 2.2 (a GoPro-wide view).
    pub focal_px: Option<f64>,
}

impl Default for WorldMarker {
    fn default() -> Self {
        WorldMarker {
            id: 7,
            position_m: [0.0, 0.0, -0.5],
            side_m: 0.12,
            focal_px: None,
        }
    }
}

impl WorldMarker {
    /// The lens scale for an image `width` px wide (px per radian).
    pub fn focal(&self, width: u32) -> f64 {
        self.focal_px.unwrap_or(width as f64 / 2.2)
    }
}

/// Where the markers of one frame were drawn: the ground truth a detector is checked on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerTruth {
    /// Centres of the left and right marker (px).
    pub centers: [(f64, f64); 2],
    /// The gripper opening shown (m).
    pub width_m: f64,
}

/// A simulated fisheye camera following a [`Scenario`].
#[derive(Debug)]
pub struct SimCamera<C> {
    config: SimCameraConfig,
    scenario: Arc<Scenario>,
    clock: C,
    bpp: usize,
    texture: Vec<u8>,
    tex_w: usize,
    margin: usize,
    /// Visible span `[x0, x1)` of each row inside the fisheye circle.
    spans: Vec<(usize, usize)>,
    started_at: Option<Timestamp>,
    next_index: u64,
    /// Set by [`Self::stall_switch`]'s holder: the stream goes silent at once, as with
    /// `stall_at_s`.
    stalled: Arc<AtomicBool>,
}

impl<C: Clock> SimCamera<C> {
    /// A camera watching `scenario` on `clock`.
    pub fn new(config: SimCameraConfig, scenario: Arc<Scenario>, clock: C) -> Result<Self> {
        let bpp = match config.format {
            PixelFormat::Bgr8 | PixelFormat::Rgb8 => 3,
            PixelFormat::Gray8 => 1,
            PixelFormat::Yuyv => 2,
            PixelFormat::Mjpeg => {
                return Err(Error::Unsupported {
                    what: "MJPEG output".into(),
                    by: "the simulated camera".into(),
                });
            }
        };
        if config.width < 64 || config.height < 36 || config.width % 2 == 1 {
            return Err(Error::config(
                "sim camera",
                format!(
                    "size {}x{}: need an even width >= 64 and height >= 36",
                    config.width, config.height
                ),
            ));
        }
        if !(config.rate_hz.is_finite() && config.rate_hz > 0.0) {
            return Err(Error::config(
                "sim camera",
                format!("rate_hz = {}", config.rate_hz),
            ));
        }
        if let Some(m) = &config.world_marker {
            if marker_cells(m.id).is_none() || config.marker_ids.contains(&m.id) {
                return Err(Error::config(
                    "sim camera",
                    format!(
                        "world marker id {} must be in DICT_4X4_50 and not a fingertip id",
                        m.id
                    ),
                ));
            }
            if !(m.side_m > 0.0 && m.position_m.iter().all(|v| v.is_finite())) {
                return Err(Error::config(
                    "sim camera",
                    "world marker needs side_m > 0 and a finite position",
                ));
            }
        }
        for id in config.marker_ids {
            if marker_cells(id).is_none() {
                return Err(Error::config(
                    "sim camera",
                    format!("marker id {id} is not in DICT_4X4_50 (0..49)"),
                ));
            }
        }
        let (w, h) = (config.width as usize, config.height as usize);
        // An even margin keeps YUYV pixel pairs aligned when the texture shifts.
        let margin = ((w / 16) & !1).max(2);
        let tex_w = w + 2 * margin;
        let tex_h = h + 2 * margin;
        let texture = render_texture(tex_w, tex_h, config.format, config.seed);
        let (cx, cy, radius) = (w as f64 / 2.0, h as f64 / 2.0, 0.47 * w as f64);
        let spans = (0..h)
            .map(|y| {
                let dy = y as f64 + 0.5 - cy;
                let half = (radius * radius - dy * dy).max(0.0).sqrt();
                let x0 = ((cx - half).max(0.0) as usize) & !1;
                let x1 = (((cx + half).min(w as f64)) as usize).max(x0) & !1;
                (x0, x1)
            })
            .collect();
        Ok(SimCamera {
            bpp,
            texture,
            tex_w,
            margin,
            spans,
            config,
            scenario,
            clock,
            started_at: None,
            next_index: 0,
            stalled: Arc::new(AtomicBool::new(false)),
        })
    }

    /// A switch that stalls the stream while the device runs (store `true`): the fault
    /// `stall_at_s` injects at a set time, for tests that decide when (the conformance
    /// suites' stall injector).
    pub fn stall_switch(&self) -> Arc<AtomicBool> {
        self.stalled.clone()
    }

    /// The gripper opening (m) visible at `t_s` seconds after start.
    pub fn ground_truth_width(&self, t_s: f64) -> f64 {
        self.scenario.gripper_width_at(t_s)
    }

    /// Where the markers are drawn at `t_s` seconds after start, in pixel coordinates whose
    /// integer values are pixel centres (OpenCV's convention).
    pub fn marker_truth(&self, t_s: f64) -> MarkerTruth {
        let c = &self.config;
        let width_m = self.scenario.gripper_width_at(t_s);
        let max = self.scenario.config().max_width_m;
        let d = c.d_min() + (c.d_max() - c.d_min()) * (width_m / max).clamp(0.0, 1.0);
        let (cx, cy) = (c.width as f64 / 2.0, c.marker_row());
        MarkerTruth {
            centers: [(cx - d / 2.0, cy), (cx + d / 2.0, cy)],
            width_m,
        }
    }

    /// Where the world marker appears at `t_s` seconds after start: centre (px, OpenCV
    /// convention), side (px) and in-image rotation (rad); `None` without one or when it
    /// is behind the camera.
    pub fn world_marker_view(&self, t_s: f64) -> Option<((f64, f64), f64, f64)> {
        let m = self.config.world_marker.as_ref()?;
        let pose = self.scenario.pose_at(t_s);
        let [x, y, z] = m.position_m;
        // The camera looks along the tracker's -Z, +X right, +Y up.
        let p = pose.inverse_transform_point(&nalgebra::Point3::new(x, y, z));
        let depth = -p.z;
        if depth < 0.05 {
            return None;
        }
        let f = m.focal(self.config.width);
        let (ax, ay) = (p.x.atan2(depth), (-p.y).atan2(depth));
        let (cx, cy) = (
            self.config.width as f64 / 2.0,
            self.config.height as f64 / 2.0,
        );
        let up = pose.rotation.inverse() * nalgebra::Vector3::y();
        Some((
            (cx + f * ax, cy + f * ay),
            f * m.side_m / depth,
            up.x.atan2(up.y),
        ))
    }

    /// Its settings.
    pub fn config(&self) -> &SimCameraConfig {
        &self.config
    }

    /// Renders the frame seen at `t_s` seconds after start.
    pub fn render(&self, t_s: f64) -> Vec<u8> {
        let c = &self.config;
        let (w, h, bpp) = (c.width as usize, c.height as usize, self.bpp);
        let mut buf = vec![0u8; w * h * bpp];
        // The view slides over the texture as the hand translates and turns.
        let pose = self.scenario.pose_at(t_s);
        // Tracker frame: turning about +Y (up) pans the view, tilting about +X tilts it.
        let (tilt_x, pan_y, _) = pose.rotation.euler_angles();
        let t = pose.translation.vector;
        let m = self.margin as f64;
        let ox = (m + (t.x + 0.3 * pan_y) * 2.0 * m).clamp(0.0, 2.0 * m) as usize & !1;
        let oy = (m + (-t.y + 0.3 * tilt_x) * 2.0 * m).clamp(0.0, 2.0 * m) as usize;
        for (y, &(x0, x1)) in self.spans.iter().enumerate() {
            if x1 <= x0 {
                continue;
            }
            let src = ((y + oy) * self.tex_w + x0 + ox) * bpp;
            let dst = (y * w + x0) * bpp;
            let n = (x1 - x0) * bpp;
            buf[dst..dst + n].copy_from_slice(&self.texture[src..src + n]);
        }
        if let (Some(m), Some(((mx, my), side, angle))) =
            (&c.world_marker, self.world_marker_view(t_s))
        {
            draw_marker(
                &mut buf,
                w,
                h,
                c.format,
                m.id,
                mx + 0.5,
                my + 0.5,
                side,
                angle,
            );
        }
        let truth = self.marker_truth(t_s);
        let max = self.scenario.config().max_width_m;
        // The jaws tilt a little as they close, as real fingertips do.
        let tilt = 0.12 * (1.0 - (truth.width_m / max).clamp(0.0, 1.0));
        for (side, (&id, &(mx, my))) in c.marker_ids.iter().zip(&truth.centers).enumerate() {
            let angle = if side == 0 { tilt } else { -tilt };
            // Truth is in OpenCV's convention (pixel centres at integer coordinates); the
            // rasterizer's pixel centres sit at +0.5.
            draw_marker(
                &mut buf,
                w,
                h,
                c.format,
                id,
                mx + 0.5,
                my + 0.5,
                c.marker_size(),
                angle,
            );
        }
        buf
    }
}

/// A deterministic table-top texture: a wood-like base, a checkered mat and a few objects.
fn render_texture(w: usize, h: usize, format: PixelFormat, seed: u64) -> Vec<u8> {
    let mut rng = SimRng::new(seed, 0x7465_7874);
    // Coarse value noise on a 32 px grid, interpolated bilinearly.
    let cell = 32usize;
    let (gw, gh) = (w / cell + 2, h / cell + 2);
    let grid: Vec<f64> = (0..gw * gh).map(|_| rng.uniform()).collect();
    let objects: Vec<(f64, f64, f64, [u8; 3])> = (0..6)
        .map(|_| {
            let color = [
                (rng.uniform() * 200.0) as u8 + 30,
                (rng.uniform() * 200.0) as u8 + 30,
                (rng.uniform() * 200.0) as u8 + 30,
            ];
            (
                rng.range(0.1, 0.9) * w as f64,
                rng.range(0.1, 0.6) * h as f64,
                rng.range(0.03, 0.08) * w as f64,
                color,
            )
        })
        .collect();
    let bpp = match format {
        PixelFormat::Gray8 => 1,
        PixelFormat::Yuyv => 2,
        _ => 3,
    };
    let mut out = vec![0u8; w * h * bpp];
    let check = (w / 24).max(4);
    for y in 0..h {
        let gy = y as f64 / cell as f64;
        let (iy, fy) = (gy as usize, gy.fract());
        for x in 0..w {
            let gx = x as f64 / cell as f64;
            let (ix, fx) = (gx as usize, gx.fract());
            let g = |i: usize, j: usize| grid[j * gw + i];
            let n = g(ix, iy) * (1.0 - fx) * (1.0 - fy)
                + g(ix + 1, iy) * fx * (1.0 - fy)
                + g(ix, iy + 1) * (1.0 - fx) * fy
                + g(ix + 1, iy + 1) * fx * fy;
            let mut rgb = [110.0 + 60.0 * n, 80.0 + 40.0 * n, 50.0 + 25.0 * n];
            if y > h / 2 && ((x / check) + (y / check)) % 2 == 0 {
                rgb = [rgb[0] * 0.6, rgb[1] * 0.7, rgb[2] * 0.8];
            }
            for &(ox, oy, r, color) in &objects {
                let (dx, dy) = (x as f64 - ox, y as f64 - oy);
                if dx * dx + dy * dy < r * r {
                    rgb = [color[0] as f64, color[1] as f64, color[2] as f64];
                }
            }
            let [r, g_, b] = rgb.map(|v| v.clamp(0.0, 255.0) as u8);
            let i = (y * w + x) * bpp;
            match format {
                PixelFormat::Bgr8 => out[i..i + 3].copy_from_slice(&[b, g_, r]),
                PixelFormat::Rgb8 => out[i..i + 3].copy_from_slice(&[r, g_, b]),
                PixelFormat::Gray8 => out[i] = luma(r, g_, b),
                PixelFormat::Yuyv => {
                    out[i] = luma(r, g_, b);
                    // Chroma is shared by a pixel pair: U on even pixels, V on odd ones.
                    let (rf, gf, bf) = (r as f64, g_ as f64, b as f64);
                    out[i + 1] = if x % 2 == 0 {
                        (128.0 - 0.1687 * rf - 0.3313 * gf + 0.5 * bf).clamp(0.0, 255.0) as u8
                    } else {
                        (128.0 + 0.5 * rf - 0.4187 * gf - 0.0813 * bf).clamp(0.0, 255.0) as u8
                    };
                }
                PixelFormat::Mjpeg => {}
            }
        }
    }
    out
}

fn luma(r: u8, g: u8, b: u8) -> u8 {
    (0.299 * r as f64 + 0.587 * g as f64 + 0.114 * b as f64)
        .round()
        .clamp(0.0, 255.0) as u8
}

fn put_gray(buf: &mut [u8], w: usize, x: usize, y: usize, format: PixelFormat, v: u8) {
    match format {
        PixelFormat::Bgr8 | PixelFormat::Rgb8 => {
            let i = (y * w + x) * 3;
            buf[i..i + 3].fill(v);
        }
        PixelFormat::Gray8 => buf[y * w + x] = v,
        PixelFormat::Yuyv => {
            let i = (y * w + x) * 2;
            buf[i] = v;
            buf[i + 1] = 128;
        }
        PixelFormat::Mjpeg => {}
    }
}

/// Draws marker `id` centred at `(cx, cy)` with side `size` (border included) rotated by
/// `angle`, on a white pad one cell wider on each side, anti-aliased by 4x4 supersampling.
#[allow(clippy::too_many_arguments)]
fn draw_marker(
    buf: &mut [u8],
    w: usize,
    h: usize,
    format: PixelFormat,
    id: usize,
    cx: f64,
    cy: f64,
    size: f64,
    angle: f64,
) {
    let Some(cells) = marker_cells(id) else {
        return;
    };
    let cell = size / MARKER_CELLS as f64;
    let pad = size / 2.0 + cell;
    let (s, c) = angle.sin_cos();
    let reach = pad * (s.abs() + c.abs()) + 1.0;
    let (x0, x1) = (
        (cx - reach).floor().max(0.0) as usize,
        ((cx + reach).ceil() as usize).min(w),
    );
    let (y0, y1) = (
        (cy - reach).floor().max(0.0) as usize,
        ((cy + reach).ceil() as usize).min(h),
    );
    // What a point (in image coordinates relative to the centre) shows: None off the pad,
    // else whether it is white.
    let sample = |px: f64, py: f64| -> Option<bool> {
        let u = c * px + s * py;
        let v = -s * px + c * py;
        if u.abs() >= pad || v.abs() >= pad {
            return None;
        }
        let (fu, fv) = ((u + size / 2.0) / cell, (v + size / 2.0) / cell);
        let n = MARKER_CELLS as f64;
        Some(if fu < 0.0 || fv < 0.0 || fu >= n || fv >= n {
            true
        } else {
            cells[fv as usize][fu as usize]
        })
    };
    const SS: usize = 4;
    let full = (SS * SS) as u32;
    for y in y0..y1 {
        for x in x0..x1 {
            let (px, py) = (x as f64 - cx, y as f64 - cy);
            // A pixel whose four corners agree is uniform: no need to supersample it.
            let corners = [
                sample(px, py),
                sample(px + 1.0, py),
                sample(px, py + 1.0),
                sample(px + 1.0, py + 1.0),
            ];
            let (white, inside) = if corners.iter().all(|k| *k == corners[0]) {
                match corners[0] {
                    None => continue,
                    Some(true) => (full, full),
                    Some(false) => (0, full),
                }
            } else {
                let (mut white, mut inside) = (0u32, 0u32);
                for sy in 0..SS {
                    for sx in 0..SS {
                        let qx = px + (sx as f64 + 0.5) / SS as f64;
                        let qy = py + (sy as f64 + 0.5) / SS as f64;
                        if let Some(is_white) = sample(qx, qy) {
                            inside += 1;
                            white += is_white as u32;
                        }
                    }
                }
                if inside == 0 {
                    continue;
                }
                (white, inside)
            };
            // Blend with what is underneath on the pad's edge.
            let under = match format {
                PixelFormat::Bgr8 | PixelFormat::Rgb8 => buf[(y * w + x) * 3],
                PixelFormat::Gray8 => buf[y * w + x],
                PixelFormat::Yuyv => buf[(y * w + x) * 2],
                PixelFormat::Mjpeg => 0,
            } as u32;
            let marker_value = (245 * white + 10 * (inside - white)) / inside;
            let v = (marker_value * inside + under * (full - inside)) / full;
            put_gray(buf, w, x, y, format, v as u8);
        }
    }
}

#[async_trait]
impl<C: Clock + 'static> Camera for SimCamera<C> {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(DeviceInfo {
            backend: "sim".into(),
            vendor: "FastUMI SDK".into(),
            model: format!(
                "SimCamera {}x{} fisheye",
                self.config.width, self.config.height
            ),
            serial: Some(format!("sim-{}", self.config.seed)),
            firmware: None,
        })
    }

    fn nominal_rate_hz(&self) -> Result<f64> {
        Ok(self.config.rate_hz)
    }

    async fn start(&mut self) -> Result<()> {
        self.started_at = Some(self.clock.now());
        self.next_index = 0;
        Ok(())
    }

    async fn stop(&mut self) -> Result<()> {
        self.started_at = None;
        Ok(())
    }

    async fn next_frame(&mut self) -> Result<Stamped<Frame>> {
        let Some(t0) = self.started_at else {
            return Err(Error::not_enabled("sim camera", "next_frame", "start()"));
        };
        if let Some(n) = self.config.drop_every.filter(|&n| n > 1)
            && (self.next_index + 1) % n == 0
        {
            self.next_index += 1;
        }
        let t_s = self.next_index as f64 / self.config.rate_hz;
        if self.stalled.load(Ordering::SeqCst) || self.config.stall_at_s.is_some_and(|s| t_s >= s) {
            let timeout = Duration::from_secs_f64(self.config.timeout_s.max(0.0));
            self.clock.sleep(timeout).await;
            return Err(Error::Timeout {
                op: "sim camera next_frame".into(),
                after: timeout,
            });
        }
        let host = t0 + Duration::from_secs_f64(t_s + self.config.latency_s.max(0.0));
        self.clock.sleep_until(host).await;
        let sequence = self.next_index;
        self.next_index += 1;
        let data = Bytes::from(self.render(t_s));
        Ok(Stamped::new(
            host,
            Frame {
                width: self.config.width,
                height: self.config.height,
                format: self.config.format,
                sequence,
                data,
            },
        )
        .with_device_time(t_s))
    }
}
