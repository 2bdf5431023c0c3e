//! [`BatonMini`]: the [`PoseTracker`] over the MINI's own protocols.
//!
//! `start` logs in the way the vendor's SDK does (version, heartbeat port, heartbeat),
//! opens stream channel 1 for the system status (and the slower poses), connects to the
//! fast-odometry port before switching it on (`PUT /Config/smart {"odom":1}`), enables the
//! algorithm and waits until it runs. Reader tasks stamp each pose with the rig clock on
//! receipt and hand it over through a bounded queue; `next_sample` turns it into a
//! [`PoseSample`] whose confidence comes from the status and the heuristics of
//! [`crate::health`].

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use async_trait::async_trait;
use fastumi_core::{
    Clock, Confidence, DeviceInfo, Error, Pose, PoseSample, PoseTracker, Result, Stamped, Timestamp,
};
use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::net::tcp::OwnedWriteHalf;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use crate::config::{MiniConfig, PoseSource};
use crate::control::{self, MiniVersion, connect};
use crate::error::{BACKEND, MiniError};
use crate::health::{Health, HealthLimits};
use crate::protocol::heartbeat::{self, HEARTBEAT_JSON, HeartbeatDecoder};
use crate::protocol::odom::{OdomDecoder, OdomStats};
use crate::protocol::stream::{
    self, BYE, PoseTwist, StreamDecoder, StreamStats, TYPE_POSE_TWIST, TYPE_SYSTEM_STATE,
};
use crate::status::{STEREO3_ALGORITHM, SystemStatus};

const NO_STATUS: u32 = u32::MAX;

/// Counters of a running client.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct MiniStats {
    /// Fast-odometry frames decoded.
    pub odom_frames: u64,
    /// Fast-odometry frames rejected for their checksum.
    pub odom_checksum_errors: u64,
    /// Fast-odometry frames rejected for their trailer.
    pub odom_trailer_errors: u64,
    /// Bytes skipped to resynchronize the fast odometry.
    pub odom_skipped_bytes: u64,
    /// Stream channel frames decoded.
    pub stream_frames: u64,
    /// Bytes skipped to resynchronize the stream.
    pub stream_skipped_bytes: u64,
    /// Status reports received.
    pub status_reports: u64,
    /// Poses dropped because `next_sample` was not called fast enough.
    pub queue_drops: u64,
    /// Poses refused for non-finite values or a quaternion far from unit length.
    pub invalid: u64,
    /// Poses flagged as jumps.
    pub jumps: u64,
    /// Poses delivered by `next_sample`.
    pub delivered: u64,
    /// Heartbeat replies received.
    pub heartbeat_replies: u64,
}

/// State the reader tasks share with the client.
#[derive(Debug)]
struct Shared {
    status: AtomicU32,
    status_at_ns: AtomicU64,
    status_reports: AtomicU64,
    queue_drops: AtomicU64,
    heartbeat_replies: AtomicU64,
    odom: Mutex<OdomStats>,
    stream: Mutex<StreamStats>,
    link_error: Mutex<Option<MiniError>>,
}

impl Shared {
    fn new() -> Self {
        Shared {
            status: AtomicU32::new(NO_STATUS),
            status_at_ns: AtomicU64::new(0),
            status_reports: AtomicU64::new(0),
            queue_drops: AtomicU64::new(0),
            heartbeat_replies: AtomicU64::new(0),
            odom: Mutex::new(OdomStats::default()),
            stream: Mutex::new(StreamStats::default()),
            link_error: Mutex::new(None),
        }
    }

    fn set_status(&self, b: u8, at: Timestamp) {
        self.status_at_ns.store(at.as_nanos(), Ordering::Release);
        self.status.store(u32::from(b), Ordering::Release);
        self.status_reports.fetch_add(1, Ordering::Relaxed);
    }

    fn status(&self) -> Option<(SystemStatus, Timestamp)> {
        let s = self.status.load(Ordering::Acquire);
        let b = u8::try_from(s).ok()?;
        let at = Timestamp::from_nanos(self.status_at_ns.load(Ordering::Acquire));
        Some((SystemStatus::from_byte(b), at))
    }

