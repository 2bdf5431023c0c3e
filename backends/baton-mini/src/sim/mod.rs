//! A simulated RoboBaton MINI that speaks the device's protocols on loopback: HTTP/1.0
//! control and stream channel 1 on port 8000, fast odometry on 9994, the heartbeat on the
//! port `/System/network` names (6789). Motion comes from the SDK's scripted
//! [`Scenario`], so recorded episodes look like a demonstration.
//!
//! The simulator reports in the MINI's documented axes (Baton stereo3: X forward, Y left,
//! Z up; UNVERIFIED for the MINI), converted from the scenario's T265-style axes, and
//! starts its pose at identity when the algorithm is enabled, as the device does. Faults
//! ([`MiniFault`]) can be injected while clients are connected.

mod faults;
mod http_server;

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use fastumi_core::{Clock, Error, Pose, Result, Timestamp};
use fastumi_sdk::sim::{Scenario, ScenarioConfig, SimRng};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio::task::JoinHandle;

pub use faults::MiniFault;

use crate::config::MiniConfig;
use crate::protocol::heartbeat::{self, HEARTBEAT_JSON, HeartbeatDecoder};
use crate::protocol::odom::FastOdom;
use crate::protocol::stream::{self, PoseTwist, TYPE_POSE_TWIST, TYPE_SYSTEM_STATE};
use crate::status::{STEREO3_INITIALIZING, STEREO3_RUNNING};

/// The ports the simulator listens on; 0 lets the system pick a free one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MiniPorts {
    /// Control and stream (8000).
    pub http: u16,
    /// Fast odometry (9994).
    pub odom: u16,
    /// Heartbeat (6789 in the vendor's example).
    pub heartbeat: u16,
}

impl MiniPorts {
    /// The device's ports.
    pub const VENDOR: MiniPorts = MiniPorts {
        http: 8000,
        odom: 9994,
        heartbeat: 6789,
    };

    /// Free ports chosen by the system (for tests).
    pub const ANY: MiniPorts = MiniPorts {
        http: 0,
        odom: 0,
        heartbeat: 0,
    };

    /// The device's ports shifted by `offset`.
    pub fn vendor_offset(offset: u16) -> Result<Self> {
        let add = |p: u16| {
            p.checked_add(offset).ok_or_else(|| {
                Error::config(
                    "baton-mini simulator",
                    format!("port {p} + offset {offset} > 65535"),
                )
            })
        };
        Ok(MiniPorts {
            http: add(8000)?,
            odom: add(9994)?,
            heartbeat: add(6789)?,
        })
    }
}

/// Settings of [`MiniSimulator`].
#[derive(Debug, Clone, PartialEq)]
pub struct MiniSimConfig {
    /// Address to listen on; loopback by default.
    pub host: String,
    /// Ports.
    pub ports: MiniPorts,
    /// The demonstration the device follows.
    pub scenario: ScenarioConfig,
    /// Fast-odometry rate (Hz).
    pub odom_rate_hz: f64,
    /// Stream channel pose rate (Hz).
    pub stream_pose_rate_hz: f64,
    /// Status report period (s); a change is reported at once as well.
    pub status_period_s: f64,
    /// How long the algorithm initializes after enable, reset or reboot (s).
    pub init_s: f64,
    /// Added to the clock's seconds for the device timestamps (`t_s`).
    pub device_time_offset_s: f64,
    /// Position noise (m, standard deviation).
    pub noise_position_m: f64,
    /// Position drift (m/s) in a seed-chosen direction, restarted by a reset.
    pub drift_mps: f64,
    /// Noise and drift seed.
    pub seed: u64,
    /// Start with the algorithm running (as a unit that was enabled earlier).
    pub start_running: bool,
    /// Follow the scenario; `false` holds the device still at its start pose (noise and
    /// drift remain), as in a re-initialization groove.
    pub motion: bool,
    /// The serial number `/System/version` reports.
    pub serial: String,
}

impl Default for MiniSimConfig {
    fn default() -> Self {
        MiniSimConfig {
            host: "127.0.0.1".into(),
            ports: MiniPorts::VENDOR,
            scenario: ScenarioConfig::default(),
            odom_rate_hz: 200.0,
            stream_pose_rate_hz: 20.0,
            status_period_s: 1.0,
            init_s: 0.5,
            device_time_offset_s: 0.0,
            noise_position_m: 0.0002,
            drift_mps: 0.0,
            seed: 1,
            start_running: false,
            motion: true,
            serial: "MINI-SIM-0001".into(),
        }
    }
}

