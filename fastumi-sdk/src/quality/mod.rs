//! Raw data quality: the paper's checks (environment validation by tracker confidence,
//! low-confidence exclusion and re-filling, thresholds on velocity, acceleration and the
//! relative rotation between steps) and what it left undone (a loop-closure drift check and
//! the re-initialization path).
//!
//! [`assess`] works on an [`Episode`] (in memory or read from a file), so `fastumi check`
//! and the recorder report the same thing.

mod files;
pub(crate) mod plot;

use std::time::Duration;

use serde::{Deserialize, Serialize};

pub use files::{FileReport, check_files, episode_files};
pub use plot::plot_episode;

use crate::clock::Clock;
use crate::device::{Confidence, PoseTracker};
use crate::episode::Episode;
use crate::error::{Error, Result};
use crate::geometry::{Pose, pose_from_array, pose_to_array, translation_distance};

/// Where the loop-closure check expects the episode to return.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DriftReference {
    /// The tracker's origin: where tracking was (re)initialized, e.g. a marked groove.
    #[default]
    Origin,
    /// The episode's first pose.
    StartPose,
    /// A fixed pose `[x, y, z, qx, qy, qz, qw]` in the tracker frame.
    Pose([f64; 7]),
}

/// Thresholds of the quality checks. Defaults follow a hand-held gripper at 20 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QualityConfig {
    /// Environment validation: share of High-confidence poses required (0..1).
    pub min_high_fraction: f64,
    /// Environment validation window (s).
    pub validation_window_s: f64,
    /// Poses below this confidence are excluded and re-filled by interpolation.
    pub min_confidence: Confidence,
    /// An episode with more re-filled steps than this share fails.
    pub max_filled_fraction: f64,
    /// Speed between steps above this is flagged (m/s).
    pub max_speed_mps: f64,
    /// Acceleration between steps above this is flagged (m/s^2).
    pub max_accel_mps2: f64,
    /// Rotation between consecutive steps above this is flagged (deg).
    pub max_step_rotation_deg: f64,
    /// Loop-closure reference.
    pub drift_reference: DriftReference,
    /// The episode counts as returning to the reference when it comes this close (m).
    pub reference_radius_m: f64,
    /// Loop-closure residual above this is flagged as drift (mm).
    pub max_drift_mm: f64,
    /// Loop-closure rotation residual above this is flagged as drift (deg).
    pub max_drift_deg: f64,
    /// Fail an episode in which the tracker relocalized (its map snapped to a known place;
    /// with pose jumping on, the path jumps there). Off: relocalizations are flagged only.
    pub fail_on_relocalization: bool,
}

impl Default for QualityConfig {
    fn default() -> Self {
        QualityConfig {
            min_high_fraction: 0.95,
            validation_window_s: 2.0,
            min_confidence: Confidence::Medium,
            max_filled_fraction: 0.2,
            max_speed_mps: 2.0,
            max_accel_mps2: 30.0,
            max_step_rotation_deg: 20.0,
            drift_reference: DriftReference::Origin,
            reference_radius_m: 0.05,
            max_drift_mm: 10.0,
            max_drift_deg: 3.0,
            fail_on_relocalization: false,
        }
    }
}

/// What the environment validation saw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvironmentReport {
    /// Samples read.
    pub samples: usize,
    /// Share with High confidence.
    pub high_fraction: f64,
    /// Required share.
    pub required: f64,
}

