//! The crate's error, and how it maps onto the SDK's [`ErrorKind`].

use fastumi_core::{Error, ErrorKind};

/// What to install when no usable librealsense was found.
pub const INSTALL_HINT: &str = "install librealsense 2.53.1, the last release that drives a T265 \
(Intel's librealsense2 2.53.1 package, or a build of tag v2.53.1), or make the one in the PyPI wheel \
pyrealsense2==2.53.1.4623 loadable with backends/realsense/scripts/fetch-librealsense.sh, then point \
`settings.library` or FASTUMI_LIBREALSENSE at it";

/// Everything that can go wrong between the SDK and a T265 or its recording.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RealsenseError {
    /// No candidate library could be loaded.
    #[error("no usable librealsense; tried {}; {INSTALL_HINT}", tried.join("; "))]
    NotFound {
        /// Each candidate with why it failed.
        tried: Vec<String>,
    },
    /// The dynamic loader refused a file.
    #[error("{library}: {detail}")]
    Load {
        /// The file or soname.
        library: String,
        /// The loader's message.
        detail: String,
    },
    /// The library lacks a function this crate needs.
    #[error("{library} has no {symbol} ({detail}): is it librealsense 2.x?")]
    MissingSymbol {
        /// The file.
        library: String,
        /// The missing function.
        symbol: &'static str,
        /// The loader's message.
        detail: String,
    },
    /// The library's API version cannot serve this crate.
    #[error(
        "{library} is librealsense API {found}, this crate needs 2.x with x >= 53 (API {needed})"
    )]
    ApiVersion {
        /// The file.
        library: String,
        /// What it reports.
        found: i32,
        /// What this crate passes to `rs2_create_context`.
        needed: i32,
    },
    /// A librealsense call failed.
    #[error("{during}: {function}({args}) failed: {message} ({exception})")]
    Call {
        /// What this crate was doing.
        during: &'static str,
        /// The function librealsense names.
        function: String,
        /// Its arguments, as librealsense prints them.
        args: String,
        /// The library's message.
        message: String,
        /// The exception type's name.
        exception: String,
        /// `rs2_exception_type`.
        exception_code: i32,
    },
    /// No device is connected (or none with the configured serial).
    #[error("no RealSense device{} found by {library}: plug the T265 into USB 3, check the udev rules (non-root access), and retry after a few seconds if it was just plugged in (a fresh T265 boots its firmware and re-enumerates)", serial.as_ref().map(|s| format!(" with serial {s}")).unwrap_or_default())]
    NoDevice {
        /// The configured serial.
        serial: Option<String>,
        /// The library used.
        library: String,
    },
    /// A recording that librealsense cannot open.
    #[error("recording {path} cannot be played: {detail}")]
    BadRecording {
        /// The file.
        path: String,
        /// Why.
        detail: String,
    },
    /// The recording played to its end.
    #[error("end of recording {path} after {poses} poses")]
    EndOfRecording {
        /// The file.
        path: String,
        /// Poses delivered since the last start.
        poses: u64,
    },
    /// No pose arrived in time.
    #[error("no pose from the T265 within {after_s} s")]
    Timeout {
        /// How long it waited (s).
        after_s: f64,
    },
    /// A call that needs a started stream.
    #[error("the T265 is not started: cannot {op} (call start() first)")]
    NotStarted {
        /// The refused operation.
        op: &'static str,
    },
    /// A pose that is not a pose.
    #[error("pose frame {frame}: {detail}")]
    InvalidPose {
        /// Its frame number.
        frame: u64,
        /// What is wrong.
        detail: String,
    },
    /// A setting that cannot work.
    #[error("[tracker.settings] {key}: {detail}")]
    Config {
        /// The key.
        key: &'static str,
        /// What is wrong.
        detail: String,
    },
}

impl RealsenseError {
    /// The kind generic code branches on.
    pub fn kind(&self) -> ErrorKind {
        match self {
            RealsenseError::NotFound { .. }
            | RealsenseError::Load { .. }
            | RealsenseError::MissingSymbol { .. }
            | RealsenseError::ApiVersion { .. }
            | RealsenseError::Config { .. } => ErrorKind::Config,
            RealsenseError::NoDevice { .. } | RealsenseError::EndOfRecording { .. } => {
                ErrorKind::Connection
            }
            RealsenseError::BadRecording { .. } | RealsenseError::InvalidPose { .. } => {
                ErrorKind::InvalidData
            }
            RealsenseError::Timeout { .. } => ErrorKind::Timeout,
            RealsenseError::NotStarted { .. } => ErrorKind::NotEnabled,
            RealsenseError::Call {
                message,
                exception_code,
                ..
            } => {
                if message.contains("No device connected") {
                    return ErrorKind::Connection;
                }
                // rs2_exception_type: 1 camera disconnected, 2 backend, 3 invalid value,
                // 4 wrong API call sequence, 5 not implemented, 6 device in recovery mode,
                // 7 io; 0 and 8 (a plain std::exception) say nothing more.
                match exception_code {
                    1 | 2 | 7 => ErrorKind::Connection,
                    3 => ErrorKind::InvalidData,
                    5 => ErrorKind::Unsupported,
                    6 => ErrorKind::DeviceFault,
                    _ => ErrorKind::Protocol,
                }
            }
        }
    }
}

impl From<RealsenseError> for Error {
    fn from(e: RealsenseError) -> Self {
        Error::backend(e.kind(), "t265", e)
    }
}
