//! `cargo run -p fuzz -- TARGET|all|list [--seconds N] [--seed S] [--cases N]`: fuzzes one
//! target or every one for N seconds each, prints the cases run, saves each crashing input
//! under `tests/fuzz/crashes/<target>/` and exits non-zero when there is one.

use std::process::ExitCode;
use std::time::Duration;

use fuzz::targets::{TARGETS, by_name};
use fuzz::{fnv, fuzz, quiet_panics};

fn usage() -> ExitCode {
    eprintln!("usage: fuzz TARGET|all|list [--seconds N] [--seed S] [--cases N]");
    ExitCode::from(2)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(what) = args.first() else {
        return usage();
    };
    let mut seconds = 20.0f64;
    let mut seed = 1u64;
    let mut cases = u64::MAX;
    let mut it = args.iter().skip(1);
    while let Some(a) = it.next() {
        let v = it.next();
        let ok = match a.as_str() {
            "--seconds" => v.and_then(|v| v.parse().ok()).map(|s| seconds = s),
            "--seed" => v.and_then(|v| v.parse().ok()).map(|s| seed = s),
            "--cases" => v.and_then(|v| v.parse().ok()).map(|s| cases = s),
            _ => None,
        };
        if ok.is_none() || !(seconds.is_finite() && seconds > 0.0) {
            return usage();
        }
    }
    let chosen: Vec<_> = match what.as_str() {
        "list" => {
            for t in TARGETS {
                println!("{}", t.name);
            }
            return ExitCode::SUCCESS;
        }
        "all" => TARGETS.iter().collect(),
        name => match by_name(name) {
            Some(t) => vec![t],
            None => {
                eprintln!("no target {name:?}; `fuzz list` names them");
                return ExitCode::from(2);
            }
        },
    };
    quiet_panics();
    let crash_dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("crashes");
    let mut crashed = false;
    println!(
        "{:<14} {:>10} {:>9} {:>8}",
        "target", "cases", "cases/s", "crashes"
    );
    for t in chosen {
        let start = std::time::Instant::now();
        let out = fuzz(t, Duration::from_secs_f64(seconds), cases, seed);
        let s = start.elapsed().as_secs_f64();
        println!(
            "{:<14} {:>10} {:>9.0} {:>8}",
            t.name,
            out.cases,
            out.cases as f64 / s.max(1e-9),
            out.crashes.len()
        );
        for (data, msg) in &out.crashes {
            crashed = true;
            let dir = crash_dir.join(t.name);
            let _ = std::fs::create_dir_all(&dir);
            let path = dir.join(format!("{:016x}.bin", fnv(data)));
            let _ = std::fs::write(&path, data);
            println!(
                "  crash: {msg} ({} bytes) -> {}",
                data.len(),
                path.display()
            );
        }
    }
    if crashed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}
