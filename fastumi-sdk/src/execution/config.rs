//! Settings of the execution loop and its safety checks.

use serde::{Deserialize, Serialize};

use super::ensemble::EnsembleConfig;
use crate::error::{Error, Result};

/// Which gripper width the dynamic error-compensation uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CompensationWidth {
    /// The gripper's latest measured opening (the paper's `W(i)`); the commanded width until
    /// a measurement arrives.
    Measured,
    /// The width the action commands.
    Commanded,
}

/// A cone of allowed tool directions: the TCP's z axis must lie within `half_angle_rad` of
/// at least one of `directions` (unit vectors in the base frame, usually the demonstrated
/// tool directions). This is what refuses ACT's "illicit" configurations, such as a fully
/// inverted gripper when every demonstration points down.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrientationCone {
    /// Allowed tool z directions (base frame); normalized when checked.
    pub directions: Vec<[f64; 3]>,
    /// Largest angle from the nearest allowed direction (rad).
    pub half_angle_rad: f64,
}

/// Checks applied to every target, whatever the policy says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Lower corner of the allowed TCP box in the base frame (m).
    pub workspace_min_m: [f64; 3],
    /// Upper corner of the allowed TCP box in the base frame (m).
    pub workspace_max_m: [f64; 3],
    /// Largest distance between a new TCP target and the TCP of the current command (m).
    pub max_tcp_step_m: f64,
    /// Largest rotation between a new TCP target and the current command's TCP (rad).
    pub max_tcp_rotation_step_rad: f64,
    /// Allowed tool directions; `None` checks none.
    pub orientation_cone: Option<OrientationCone>,
    /// Largest change of any joint between the current command and a new joint target
    /// (rad): more means IK jumped to another branch (elbow flip, wrist flip).
    pub max_joint_jump_rad: f64,
    /// A cycle that starts later than this many periods after its deadline is a fault.
    pub deadline_tolerance_periods: f64,
    /// A policy that has not answered for this long is a fault (s).
    pub policy_stall_timeout_s: f64,
    /// This many rejected targets in a row is a fault.
    pub max_consecutive_rejections: u32,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            workspace_min_m: [-1.0, -1.0, -0.2],
            workspace_max_m: [1.0, 1.0, 1.2],
            max_tcp_step_m: 0.05,
            max_tcp_rotation_step_rad: 0.35,
            orientation_cone: None,
            max_joint_jump_rad: 0.5,
            deadline_tolerance_periods: 2.0,
            policy_stall_timeout_s: 2.0,
            max_consecutive_rejections: 25,
        }
    }
}

/// How a chunk that does not start where the loop is enters the motion.
///
/// A chunk answers an observation that is already old when it arrives (inference takes
/// time); its actions for the moment of arrival assume the arm followed the actions before
/// them, which it could not. Jumping to them would be a step in the target (refused by the
/// step check beyond `safety.max_tcp_step_m`); instead the loop blends from the target it
/// was following to the new chunk's, at no more than these speeds, and then follows the
/// chunk. A gap larger than the `max_gap_*` bounds is not blended: the step check judges it
/// (such a chunk is more likely wrong than late).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChunkEntryConfig {
    /// Largest speed at which the TCP target moves across the gap (m/s).
    pub speed_m_s: f64,
    /// Largest rotation speed of the TCP target across the gap, and the largest joint speed
    /// across the gap of a joint chunk (rad/s).
    pub speed_rad_s: f64,
    /// A gap at most this large is followed directly (m); so is a rotation of at most
    /// `threshold_rad` (or joints that all differ by at most that much).
    pub threshold_m: f64,
    /// See `threshold_m` (rad).
    pub threshold_rad: f64,
    /// Largest gap that is blended (m).
    pub max_gap_m: f64,
    /// Largest rotation, or joint difference, that is blended (rad).
    pub max_gap_rad: f64,
}

impl Default for ChunkEntryConfig {
    fn default() -> Self {
        ChunkEntryConfig {
            speed_m_s: 0.1,
            speed_rad_s: 0.5,
            threshold_m: 0.005,
            threshold_rad: 0.03,
            max_gap_m: 0.15,
            max_gap_rad: 0.8,
        }
    }
}

