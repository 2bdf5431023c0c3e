//! Camera-to-tracker latency calibration: how much later a camera stamps its frames than
//! the images were taken, relative to the tracker's stamps.
//!
//! The operator waves the handheld in front of a printed ArUco marker for about 20 s. Each
//! frame gives the marker's bearing (its direction from the camera); the rate at which the
//! bearing turns is the handheld's angular rate about the axes across the view. The
//! tracker measures the same angular rate directly. Both rates are resampled onto a 1 ms
//! grid and cross-correlated: the lag of the peak (refined to a fraction of a grid step)
//! is the camera's latency relative to the tracker. The recording is cut into segments
//! estimated alone; their spread gives the standard error.
//!
//! Only rates are compared, as magnitudes, so neither the lens model nor the camera's
//! orientation on the tracker needs to be known well: a lens scale error only scales the
//! camera's signal, which the normalized correlation ignores. Both signals are smoothed by
//! symmetric (zero-phase) filters, which move no peak.

use std::time::Duration;

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::aruco::{Detector, DetectorParams};
use crate::clock::Clock;
use crate::device::{Camera, PoseTracker};
use crate::error::{Error, Result};

/// The marker's bearing in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BearingSample {
    /// The frame's stamp, without any latency correction (s on the rig clock).
    pub t_s: f64,
    /// Angle right of the image centre (rad).
    pub azimuth_rad: f64,
    /// Angle below the image centre (rad).
    pub elevation_rad: f64,
}

/// What a calibration run collected.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LatencyRecording {
    /// One bearing per frame in which the marker was found.
    pub bearings: Vec<BearingSample>,
    /// The tracker's orientations with their stamps (s on the rig clock).
    pub orientations: Vec<(f64, UnitQuaternion<f64>)>,
    /// Frames received.
    pub frames: usize,
    /// The camera's nominal rate (Hz).
    pub camera_rate_hz: f64,
}

/// Settings of the estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LatencyConfig {
    /// Largest latency searched, either sign (s).
    pub max_lag_s: f64,
    /// Resampling step (s).
    pub grid_s: f64,
    /// Pieces the recording is cut into for the standard error.
    pub segments: usize,
    /// The camera's viewing direction in the tracker's frame: rotation about it does not
    /// move a marker's bearing, so it is left out of the tracker's rate. Default: -Z, the
    /// T265 convention with the camera looking the same way as the tracker.
    pub optical_axis: [f64; 3],
    /// Peak correlation below which the run is refused (the marker was not followed, or
    /// the handheld hardly turned).
    pub min_correlation: f64,
}

impl Default for LatencyConfig {
    fn default() -> Self {
        LatencyConfig {
            max_lag_s: 0.4,
            grid_s: 0.001,
            segments: 5,
            optical_axis: [0.0, 0.0, -1.0],
            min_correlation: 0.6,
        }
    }
}

/// The result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatencyEstimate {
    /// Camera latency relative to the tracker (s): subtract it from frame stamps.
    pub latency_s: f64,
    /// Standard error from the spread of the segments' estimates (s).
    pub std_error_s: f64,
    /// Peak normalized cross-correlation of the two rates (0..1).
    pub correlation: f64,
    /// Each segment's own estimate (s).
    pub segment_latencies_s: Vec<f64>,
    /// Frames with the marker found.
    pub camera_samples: usize,
    /// Tracker samples.
    pub tracker_samples: usize,
    /// Length of the compared stretch (s).
    pub span_s: f64,
}

impl LatencyEstimate {
    /// The rig-file line that applies it (`[timing]` section).
    pub fn toml_line(&self) -> String {
        format!(
            "camera_latency_s = {:.4}  # +/- {:.4} s, r = {:.2}, fastumi calibrate-latency",
            self.latency_s, self.std_error_s, self.correlation
        )
    }
}

/// The bearing of image point `(x, y)` through an equidistant fisheye whose centre is the
/// image centre: `(azimuth, elevation)` in radians.
pub fn bearing(x: f64, y: f64, width: u32, height: u32, focal_px: f64) -> (f64, f64) {
    (
        (x - width as f64 / 2.0) / focal_px,
        (y - height as f64 / 2.0) / focal_px,
    )
}

/// Linear interpolation of `(t, v)` samples (sorted by `t`) at `t`; `None` outside.
fn interp(series: &[(f64, f64)], t: f64) -> Option<f64> {
    let i = series.partition_point(|s| s.0 < t);
    if i == 0 {
        return (series.first()?.0 == t).then(|| series[0].1);
    }
    let (a, b) = (series[i - 1], *series.get(i)?);
    let f = if b.0 > a.0 {
        (t - a.0) / (b.0 - a.0)
    } else {
        0.0
    };
    Some(a.1 + f * (b.1 - a.1))
}

