//! A simulated visual-inertial tracker that behaves like a T265.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use async_trait::async_trait;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::rng::SimRng;
use super::scenario::Scenario;
use crate::clock::{Clock, Timestamp};
use crate::device::{Confidence, DeviceInfo, PoseSample, PoseTracker, Stamped};
use crate::error::{Error, Result};
use crate::geometry::Pose;

/// A stretch of degraded tracking.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfidenceStretch {
    /// Start, seconds after the tracker started.
    pub start_s: f64,
    /// Length (s).
    pub duration_s: f64,
    /// The level reported during it.
    pub level: Confidence,
}

/// Settings of [`SimTracker`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimTrackerConfig {
    /// Sample rate (Hz); the T265 streams at 200.
    pub rate_hz: f64,
    /// Noise seed.
    pub seed: u64,
    /// Standard deviation of position noise (m).
    pub noise_position_m: f64,
    /// Standard deviation of orientation noise (rad).
    pub noise_rotation_rad: f64,
    /// Slow drift of the position estimate (m/s), in a seed-chosen direction.
    pub drift_mps: f64,
    /// Slow yaw drift (rad/s).
    pub drift_yaw_radps: f64,
    /// Stretches of Low/Medium/Failed confidence.
    pub confidence_stretches: Vec<ConfidenceStretch>,
    /// Random short Low-confidence dropouts per minute (0 for none).
    pub dropouts_per_min: f64,
    /// Delay between the pose's time and its arrival on the host (s).
    pub latency_s: f64,
    /// Stop delivering at this time (s) to simulate a dead tracker; `next_sample` then
    /// fails with a timeout after `timeout_s`.
    pub stall_at_s: Option<f64>,
    /// How long `next_sample` waits before reporting a stalled stream (s).
    pub timeout_s: f64,
}

impl Default for SimTrackerConfig {
    fn default() -> Self {
        SimTrackerConfig {
            rate_hz: 200.0,
            seed: 1,
            noise_position_m: 0.0003,
            noise_rotation_rad: 0.001,
            drift_mps: 0.0002,
            drift_yaw_radps: 0.0002,
            confidence_stretches: Vec::new(),
            dropouts_per_min: 0.0,
            latency_s: 0.0,
            stall_at_s: None,
            timeout_s: 0.5,
        }
    }
}

/// A simulated tracker following a [`Scenario`], with noise, drift and confidence drops,
/// deterministic for a given seed.
#[derive(Debug)]
pub struct SimTracker<C> {
    config: SimTrackerConfig,
    scenario: Arc<Scenario>,
    clock: C,
    rng: SimRng,
    started_at: Option<Timestamp>,
    next_index: u64,
    /// Set by [`Self::stall_switch`]'s holder: the stream goes silent at once, as with
    /// `stall_at_s`.
    stalled: Arc<AtomicBool>,
    /// Where tracking was (re)initialized: reported poses are relative to it.
    origin: Pose,
    /// When drift started accumulating (the start or the last reset), s since start.
    drift_since_s: f64,
    drift_dir: Vector3<f64>,
    dropouts: Vec<ConfidenceStretch>,
    last_good: Pose,
}

impl<C: Clock> SimTracker<C> {
    /// A tracker watching `scenario` on `clock`.
    pub fn new(config: SimTrackerConfig, scenario: Arc<Scenario>, clock: C) -> Result<Self> {
        if !(config.rate_hz.is_finite() && config.rate_hz > 0.0) {
            return Err(Error::config(
                "sim tracker",
                format!("rate_hz = {}", config.rate_hz),
            ));
        }
        let mut rng = SimRng::new(config.seed, 0x7261_636b);
        let drift_dir = Vector3::new(rng.normal(), rng.normal(), rng.normal())
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::x);
        Ok(SimTracker {
            config,
            scenario,
            clock,
            rng,
            started_at: None,
            next_index: 0,
            stalled: Arc::new(AtomicBool::new(false)),
            origin: Pose::identity(),
            drift_since_s: 0.0,
            drift_dir,
            dropouts: Vec::new(),
            last_good: Pose::identity(),
        })
    }

    /// A switch that stalls the stream while the device runs (store `true`): the fault
    /// `stall_at_s` injects at a set time, for tests that decide when (the conformance
    /// suites' stall injector).
    pub fn stall_switch(&self) -> Arc<AtomicBool> {
        self.stalled.clone()
    }

    /// The true pose at `t_s` seconds after start, in the tracker's reported frame (before
    /// noise and drift): what an ideal tracker would report.
    pub fn ground_truth(&self, t_s: f64) -> Pose {
        self.origin.inverse() * self.scenario.pose_at(t_s)
    }

    /// The scenario it follows.
    pub fn scenario(&self) -> &Arc<Scenario> {
        &self.scenario
    }

    fn confidence_at(&self, t_s: f64) -> Confidence {
        self.config
            .confidence_stretches
            .iter()
            .chain(&self.dropouts)
            .filter(|s| t_s >= s.start_s && t_s < s.start_s + s.duration_s)
            .map(|s| s.level)
            .min()
            .unwrap_or(Confidence::High)
    }

    fn plan_dropouts(&mut self) {
        // Dropouts are drawn once at start for the first hour so they do not depend on how
        // often the tracker is polled.
        self.dropouts.clear();
        if self.config.dropouts_per_min <= 0.0 {
            return;
        }
        let mut rng = SimRng::new(self.config.seed, 0x6472_6f70);
        let mean_gap = 60.0 / self.config.dropouts_per_min;
        let mut t = 0.0;
        while t < 3600.0 {
            t += -mean_gap * rng.uniform().max(1e-12).ln();
            self.dropouts.push(ConfidenceStretch {
                start_s: t,
                duration_s: rng.range(0.05, 0.4),
                level: Confidence::Low,
            });
        }
    }
}

