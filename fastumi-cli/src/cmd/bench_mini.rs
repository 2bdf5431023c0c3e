//! `fastumi bench mini`: the RoboBaton MINI client against its simulator on loopback.

use std::process::ExitCode;

use fastumi_baton_mini::bench::{BenchConfig, run as bench};

use crate::output::{CmdResult, print_json, print_table};

/// Arguments of `fastumi bench mini`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Frames in the decode buffer.
    #[arg(long, default_value_t = 200_000)]
    frames: usize,
    /// Timed passes of each decode variant (medians are reported).
    #[arg(long, default_value_t = 7)]
    repeats: usize,
    /// Length of the 200 Hz streaming run (s).
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
}

/// Runs the benchmark and prints the figures.
pub fn run(a: Args) -> CmdResult {
    if a.frames == 0 || a.repeats == 0 || !(a.seconds.is_finite() && a.seconds > 0.0) {
        return Err("--frames, --repeats and --seconds must be positive".into());
    }
    let config = BenchConfig {
        decode_frames: a.frames,
        decode_repeats: a.repeats,
        stream_s: a.seconds,
    };
    let rt = tokio::runtime::Runtime::new()?;
    let r = rt.block_on(bench(&config))?;
    if a.json {
        print_json(&r)?;
        return Ok(ExitCode::SUCCESS);
    }
    let d = &r.decode;
    print_table(
        &["decode (65-byte frames)", "median ms", "frames/s", "MB/s"],
        &[
            ("resync + checksum decoder, 4 KiB reads", d.decoder_median_s),
            (
                "plain fixed-offset parse (baseline)",
                d.plain_parse_median_s,
            ),
            ("memcpy (baseline)", d.memcpy_median_s),
        ]
        .iter()
        .map(|(name, t)| {
            vec![
                name.to_string(),
                format!("{:.3}", t * 1e3),
                format!("{:.3e}", d.frames as f64 / t.max(1e-12)),
                format!("{:.0}", d.bytes as f64 / t.max(1e-12) / 1e6),
            ]
        })
        .collect::<Vec<_>>(),
    );
    println!(
        "{} frames; decoder = {:.2} x plain parse, {:.1} x memcpy",
        d.frames, d.decoder_over_plain, d.decoder_over_memcpy
    );
    let s = &r.stream;
    print_table(
        &[
            "send -> stamped sample",
            "n",
            "median us",
            "p99 us",
            "max us",
        ],
        &[
            ("MINI client (fast odometry)", &s.latency),
            ("bare TCP reader (baseline)", &s.baseline_tcp),
        ]
        .iter()
        .map(|(name, l)| {
            vec![
                name.to_string(),
                l.n.to_string(),
                format!("{:.0}", l.median_us),
                format!("{:.0}", l.p99_us),
                format!("{:.0}", l.max_us),
            ]
        })
        .collect::<Vec<_>>(),
    );
    println!(
        "client p99 = {:.2} x baseline p99; target p99 <= 2000 us: {}",
        s.p99_over_baseline,
        if s.latency.p99_us <= 2000.0 {
            "met"
        } else {
            "NOT met"
        }
    );
    println!(
        "200 Hz for {:.0} s: sent {}, decoded {}, queue drops {}, lost {}; {} late gaps (> 1.5 periods in device time)",
        s.seconds, s.sent, s.decoded, s.queue_drops, s.lost, s.late_gaps
    );
    if let Some(l) = r.load_average {
        println!("load average {:.2} {:.2} {:.2}", l[0], l[1], l[2]);
    }
    Ok(ExitCode::SUCCESS)
}
