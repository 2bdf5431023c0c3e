//! The UR backend's own errors, and how they map into the SDK's [`fastumi_core::Error`].

use std::time::Duration;

use fastumi_core::{Error, ErrorKind};

use crate::protocol::DecodeError;
use crate::status::SafetyMode;

/// Name used for this backend in errors.
pub const BACKEND: &str = "ur";

/// What can go wrong talking to a UR controller.
#[derive(Debug, thiserror::Error)]
pub enum UrError {
    /// TCP connect failed.
    #[error("cannot connect to {addr}: {reason}")]
    Connect {
        /// Address tried.
        addr: String,
        /// Why.
        reason: String,
    },
    /// The link dropped or went silent.
    #[error("lost the connection to {addr}: {reason}")]
    ConnectionLost {
        /// Address.
        addr: String,
        /// What happened.
        reason: String,
    },
    /// A reply did not come in time.
    #[error("{op} got no reply within {after:?}")]
    Timeout {
        /// The request.
        op: String,
        /// How long it waited.
        after: Duration,
    },
    /// Bytes from the controller did not decode.
    #[error("malformed {context} from the controller: {source}")]
    Decode {
        /// Which packet.
        context: String,
        /// What was wrong.
        #[source]
        source: DecodeError,
    },
    /// The controller answered, but not with what the protocol requires.
    #[error("unexpected answer to {request}: {detail}")]
    Protocol {
        /// The request.
        request: String,
        /// What came back.
        detail: String,
    },
    /// The controller refused a request (version, recipe, start).
    #[error("the controller refused {request}: {detail}")]
    Refused {
        /// The request.
        request: String,
        /// Its answer.
        detail: String,
    },
    /// The controller's safety system stopped the arm.
    #[error("safety mode {} ({})", .0.code(), .0.meaning())]
    Safety(SafetyMode),
    /// The servo program is not running (it stopped, failed or was replaced).
    #[error("the servo program is not running (runtime state {runtime_state}){}", .message.as_ref().map(|m| format!("; controller says: {m}")).unwrap_or_default())]
    ProgramStopped {
        /// `runtime_state`.
        runtime_state: u32,
        /// The controller's last error text message, if any.
        message: Option<String>,
    },
    /// The program's watchdog stopped the arm because set-points came too slowly.
    #[error(
        "the servo program's watchdog stopped the arm: set-points stopped for longer than {0} s"
    )]
    Watchdog(f64),
}

impl From<UrError> for Error {
    fn from(e: UrError) -> Self {
        match e {
            UrError::Connect { addr, reason } | UrError::ConnectionLost { addr, reason } => {
                Error::Connection {
                    device: format!("UR controller at {addr}"),
                    reason,
                }
            }
            UrError::Timeout { op, after } => Error::Timeout {
                op: format!("UR {op}"),
                after,
            },
            UrError::Safety(mode) => Error::DeviceFault {
                device: "UR controller".into(),
                code: i64::from(mode.code()),
                meaning: format!("safety mode: {}", mode.meaning()),
            },
            UrError::ProgramStopped {
                runtime_state,
                ref message,
            } => Error::DeviceFault {
                device: "UR controller".into(),
                code: i64::from(runtime_state),
                meaning: match message {
                    Some(m) => format!("servo program stopped: {m}"),
                    None => "servo program stopped".into(),
                },
            },
            UrError::Watchdog(_) => Error::backend(ErrorKind::DeviceFault, BACKEND, e),
            UrError::Decode { .. } | UrError::Protocol { .. } => {
                Error::backend(ErrorKind::Protocol, BACKEND, e)
            }
            UrError::Refused { .. } => Error::backend(ErrorKind::Unsupported, BACKEND, e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn safety_modes_become_device_faults_with_their_meaning() {
        let e: Error = UrError::Safety(SafetyMode::ProtectiveStop).into();
        assert_eq!(e.kind(), ErrorKind::DeviceFault);
        match &e {
            Error::DeviceFault { code, meaning, .. } => {
                assert_eq!(*code, 3);
                assert!(meaning.contains("protective stop"), "{meaning}");
            }
            other => panic!("{other:?}"),
        }
        let e: Error = UrError::Safety(SafetyMode::RobotEmergencyStop).into();
        assert!(e.to_string().contains("emergency stop"), "{e}");
        let e: Error = UrError::Decode {
            context: "data package".into(),
            source: DecodeError::BadSize(1),
        }
        .into();
        assert_eq!(e.kind(), ErrorKind::Protocol);
    }
}