impl MiniSimConfig {
    /// A configuration on free ports, for tests.
    pub fn any_ports() -> Self {
        MiniSimConfig {
            ports: MiniPorts::ANY,
            ..Default::default()
        }
    }

    fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("odom_rate_hz", self.odom_rate_hz),
            ("stream_pose_rate_hz", self.stream_pose_rate_hz),
            ("status_period_s", self.status_period_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::config(
                    "baton-mini simulator",
                    format!("{name} = {v} must be positive"),
                ));
            }
        }
        if !(self.init_s.is_finite() && self.init_s >= 0.0) {
            return Err(Error::config("baton-mini simulator", "init_s must be >= 0"));
        }
        Ok(())
    }
}

/// Where the simulator listens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct MiniSimAddrs {
    /// Control and stream.
    pub http: SocketAddr,
    /// Fast odometry.
    pub odom: SocketAddr,
    /// Heartbeat.
    pub heartbeat: SocketAddr,
}

/// What the simulator has done.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MiniSimStats {
    /// Fast-odometry frames written.
    pub odom_frames_sent: u64,
    /// Pose records sent on stream channel 1.
    pub stream_poses_sent: u64,
    /// Status reports sent.
    pub status_reports_sent: u64,
    /// Heartbeats answered.
    pub heartbeats_answered: u64,
    /// The current status byte.
    pub status: u8,
    /// Whether fast odometry is switched on.
    pub odom_on: bool,
    /// Every HTTP request, as `METHOD URI BODY`.
    pub requests: Vec<String>,
}

/// The device's state, shared by the connection tasks.
#[derive(Debug)]
struct State {
    config: MiniSimConfig,
    scenario: Scenario,
    http_port: u16,
    heartbeat_port: u16,
    status: u8,
    init_until: Option<Timestamp>,
    track_t0: Timestamp,
    origin: Pose,
    drift_since: Timestamp,
    drift_dir: Vector3<f64>,
    odom_on: bool,
    rng: SimRng,
    faults: faults::Pending,
    last_t_s: f64,
    stats: MiniSimStats,
}

/// The scenario's T265-style axes (X right, Y up, Z back) to the MINI's (X forward, Y
/// left, Z up).
fn t265_to_mini() -> Isometry3<f64> {
    let m = Matrix3::new(0.0, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m)),
    )
}

/// One pose as the device would report it now.
#[derive(Debug, Clone, Copy)]
struct Reported {
    pose: Pose,
    v: Vector3<f64>,
    w: Vector3<f64>,
    t_s: f64,
}

impl State {
    fn update(&mut self, now: Timestamp) {
        if let Some(u) = self.init_until
            && now >= u
        {
            self.status = STEREO3_RUNNING;
            self.init_until = None;
        }
    }

    /// Enable, reboot or reset: initializing for `init_s`, pose back to identity.
    fn initialize(&mut self, now: Timestamp, restart_scenario: bool) {
        self.status = STEREO3_INITIALIZING;
        self.init_until = Some(now + Duration::from_secs_f64(self.config.init_s));
        if restart_scenario {
            self.track_t0 = now;
            self.origin = Pose::identity();
        } else {
            self.origin = self.truth(now);
        }
        self.drift_since = now;
    }

    fn scenario_t(&self, now: Timestamp) -> f64 {
        if self.config.motion {
            now.secs_since(self.track_t0).max(0.0)
        } else {
            0.0
        }
    }

    fn truth(&self, now: Timestamp) -> Pose {
        let c = t265_to_mini();
        let t = self.scenario_t(now);
        c * self.scenario.pose_at(t) * c.inverse()
    }

