//! Everything above the ioctl layer, without a device: conversion, Huffman tables,
//! recorded streams, and the camera pipeline on scripted sources.

use std::collections::VecDeque;
use std::time::Duration;

use fastumi_core::{Camera, ErrorKind, SimClock, Timestamp};

use super::*;
use crate::convert::{Converter, bgr_to_mjpeg, bgr_to_yuyv, decode_mjpeg, yuyv_to_bgr_into};
use crate::huffman::{layout, standard_dht_segment, strip_huffman_tables, with_huffman_tables};

/// A smooth test picture with edges: gradients, a checkerboard and a bright disc.
fn test_bgr(w: u32, h: u32, phase: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let check = ((x + phase) / 16 + y / 16) % 2 == 0;
            let (dx, dy) = (x as f64 - w as f64 / 2.0, y as f64 - h as f64 / 2.0);
            let disc = dx * dx + dy * dy < (h as f64 / 5.0).powi(2);
            let b = if disc { 240 } else { (x * 255 / w) as u8 };
            let g = if check { 180 } else { 60 };
            let r = if disc { 30 } else { (y * 255 / h) as u8 };
            out.extend_from_slice(&[b, g, r]);
        }
    }
    out
}

fn mean_abs_diff(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 - y as f64).abs())
        .sum::<f64>()
        / a.len() as f64
}

#[test]
fn yuyv_round_trips_through_each_matrix() {
    let (w, h) = (64, 32);
    let bgr = test_bgr(w, h, 0);
    for m in [YuvMatrix::Bt601Full, YuvMatrix::Bt601, YuvMatrix::Bt709] {
        let yuyv = bgr_to_yuyv(&bgr, m);
        assert_eq!(yuyv.len(), (w * h * 2) as usize);
        let mut back = vec![0u8; bgr.len()];
        yuyv_to_bgr_into(&yuyv, &mut back, m);
        // Chroma is shared by pixel pairs, so edges lose a little colour.
        let d = mean_abs_diff(&bgr, &back);
        assert!(d < 4.0, "{m:?}: mean error {d}");
    }
    // The wrong matrix is visibly wrong: the check above can fail.
    let yuyv = bgr_to_yuyv(&bgr, YuvMatrix::Bt601Full);
    let mut back = vec![0u8; bgr.len()];
    yuyv_to_bgr_into(&yuyv, &mut back, YuvMatrix::Bt709);
    assert!(mean_abs_diff(&bgr, &back) > 6.0);
}

#[test]
fn yuyv_conversion_matches_the_matrix_formula_for_every_chroma_pair() {
    // Every (U, V) pair with luma from black to white, the extremes included, against the
    // inverse matrices in floating point: the tables and the clamp table agree to within the
    // fixed point's rounding.
    let inverse = |m: YuvMatrix, y: f64, u: f64, v: f64| -> [f64; 3] {
        let (off, ky, rv, gu, gv, bu, c) = match m {
            YuvMatrix::Bt601Full => (0.0, 1.0, 1.402, 0.344_136, 0.714_136, 1.772, 1.0),
            YuvMatrix::Bt709 => (
                16.0,
                255.0 / 219.0,
                1.5748,
                0.1873,
                0.4681,
                1.8556,
                255.0 / 224.0,
            ),
            _ => (
                16.0,
                255.0 / 219.0,
                1.402,
                0.344_136,
                0.714_136,
                1.772,
                255.0 / 224.0,
            ),
        };
        let (y, u, v) = ((y - off) * ky, (u - 128.0) * c, (v - 128.0) * c);
        [y + bu * u, y - gu * u - gv * v, y + rv * v]
    };
    for m in [YuvMatrix::Bt601Full, YuvMatrix::Bt601, YuvMatrix::Bt709] {
        let mut yuyv = Vec::with_capacity(256 * 256 * 4);
        let lumas = [0u8, 16, 17, 100, 235, 255];
        for u in 0..=255u8 {
            for v in 0..=255u8 {
                let y = lumas[(u as usize + v as usize) % lumas.len()];
                yuyv.extend_from_slice(&[y, u, 255 - y, v]);
            }
        }
        let mut bgr = vec![0u8; yuyv.len() / 2 * 3];
        yuyv_to_bgr_into(&yuyv, &mut bgr, m);
        let mut worst = 0.0f64;
        for (q, o) in yuyv.chunks_exact(4).zip(bgr.chunks_exact(6)) {
            for (k, y) in [q[0], q[2]].into_iter().enumerate() {
                let want = inverse(m, y as f64, q[1] as f64, q[3] as f64);
                // BGR order on both sides.
                for (ch, w) in want.into_iter().enumerate() {
                    let got = o[3 * k + ch] as f64;
                    worst = worst.max((got - w.clamp(0.0, 255.0)).abs());
                }
            }
        }
        assert!(worst <= 1.0, "{m:?}: off by {worst} from the formula");
    }
}

