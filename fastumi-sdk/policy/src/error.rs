//! The crate's own error, mapped into [`fastumi_sdk::Error`] with the kind generic code
//! (and the execution loop's fault report) branches on.

use std::time::Duration;

use fastumi_sdk::{Error, ErrorKind};

/// Name used in messages.
pub const BACKEND: &str = "policy";

/// What can go wrong running a learned policy.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PolicyError {
    /// The policy description (`--policy-config`) is wrong.
    #[error("policy config {source_name}: {detail}")]
    Config {
        /// The file (or `defaults`).
        source_name: String,
        /// What is wrong.
        detail: String,
    },
    /// The model file could not be read or is not a model tract can run.
    #[error("model {path}: {detail}")]
    Model {
        /// The model file.
        path: String,
        /// What is wrong.
        detail: String,
    },
    /// The model's inputs or outputs do not match the policy description.
    #[error("model {path} does not match the policy config: {detail}")]
    ModelMismatch {
        /// The model file.
        path: String,
        /// Which input or output, and how.
        detail: String,
    },
    /// Inference itself failed.
    #[error("inference failed: {0}")]
    Inference(String),
    /// The policy server could not be reached, or the link dropped.
    #[error("policy server {url}: {reason}")]
    Connection {
        /// The server.
        url: String,
        /// What happened.
        reason: String,
    },
    /// The server answered with an error (openpi sends its traceback as a text frame).
    #[error("policy server {url} reported an error: {message}")]
    Server {
        /// The server.
        url: String,
        /// Its message (for openpi, the Python traceback).
        message: String,
    },
    /// A reply does not follow the protocol (not msgpack, not a map, bad array encoding).
    #[error("malformed reply from {url}: {detail}")]
    Malformed {
        /// The server.
        url: String,
        /// What was wrong.
        detail: String,
    },
    /// The policy's actions cannot be executed: wrong shape, not finite, not a rotation.
    #[error("refused actions: {0}")]
    BadActions(String),
    /// An observation lacks what the policy needs (no camera frame, no gripper width).
    #[error("observation lacks {0}")]
    MissingObservation(String),
    /// No answer in time.
    #[error("{op} timed out after {after:?}")]
    Timeout {
        /// What was waited for.
        op: String,
        /// How long.
        after: Duration,
    },
    /// A request was abandoned midway; the strict request/reply stream is out of step.
    #[error(
        "the link to {url} is out of step (a request was abandoned before its reply): reconnect"
    )]
    OutOfStep {
        /// The server.
        url: String,
    },
}

impl PolicyError {
    /// The coarse kind.
    pub fn kind(&self) -> ErrorKind {
        match self {
            PolicyError::Config { .. } => ErrorKind::Config,
            PolicyError::Model { .. } | PolicyError::ModelMismatch { .. } => ErrorKind::Config,
            PolicyError::Inference(_) => ErrorKind::DeviceFault,
            PolicyError::Connection { .. } | PolicyError::OutOfStep { .. } => ErrorKind::Connection,
            PolicyError::Server { .. } => ErrorKind::DeviceFault,
            PolicyError::Malformed { .. } => ErrorKind::Protocol,
            PolicyError::BadActions(_) | PolicyError::MissingObservation(_) => {
                ErrorKind::InvalidData
            }
            PolicyError::Timeout { .. } => ErrorKind::Timeout,
        }
    }

    pub(crate) fn config(source_name: impl Into<String>, detail: impl Into<String>) -> Self {
        PolicyError::Config {
            source_name: source_name.into(),
            detail: detail.into(),
        }
    }

    pub(crate) fn bad(detail: impl Into<String>) -> Self {
        PolicyError::BadActions(detail.into())
    }
}

impl From<PolicyError> for Error {
    fn from(e: PolicyError) -> Error {
        Error::backend(e.kind(), BACKEND, e)
    }
}

/// The crate's result type (errors already in the SDK's form).
pub type Result<T> = std::result::Result<T, Error>;

/// The policy error inside an SDK error, if it is one.
pub fn policy_error_of(e: &Error) -> Option<&PolicyError> {
    match e {
        Error::Backend { source, .. } => source.downcast_ref::<PolicyError>(),
        _ => None,
    }
}
