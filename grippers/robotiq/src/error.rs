//! The backend's own errors, and how they map into the SDK's [`Error`].

use std::time::Duration;

use fastumi_core::{Error, ErrorKind};

use crate::registers::fault_info;

/// What went wrong talking to a Robotiq gripper.
#[derive(Debug, thiserror::Error)]
pub enum RobotiqError {
    /// No reply in time. The link is re-opened before the next request, because a late
    /// reply would otherwise be taken as the answer to it (RTU has no transaction id).
    #[error("{op}: no reply from {peer} within {after:?}")]
    Timeout {
        /// The request.
        op: String,
        /// Where it went.
        peer: String,
        /// How long we waited.
        after: Duration,
    },
    /// The serial port or socket failed.
    #[error("{op} on {peer}: {source}")]
    Transport {
        /// The request.
        op: String,
        /// Where it went.
        peer: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The gripper answered with a Modbus exception.
    #[error("{op}: {peer} answered with Modbus exception {exception}")]
    Exception {
        /// The request.
        op: String,
        /// Where it went.
        peer: String,
        /// The exception, as tokio-modbus names it.
        exception: String,
    },
    /// The reply did not follow the protocol.
    #[error("{op}: unexpected reply from {peer}: {detail}")]
    Protocol {
        /// The request.
        op: String,
        /// Where it went.
        peer: String,
        /// What was wrong.
        detail: String,
    },
    /// The gripper reports a fault (gFLT).
    #[error("{peer} reports fault 0x{code:02X}: {meaning}")]
    Fault {
        /// Where it came from.
        peer: String,
        /// The gFLT code.
        code: u8,
        /// Its meaning in the manual's table.
        meaning: &'static str,
    },
}

impl RobotiqError {
    /// A fault error for `code`, with the manual's meaning.
    pub fn fault(peer: &str, code: u8) -> Self {
        RobotiqError::Fault {
            peer: peer.to_string(),
            code,
            meaning: fault_info(code).1,
        }
    }
}

impl From<RobotiqError> for Error {
    fn from(e: RobotiqError) -> Self {
        match e {
            RobotiqError::Timeout { op, peer, after } => Error::Timeout {
                op: format!("robotiq {op} ({peer})"),
                after,
            },
            RobotiqError::Fault {
                peer,
                code,
                meaning,
            } => Error::DeviceFault {
                device: format!("robotiq gripper at {peer}"),
                code: i64::from(code),
                meaning: meaning.to_string(),
            },
            e @ RobotiqError::Transport { .. } => {
                Error::backend(ErrorKind::Connection, "robotiq", e)
            }
            e @ (RobotiqError::Exception { .. } | RobotiqError::Protocol { .. }) => {
                Error::backend(ErrorKind::Protocol, "robotiq", e)
            }
        }
    }
}