    fn fail(&self, e: MiniError) {
        let mut g = self.link_error.lock().unwrap_or_else(|p| p.into_inner());
        if g.is_none() {
            *g = Some(e);
        }
    }

    fn link_error(&self) -> Option<MiniError> {
        self.link_error
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }
}

/// A pose as the readers hand it over.
#[derive(Debug, Clone, Copy)]
struct Raw {
    host: Timestamp,
    device_s: f64,
    position: [f32; 3],
    orientation_xyzw: [f32; 4],
    linear_velocity: [f32; 3],
    angular_velocity: [f32; 3],
    status: Option<(SystemStatus, Timestamp)>,
}

struct Running {
    rx: mpsc::Receiver<Raw>,
    shared: Arc<Shared>,
    tasks: Vec<JoinHandle<()>>,
    stream_tx: Option<OwnedWriteHalf>,
}

impl Drop for Running {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

/// A RoboBaton MINI.
pub struct BatonMini<K> {
    config: MiniConfig,
    clock: K,
    version: Option<MiniVersion>,
    run: Option<Running>,
    health: Health,
    invalid: u64,
    jumps: u64,
    delivered: u64,
}

impl<K> std::fmt::Debug for BatonMini<K> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BatonMini")
            .field("peer", &self.config.http_addr())
            .field("source", &self.config.source)
            .field("running", &self.run.is_some())
            .finish()
    }
}

