//! The backend's errors and how they map onto the SDK's [`ErrorKind`].

use std::time::Duration;

use fastumi_core::{Error, ErrorKind};

/// What went wrong in V4L2 capture, replay or conversion.
#[derive(Debug, thiserror::Error)]
pub enum V4l2Error {
    /// A system call on a device node failed.
    #[error("{device}: {op} failed: {source} (errno {errno})")]
    Os {
        /// The node, e.g. `/dev/video0`.
        device: String,
        /// The call, e.g. `VIDIOC_S_FMT`.
        op: &'static str,
        /// `errno`.
        errno: i32,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The device went away (unplugged, driver reset) or the replay says so.
    #[error("{device} disconnected: {reason}")]
    Disconnected {
        /// The node or replay file.
        device: String,
        /// What was seen.
        reason: String,
    },
    /// No frame arrived in time.
    #[error("{device}: no frame for {after:?} (stalled stream: is the HDMI source on?)")]
    Stalled {
        /// The node or replay file.
        device: String,
        /// How long capture waited.
        after: Duration,
    },
    /// The device does not offer what the configuration asks.
    #[error("{device}: {what}")]
    Unsupported {
        /// The node.
        device: String,
        /// What is missing, with what the device offers instead.
        what: String,
    },
    /// The driver answered something inconsistent.
    #[error("{device}: {detail}")]
    Protocol {
        /// The node.
        device: String,
        /// What did not make sense.
        detail: String,
    },
    /// REQBUFS granted no buffers.
    #[error("{0}: the driver granted no mmap buffers")]
    NoBuffers(String),
    /// A path that cannot be a device path.
    #[error("{0:?} is not a usable device path")]
    BadPath(String),
    /// No `/dev/video*` node matched a card name.
    #[error("no V4L2 capture device named {card:?} (found: {found})")]
    NoSuchCard {
        /// The name asked for.
        card: String,
        /// What was found instead.
        found: String,
    },
    /// A recorded stream file is malformed.
    #[error("recorded stream {path}: {detail}")]
    BadStream {
        /// The file.
        path: String,
        /// What is wrong, with the byte offset where known.
        detail: String,
    },
    /// Reading or writing a stream file failed.
    #[error("{op} {path}: {source}")]
    Io {
        /// `reading`, `writing`, `creating`.
        op: &'static str,
        /// The file.
        path: String,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// One frame could not be converted (counted and skipped by the camera).
    #[error("frame {sequence}: {detail}")]
    CorruptFrame {
        /// The driver's sequence number.
        sequence: u64,
        /// Why.
        detail: String,
    },
    /// A setting is wrong.
    #[error("camera settings: {0}")]
    Config(String),
}

impl V4l2Error {
    /// From an OS error of `op` on `device`; ENODEV/ENXIO/EIO mean the device is gone.
    pub fn from_errno(device: &str, op: &'static str, source: std::io::Error) -> Self {
        let errno = source.raw_os_error().unwrap_or(0);
        if matches!(errno, libc::ENODEV | libc::ENXIO | libc::EIO) {
            return V4l2Error::Disconnected {
                device: device.into(),
                reason: format!("{op}: {source}"),
            };
        }
        V4l2Error::Os {
            device: device.into(),
            op,
            errno,
            source,
        }
    }

    /// The coarse kind generic code branches on.
    pub fn kind(&self) -> ErrorKind {
        match self {
            V4l2Error::Os { errno, .. } if *errno == libc::ENOENT || *errno == libc::EACCES => {
                ErrorKind::Connection
            }
            V4l2Error::Os { errno, .. } if *errno == libc::EBUSY => ErrorKind::Connection,
            V4l2Error::Os { .. } => ErrorKind::Io,
            V4l2Error::Disconnected { .. } | V4l2Error::NoSuchCard { .. } => ErrorKind::Connection,
            V4l2Error::Stalled { .. } => ErrorKind::Timeout,
            V4l2Error::Unsupported { .. } => ErrorKind::Unsupported,
            V4l2Error::Protocol { .. } | V4l2Error::NoBuffers(_) => ErrorKind::Protocol,
            V4l2Error::BadPath(_) | V4l2Error::Config(_) => ErrorKind::Config,
            V4l2Error::BadStream { .. } | V4l2Error::CorruptFrame { .. } => ErrorKind::InvalidData,
            V4l2Error::Io { .. } => ErrorKind::Io,
        }
    }
}

impl From<V4l2Error> for Error {
    fn from(e: V4l2Error) -> Self {
        Error::backend(e.kind(), "v4l2", e)
    }
}
