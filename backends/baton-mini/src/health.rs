//! Heuristics for what the device does not say: a pose that jumps, a velocity that jumps,
//! a device timestamp that stops advancing. Each caps the confidence the status alone
//! would give; none raises it.

use fastumi_core::{Confidence, Pose};
use nalgebra::Vector3;

/// Thresholds, from [`crate::MiniConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HealthLimits {
    /// Fastest plausible translation (m/s).
    pub max_speed_mps: f64,
    /// Fastest plausible rotation (rad/s).
    pub max_angular_rate_radps: f64,
    /// Fastest plausible change of the reported velocity (m/s^2).
    pub max_accel_mps2: f64,
    /// Low confidence after a jump for this long (s).
    pub holdoff_s: f64,
    /// A step must exceed the speed limit by this much to be a jump (m): noise and
    /// timestamp jitter between two 5 ms samples are not one.
    pub min_jump_m: f64,
    /// The same for rotation (rad).
    pub min_jump_rad: f64,
    /// The same for a change of velocity (m/s).
    pub min_jump_mps: f64,
}

/// What the heuristics made of one sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Verdict {
    /// The highest confidence the sample may have.
    pub cap: Option<Confidence>,
    /// The pose or velocity jumped at this sample.
    pub jump: bool,
    /// The device timestamp did not advance.
    pub stale_device_time: bool,
}

#[derive(Debug, Clone, Copy)]
struct Previous {
    device_s: f64,
    host_s: f64,
    pose: Pose,
    velocity: Option<Vector3<f64>>,
}

/// Running state of the heuristics.
#[derive(Debug, Clone)]
pub struct Health {
    limits: HealthLimits,
    previous: Option<Previous>,
    low_until_s: f64,
}

impl Health {
    /// Fresh heuristics.
    pub fn new(limits: HealthLimits) -> Self {
        Health {
            limits,
            previous: None,
            low_until_s: f64::NEG_INFINITY,
        }
    }

    /// Forgets the previous sample (after a reset, or while the algorithm is not running,
    /// when a discontinuity is expected).
    pub fn forget(&mut self) {
        self.previous = None;
        self.low_until_s = f64::NEG_INFINITY;
    }

    /// Judges a sample: `device_s` the device's time, `host_s` the host's (both s).
    pub fn judge(
        &mut self,
        device_s: f64,
        host_s: f64,
        pose: &Pose,
        velocity: Option<Vector3<f64>>,
    ) -> Verdict {
        let mut v = Verdict::default();
        if let Some(p) = self.previous {
            // The device clock is the better step length when it advances; the host's
            // receipt times bunch up when frames arrive in one read.
            let dt_dev = device_s - p.device_s;
            let dt = if dt_dev > 0.0 {
                dt_dev
            } else {
                v.stale_device_time = true;
                (host_s - p.host_s).max(1e-3)
            };
            let step = (pose.translation.vector - p.pose.translation.vector).norm();
            let turn = p.pose.rotation.angle_to(&pose.rotation);
            let dv = match (velocity, p.velocity) {
                (Some(a), Some(b)) => (a - b).norm(),
                _ => 0.0,
            };
            let l = &self.limits;
            if step > l.max_speed_mps * dt + l.min_jump_m
                || turn > l.max_angular_rate_radps * dt + l.min_jump_rad
                || dv > l.max_accel_mps2 * dt + l.min_jump_mps
            {
                v.jump = true;
                self.low_until_s = host_s + self.limits.holdoff_s;
            }
        }
        v.cap = if v.jump {
            Some(Confidence::Failed)
        } else if v.stale_device_time || host_s < self.low_until_s {
            Some(Confidence::Low)
        } else {
            None
        };
        self.previous = Some(Previous {
            device_s,
            host_s,
            pose: *pose,
            velocity,
        });
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn limits() -> HealthLimits {
        HealthLimits {
            max_speed_mps: 4.0,
            max_angular_rate_radps: 20.0,
            max_accel_mps2: 200.0,
            holdoff_s: 0.2,
            min_jump_m: 0.02,
            min_jump_rad: 0.05,
            min_jump_mps: 0.5,
        }
    }

    fn at(x: f64) -> Pose {
        Pose::from_parts(Translation3::new(x, 0.0, 0.0), UnitQuaternion::identity())
    }

    #[test]
    fn smooth_motion_passes_and_a_jump_is_failed_then_low_for_the_holdoff() {
        let mut h = Health::new(limits());
        let dt = 0.005;
        for i in 0..10 {
            let t = i as f64 * dt;
            let v = h.judge(t, t, &at(0.5 * t), Some(Vector3::new(0.5, 0.0, 0.0)));
            assert_eq!(v, Verdict::default(), "step {i}");
        }
        // Noise of a millimetre between samples 10 µs apart is not a jump.
        let v = h.judge(0.04501, 0.04501, &at(0.5 * 0.045 + 0.001), None);
        assert_eq!(v, Verdict::default());
        // 10 cm in 5 ms: 20 m/s.
        let t = 10.0 * dt;
        let v = h.judge(t, t, &at(0.1 + 0.5 * t), Some(Vector3::new(0.5, 0.0, 0.0)));
        assert!(v.jump);
        assert_eq!(v.cap, Some(Confidence::Failed));
        let v = h.judge(t + dt, t + dt, &at(0.1 + 0.5 * (t + dt)), None);
        assert_eq!(v.cap, Some(Confidence::Low));
        let late = t + 0.3;
        let v = h.judge(late, late, &at(0.1 + 0.5 * late), None);
        assert_eq!(v.cap, None);
    }

    #[test]
    fn a_device_clock_that_stops_is_low_and_a_velocity_jump_failed() {
        let mut h = Health::new(limits());
        h.judge(1.0, 1.0, &at(0.0), Some(Vector3::zeros()));
        let v = h.judge(1.0, 1.005, &at(0.0), Some(Vector3::zeros()));
        assert!(v.stale_device_time);
        assert_eq!(v.cap, Some(Confidence::Low));
        // 4 m/s gained in 10 ms: 400 m/s^2.
        let v = h.judge(1.01, 1.01, &at(0.0), Some(Vector3::new(4.0, 0.0, 0.0)));
        assert!(v.jump);
        h.forget();
        let v = h.judge(5.0, 5.0, &at(3.0), None);
        assert_eq!(v, Verdict::default());
    }
}