impl<K: Clock + Clone + 'static> BatonMini<K> {
    /// A client for the device `config` names, on the rig's `clock`. Nothing is opened
    /// until [`start`](PoseTracker::start).
    pub fn new(config: MiniConfig, clock: K) -> Result<Self> {
        config.validate()?;
        let health = Health::new(HealthLimits {
            max_speed_mps: config.max_speed_mps,
            max_angular_rate_radps: config.max_angular_rate_radps,
            max_accel_mps2: config.max_accel_mps2,
            holdoff_s: config.jump_holdoff_s,
            min_jump_m: config.jump_min_m,
            min_jump_rad: config.jump_min_rad,
            min_jump_mps: config.jump_min_mps,
        });
        Ok(BatonMini {
            config,
            clock,
            version: None,
            run: None,
            health,
            invalid: 0,
            jumps: 0,
            delivered: 0,
        })
    }

    /// The settings.
    pub fn config(&self) -> &MiniConfig {
        &self.config
    }

    /// What the device said at start (`GET /System/version`).
    pub fn version(&self) -> Option<&MiniVersion> {
        self.version.as_ref()
    }

    /// The last status report and when it arrived.
    pub fn status(&self) -> Option<(SystemStatus, Timestamp)> {
        self.run.as_ref()?.shared.status()
    }

    /// Counters since `start`.
    pub fn stats(&self) -> MiniStats {
        let mut s = MiniStats {
            invalid: self.invalid,
            jumps: self.jumps,
            delivered: self.delivered,
            ..Default::default()
        };
        if let Some(r) = &self.run {
            let o = *r.shared.odom.lock().unwrap_or_else(|p| p.into_inner());
            let st = *r.shared.stream.lock().unwrap_or_else(|p| p.into_inner());
            s.odom_frames = o.frames;
            s.odom_checksum_errors = o.checksum_errors;
            s.odom_trailer_errors = o.trailer_errors;
            s.odom_skipped_bytes = o.skipped_bytes;
            s.stream_frames = st.frames;
            s.stream_skipped_bytes = st.skipped_bytes;
            s.status_reports = r.shared.status_reports.load(Ordering::Relaxed);
            s.queue_drops = r.shared.queue_drops.load(Ordering::Relaxed);
            s.heartbeat_replies = r.shared.heartbeat_replies.load(Ordering::Relaxed);
        }
        s
    }

    /// `GET /System/param`: intrinsics and extrinsics.
    pub async fn params(&self) -> Result<std::collections::BTreeMap<String, f64>> {
        Ok(control::params(&self.clock, &self.config).await?)
    }

    /// `PUT /Algorithm/reboot/4`: restarts the algorithm's process (it passes through
    /// initializing; poses restart from identity).
    pub async fn reboot_algorithm(&mut self) -> Result<()> {
        self.algorithm("reboot").await
    }

    /// `PUT /Algorithm/disable/4`: stops the algorithm (status 0).
    pub async fn disable_algorithm(&mut self) -> Result<()> {
        self.algorithm("disable").await
    }

    /// `PUT /System/reboot`: reboots the device; every link drops.
    pub async fn reboot_device(&mut self) -> Result<()> {
        control::put(&self.clock, &self.config, "/System/reboot", "{}").await?;
        self.run = None;
        Ok(())
    }

    async fn algorithm(&mut self, verb: &str) -> Result<()> {
        let uri = format!("/Algorithm/{verb}/{STEREO3_ALGORITHM}");
        control::put(&self.clock, &self.config, &uri, "{}").await?;
        self.health.forget();
        Ok(())
    }

    fn shared(&self) -> Result<Arc<Shared>> {
        self.run
            .as_ref()
            .map(|r| r.shared.clone())
            .ok_or_else(|| Error::not_enabled(self.name(), "wait for the algorithm", "start()"))
    }

    fn name(&self) -> String {
        format!("RoboBaton MINI {}", self.config.http_addr())
    }

    /// Waits for a status report that arrived after `after` and says running.
    async fn wait_running(&self, after: Timestamp) -> Result<()> {
        let shared = self.shared()?;
        let start = self.clock.now();
        let first_by = start + MiniConfig::secs(self.config.first_status_timeout_s);
        let init = MiniConfig::secs(self.config.init_timeout_s);
        let mut last: Option<SystemStatus> = None;
        loop {
            if let Some(e) = shared.link_error() {
                return Err(e.into());
            }
            match shared.status() {
                Some((s, at)) if at >= after => {
                    if matches!(s, SystemStatus::Running(_)) {
                        return Ok(());
                    }
                    last = Some(s);
                }
                Some((s, _)) => last = last.or(Some(s)),
                None => {}
            }
            let now = self.clock.now();
            if shared.status().is_none() && now >= first_by {
                tracing::warn!(
                    "{}: no status report on stream channel 1 within {} s; poses stay at Medium confidence until one arrives",
                    self.name(),
                    self.config.first_status_timeout_s
                );
                return Ok(());
            }
            if now.saturating_since(start) >= init {
                return Err(MiniError::NotRunning {
                    peer: self.config.http_addr(),
                    status: last
                        .map(|s| s.to_string())
                        .unwrap_or_else(|| "without a status".into()),
                    after: init,
                }
                .into());
            }
            self.clock.sleep(Duration::from_millis(5)).await;
        }
    }

    fn drain(&mut self) {
        if let Some(r) = self.run.as_mut() {
            while r.rx.try_recv().is_ok() {}
        }
        self.health.forget();
    }

    async fn open(&mut self) -> Result<()> {
        let cfg = self.config.clone();
        let clock = self.clock.clone();
        self.version = Some(control::version(&clock, &cfg).await?);
        let shared = Arc::new(Shared::new());
        let (tx, rx) = mpsc::channel(cfg.queue_capacity);
        self.run = Some(Running {
            rx,
            shared: shared.clone(),
            tasks: Vec::new(),
            stream_tx: None,
        });
        if cfg.heartbeat {
            let port = match cfg.heartbeat_port {
                Some(p) => p.saturating_add(cfg.port_offset),
                None => control::heartbeat_port(&clock, &cfg).await?,
            };
            let addr = format!("{}:{port}", cfg.host);
            let s = connect(&clock, &cfg, &addr, "heartbeat").await?;
            let task = tokio::spawn(heartbeat_task(
                s,
                addr,
                shared.clone(),
                clock.clone(),
                MiniConfig::secs(cfg.heartbeat_period_s),
                cfg.heartbeat_misses,
            ));
            self.push_task(task);
        }
        let addr = cfg.http_addr();
        let mut s = connect(&clock, &cfg, &addr, "stream channel 1").await?;
        s.write_all(b"GET /Stream?Channel=1 HTTP/1.0\r\n\r\n")
            .await
            .map_err(|e| MiniError::Lost {
                peer: addr.clone(),
                what: "stream channel 1",
                reason: e.to_string(),
            })?;
        let (rd, wr) = s.into_split();
        let poses = (cfg.source == PoseSource::Stream).then(|| tx.clone());
        let task = tokio::spawn(stream_task(rd, addr, shared.clone(), clock.clone(), poses));
        self.push_task(task);
        if let Some(r) = self.run.as_mut() {
            r.stream_tx = Some(wr);
        }
        if cfg.source == PoseSource::FastOdom {
            // The host must be connected before the device is told to send.
            let addr = cfg.odom_addr();
            let s = connect(&clock, &cfg, &addr, "fast odometry").await?;
            let task = tokio::spawn(odom_task(s, addr, shared.clone(), clock.clone(), tx));
            self.push_task(task);
        }
        if cfg.enable_algorithm {
            let uri = format!("/Algorithm/enable/{STEREO3_ALGORITHM}");
            control::put(&clock, &cfg, &uri, "{}").await?;
        }
        if cfg.source == PoseSource::FastOdom {
            control::put(&clock, &cfg, "/Config/smart", r#"{"odom":1}"#).await?;
        }
        Ok(())
    }

    fn push_task(&mut self, t: JoinHandle<()>) {
        if let Some(r) = self.run.as_mut() {
            r.tasks.push(t);
        }
    }

    fn sample_of(&mut self, raw: Raw) -> Option<Stamped<PoseSample>> {
        let floats = raw
            .position
            .iter()
            .chain(&raw.orientation_xyzw)
            .chain(&raw.linear_velocity)
            .chain(&raw.angular_velocity);
        if !raw.device_s.is_finite() || floats.clone().any(|v| !v.is_finite()) {
            return None;
        }
        let [qx, qy, qz, qw] = raw.orientation_xyzw.map(f64::from);
        let q = Quaternion::new(qw, qx, qy, qz);
        if !(0.9..1.1).contains(&q.norm()) {
            return None;
        }
        let [px, py, pz] = raw.position.map(f64::from);
        let pose = Pose::from_parts(
            Translation3::new(px, py, pz),
            UnitQuaternion::from_quaternion(q),
        );
        let v = Vector3::from(raw.linear_velocity.map(f64::from));
        let w = Vector3::from(raw.angular_velocity.map(f64::from));
        let stale = MiniConfig::secs(self.config.status_stale_s);
        let (mut confidence, status_byte) = match raw.status {
            None => (Confidence::Medium, -1.0),
            Some((s, at)) => {
                let c = if raw.host.saturating_since(at) > stale {
                    s.confidence().min(Confidence::Medium)
                } else {
                    s.confidence()
                };
                (c, f64::from(s.byte()))
            }
        };
        let running = matches!(raw.status, None | Some((SystemStatus::Running(_), _)));
        if running {
            let verdict = self
                .health
                .judge(raw.device_s, raw.host.as_secs_f64(), &pose, Some(v));
            if verdict.jump {
                self.jumps += 1;
            }
            if let Some(cap) = verdict.cap {
                confidence = confidence.min(cap);
            }
        } else {
            // Discontinuities are expected until the algorithm runs again.
            self.health.forget();
        }
        Some(
            Stamped::new(
                raw.host,
                PoseSample {
                    pose,
                    linear_velocity: Some(v),
                    angular_velocity: Some(w),
                    confidence,
                    extra: vec![("mini_status", status_byte)],
                },
            )
            .with_device_time(raw.device_s),
        )
    }
}

