//! `fastumi bench mini`: fast-odometry decode throughput against a plain parse and a
//! memcpy of the same bytes, sample latency from the simulator's send to the stamped
//! sample against bare TCP, and poses lost at 200 Hz, all measured in one run.

use std::time::{Duration, Instant};

use fastumi_core::pacing::{Latency, load_average};
use fastumi_core::{Clock, MonotonicClock, PoseTracker, Result};
use serde::Serialize;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use crate::client::BatonMini;
use crate::protocol::odom::{FRAME_LEN, FastOdom, OdomDecoder, plain_parse};
use crate::sim::{MiniFault, MiniSimConfig, MiniSimulator};

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchConfig {
    /// Frames in the decode buffer.
    pub decode_frames: usize,
    /// Timed repeats of each decode variant (the median is reported).
    pub decode_repeats: usize,
    /// Length of the streaming run (s).
    pub stream_s: f64,
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig {
            decode_frames: 200_000,
            decode_repeats: 7,
            stream_s: 10.0,
        }
    }
}

/// Decode throughput.
#[derive(Debug, Clone, Serialize)]
pub struct DecodeBench {
    /// Frames per pass.
    pub frames: usize,
    /// Bytes per pass.
    pub bytes: usize,
    /// Median time of the resynchronizing, checking decoder fed 4 KiB reads (s).
    pub decoder_median_s: f64,
    /// Its frames per second.
    pub decoder_frames_per_s: f64,
    /// Median time of the plain fixed-offset parse (s).
    pub plain_parse_median_s: f64,
    /// Median time of a memcpy of the bytes (s).
    pub memcpy_median_s: f64,
    /// Decoder time / plain-parse time.
    pub decoder_over_plain: f64,
    /// Decoder time / memcpy time.
    pub decoder_over_memcpy: f64,
}

/// Streaming from the simulator at 200 Hz.
#[derive(Debug, Clone, Serialize)]
pub struct StreamBench {
    /// Length of the run (s).
    pub seconds: f64,
    /// Send -> stamped sample, through the client (µs).
    pub latency: Latency,
    /// The same for a bare TCP reader of 65-byte frames on loopback (µs), the baseline.
    pub baseline_tcp: Latency,
    /// Client p99 / baseline p99.
    pub p99_over_baseline: f64,
    /// Frames the simulator sent.
    pub sent: u64,
    /// Frames the client decoded.
    pub decoded: u64,
    /// Frames dropped because the queue was full.
    pub queue_drops: u64,
    /// sent - decoded + queue drops: poses that never reached `next_sample`.
    pub lost: u64,
    /// Consecutive samples more than 1.5 periods apart in device time (sender jitter
    /// on this host, not loss).
    pub late_gaps: u64,
}

/// Everything `fastumi bench mini` prints.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Decode throughput.
    pub decode: DecodeBench,
    /// Streaming.
    pub stream: StreamBench,
    /// 1/5/15-minute load average while it ran.
    pub load_average: Option<[f64; 3]>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// Runs the decode comparison.
pub fn decode_bench(frames: usize, repeats: usize) -> DecodeBench {
    let mut wire = Vec::with_capacity(frames * FRAME_LEN);
    for i in 0..frames {
        let x = i as f32 * 1e-4;
        wire.extend(
            FastOdom {
                position: [x, -x, 0.5 * x],
                orientation_xyzw: [0.0, 0.0, (x * 0.1).sin(), (x * 0.1).cos()],
                linear_velocity: [0.1, 0.2, 0.3],
                angular_velocity: [0.01, 0.02, 0.03],
                t_s: i as f64 * 0.005,
            }
            .encode(),
        );
    }
    let repeats = repeats.max(1);
    let mut dec_t = Vec::new();
    let mut plain_t = Vec::new();
    let mut copy_t = Vec::new();
    let mut sink = 0.0f64;
    let mut copy = vec![0u8; wire.len()];
    for _ in 0..repeats {
        let t = Instant::now();
        let mut d = OdomDecoder::new();
        for chunk in wire.chunks(4096) {
            d.push(chunk);
            while let Some(f) = d.next_frame() {
                sink += f.t_s;
            }
        }
        dec_t.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        sink += plain_parse(std::hint::black_box(&wire));
        plain_t.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        copy.copy_from_slice(std::hint::black_box(&wire));
        std::hint::black_box(&copy);
        copy_t.push(t.elapsed().as_secs_f64());
    }
    std::hint::black_box(sink);
    let (d, p, c) = (median(dec_t), median(plain_t), median(copy_t));
    DecodeBench {
        frames,
        bytes: wire.len(),
        decoder_median_s: d,
        decoder_frames_per_s: frames as f64 / d.max(1e-12),
        plain_parse_median_s: p,
        memcpy_median_s: c,
        decoder_over_plain: d / p.max(1e-12),
        decoder_over_memcpy: d / c.max(1e-12),
    }
}

