//! A simulated GoPro speaking the Open GoPro HTTP API on loopback (`fastumi sim gopro`):
//! wired control, keep-alive, state, info, settings (with the camera's 403 reply for an
//! unsupported option), shutter and webcam. Faults: [`GoProFault`].

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fastumi_core::{Error, Result};
use serde::Serialize;
use serde_json::json;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::task::JoinHandle;

use crate::http::{self, json_reply, split_query};
use crate::settings::{FRAMES_PER_SECOND, HYPERSMOOTH, VIDEO_LENS, VIDEO_RESOLUTION, option_name};

/// A fault to inject.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GoProFault {
    /// The camera reports busy (status 8) for this long (s).
    Busy(f64),
    /// The next N requests get no answer.
    NoAnswer(u32),
    /// The next N requests are answered with HTTP 500.
    ServerError(u32),
}

impl GoProFault {
    /// Parses `busy:S`, `no-answer:N`, `server-error:N`.
    pub fn parse(spec: &str) -> std::result::Result<Self, String> {
        let (kind, arg) = spec.split_once(':').unwrap_or((spec, ""));
        let bad = || format!("fault {spec:?}: expected busy:S, no-answer:N or server-error:N");
        match kind {
            "busy" => arg
                .parse::<f64>()
                .ok()
                .filter(|s| s.is_finite() && *s >= 0.0)
                .map(GoProFault::Busy)
                .ok_or_else(bad),
            "no-answer" => arg.parse().map(GoProFault::NoAnswer).map_err(|_| bad()),
            "server-error" => arg.parse().map(GoProFault::ServerError).map_err(|_| bad()),
            _ => Err(bad()),
        }
    }
}

/// Settings of [`GoProSimulator`].
#[derive(Debug, Clone, PartialEq)]
pub struct GoProSimConfig {
    /// Address to listen on; loopback by default.
    pub host: String,
    /// Port (8080 on the camera; 0 for any).
    pub port: u16,
    /// Model name `/gopro/camera/info` reports.
    pub model: String,
    /// Serial number.
    pub serial: String,
    /// The options each setting accepts; anything else gets a 403.
    pub supported: BTreeMap<u32, Vec<u32>>,
}

impl Default for GoProSimConfig {
    fn default() -> Self {
        // A HERO12-like subset of the spec's per-camera lists.
        let supported = BTreeMap::from([
            (VIDEO_RESOLUTION, vec![1, 4, 6, 7, 9, 18, 100]),
            (FRAMES_PER_SECOND, vec![0, 1, 2, 5, 6, 8, 9, 10]),
            (VIDEO_LENS, vec![0, 2, 3, 4, 7, 8, 9, 10]),
            (HYPERSMOOTH, vec![0, 1, 2, 3, 4, 100]),
        ]);
        GoProSimConfig {
            host: "127.0.0.1".into(),
            port: 8080,
            model: "HERO12 Black (simulated)".into(),
            serial: "C3461324698789".into(),
            supported,
        }
    }
}

/// What the simulator has seen and holds.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct GoProSimStats {
    /// Every request path, in order.
    pub requests: Vec<String>,
    /// Current option of each setting.
    pub settings: BTreeMap<u32, u32>,
    /// Wired USB control claimed.
    pub wired_usb: bool,
    /// Recording to SD.
    pub encoding: bool,
    /// Webcam status (0 off, 1 idle, 2 streaming).
    pub webcam: i64,
    /// Keep-alives received.
    pub keep_alives: u64,
}

#[derive(Debug)]
struct State {
    config: GoProSimConfig,
    stats: GoProSimStats,
    busy_until: Option<Instant>,
    no_answer: u32,
    server_error: u32,
}

type Shared = Arc<Mutex<State>>;

fn lock(s: &Shared) -> std::sync::MutexGuard<'_, State> {
    s.lock().unwrap_or_else(|p| p.into_inner())
}

/// A running simulator; dropping it stops it.
#[derive(Debug)]
pub struct GoProSimulator {
    addr: SocketAddr,
    state: Shared,
    task: JoinHandle<()>,
}

