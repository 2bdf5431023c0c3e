//! The scripted demonstration the simulated tracker and camera both observe.
//!
//! A human-like pick-and-place repeated every `cycle_s`: rest, reach, descend, grasp (the
//! jaws close on an object), lift, carry, place (the jaws open), retreat, return to the
//! start, rest. Every segment follows a minimum-jerk profile, as hand motions do; targets
//! vary from cycle to cycle with the seed. Poses are in the tracker's world frame (T265
//! convention: +X right, +Y up, +Z back, so reaching forward is -Z) and start at identity.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::rng::SimRng;
use crate::geometry::{Pose, interpolate};

/// Settings of the scripted demonstration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScenarioConfig {
    /// Seed for the cycle-to-cycle variation.
    pub seed: u64,
    /// Length of one pick-and-place cycle (s); the operator's episode fits inside it.
    pub cycle_s: f64,
    /// Largest gripper opening (m).
    pub max_width_m: f64,
    /// Opening when closed on the object (m).
    pub object_width_m: f64,
    /// How far forward the object lies (m).
    pub reach_m: f64,
    /// What the hand does: the pick-and-place (default) or the latency-calibration wave.
    pub motion: Motion,
}

/// The scripted motion of the handheld.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Motion {
    /// The pick-and-place demonstration.
    #[default]
    PickAndPlace,
    /// `fastumi calibrate-latency`'s gesture: the handheld held in front of a marker and
    /// turned left-right and up-down irregularly (a sum of incommensurate sines, phases
    /// from the seed), so the marker's bearing in the image sweeps at up to ~1.5 rad/s.
    Wave,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        ScenarioConfig {
            seed: 1,
            cycle_s: 10.0,
            max_width_m: 0.088,
            object_width_m: 0.03,
            reach_m: 0.30,
            motion: Motion::PickAndPlace,
        }
    }
}

/// One stretch of the script: the hand moves from `from` to `to` and the jaws from
/// `grip_from` to `grip_to` over `[t0, t1)` seconds of the cycle.
#[derive(Debug, Clone)]
struct Segment {
    t0: f64,
    t1: f64,
    from: Pose,
    to: Pose,
    grip_from: f64,
    grip_to: f64,
}

/// The demonstration as a pure function of time.
#[derive(Debug, Clone)]
pub struct Scenario {
    config: ScenarioConfig,
}

/// The minimum-jerk time scaling 10s^3 - 15s^4 + 6s^5.
fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

impl Scenario {
    /// A scenario for the given settings.
    pub fn new(config: ScenarioConfig) -> Self {
        Scenario { config }
    }

    /// Its settings.
    pub fn config(&self) -> &ScenarioConfig {
        &self.config
    }

    fn pose(x: f64, y: f64, z: f64, pitch: f64, yaw: f64, roll: f64) -> Pose {
        // Pitch about +X (tilting the nose down toward the table), yaw about +Y (up).
        let r = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
        Pose::from_parts(Translation3::new(x, y, z), r)
    }

    fn segments(&self, cycle: u64) -> Vec<Segment> {
        let c = &self.config;
        let mut rng = SimRng::new(c.seed, cycle);
        let scale = c.cycle_s / 10.0;
        let side = rng.range(-0.10, 0.10);
        let depth = c.reach_m * rng.range(0.85, 1.1);
        let drop = rng.range(0.16, 0.22);
        let place_side = side + rng.range(0.12, 0.2) * if side > 0.0 { -1.0 } else { 1.0 };
        let yaw = rng.range(-0.25, 0.25);
        let pitch = -rng.range(0.35, 0.6);
        let roll = rng.range(-0.1, 0.1);
        let start = Pose::identity();
        let above = Self::pose(side, -drop + 0.08, -depth, pitch, yaw, roll);
        let grasp = Self::pose(side, -drop, -depth, pitch, yaw, roll);
        let lifted = Self::pose(side, -drop + 0.12, -depth, pitch * 0.8, yaw, roll);
        let place = Self::pose(place_side, -drop + 0.01, -depth * 0.9, pitch, -yaw, -roll);
        let retreat = Self::pose(
            place_side,
            -drop + 0.1,
            -depth * 0.85,
            pitch * 0.7,
            -yaw,
            0.0,
        );
        let (open, shut) = (c.max_width_m, c.object_width_m);
        let keys = [
            // (end time in a 10 s cycle, pose at the end, opening at the end)
            (0.5, start, open),
            (2.0, above, open),
            (2.6, grasp, open),
            (3.2, grasp, shut),
            (3.8, lifted, shut),
            (5.4, place, shut),
            (6.0, place, open),
            (6.6, retreat, open),
            (8.6, start, open),
            (10.0, start, open),
        ];
        let mut out = Vec::with_capacity(keys.len());
        let (mut t, mut pose, mut grip) = (0.0, start, open);
        for (t_end, p, g) in keys {
            out.push(Segment {
                t0: t * scale,
                t1: t_end * scale,
                from: pose,
                to: p,
                grip_from: grip,
                grip_to: g,
            });
            (t, pose, grip) = (t_end, p, g);
        }
        out
    }

