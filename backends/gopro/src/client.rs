//! [`GoPro`]: the Open GoPro HTTP API over USB, one `GET` per connection.

use std::time::Duration;

use fastumi_core::{Clock, Result};
use serde::Serialize;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::config::GoProControlConfig;
use crate::error::GoProError;
use crate::http::{self, MAX_REPLY};
use crate::settings::{self, STATUS_BUSY, STATUS_ENCODING};

/// The parts of `/gopro/camera/state` the rig cares about.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraState {
    /// Status 8.
    pub busy: bool,
    /// Status 10.
    pub encoding: bool,
    /// Status 116 (USB controlled), when reported.
    pub usb_controlled: Option<bool>,
    /// Current option of each setting the rig sets: (setting, option, option name).
    pub settings: Vec<(u32, u32, String)>,
}

/// `/gopro/webcam/status`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct WebcamStatus {
    /// 0 off, 1 idle, 2 high-power preview (streaming), 3 low-power preview, 4 unavailable.
    pub status: i64,
    /// 0 none, 1 set preset, 2 set window size, 3 exec stream, 4 shutter, 5 com timeout,
    /// 6 invalid param, 7 unavailable, 8 exit.
    pub error: i64,
}

/// A GoPro reached over USB (or any `ip:port`).
#[derive(Debug, Clone)]
pub struct GoPro<K> {
    config: GoProControlConfig,
    addr: String,
    clock: K,
}

fn flag(v: &serde_json::Value) -> Option<bool> {
    v.as_i64().map(|i| i != 0).or_else(|| v.as_bool())
}

impl CameraState {
    /// Reads the reply of `/gopro/camera/state`; the error says what is missing.
    pub fn from_json(v: &serde_json::Value) -> std::result::Result<CameraState, String> {
        let status = v.get("status").ok_or("no \"status\" object")?;
        let busy = status.get(STATUS_BUSY).and_then(flag);
        let encoding = status.get(STATUS_ENCODING).and_then(flag);
        let (Some(busy), Some(encoding)) = (busy, encoding) else {
            return Err(format!(
                "status 8 (busy) or 10 (encoding) missing in {status}"
            ));
        };
        let mut s = Vec::new();
        if let Some(obj) = v.get("settings").and_then(|s| s.as_object()) {
            for id in [
                settings::VIDEO_RESOLUTION,
                settings::FRAMES_PER_SECOND,
                settings::VIDEO_LENS,
                settings::HYPERSMOOTH,
            ] {
                if let Some(opt) = obj
                    .get(&id.to_string())
                    .and_then(|o| o.as_u64())
                    .and_then(|o| u32::try_from(o).ok())
                {
                    s.push((id, opt, settings::option_name(id, opt)));
                }
            }
        }
        Ok(CameraState {
            busy,
            encoding,
            usb_controlled: status.get(settings::STATUS_USB_CONTROLLED).and_then(flag),
            settings: s,
        })
    }
}