impl Drop for GoProSimulator {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl GoProSimulator {
    /// Starts listening.
    pub async fn start(config: GoProSimConfig) -> Result<Self> {
        let l = TcpListener::bind((config.host.as_str(), config.port))
            .await
            .map_err(|e| Error::Connection {
                device: "GoPro simulator".into(),
                reason: format!("cannot listen on {}:{}: {e}", config.host, config.port),
            })?;
        let addr = l
            .local_addr()
            .map_err(|e| Error::io("reading the address of", "listener", e))?;
        let settings = BTreeMap::from([
            (VIDEO_RESOLUTION, 100),
            (FRAMES_PER_SECOND, 8),
            (VIDEO_LENS, 0),
            (HYPERSMOOTH, 100),
        ]);
        let state = Arc::new(Mutex::new(State {
            config,
            stats: GoProSimStats {
                settings,
                ..Default::default()
            },
            busy_until: None,
            no_answer: 0,
            server_error: 0,
        }));
        let s2 = state.clone();
        let task = tokio::spawn(async move {
            loop {
                if let Ok((s, _)) = l.accept().await {
                    tokio::spawn(serve(s, s2.clone()));
                }
            }
        });
        Ok(GoProSimulator { addr, state, task })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Injects a fault.
    pub fn inject(&self, f: GoProFault) {
        let mut st = lock(&self.state);
        match f {
            GoProFault::Busy(s) => {
                st.busy_until = Some(Instant::now() + Duration::from_secs_f64(s))
            }
            GoProFault::NoAnswer(n) => st.no_answer += n,
            GoProFault::ServerError(n) => st.server_error += n,
        }
    }

    /// What it has seen.
    pub fn stats(&self) -> GoProSimStats {
        lock(&self.state).stats.clone()
    }
}

async fn serve(mut s: TcpStream, state: Shared) {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 2048];
    let path = loop {
        match http::parse_get(&buf) {
            Ok(Some(p)) => break p,
            Ok(None) if buf.len() < 16 * 1024 => {}
            _ => {
                let _ = s.write_all(&json_reply(400, "{}")).await;
                return;
            }
        }
        match s.read(&mut chunk).await {
            Ok(0) | Err(_) => return,
            Ok(n) => buf.extend_from_slice(chunk.get(..n).unwrap_or(&[])),
        }
    };
    let reply = {
        let mut st = lock(&state);
        st.stats.requests.push(path.clone());
        if st.no_answer > 0 {
            st.no_answer -= 1;
            None
        } else if st.server_error > 0 {
            st.server_error -= 1;
            Some(json_reply(500, r#"{"error":"simulated"}"#))
        } else {
            Some(route(&path, &mut st))
        }
    };
    match reply {
        Some(r) => {
            let _ = s.write_all(&r).await;
            let _ = s.shutdown().await;
        }
        None => {
            // Hold the connection open without a word until the client leaves.
            let _ = tokio::time::timeout(Duration::from_secs(30), s.read(&mut chunk)).await;
        }
    }
}

fn route(uri: &str, st: &mut State) -> Vec<u8> {
    let (path, q) = split_query(uri);
    let arg = |k: &str| q.iter().find(|(n, _)| *n == k).map(|(_, v)| *v);
    let busy = st.busy_until.is_some_and(|u| Instant::now() < u);
    let ok = || json_reply(200, "{}");
    match path {
        "/gopro/version" => json_reply(200, r#"{"version":"2.0"}"#),
        "/gopro/camera/control/wired_usb" => match arg("p") {
            Some("1") => {
                st.stats.wired_usb = true;
                ok()
            }
            Some("0") => {
                st.stats.wired_usb = false;
                ok()
            }
            _ => json_reply(400, r#"{"error":"p must be 0 or 1"}"#),
        },
        "/gopro/camera/keep_alive" => {
            st.stats.keep_alives += 1;
            ok()
        }
        "/gopro/camera/info" => json_reply(
            200,
            &json!({
                "model_name": st.config.model,
                "model_number": 62,
                "firmware_version": "H23.01.01.10.00-sim",
                "serial_number": st.config.serial,
                "ap_ssid": "GP-SIM",
                "ap_mac_addr": "0257e7000000",
            })
            .to_string(),
        ),
        "/gopro/camera/state" => {
            let settings: serde_json::Map<String, serde_json::Value> = st
                .stats
                .settings
                .iter()
                .map(|(k, v)| (k.to_string(), json!(v)))
                .collect();
            json_reply(
                200,
                &json!({
                    "status": {
                        "8": u8::from(busy),
                        "10": u8::from(st.stats.encoding),
                        "115": 1,
                        "116": u8::from(st.stats.wired_usb),
                    },
                    "settings": settings,
                })
                .to_string(),
            )
        }
        "/gopro/camera/setting" => {
            let (Some(setting), Some(option)) = (
                arg("setting").and_then(|v| v.parse::<u32>().ok()),
                arg("option").and_then(|v| v.parse::<u32>().ok()),
            ) else {
                return json_reply(400, r#"{"error":"setting and option required"}"#);
            };
            let supported = st
                .config
                .supported
                .get(&setting)
                .cloned()
                .unwrap_or_default();
            if busy || !supported.contains(&option) {
                let opts: Vec<serde_json::Value> = supported
                    .iter()
                    .map(|id| json!({ "id": id, "display_name": option_name(setting, *id) }))
                    .collect();
                return json_reply(
                    403,
                    &json!({
                        "error": if busy { 2 } else { 1 },
                        "setting_id": setting,
                        "option_id": option,
                        "supported_options": opts,
                    })
                    .to_string(),
                );
            }
            st.stats.settings.insert(setting, option);
            ok()
        }
        "/gopro/camera/shutter/start" => {
            st.stats.encoding = true;
            ok()
        }
        "/gopro/camera/shutter/stop" => {
            st.stats.encoding = false;
            st.busy_until = Some(Instant::now() + Duration::from_millis(200));
            ok()
        }
        "/gopro/webcam/start" => {
            st.stats.webcam = 2;
            json_reply(200, r#"{"status":2,"error":0}"#)
        }
        "/gopro/webcam/stop" => {
            st.stats.webcam = 1;
            ok()
        }
        "/gopro/webcam/exit" => {
            st.stats.webcam = 0;
            ok()
        }
        "/gopro/webcam/status" => json_reply(
            200,
            &json!({ "status": st.stats.webcam, "error": 0 }).to_string(),
        ),
        _ => json_reply(404, r#"{"error":"unknown endpoint"}"#),
    }
}