    fn wave(&self, t_s: f64) -> Pose {
        let mut rng = SimRng::new(self.config.seed, 0x7761_7665);
        let mut phase = || rng.range(0.0, std::f64::consts::TAU);
        let tau = std::f64::consts::TAU;
        let (p1, p2, p3, p4, p5, p6) = (phase(), phase(), phase(), phase(), phase(), phase());
        // Starts still (at the identity) and fades the gesture in over the first second.
        let ramp = (t_s / 1.0).clamp(0.0, 1.0);
        let ramp = ramp * ramp * (3.0 - 2.0 * ramp);
        let wave = |a: f64, f: f64, p: f64| a * ((tau * f * t_s + p).sin() - p.sin());
        let yaw = ramp * (wave(0.30, 0.37, p1) + wave(0.12, 1.13, p2));
        let pitch = ramp * (wave(0.20, 0.53, p3) + wave(0.08, 1.61, p4));
        let roll = ramp * wave(0.05, 0.29, p5);
        let sway = ramp * wave(0.02, 0.41, p6);
        Self::pose(sway, 0.5 * sway, 0.0, pitch, yaw, roll)
    }

    fn at(&self, t_s: f64) -> (Pose, f64) {
        let c = &self.config;
        let t_s = if t_s.is_finite() { t_s.max(0.0) } else { 0.0 };
        if c.motion == Motion::Wave {
            return (self.wave(t_s), c.max_width_m);
        }
        let cycle = (t_s / c.cycle_s).floor();
        let local = t_s - cycle * c.cycle_s;
        let segs = self.segments(cycle as u64);
        let seg = segs
            .iter()
            .find(|s| local < s.t1)
            .unwrap_or(&segs[segs.len() - 1]);
        let s = min_jerk((local - seg.t0) / (seg.t1 - seg.t0));
        (
            interpolate(&seg.from, &seg.to, s),
            seg.grip_from + (seg.grip_to - seg.grip_from) * s,
        )
    }

    /// The true pose of the tracker at `t_s` seconds.
    pub fn pose_at(&self, t_s: f64) -> Pose {
        self.at(t_s).0
    }

    /// The true gripper opening at `t_s` seconds (m).
    pub fn gripper_width_at(&self, t_s: f64) -> f64 {
        self.at(t_s).1
    }

    /// Linear (m/s) and angular (rad/s) velocity at `t_s`, by central differences.
    pub fn velocity_at(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let h = 1e-4;
        let a = self.pose_at((t_s - h).max(0.0));
        let b = self.pose_at(t_s + h);
        let dt = (t_s + h) - (t_s - h).max(0.0);
        let v = (b.translation.vector - a.translation.vector) / dt;
        let w = (b.rotation * a.rotation.inverse()).scaled_axis() / dt;
        (v, w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_and_returns_to_identity_with_smooth_motion() {
        let s = Scenario::new(ScenarioConfig::default());
        assert!(s.pose_at(0.0).translation.vector.norm() < 1e-12);
        assert!(s.pose_at(9.5).translation.vector.norm() < 1e-9);
        // It reaches forward (-Z) and down (-Y) to grasp.
        let g = s.pose_at(3.0).translation.vector;
        assert!(g.z < -0.2 && g.y < -0.1, "{g:?}");
        // The jaws are closed on the object while carrying it.
        assert!((s.gripper_width_at(4.5) - 0.03).abs() < 1e-12);
        assert!((s.gripper_width_at(1.0) - 0.088).abs() < 1e-12);
        // Hand speeds stay human: well under 1 m/s.
        let peak = (0..1000)
            .map(|i| s.velocity_at(i as f64 * 0.01).0.norm())
            .fold(0.0, f64::max);
        assert!(peak > 0.1 && peak < 1.0, "{peak}");
    }
}