/// Centred moving average of width `w` samples (odd), shrinking at the ends.
fn box_filter(v: &[f64], w: usize) -> Vec<f64> {
    let h = w / 2;
    let mut prefix = Vec::with_capacity(v.len() + 1);
    prefix.push(0.0);
    for x in v {
        prefix.push(prefix.last().copied().unwrap_or(0.0) + x);
    }
    (0..v.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(h), (i + h + 1).min(v.len()));
            (prefix[b] - prefix[a]) / (b - a) as f64
        })
        .collect()
}

/// The camera's bearing rate (rad/s) at each frame with a neighbour on both sides close
/// enough in time, by central differences (zero phase).
fn camera_rate(b: &[BearingSample], max_gap_s: f64) -> Vec<(f64, f64)> {
    b.windows(3)
        .filter_map(|w| {
            let dt = w[2].t_s - w[0].t_s;
            if !(dt > 0.0 && dt <= max_gap_s) {
                return None;
            }
            let da = w[2].azimuth_rad - w[0].azimuth_rad;
            let de = w[2].elevation_rad - w[0].elevation_rad;
            Some((w[1].t_s, da.hypot(de) / dt))
        })
        .collect()
}

/// The tracker's angular rate across the optical axis (rad/s), by central differences.
fn tracker_rate(o: &[(f64, UnitQuaternion<f64>)], axis: &Vector3<f64>) -> Vec<(f64, f64)> {
    o.windows(3)
        .filter_map(|w| {
            let dt = w[2].0 - w[0].0;
            if !(dt > 0.0 && dt < 0.1) {
                return None;
            }
            // Body-frame rotation between the neighbours.
            let w_body = (w[0].1.inverse() * w[2].1).scaled_axis() / dt;
            let across = w_body - axis * w_body.dot(axis);
            Some((w[1].0, across.norm()))
        })
        .collect()
}

/// Pearson correlation of `a` with `b[off..off + a.len()]`.
fn correlation_at(a: &[f64], b: &[f64], off: usize) -> f64 {
    let b = &b[off..off + a.len()];
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        let (dx, dy) = (x - ma, y - mb);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    if saa <= 0.0 || sbb <= 0.0 {
        return 0.0;
    }
    sab / (saa * sbb).sqrt()
}

/// The lag (in grid steps, fractional) maximizing the correlation of `cam` with the
/// tracker signal shifted back by it, and the peak value. `trk` covers `cam`'s span
/// extended by `m` steps on each side: `trk[i + m]` is at the time of `cam[i]`.
fn best_lag(cam: &[f64], trk: &[f64], m: usize) -> (f64, f64) {
    // Lag L steps: cam(t) against trk(t - L), i.e. trk offset m - L.
    let corr: Vec<f64> = (0..=2 * m)
        .map(|k| correlation_at(cam, trk, 2 * m - k))
        .collect();
    let (k, &peak) = corr
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap_or((m, &0.0));
    let mut frac = 0.0;
    if k > 0 && k < 2 * m {
        let (l, c, r) = (corr[k - 1], corr[k], corr[k + 1]);
        let denom = l - 2.0 * c + r;
        if denom < 0.0 {
            frac = (0.5 * (l - r) / denom).clamp(-0.5, 0.5);
        }
    }
    (k as f64 - m as f64 + frac, peak)
}

