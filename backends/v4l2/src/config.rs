//! The `[camera.settings]` of a V4L2 camera in a rig file.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::error::V4l2Error;

/// What the capture card is asked to send.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CaptureFormat {
    /// Packed 4:2:2, 2 bytes per pixel: no decoding, about 249 MB/s at 1080p60 (USB 3).
    Yuyv,
    /// One JPEG per frame: far less bandwidth, one JPEG decode per frame.
    Mjpeg,
}

impl CaptureFormat {
    /// The V4L2 FourCC.
    pub fn fourcc(self) -> u32 {
        match self {
            CaptureFormat::Yuyv => crate::sys::PIX_FMT_YUYV,
            CaptureFormat::Mjpeg => crate::sys::PIX_FMT_MJPEG,
        }
    }

    /// From a V4L2 FourCC, when the backend can convert it.
    pub fn from_fourcc(code: u32) -> Option<Self> {
        match code {
            c if c == crate::sys::PIX_FMT_YUYV => Some(CaptureFormat::Yuyv),
            c if c == crate::sys::PIX_FMT_MJPEG => Some(CaptureFormat::Mjpeg),
            _ => None,
        }
    }
}

/// How YUYV turns into RGB: the matrix and range the card encodes with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum YuvMatrix {
    /// What the driver reports for the format (`ycbcr_enc`, `quantization`); for a
    /// recorded stream, what its header says.
    #[default]
    Auto,
    /// BT.601, limited range (16-235): the V4L2 default for YUYV.
    Bt601,
    /// BT.601, full range (0-255), as JPEG uses (and the simulated camera).
    Bt601Full,
    /// BT.709, limited range: common on HDMI capture of HD sources.
    Bt709,
}

/// What happens when a recorded stream reaches its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ReplayEnd {
    /// Start again (sequence numbers and timestamps keep counting up).
    #[default]
    Loop,
    /// Deliver nothing more: the camera reports a stalled stream (`Timeout`).
    Stall,
    /// The camera reports a disconnect (`Connection`).
    Disconnect,
}

/// Settings of a V4L2 camera (`backend = "v4l2"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct V4l2Config {
    /// Device node, e.g. `/dev/video0` or a stable `/dev/v4l/by-id/...-video-index0`.
    pub device: Option<String>,
    /// Or the card name `VIDIOC_QUERYCAP` reports (case-insensitive substring), e.g.
    /// `"Cam Link 4K"`: the first capture node whose name contains it.
    pub card: Option<String>,
    /// Test and playback source: a recorded stream file (`fastumi v4l2 stream` writes one)
    /// played through the same pipeline instead of a device. Relative paths are relative
    /// to the working directory.
    pub replay: Option<PathBuf>,
    /// Play a recorded stream at its recorded pace (true) or as fast as it converts.
    pub replay_realtime: bool,
    /// What a recorded stream does at its end.
    pub replay_end: ReplayEnd,
    /// Pixel format asked of the card.
    pub format: CaptureFormat,
    /// Frame width (px).
    pub width: u32,
    /// Frame height (px).
    pub height: u32,
    /// Frame rate asked of the card (Hz).
    pub fps: u32,
    /// Driver buffers (mmap). More absorb longer hiccups of the capture thread.
    pub buffers: u32,
    /// A stream that delivers nothing for this long is reported stalled (s).
    pub timeout_s: f64,
    /// Conversion threads (YUYV or MJPEG to BGR). 1080p60 MJPEG needs about one core of
    /// decoding: use 2 there.
    pub convert_threads: usize,
    /// Frames waiting for each conversion thread; when all are full the capture thread
    /// drops the newest frame (counted) instead of waiting.
    pub convert_queue: usize,
    /// YUYV colour matrix.
    pub yuv: YuvMatrix,
}

impl Default for V4l2Config {
    fn default() -> Self {
        V4l2Config {
            device: None,
            card: None,
            replay: None,
            replay_realtime: true,
            replay_end: ReplayEnd::Loop,
            format: CaptureFormat::Yuyv,
            width: 1920,
            height: 1080,
            fps: 60,
            buffers: 4,
            timeout_s: 1.0,
            convert_threads: 1,
            convert_queue: 2,
            yuv: YuvMatrix::Auto,
        }
    }
}

impl V4l2Config {
    /// Checks the values, naming the first bad one.
    pub fn validate(&self) -> Result<(), V4l2Error> {
        let bad = |s: String| Err(V4l2Error::Config(s));
        if [
            self.device.is_some(),
            self.card.is_some(),
            self.replay.is_some(),
        ]
        .iter()
        .filter(|&&b| b)
        .count()
            > 1
        {
            return bad("give one of `device`, `card` and `replay`".into());
        }
        if self.width == 0 || self.height == 0 || self.width % 2 == 1 {
            return bad(format!(
                "size {}x{}: need an even width and a non-zero height",
                self.width, self.height
            ));
        }
        if self.fps == 0 || self.fps > 1000 {
            return bad(format!("fps = {}: expected 1..1000", self.fps));
        }
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0 && self.timeout_s <= 60.0) {
            return bad(format!("timeout_s = {}: expected (0, 60]", self.timeout_s));
        }
        if self.buffers < 2 || self.buffers > 32 {
            return bad(format!("buffers = {}: expected 2..32", self.buffers));
        }
        if self.convert_threads == 0 || self.convert_threads > 16 {
            return bad(format!(
                "convert_threads = {}: expected 1..16",
                self.convert_threads
            ));
        }
        if self.convert_queue == 0 || self.convert_queue > 64 {
            return bad(format!(
                "convert_queue = {}: expected 1..64",
                self.convert_queue
            ));
        }
        Ok(())
    }
}
