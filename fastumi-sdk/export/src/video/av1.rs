//! AV1 encoding with rav1e (no assembly, so no nasm; one thread per encoder, since the
//! export encodes several episodes at once).

use rav1e::prelude::{
    ChromaSampling, ColorDescription, ColorPrimaries, Config, Context, EncoderConfig,
    EncoderStatus, FrameType, MatrixCoefficients, PixelRange, Rational, SpeedSettings,
    TransferCharacteristics,
};

use super::{EncodedVideo, Sample};
use crate::error::ExportError;
use crate::image::Yuv420;

/// The colour signalled in the AV1 sequence header and the mp4's `colr` box: BT.601
/// (SMPTE 170M) primaries, transfer and matrix, what [`crate::image::rgb_to_yuv420`]
/// converts with and what FFmpeg assumes when it converts yuv420p back to RGB.
pub(crate) const COLOUR: ColorDescription = ColorDescription {
    color_primaries: ColorPrimaries::BT601,
    transfer_characteristics: TransferCharacteristics::BT601,
    matrix_coefficients: MatrixCoefficients::BT601,
};
/// Limited ("TV", 16..235) range, as [`crate::image::rgb_to_yuv420`] writes it.
pub(crate) const PIXEL_RANGE: PixelRange = PixelRange::Limited;

/// Encoder settings (what info.json's video block reports).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VideoSettings {
    /// Frames per second.
    pub fps: u32,
    /// rav1e quantizer 0..=255 (lower is better quality, larger files).
    pub quantizer: u8,
    /// rav1e speed preset 0..=10 (10 is fastest).
    pub speed: u8,
    /// Keyframe interval in frames (LeRobot's `g`; 2 by default, so a random frame is at
    /// most one frame away from a keyframe).
    pub gop: u32,
}

impl Default for VideoSettings {
    fn default() -> Self {
        VideoSettings {
            fps: 30,
            quantizer: 80,
            speed: 10,
            gop: 2,
        }
    }
}

/// One episode's AV1 encoder: frames in, [`EncodedVideo`] out.
pub struct Av1Encoder {
    ctx: Context<u8>,
    width: usize,
    height: usize,
    video: EncodedVideo,
}

impl Av1Encoder {
    /// An encoder for frames of `width x height` (both even).
    pub fn new(width: u32, height: u32, settings: &VideoSettings) -> Result<Self, ExportError> {
        if width % 2 != 0 || height % 2 != 0 || width == 0 || height == 0 {
            return Err(ExportError::Encoder(format!(
                "{width}x{height}: yuv420p needs an even, non-zero width and height"
            )));
        }
        if settings.fps == 0 || settings.gop == 0 || settings.speed > 10 {
            return Err(ExportError::Encoder(format!("bad settings {settings:?}")));
        }
        let enc = EncoderConfig {
            width: width as usize,
            height: height as usize,
            time_base: Rational::new(1, settings.fps as u64),
            bit_depth: 8,
            chroma_sampling: ChromaSampling::Cs420,
            pixel_range: PIXEL_RANGE,
            color_description: Some(COLOUR),
            min_key_frame_interval: settings.gop as u64,
            max_key_frame_interval: settings.gop as u64,
            // No frame reordering: each packet is the next shown frame.
            low_latency: true,
            quantizer: settings.quantizer as usize,
            min_quantizer: 0,
            bitrate: 0,
            speed_settings: SpeedSettings::from_preset(settings.speed),
            ..Default::default()
        };
        let cfg = Config::new().with_encoder_config(enc).with_threads(1);
        let ctx: Context<u8> = cfg
            .new_context()
            .map_err(|e| ExportError::Encoder(format!("configuring rav1e: {e}")))?;
        let config = ctx.container_sequence_header();
        Ok(Av1Encoder {
            ctx,
            width: width as usize,
            height: height as usize,
            video: EncodedVideo {
                width,
                height,
                config,
                samples: Vec::new(),
                squared_error: 0.0,
                compared: 0,
            },
        })
    }

    /// Encodes the next frame.
    pub fn push(&mut self, yuv: &Yuv420) -> Result<(), ExportError> {
        let (w, h) = (self.width, self.height);
        if yuv.y.len() != w * h || yuv.u.len() != w * h / 4 || yuv.v.len() != w * h / 4 {
            return Err(ExportError::Encoder(format!(
                "a picture that is not {w}x{h} 4:2:0"
            )));
        }
        let mut frame = self.ctx.new_frame();
        let [py, pu, pv] = &mut frame.planes;
        py.copy_from_raw_u8(&yuv.y, w, 1);
        pu.copy_from_raw_u8(&yuv.u, w / 2, 1);
        pv.copy_from_raw_u8(&yuv.v, w / 2, 1);
        self.ctx
            .send_frame(frame)
            .map_err(|e| ExportError::Encoder(format!("sending a frame: {e}")))?;
        self.drain(false)
    }

    fn drain(&mut self, to_end: bool) -> Result<(), ExportError> {
        loop {
            match self.ctx.receive_packet() {
                Ok(p) => {
                    if let (Some(rec), Some(src)) = (&p.rec, &p.source) {
                        // The reconstruction is what every conforming decoder outputs.
                        for (r, s) in rec.planes.iter().zip(&src.planes) {
                            let (se, n) = plane_squared_error(r, s);
                            self.video.squared_error += se;
                            self.video.compared += n;
                        }
                    }
                    let mut data = p.data;
                    // A temporal delimiter OBU (type 2, empty) starts each packet; the
                    // AV1-in-ISOBMFF binding says samples should not carry one.
                    if data.starts_with(&[0x12, 0x00]) {
                        data.drain(..2);
                    }
                    self.video.samples.push(Sample {
                        data,
                        keyframe: p.frame_type == FrameType::KEY,
                    });
                }
                Err(EncoderStatus::Encoded) => continue,
                Err(EncoderStatus::NeedMoreData) if !to_end => return Ok(()),
                Err(EncoderStatus::LimitReached) => return Ok(()),
                Err(e) => return Err(ExportError::Encoder(format!("receiving a packet: {e}"))),
            }
        }
    }

    /// Flushes the encoder and returns every frame's sample.
    pub fn finish(mut self) -> Result<EncodedVideo, ExportError> {
        self.ctx.flush();
        self.drain(true)?;
        Ok(self.video)
    }
}

/// Sum of squared differences over the visible area of two planes, and the sample count.
fn plane_squared_error(a: &rav1e::prelude::Plane<u8>, b: &rav1e::prelude::Plane<u8>) -> (f64, u64) {
    let (w, h) = (a.cfg.width.min(b.cfg.width), a.cfg.height.min(b.cfg.height));
    let (da, db) = (a.data_origin(), b.data_origin());
    let mut se = 0.0;
    for y in 0..h {
        let ra = da
            .get(y * a.cfg.stride..y * a.cfg.stride + w)
            .unwrap_or(&[]);
        let rb = db
            .get(y * b.cfg.stride..y * b.cfg.stride + w)
            .unwrap_or(&[]);
        se += ra
            .iter()
            .zip(rb)
            .map(|(x, y)| {
                let d = *x as f64 - *y as f64;
                d * d
            })
            .sum::<f64>();
    }
    (se, (w * h) as u64)
}