#[test]
fn yuyv_of_the_wrong_size_is_refused() {
    let c = Converter::new(CaptureFormat::Yuyv, 64, 32, YuvMatrix::Bt601);
    let e = c.to_bgr(&vec![0u8; 64 * 32 * 2 - 10]).unwrap_err();
    assert!(e.contains("4086 bytes") && e.contains("needs 4096"), "{e}");
}

/// The (class/id, counts, symbols) of every table in a JPEG's DHT segments.
fn dht_tables(jpeg: &[u8]) -> Vec<(u8, Vec<u8>, Vec<u8>)> {
    let mut out = Vec::new();
    let mut i = 2;
    while i + 4 <= jpeg.len() && jpeg[i + 1] != 0xda {
        let len = u16::from_be_bytes([jpeg[i + 2], jpeg[i + 3]]) as usize;
        if jpeg[i + 1] == 0xc4 {
            let mut j = i + 4;
            while j < i + 2 + len {
                let counts = jpeg[j + 1..j + 17].to_vec();
                let n: usize = counts.iter().map(|&c| c as usize).sum();
                out.push((jpeg[j], counts, jpeg[j + 17..j + 17 + n].to_vec()));
                j += 17 + n;
            }
        }
        i += 2 + len;
    }
    out.sort();
    out
}

#[test]
fn the_standard_tables_are_those_an_encoder_writes() {
    let (w, h) = (64, 48);
    let jpeg = bgr_to_mjpeg(&test_bgr(w, h, 0), w, h, 85, false).unwrap();
    let theirs = dht_tables(&jpeg);
    assert_eq!(theirs.len(), 4, "the encoder writes four tables");
    let mut seg = vec![0xff, 0xd8];
    seg.extend_from_slice(&standard_dht_segment());
    seg.extend_from_slice(&[0xff, 0xda]);
    assert_eq!(dht_tables(&seg), theirs);
}

#[test]
fn mjpeg_without_huffman_tables_decodes_once_they_are_put_back() {
    let (w, h) = (96, 64);
    let bgr = test_bgr(w, h, 3);
    let full = bgr_to_mjpeg(&bgr, w, h, 90, false).unwrap();
    let stripped = strip_huffman_tables(&full).unwrap();
    assert!(layout(&full).unwrap().has_dht);
    assert!(!layout(&stripped).unwrap().has_dht);
    // The pitfall: a pure-Rust decoder refuses such a frame as it is.
    let mut raw = zune_jpeg::JpegDecoder::new(zune_jpeg::zune_core::bytestream::ZCursor::new(
        &stripped[..],
    ));
    assert!(
        raw.decode().is_err(),
        "zune-jpeg decoded a frame without DHT"
    );
    let fixed = with_huffman_tables(&stripped).unwrap();
    assert!(layout(&fixed).unwrap().has_dht);
    let a = decode_mjpeg(&full, w, h).unwrap();
    let b = decode_mjpeg(&stripped, w, h).unwrap();
    assert_eq!(a, b, "same pixels with the spliced standard tables");
    assert!(mean_abs_diff(&a, &bgr) < 6.0);
    // Zero padding after EOI, as UVC payloads carry, is fine.
    let mut padded = stripped.clone();
    padded.extend_from_slice(&[0u8; 100]);
    assert_eq!(decode_mjpeg(&padded, w, h).unwrap(), a);
}