#[async_trait]
impl<K: Clock + Clone + 'static> PoseTracker for BatonMini<K> {
    fn info(&self) -> Result<DeviceInfo> {
        let v = self.version.clone().unwrap_or_default();
        let firmware = match (&v.viobot, &v.stereo3) {
            (Some(a), Some(b)) => Some(format!("viobot {a}, stereo3 {b}")),
            (Some(a), None) => Some(a.clone()),
            (None, b) => b.clone(),
        };
        Ok(DeviceInfo {
            backend: BACKEND.into(),
            vendor: "Hessian-matrix".into(),
            model: format!(
                "RoboBaton MINI ({})",
                match self.config.source {
                    PoseSource::FastOdom => "fast odometry",
                    PoseSource::Stream => "stream channel 1",
                }
            ),
            serial: v.serial,
            firmware,
        })
    }

    fn nominal_rate_hz(&self) -> Result<f64> {
        Ok(self.config.rate_hz())
    }

    async fn start(&mut self) -> Result<()> {
        if self.run.is_some() {
            self.stop().await?;
        }
        let since = self.clock.now();
        if let Err(e) = self.open().await {
            self.run = None;
            return Err(e);
        }
        if let Err(e) = self.wait_running(since).await {
            self.run = None;
            return Err(e);
        }
        self.drain();
        Ok(())
    }

    async fn stop(&mut self) -> Result<()> {
        let Some(mut run) = self.run.take() else {
            return Ok(());
        };
        if self.config.source == PoseSource::FastOdom
            && let Err(e) =
                control::put(&self.clock, &self.config, "/Config/smart", r#"{"odom":0}"#).await
        {
            tracing::warn!("{}: could not switch fast odometry off: {e}", self.name());
        }
        if let Some(w) = run.stream_tx.as_mut() {
            let _ = w.write_all(BYE).await;
        }
        Ok(())
    }

    async fn next_sample(&mut self) -> Result<Stamped<PoseSample>> {
        let after = MiniConfig::secs(self.config.sample_timeout_s);
        loop {
            let Some(run) = self.run.as_mut() else {
                return Err(Error::not_enabled(self.name(), "next_sample", "start()"));
            };
            if let Some(e) = run.shared.link_error() {
                return Err(e.into());
            }
            let raw = tokio::select! {
                r = run.rx.recv() => r,
                () = self.clock.sleep(after) => {
                    return Err(MiniError::Timeout {
                        peer: self.config.http_addr(),
                        op: format!("waiting for a pose ({:?})", self.config.source),
                        after,
                    }
                    .into());
                }
            };
            let Some(raw) = raw else {
                let e = run.shared.link_error().unwrap_or(MiniError::Lost {
                    peer: self.config.http_addr(),
                    what: "fast odometry",
                    reason: "the reader stopped".into(),
                });
                return Err(e.into());
            };
            match self.sample_of(raw) {
                Some(s) => {
                    self.delivered += 1;
                    return Ok(s);
                }
                None => self.invalid += 1,
            }
        }
    }

    async fn reset(&mut self) -> Result<()> {
        if self.run.is_none() {
            return Err(Error::not_enabled(self.name(), "reset", "start()"));
        }
        let uri = format!("/Algorithm/reset/{STEREO3_ALGORITHM}");
        control::put(&self.clock, &self.config, &uri, "{}").await?;
        let since = self.clock.now();
        self.drain();
        self.wait_running(since).await?;
        self.drain();
        Ok(())
    }
}

