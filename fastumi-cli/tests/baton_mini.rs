//! `fastumi record --rig` with a RoboBaton MINI: episodes recorded from the MINI simulator
//! (fast odometry at 200 Hz and the 20 Hz stream channel, each with a 60 Hz simulated
//! camera, so the collection loop's common rate is 20 Hz both times) pass `fastumi check`;
//! and `fastumi sim mini` serves a client on its shifted ports.

#![allow(clippy::unwrap_used)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use fastumi_baton_mini::sim::{MiniSimConfig, MiniSimulator};
use fastumi_baton_mini::{BatonMini, MiniConfig};
use fastumi_sdk::sim::ScenarioConfig;
use fastumi_sdk::{Confidence, MonotonicClock, PoseTracker};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fastumi-mini-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn fastumi(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_fastumi"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const CYCLE_S: f64 = 4.0;

fn rig(dir: &Path, sim: &MiniSimulator, source: &str) -> PathBuf {
    let a = sim.addrs();
    let text = format!(
        r#"name = "mini-test"
[scenario]
cycle_s = {CYCLE_S}
[tracker]
backend = "baton-mini"
[tracker.settings]
host = "127.0.0.1"
http_port = {}
odom_port = {}
source = "{source}"
stream_rate_hz = 20.0
[camera]
backend = "sim"
[camera.settings]
width = 320
height = 240
rate_hz = 60.0
"#,
        a.http.port(),
        a.odom.port()
    );
    let path = dir.join("rig.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn record_and_check(source: &str) {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let sim = rt
        .block_on(MiniSimulator::start(
            MiniSimConfig {
                scenario: ScenarioConfig {
                    cycle_s: CYCLE_S,
                    ..Default::default()
                },
                ..MiniSimConfig::any_ports()
            },
            MonotonicClock::new(),
        ))
        .unwrap();
    let dir = tmp(source);
    let rig = rig(&dir, &sim, source);
    let out = dir.join("episodes");
    let (ok, stdout, stderr) = fastumi(&[
        "record",
        "--rig",
        rig.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--episodes",
        "2",
        "--duration",
        "1.5s",
        "--json",
    ]);
    assert!(ok, "record failed\n{stdout}\n{stderr}");
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let episodes = report["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 2, "{report}");
    for e in episodes {
        // 1.5 s at the 20 Hz common rate of a 60 Hz camera and a 200 or 20 Hz tracker.
        let steps = e["steps"].as_u64().unwrap();
        assert!((28..=32).contains(&steps), "{steps} steps: {e}");
    }
    let (ok, stdout, stderr) = fastumi(&["check", out.to_str().unwrap(), "--json"]);
    assert!(ok, "check failed\n{stdout}\n{stderr}");
    let files: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let files = files.as_array().unwrap();
    assert_eq!(files.len(), 2);
    for f in files {
        assert_eq!(f["report"]["passed"], true, "{f}");
    }
    let st = sim.stats();
    assert!(
        st.requests
            .iter()
            .any(|r| r == "PUT /Algorithm/enable/4 {}")
    );
    if source == "fast_odom" {
        assert!(st.odom_frames_sent > 600, "{st:?}");
    } else {
        assert_eq!(st.odom_frames_sent, 0);
        assert!(st.stream_poses_sent > 60, "{st:?}");
    }
    drop(sim);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn record_from_the_mini_simulator_fast_odometry_passes_check() {
    record_and_check("fast_odom");
}

#[test]
fn record_from_the_mini_simulator_stream_channel_passes_check() {
    record_and_check("stream");
}

#[test]
fn sim_mini_serves_a_client_on_shifted_ports() {
    let offset = 20000 + (std::process::id() % 20000) as u16;
    let mut child = Command::new(env!("CARGO_BIN_EXE_fastumi"))
        .args([
            "sim",
            "mini",
            "--port-offset",
            &offset.to_string(),
            "--seconds",
            "20",
            "--running",
            "--json",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The addresses come as one (pretty-printed) JSON object.
    let mut text = String::new();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let listening: serde_json::Value = loop {
        let mut line = String::new();
        if out.read_line(&mut line).unwrap_or(0) == 0 {
            let _ = child.kill();
            panic!("`fastumi sim mini` printed no address: {text:?}");
        }
        text.push_str(&line);
        if let Ok(v) = serde_json::from_str(&text) {
            break v;
        }
    };
    assert_eq!(
        listening["http"],
        format!("127.0.0.1:{}", 8000 + offset),
        "{listening}"
    );
    assert_eq!(listening["odom"], format!("127.0.0.1:{}", 9994 + offset));
    let rt = tokio::runtime::Runtime::new().unwrap();
    let got = rt.block_on(async {
        let mut m = BatonMini::new(
            MiniConfig {
                port_offset: offset,
                ..Default::default()
            },
            MonotonicClock::new(),
        )
        .unwrap();
        m.start().await?;
        let s = m.next_sample().await?;
        m.stop().await?;
        Ok::<_, fastumi_sdk::Error>(s)
    });
    let _ = child.kill();
    let _ = child.wait();
    let s = got.unwrap();
    assert_eq!(s.value.confidence, Confidence::High);
}
