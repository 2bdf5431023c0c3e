//! The simulator's Modbus RTU face: a tokio-modbus service, served over TCP (as the UR tool
//! forwarder carries it) or on a serial port / pty.

use std::future::Future;
use std::io;
use std::net::SocketAddr;

use tokio::net::TcpListener;
use tokio_modbus::prelude::{ExceptionCode, Request, Response, SlaveRequest};
use tokio_modbus::server::Service;

use super::RobotiqSim;
use crate::registers::{ACTION_REGISTER, BLOCK_LEN, STATUS_REGISTER};

/// The simulated gripper as a Modbus service (slave id from its settings).
#[derive(Debug, Clone)]
pub struct RobotiqModbusService {
    sim: RobotiqSim,
    slave_id: u8,
}

impl RobotiqModbusService {
    /// A service answering for `sim`.
    pub fn new(sim: RobotiqSim) -> Self {
        let slave_id = sim.settings().slave_id;
        RobotiqModbusService { sim, slave_id }
    }

    /// The offset into a 3-register block starting at `base`, when `[addr, addr + n)` fits.
    fn offset(base: u16, addr: u16, n: usize) -> Option<usize> {
        let off = usize::from(addr.checked_sub(base)?);
        (n >= 1 && off + n <= usize::from(BLOCK_LEN)).then_some(off)
    }

    fn read(&self, addr: u16, n: u16) -> Result<Vec<u16>, ExceptionCode> {
        let n = usize::from(n);
        let block = if let Some(off) = Self::offset(STATUS_REGISTER, addr, n) {
            (self.sim.status().to_registers(), off)
        } else if let Some(off) = Self::offset(ACTION_REGISTER, addr, n) {
            (self.sim.action_registers(), off)
        } else {
            return Err(ExceptionCode::IllegalDataAddress);
        };
        let (regs, off) = block;
        regs.get(off..off + n)
            .map(<[u16]>::to_vec)
            .ok_or(ExceptionCode::IllegalDataAddress)
    }

    fn write(&self, addr: u16, words: &[u16]) -> Result<(), ExceptionCode> {
        let off = Self::offset(ACTION_REGISTER, addr, words.len())
            .ok_or(ExceptionCode::IllegalDataAddress)?;
        self.sim.write_registers(off, words);
        Ok(())
    }

    fn answer(&self, request: Request<'static>) -> Result<Response, ExceptionCode> {
        match request {
            Request::ReadInputRegisters(a, n) => self.read(a, n).map(Response::ReadInputRegisters),
            Request::ReadHoldingRegisters(a, n) => {
                self.read(a, n).map(Response::ReadHoldingRegisters)
            }
            Request::WriteMultipleRegisters(a, words) => {
                self.write(a, &words)?;
                Ok(Response::WriteMultipleRegisters(a, words.len() as u16))
            }
            Request::WriteSingleRegister(a, w) => {
                self.write(a, &[w])?;
                Ok(Response::WriteSingleRegister(a, w))
            }
            // The manual: the gripper executes the write, then returns the read.
            Request::ReadWriteMultipleRegisters(ra, rn, wa, words) => {
                self.read(ra, rn)?;
                self.write(wa, &words)?;
                self.read(ra, rn).map(Response::ReadWriteMultipleRegisters)
            }
            _ => Err(ExceptionCode::IllegalFunction),
        }
    }
}

impl Service for RobotiqModbusService {
    type Request = SlaveRequest<'static>;
    type Response = Option<Response>;
    type Exception = ExceptionCode;
    type Future = std::pin::Pin<
        Box<dyn Future<Output = Result<Self::Response, Self::Exception>> + Send + 'static>,
    >;

    fn call(&self, req: Self::Request) -> Self::Future {
        // Other ids on the bus are not ours: a slave stays silent.
        if req.slave != self.slave_id || !self.sim.begin_request() {
            return Box::pin(std::future::ready(Ok(None)));
        }
        let answer = self.answer(req.request).map(Some);
        let delay = self.sim.reply_delay();
        Box::pin(async move {
            if !delay.is_zero() {
                tokio::time::sleep(delay).await;
            }
            answer
        })
    }
}

