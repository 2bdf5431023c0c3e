//! A full disk, for real: a small tmpfs (mounted as root) holds the output folder. A first
//! session writes an episode; the disk is then filled up to a little space, and a second
//! session into the same folder must stop with an error naming the file it could not write
//! ("No space left on device"), leave the earlier episode intact and keep the spools of the
//! episodes it could not finish. Once there is space again, `fastumi recover` turns those
//! spools into episode files.
//!
//! Needs root (mount); elsewhere it says so and passes, except under CI, where it fails.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use fastumi_sdk::episode::EpisodeReader;

const RIG: &str = r#"
name = "disk-full"
[tracker]
backend = "sim"
[camera]
backend = "sim"
[camera.settings]
width = 320
height = 180
"#;

struct Mount(PathBuf);

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn mount_small_fs(size: &str) -> Option<Mount> {
    let dir = std::env::temp_dir().join(format!("fastumi-diskfull-{}", std::process::id()));
    std::fs::create_dir_all(&dir).ok()?;
    let ok = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
        .arg(&dir)
        .status()
        .is_ok_and(|s| s.success());
    if ok {
        Some(Mount(dir))
    } else {
        let _ = std::fs::remove_dir_all(&dir);
        None
    }
}

fn record(rig: &Path, out: &Path, episodes: &str) -> (bool, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_fastumi"))
        .args(["record", "--rig"])
        .arg(rig)
        .arg("--out")
        .arg(out)
        .args([
            "--episodes",
            episodes,
            "--fixed-steps",
            "40",
            "--clock",
            "sim",
        ])
        .output()
        .unwrap();
    (
        o.status.success(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ),
    )
}

fn free_bytes(path: &Path) -> u64 {
    let out = Command::new("df").args(["-Pk"]).arg(path).output().unwrap();
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .nth(1)
        .and_then(|l| l.split_whitespace().nth(3))
        .and_then(|kb| kb.parse::<u64>().ok())
        .unwrap()
        * 1024
}

#[test]
fn a_full_disk_stops_recording_naming_the_file_and_keeps_what_was_recorded() {
    let Some(mount) = mount_small_fs("24m") else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI runs as root: mounting a small tmpfs must work there"
        );
        eprintln!("SKIPPED: cannot mount a tmpfs here (not root?)");
        return;
    };
    let rig = mount.0.join("rig.toml");
    std::fs::write(&rig, RIG).unwrap();
    let out = mount.0.join("eps");

    let (ok, log) = record(&rig, &out, "1");
    assert!(ok, "the first session failed: {log}");
    let first = EpisodeReader::open(out.join("episode_0.hdf5")).unwrap();
    let first_bytes = std::fs::read(out.join("episode_0.hdf5")).unwrap();
    assert!(first.meta().complete);
    drop(first);

    // Leave about one spooled episode's worth of space (40 frames, about 1.7 MB).
    let filler = mount.0.join("filler");
    let leave = 2_000_000u64;
    let fill = free_bytes(&mount.0).saturating_sub(leave);
    std::fs::write(&filler, vec![0u8; fill as usize]).unwrap();

    let (ok, log) = record(&rig, &out, "4");
    assert!(!ok, "recording into a full disk succeeded: {log}");
    assert!(
        log.contains("No space left on device"),
        "the error does not say the disk is full: {log}"
    );
    let out_s = out.display().to_string();
    assert!(
        log.lines()
            .any(|l| l.contains("No space left on device") && l.contains(&out_s)),
        "the error names no file under {out_s}: {log}"
    );
    // The earlier episode is untouched.
    assert_eq!(
        std::fs::read(out.join("episode_0.hdf5")).unwrap(),
        first_bytes
    );
    // What the second session recorded is still spooled (frames and their metadata or
    // journal), and no episode file it produced is partial.
    let spooled: Vec<String> = std::fs::read_dir(out.join(".spool"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        spooled.iter().any(|n| n.ends_with(".frames")),
        "no spool kept: {spooled:?}"
    );
    for e in std::fs::read_dir(&out).unwrap().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.ends_with(".hdf5") {
            EpisodeReader::open(e.path())
                .and_then(|r| r.read_all())
                .unwrap_or_else(|err| panic!("{n} is partial: {err}"));
        }
    }

    // Space again: everything spooled becomes an episode file.
    std::fs::remove_file(&filler).unwrap();
    let rec = Command::new(env!("CARGO_BIN_EXE_fastumi"))
        .arg("recover")
        .arg(&out)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&rec.stdout).into_owned();
    assert!(rec.status.success(), "recover failed: {text}");
    let mut files = 0;
    for e in std::fs::read_dir(&out).unwrap().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.ends_with(".hdf5") {
            EpisodeReader::open(e.path())
                .and_then(|r| r.read_all())
                .unwrap_or_else(|err| panic!("{n} after recover: {err}"));
            files += 1;
        }
    }
    assert!(files >= 2, "recover wrote nothing: {text}");
    eprintln!("{log}\n{text}");
}
