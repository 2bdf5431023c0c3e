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

/// Episode size of the tests (even, small: encoding stays fast).
pub const W: u32 = 64;
/// Height.
pub const H: u32 = 48;
/// Step rate of the test episodes.
pub const RATE_HZ: f64 = 20.0;

/// An episode recorded from the simulated scenario and camera (`n` steps at 20 Hz from
/// `t0`), with a gripper track unless `width` is false.
pub fn sim_episode(path: &Path, n: usize, t0: f64, width: bool) -> Episode {
    // Rendered at 4x and box-filtered down, as a lens and sensor would: the simulator's
    // aliased hard edges are not what a camera records (4:2:0 chroma alone loses 10 dB on them).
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
        images.push(&small).unwrap();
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
