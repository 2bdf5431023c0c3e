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
/// `t0`), with a gripper track unless `width` is false. The frames are the simulated
/// camera's own, as `fastumi record` stores them (its default lens blur included).
pub fn sim_episode(path: &Path, n: usize, t0: f64, width: bool) -> Episode {
    let config = SimCameraConfig {
        width: W,
        height: H,
        ..SimCameraConfig::default()
    };
    let scenario = Arc::new(Scenario::new(ScenarioConfig::default()));
    let cam = SimCamera::new(config, scenario.clone(), SimClock::manual()).unwrap();
    let mut images = ImageStack::new(W, H, ChannelOrder::Bgr);
    let times: Vec<f64> = (0..n).map(|i| t0 + i as f64 / RATE_HZ).collect();
    for &t in &times {
        images.push(&cam.render(t)).unwrap();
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
