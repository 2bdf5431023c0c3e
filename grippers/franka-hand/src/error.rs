//! The Franka Hand's own errors, and how they map into the SDK's [`fastumi_core::Error`].

use std::time::Duration;

use fastumi_core::{Error, ErrorKind};
use franka::FrankaError;

/// Name used for this backend in errors.
pub const BACKEND: &str = "franka-hand";

/// What can go wrong driving a Franka Hand.
#[derive(Debug, Clone, thiserror::Error)]
pub enum FrankaHandError {
    /// The Hand refused or aborted a command (`Command failed!`, `aborted!`).
    #[error("Franka Hand {op} failed: {message}")]
    Command {
        /// The command.
        op: String,
        /// Franka's message.
        message: String,
    },
    /// Homing ran but did not succeed.
    #[error("Franka Hand homing did not succeed")]
    HomingUnsuccessful,
    /// The link to the Hand is lost or was refused.
    #[error("Franka Hand {op}: {message}")]
    Network {
        /// What was being done.
        op: String,
        /// franka-rs's message.
        message: String,
    },
    /// Bytes from the Hand did not parse.
    #[error("Franka Hand {op}: malformed data: {message}")]
    Protocol {
        /// What was being done.
        op: String,
        /// franka-rs's message.
        message: String,
    },
    /// A command did not finish in time.
    #[error("Franka Hand {op} did not finish within {after:?}")]
    Timeout {
        /// The command.
        op: String,
        /// The configured time.
        after: Duration,
    },
    /// Anything else franka-rs reported.
    #[error("Franka Hand {op}: {message}")]
    Other {
        /// What was being done.
        op: String,
        /// franka-rs's message.
        message: String,
    },
}

impl FrankaHandError {
    /// Classifies a franka-rs error raised while doing `op`.
    pub fn from_franka(op: impl Into<String>, e: FrankaError) -> Self {
        let op = op.into();
        match e {
            FrankaError::Command(message) => FrankaHandError::Command { op, message },
            FrankaError::Network(message) => FrankaHandError::Network { op, message },
            FrankaError::Protocol(message) => FrankaHandError::Protocol { op, message },
            other => FrankaHandError::Other {
                op,
                message: other.to_string(),
            },
        }
    }

    /// The kind generic code branches on.
    pub fn kind(&self) -> ErrorKind {
        match self {
            FrankaHandError::Command { .. } | FrankaHandError::HomingUnsuccessful => {
                ErrorKind::DeviceFault
            }
            FrankaHandError::Network { .. } => ErrorKind::Connection,
            FrankaHandError::Protocol { .. } => ErrorKind::Protocol,
            FrankaHandError::Timeout { .. } => ErrorKind::Timeout,
            FrankaHandError::Other { .. } => ErrorKind::InvalidData,
        }
    }
}

impl From<FrankaHandError> for Error {
    fn from(e: FrankaHandError) -> Self {
        match e.kind() {
            ErrorKind::DeviceFault => Error::DeviceFault {
                device: "Franka Hand".into(),
                code: -1,
                meaning: e.to_string(),
            },
            ErrorKind::Connection => Error::Connection {
                device: "Franka Hand".into(),
                reason: e.to_string(),
            },
            ErrorKind::Timeout => Error::Timeout {
                op: e.to_string(),
                after: match &e {
                    FrankaHandError::Timeout { after, .. } => *after,
                    _ => Duration::ZERO,
                },
            },
            kind => Error::backend(kind, BACKEND, e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn franka_s_errors_keep_their_message_and_get_their_kind() {
        let e: Error = FrankaHandError::from_franka(
            "move",
            FrankaError::Command("libfranka gripper: Command failed!".into()),
        )
        .into();
        assert_eq!(e.kind(), ErrorKind::DeviceFault);
        assert!(e.to_string().contains("Command failed"), "{e}");
        let e: Error = FrankaHandError::from_franka(
            "read",
            FrankaError::Network("UDP receive: Timeout".into()),
        )
        .into();
        assert_eq!(e.kind(), ErrorKind::Connection);
    }
}