/// The simulated gripper on another simulator's RTU bus (an xArm simulator's tool RS-485,
/// `XArmSimulator::attach_tool_slave`): requests and replies are bare RTU frames (slave id,
/// function, data; the carrier handles the CRC), at 115 200 baud. `set_silent` makes it
/// answer nothing; a reply delay does not apply here (the carrier's reply is synchronous).
impl fastumi_core::device::RtuSlave for RobotiqModbusService {
    fn slave_id(&self) -> u8 {
        self.slave_id
    }

    fn baud_rate(&self) -> u32 {
        crate::registers::DEFAULT_BAUD_RATE
    }

    fn answer(&self, frame: &[u8]) -> Option<Vec<u8>> {
        let (&slave, pdu) = frame.split_first()?;
        if slave != self.slave_id || !self.sim.begin_request() {
            return None;
        }
        let function = *pdu.first()?;
        let reply = match decode_request(pdu) {
            Some(request) => self.answer(request),
            None if matches!(function, 0x03 | 0x04 | 0x06 | 0x10 | 0x17) => {
                Err(ExceptionCode::IllegalDataValue)
            }
            None => Err(ExceptionCode::IllegalFunction),
        };
        let mut out = vec![slave];
        match reply {
            Ok(response) => out.extend(encode_response(function, &response)?),
            Err(code) => out.extend([function | 0x80, u8::from(code)]),
        }
        Some(out)
    }
}

/// The request in a bare PDU, for the functions the simulator serves.
fn decode_request(pdu: &[u8]) -> Option<Request<'static>> {
    let word = |i: usize| Some(u16::from_be_bytes([*pdu.get(i)?, *pdu.get(i + 1)?]));
    let words = |from: usize, n: u16| -> Option<Vec<u16>> {
        (0..usize::from(n)).map(|k| word(from + 2 * k)).collect()
    };
    match *pdu.first()? {
        0x03 => Some(Request::ReadHoldingRegisters(word(1)?, word(3)?)),
        0x04 => Some(Request::ReadInputRegisters(word(1)?, word(3)?)),
        0x06 => Some(Request::WriteSingleRegister(word(1)?, word(3)?)),
        0x10 => {
            let (addr, n) = (word(1)?, word(3)?);
            (usize::from(*pdu.get(5)?) == 2 * usize::from(n)
                && pdu.len() == 6 + 2 * usize::from(n))
            .then_some(())?;
            Some(Request::WriteMultipleRegisters(addr, words(6, n)?.into()))
        }
        0x17 => {
            let (ra, rn, wa, wn) = (word(1)?, word(3)?, word(5)?, word(7)?);
            (usize::from(*pdu.get(9)?) == 2 * usize::from(wn)).then_some(())?;
            Some(Request::ReadWriteMultipleRegisters(
                ra,
                rn,
                wa,
                words(10, wn)?.into(),
            ))
        }
        _ => None,
    }
}

/// The PDU of a response to `function`.
fn encode_response(function: u8, response: &Response) -> Option<Vec<u8>> {
    let registers = |words: &[u16]| {
        let mut p = vec![function, u8::try_from(words.len() * 2).ok()?];
        for w in words {
            p.extend_from_slice(&w.to_be_bytes());
        }
        Some(p)
    };
    let echo = |a: u16, b: u16| {
        let mut p = vec![function];
        p.extend_from_slice(&a.to_be_bytes());
        p.extend_from_slice(&b.to_be_bytes());
        Some(p)
    };
    match response {
        Response::ReadHoldingRegisters(w)
        | Response::ReadInputRegisters(w)
        | Response::ReadWriteMultipleRegisters(w) => registers(w),
        Response::WriteSingleRegister(a, v) => echo(*a, *v),
        Response::WriteMultipleRegisters(a, n) => echo(*a, *n),
        _ => None,
    }
}

/// Serves `sim` as Modbus RTU over TCP on `listener` (one task per client) until `stop`.
pub async fn serve_rtu_tcp(
    listener: TcpListener,
    sim: RobotiqSim,
    stop: impl Future<Output = ()> + Send + Sync + 'static,
) -> io::Result<()> {
    let service = RobotiqModbusService::new(sim);
    let on_connected = move |stream: tokio::net::TcpStream, _peer: SocketAddr| {
        let service = service.clone();
        async move {
            let _ = stream.set_nodelay(true);
            Ok(Some((service, stream)))
        }
    };
    let server = tokio_modbus::server::rtu_over_tcp::Server::new(listener);
    server
        .serve_until(
            &on_connected,
            |e| tracing::debug!("robotiq sim: RTU client dropped: {e}"),
            stop,
        )
        .await
        .map(|_| ())
}

