//! The backend's own error, mapped into [`fastumi_core::Error`] with the kind generic code
//! branches on.

use std::time::Duration;

use fastumi_core::{Error, ErrorKind};

/// Backend name used in messages and device info.
pub const BACKEND: &str = "baton-mini";

/// What can go wrong talking to a RoboBaton MINI.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum MiniError {
    /// A socket could not be opened, or closed, or broke.
    #[error("link to RoboBaton MINI {peer} ({what}) lost: {reason}")]
    Lost {
        /// `host:port`.
        peer: String,
        /// Which link: `control`, `fast odometry`, `stream channel 1`, `heartbeat`.
        what: &'static str,
        /// What happened.
        reason: String,
    },
    /// No answer in time.
    #[error("{op} on RoboBaton MINI {peer} timed out after {after:?}")]
    Timeout {
        /// `host:port`.
        peer: String,
        /// The operation.
        op: String,
        /// How long it was given.
        after: Duration,
    },
    /// A reply that does not follow the protocol.
    #[error("malformed {what} from RoboBaton MINI {peer}: {detail}")]
    Malformed {
        /// What was being read.
        what: String,
        /// `host:port`.
        peer: String,
        /// What was wrong.
        detail: String,
    },
    /// The device answered a request with an HTTP error status.
    #[error("RoboBaton MINI {peer} answered {method} {uri} with HTTP {status}: {body}")]
    HttpStatus {
        /// `host:port`.
        peer: String,
        /// `GET` or `PUT`.
        method: &'static str,
        /// The URI.
        uri: String,
        /// The status code.
        status: u16,
        /// The start of the body.
        body: String,
    },
    /// The device refused a PUT: `errCode` other than 200.
    #[error("RoboBaton MINI {peer} refused PUT {uri}: errCode {code}")]
    Refused {
        /// `host:port`.
        peer: String,
        /// The URI.
        uri: String,
        /// The device's errCode.
        code: i64,
    },
    /// The algorithm did not reach the running state.
    #[error(
        "RoboBaton MINI {peer}: algorithm still {status} after {after:?} (is the lens covered or the scene too dark?)"
    )]
    NotRunning {
        /// `host:port`.
        peer: String,
        /// The last status seen.
        status: String,
        /// How long it was given.
        after: Duration,
    },
}

impl From<MiniError> for Error {
    fn from(e: MiniError) -> Self {
        match e {
            MiniError::Lost { peer, what, reason } => Error::Connection {
                device: format!("RoboBaton MINI {peer} ({what})"),
                reason,
            },
            MiniError::Timeout { peer, op, after } => Error::Timeout {
                op: format!("{op} on RoboBaton MINI {peer}"),
                after,
            },
            MiniError::Refused { peer, uri, code } => Error::DeviceFault {
                device: format!("RoboBaton MINI {peer}"),
                code,
                meaning: format!("PUT {uri} refused (errCode {code}; 200 means success)"),
            },
            e @ MiniError::HttpStatus { .. } => Error::backend(ErrorKind::DeviceFault, BACKEND, e),
            e @ MiniError::Malformed { .. } => Error::backend(ErrorKind::Protocol, BACKEND, e),
            e @ MiniError::NotRunning { .. } => Error::backend(ErrorKind::DeviceFault, BACKEND, e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_keep_their_kind_and_name_what_was_wrong() {
        let e: Error = MiniError::Refused {
            peer: "127.0.0.1:8000".into(),
            uri: "/Algorithm/enable/4".into(),
            code: 500,
        }
        .into();
        assert_eq!(e.kind(), ErrorKind::DeviceFault);
        assert!(e.to_string().contains("/Algorithm/enable/4"), "{e}");
        let e: Error = MiniError::Malformed {
            what: "reply".into(),
            peer: "x".into(),
            detail: "not JSON".into(),
        }
        .into();
        assert_eq!(e.kind(), ErrorKind::Protocol);
        let e: Error = MiniError::Lost {
            peer: "x".into(),
            what: "heartbeat",
            reason: "eof".into(),
        }
        .into();
        assert_eq!(e.kind(), ErrorKind::Connection);
        assert!(e.to_string().contains("heartbeat"), "{e}");
    }
}
