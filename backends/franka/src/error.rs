//! The Franka backend's own errors, and how they map into the SDK's [`fastumi_core::Error`].

use std::time::Duration;

use fastumi_core::{Error, ErrorKind};
use franka::{FrankaError, MoveStatus};

/// Name used for this backend in errors.
pub const BACKEND: &str = "franka";

/// What can go wrong driving a Franka arm.
#[derive(Debug, Clone, thiserror::Error)]
pub enum FrankaArmError {
    /// The robot's controller aborted a motion or refused a command: a reflex (collision,
    /// limit, discontinuity), a preempted or rejected motion. `code` is the first of
    /// Franka's error flags that is set (its index in `franka::ERROR_NAMES`), else the
    /// move status number.
    #[error("Franka {op}: {message}{}", if .errors.is_empty() { String::new() } else { format!(" (errors: {})", .errors.join(", ")) })]
    Control {
        /// What the backend was doing.
        op: &'static str,
        /// Franka's message.
        message: String,
        /// The move status, where the robot gave one.
        move_status: Option<MoveStatus>,
        /// The names of Franka's error flags that were set.
        errors: Vec<String>,
    },
    /// The robot is in reflex (or another non-idle mode) with errors set; recover with
    /// `FrankaArm::recover`.
    #[error("Franka robot is in {mode} mode with errors {}; call recover() (automatic error recovery) before enabling", .errors.join(", "))]
    Reflex {
        /// `RobotState::robot_mode`.
        mode: String,
        /// Franka's error flags that are set.
        errors: Vec<String>,
    },
    /// The link to the robot is lost or was refused.
    #[error("Franka {op}: {message}")]
    Network {
        /// What the backend was doing.
        op: &'static str,
        /// franka-rs's message.
        message: String,
    },
    /// A packet from the robot did not parse (wrong size, unknown mode byte).
    #[error("Franka {op}: malformed data from the robot: {message}")]
    Protocol {
        /// What the backend was doing.
        op: &'static str,
        /// franka-rs's message.
        message: String,
    },
    /// No robot state came in time (the stream went quiet, socket still open).
    #[error("no Franka robot state for {silent:?} (allowed {allowed:?}) while {op}")]
    LateState {
        /// What the backend was doing.
        op: &'static str,
        /// How long it was silent.
        silent: Duration,
        /// The configured `state_timeout_ms`.
        allowed: Duration,
    },
    /// The execution loop did not deliver the set-point for a robot cycle in time, so the
    /// streaming thread brought the arm to rest on its own.
    #[error(
        "set-point for robot time {robot_ms} ms was not there when the robot asked for it (pipeline {lead_ms} ms deep); the arm was braked to rest"
    )]
    Underrun {
        /// The robot time of the missing set-point.
        robot_ms: u64,
        /// The configured `setpoint_lead_ms`.
        lead_ms: u32,
    },
    /// A set-point would have broken a joint limit (finite differences over robot time, as
    /// Franka checks them); it was not sent, and the arm was braked to rest.
    #[error(
        "set-point for robot time {robot_ms} ms: joint {joint} {what} {value:.4} exceeds its limit {limit:.4}; not sent, the arm was braked to rest"
    )]
    LimitExceeded {
        /// The robot time of the set-point.
        robot_ms: u64,
        /// Joint number, from 1.
        joint: usize,
        /// `velocity (rad/s)`, `acceleration (rad/s^2)` or `jerk (rad/s^3)`.
        what: &'static str,
        /// The value it would have had.
        value: f64,
        /// The limit.
        limit: f64,
    },
    /// Real-time scheduling was required and is not available.
    #[error("Franka real-time scheduling: {0} (set realtime = \"ignore\" only for a simulator)")]
    Realtime(String),
    /// The server speaks another FCI version.
    #[error("Franka FCI version mismatch: {0}")]
    Version(String),
    /// The robot refused a command (a `Command failed` reply).
    #[error("Franka {op} was refused: {message}")]
    Command {
        /// What the backend was doing.
        op: &'static str,
        /// franka-rs's message.
        message: String,
    },
    /// A call that needs another state first (franka-rs `InvalidOperation`).
    #[error("Franka {op}: {message}")]
    InvalidOperation {
        /// What the backend was doing.
        op: &'static str,
        /// franka-rs's message.
        message: String,
    },
    /// A value franka-rs rejected (NaN, a bad model).
    #[error("Franka {op}: {message}")]
    InvalidArgument {
        /// What the backend was doing.
        op: &'static str,
        /// franka-rs's message.
        message: String,
    },
    /// The streaming thread is gone (it ended after an error, or panicked).
    #[error("the Franka streaming thread has ended: {0}")]
    WorkerGone(String),
}

