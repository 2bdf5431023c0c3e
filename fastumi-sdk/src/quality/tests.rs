use nalgebra::{Translation3, UnitQuaternion, Vector3};

use super::*;
use crate::episode::{ChannelOrder, ImageStack};

fn episode(poses: &[Pose]) -> Episode {
    let n = poses.len();
    let mut images = ImageStack::new(4, 2, ChannelOrder::Bgr);
    images.data = vec![0; n * 24];
    let mut ep = Episode::from_poses(images, poses, (0..n).map(|i| i as f64 / 20.0).collect());
    ep.pose_filled = vec![0; n];
    ep
}

/// Out along x and back to the origin, plus `offset` at the end.
fn out_and_back(n: usize, offset: f64) -> Vec<Pose> {
    (0..n)
        .map(|i| {
            let s = (i as f64 / (n - 1) as f64 * std::f64::consts::PI).sin();
            let end = i as f64 / (n - 1) as f64;
            Pose::from_parts(
                Translation3::new(0.2 * s + offset * end, 0.0, 0.0),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.3 * s),
            )
        })
        .collect()
}

#[test]
fn a_clean_episode_passes() {
    let r = assess(&episode(&out_and_back(60, 0.0)), &QualityConfig::default()).unwrap();
    assert!(r.passed, "{:?}", r.failures);
    let d = r.drift.unwrap();
    assert!(d.returned && !d.flagged && d.residual_mm < 1e-6);
}

#[test]
fn drift_at_the_reference_is_measured_and_flagged() {
    let r = assess(&episode(&out_and_back(60, 0.02)), &QualityConfig::default()).unwrap();
    let d = r.drift.unwrap();
    assert!((d.residual_mm - 20.0).abs() < 0.5, "{d:?}");
    assert!(d.flagged && !r.passed);
    assert!(r.failures.iter().any(|f| f.contains("re-initialize")));
}

#[test]
fn jumps_are_flagged_with_their_times() {
    let mut poses = out_and_back(60, 0.0);
    poses[30].translation.vector.y += 0.3; // 0.3 m in 50 ms: 6 m/s, and back
    let r = assess(&episode(&poses), &QualityConfig::default()).unwrap();
    let speed: Vec<_> = r.flags.iter().filter(|f| f.kind == "speed").collect();
    assert_eq!(speed.len(), 1, "{:?}", r.flags);
    assert!((speed[0].start_s - 1.5).abs() < 1e-9 && (speed[0].end_s - 1.55).abs() < 1e-9);
    assert!(r.flags.iter().any(|f| f.kind == "acceleration"));
    assert!(!r.passed);
}

#[test]
fn refilled_steps_are_counted_and_too_many_fail() {
    let mut ep = episode(&out_and_back(60, 0.0));
    for f in &mut ep.pose_filled[10..14] {
        *f = 1;
    }
    let r = assess(&ep, &QualityConfig::default()).unwrap();
    assert_eq!(r.filled_steps, 4);
    assert!(r.passed);
    for f in &mut ep.pose_filled[10..40] {
        *f = 1;
    }
    assert!(!assess(&ep, &QualityConfig::default()).unwrap().passed);
}

#[test]
fn environment_validation_refuses_poor_tracking_with_the_reason() {
    let cfg = QualityConfig::default();
    let mut c = vec![Confidence::High; 96];
    c.extend([Confidence::Low; 4]);
    assert!(check_environment(&c, &cfg).is_ok());
    c.extend([Confidence::Medium; 10]);
    let e = check_environment(&c, &cfg).unwrap_err().to_string();
    assert!(e.contains("light"), "{e}");
    assert!(check_environment(&[], &cfg).is_err());
}

#[test]
fn plot_writes_a_png() {
    let dir = std::env::temp_dir().join(format!("fastumi-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut poses = out_and_back(60, 0.0);
    poses[30].translation.vector.y += 0.3;
    let ep = episode(&poses);
    let r = assess(&ep, &QualityConfig::default()).unwrap();
    let p = dir.join("e.png");
    plot_episode(&p, &ep, &r).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    assert!(bytes.len() > 2000);
    // The first panel's title is drawn with the bitmap font: its row (y 8..22, starting
    // at the plotting area's left edge) has black pixels, the row above it none.
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap();
    let mut px = vec![0; dec.output_buffer_size()];
    let info = dec.next_frame(&mut px).unwrap();
    let w = info.width as usize;
    let black_in = |y0: usize, y1: usize| {
        (y0..y1).any(|y| (112..600).any(|x| px[(y * w + x) * 3..][..3] == [0, 0, 0]))
    };
    assert!(black_in(8, 22), "no title text");
    assert!(!black_in(4, 8), "ink above the title");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn relocalizations_reported_by_the_tracker_are_flagged_and_can_fail_the_episode() {
    let poses = out_and_back(60, 0.0);
    let mut ep = episode(&poses);
    let times: Vec<f64> = (0..120).map(|i| i as f64 / 40.0).collect();
    ep.tracker = Some(crate::episode::TrackerStream {
        poses: (0..120).map(|i| poses[i / 2]).collect(),
        confidence: vec![3; 120],
        time_s: times,
    });
    let mut flags = vec![0.0; 120];
    flags[41] = 1.0;
    ep.extra.insert(
        "tracker_relocalized".into(),
        crate::episode::Column::F64 {
            shape: vec![120],
            data: flags,
        },
    );
    let r = assess(&ep, &QualityConfig::default()).unwrap();
    assert_eq!(r.relocalizations, 1);
    let f: Vec<_> = r
        .flags
        .iter()
        .filter(|f| f.kind == "relocalization")
        .collect();
    assert_eq!(f.len(), 1);
    assert_eq!(f[0].start_s, 41.0 / 40.0);
    assert!(
        r.passed,
        "flagged, not failed, by default: {:?}",
        r.failures
    );
    let strict = QualityConfig {
        fail_on_relocalization: true,
        ..Default::default()
    };
    let r = assess(&ep, &strict).unwrap();
    assert!(!r.passed);
    assert!(
        r.failures[0].contains("relocalized 1 time"),
        "{:?}",
        r.failures
    );
}
