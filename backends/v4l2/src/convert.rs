//! Raw frames to the episode layout (BGR8, row-major, no padding): YUYV by fixed-point
//! arithmetic, MJPEG with zune-jpeg after the missing Huffman tables are put back.

use zune_jpeg::JpegDecoder;
use zune_jpeg::zune_core::bytestream::ZCursor;
use zune_jpeg::zune_core::colorspace::ColorSpace;
use zune_jpeg::zune_core::options::DecoderOptions;

use crate::config::{CaptureFormat, YuvMatrix};
use crate::huffman::with_huffman_tables;

/// Fixed-point (16 fractional bits) YCbCr to RGB coefficients.
#[derive(Debug, Clone, Copy)]
struct Coeffs {
    y_offset: i32,
    y: i32,
    r_v: i32,
    g_u: i32,
    g_v: i32,
    b_u: i32,
}

const ONE: f64 = 65536.0;

fn coeffs(m: YuvMatrix) -> Coeffs {
    // (luma offset, luma gain, Cr->R, Cb->G, Cr->G, Cb->B): BT.601/BT.709 inverse
    // matrices, scaled by 255/219 (luma) and 255/224 (chroma) for limited range.
    let (off, ky, rv, gu, gv, bu) = match m {
        YuvMatrix::Bt601Full => (0, 1.0, 1.402, 0.344_136, 0.714_136, 1.772),
        YuvMatrix::Bt601 | YuvMatrix::Auto => {
            (16, 1.164_383, 1.596_027, 0.391_762, 0.812_968, 2.017_232)
        }
        YuvMatrix::Bt709 => (16, 1.164_383, 1.792_741, 0.213_249, 0.532_909, 2.112_402),
    };
    let q = |c: f64| (c * ONE).round() as i32;
    Coeffs {
        y_offset: off,
        y: q(ky),
        r_v: q(rv),
        g_u: q(gu),
        g_v: q(gv),
        b_u: q(bu),
    }
}

/// Per-byte products of one matrix (16 fractional bits, rounding included), and a clamp
/// table: with them a pixel costs lookups and additions. The clamp is a table rather than
/// `clamp(0, 255)` because the compiler turns the latter into branches, which mispredict on
/// camera noise: about 5x slower per frame on this machine's benchmark (docs/camera.md).
struct Tables {
    y: [i32; 256],
    b_u: [i32; 256],
    g_u: [i32; 256],
    g_v: [i32; 256],
    r_v: [i32; 256],
    /// `clip[CLIP_ZERO + v] = v.clamp(0, 255)`.
    clip: [u8; CLIP_LEN],
}

/// Index of 0 in the clamp table. Sums of a luma and a chroma term lie in about
/// [-290, 550] for every supported matrix; the table covers [-768, 1279], and indices are
/// masked into it, so no input byte can reach outside.
const CLIP_ZERO: i32 = 768;
const CLIP_LEN: usize = 2048;

impl Tables {
    fn new(m: YuvMatrix) -> Self {
        let c = coeffs(m);
        let half = 1 << 15;
        let mut t = Tables {
            y: [0; 256],
            b_u: [0; 256],
            g_u: [0; 256],
            g_v: [0; 256],
            r_v: [0; 256],
            clip: [0; CLIP_LEN],
        };
        for i in 0..256 {
            let x = i as i32;
            let d = x - 128;
            t.y[i] = (x - c.y_offset) * c.y;
            t.b_u[i] = c.b_u * d + half;
            t.g_u[i] = half - c.g_u * d;
            t.g_v[i] = -c.g_v * d;
            t.r_v[i] = c.r_v * d + half;
        }
        for (i, v) in t.clip.iter_mut().enumerate() {
            *v = (i as i32 - CLIP_ZERO).clamp(0, 255) as u8;
        }
        t
    }

    /// Wrapping arithmetic here and in the loop: the sums are bounded (above), and a debug
    /// build's overflow checks would otherwise cost a third of the conversion.
    #[inline(always)]
    fn to_u8(&self, v: i32) -> u8 {
        self.clip[(v >> 16).wrapping_add(CLIP_ZERO) as usize & (CLIP_LEN - 1)]
    }
}

/// Converts packed YUYV (`Y0 U Y1 V`, 4 bytes per pixel pair) to BGR8 into `out`
/// (`yuyv.len() / 2 * 3` bytes). Both lengths are checked by the caller.
pub fn yuyv_to_bgr_into(yuyv: &[u8], out: &mut [u8], matrix: YuvMatrix) {
    let t = Tables::new(matrix);
    for (q, o) in yuyv.chunks_exact(4).zip(out.chunks_exact_mut(6)) {
        let (u, v) = (q[1] as usize, q[3] as usize);
        let b = t.b_u[u];
        let g = t.g_u[u].wrapping_add(t.g_v[v]);
        let r = t.r_v[v];
        let y0 = t.y[q[0] as usize];
        let y1 = t.y[q[2] as usize];
        o[0] = t.to_u8(y0.wrapping_add(b));
        o[1] = t.to_u8(y0.wrapping_add(g));
        o[2] = t.to_u8(y0.wrapping_add(r));
        o[3] = t.to_u8(y1.wrapping_add(b));
        o[4] = t.to_u8(y1.wrapping_add(g));
        o[5] = t.to_u8(y1.wrapping_add(r));
    }
}

/// A converter for one stream's frames.
#[derive(Debug, Clone)]
pub struct Converter {
    format: CaptureFormat,
    width: u32,
    height: u32,
    yuv: YuvMatrix,
}

