//! Cameras: the GoPro behind an HDMI capture card, a simulator.

use async_trait::async_trait;
use bytes::Bytes;
use serde::{Deserialize, Serialize};

use super::{DeviceInfo, Stamped};
use crate::error::{Error, Result};

/// How a frame's bytes are laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PixelFormat {
    /// 3 bytes per pixel, blue first (OpenCV's order, and the public FastUMI files').
    Bgr8,
    /// 3 bytes per pixel, red first.
    Rgb8,
    /// 1 byte per pixel.
    Gray8,
    /// Packed 4:2:2, 2 bytes per pixel (Y0 U Y1 V), what UVC capture cards deliver.
    Yuyv,
    /// A JPEG image per frame.
    Mjpeg,
}

impl PixelFormat {
    /// Bytes per pixel for uncompressed formats; `None` for MJPEG.
    pub fn bytes_per_pixel(self) -> Option<usize> {
        match self {
            PixelFormat::Bgr8 | PixelFormat::Rgb8 => Some(3),
            PixelFormat::Gray8 => Some(1),
            PixelFormat::Yuyv => Some(2),
            PixelFormat::Mjpeg => None,
        }
    }

    /// The name stored in episode attributes (`bgr8`, `rgb8`, ...).
    pub fn name(self) -> &'static str {
        match self {
            PixelFormat::Bgr8 => "bgr8",
            PixelFormat::Rgb8 => "rgb8",
            PixelFormat::Gray8 => "gray8",
            PixelFormat::Yuyv => "yuyv",
            PixelFormat::Mjpeg => "mjpeg",
        }
    }
}

/// One camera frame. The pixel data is shared, not copied, as it moves through queues.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Layout of `data`.
    pub format: PixelFormat,
    /// The device's frame counter.
    pub sequence: u64,
    /// The pixels, row-major, no row padding.
    pub data: Bytes,
}

impl Frame {
    /// Checks that `data` has the size `width`, `height` and `format` imply.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 {
            return Err(Error::invalid_data(
                "camera frame",
                format!("size {}x{}", self.width, self.height),
            ));
        }
        if let Some(bpp) = self.format.bytes_per_pixel() {
            let want = self.width as usize * self.height as usize * bpp;
            if self.data.len() != want {
                return Err(Error::invalid_data(
                    "camera frame",
                    format!(
                        "{}x{} {} needs {want} bytes, got {}",
                        self.width,
                        self.height,
                        self.format.name(),
                        self.data.len()
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// A device that streams images.
///
/// # Implementing this trait
/// - `start` opens the stream; `next_frame` before `start` fails with
///   `ErrorKind::NotEnabled`.
/// - `next_frame` waits for the next frame, stamps it with the rig clock at receipt and keeps
///   the device's timestamp when it has one. Hand the bytes over as [`Bytes`] so queues move
///   them without copying.
/// - A stalled stream returns `ErrorKind::Timeout` rather than waiting forever.
#[cfg_attr(any(test, feature = "mock"), mockall::automock)]
#[async_trait]
pub trait Camera: Send {
    /// What the device says about itself.
    fn info(&self) -> Result<DeviceInfo>;
    /// The frame rate the device streams at, in Hz.
    fn nominal_rate_hz(&self) -> Result<f64>;
    /// Opens the stream.
    async fn start(&mut self) -> Result<()>;
    /// Closes the stream.
    async fn stop(&mut self) -> Result<()>;
    /// The next frame.
    async fn next_frame(&mut self) -> Result<Stamped<Frame>>;
}
