//! The backend's own error, mapped into [`fastumi_core::Error`] with the kind generic code
//! branches on.

use std::time::Duration;

use fastumi_core::{Error, ErrorKind};

use crate::codes::{error_meaning, warning_meaning};

/// Backend name used in messages.
pub const BACKEND: &str = "xarm";

/// What can go wrong talking to an xArm controller.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum XArmError {
    /// A frame or report from the peer does not follow the protocol.
    #[error("malformed {what} from {peer}: {detail}")]
    Malformed {
        /// What was being decoded (`reply`, `request`, `report`, `version string`).
        what: &'static str,
        /// The peer's address.
        peer: String,
        /// What was wrong.
        detail: String,
    },
    /// The controller reported an error (state bit 0x40); `code` is from code 15.
    #[error("controller {peer} has error {code}: {}", error_meaning(*code))]
    Controller {
        /// The controller's address.
        peer: String,
        /// The error code.
        code: u8,
    },
    /// The controller reported a warning (state bit 0x20); `code` is from code 15.
    #[error("controller {peer} has warning {code}: {}", warning_meaning(*code))]
    Warning {
        /// The controller's address.
        peer: String,
        /// The warning code.
        code: u8,
    },
    /// The arm is not ready to move (state bit 0x10).
    #[error("controller {peer} is not ready to move: cannot {op} (enable the arm first)")]
    NotReady {
        /// The controller's address.
        peer: String,
        /// The refused command.
        op: String,
    },
    /// The controller rejected the command as invalid (state bit 0x08).
    #[error("controller {peer} rejected {op} as invalid")]
    Rejected {
        /// The controller's address.
        peer: String,
        /// The refused command.
        op: String,
    },
    /// The link is closed or broke.
    #[error("link to {peer} lost: {reason}")]
    Lost {
        /// The peer's address.
        peer: String,
        /// What happened.
        reason: String,
    },
    /// No answer in time.
    #[error("{op} on {peer} timed out after {after:?}")]
    Timeout {
        /// The peer's address.
        peer: String,
        /// The operation.
        op: String,
        /// How long it was given.
        after: Duration,
    },
}

impl XArmError {
    /// A malformed-data error.
    pub fn malformed(what: &'static str, peer: &str, detail: impl Into<String>) -> Self {
        XArmError::Malformed {
            what,
            peer: peer.to_string(),
            detail: detail.into(),
        }
    }

    /// A lost-link error.
    pub fn lost(peer: &str, reason: impl Into<String>) -> Self {
        XArmError::Lost {
            peer: peer.to_string(),
            reason: reason.into(),
        }
    }
}

impl From<XArmError> for Error {
    fn from(e: XArmError) -> Self {
        match e {
            XArmError::Controller { peer, code } => Error::DeviceFault {
                device: format!("xArm controller {peer}"),
                code: i64::from(code),
                meaning: error_meaning(code),
            },
            XArmError::Warning { peer, code } => Error::DeviceFault {
                device: format!("xArm controller {peer} (warning)"),
                code: i64::from(code),
                meaning: warning_meaning(code),
            },
            XArmError::NotReady { peer, op } => {
                Error::not_enabled(format!("xArm {peer}"), op, "enable()")
            }
            XArmError::Lost { peer, reason } => Error::Connection {
                device: format!("xArm {peer}"),
                reason,
            },
            XArmError::Timeout { peer, op, after } => Error::Timeout {
                op: format!("{op} on xArm {peer}"),
                after,
            },
            e @ XArmError::Malformed { .. } => Error::backend(ErrorKind::Protocol, BACKEND, e),
            e @ XArmError::Rejected { .. } => Error::backend(ErrorKind::InvalidData, BACKEND, e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_errors_become_device_faults_with_their_meaning() {
        let e: Error = XArmError::Controller {
            peer: "127.0.0.1:502".into(),
            code: 22,
        }
        .into();
        assert_eq!(e.kind(), ErrorKind::DeviceFault);
        match &e {
            Error::DeviceFault { code, meaning, .. } => {
                assert_eq!(*code, 22);
                assert_eq!(meaning, "self-collision error");
            }
            other => panic!("{other:?}"),
        }
        let e: Error = XArmError::malformed("reply", "x", "short").into();
        assert_eq!(e.kind(), ErrorKind::Protocol);
        let e: Error = XArmError::lost("x", "eof").into();
        assert_eq!(e.kind(), ErrorKind::Connection);
    }
}