#[test]
fn corrupt_mjpeg_frames_are_errors_naming_the_problem() {
    let (w, h) = (64, 48);
    let jpeg = bgr_to_mjpeg(&test_bgr(w, h, 0), w, h, 85, true).unwrap();
    let cut = &jpeg[..jpeg.len() / 2];
    assert!(decode_mjpeg(cut, w, h).unwrap_err().contains("no EOI"));
    let e = decode_mjpeg(b"not a jpeg at all\xff\xd9", w, h).unwrap_err();
    assert!(e.contains("SOI"), "{e}");
    let e = decode_mjpeg(&jpeg, w * 2, h).unwrap_err();
    assert!(e.contains("64x48"), "{e}");
    // A segment length running past the end.
    let mut bad = jpeg.clone();
    bad[4] = 0xff;
    bad[5] = 0xff;
    assert!(decode_mjpeg(&bad, w, h).is_err());
    // Random bytes after a valid header never panic.
    let l = layout(&jpeg).unwrap();
    let mut rng = 12345u64;
    for _ in 0..50 {
        let mut f = jpeg.clone();
        for _ in 0..20 {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let i = l.sos_at + (rng >> 33) as usize % (f.len() - l.sos_at - 2);
            f[i] = (rng >> 13) as u8;
        }
        let _ = decode_mjpeg(&f, w, h);
    }
}

fn frame(seq: u32, ts_ms: u64, age_ms: u64, data: Vec<u8>) -> Dequeued {
    Dequeued {
        data,
        flags: sys::BUF_FLAG_TIMESTAMP_MONOTONIC,
        sequence: seq,
        timestamp: Duration::from_millis(ts_ms),
        dequeued_at: Duration::from_millis(ts_ms + age_ms),
    }
}

#[test]
fn streams_round_trip_and_damaged_files_are_named_errors() {
    let dir = tempdir();
    let path = dir.join("s.bin");
    let header = StreamHeader {
        format: CaptureFormat::Yuyv,
        width: 4,
        height: 2,
        fps: 60.0,
        yuv: YuvMatrix::Bt601Full,
    };
    let mut w = StreamWriter::create(&path, header).unwrap();
    let f0 = frame(7, 1000, 3, vec![1; 16]);
    w.push(&Record::Frame(f0.clone())).unwrap();
    w.push(&Record::Stall).unwrap();
    w.push(&Record::Disconnect).unwrap();
    w.finish().unwrap();
    let mut r = StreamReader::open(&path).unwrap();
    assert_eq!(r.header(), header);
    assert_eq!(r.next_record().unwrap(), Some(Record::Frame(f0)));
    assert_eq!(r.next_record().unwrap(), Some(Record::Stall));
    assert_eq!(r.next_record().unwrap(), Some(Record::Disconnect));
    assert_eq!(r.next_record().unwrap(), None);

    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.bin");
    std::fs::write(&cut, &bytes[..bytes.len() - 8]).unwrap();
    let mut r = StreamReader::open(&cut).unwrap();
    let e = r.next_record().unwrap_err();
    assert!(e.to_string().contains("record at byte 40"), "{e}");
    assert_eq!(fastumi_core::Error::from(e).kind(), ErrorKind::InvalidData);
    let bad = dir.join("bad.bin");
    std::fs::write(
        &bad,
        b"FUMIV4L3 and so on, long enough for a header........",
    )
    .unwrap();
    assert!(
        StreamReader::open(&bad)
            .unwrap_err()
            .to_string()
            .contains("bad magic")
    );
    std::fs::write(&bad, &bytes[..20]).unwrap();
    assert!(
        StreamReader::open(&bad)
            .unwrap_err()
            .to_string()
            .contains("header")
    );
}

