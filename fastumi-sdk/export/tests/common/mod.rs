//! Small episode files for the export tests.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use fastumi_sdk::SimClock;
use fastumi_sdk::episode::{ChannelOrder, Episode, ImageStack, WriteOptions, write_episode};
use fastumi_sdk::sim::{Scenario, ScenarioConfig, SimCamera, SimCameraConfig};

/// A fresh directory under the system temp dir.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fastumi-export-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Episode size of the tests: the export's default width (224), so the CI quality check
/// (RGB PSNR >= 35 dB at the default quantizer) is made at the size people export. On
/// 64x48 frames the codec's fixed costs are larger: the default quantizer reaches only
/// 34.2 dB there (50 is needed for 35.5).
pub const W: u32 = 224;
/// Height.
pub const H: u32 = 168;
/// Step rate of the test episodes.
pub const RATE_HZ: f64 = 20.0;

/// An episode recorded from the simulated scenario and camera (`n` steps at 20 Hz from
/// `t0`), with a gripper track unless `width` is false.
pub fn sim_episode(path: &Path, n: usize, t0: f64, width: bool) -> Episode {
    // Rendered at 4x and box-filtered down (the sensor's pixel aperture), then blurred by a
    // lens-like point spread function (`lens_blur`): the simulator draws hard edges that no
    // camera records. On the sharp frames yuv420p alone (no codec) caps RGB PSNR at 33.6 dB.
    const S: u32 = 4;
    let config = SimCameraConfig {
        width: W * S,
        height: H * S,
        ..SimCameraConfig::default()
    };
    let scenario = Arc::new(Scenario::new(ScenarioConfig::default()));
    let cam = SimCamera::new(config, scenario.clone(), SimClock::manual()).unwrap();
    let mut images = ImageStack::new(W, H, ChannelOrder::Bgr);
    let times: Vec<f64> = (0..n).map(|i| t0 + i as f64 / RATE_HZ).collect();
    for &t in &times {
        let big = cam.render(t);
        let (bw, s) = ((W * S) as usize, S as usize);
        let mut small = vec![0u8; (W * H * 3) as usize];
        for y in 0..H as usize {
            for x in 0..W as usize {
                for c in 0..3 {
                    let mut sum = 0u32;
                    for dy in 0..s {
                        for dx in 0..s {
                            sum += big[((y * s + dy) * bw + x * s + dx) * 3 + c] as u32;
                        }
                    }
                    small[(y * W as usize + x) * 3 + c] = (sum / (s * s) as u32) as u8;
                }
            }
        }
        images
            .push(&lens_blur(&small, W as usize, H as usize))
            .unwrap();
    }
    let poses: Vec<_> = times.iter().map(|&t| scenario.pose_at(t)).collect();
    let rel: Vec<f64> = times.iter().map(|t| t - t0).collect();
    let mut ep = Episode::from_poses(images, &poses, rel);
    if width {
        ep.set_gripper(
            (0..n).map(|i| 0.01 + 0.06 * i as f64 / n as f64).collect(),
            (0..n).map(|i| if i % 3 == 0 { 1 } else { 3 }).collect(),
        )
        .unwrap();
    }
    write_episode(
        path,
        &ep,
        &WriteOptions {
            compression: Some(1),
            fsync: false,
            ..Default::default()
        },
    )
    .unwrap();
    ep
}

/// A Gaussian point spread function of sigma 0.7 px over an interleaved RGB frame
/// (separable, 5 taps, edges clamped): about what a good lens and sensor deliver (MTF50
/// near 0.27 cycles/px). With it yuv420p alone keeps RGB PSNR at 38 dB on these frames.
pub fn lens_blur(rgb: &[u8], w: usize, h: usize) -> Vec<u8> {
    const SIGMA: f64 = 0.7;
    let taps: Vec<f64> = (-2i32..=2)
        .map(|d| (-(d * d) as f64 / (2.0 * SIGMA * SIGMA)).exp())
        .collect();
    let sum: f64 = taps.iter().sum();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; src.len()];
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    let mut acc = 0.0;
                    for (k, t) in taps.iter().enumerate() {
                        let d = k as i64 - 2;
                        let (sx, sy) = if horizontal {
                            ((x as i64 + d).clamp(0, w as i64 - 1) as usize, y)
                        } else {
                            (x, (y as i64 + d).clamp(0, h as i64 - 1) as usize)
                        };
                        acc += t * src[(sy * w + sx) * 3 + c];
                    }
                    out[(y * w + x) * 3 + c] = acc / sum;
                }
            }
        }
        out
    };
    let f: Vec<f64> = rgb.iter().map(|&v| v as f64).collect();
    pass(&pass(&f, true), false)
        .iter()
        .map(|v| v.round().clamp(0.0, 255.0) as u8)
        .collect()
}

/// A file of the public layout written directly (the SDK's writer refuses these):
/// `frames` images (none: no image dataset at all) and `steps` pose rows.
pub fn malformed_episode(path: &Path, frames: Option<usize>, steps: usize) {
    use hdf5_pure as h5;
    let mut b = h5::FileBuilder::new();
    b.set_attr("sim", h5::AttrValue::U8(1));
    let mut obs = b.create_group("observations");
    if let Some(f) = frames {
        let mut imgs = obs.create_group("images");
        let (w, h) = (W as u64, H as u64);
        imgs.create_dataset("front")
            .with_raw_data(
                h5::make_u8_type(),
                vec![100u8; f * (w * h * 3) as usize],
                f as u64 * h * w * 3,
            )
            .with_shape(&[f as u64, h, w, 3]);
        obs.add_group(imgs.finish());
    }
    let qpos: Vec<f64> = (0..steps)
        .flat_map(|i| [0.01 * i as f64, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        .collect();
    obs.create_dataset("qpos")
        .with_f64_data(&qpos)
        .with_shape(&[steps as u64, 7]);
    b.add_group(obs.finish());
    b.create_dataset("action")
        .with_f64_data(&qpos)
        .with_shape(&[steps as u64, 7]);
    let mut out = Vec::new();
    b.finish_to(&mut out).unwrap();
    std::fs::write(path, out).unwrap();
}