    fn report(&mut self, now: Timestamp) -> Reported {
        let c = t265_to_mini();
        let t = self.scenario_t(now);
        let rel = self.origin.inverse() * self.truth(now);
        let drift =
            self.drift_dir * self.config.drift_mps * now.secs_since(self.drift_since).max(0.0);
        let n = self.config.noise_position_m;
        let noise = Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal()) * n;
        let jump = Vector3::new(self.faults.jump_m, 0.0, 0.0);
        let pose = Pose::from_parts(
            Translation3::from(rel.translation.vector + drift + noise + jump),
            rel.rotation,
        );
        let (v, w) = self.scenario.velocity_at(t);
        let back = self.origin.rotation.inverse() * c.rotation;
        let mut t_s = now.as_secs_f64() + self.config.device_time_offset_s;
        if self.faults.repeat_timestamp > 0 {
            self.faults.repeat_timestamp -= 1;
            t_s = self.last_t_s;
        }
        self.last_t_s = t_s;
        Reported {
            pose,
            v: back * v,
            w: back * w,
            t_s,
        }
    }

    fn sending_poses(&self, now: Timestamp) -> bool {
        self.status != 0 && self.faults.stall_until.is_none_or(|u| now >= u)
    }
}

fn floats(p: &Reported) -> ([f32; 3], [f32; 4], [f32; 3], [f32; 3]) {
    let t = p.pose.translation.vector;
    let q = p.pose.rotation;
    (
        [t.x as f32, t.y as f32, t.z as f32],
        [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
        [p.v.x as f32, p.v.y as f32, p.v.z as f32],
        [p.w.x as f32, p.w.y as f32, p.w.z as f32],
    )
}

type Shared = Arc<Mutex<State>>;

fn lock(s: &Shared) -> std::sync::MutexGuard<'_, State> {
    s.lock().unwrap_or_else(|p| p.into_inner())
}

/// What every connection task needs.
#[derive(Clone)]
struct Ctx<K> {
    state: Shared,
    clock: K,
    /// Bumped to close every data connection (a disconnect fault, a reboot, the end).
    generation: watch::Sender<u64>,
}

impl<K> Ctx<K> {
    fn drop_connections(&self) {
        self.generation.send_modify(|g| *g += 1);
    }
}

/// A running simulator; dropping it closes every socket.
pub struct MiniSimulator {
    addrs: MiniSimAddrs,
    state: Shared,
    generation: watch::Sender<u64>,
    tasks: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for MiniSimulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MiniSimulator")
            .field("addrs", &self.addrs)
            .finish()
    }
}

impl Drop for MiniSimulator {
    fn drop(&mut self) {
        self.generation.send_modify(|g| *g += 1);
        for t in &self.tasks {
            t.abort();
        }
    }
}

async fn bind(host: &str, port: u16, what: &str) -> Result<TcpListener> {
    TcpListener::bind((host, port))
        .await
        .map_err(|e| Error::Connection {
            device: format!("baton-mini simulator {what} port"),
            reason: format!("cannot listen on {host}:{port}: {e}"),
        })
}

impl MiniSimulator {
    /// Starts listening; the algorithm is stopped (status 0) unless `start_running`.
    pub async fn start<K: Clock + Clone + 'static>(
        config: MiniSimConfig,
        clock: K,
    ) -> Result<Self> {
        config.validate()?;
        let http = bind(&config.host, config.ports.http, "HTTP").await?;
        let odom = bind(&config.host, config.ports.odom, "fast-odometry").await?;
        let hb = bind(&config.host, config.ports.heartbeat, "heartbeat").await?;
        let local = |l: &TcpListener| {
            l.local_addr()
                .map_err(|e| Error::io("reading the address of", "listener", e))
        };
        let addrs = MiniSimAddrs {
            http: local(&http)?,
            odom: local(&odom)?,
            heartbeat: local(&hb)?,
        };
        let now = clock.now();
        let mut rng = SimRng::new(config.seed, 0x6d69_6e69);
        let drift_dir = Vector3::new(rng.normal(), rng.normal(), rng.normal())
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::x);
        let mut st = State {
            scenario: Scenario::new(config.scenario.clone()),
            http_port: addrs.http.port(),
            heartbeat_port: addrs.heartbeat.port(),
            status: 0,
            init_until: None,
            track_t0: now,
            origin: Pose::identity(),
            drift_since: now,
            drift_dir,
            odom_on: false,
            rng,
            faults: faults::Pending::default(),
            last_t_s: 0.0,
            stats: MiniSimStats::default(),
            config,
        };
        if st.config.start_running {
            st.status = STEREO3_RUNNING;
        }
        let state = Arc::new(Mutex::new(st));
        let (generation, _) = watch::channel(0u64);
        let ctx = Ctx {
            state: state.clone(),
            clock,
            generation: generation.clone(),
        };
        let tasks = vec![
            tokio::spawn(accept_loop(http, ctx.clone(), Link::Http)),
            tokio::spawn(accept_loop(odom, ctx.clone(), Link::Odom)),
            tokio::spawn(accept_loop(hb, ctx, Link::Heartbeat)),
        ];
        Ok(MiniSimulator {
            addrs,
            state,
            generation,
            tasks,
        })
    }

    /// Where it listens.
    pub fn addrs(&self) -> MiniSimAddrs {
        self.addrs
    }

    /// A client configuration pointing at this simulator.
    pub fn client_config(&self) -> MiniConfig {
        MiniConfig {
            host: self.addrs.http.ip().to_string(),
            http_port: self.addrs.http.port(),
            odom_port: self.addrs.odom.port(),
            ..Default::default()
        }
    }

    /// Injects a fault.
    pub fn inject(&self, fault: MiniFault) {
        if matches!(fault, MiniFault::Disconnect) {
            self.generation.send_modify(|g| *g += 1);
            return;
        }
        lock(&self.state).faults.apply(fault);
    }

    /// What it has done so far.
    pub fn stats(&self) -> MiniSimStats {
        let st = lock(&self.state);
        let mut s = st.stats.clone();
        s.status = st.status;
        s.odom_on = st.odom_on;
        s
    }
}