/// Estimates the camera's latency relative to the tracker from a recording.
pub fn estimate(rec: &LatencyRecording, cfg: &LatencyConfig) -> Result<LatencyEstimate> {
    let refuse = |detail: String| Error::NoSolution {
        what: "camera-to-tracker latency".into(),
        detail,
    };
    if !(cfg.grid_s > 0.0 && cfg.max_lag_s > cfg.grid_s && cfg.segments >= 2) {
        return Err(Error::config(
            "latency calibration",
            "need grid_s > 0, max_lag_s > grid_s and segments >= 2",
        ));
    }
    let axis = Vector3::from(cfg.optical_axis);
    let axis = axis
        .try_normalize(1e-9)
        .ok_or_else(|| Error::config("latency calibration", "optical_axis is zero"))?;
    if rec
        .bearings
        .iter()
        .any(|b| !(b.t_s.is_finite() && b.azimuth_rad.is_finite() && b.elevation_rad.is_finite()))
        || rec.orientations.iter().any(|o| !o.0.is_finite())
    {
        return Err(Error::invalid_data(
            "latency recording",
            "non-finite time or bearing",
        ));
    }
    let frame_period = if rec.camera_rate_hz > 0.0 {
        1.0 / rec.camera_rate_hz
    } else {
        1.0 / 30.0
    };
    let cam = camera_rate(&rec.bearings, 3.5 * frame_period);
    let trk = tracker_rate(&rec.orientations, &axis);
    if cam.len() < 30 || trk.len() < 30 {
        return Err(refuse(format!(
            "too little data: {} camera rates (marker found in {} of {} frames), {} tracker rates",
            cam.len(),
            rec.bearings.len(),
            rec.frames,
            trk.len()
        )));
    }
    let m = (cfg.max_lag_s / cfg.grid_s).round() as usize;
    let lo = cam[0].0.max(trk[0].0 + cfg.max_lag_s);
    let hi = cam[cam.len() - 1]
        .0
        .min(trk[trk.len() - 1].0 - cfg.max_lag_s);
    let n = ((hi - lo) / cfg.grid_s).floor() as usize;
    if hi - lo < 2.0 || n < 2 * cfg.segments {
        return Err(refuse(format!(
            "the camera and tracker overlap for {:.2} s beyond the +/-{} s search: record longer",
            (hi - lo).max(0.0),
            cfg.max_lag_s
        )));
    }
    // Camera rates at the grid (frames missing the marker leave gaps, bridged linearly).
    let cam_grid: Vec<f64> = (0..n)
        .map(|i| interp(&cam, lo + i as f64 * cfg.grid_s).unwrap_or(0.0))
        .collect();
    // The camera's central difference averages the rate over two frame periods; give the
    // tracker the same box so both see the same bandwidth.
    let width = ((2.0 * frame_period / cfg.grid_s).round() as usize) | 1;
    let trk_raw: Vec<f64> = (0..n + 2 * m)
        .map(|i| interp(&trk, lo + (i as f64 - m as f64) * cfg.grid_s).unwrap_or(0.0))
        .collect();
    let trk_grid = box_filter(&trk_raw, width);
    let (lag, peak) = best_lag(&cam_grid, &trk_grid, m);
    if peak < cfg.min_correlation {
        return Err(refuse(format!(
            "the marker's motion and the tracker's rotation hardly correlate (peak r = {peak:.2}, need {}): keep the marker in view and turn the handheld more",
            cfg.min_correlation
        )));
    }
    let seg_len = n / cfg.segments;
    let segments: Vec<f64> = (0..cfg.segments)
        .map(|s| {
            let a = s * seg_len;
            let (l, _) = best_lag(
                &cam_grid[a..a + seg_len],
                &trk_grid[a..a + seg_len + 2 * m],
                m,
            );
            l * cfg.grid_s
        })
        .collect();
    let mean = segments.iter().sum::<f64>() / segments.len() as f64;
    let var =
        segments.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / (segments.len() - 1) as f64;
    Ok(LatencyEstimate {
        latency_s: lag * cfg.grid_s,
        std_error_s: (var / segments.len() as f64).sqrt(),
        correlation: peak,
        segment_latencies_s: segments,
        camera_samples: rec.bearings.len(),
        tracker_samples: rec.orientations.len(),
        span_s: hi - lo,
    })
}

