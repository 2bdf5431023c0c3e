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
    /// The lens and sensor's blur: the sigma (px) of a Gaussian point spread function,
    /// applied over each pixel's area. The default 0.7 px is about what a good lens and
    /// sensor deliver (MTF50 near 0.27 cycles/px); 0 draws the scene point-sampled, with hard
    /// edges no camera records (and that chroma subsampling, e.g. a yuv420p video, cannot
    /// keep). The table scene and the fisheye circle's edge are drawn with it; the markers
    /// are area-sampled (their own 4x4 supersampling) with or without it.
    pub lens_blur_px: f64,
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
            lens_blur_px: 0.7,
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
    /// The pixels on the circle's blurred edge, outside the spans: `(x, y, coverage / 256)`.
    edge: Vec<(u32, u32, u16)>,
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
        if !(config.lens_blur_px.is_finite() && (0.0..=20.0).contains(&config.lens_blur_px)) {
            return Err(Error::config(
                "sim camera",
                format!("lens_blur_px = {}: need 0..=20 px", config.lens_blur_px),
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
        let edge_of = Edge::new(config.lens_blur_px);
        let texture = render_texture(tex_w, tex_h, config.format, config.seed, &edge_of);
        let (cx, cy, radius) = (w as f64 / 2.0, h as f64 / 2.0, 0.47 * w as f64);
        let mut edge = Vec::new();
        let spans = (0..h)
            .map(|y| {
                let dy = y as f64 + 0.5 - cy;
                let half = (radius * radius - dy * dy).max(0.0).sqrt();
                if edge_of.sharp() {
                    let x0 = ((cx - half).max(0.0) as usize) & !1;
                    let x1 = (((cx + half).min(w as f64)) as usize).max(x0) & !1;
                    return (x0, x1);
                }
                // Fully covered pixels are copied in even-aligned runs (YUYV pairs); the
                // rest of the blurred rim is blended pixel by pixel.
                let reach = edge_of.reach();
                let inner = (radius - reach).max(0.0);
                let inner_half = (inner * inner - dy * dy).max(0.0).sqrt();
                let (mut x0, mut x1) = (0, 0);
                if inner_half > 0.0 {
                    x0 = (((cx - inner_half).max(0.0).ceil() as usize) + 1) & !1;
                    x1 = ((((cx + inner_half).min(w as f64)).floor() as usize) & !1).max(x0);
                }
                let outer = radius + reach;
                let outer_half = (outer * outer - dy * dy).max(0.0).sqrt();
                let lo = (cx - outer_half).floor().max(0.0) as usize;
                let hi = ((cx + outer_half).ceil() as usize).min(w);
                for x in (lo..hi).filter(|x| !(x0..x1).contains(x)) {
                    let dx = x as f64 + 0.5 - cx;
                    let a = edge_of.coverage(radius - (dx * dx + dy * dy).sqrt());
                    let a = (a * 256.0).round() as u16;
                    if a > 0 {
                        edge.push((x as u32, y as u32, a));
                    }
                }
                (x0, x1)
            })
            .collect();
        Ok(SimCamera {
            bpp,
            texture,
            tex_w,
            margin,
            spans,
            edge,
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
        let yuyv = c.format == PixelFormat::Yuyv;
        for &(x, y, a) in &self.edge {
            let (x, y, a) = (x as usize, y as usize, a as u32);
            let src = ((y + oy) * self.tex_w + x + ox) * bpp;
            let dst = (y * w + x) * bpp;
            for b in 0..bpp {
                let v = self.texture[src + b] as u32;
                buf[dst + b] = if yuyv && b == 1 {
                    // Chroma fades to neutral, as the picture fades to black.
                    ((128 * (256 - a) + v * a) / 256) as u8
                } else {
                    ((v * a) / 256) as u8
                };
            }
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

/// How an edge in the scene looks in a pixel: the fraction of the pixel a shape covers, as
/// a function of the signed distance (px) from the pixel centre to the shape's edge
/// (positive inside), for a straight edge seen through a Gaussian PSF over the pixel's area.
#[derive(Debug, Clone, Copy)]
struct Edge {
    /// The PSF and pixel aperture together (sigma, px); 0: point sampling.
    sigma: f64,
}

impl Edge {
    fn new(lens_blur_px: f64) -> Edge {
        Edge {
            sigma: if lens_blur_px > 0.0 {
                // A 1 px box has the variance 1/12 px^2.
                (lens_blur_px * lens_blur_px + 1.0 / 12.0).sqrt()
            } else {
                0.0
            },
        }
    }

    fn sharp(&self) -> bool {
        self.sigma == 0.0
    }

    /// Beyond this distance from an edge a pixel is (to 1e-4) fully in or out.
    fn reach(&self) -> f64 {
        4.0 * self.sigma
    }

    fn coverage(&self, d: f64) -> f64 {
        if self.sharp() {
            return if d > 0.0 { 1.0 } else { 0.0 };
        }
        if d >= self.reach() {
            1.0
        } else if d <= -self.reach() {
            0.0
        } else {
            0.5 * (1.0 + erf(d / (self.sigma * std::f64::consts::SQRT_2)))
        }
    }

    /// A square wave of period `2 * cell` over `t`: +1 in even cells, -1 in odd ones, its
    /// steps blurred like an edge.
    fn square_wave(&self, t: f64, cell: f64) -> f64 {
        let k = (t / cell).floor();
        let sign = if k.rem_euclid(2.0) == 0.0 { 1.0 } else { -1.0 };
        let e = t - k * cell;
        sign * (2.0 * self.coverage(e.min(cell - e)) - 1.0)
    }
}

/// The error function (Abramowitz and Stegun 7.1.26, |error| < 1.5e-7).
fn erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let y = 1.0 - poly * (-x * x).exp();
    if x < 0.0 { -y } else { y }
}

/// A deterministic table-top texture: a wood-like base, a checkered mat and a few objects,
/// their edges drawn as `edge` says.
fn render_texture(w: usize, h: usize, format: PixelFormat, seed: u64, edge: &Edge) -> Vec<u8> {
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
            if edge.sharp() {
                if y > h / 2 && ((x / check) + (y / check)) % 2 == 0 {
                    rgb = [rgb[0] * 0.6, rgb[1] * 0.7, rgb[2] * 0.8];
                }
                for &(ox, oy, r, color) in &objects {
                    let (dx, dy) = (x as f64 - ox, y as f64 - oy);
                    if dx * dx + dy * dy < r * r {
                        rgb = [color[0] as f64, color[1] as f64, color[2] as f64];
                    }
                }
            } else {
                // The same scene, each edge blurred: the mat on the lower half (its top edge
                // between rows h/2 and h/2 + 1), a checker of even cells...
                let (xc, yc) = (x as f64 + 0.5, y as f64 + 0.5);
                let lower = edge.coverage(yc - (h / 2 + 1) as f64);
                if lower > 0.0 {
                    let c = check as f64;
                    let even = 0.5 * (1.0 + edge.square_wave(xc, c) * edge.square_wave(yc, c));
                    let k = lower * even;
                    rgb = [
                        rgb[0] * (1.0 - 0.4 * k),
                        rgb[1] * (1.0 - 0.3 * k),
                        rgb[2] * (1.0 - 0.2 * k),
                    ];
                }
                // ...and the objects, discs over it.
                for &(ox, oy, r, color) in &objects {
                    let (dx, dy) = (x as f64 - ox, y as f64 - oy);
                    let d2 = dx * dx + dy * dy;
                    let reach = r + edge.reach();
                    if d2 < reach * reach {
                        let a = edge.coverage(r - d2.sqrt());
                        for (v, c) in rgb.iter_mut().zip(color) {
                            *v += (c as f64 - *v) * a;
                        }
                    }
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
            let marker_value = (245 * white + 10 * (inside - white)) / inside;
            if inside == full {
                put_gray(buf, w, x, y, format, marker_value as u8);
                continue;
            }
            // Blend with what is underneath on the pad's edge, channel by channel (YUYV
            // chroma towards neutral), so the scene's colour fades into the white pad.
            let (i, n) = match format {
                PixelFormat::Bgr8 | PixelFormat::Rgb8 => ((y * w + x) * 3, 3),
                PixelFormat::Gray8 => (y * w + x, 1),
                PixelFormat::Yuyv => ((y * w + x) * 2, 2),
                PixelFormat::Mjpeg => continue,
            };
            for (k, v) in buf[i..i + n].iter_mut().enumerate() {
                let m = if format == PixelFormat::Yuyv && k == 1 {
                    128
                } else {
                    marker_value
                };
                *v = ((m * inside + *v as u32 * (full - inside)) / full) as u8;
            }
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
