//! Policy execution: actions from a policy (or a recorded demonstration) become smooth,
//! safe, compensated joint set-points for any [`Arm`](crate::Arm).
//!
//! One control cycle, at the arm's control period:
//!
//! 1. the policy's latest chunks are blended at the current time ([`ensemble`]: ACT-style
//!    temporal ensembling; actions whose time has passed are skipped);
//! 2. relative TCP targets are composed onto the pose they are relative to;
//! 3. the paper's dynamic error-compensation shifts the TCP target along its local z by the
//!    gripper profile's `d(W)` ([`compensation`]);
//! 4. safety checks refuse targets outside the workspace box, too far from the current
//!    command, pointing outside the cone of demonstrated tool directions, or whose IK solution
//!    jumps to another branch ([`SafetyConfig`]);
//! 5. IK, seeded with the current command, gives a joint target;
//! 6. the trajectory generator ([`smoothing`]) moves toward it within the model's position,
//!    velocity, acceleration and jerk limits; its output is checked once more
//!    ([`limits::RateMonitor`]) and sent with `Arm::servo_joints`;
//! 7. the gripper is read and commanded no faster than its profile allows.
//!
//! The policy runs in a task of its own, so a slow policy never holds a cycle up; a fault
//! (the arm stops answering, a missed deadline, a stalled policy, IK failure, a limit that
//! would be crossed, too many refused targets) brakes the arm to rest within its limits and
//! returns an error that [`ExecutionFault::of`] names.

pub mod action;
mod arm_kinematics;
pub mod compensation;
pub mod config;
pub mod ensemble;
pub mod episode_replay;
mod executor;
pub mod fault;
pub mod limits;
pub mod plot;
pub mod policy;
pub mod replay;
pub mod smoothing;

pub use action::{Action, ActionChunk, Observation, Target};
pub use arm_kinematics::LoopKinematics;
pub use compensation::compensate;
pub use config::{
    ChunkEntryConfig, CompensationWidth, ExecutionConfig, OrientationCone, SafetyConfig,
};
pub use ensemble::{EnsembleConfig, Scheduler};
pub use episode_replay::{
    EpisodeReplayOptions, StartChoice, choose_start, demo_from_episode, replay_demo, replay_episode,
};
pub use executor::{CycleRecord, ExecutionReport, Executor, Percentiles, TcpKinematics};
pub use fault::{ExecutionFault, Rejection};
pub use policy::{Policy, PolicyOutput, ReplayPolicy, ReplayStep};
pub use replay::{
    ApproachReport, DemoEpisode, ReplayReport, ReplaySeries, replay_on_sim, replay_on_sim_from,
};
pub use smoothing::JointSmoother;

#[cfg(test)]
mod tests;
