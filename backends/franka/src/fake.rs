//! A minimal FCI v10 server built on franka-rs's public wire types (`franka::wire`), for the
//! faults franka-sim cannot produce: a malformed state datagram and a late one.
//!
//! It answers `Connect` and `GetRobotModel` on TCP and streams idle robot states on UDP at
//! about 1 kHz (host-timed). It is not a robot: it answers no motion commands, so it tests
//! connecting and reading only. Faults are injected while a client is connected.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fastumi_core::device::ArmModel;
use fastumi_core::{Error, Result};
use franka::wire::HeaderLayout;
use franka::wire::robot::{Command, RobotMode as WireRobotMode, RobotState as WireRobotState};
use zerocopy::IntoBytes;
use zerocopy::little_endian::{F32, U64};

/// FR3 position-based velocity limit constants (deceleration limit rad/s^2, velocity offset
/// rad/s) per joint, which franka-rs reads from the URDF the robot serves: Franka's published
/// FR3 values.
const POSITION_BASED_LIMITS: [(f64, f64); 7] = [
    (6.0, 0.30),
    (2.585, 0.20),
    (6.0, 0.20),
    (2.585, 0.30),
    (6.0, 0.35),
    (6.0, 0.35),
    (6.0, 0.35),
];

/// The URDF the fake serves: the model's joints with their limits and FR3's position-based
/// velocity limits (franka-rs needs both to connect).
fn served_urdf(model: &ArmModel) -> String {
    let mut s = String::from("<?xml version=\"1.0\"?>\n<robot name=\"fr3\">\n");
    for (i, (name, l)) in model.joint_names.iter().zip(&model.limits).enumerate() {
        let (decel, offset) = POSITION_BASED_LIMITS.get(i).copied().unwrap_or((6.0, 0.35));
        s.push_str(&format!(
            "  <joint name=\"{name}\" type=\"revolute\">\n    <limit lower=\"{}\" upper=\"{}\" velocity=\"{}\" effort=\"87\"/>\n    <position_based_velocity_limits deceleration_limit=\"{decel}\" velocity_offset=\"{offset}\"/>\n  </joint>\n",
            l.position_min, l.position_max, l.velocity
        ));
    }
    s.push_str("</robot>\n");
    s
}

#[derive(Debug)]
struct Inner {
    stop: AtomicBool,
    /// States are not sent while this is in the future.
    paused_until: Mutex<Option<Instant>>,
    /// The next datagram is cut to this many bytes.
    truncate_next: Mutex<Option<usize>>,
    client_udp: Mutex<Option<SocketAddr>>,
    message_id: AtomicU64,
    sent: AtomicU64,
    q: [f64; 7],
}

/// The fake robot; stops when dropped.
#[derive(Debug)]
pub struct FakeFci {
    addr: SocketAddr,
    inner: Arc<Inner>,
}

impl FakeFci {
    /// Listens on 127.0.0.1 (a free port) and reports joints `q` at rest.
    pub fn start(model: &ArmModel, q: [f64; 7]) -> Result<Self> {
        let listener = TcpListener::bind("127.0.0.1:0")
            .map_err(|e| Error::io("binding", "127.0.0.1:0 for the fake FCI", e))?;
        let addr = listener
            .local_addr()
            .map_err(|e| Error::io("reading the address of", "the fake FCI", e))?;
        let udp = UdpSocket::bind("127.0.0.1:0")
            .map_err(|e| Error::io("binding", "a UDP socket for the fake FCI", e))?;
        let inner = Arc::new(Inner {
            stop: AtomicBool::new(false),
            paused_until: Mutex::new(None),
            truncate_next: Mutex::new(None),
            client_udp: Mutex::new(None),
            message_id: AtomicU64::new(1),
            sent: AtomicU64::new(0),
            q,
        });
        let urdf = served_urdf(model);
        let tcp_inner = inner.clone();
        std::thread::spawn(move || serve_tcp(listener, &tcp_inner, &urdf));
        let udp_inner = inner.clone();
        std::thread::spawn(move || stream_states(udp, &udp_inner));
        Ok(FakeFci { addr, inner })
    }

    /// `127.0.0.1:port`.
    pub fn address(&self) -> String {
        self.addr.to_string()
    }

    /// State datagrams sent so far.
    pub fn states_sent(&self) -> u64 {
        self.inner.sent.load(Ordering::Relaxed)
    }

    /// Sends nothing for `d`, socket open: the next state comes late.
    pub fn pause_states(&self, d: Duration) {
        *lock(&self.inner.paused_until) = Some(Instant::now() + d);
    }

