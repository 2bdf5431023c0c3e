//! Frames on their way to a video: centre crop to the target's aspect ratio, bilinear
//! resize, channel order to RGB, RGB to 8-bit YUV 4:2:0.

use fastumi_sdk::episode::{ChannelOrder, convert_order, resize_bilinear};
use fastumi_sdk::{Error, Result};

/// Output size of the exported images.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageSize {
    /// Keep the episode's size.
    Native,
    /// Centre-crop to this aspect ratio, then resize (px).
    Fixed {
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
    },
}

impl ImageSize {
    /// Parses `native`, `WxH` or `S` (square).
    pub fn parse(s: &str) -> Result<Self> {
        let bad = || {
            Error::config(
                "--size",
                format!("{s:?}: use WIDTHxHEIGHT (e.g. 224x224 or 854x480), a side, or native"),
            )
        };
        if s == "native" {
            return Ok(ImageSize::Native);
        }
        let (w, h) = match s.split_once(['x', 'X']) {
            Some((w, h)) => (
                w.trim().parse().map_err(|_| bad())?,
                h.trim().parse().map_err(|_| bad())?,
            ),
            None => {
                let side: u32 = s.trim().parse().map_err(|_| bad())?;
                (side, side)
            }
        };
        if w == 0 || h == 0 || w > 8192 || h > 8192 {
            return Err(bad());
        }
        Ok(ImageSize::Fixed {
            width: w,
            height: h,
        })
    }

    /// The output size for frames of `width x height`.
    pub fn resolve(self, width: u32, height: u32) -> (u32, u32) {
        match self {
            ImageSize::Native => (width, height),
            ImageSize::Fixed { width, height } => (width, height),
        }
    }
}

/// Centre-crops an interleaved 3-channel frame to the aspect ratio of `out_w x out_h` and
/// resizes it (bilinear); a frame already of that size is returned as is.
pub fn crop_resize(
    frame: Vec<u8>,
    width: u32,
    height: u32,
    out_w: u32,
    out_h: u32,
) -> Result<Vec<u8>> {
    let (w, h) = (width as usize, height as usize);
    if w == 0 || h == 0 || out_w == 0 || out_h == 0 || frame.len() != w * h * 3 {
        return Err(Error::invalid_data(
            "frame to resize",
            format!(
                "{} bytes for {width}x{height}x3, output {out_w}x{out_h}",
                frame.len()
            ),
        ));
    }
    if (width, height) == (out_w, out_h) {
        return Ok(frame);
    }
    // The largest centred window of the output's aspect ratio (integer arithmetic, so a
    // 1920x1080 frame cropped for 854x480 keeps its full height).
    let (ow, oh) = (out_w as u64, out_h as u64);
    let (cw, ch) = if (w as u64) * oh >= (h as u64) * ow {
        (((h as u64) * ow / oh) as usize, h)
    } else {
        (w, ((w as u64) * oh / ow) as usize)
    };
    let (cw, ch) = (cw.clamp(1, w), ch.clamp(1, h));
    let (x0, y0) = ((w - cw) / 2, (h - ch) / 2);
    let cropped = if (cw, ch) == (w, h) {
        frame
    } else {
        let mut c = Vec::with_capacity(cw * ch * 3);
        for row in frame.chunks_exact(w * 3).skip(y0).take(ch) {
            c.extend_from_slice(row.get(x0 * 3..(x0 + cw) * 3).unwrap_or(&[]));
        }
        c
    };
    Ok(resize_bilinear(
        &cropped, cw as u32, ch as u32, out_w, out_h,
    ))
}

/// Reorders a frame's channels to RGB in place.
pub fn to_rgb(frame: &mut [u8], order: ChannelOrder) {
    convert_order(frame, order, ChannelOrder::Rgb);
}

/// An 8-bit YUV 4:2:0 picture (three planes, chroma at half size in both directions).
#[derive(Debug, Clone, PartialEq)]
pub struct Yuv420 {
    /// Luma, `width * height`.
    pub y: Vec<u8>,
    /// Blue-difference chroma, `width/2 * height/2`.
    pub u: Vec<u8>,
    /// Red-difference chroma.
    pub v: Vec<u8>,
}