/// Checks tracker confidences collected over a validation window; refuses with an
/// `OutOfLimit` error that names the likely cause (lighting) when too few are High.
pub fn check_environment(
    confidences: &[Confidence],
    config: &QualityConfig,
) -> Result<EnvironmentReport> {
    if confidences.is_empty() {
        return Err(Error::DeviceFault {
            device: "tracker".into(),
            code: 0,
            meaning: "no pose during environment validation: is the tracker streaming?".into(),
        });
    }
    let high = confidences
        .iter()
        .filter(|c| **c == Confidence::High)
        .count();
    let report = EnvironmentReport {
        samples: confidences.len(),
        high_fraction: high as f64 / confidences.len() as f64,
        required: config.min_high_fraction,
    };
    if report.high_fraction < config.min_high_fraction {
        return Err(Error::OutOfLimit {
            what: format!(
                "share of High-confidence poses over the {:.1} s validation window \
                 (too little light or texture for the tracker? brighten the scene)",
                config.validation_window_s
            ),
            value: report.high_fraction,
            limit: format!(">= {}", config.min_high_fraction),
        });
    }
    Ok(report)
}

/// Environment validation before recording: reads the (started) tracker for
/// `config.validation_window_s` and applies [`check_environment`].
pub async fn validate_environment<P: PoseTracker + ?Sized, C: Clock + ?Sized>(
    tracker: &mut P,
    clock: &C,
    config: &QualityConfig,
) -> Result<EnvironmentReport> {
    let end = clock.now() + Duration::from_secs_f64(config.validation_window_s.max(0.0));
    let mut levels = Vec::new();
    while clock.now() < end {
        levels.push(tracker.next_sample().await?.value.confidence);
    }
    check_environment(&levels, config)
}

/// Re-initializes tracking at a stationary reference pose (the paper's drift remedy):
/// checks over `still_s` that the device is not moving (spread below 2 mm), then calls
/// [`PoseTracker::reset`]. Offered by the recorder when drift is flagged.
pub async fn reinitialize<P: PoseTracker + ?Sized, C: Clock + ?Sized>(
    tracker: &mut P,
    clock: &C,
    still_s: f64,
) -> Result<()> {
    let end = clock.now() + Duration::from_secs_f64(still_s.max(0.0));
    let first = tracker.next_sample().await?.value.pose;
    let mut spread = 0.0f64;
    while clock.now() < end {
        let p = tracker.next_sample().await?.value.pose;
        spread = spread.max(translation_distance(&first, &p));
    }
    if spread > 0.002 {
        return Err(Error::OutOfLimit {
            what: "tracker motion while re-initializing (hold it still in the reference groove)"
                .into(),
            value: spread,
            limit: "<= 0.002 m".into(),
        });
    }
    tracker.reset().await
}

/// A stretch of steps where a threshold was exceeded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Flag {
    /// `speed`, `acceleration`, `rotation`, `filled` or `relocalization`.
    pub kind: String,
    /// First flagged step's time (s since episode start).
    pub start_s: f64,
    /// Last flagged step's time (s).
    pub end_s: f64,
    /// Largest value in the stretch (unit of the kind: m/s, m/s^2, deg; steps for filled).
    pub peak: f64,
    /// The threshold.
    pub limit: f64,
}

/// The loop-closure result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriftCheck {
    /// Whether the episode came within `reference_radius_m` of the reference.
    pub returned: bool,
    /// Time of the closest approach (s).
    pub at_s: f64,
    /// Translation residual there (mm).
    pub residual_mm: f64,
    /// Rotation residual there (deg).
    pub residual_deg: f64,
    /// True when a residual is above its threshold: re-initialize the tracker.
    pub flagged: bool,
}

/// The quality report of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QualityReport {
    /// Steps.
    pub steps: usize,
    /// Duration (s).
    pub duration_s: f64,
    /// Whether recording ended normally.
    pub complete: bool,
    /// Why not, if not.
    pub incomplete_reason: Option<String>,
    /// Steps whose pose was re-filled by interpolation (low confidence).
    pub filled_steps: usize,
    /// Share of raw tracker samples with High confidence (when the stream is stored).
    pub high_fraction: Option<f64>,
    /// Abrupt transitions, re-filled stretches and relocalizations.
    pub flags: Vec<Flag>,
    /// Relocalizations the tracker reported during the episode (from the
    /// `tracker_relocalized` extra column; 0 for trackers that report none).
    #[serde(default)]
    pub relocalizations: usize,
    /// The loop-closure check.
    pub drift: Option<DriftCheck>,
    /// True when the episode passes.
    pub passed: bool,
    /// Why it fails (empty when it passes).
    pub failures: Vec<String>,
}