fn lost(peer: &str, what: &'static str, reason: impl Into<String>) -> MiniError {
    MiniError::Lost {
        peer: peer.to_string(),
        what,
        reason: reason.into(),
    }
}

async fn odom_task<K: Clock>(
    mut s: TcpStream,
    peer: String,
    shared: Arc<Shared>,
    clock: K,
    tx: mpsc::Sender<Raw>,
) {
    let mut dec = OdomDecoder::new();
    let mut buf = vec![0u8; 8192];
    loop {
        let n = match s.read(&mut buf).await {
            Ok(0) => {
                shared.fail(lost(&peer, "fast odometry", "the device closed the socket"));
                return;
            }
            Ok(n) => n,
            Err(e) => {
                shared.fail(lost(&peer, "fast odometry", e.to_string()));
                return;
            }
        };
        let host = clock.now();
        dec.push(buf.get(..n).unwrap_or(&[]));
        let status = shared.status();
        while let Some(f) = dec.next_frame() {
            let raw = Raw {
                host,
                device_s: f.t_s,
                position: f.position,
                orientation_xyzw: f.orientation_xyzw,
                linear_velocity: f.linear_velocity,
                angular_velocity: f.angular_velocity,
                status,
            };
            match tx.try_send(raw) {
                Ok(()) => {}
                Err(mpsc::error::TrySendError::Full(_)) => {
                    shared.queue_drops.fetch_add(1, Ordering::Relaxed);
                }
                Err(mpsc::error::TrySendError::Closed(_)) => return,
            }
        }
        *shared.odom.lock().unwrap_or_else(|p| p.into_inner()) = dec.stats();
    }
}

