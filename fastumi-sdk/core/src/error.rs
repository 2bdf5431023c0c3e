//! The SDK's error type and the coarse [`ErrorKind`] that generic code branches on.
//!
//! Backends keep their own detailed error enums and convert them into [`Error`] (usually
//! through [`Error::backend`]), so a collection or execution loop can decide what to do
//! (retry, stop the arm, give up) from [`Error::kind`] alone, while the message still names
//! the device, the operation and the value that was wrong.

use std::time::Duration;

/// Result alias used across the SDK.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What went wrong, coarsely: the part of an error that generic code can act on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// A device could not be reached or the link dropped.
    Connection,
    /// An operation did not finish in time.
    Timeout,
    /// A command was sent to a device that is not connected, started, activated or enabled.
    NotEnabled,
    /// A value lies outside a limit (joint range, velocity, workspace, ...).
    OutOfLimit,
    /// A peer sent something that does not follow its protocol.
    Protocol,
    /// Data (a file, a sample, a user value) is malformed, non-finite or inconsistent.
    InvalidData,
    /// Reading or writing the file system failed.
    Io,
    /// The device or backend cannot do what was asked.
    Unsupported,
    /// The device reported a fault of its own (an error code, a protective stop).
    DeviceFault,
    /// The operation was cancelled (Ctrl-C, operator stop).
    Cancelled,
    /// A solver did not converge (inverse kinematics, calibration).
    NoSolution,
    /// A configuration file or value is wrong.
    Config,
}