    /// Cuts the next state datagram to `len` bytes.
    pub fn truncate_next_state(&self, len: usize) {
        *lock(&self.inner.truncate_next) = Some(len);
    }
}

impl Drop for FakeFci {
    fn drop(&mut self) {
        self.inner.stop.store(true, Ordering::Relaxed);
        // Wake the accept loop.
        let _ = TcpStream::connect_timeout(&self.addr, Duration::from_millis(100));
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn serve_tcp(listener: TcpListener, inner: &Inner, urdf: &str) {
    for stream in listener.incoming() {
        if inner.stop.load(Ordering::Relaxed) {
            return;
        }
        let Ok(mut stream) = stream else { continue };
        let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
        serve_connection(&mut stream, inner, urdf);
    }
}

fn serve_connection(stream: &mut TcpStream, inner: &Inner, urdf: &str) {
    let layout = HeaderLayout::Robot;
    let mut header = vec![0u8; layout.header_len()];
    while !inner.stop.load(Ordering::Relaxed) {
        match read_full(stream, &mut header, inner) {
            Some(true) => {}
            Some(false) => continue,
            None => return,
        }
        let Some((command, command_id, size)) = layout.decode_header(&header) else {
            return;
        };
        let mut payload = vec![0u8; (size as usize).saturating_sub(header.len())];
        if !payload.is_empty() && read_full(stream, &mut payload, inner) != Some(true) {
            return;
        }
        let reply: Vec<u8> = if command == Command::Connect.to_u32() {
            if let Some(port) = payload.get(2..4) {
                let port = u16::from_le_bytes([port[0], port[1]]);
                *lock(&inner.client_udp) = Some(SocketAddr::from(([127, 0, 0, 1], port)));
            }
            let mut r = vec![0u8]; // kSuccess
            r.extend_from_slice(&franka::wire::ROBOT_VERSION.to_le_bytes());
            r
        } else if command == Command::GetRobotModel.to_u32() {
            let mut r = vec![0u8];
            r.extend_from_slice(urdf.as_bytes());
            r
        } else {
            // Not a robot: other commands get no answer.
            continue;
        };
        let mut message = layout.encode_header(command, command_id, reply.len());
        message.extend_from_slice(&reply);
        if stream.write_all(&message).is_err() {
            return;
        }
    }
}

/// `Some(true)` filled, `Some(false)` nothing arrived yet, `None` closed.
fn read_full(stream: &mut TcpStream, buf: &mut [u8], inner: &Inner) -> Option<bool> {
    let mut filled = 0;
    while filled < buf.len() {
        if inner.stop.load(Ordering::Relaxed) {
            return None;
        }
        match stream.read(&mut buf[filled..]) {
            Ok(0) => return None,
            Ok(n) => filled += n,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if filled == 0 {
                    return Some(false);
                }
            }
            Err(_) => return None,
        }
    }
    Some(true)
}

fn stream_states(udp: UdpSocket, inner: &Inner) {
    let mut state = WireRobotState::default();
    state.robot_mode = WireRobotMode::Idle.to_u8();
    state.q = inner.q.map(|v| F32::new(v as f32));
    state.q_d = state.q;
    let mut next = Instant::now();
    while !inner.stop.load(Ordering::Relaxed) {
        next += Duration::from_millis(1);
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
        let paused = lock(&inner.paused_until).is_some_and(|t| Instant::now() < t);
        let Some(client) = *lock(&inner.client_udp) else {
            continue;
        };
        if paused {
            continue;
        }
        let id = inner.message_id.fetch_add(1, Ordering::Relaxed);
        state.message_id = U64::new(id);
        let bytes = state.as_bytes();
        let len = lock(&inner.truncate_next).take().unwrap_or(bytes.len());
        let _ = udp.send_to(&bytes[..len.min(bytes.len())], client);
        inner.sent.fetch_add(1, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_served_urdf_names_every_joint_with_position_based_limits() {
        let model = ArmModel::from_urdf(
            "two",
            r#"<robot name="r"><link name="a"/><link name="b"/>
              <joint name="fr3_joint1" type="revolute"><parent link="a"/><child link="b"/>
              <limit lower="-1" upper="1" velocity="2" effort="1"/></joint></robot>"#,
            "b",
            &[(10.0, 5000.0)],
        )
        .unwrap();
        let urdf = served_urdf(&model);
        assert!(urdf.contains("name=\"fr3_joint1\""), "{urdf}");
        assert!(urdf.contains("deceleration_limit=\"6\""), "{urdf}");
    }
}