async fn stream_task<K: Clock>(
    mut rd: tokio::net::tcp::OwnedReadHalf,
    peer: String,
    shared: Arc<Shared>,
    clock: K,
    poses: Option<mpsc::Sender<Raw>>,
) {
    let mut dec = StreamDecoder::new();
    let mut buf = vec![0u8; 16384];
    loop {
        let n = match rd.read(&mut buf).await {
            Ok(0) => {
                shared.fail(lost(
                    &peer,
                    "stream channel 1",
                    "the device closed the stream",
                ));
                return;
            }
            Ok(n) => n,
            Err(e) => {
                shared.fail(lost(&peer, "stream channel 1", e.to_string()));
                return;
            }
        };
        let host = clock.now();
        dec.push(buf.get(..n).unwrap_or(&[]));
        while let Some(f) = dec.next_frame() {
            match f.header.kind {
                TYPE_SYSTEM_STATE => match stream::status_byte(&f.payload) {
                    Ok(b) => shared.set_status(b, host),
                    Err(e) => tracing::debug!("{peer}: {e}"),
                },
                TYPE_POSE_TWIST => {
                    let Some(tx) = poses.as_ref() else { continue };
                    let records = match PoseTwist::decode_all(&f.payload) {
                        Ok(r) => r,
                        Err(e) => {
                            tracing::debug!("{peer}: {e}");
                            continue;
                        }
                    };
                    let status = shared.status();
                    for r in records {
                        let raw = Raw {
                            host,
                            device_s: f.header.timestamp,
                            position: r.position,
                            orientation_xyzw: r.orientation_xyzw,
                            linear_velocity: r.linear_velocity,
                            angular_velocity: r.angular_velocity,
                            status,
                        };
                        if tx.try_send(raw).is_err() {
                            shared.queue_drops.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
                _ => {}
            }
        }
        *shared.stream.lock().unwrap_or_else(|p| p.into_inner()) = dec.stats();
    }
}

async fn heartbeat_task<K: Clock>(
    s: TcpStream,
    peer: String,
    shared: Arc<Shared>,
    clock: K,
    period: Duration,
    misses: u32,
) {
    let (mut rd, mut wr) = s.into_split();
    let Ok(frame) = heartbeat::encode(HEARTBEAT_JSON) else {
        return;
    };
    let mut dec = HeartbeatDecoder::new();
    let mut buf = [0u8; 2048];
    let mut last_reply = clock.now();
    let mut next_send = clock.now();
    let allowed = period * misses;
    loop {
        let now = clock.now();
        if now.saturating_since(last_reply) > allowed {
            shared.fail(lost(
                &peer,
                "heartbeat",
                format!(
                    "no heartbeat reply for {misses} periods of {:.1} s",
                    period.as_secs_f64()
                ),
            ));
            return;
        }
        if now >= next_send {
            if let Err(e) = wr.write_all(&frame).await {
                shared.fail(lost(&peer, "heartbeat", e.to_string()));
                return;
            }
            next_send = now + period;
        }
        tokio::select! {
            r = rd.read(&mut buf) => match r {
                Ok(0) => {
                    shared.fail(lost(&peer, "heartbeat", "the device closed the heartbeat socket"));
                    return;
                }
                Ok(n) => {
                    dec.push(buf.get(..n).unwrap_or(&[]));
                    while let Some(body) = dec.next_body() {
                        if heartbeat::is_heartbeat(&body) {
                            last_reply = clock.now();
                            shared.heartbeat_replies.fetch_add(1, Ordering::Relaxed);
                        } else {
                            tracing::info!("{peer}: device event {}", String::from_utf8_lossy(&body));
                        }
                    }
                }
                Err(e) => {
                    shared.fail(lost(&peer, "heartbeat", e.to_string()));
                    return;
                }
            },
            () = clock.sleep_until(next_send.min(last_reply + allowed + Duration::from_millis(1))) => {}
        }
    }
}