/// The options a 403 reply to a setting change lists as supported, named (empty when the
/// body is not JSON or lists none).
pub fn supported_options(setting: u32, body: &[u8]) -> Vec<String> {
    let v: serde_json::Value = serde_json::from_slice(body).unwrap_or_default();
    v.get("supported_options")
        .and_then(|s| s.as_array())
        .map(|a| {
            a.iter()
                .filter_map(|o| {
                    let id = o
                        .get("id")
                        .and_then(|i| i.as_u64())
                        .or_else(|| o.as_u64())?;
                    let id = u32::try_from(id).ok()?;
                    Some(
                        o.get("display_name")
                            .and_then(|n| n.as_str())
                            .map(|n| format!("{n} (#{id})"))
                            .unwrap_or_else(|| {
                                format!("{} (#{id})", settings::option_name(setting, id))
                            }),
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

impl<K: Clock + Clone + 'static> GoPro<K> {
    /// A client for the camera `config` names.
    pub fn new(config: GoProControlConfig, clock: K) -> Result<Self> {
        config.validate()?;
        Ok(GoPro {
            addr: config.addr()?,
            config,
            clock,
        })
    }

    /// `ip:port`.
    pub fn addr(&self) -> &str {
        &self.addr
    }

    async fn get(&self, path: &str) -> std::result::Result<http::Response, GoProError> {
        let after = GoProControlConfig::secs(self.config.timeout_s);
        let addr = self.addr.clone();
        let exchange = async {
            let mut s = TcpStream::connect(&addr)
                .await
                .map_err(|e| GoProError::Unreachable {
                    addr: addr.clone(),
                    path: path.to_string(),
                    reason: e.to_string(),
                })?;
            s.write_all(&http::get_request(&addr, path))
                .await
                .map_err(|e| GoProError::Unreachable {
                    addr: addr.clone(),
                    path: path.to_string(),
                    reason: e.to_string(),
                })?;
            let mut reply = Vec::new();
            let mut chunk = [0u8; 4096];
            loop {
                let n = s
                    .read(&mut chunk)
                    .await
                    .map_err(|e| GoProError::Unreachable {
                        addr: addr.clone(),
                        path: path.to_string(),
                        reason: e.to_string(),
                    })?;
                if n == 0 || reply.len() > MAX_REPLY {
                    break;
                }
                reply.extend_from_slice(chunk.get(..n).unwrap_or(&[]));
            }
            Ok(reply)
        };
        let reply = tokio::select! {
            r = exchange => r?,
            () = self.clock.sleep(after) => {
                return Err(GoProError::Timeout { addr, path: path.to_string(), after });
            }
        };
        http::parse_response(&reply).map_err(|e| GoProError::Malformed {
            addr: self.addr.clone(),
            path: path.to_string(),
            detail: e.to_string(),
        })
    }

    /// `GET path`, 200 required, JSON body.
    async fn get_json(&self, path: &str) -> std::result::Result<serde_json::Value, GoProError> {
        let r = self.get(path).await?;
        if r.status != 200 {
            return Err(GoProError::Http {
                addr: self.addr.clone(),
                path: path.to_string(),
                status: r.status,
                body: String::from_utf8_lossy(&r.body).chars().take(160).collect(),
            });
        }
        if r.body.iter().all(u8::is_ascii_whitespace) {
            return Ok(serde_json::Value::Object(Default::default()));
        }
        serde_json::from_slice(&r.body).map_err(|e| GoProError::Malformed {
            addr: self.addr.clone(),
            path: path.to_string(),
            detail: format!("not JSON: {e}"),
        })
    }

    /// `/gopro/camera/control/wired_usb?p=1|0`: claims (or releases) control over USB.
    pub async fn set_wired_usb_control(&self, on: bool) -> Result<()> {
        let p = u8::from(on);
        self.get_json(&format!("/gopro/camera/control/wired_usb?p={p}"))
            .await?;
        Ok(())
    }

    /// `/gopro/camera/keep_alive`, which the spec asks for every 3 s.
    pub async fn keep_alive(&self) -> Result<()> {
        self.get_json("/gopro/camera/keep_alive").await?;
        Ok(())
    }

    /// `/gopro/camera/info`.
    pub async fn info(&self) -> Result<serde_json::Value> {
        Ok(self.get_json("/gopro/camera/info").await?)
    }

    /// `/gopro/camera/state`, reduced to what the rig uses.
    pub async fn state(&self) -> Result<CameraState> {
        let path = "/gopro/camera/state";
        let v = self.get_json(path).await?;
        CameraState::from_json(&v).map_err(|detail| {
            GoProError::Malformed {
                addr: self.addr.clone(),
                path: path.into(),
                detail,
            }
            .into()
        })
    }

    /// Waits until the camera is neither busy nor encoding (the spec's advice before any
    /// command), polling every 100 ms up to `ready_timeout_s`.
    pub async fn wait_ready(&self) -> Result<CameraState> {
        let limit = GoProControlConfig::secs(self.config.ready_timeout_s);
        let start = self.clock.now();
        loop {
            let s = self.state().await?;
            if !s.busy && !s.encoding {
                return Ok(s);
            }
            if self.clock.now().saturating_since(start) >= limit {
                let what = match (s.busy, s.encoding) {
                    (true, true) => "busy and encoding",
                    (true, false) => "busy",
                    _ => "encoding",
                };
                return Err(GoProError::Busy {
                    addr: self.addr.clone(),
                    what: what.into(),
                    after: limit,
                }
                .into());
            }
            self.clock.sleep(Duration::from_millis(100)).await;
        }
    }

    /// Sets one setting once the camera is ready; a 403 names the setting, the option and
    /// what the camera supports.
    pub async fn set_setting(&self, setting: u32, option: u32) -> Result<()> {
        self.wait_ready().await?;
        let path = format!("/gopro/camera/setting?setting={setting}&option={option}");
        let r = self.get(&path).await?;
        match r.status {
            200 => Ok(()),
            403 => {
                let supported = supported_options(setting, &r.body);
                Err(GoProError::Unsupported {
                    addr: self.addr.clone(),
                    setting,
                    setting_name: settings::setting_name(setting),
                    option,
                    option_name: settings::option_name(setting, option),
                    supported,
                }
                .into())
            }
            status => Err(GoProError::Http {
                addr: self.addr.clone(),
                path,
                status,
                body: String::from_utf8_lossy(&r.body).chars().take(160).collect(),
            }
            .into()),
        }
    }

    /// `/gopro/version`: the Open GoPro API version (`"2.0"` for this client).
    pub async fn api_version(&self) -> Result<String> {
        let v = self.get_json("/gopro/version").await?;
        Ok(v.get("version")
            .map(|x| {
                x.as_str()
                    .map(str::to_string)
                    .unwrap_or_else(|| x.to_string())
            })
            .unwrap_or_default())
    }

    /// Claims wired control and applies every setting the config names.
    pub async fn prepare(&self) -> Result<CameraState> {
        self.set_wired_usb_control(true).await?;
        let v = self.api_version().await?;
        if v != "2.0" {
            tracing::warn!(
                "GoPro at {} speaks Open GoPro {v:?}; this client follows 2.0",
                self.addr
            );
        }
        for (s, o) in self.config.wanted()? {
            self.set_setting(s, o).await?;
        }
        self.wait_ready().await
    }

    /// `/gopro/camera/shutter/start|stop`: records to the SD card.
    pub async fn shutter(&self, start: bool) -> Result<()> {
        if start {
            self.wait_ready().await?;
        }
        let verb = if start { "start" } else { "stop" };
        self.get_json(&format!("/gopro/camera/shutter/{verb}"))
            .await?;
        Ok(())
    }

    /// Starts webcam mode (`res` 7 = 720p, 12 = 1080p; `fov` 0 wide, 2 narrow, 3 superview,
    /// 4 linear). Wired control is released first, as the spec asks for USB webcams.
    pub async fn webcam_start(&self, res: Option<u32>, fov: Option<u32>) -> Result<()> {
        self.set_wired_usb_control(false).await?;
        let mut q = Vec::new();
        if let Some(r) = res {
            q.push(format!("res={r}"));
        }
        if let Some(f) = fov {
            q.push(format!("fov={f}"));
        }
        let path = if q.is_empty() {
            "/gopro/webcam/start".to_string()
        } else {
            format!("/gopro/webcam/start?{}", q.join("&"))
        };
        self.get_json(&path).await?;
        Ok(())
    }

    /// Stops webcam mode.
    pub async fn webcam_stop(&self) -> Result<()> {
        self.get_json("/gopro/webcam/stop").await?;
        Ok(())
    }

    /// `/gopro/webcam/status`.
    pub async fn webcam_status(&self) -> Result<WebcamStatus> {
        let path = "/gopro/webcam/status";
        let v = self.get_json(path).await?;
        let field = |k: &str| v.get(k).and_then(|x| x.as_i64());
        match (field("status"), field("error")) {
            (Some(status), error) => Ok(WebcamStatus {
                status,
                error: error.unwrap_or(0),
            }),
            _ => Err(GoProError::Malformed {
                addr: self.addr.clone(),
                path: path.into(),
                detail: format!("no status in {v}"),
            }
            .into()),
        }
    }
}

/// Keeps a camera awake from a thread of its own (independent of the rig's clock and
/// runtime) until dropped.
#[derive(Debug)]
pub struct KeepAlive {
    stop: Option<std::sync::mpsc::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl KeepAlive {
    /// Sends `/gopro/camera/keep_alive` every `keep_alive_s`; failures are logged.
    pub fn spawn(config: GoProControlConfig) -> Result<Self> {
        let gopro = GoPro::new(config.clone(), fastumi_core::MonotonicClock::new())?;
        let period = GoProControlConfig::secs(config.keep_alive_s);
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let thread = std::thread::spawn(move || {
            let Ok(rt) = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
            else {
                return;
            };
            loop {
                if let Err(e) = rt.block_on(gopro.keep_alive()) {
                    tracing::warn!("GoPro keep-alive: {e}");
                }
                match rx.recv_timeout(period) {
                    Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                    _ => return,
                }
            }
        });
        Ok(KeepAlive {
            stop: Some(tx),
            thread: Some(thread),
        })
    }
}

impl Drop for KeepAlive {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// What a rig's setup calls before recording: claims wired control, applies the settings
/// (waiting while the camera is busy), and keeps the camera awake until the returned guard
/// is dropped. Runs on its own small runtime, so it can be called from any context that is
/// not itself inside an async task.
pub fn prepare_blocking(config: &GoProControlConfig) -> Result<(CameraState, KeepAlive)> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| fastumi_core::Error::io("starting", "a runtime for GoPro control", e))?;
    let gopro = GoPro::new(config.clone(), fastumi_core::MonotonicClock::new())?;
    let state = rt.block_on(gopro.prepare())?;
    Ok((state, KeepAlive::spawn(config.clone())?))
}