fn tempdir() -> std::path::PathBuf {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let d = std::env::temp_dir().join(format!(
        "fastumi-v4l2-test-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

enum Item {
    Frame(Dequeued),
    Stall,
    Disconnect,
}

/// A source that plays a script: frames, then a stall or a disconnect.
struct Scripted {
    info: SourceInfo,
    items: VecDeque<Item>,
}

impl Scripted {
    fn new(w: u32, h: u32, format: CaptureFormat, items: Vec<Item>) -> Box<Self> {
        Box::new(Scripted {
            info: SourceInfo {
                card: "scripted".into(),
                driver: "test".into(),
                bus: "test:0".into(),
                path: "scripted".into(),
                format,
                width: w,
                height: h,
                fps: 60.0,
                yuv: YuvMatrix::Bt601Full,
            },
            items: items.into(),
        })
    }
}

impl FrameSource for Scripted {
    fn info(&self) -> &SourceInfo {
        &self.info
    }
    fn start(&mut self) -> Result<(), V4l2Error> {
        Ok(())
    }
    fn next(&mut self, wait: Duration) -> Result<Option<Dequeued>, V4l2Error> {
        match self.items.pop_front() {
            Some(Item::Frame(f)) => Ok(Some(f)),
            Some(Item::Disconnect) => Err(V4l2Error::Disconnected {
                device: "scripted".into(),
                reason: "unplugged".into(),
            }),
            Some(Item::Stall) | None => {
                self.items.push_front(Item::Stall);
                std::thread::sleep(wait);
                Ok(None)
            }
        }
    }
    fn stop(&mut self) -> Result<(), V4l2Error> {
        Ok(())
    }
}

/// Scripted sources hand frames over at once: queues long enough that none is dropped.
fn fast_config() -> V4l2Config {
    V4l2Config {
        timeout_s: 0.2,
        convert_queue: 16,
        ..Default::default()
    }
}

/// A clock standing still at 10 s, so stamps are exact.
fn clock_at_10s() -> SimClock {
    let c = SimClock::manual();
    c.advance(Duration::from_secs(10));
    c
}

fn yuyv_frame(w: u32, h: u32, phase: u32) -> Vec<u8> {
    bgr_to_yuyv(&test_bgr(w, h, phase), YuvMatrix::Bt601Full)
}

#[tokio::test]
async fn frames_are_stamped_with_kernel_time_on_the_rig_clock_minus_the_latency() {
    let (w, h) = (32, 16);
    let mut untimed = frame(2, 1040, 0, yuyv_frame(w, h, 2));
    untimed.flags = sys::BUF_FLAG_TIMESTAMP_COPY;
    let src = Scripted::new(
        w,
        h,
        CaptureFormat::Yuyv,
        vec![
            Item::Frame(frame(0, 1000, 4, yuyv_frame(w, h, 0))),
            Item::Frame(frame(1, 1017, 25, yuyv_frame(w, h, 1))),
            Item::Frame(untimed),
        ],
    );
    let mut cam = V4l2Camera::with_source(src, fast_config(), 0.125, clock_at_10s()).unwrap();
    let e = cam.next_frame().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NotEnabled);
    cam.start().await.unwrap();
    let a = cam.next_frame().await.unwrap();
    let b = cam.next_frame().await.unwrap();
    let c = cam.next_frame().await.unwrap();
    // Dequeued 4 ms and 25 ms after the driver stamped them: that much before "now".
    assert_eq!(a.host, Timestamp::from_nanos(9_996_000_000));
    assert_eq!(b.host, Timestamp::from_nanos(9_975_000_000));
    assert!((a.device_s.unwrap() - (9.996 - 0.125)).abs() < 1e-9);
    // A timestamp that is not on CLOCK_MONOTONIC is not trusted: stamped at receipt.
    assert_eq!(c.host, Timestamp::from_nanos(10_000_000_000));
    assert_eq!(cam.stats().untimed, 1);
    assert_eq!(a.value.format, fastumi_core::PixelFormat::Bgr8);
    a.value.validate().unwrap();
    assert!(mean_abs_diff(&a.value.data, &test_bgr(w, h, 0)) < 4.0);
    cam.stop().await.unwrap();
    assert_eq!(
        cam.next_frame().await.unwrap_err().kind(),
        ErrorKind::NotEnabled
    );
}

#[tokio::test]
async fn sequence_gaps_and_corrupt_frames_are_counted_and_skipped() {
    let (w, h) = (32, 16);
    let mut flagged = frame(6, 1100, 1, yuyv_frame(w, h, 0));
    flagged.flags |= sys::BUF_FLAG_ERROR;
    let src = Scripted::new(
        w,
        h,
        CaptureFormat::Yuyv,
        vec![
            Item::Frame(frame(u32::MAX - 1, 1000, 1, yuyv_frame(w, h, 0))),
            Item::Frame(frame(u32::MAX, 1017, 1, yuyv_frame(w, h, 0))),
            // The counter wraps, and frames 1 and 2 never arrive.
            Item::Frame(frame(3, 1067, 1, yuyv_frame(w, h, 0))),
            // A short frame (cut off on the bus) and one the driver flags.
            Item::Frame(frame(4, 1084, 1, vec![0; 100])),
            Item::Frame(frame(5, 1090, 1, yuyv_frame(w, h, 0))),
            Item::Frame(flagged),
            Item::Frame(frame(7, 1117, 1, yuyv_frame(w, h, 0))),
        ],
    );
    let mut cam = V4l2Camera::with_source(src, fast_config(), 0.0, clock_at_10s()).unwrap();
    cam.start().await.unwrap();
    let mut seqs = Vec::new();
    for _ in 0..5 {
        seqs.push(cam.next_frame().await.unwrap().value.sequence);
    }
    let base = (u32::MAX - 1) as u64;
    assert_eq!(seqs, vec![base, base + 1, base + 5, base + 7, base + 9]);
    let s = cam.stats();
    assert_eq!(s.driver_drops, 3, "{s:?}");
    assert_eq!(s.corrupt, 2, "{s:?}");
    assert_eq!(s.captured, 7);
    assert_eq!(s.delivered, 5);
}

#[tokio::test]
async fn a_stalled_stream_is_a_timeout_and_an_unplugged_card_a_connection_error() {
    let (w, h) = (32, 16);
    let src = Scripted::new(
        w,
        h,
        CaptureFormat::Yuyv,
        vec![
            Item::Frame(frame(0, 1000, 1, yuyv_frame(w, h, 0))),
            Item::Stall,
        ],
    );
    let mut cam = V4l2Camera::with_source(src, fast_config(), 0.0, clock_at_10s()).unwrap();
    cam.start().await.unwrap();
    cam.next_frame().await.unwrap();
    let e = cam.next_frame().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
    assert!(e.to_string().contains("stalled"), "{e}");
    cam.stop().await.unwrap();

    let src = Scripted::new(
        w,
        h,
        CaptureFormat::Yuyv,
        vec![
            Item::Frame(frame(0, 1000, 1, yuyv_frame(w, h, 0))),
            Item::Disconnect,
        ],
    );
    let mut cam = V4l2Camera::with_source(src, fast_config(), 0.0, clock_at_10s()).unwrap();
    cam.start().await.unwrap();
    cam.next_frame().await.unwrap();
    let e = cam.next_frame().await.unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Connection, "{e}");
    assert!(e.to_string().contains("unplugged"), "{e}");
}

#[tokio::test]
async fn slow_conversion_drops_frames_at_capture_and_keeps_the_rest_in_order() {
    let (w, h) = (32, 16);
    let n = 60u32;
    let items: Vec<Item> = (0..n)
        .map(|i| Item::Frame(frame(i, 1000 + i as u64 * 16, 1, yuyv_frame(w, h, i))))
        .collect();
    let src = Scripted::new(w, h, CaptureFormat::Yuyv, items);
    let config = V4l2Config {
        convert_threads: 3,
        convert_queue: 1,
        ..fast_config()
    };
    let mut cam = V4l2Camera::with_source(src, config, 0.0, clock_at_10s()).unwrap();
    cam.start().await.unwrap();
    // Nobody reads until the source has handed everything over: the capture thread must
    // not have waited for conversion.
    fastumi_core::testing::eventually("all frames captured", Duration::from_secs(10), || async {
        (cam.stats().captured == n as u64).then_some(())
    })
    .await
    .unwrap();
    let mut seqs = Vec::new();
    while let Ok(f) = cam.next_frame().await {
        seqs.push(f.value.sequence);
    }
    let s = cam.stats();
    assert!(s.conversion_overruns > 0, "{s:?}");
    assert_eq!(seqs.len() as u64 + s.conversion_overruns, n as u64, "{s:?}");
    assert!(
        seqs.windows(2).all(|p| p[0] < p[1]),
        "out of order: {seqs:?}"
    );
}

#[tokio::test]
async fn a_recorded_mjpeg_stream_without_huffman_tables_replays_through_the_camera() {
    let (w, h) = (96, 64);
    let dir = tempdir();
    let path = dir.join("mjpeg.bin");
    let header = StreamHeader {
        format: CaptureFormat::Mjpeg,
        width: w,
        height: h,
        fps: 60.0,
        yuv: YuvMatrix::Bt601,
    };
    let mut wr = StreamWriter::create(&path, header).unwrap();
    for i in 0..6u32 {
        let jpeg = bgr_to_mjpeg(&test_bgr(w, h, i * 4), w, h, 90, true).unwrap();
        let data = if i == 3 {
            jpeg[..jpeg.len() / 3].to_vec()
        } else {
            jpeg
        };
        wr.push(&Record::Frame(frame(i, 5000 + i as u64 * 17, 2, data)))
            .unwrap();
    }
    wr.push(&Record::Disconnect).unwrap();
    wr.finish().unwrap();

    let config = V4l2Config {
        replay: Some(path),
        replay_realtime: false,
        ..fast_config()
    };
    let mut cam = V4l2Camera::open(config, 0.0, fastumi_core::MonotonicClock::new()).unwrap();
    assert_eq!(cam.nominal_rate_hz().unwrap(), 60.0);
    assert!(cam.info().unwrap().model.contains("MJPG 96x64"));
    cam.start().await.unwrap();
    let mut got = Vec::new();
    let err = loop {
        match cam.next_frame().await {
            Ok(f) => got.push(f),
            Err(e) => break e,
        }
    };
    assert_eq!(err.kind(), ErrorKind::Connection);
    let seqs: Vec<u64> = got.iter().map(|f| f.value.sequence).collect();
    assert_eq!(seqs, vec![0, 1, 2, 4, 5], "the cut frame 3 is skipped");
    assert_eq!(cam.stats().corrupt, 1);
    for f in &got {
        let want = test_bgr(w, h, f.value.sequence as u32 * 4);
        assert!(mean_abs_diff(&f.value.data, &want) < 6.0);
    }
}

#[test]
fn settings_are_checked() {
    let ok = V4l2Config::default();
    ok.validate().unwrap();
    let bad = V4l2Config {
        device: Some("/dev/video0".into()),
        card: Some("Cam Link".into()),
        ..Default::default()
    };
    assert!(bad.validate().unwrap_err().to_string().contains("one of"));
    let bad = V4l2Config {
        width: 1921,
        ..Default::default()
    };
    assert!(bad.validate().is_err());
    let t: Result<V4l2Config, _> = toml::from_str("widht = 1920");
    assert!(t.unwrap_err().to_string().contains("widht"));
}

/// The example rig's camera section and each commented alternative parse.
#[test]
fn the_example_rig_file_and_its_alternatives_parse() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/rigs/gopro-v4l2-camera.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let rig: toml::Table = toml::from_str(&text).unwrap();
    let settings = rig["camera"]["settings"].clone();
    let cfg: V4l2Config = settings.try_into().unwrap();
    cfg.validate().unwrap();
    assert_eq!(cfg.format, CaptureFormat::Yuyv);
    assert_eq!(rig["timing"]["camera_latency_s"].as_float(), Some(0.125));
    let mut alternatives = 0;
    let mut block: Option<Vec<String>> = None;
    for line in text.lines() {
        if line.starts_with("# --- alternative") && line.ends_with("(begin) ---") {
            block = Some(Vec::new());
        } else if line.starts_with("# --- alternative") && line.ends_with("(end) ---") {
            let body = block.take().unwrap().join("\n");
            let t: toml::Table = toml::from_str(&body).unwrap_or_else(|e| panic!("{body}\n{e}"));
            let cfg: V4l2Config = t["camera"]["settings"].clone().try_into().unwrap();
            cfg.validate().unwrap();
            alternatives += 1;
        } else if let Some(b) = block.as_mut() {
            b.push(line.strip_prefix("# ").unwrap_or(line).to_string());
        }
    }
    assert_eq!(alternatives, 2);
}
