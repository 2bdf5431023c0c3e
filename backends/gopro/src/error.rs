//! The backend's own error, mapped into [`fastumi_core::Error`].

use std::time::Duration;

use fastumi_core::{Error, ErrorKind};

/// Backend name used in messages.
pub const BACKEND: &str = "gopro";

/// What can go wrong controlling a GoPro over Open GoPro HTTP.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum GoProError {
    /// The camera cannot be reached or the connection broke.
    #[error("GoPro at {addr} unreachable ({path}): {reason}")]
    Unreachable {
        /// `ip:port`.
        addr: String,
        /// The request.
        path: String,
        /// What happened.
        reason: String,
    },
    /// No answer in time.
    #[error("GoPro at {addr} did not answer {path} within {after:?}")]
    Timeout {
        /// `ip:port`.
        addr: String,
        /// The request.
        path: String,
        /// How long it was given.
        after: Duration,
    },
    /// The camera refused an option it does not support (HTTP 403).
    #[error("GoPro at {addr} does not support {setting_name} = {option_name}; supported: {}", supported.join(", "))]
    Unsupported {
        /// `ip:port`.
        addr: String,
        /// The setting id.
        setting: u32,
        /// Its name.
        setting_name: String,
        /// The option id.
        option: u32,
        /// Its name.
        option_name: String,
        /// The options the camera offers, by name.
        supported: Vec<String>,
    },
    /// Any other HTTP error status.
    #[error("GoPro at {addr} answered {path} with HTTP {status}: {body}")]
    Http {
        /// `ip:port`.
        addr: String,
        /// The request.
        path: String,
        /// Status code.
        status: u16,
        /// The start of the body.
        body: String,
    },
    /// A reply that is not HTTP or not the JSON expected.
    #[error("malformed reply from GoPro at {addr} to {path}: {detail}")]
    Malformed {
        /// `ip:port`.
        addr: String,
        /// The request.
        path: String,
        /// What was wrong.
        detail: String,
    },
    /// The camera stayed busy or encoding.
    #[error("GoPro at {addr} still {what} after {after:?}")]
    Busy {
        /// `ip:port`.
        addr: String,
        /// `busy`, `encoding` or both.
        what: String,
        /// How long it was given.
        after: Duration,
    },
    /// A serial number the USB address cannot be derived from.
    #[error(
        "GoPro serial {0:?} does not end in three digits (the USB address is 172.2X.1YZ.51 from them)"
    )]
    BadSerial(String),
}

impl From<GoProError> for Error {
    fn from(e: GoProError) -> Self {
        let kind = match &e {
            GoProError::Unreachable { .. } => ErrorKind::Connection,
            GoProError::Timeout { .. } | GoProError::Busy { .. } => ErrorKind::Timeout,
            GoProError::Unsupported { .. } => ErrorKind::Unsupported,
            GoProError::Http { .. } => ErrorKind::DeviceFault,
            GoProError::Malformed { .. } => ErrorKind::Protocol,
            GoProError::BadSerial(_) => ErrorKind::Config,
        };
        Error::backend(kind, BACKEND, e)
    }
}