/// RGB to YUV 4:2:0 with the BT.601 matrix in limited ("TV") range: what FFmpeg's scaler
/// assumes when it turns an untagged or BT.601-tagged yuv420p video back into RGB, so the
/// colours PyAV decodes are the ones exported. Width and height must be even; each chroma
/// sample averages its 2x2 block.
pub fn rgb_to_yuv420(rgb: &[u8], width: usize, height: usize) -> Result<Yuv420> {
    if width % 2 != 0 || height % 2 != 0 || rgb.len() != width * height * 3 {
        return Err(Error::invalid_data(
            "frame to encode",
            format!(
                "{} bytes for {width}x{height} RGB (both sides must be even)",
                rgb.len()
            ),
        ));
    }
    let mut y = vec![0u8; width * height];
    for (dst, px) in y.iter_mut().zip(rgb.chunks_exact(3)) {
        let (r, g, b) = (px[0] as i32, px[1] as i32, px[2] as i32);
        *dst = (((66 * r + 129 * g + 25 * b + 128) >> 8) + 16).clamp(0, 255) as u8;
    }
    let (cw, ch) = (width / 2, height / 2);
    let mut u = vec![0u8; cw * ch];
    let mut v = vec![0u8; cw * ch];
    for cy in 0..ch {
        for cx in 0..cw {
            let (mut r, mut g, mut b) = (0i32, 0i32, 0i32);
            for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                let i = ((2 * cy + dy) * width + 2 * cx + dx) * 3;
                if let Some(px) = rgb.get(i..i + 3) {
                    r += px[0] as i32;
                    g += px[1] as i32;
                    b += px[2] as i32;
                }
            }
            let (r, g, b) = ((r + 2) / 4, (g + 2) / 4, (b + 2) / 4);
            let i = cy * cw + cx;
            u[i] = (((-38 * r - 74 * g + 112 * b + 128) >> 8) + 128).clamp(0, 255) as u8;
            v[i] = (((112 * r - 94 * g - 18 * b + 128) >> 8) + 128).clamp(0, 255) as u8;
        }
    }
    Ok(Yuv420 { y, u, v })
}

/// Peak signal-to-noise ratio (dB) between two byte images of the same length; infinite
/// when they are equal.
pub fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let n = a.len().min(b.len()).max(1);
    let se: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| {
            let d = *x as f64 - *y as f64;
            d * d
        })
        .sum();
    let mse = se / n as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0 * 255.0 / mse).log10()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_bad_ones_are_refused() {
        assert_eq!(
            ImageSize::parse("224").unwrap(),
            ImageSize::Fixed {
                width: 224,
                height: 224
            }
        );
        assert_eq!(
            ImageSize::parse("854x480").unwrap(),
            ImageSize::Fixed {
                width: 854,
                height: 480
            }
        );
        assert_eq!(ImageSize::parse("native").unwrap(), ImageSize::Native);
        for bad in ["", "0x10", "axb", "10x", "-3"] {
            assert!(ImageSize::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn crop_keeps_the_centre_at_the_output_aspect() {
        // 8x4 frame whose columns are numbered: a square crop keeps columns 2..6.
        let (w, h) = (8u32, 4u32);
        let frame: Vec<u8> = (0..h)
            .flat_map(|_| (0..w).flat_map(|x| [x as u8 * 10; 3]))
            .collect();
        let out = crop_resize(frame, w, h, 4, 4).unwrap();
        let first_row: Vec<u8> = out.chunks_exact(3).take(4).map(|p| p[0]).collect();
        assert_eq!(first_row, vec![20, 30, 40, 50]);
        assert!(crop_resize(vec![0; 5], 2, 2, 2, 2).is_err());
    }

    #[test]
    fn grey_maps_to_neutral_chroma_and_limited_luma() {
        let white = vec![255u8; 4 * 2 * 3];
        let yuv = rgb_to_yuv420(&white, 4, 2).unwrap();
        assert!(yuv.y.iter().all(|&v| v == 235), "{:?}", yuv.y);
        assert!(yuv.u.iter().chain(&yuv.v).all(|&v| v == 128));
        let black = rgb_to_yuv420(&[0u8; 4 * 2 * 3], 4, 2).unwrap();
        assert!(black.y.iter().all(|&v| v == 16));
        assert!(rgb_to_yuv420(&white, 3, 2).is_err());
    }
}
