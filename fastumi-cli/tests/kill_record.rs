//! Nothing recorded is lost: a `fastumi record` child is killed (SIGKILL) at 20 points spread
//! over its run, then `fastumi recover` runs on its folder. At every point: each episode
//! whose recording had ended (the child said so) is a complete file; an episode cut off
//! mid-recording is a file marked truncated (up to its last complete step) or reported lost
//! with the reason; every file opens and validates; no complete spool is left behind.
//!
//! The kill points are conditions, not times: the child is killed once the bytes it has put
//! in its folder (spools, journal, episode files) pass a threshold drawn from a seeded
//! generator over the bytes an uninterrupted run puts there.

#![allow(clippy::unwrap_used)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use fastumi_sdk::episode::EpisodeReader;

const RIG: &str = r#"
name = "kill-test"
[tracker]
backend = "sim"
[camera]
backend = "sim"
[camera.settings]
width = 96
height = 54
"#;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fastumi-kill-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn bytes_under(dir: &Path) -> u64 {
    let mut total = 0;
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            match e.metadata() {
                Ok(m) if m.is_dir() => stack.push(e.path()),
                Ok(m) => total += m.len(),
                Err(_) => {}
            }
        }
    }
    total
}

fn spawn_record(rig: &Path, out: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_fastumi"))
        .args(["record", "--rig"])
        .arg(rig)
        .arg("--out")
        .arg(out)
        .args(["--episodes", "3", "--fixed-steps", "40", "--clock", "sim"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Polls until the child has put `threshold` bytes in `out` or has exited; returns the most
/// bytes seen and whether it was still running. A condition, bounded by a generous timeout.
fn wait_for_bytes(child: &mut Child, out: &Path, threshold: u64) -> (u64, bool) {
    let patience = std::time::Instant::now();
    let mut most = 0;
    loop {
        most = most.max(bytes_under(out));
        if most >= threshold {
            return (most, true);
        }
        if child.try_wait().unwrap().is_some() {
            return (most.max(bytes_under(out)), false);
        }
        assert!(
            patience.elapsed() < Duration::from_secs(300),
            "fastumi record made no progress for 300 s"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Indices of the episodes whose acquisition ended, from the child's progress lines.
fn ended_episodes(stderr: &str) -> Vec<u64> {
    stderr
        .lines()
        .filter_map(|l| {
            let rest = l.trim_start_matches('\r').trim().strip_prefix("episode ")?;
            let (i, tail) = rest.split_once(':')?;
            tail.contains(" steps, ").then(|| i.parse().ok()).flatten()
        })
        .collect()
}

/// A small deterministic generator (no dependency): splitmix64.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

#[test]
fn a_record_killed_at_twenty_points_loses_no_finished_episode() {
    let root = tmp("points");
    let rig = root.join("rig.toml");
    std::fs::write(&rig, RIG).unwrap();

    // An uninterrupted run: how many bytes pass through its folder, at most.
    let reference = root.join("reference");
    let mut child = spawn_record(&rig, &reference);
    let (most, _) = wait_for_bytes(&mut child, &reference, u64::MAX);
    let status = child.wait().unwrap();
    assert!(status.success(), "the uninterrupted record failed");
    assert!(most > 0);
    for i in 0..3 {
        let r = EpisodeReader::open(reference.join(format!("episode_{i}.hdf5"))).unwrap();
        assert!(r.meta().complete);
    }

    let mut rng = Rng(16);
    let (mut truncated, mut lost, mut complete) = (0, 0, 0);
    for point in 0..20 {
        let out = root.join(format!("kill-{point}"));
        let threshold = 1 + rng.next() % most;
        let mut child = spawn_record(&rig, &out);
        let (_, running) = wait_for_bytes(&mut child, &out, threshold);
        if running {
            child.kill().unwrap();
        }
        child.wait().unwrap();
        let mut stderr = String::new();
        child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut stderr)
            .unwrap();
        let ended = ended_episodes(&stderr);

        let rec = Command::new(env!("CARGO_BIN_EXE_fastumi"))
            .arg("recover")
            .arg(&out)
            .arg("--json")
            .output()
            .unwrap();
        let report: serde_json::Value = serde_json::from_slice(&rec.stdout).unwrap_or_else(|e| {
            panic!(
                "point {point}: recover printed no report ({e}): {}",
                String::from_utf8_lossy(&rec.stderr)
            )
        });
        let lost_here: Vec<u64> = report["lost"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| {
                let reason = l["reason"].as_str().unwrap();
                assert!(!reason.is_empty());
                l["index"].as_u64().unwrap()
            })
            .collect();
        for w in report["writes"].as_array().unwrap() {
            assert!(w["error"].is_null(), "point {point}: a write failed: {w}");
        }
        lost += lost_here.len();

        // Every file opens and validates; the finished episodes are complete.
        let mut indices = Vec::new();
        for e in std::fs::read_dir(&out).unwrap().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(i) = name
                .strip_prefix("episode_")
                .and_then(|s| s.strip_suffix(".hdf5"))
            else {
                continue;
            };
            let i: u64 = i.parse().unwrap();
            let r = EpisodeReader::open(e.path())
                .unwrap_or_else(|err| panic!("point {point}: {name} does not open: {err}"));
            r.read_all()
                .unwrap_or_else(|err| panic!("point {point}: {name} is not whole: {err}"));
            let m = r.meta();
            // An episode may have ended (spool complete) just before the kill and before
            // the child printed that it had: then its file is a normal one.
            if m.truncated.is_some() {
                assert!(
                    !ended.contains(&i),
                    "point {point}: finished episode {i} came back truncated"
                );
                assert!(
                    !m.complete,
                    "point {point}: truncated episode {i} says complete"
                );
                truncated += 1;
            } else {
                complete += 1;
            }
            indices.push(i);
        }
        for i in &ended {
            assert!(
                indices.contains(i),
                "point {point}: finished episode {i} has no file (ended: {ended:?}, files: {indices:?}, lost: {lost_here:?})"
            );
        }
        // Episodes are numbered without gaps, and only the last can be cut off or lost.
        let mut all: Vec<u64> = indices.iter().chain(&lost_here).copied().collect();
        all.sort_unstable();
        assert!(
            all.iter().enumerate().all(|(k, &i)| k as u64 == i),
            "point {point}: episodes {all:?}"
        );
        for &i in &lost_here {
            assert_eq!(
                Some(&i),
                all.last(),
                "point {point}: lost {i} is not the last"
            );
        }
        // Nothing complete is left spooled.
        let spool = out.join(".spool");
        if let Ok(rd) = std::fs::read_dir(&spool) {
            for e in rd.flatten() {
                let n = e.file_name().to_string_lossy().into_owned();
                assert!(
                    !n.ends_with(".json") || n.contains(".start."),
                    "point {point}: {n} left in the spool"
                );
            }
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    eprintln!(
        "20 kill points: {complete} finished episodes intact, {truncated} cut-off episodes recovered truncated, {lost} reported lost"
    );
    assert!(
        truncated > 0,
        "no kill point fell inside an episode's recording: the test did not test recovery"
    );
    let _ = std::fs::remove_dir_all(&root);
}