fn stretches(kind: &str, times: &[f64], values: &[f64], limit: f64) -> Vec<Flag> {
    let mut out: Vec<Flag> = Vec::new();
    let mut open = false;
    for (&t, &v) in times.iter().zip(values) {
        if v > limit {
            match out.last_mut() {
                Some(f) if open => {
                    f.end_s = t;
                    f.peak = f.peak.max(v);
                }
                _ => out.push(Flag {
                    kind: kind.into(),
                    start_s: t,
                    end_s: t,
                    peak: v,
                    limit,
                }),
            }
            open = true;
        } else {
            open = false;
        }
    }
    out
}

/// Per-step speed (m/s), acceleration (m/s^2) and rotation (deg) series, aligned with the
/// steps (the first entries are 0).
pub fn motion_series(poses: &[Pose], times: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = poses.len().min(times.len());
    let mut speed = vec![0.0; n];
    let mut accel = vec![0.0; n];
    let mut rot = vec![0.0; n];
    let mut vel = vec![nalgebra::Vector3::zeros(); n];
    for i in 1..n {
        let dt = times[i] - times[i - 1];
        if dt <= 0.0 {
            continue;
        }
        let d = poses[i].translation.vector - poses[i - 1].translation.vector;
        vel[i] = d / dt;
        speed[i] = vel[i].norm();
        rot[i] = poses[i - 1]
            .rotation
            .angle_to(&poses[i].rotation)
            .to_degrees();
        if i >= 2 {
            accel[i] = ((vel[i] - vel[i - 1]) / dt).norm();
        }
    }
    (speed, accel, rot)
}