/// Serves `sim` as Modbus RTU on a serial port (or one end of
/// `tokio_serial::SerialStream::pair()`) until `stop`.
pub async fn serve_rtu_serial(
    port: tokio_serial::SerialStream,
    sim: RobotiqSim,
    stop: impl Future<Output = ()> + Send + Sync + 'static,
) -> io::Result<()> {
    tokio_modbus::server::rtu::Server::new(port)
        .serve_until(RobotiqModbusService::new(sim), stop)
        .await
        .map(|_| ())
}

/// The simulator served as Modbus RTU on a pseudo-terminal: open [`path`](Self::path) as
/// a serial port (any speed, 8N1) and talk to the gripper as on an RS-485 adapter. Serves
/// until dropped. Unix only (a pty pair).
#[derive(Debug)]
pub struct PtyServer {
    path: String,
    // The far end stays open while served, so a client's close never hangs up the pty.
    _far_end: tokio_serial::SerialStream,
    task: tokio::task::JoinHandle<()>,
}

impl PtyServer {
    /// Opens a pty pair and serves `sim` on one end (needs a Tokio runtime).
    pub fn start(sim: RobotiqSim) -> io::Result<Self> {
        let (served, far_end) = tokio_serial::SerialStream::pair()?;
        let path = tokio_serial::SerialPort::name(&far_end)
            .ok_or_else(|| io::Error::other("the pseudo-terminal has no name to open it by"))?;
        let task = tokio::spawn(async move {
            if let Err(e) = serve_rtu_serial(served, sim, std::future::pending()).await {
                tracing::warn!("robotiq sim: serving the pty ended: {e}");
            }
        });
        Ok(PtyServer {
            path,
            _far_end: far_end,
            task,
        })
    }

    /// The device path a client opens, e.g. `/dev/pts/3`.
    pub fn path(&self) -> &str {
        &self.path
    }
}

impl Drop for PtyServer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use fastumi_core::device::RtuSlave;
    use fastumi_sdk::sim::SimRng;

    use super::*;
    use crate::sim::RobotiqSimSettings;

    fn service() -> RobotiqModbusService {
        let clock: Arc<dyn fastumi_core::Clock> = Arc::new(fastumi_core::MonotonicClock::new());
        RobotiqModbusService::new(RobotiqSim::new(RobotiqSimSettings::fast(), clock))
    }

    #[test]
    fn bare_frames_are_answered_like_the_rtu_service() {
        let s = service();
        // Status: 3 input registers at 0x07D0.
        let r = RtuSlave::answer(&s, &[9, 4, 0x07, 0xD0, 0, 3]).unwrap();
        assert_eq!(&r[..3], &[9, 4, 6]);
        assert_eq!(r.len(), 9);
        // A write echoes address and count.
        let w = RtuSlave::answer(&s, &[9, 0x10, 0x03, 0xE8, 0, 3, 6, 1, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(w, [9, 0x10, 0x03, 0xE8, 0, 3]);
        // Exceptions: a register outside the map, a function not served, a short frame.
        assert_eq!(
            RtuSlave::answer(&s, &[9, 4, 0, 0, 0, 1]).unwrap(),
            [9, 0x84, 2]
        );
        assert_eq!(
            RtuSlave::answer(&s, &[9, 5, 0, 0, 0xFF, 0]).unwrap(),
            [9, 0x85, 1]
        );
        assert_eq!(
            RtuSlave::answer(&s, &[9, 0x10, 0x03, 0xE8, 0, 3]).unwrap(),
            [9, 0x90, 3]
        );
        // Another slave id, and silence, get nothing.
        assert_eq!(RtuSlave::answer(&s, &[8, 4, 0x07, 0xD0, 0, 3]), None);
        s.sim.set_silent(true);
        assert_eq!(RtuSlave::answer(&s, &[9, 4, 0x07, 0xD0, 0, 3]), None);
    }

    #[test]
    fn random_frames_never_panic() {
        let s = service();
        let mut rng = SimRng::new(7, 1);
        for _ in 0..5000 {
            let n = (rng.next_u64() % 16) as usize;
            let mut f: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
            if let Some(id) = f.first_mut() {
                *id = 9;
            }
            if let Some(reply) = RtuSlave::answer(&s, &f) {
                assert_eq!(reply.first(), Some(&9));
            }
        }
    }
}