/// Settings of the execution loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExecutionConfig {
    /// Temporal ensembling of overlapping chunks.
    pub ensemble: EnsembleConfig,
    /// The loop asks the policy for a new chunk this often (s), when no request is pending.
    pub replan_period_s: f64,
    /// Targets are sampled this far ahead of now (s) and the trajectory generator is asked
    /// to arrive there, moving, no sooner than that: it then follows the path instead of
    /// racing to each sample and stopping. Must be > 0.
    pub lookahead_s: f64,
    /// Fraction of the model's velocity, acceleration and jerk limits the trajectory
    /// generator plans with, in (0, 1].
    pub limit_fraction: f64,
    /// Joint targets stay this far inside each position range (rad).
    pub position_margin_rad: f64,
    /// Relative slack of the final command check for floating-point rounding.
    pub limit_tolerance: f64,
    /// The width the compensation uses.
    pub compensation_width: CompensationWidth,
    /// A gripper command is sent only when the width changes by more than this (m).
    pub gripper_deadband_m: f64,
    /// After the policy finished, the arm is given this long to come to rest (s).
    pub settle_timeout_s: f64,
    /// Keep a per-cycle trace in the report (for replay figures and plots).
    pub record_trace: bool,
    /// How a late chunk enters the motion.
    pub chunk_entry: ChunkEntryConfig,
    /// Busy-wait this long (s) before each cycle's deadline instead of sleeping, at most 1 s.
    /// A loop thread that sleeps between cycles comes back to cold caches: on a 2-core VM a
    /// cycle's compute took 7x its hot time after a 4 ms sleep (`docs/execution.md`). Set it
    /// to the control period to keep the loop's core busy and its caches warm, on a machine
    /// that can give the loop a core of its own. On a multi-thread Tokio runtime the other
    /// tasks run on the other workers meanwhile; on a current-thread one they run once per
    /// cycle, when the loop yields before it spins. It spins host time, so it has no use on
    /// a simulated clock. 0 (the default): sleep.
    pub spin_wait_s: f64,
    /// The safety checks.
    pub safety: SafetyConfig,
}

impl Default for ExecutionConfig {
    fn default() -> Self {
        ExecutionConfig {
            ensemble: EnsembleConfig::default(),
            replan_period_s: 0.1,
            lookahead_s: 0.05,
            limit_fraction: 1.0,
            position_margin_rad: 0.01,
            limit_tolerance: 1e-6,
            compensation_width: CompensationWidth::Measured,
            gripper_deadband_m: 0.0005,
            settle_timeout_s: 5.0,
            record_trace: false,
            chunk_entry: ChunkEntryConfig::default(),
            spin_wait_s: 0.0,
            safety: SafetyConfig::default(),
        }
    }
}

impl ExecutionConfig {
    /// Checks that the numbers make sense.
    pub fn validate(&self) -> Result<()> {
        let s = &self.safety;
        let positive = [
            ("replan_period_s", self.replan_period_s),
            ("lookahead_s", self.lookahead_s),
            ("limit_fraction", self.limit_fraction),
            ("settle_timeout_s", self.settle_timeout_s),
            ("safety.max_tcp_step_m", s.max_tcp_step_m),
            (
                "safety.max_tcp_rotation_step_rad",
                s.max_tcp_rotation_step_rad,
            ),
            ("safety.max_joint_jump_rad", s.max_joint_jump_rad),
            (
                "safety.deadline_tolerance_periods",
                s.deadline_tolerance_periods,
            ),
            ("safety.policy_stall_timeout_s", s.policy_stall_timeout_s),
            ("chunk_entry.speed_m_s", self.chunk_entry.speed_m_s),
            ("chunk_entry.speed_rad_s", self.chunk_entry.speed_rad_s),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::config(
                    "execution config",
                    format!("{name} = {v} must be > 0"),
                ));
            }
        }
        let non_negative = [
            ("position_margin_rad", self.position_margin_rad),
            ("limit_tolerance", self.limit_tolerance),
            ("gripper_deadband_m", self.gripper_deadband_m),
            ("chunk_entry.threshold_m", self.chunk_entry.threshold_m),
            ("chunk_entry.threshold_rad", self.chunk_entry.threshold_rad),
            ("chunk_entry.max_gap_m", self.chunk_entry.max_gap_m),
            ("chunk_entry.max_gap_rad", self.chunk_entry.max_gap_rad),
            ("spin_wait_s", self.spin_wait_s),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::config(
                    "execution config",
                    format!("{name} = {v} must be >= 0"),
                ));
            }
        }
        if self.spin_wait_s > 1.0 {
            return Err(Error::config(
                "execution config",
                format!("spin_wait_s = {} must not exceed 1 s", self.spin_wait_s),
            ));
        }
        if self.limit_fraction > 1.0 {
            return Err(Error::config(
                "execution config",
                format!("limit_fraction = {} must not exceed 1", self.limit_fraction),
            ));
        }
        for i in 0..3 {
            if !(s.workspace_min_m[i].is_finite()
                && s.workspace_max_m[i].is_finite()
                && s.workspace_min_m[i] < s.workspace_max_m[i])
            {
                return Err(Error::config(
                    "execution config",
                    "safety.workspace_min_m must be below workspace_max_m on every axis",
                ));
            }
        }
        if let Some(c) = &s.orientation_cone {
            let ok_dirs = !c.directions.is_empty()
                && c.directions.iter().all(|d| {
                    d.iter().all(|v| v.is_finite()) && d.iter().map(|v| v * v).sum::<f64>() > 1e-12
                });
            if !(ok_dirs && c.half_angle_rad.is_finite() && c.half_angle_rad > 0.0) {
                return Err(Error::config(
                    "execution config",
                    "safety.orientation_cone needs non-zero finite directions and a half angle > 0",
                ));
            }
        }
        Ok(())
    }
}