impl FrankaArmError {
    /// Classifies a franka-rs error raised while doing `op`.
    pub fn from_franka(op: &'static str, e: FrankaError) -> Self {
        match e {
            FrankaError::Network(message) => FrankaArmError::Network { op, message },
            FrankaError::Protocol(message) => FrankaArmError::Protocol { op, message },
            FrankaError::IncompatibleVersion { .. } => FrankaArmError::Version(e.to_string()),
            FrankaError::Command(message) => FrankaArmError::Command { op, message },
            FrankaError::Control(c) => FrankaArmError::Control {
                op,
                message: c.message,
                move_status: c.move_status,
                errors: c
                    .last_motion_errors
                    .names()
                    .into_iter()
                    .map(String::from)
                    .collect(),
            },
            FrankaError::Realtime(message) => FrankaArmError::Realtime(message),
            FrankaError::InvalidOperation(message) => {
                FrankaArmError::InvalidOperation { op, message }
            }
            FrankaError::InvalidArgument(message) | FrankaError::Model(message) => {
                FrankaArmError::InvalidArgument { op, message }
            }
        }
    }

    /// The kind generic code branches on: a reflex or an aborted motion is the robot's
    /// fault, a lost link is `Connection`, a late state or set-point is `Timeout`.
    pub fn kind(&self) -> ErrorKind {
        match self {
            FrankaArmError::Control { .. } | FrankaArmError::Reflex { .. } => {
                ErrorKind::DeviceFault
            }
            FrankaArmError::Network { .. } | FrankaArmError::WorkerGone(_) => ErrorKind::Connection,
            FrankaArmError::Protocol { .. } | FrankaArmError::Version(_) => ErrorKind::Protocol,
            FrankaArmError::LateState { .. } | FrankaArmError::Underrun { .. } => {
                ErrorKind::Timeout
            }
            FrankaArmError::Realtime(_) => ErrorKind::Config,
            FrankaArmError::LimitExceeded { .. } => ErrorKind::OutOfLimit,
            FrankaArmError::Command { .. } => ErrorKind::DeviceFault,
            FrankaArmError::InvalidOperation { .. } => ErrorKind::NotEnabled,
            FrankaArmError::InvalidArgument { .. } => ErrorKind::InvalidData,
        }
    }

    /// The number a `DeviceFault` carries: the index of the first Franka error flag set,
    /// else the move status, else -1.
    pub fn code(&self) -> i64 {
        let first_flag = |names: &[String]| {
            names
                .first()
                .and_then(|n| franka::Errors::index_of(n))
                .map(|i| i as i64)
        };
        match self {
            FrankaArmError::Control {
                errors,
                move_status,
                ..
            } => first_flag(errors)
                .or(move_status.map(|s| i64::from(s.to_u8())))
                .unwrap_or(-1),
            FrankaArmError::Reflex { errors, .. } => first_flag(errors).unwrap_or(-1),
            _ => -1,
        }
    }
}

impl From<FrankaArmError> for Error {
    fn from(e: FrankaArmError) -> Self {
        match e.kind() {
            ErrorKind::DeviceFault => Error::DeviceFault {
                device: "Franka arm".into(),
                code: e.code(),
                meaning: e.to_string(),
            },
            ErrorKind::Timeout => {
                let after = match &e {
                    FrankaArmError::LateState { silent, .. } => *silent,
                    _ => Duration::ZERO,
                };
                Error::Timeout {
                    op: e.to_string(),
                    after,
                }
            }
            ErrorKind::Connection => Error::Connection {
                device: "Franka arm".into(),
                reason: e.to_string(),
            },
            kind => Error::backend(kind, BACKEND, e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use franka::ControlException;

    #[test]
    fn a_reflex_is_a_device_fault_naming_franka_s_error() {
        let mut c = ControlException::new(
            "libfranka: Move command aborted: motion aborted by reflex! [\"joint_motion_generator_velocity_discontinuity\"]",
        );
        c.move_status = Some(MoveStatus::ReflexAborted);
        let idx =
            franka::Errors::index_of("joint_motion_generator_velocity_discontinuity").unwrap();
        c.last_motion_errors.0[idx] = true;
        let e: Error = FrankaArmError::from_franka("streaming", FrankaError::Control(c)).into();
        assert_eq!(e.kind(), ErrorKind::DeviceFault);
        assert!(e.to_string().contains("velocity_discontinuity"), "{e}");
        match e {
            Error::DeviceFault { code, .. } => assert_eq!(code, idx as i64),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn network_protocol_and_late_states_have_their_kinds() {
        let e: Error = FrankaArmError::from_franka(
            "reading",
            FrankaError::Network("libfranka: UDP receive: Timeout".into()),
        )
        .into();
        assert_eq!(e.kind(), ErrorKind::Connection);
        assert!(e.to_string().contains("UDP receive"), "{e}");
        let e: Error = FrankaArmError::from_franka(
            "reading",
            FrankaError::Protocol("libfranka: incorrect object size".into()),
        )
        .into();
        assert_eq!(e.kind(), ErrorKind::Protocol);
        let e: Error = FrankaArmError::LateState {
            op: "streaming",
            silent: Duration::from_millis(40),
            allowed: Duration::from_millis(20),
        }
        .into();
        assert_eq!(e.kind(), ErrorKind::Timeout);
        assert!(e.to_string().contains("40ms"), "{e}");
    }
}