/// Records `duration_s` of a calibration run: every tracker orientation, and the bearing
/// of marker `marker_id` in every frame (through a fisheye of `focal_px` pixels per
/// radian; default width / 2.2, a GoPro-wide view: the scale does not change the
/// estimate). Both devices must be started; frames and poses keep their own stamps, so a
/// detector slower than the camera costs frames (counted by the camera), not accuracy.
pub async fn record<P, C, K>(
    tracker: &mut P,
    camera: &mut C,
    clock: &K,
    duration_s: f64,
    marker_id: usize,
    focal_px: Option<f64>,
) -> Result<LatencyRecording>
where
    P: PoseTracker + ?Sized,
    C: Camera + ?Sized,
    K: Clock + ?Sized,
{
    if !(duration_s.is_finite() && duration_s > 0.0 && focal_px.is_none_or(|f| f > 0.0)) {
        return Err(Error::config(
            "latency calibration",
            format!("duration {duration_s} s, focal {focal_px:?} px: both must be > 0"),
        ));
    }
    let camera_rate_hz = camera.nominal_rate_hz()?;
    let end = clock.now() + Duration::from_secs_f64(duration_s);
    // Two loops polled side by side: while a frame is being searched for the marker (on a
    // blocking thread) the tracker keeps being read, so its stamps stay receipt times.
    let frames = async {
        let mut detector = Detector::new(DetectorParams::default())?;
        let (mut frames, mut bearings) = (0usize, Vec::new());
        loop {
            let f = camera.next_frame().await?;
            if f.host >= end {
                return Ok::<_, Error>((frames, bearings));
            }
            frames += 1;
            let frame = f.value;
            let (det, found) = tokio::task::spawn_blocking(move || {
                let found = detector.detect_frame(&frame).map(|ms| {
                    ms.into_iter()
                        .find(|m| m.id == marker_id)
                        .map(|m| (m.center(), frame.width, frame.height))
                });
                (detector, found)
            })
            .await
            .map_err(|e| Error::invalid_data("marker detection", e.to_string()))?;
            detector = det;
            if let Some(((x, y), w, h)) = found? {
                let (az, el) = bearing(x, y, w, h, focal_px.unwrap_or(w as f64 / 2.2));
                bearings.push(BearingSample {
                    t_s: f.host.as_secs_f64(),
                    azimuth_rad: az,
                    elevation_rad: el,
                });
            }
        }
    };
    let poses = async {
        let mut orientations = Vec::new();
        loop {
            let p = tracker.next_sample().await?;
            if p.host >= end {
                return Ok::<_, Error>(orientations);
            }
            if crate::geometry::pose_is_finite(&p.value.pose) {
                orientations.push((p.host.as_secs_f64(), p.value.pose.rotation));
            }
        }
    };
    let (cam, trk) = tokio::join!(frames, poses);
    let (frames, bearings) = cam?;
    Ok(LatencyRecording {
        bearings,
        orientations: trk?,
        frames,
        camera_rate_hz,
    })
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::clock::{SimClock, sim_runtime};
    use crate::sim::{Motion, Scenario, ScenarioConfig, SimCamera, SimCameraConfig, WorldMarker};
    use crate::sim::{SimTracker, SimTrackerConfig};

    /// A short simulated calibration run at low resolution with the camera `latency_s`
    /// late.
    fn simulated_run(latency_s: f64, seed: u64) -> LatencyRecording {
        let rt = sim_runtime().unwrap();
        rt.block_on(async {
            let clock = SimClock::auto();
            let scenario = Arc::new(Scenario::new(ScenarioConfig {
                seed,
                motion: Motion::Wave,
                ..Default::default()
            }));
            let marker = WorldMarker::default();
            let cam_cfg = SimCameraConfig {
                width: 320,
                height: 180,
                latency_s,
                world_marker: Some(marker.clone()),
                ..Default::default()
            };
            let focal = marker.focal(cam_cfg.width);
            let mut camera = SimCamera::new(cam_cfg, scenario.clone(), clock.clone()).unwrap();
            let mut tracker =
                SimTracker::new(SimTrackerConfig::default(), scenario, clock.clone()).unwrap();
            tracker.start().await.unwrap();
            camera.start().await.unwrap();
            record(
                &mut tracker,
                &mut camera,
                &clock,
                10.0,
                marker.id,
                Some(focal),
            )
            .await
            .unwrap()
        })
    }

    #[test]
    fn injected_latencies_are_recovered_within_5_ms() {
        for (latency_s, seed) in [(0.0, 1), (0.040, 2), (0.125, 3), (0.200, 4)] {
            let rec = simulated_run(latency_s, seed);
            assert!(
                rec.bearings.len() as f64 > 0.9 * rec.frames as f64,
                "marker found in {} of {} frames",
                rec.bearings.len(),
                rec.frames
            );
            let est = estimate(&rec, &LatencyConfig::default()).unwrap();
            let err = est.latency_s - latency_s;
            eprintln!(
                "injected {:5.1} ms: estimated {:7.2} ms +/- {:.2} ms, r = {:.3}",
                latency_s * 1e3,
                est.latency_s * 1e3,
                est.std_error_s * 1e3,
                est.correlation
            );
            assert!(
                err.abs() < 0.005,
                "injected {latency_s} s, estimated {} s (+/- {}), r = {}",
                est.latency_s,
                est.std_error_s,
                est.correlation
            );
            assert!(est.std_error_s < 0.005, "{est:?}");
            assert!(est.correlation > 0.9, "{est:?}");
        }
    }

    #[test]
    fn a_camera_that_never_sees_the_marker_is_refused_with_the_reason() {
        let full = simulated_run(0.05, 5);
        let mut rec = full.clone();
        rec.bearings.truncate(10);
        let e = estimate(&rec, &LatencyConfig::default()).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::NoSolution);
        assert!(e.to_string().contains("marker found in 10"), "{e}");
        // Bearings that do not follow the motion do not correlate.
        let mut rec = full;
        for (i, b) in rec.bearings.iter_mut().enumerate() {
            b.azimuth_rad = ((i * 7919) % 101) as f64 * 1e-3;
        }
        let e = estimate(&rec, &LatencyConfig::default()).unwrap_err();
        assert!(e.to_string().contains("hardly correlate"), "{e}");
    }

    #[test]
    fn the_toml_line_names_the_key() {
        let e = LatencyEstimate {
            latency_s: 0.1254,
            std_error_s: 0.0008,
            correlation: 0.97,
            segment_latencies_s: vec![],
            camera_samples: 0,
            tracker_samples: 0,
            span_s: 0.0,
        };
        assert!(e.toml_line().starts_with("camera_latency_s = 0.1254"));
    }
}