/// The SDK's error. Variants carry the values needed for a message a user can act on.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Could not connect to, or lost the connection with, a device.
    #[error("connection to {device} failed: {reason}")]
    Connection {
        /// Which device (backend name and address where known).
        device: String,
        /// What happened.
        reason: String,
    },
    /// An operation timed out.
    #[error("{op} timed out after {after:?}")]
    Timeout {
        /// The operation that did not finish.
        op: String,
        /// How long it was given.
        after: Duration,
    },
    /// A command reached a device that is not in a state to accept it.
    #[error("{device} is not enabled: cannot {op} (call {needed} first)")]
    NotEnabled {
        /// The device.
        device: String,
        /// The command that was refused.
        op: String,
        /// The lifecycle step that is missing, e.g. `enable()`.
        needed: String,
    },
    /// A value outside its limit.
    #[error("{what} = {value} is outside the limit {limit}")]
    OutOfLimit {
        /// What was limited, e.g. `joint 3 velocity (rad/s)`.
        what: String,
        /// The offending value.
        value: f64,
        /// The limit, as text (e.g. `[-3.14, 3.14]` or `<= 2.0`).
        limit: String,
    },
    /// A protocol violation by a peer.
    #[error("protocol error from {peer}: {detail}")]
    Protocol {
        /// The peer (device or file kind).
        peer: String,
        /// What did not parse or did not match.
        detail: String,
    },
    /// Malformed or inconsistent data.
    #[error("invalid data in {context}: {detail}")]
    InvalidData {
        /// Where the data came from (file and dataset, device, argument).
        context: String,
        /// What is wrong with it.
        detail: String,
    },
    /// A file-system error, with the path involved.
    #[error("{op} {path}: {source}")]
    Io {
        /// What was being done (`reading`, `writing`, `creating`).
        op: &'static str,
        /// The path.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// Something the device or backend does not support.
    #[error("{what} is not supported by {by}")]
    Unsupported {
        /// What was asked.
        what: String,
        /// Which device or backend.
        by: String,
    },
    /// A device reported a fault of its own.
    #[error("{device} reported fault {code}: {meaning}")]
    DeviceFault {
        /// The device.
        device: String,
        /// The device's own code.
        code: i64,
        /// What the code means, from the vendor's documentation.
        meaning: String,
    },
    /// The operation was cancelled.
    #[error("cancelled: {reason}")]
    Cancelled {
        /// Why (e.g. `Ctrl-C`).
        reason: String,
    },
    /// A solver found no solution.
    #[error("no solution for {what}: {detail}")]
    NoSolution {
        /// What was being solved.
        what: String,
        /// Why it failed (residual, iterations).
        detail: String,
    },
    /// A configuration problem.
    #[error("configuration error in {source_name}: {detail}")]
    Config {
        /// The file or section.
        source_name: String,
        /// What is wrong.
        detail: String,
    },
    /// An error from a backend crate, keeping its own type as the source.
    #[error("{backend}: {source}")]
    Backend {
        /// The coarse kind the backend chose for it.
        kind: ErrorKind,
        /// The backend's name.
        backend: &'static str,
        /// The backend's own error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
}

impl Error {
    /// The coarse kind of this error.
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::Connection { .. } => ErrorKind::Connection,
            Error::Timeout { .. } => ErrorKind::Timeout,
            Error::NotEnabled { .. } => ErrorKind::NotEnabled,
            Error::OutOfLimit { .. } => ErrorKind::OutOfLimit,
            Error::Protocol { .. } => ErrorKind::Protocol,
            Error::InvalidData { .. } => ErrorKind::InvalidData,
            Error::Io { .. } => ErrorKind::Io,
            Error::Unsupported { .. } => ErrorKind::Unsupported,
            Error::DeviceFault { .. } => ErrorKind::DeviceFault,
            Error::Cancelled { .. } => ErrorKind::Cancelled,
            Error::NoSolution { .. } => ErrorKind::NoSolution,
            Error::Config { .. } => ErrorKind::Config,
            Error::Backend { kind, .. } => *kind,
        }
    }

    /// Wraps a backend's own error with the kind generic code should see.
    pub fn backend(
        kind: ErrorKind,
        backend: &'static str,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        Error::Backend {
            kind,
            backend,
            source: Box::new(source),
        }
    }

    /// Shorthand for [`Error::InvalidData`].
    pub fn invalid_data(context: impl Into<String>, detail: impl Into<String>) -> Self {
        Error::InvalidData {
            context: context.into(),
            detail: detail.into(),
        }
    }

    /// Shorthand for [`Error::NotEnabled`].
    pub fn not_enabled(
        device: impl Into<String>,
        op: impl Into<String>,
        needed: impl Into<String>,
    ) -> Self {
        Error::NotEnabled {
            device: device.into(),
            op: op.into(),
            needed: needed.into(),
        }
    }

    /// Shorthand for [`Error::OutOfLimit`].
    pub fn out_of_limit(what: impl Into<String>, value: f64, limit: impl Into<String>) -> Self {
        Error::OutOfLimit {
            what: what.into(),
            value,
            limit: limit.into(),
        }
    }

    /// Shorthand for [`Error::Io`].
    pub fn io(op: &'static str, path: impl AsRef<std::path::Path>, source: std::io::Error) -> Self {
        Error::Io {
            op,
            path: path.as_ref().display().to_string(),
            source,
        }
    }

    /// Shorthand for [`Error::Config`].
    pub fn config(source_name: impl Into<String>, detail: impl Into<String>) -> Self {
        Error::Config {
            source_name: source_name.into(),
            detail: detail.into(),
        }
    }

    /// Shorthand for [`Error::Protocol`].
    pub fn protocol(peer: impl Into<String>, detail: impl Into<String>) -> Self {
        Error::Protocol {
            peer: peer.into(),
            detail: detail.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("register 0x07D0 read returned 2 bytes, expected 6")]
    struct ShortRead;

    #[test]
    fn backend_errors_keep_their_kind_and_message() {
        let e = Error::backend(ErrorKind::Protocol, "robotiq", ShortRead);
        assert_eq!(e.kind(), ErrorKind::Protocol);
        assert_eq!(
            e.to_string(),
            "robotiq: register 0x07D0 read returned 2 bytes, expected 6"
        );
    }

    #[test]
    fn messages_name_what_was_wrong() {
        let e = Error::out_of_limit("joint 2 velocity (rad/s)", 3.5, "<= 3.14");
        assert_eq!(e.kind(), ErrorKind::OutOfLimit);
        assert!(e.to_string().contains("joint 2 velocity"));
        let e = Error::not_enabled("sim-arm", "servo_joints", "enable()");
        assert_eq!(e.kind(), ErrorKind::NotEnabled);
        assert!(e.to_string().contains("enable()"));
    }
}