/// A bare TCP sender of 65-byte frames every 5 ms and a reader that stamps them: what
/// loopback and this host's scheduling cost without the client.
async fn baseline(clock: MonotonicClock, n: usize) -> Result<Latency> {
    let l = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .map_err(|e| fastumi_core::Error::io("binding", "127.0.0.1:0", e))?;
    let addr = l
        .local_addr()
        .map_err(|e| fastumi_core::Error::io("reading", "listener address", e))?;
    let c2 = clock.clone();
    let sender = tokio::spawn(async move {
        let Ok((mut s, _)) = l.accept().await else {
            return;
        };
        let _ = s.set_nodelay(true);
        let mut tick = tokio::time::interval(Duration::from_millis(5));
        for _ in 0..n {
            tick.tick().await;
            let mut f = [0u8; FRAME_LEN];
            f[..8].copy_from_slice(&c2.now().as_secs_f64().to_le_bytes());
            if s.write_all(&f).await.is_err() {
                return;
            }
        }
    });
    let mut s = tokio::net::TcpStream::connect(addr)
        .await
        .map_err(|e| fastumi_core::Error::io("connecting", addr.to_string(), e))?;
    let _ = s.set_nodelay(true);
    let mut us = Vec::with_capacity(n);
    let mut f = [0u8; FRAME_LEN];
    for _ in 0..n {
        if s.read_exact(&mut f).await.is_err() {
            break;
        }
        let now = clock.now().as_secs_f64();
        let mut t = [0u8; 8];
        t.copy_from_slice(&f[..8]);
        us.push((now - f64::from_le_bytes(t)) * 1e6);
    }
    sender.abort();
    Ok(Latency::of(us))
}

/// Streams from the simulator through the client.
pub async fn stream_bench(seconds: f64) -> Result<StreamBench> {
    let clock = MonotonicClock::new();
    let sim = MiniSimulator::start(
        MiniSimConfig {
            start_running: true,
            ..MiniSimConfig::any_ports()
        },
        clock.clone(),
    )
    .await?;
    let mut mini = BatonMini::new(sim.client_config(), clock.clone())?;
    mini.start().await?;
    let seconds = seconds.max(0.1);
    // The baseline runs at the same time in a task of its own, so both see the same load
    // on this host and neither waits on the other.
    let baseline_run = tokio::spawn(baseline(clock.clone(), (seconds * 200.0) as usize));
    let client_run = async {
        let end = clock.now() + Duration::from_secs_f64(seconds);
        let mut us = Vec::new();
        let mut last_dev: Option<f64> = None;
        let mut late_gaps = 0u64;
        while clock.now() < end {
            let s = mini.next_sample().await?;
            if let Some(d) = s.device_s {
                us.push((s.host.as_secs_f64() - d) * 1e6);
                if last_dev.is_some_and(|p| d - p > 1.5 * 0.005) {
                    late_gaps += 1;
                }
                last_dev = Some(d);
            }
        }
        Ok::<_, fastumi_core::Error>((us, late_gaps))
    };
    let (us, late_gaps) = client_run.await?;
    let baseline_tcp = baseline_run
        .await
        .map_err(|e| fastumi_core::Error::Cancelled {
            reason: format!("baseline task: {e}"),
        })??;
    // Stop the sender, let everything in flight arrive, then compare the counts.
    sim.inject(MiniFault::Stall(3600.0));
    while mini.next_sample().await.is_ok() {}
    let sent = sim.stats().odom_frames_sent;
    let st = mini.stats();
    let latency = Latency::of(us);
    mini.stop().await?;
    Ok(StreamBench {
        seconds,
        p99_over_baseline: latency.p99_us / baseline_tcp.p99_us.max(1e-9),
        latency,
        baseline_tcp,
        sent,
        decoded: st.odom_frames,
        queue_drops: st.queue_drops,
        lost: sent.saturating_sub(st.odom_frames) + st.queue_drops,
        late_gaps,
    })
}

/// Runs everything.
pub async fn run(config: &BenchConfig) -> Result<BenchReport> {
    let decode = decode_bench(config.decode_frames, config.decode_repeats);
    let stream = stream_bench(config.stream_s).await?;
    Ok(BenchReport {
        decode,
        stream,
        load_average: load_average(),
    })
}