impl Converter {
    /// For frames of `format` at `width` x `height`.
    pub fn new(format: CaptureFormat, width: u32, height: u32, yuv: YuvMatrix) -> Self {
        Converter {
            format,
            width,
            height,
            yuv,
        }
    }

    /// Bytes of a converted frame.
    pub fn bgr_len(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    /// One raw frame to BGR8; the error says why the frame is unusable.
    pub fn to_bgr(&self, raw: &[u8]) -> Result<Vec<u8>, String> {
        match self.format {
            CaptureFormat::Yuyv => {
                let want = self.width as usize * self.height as usize * 2;
                if raw.len() != want {
                    return Err(format!(
                        "YUYV frame of {} bytes, {}x{} needs {want}",
                        raw.len(),
                        self.width,
                        self.height
                    ));
                }
                let mut out = vec![0u8; self.bgr_len()];
                yuyv_to_bgr_into(raw, &mut out, self.yuv);
                Ok(out)
            }
            CaptureFormat::Mjpeg => decode_mjpeg(raw, self.width, self.height),
        }
    }
}

/// Decodes one MJPEG frame to BGR8, inserting the standard Huffman tables when the frame
/// has none. A frame that does not end in EOI (cut short on the bus) is refused rather
/// than decoded into a half-grey image.
pub fn decode_mjpeg(raw: &[u8], width: u32, height: u32) -> Result<Vec<u8>, String> {
    // UVC payloads are often padded with zeros after EOI.
    let end = raw.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    let jpeg = &raw[..end];
    if !jpeg.ends_with(&[0xff, 0xd9]) {
        return Err(format!(
            "MJPEG frame of {} bytes has no EOI marker (cut short)",
            raw.len()
        ));
    }
    let jpeg = with_huffman_tables(jpeg).map_err(|e| format!("MJPEG frame {e}"))?;
    let options = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::BGR)
        .set_strict_mode(true)
        .set_max_width(width as usize)
        .set_max_height(height as usize);
    let mut dec = JpegDecoder::new_with_options(ZCursor::new(&jpeg[..]), options);
    dec.decode_headers()
        .map_err(|e| format!("MJPEG header: {e:?}"))?;
    let (w, h) = dec.dimensions().unwrap_or((0, 0));
    if (w, h) != (width as usize, height as usize) {
        return Err(format!(
            "MJPEG frame is {w}x{h}, the stream is {width}x{height}"
        ));
    }
    let out = dec.decode().map_err(|e| format!("MJPEG data: {e:?}"))?;
    if out.len() != width as usize * height as usize * 3 {
        return Err(format!(
            "MJPEG decoded to {} bytes, expected {}",
            out.len(),
            width as usize * height as usize * 3
        ));
    }
    Ok(out)
}

/// Encodes BGR8 as YUYV with `matrix` (for test streams and the simulated source).
pub fn bgr_to_yuyv(bgr: &[u8], matrix: YuvMatrix) -> Vec<u8> {
    let (off, ky, kr, kb) = match matrix {
        YuvMatrix::Bt601Full => (0.0, 1.0, 0.299, 0.114),
        YuvMatrix::Bt601 | YuvMatrix::Auto => (16.0, 219.0 / 255.0, 0.299, 0.114),
        YuvMatrix::Bt709 => (16.0, 219.0 / 255.0, 0.2126, 0.0722),
    };
    let kc = if off > 0.0 { 224.0 / 255.0 } else { 1.0 };
    let mut out = Vec::with_capacity(bgr.len() / 3 * 2);
    for p in bgr.chunks_exact(6) {
        let px = |i: usize| (p[i + 2] as f64, p[i + 1] as f64, p[i] as f64);
        let (r0, g0, b0) = px(0);
        let (r1, g1, b1) = px(3);
        let luma = |r: f64, g: f64, b: f64| kr * r + (1.0 - kr - kb) * g + kb * b;
        let (l0, l1) = (luma(r0, g0, b0), luma(r1, g1, b1));
        let (r, b, l) = ((r0 + r1) / 2.0, (b0 + b1) / 2.0, (l0 + l1) / 2.0);
        let u = 128.0 + kc * (b - l) / (2.0 * (1.0 - kb));
        let v = 128.0 + kc * (r - l) / (2.0 * (1.0 - kr));
        let q = |x: f64| x.round().clamp(0.0, 255.0) as u8;
        out.extend_from_slice(&[q(off + ky * l0), q(u), q(off + ky * l1), q(v)]);
    }
    out
}

/// Encodes BGR8 as a baseline JPEG (4:2:2 like most cards, quality `quality`); with
/// `strip_dht` the Huffman tables are left out as UVC cards do.
pub fn bgr_to_mjpeg(
    bgr: &[u8],
    width: u32,
    height: u32,
    quality: u8,
    strip_dht: bool,
) -> Result<Vec<u8>, String> {
    let (w, h) = (
        u16::try_from(width).map_err(|_| format!("width {width} too large for JPEG"))?,
        u16::try_from(height).map_err(|_| format!("height {height} too large for JPEG"))?,
    );
    let mut jpeg = Vec::new();
    let mut enc = jpeg_encoder::Encoder::new(&mut jpeg, quality);
    enc.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_2_2);
    enc.encode(bgr, w, h, jpeg_encoder::ColorType::Bgr)
        .map_err(|e| format!("JPEG encoding: {e}"))?;
    if strip_dht {
        crate::huffman::strip_huffman_tables(&jpeg)
    } else {
        Ok(jpeg)
    }
}