/// Assesses one episode against `config`.
pub fn assess(ep: &Episode, config: &QualityConfig) -> Result<QualityReport> {
    let poses = ep.poses()?;
    let n = poses.len();
    let times: Vec<f64> = if ep.step_time_s.len() == n {
        ep.step_time_s.clone()
    } else {
        // Public files carry no times: assume the public 20 Hz.
        (0..n).map(|i| i as f64 / 20.0).collect()
    };
    let (speed, accel, rot) = motion_series(&poses, &times);
    let mut flags = stretches("speed", &times, &speed, config.max_speed_mps);
    flags.extend(stretches(
        "acceleration",
        &times,
        &accel,
        config.max_accel_mps2,
    ));
    flags.extend(stretches(
        "rotation",
        &times,
        &rot,
        config.max_step_rotation_deg,
    ));
    let filled: Vec<f64> = ep.pose_filled.iter().map(|&f| f64::from(f)).collect();
    flags.extend(stretches("filled", &times, &filled, 0.5));
    let filled_steps = ep.pose_filled.iter().filter(|&&f| f != 0).count();
    let relocalization_flags = relocalizations(ep);
    let relocalizations = relocalization_flags.len();
    flags.extend(relocalization_flags);

    let reference = match config.drift_reference {
        DriftReference::Origin => Some(Pose::identity()),
        DriftReference::StartPose => poses.first().copied(),
        DriftReference::Pose(a) => Some(pose_from_array(&a)?),
    };
    let drift = reference.and_then(|r| {
        // Loop closure: the closest return to the reference after first leaving its region
        // (an episode that starts there is trivially close at the start).
        let dist: Vec<f64> = poses.iter().map(|p| translation_distance(p, &r)).collect();
        let left = dist
            .iter()
            .position(|&d| d > config.reference_radius_m)
            .unwrap_or(n.saturating_sub(1));
        let (i, d) = dist
            .iter()
            .copied()
            .enumerate()
            .skip(left)
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        let p = poses.get(i)?;
        let residual_mm = d * 1000.0;
        let residual_deg = p.rotation.angle_to(&r.rotation).to_degrees();
        let returned = d <= config.reference_radius_m;
        Some(DriftCheck {
            returned,
            at_s: times.get(i).copied().unwrap_or(0.0),
            residual_mm,
            residual_deg,
            flagged: returned
                && (residual_mm > config.max_drift_mm || residual_deg > config.max_drift_deg),
        })
    });

    let high_fraction = ep.tracker.as_ref().filter(|t| !t.is_empty()).map(|t| {
        t.confidence
            .iter()
            .filter(|&&c| c == Confidence::High.level())
            .count() as f64
            / t.len() as f64
    });

    let mut failures = Vec::new();
    if !ep.meta.complete {
        failures.push(format!(
            "incomplete: {}",
            ep.meta
                .incomplete_reason
                .as_deref()
                .unwrap_or("no reason given")
        ));
    }
    if n > 0 && filled_steps as f64 / n as f64 > config.max_filled_fraction {
        failures.push(format!(
            "{filled_steps} of {n} steps re-filled (low tracker confidence), more than {:.0}%",
            config.max_filled_fraction * 100.0
        ));
    }
    if relocalizations > 0 && config.fail_on_relocalization {
        failures.push(format!(
            "the tracker relocalized {relocalizations} time(s) (fail_on_relocalization)"
        ));
    }
    for f in flags
        .iter()
        .filter(|f| f.kind != "filled" && f.kind != "relocalization")
    {
        failures.push(format!(
            "abrupt {} {:.2}..{:.2} s: peak {:.3} > {}",
            f.kind, f.start_s, f.end_s, f.peak, f.limit
        ));
    }
    if let Some(d) = drift.as_ref().filter(|d| d.flagged) {
        failures.push(format!(
            "drift: loop-closure residual {:.1} mm / {:.2} deg at {:.2} s (limits {} mm / {} deg): re-initialize the tracker",
            d.residual_mm, d.residual_deg, d.at_s, config.max_drift_mm, config.max_drift_deg
        ));
    }
    if n == 0 {
        failures.push("no step".into());
    }
    Ok(QualityReport {
        steps: n,
        duration_s: times.last().copied().unwrap_or(0.0) - times.first().copied().unwrap_or(0.0),
        complete: ep.meta.complete,
        incomplete_reason: ep.meta.incomplete_reason.clone(),
        filled_steps,
        high_fraction,
        flags,
        relocalizations,
        drift,
        passed: failures.is_empty(),
        failures,
    })
}

/// One flag per tracker sample that reported a relocalization (the recorder's
/// `fastumi/extra/tracker_relocalized`, aligned with the tracker stream's times).
fn relocalizations(ep: &Episode) -> Vec<Flag> {
    let name = format!(
        "{}{}",
        crate::collect::TRACKER_EXTRA_PREFIX,
        crate::device::PoseSample::RELOCALIZED
    );
    let (Some(crate::episode::Column::F64 { data, .. }), Some(stream)) =
        (ep.extra.get(&name), ep.tracker.as_ref())
    else {
        return Vec::new();
    };
    data.iter()
        .zip(&stream.time_s)
        .filter(|(v, _)| **v > 0.0)
        .map(|(&v, &t)| Flag {
            kind: "relocalization".into(),
            start_s: t,
            end_s: t,
            peak: v,
            limit: 0.0,
        })
        .collect()
}

/// `[x, y, z, qx, qy, qz, qw]` of the reference a config names, for reports.
pub fn reference_array(config: &QualityConfig, start: &Pose) -> [f64; 7] {
    match config.drift_reference {
        DriftReference::Origin => pose_to_array(&Pose::identity()),
        DriftReference::StartPose => pose_to_array(start),
        DriftReference::Pose(a) => a,
    }
}

#[cfg(test)]
mod tests;