#[async_trait]
impl<C: Clock + 'static> PoseTracker for SimTracker<C> {
    fn info(&self) -> Result<DeviceInfo> {
        Ok(DeviceInfo {
            backend: "sim".into(),
            vendor: "FastUMI SDK".into(),
            model: "SimTracker (T265-like)".into(),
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
        self.origin = Pose::identity();
        self.drift_since_s = 0.0;
        self.plan_dropouts();
        Ok(())
    }

    async fn stop(&mut self) -> Result<()> {
        self.started_at = None;
        Ok(())
    }

    async fn next_sample(&mut self) -> Result<Stamped<PoseSample>> {
        let Some(t0) = self.started_at else {
            return Err(Error::not_enabled("sim tracker", "next_sample", "start()"));
        };
        let t_s = self.next_index as f64 / self.config.rate_hz;
        if self.stalled.load(Ordering::SeqCst) || self.config.stall_at_s.is_some_and(|s| t_s >= s) {
            let timeout = Duration::from_secs_f64(self.config.timeout_s.max(0.0));
            self.clock.sleep(timeout).await;
            return Err(Error::Timeout {
                op: "sim tracker next_sample".into(),
                after: timeout,
            });
        }
        let host = t0 + Duration::from_secs_f64(t_s + self.config.latency_s.max(0.0));
        self.clock.sleep_until(host).await;
        self.next_index += 1;

        let truth = self.ground_truth(t_s);
        let confidence = self.confidence_at(t_s);
        let drift_t = (t_s - self.drift_since_s).max(0.0);
        let drift = Pose::from_parts(
            Translation3::from(self.drift_dir * self.config.drift_mps * drift_t),
            UnitQuaternion::from_axis_angle(
                &Vector3::y_axis(),
                self.config.drift_yaw_radps * drift_t,
            ),
        );
        let noise_scale = match confidence {
            Confidence::High => 1.0,
            Confidence::Medium => 3.0,
            Confidence::Low | Confidence::Failed => 20.0,
        };
        let n = self.config.noise_position_m * noise_scale;
        let r = self.config.noise_rotation_rad * noise_scale;
        let noise = Pose::from_parts(
            Translation3::new(
                self.rng.normal() * n,
                self.rng.normal() * n,
                self.rng.normal() * n,
            ),
            UnitQuaternion::from_scaled_axis(Vector3::new(
                self.rng.normal() * r,
                self.rng.normal() * r,
                self.rng.normal() * r,
            )),
        );
        let pose = if confidence == Confidence::Failed {
            // A T265 that lost tracking keeps reporting its last estimate.
            self.last_good
        } else {
            drift * truth * noise
        };
        if confidence > Confidence::Low {
            self.last_good = pose;
        }
        let (v, w) = self.scenario.velocity_at(t_s);
        let o = self.origin.rotation.inverse();
        Ok(Stamped::new(
            host,
            PoseSample {
                pose,
                linear_velocity: Some(o * v),
                angular_velocity: Some(o * w),
                confidence,
                extra: Vec::new(),
            },
        )
        .with_device_time(t_s))
    }

    async fn reset(&mut self) -> Result<()> {
        let Some(t0) = self.started_at else {
            return Err(Error::not_enabled("sim tracker", "reset", "start()"));
        };
        let t_s = self.clock.now().secs_since(t0).max(0.0);
        self.origin = self.scenario.pose_at(t_s);
        self.drift_since_s = t_s;
        self.last_good = Pose::identity();
        Ok(())
    }
}