#[derive(Debug, Clone, Copy)]
enum Link {
    Http,
    Odom,
    Heartbeat,
}

async fn accept_loop<K: Clock + Clone + 'static>(l: TcpListener, ctx: Ctx<K>, link: Link) {
    loop {
        let Ok((s, _)) = l.accept().await else {
            continue;
        };
        let _ = s.set_nodelay(true);
        let ctx = ctx.clone();
        match link {
            Link::Http => tokio::spawn(http_server::serve(s, ctx)),
            Link::Odom => tokio::spawn(odom_conn(s, ctx)),
            Link::Heartbeat => tokio::spawn(heartbeat_conn(s, ctx)),
        };
    }
}

/// Applies time-based faults whose start needs the clock (stall, initializing).
fn settle<K: Clock>(st: &mut State, ctx: &Ctx<K>) -> Timestamp {
    let now = ctx.clock.now();
    if let Some(s) = st.faults.stall_for.take() {
        st.faults.stall_until = Some(now + Duration::from_secs_f64(s));
    }
    if let Some(s) = st.faults.initializing_for.take()
        && st.status != 0
    {
        st.status = STEREO3_INITIALIZING;
        st.init_until = Some(now + Duration::from_secs_f64(s));
    }
    st.update(now);
    now
}

async fn odom_conn<K: Clock + Clone + 'static>(mut s: TcpStream, ctx: Ctx<K>) {
    let mut gen_rx = ctx.generation.subscribe();
    let period = Duration::from_secs_f64(1.0 / lock(&ctx.state).config.odom_rate_hz);
    let mut tick = tokio::time::interval(period);
    let mut sink = [0u8; 256];
    loop {
        tokio::select! {
            _ = gen_rx.changed() => return,
            r = s.read(&mut sink) => match r {
                Ok(0) | Err(_) => return,
                Ok(_) => continue,
            },
            _ = tick.tick() => {}
        }
        let bytes = {
            let mut st = lock(&ctx.state);
            let now = settle(&mut st, &ctx);
            if !(st.odom_on && st.sending_poses(now)) {
                continue;
            }
            let p = st.report(now);
            let (position, orientation_xyzw, linear_velocity, angular_velocity) = floats(&p);
            let mut frame = FastOdom {
                position,
                orientation_xyzw,
                linear_velocity,
                angular_velocity,
                t_s: p.t_s,
            }
            .encode();
            st.faults.corrupt(&mut frame);
            let st = &mut *st;
            let mut bytes = st.faults.take_garbage(&mut st.rng);
            bytes.extend_from_slice(&frame);
            bytes
        };
        if s.write_all(&bytes).await.is_err() {
            return;
        }
        lock(&ctx.state).stats.odom_frames_sent += 1;
    }
}

