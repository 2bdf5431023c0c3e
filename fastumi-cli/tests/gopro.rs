//! `fastumi gopro` and the rig hook of `fastumi record` against the Open GoPro simulator,
//! and `fastumi sim gopro` on a shifted port.

#![allow(clippy::unwrap_used)]

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use fastumi_gopro::sim::{GoProSimConfig, GoProSimulator};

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

fn sim(rt: &tokio::runtime::Runtime) -> GoProSimulator {
    rt.block_on(GoProSimulator::start(GoProSimConfig {
        port: 0,
        ..Default::default()
    }))
    .unwrap()
}

#[test]
fn gopro_set_applies_the_rig_settings_and_a_403_lists_what_is_supported() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let sim = sim(&rt);
    let addr = sim.addr().to_string();
    let (ok, out, err) = fastumi(&[
        "gopro",
        "--address",
        &addr,
        "set",
        "--resolution",
        "1080",
        "--fps",
        "60",
        "--lens",
        "linear",
        "--hypersmooth",
        "off",
        "--json",
    ]);
    assert!(ok, "{out}\n{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["state"]["busy"], false);
    let st = sim.stats();
    assert_eq!(st.settings.get(&3), Some(&5));
    assert_eq!(st.settings.get(&135), Some(&0));
    let (ok, _, err) = fastumi(&["gopro", "--address", &addr, "set", "--fps", "200"]);
    assert!(!ok);
    assert!(
        err.contains("frames per second (3) = 200") && err.contains("60 (#5)"),
        "{err}"
    );
    let (ok, out, err) = fastumi(&[
        "gopro",
        "--address",
        &addr,
        "webcam",
        "start",
        "--res",
        "12",
    ]);
    assert!(ok, "{out}\n{err}");
    let (ok, out, _) = fastumi(&["gopro", "--address", &addr, "webcam", "status", "--json"]);
    assert!(ok);
    let w: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(w["status"], 2);
}

#[test]
fn record_sets_the_camera_up_and_keeps_it_awake_from_the_rig_file() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let sim = sim(&rt);
    let dir = std::env::temp_dir().join(format!("fastumi-gopro-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let rig = dir.join("rig.toml");
    std::fs::write(
        &rig,
        format!(
            r#"[scenario]
cycle_s = 2.0
[camera]
backend = "sim"
[camera.settings]
width = 160
height = 120
[camera.settings.gopro]
address = "{}"
resolution = "1080"
fps = "60"
lens = "linear"
hypersmooth = "off"
keep_alive_s = 0.05
"#,
            sim.addr()
        ),
    )
    .unwrap();
    let out = dir.join("episodes");
    let (ok, stdout, stderr) = fastumi(&[
        "record",
        "--rig",
        rig.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--episodes",
        "1",
        "--duration",
        "0.5s",
        "--clock",
        "real",
    ]);
    assert!(ok, "{stdout}\n{stderr}");
    assert!(stderr.contains("GoPro at"), "{stderr}");
    let st = sim.stats();
    assert!(st.wired_usb);
    assert_eq!(st.settings.get(&2), Some(&9));
    assert_eq!(st.settings.get(&121), Some(&4));
    assert!(st.keep_alives >= 1, "{st:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sim_gopro_answers_status_on_a_shifted_port() {
    let offset = 20000 + (std::process::id() % 20000) as u16;
    let mut child = Command::new(env!("CARGO_BIN_EXE_fastumi"))
        .args([
            "sim",
            "gopro",
            "--port-offset",
            &offset.to_string(),
            "--seconds",
            "20",
            "--json",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut text = String::new();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let listening: serde_json::Value = loop {
        let mut line = String::new();
        if out.read_line(&mut line).unwrap_or(0) == 0 {
            let _ = child.kill();
            panic!("`fastumi sim gopro` printed no address: {text:?}");
        }
        text.push_str(&line);
        if let Ok(v) = serde_json::from_str(&text) {
            break v;
        }
    };
    let addr = listening["http"].as_str().unwrap().to_string();
    assert_eq!(addr, format!("127.0.0.1:{}", 8080 + offset));
    let (ok, out, err) = fastumi(&["gopro", "--address", &addr, "status", "--json"]);
    let _ = child.kill();
    let _ = child.wait();
    assert!(ok, "{out}\n{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["info"]["serial_number"], "C3461324698789");
}
