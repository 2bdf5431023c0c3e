//! Video for LeRobot datasets: AV1 (rav1e, pure Rust) in MP4 (mp4-atom boxes).
//!
//! An episode is encoded on its own (its first frame a keyframe) into [`Sample`]s held in
//! memory, compressed; [`Mp4Writer`] appends the samples of consecutive episodes to one
//! file, on one timeline with a time base of exactly `1/fps`, so frame `k` of the file is
//! at `k / fps` and an episode's `from_timestamp` is its first frame's index over fps.
//! LeRobot itself concatenates per-episode files by stream copy; this is the same result
//! without the intermediate files.

mod av1;
mod mp4;

pub use av1::{Av1Encoder, VideoSettings};
pub use mp4::Mp4Writer;

/// One encoded frame (an AV1 temporal unit).
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The bytes stored in the mp4 (no temporal delimiter).
    pub data: Vec<u8>,
    /// Whether a decoder can start here.
    pub keyframe: bool,
}

/// The samples of one episode, with what the container needs to know about them.
#[derive(Debug, Clone, PartialEq)]
pub struct EncodedVideo {
    /// Frame size (px).
    pub width: u32,
    /// Frame height (px).
    pub height: u32,
    /// The codec configuration record (`av1C` contents); episodes sharing a file need
    /// equal ones.
    pub config: Vec<u8>,
    /// One per frame, in presentation order.
    pub samples: Vec<Sample>,
    /// Squared error of the decoded (reconstructed) Y, U and V samples against the
    /// encoder's input, summed, and how many samples that covers.
    pub squared_error: f64,
    /// Samples compared.
    pub compared: u64,
}

impl EncodedVideo {
    /// PSNR (dB) of the decoded YUV against the encoder's input, over all frames.
    pub fn yuv_psnr_db(&self) -> f64 {
        if self.compared == 0 {
            return f64::NAN;
        }
        let mse = self.squared_error / self.compared as f64;
        if mse == 0.0 {
            f64::INFINITY
        } else {
            10.0 * (255.0f64 * 255.0 / mse).log10()
        }
    }

    /// Total bytes of the samples.
    pub fn bytes(&self) -> u64 {
        self.samples.iter().map(|s| s.data.len() as u64).sum()
    }
}