/// Stream channel 1 on an HTTP connection: status reports and pose records until the
/// host sends `Bye` or leaves.
async fn stream_conn<K: Clock + Clone + 'static>(s: TcpStream, ctx: Ctx<K>) {
    let (mut rd, mut wr) = s.into_split();
    let mut gen_rx = ctx.generation.subscribe();
    let (status_period, pose_period) = {
        let st = lock(&ctx.state);
        (
            Duration::from_secs_f64(st.config.status_period_s),
            Duration::from_secs_f64(1.0 / st.config.stream_pose_rate_hz),
        )
    };
    let mut tick = tokio::time::interval(Duration::from_millis(5));
    let mut last_status: Option<(u8, Timestamp)> = None;
    let mut next_pose = ctx.clock.now();
    let mut seq = 0u32;
    let mut heard = Vec::new();
    let mut buf = [0u8; 64];
    loop {
        tokio::select! {
            _ = gen_rx.changed() => return,
            r = rd.read(&mut buf) => match r {
                Ok(0) | Err(_) => return,
                Ok(n) => {
                    heard.extend_from_slice(buf.get(..n).unwrap_or(&[]));
                    if heard.windows(3).any(|w| w == stream::BYE) {
                        return;
                    }
                    continue;
                }
            },
            _ = tick.tick() => {}
        }
        let mut out = Vec::new();
        {
            let mut st = lock(&ctx.state);
            let now = settle(&mut st, &ctx);
            let stalled = st.faults.stall_until.is_some_and(|u| now < u);
            let due = match last_status {
                None => true,
                Some((b, at)) => b != st.status || now.saturating_since(at) >= status_period,
            };
            if due && !stalled {
                seq = seq.wrapping_add(1);
                let ts = now.as_secs_f64() + st.config.device_time_offset_s;
                out.extend(stream::encode_frame(
                    TYPE_SYSTEM_STATE,
                    ts,
                    seq,
                    &[0, 0, 0, st.status],
                ));
                last_status = Some((st.status, now));
                st.stats.status_reports_sent += 1;
            }
            if now >= next_pose && st.sending_poses(now) {
                next_pose = next_pose + pose_period;
                if next_pose < now {
                    next_pose = now + pose_period;
                }
                let p = st.report(now);
                let (position, orientation_xyzw, linear_velocity, angular_velocity) = floats(&p);
                let rec = PoseTwist {
                    position,
                    orientation_xyzw,
                    linear_velocity,
                    angular_velocity,
                };
                seq = seq.wrapping_add(1);
                out.extend(stream::encode_frame(
                    TYPE_POSE_TWIST,
                    p.t_s,
                    seq,
                    &rec.encode(),
                ));
                st.stats.stream_poses_sent += 1;
            }
        }
        if !out.is_empty() && wr.write_all(&out).await.is_err() {
            return;
        }
    }
}

async fn heartbeat_conn<K: Clock + Clone + 'static>(mut s: TcpStream, ctx: Ctx<K>) {
    let mut gen_rx = ctx.generation.subscribe();
    let mut dec = HeartbeatDecoder::new();
    let mut buf = [0u8; 2048];
    let Ok(reply) = heartbeat::encode(HEARTBEAT_JSON) else {
        return;
    };
    loop {
        let n = tokio::select! {
            _ = gen_rx.changed() => return,
            r = s.read(&mut buf) => match r {
                Ok(0) | Err(_) => return,
                Ok(n) => n,
            },
        };
        dec.push(buf.get(..n).unwrap_or(&[]));
        while let Some(body) = dec.next_body() {
            let answer = {
                let mut st = lock(&ctx.state);
                let ok = heartbeat::is_heartbeat(&body) && !st.faults.heartbeat_silent;
                if ok {
                    st.stats.heartbeats_answered += 1;
                }
                ok
            };
            if answer && s.write_all(&reply).await.is_err() {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_axis_change_is_a_proper_rotation_mapping_forward_to_x() {
        let c = t265_to_mini();
        // T265 forward is -Z; MINI forward is +X. T265 up (+Y) is MINI up (+Z).
        let f = c * nalgebra::Point3::new(0.0, 0.0, -1.0);
        assert!((f - nalgebra::Point3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        let u = c * nalgebra::Point3::new(0.0, 1.0, 0.0);
        assert!((u - nalgebra::Point3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
        let l = c * nalgebra::Point3::new(-1.0, 0.0, 0.0);
        assert!((l - nalgebra::Point3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn vendor_ports_shift_and_overflow_is_an_error() {
        let p = MiniPorts::vendor_offset(10000).unwrap();
        assert_eq!((p.http, p.odom, p.heartbeat), (18000, 19994, 16789));
        assert!(MiniPorts::vendor_offset(60000).is_err());
    }
}
