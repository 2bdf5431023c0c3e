//! The controller's side of the protocol, on loopback: what the client is tested against.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use fastumi_core::{Error, Result};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::{TcpListener, TcpStream};
use tokio::task::JoinHandle;

use crate::protocol::{Reply, Request};

// doc:begin sim
/// A simulated controller: two joints that go where they are sent, a motor switch, and a
/// fault to inject (silence).
pub struct TemplateSimulator {
    addr: SocketAddr,
    state: Arc<Mutex<SimState>>,
    silent: Arc<AtomicBool>,
    server: JoinHandle<()>,
}

#[derive(Debug)]
struct SimState {
    enabled: bool,
    q: Vec<f64>,
}

impl TemplateSimulator {
    /// Listens on a free port of 127.0.0.1 with the joints at `q0`.
    pub async fn start(q0: Vec<f64>) -> Result<Self> {
        let listener = TcpListener::bind("127.0.0.1:0")
            .await
            .map_err(|e| Error::io("binding", "127.0.0.1:0", e))?;
        let addr = listener
            .local_addr()
            .map_err(|e| Error::io("reading the address of", "127.0.0.1:0", e))?;
        let state = Arc::new(Mutex::new(SimState {
            enabled: false,
            q: q0,
        }));
        let silent = Arc::new(AtomicBool::new(false));
        let (s, q) = (state.clone(), silent.clone());
        let server = tokio::spawn(async move {
            while let Ok((stream, _)) = listener.accept().await {
                tokio::spawn(serve(stream, s.clone(), q.clone()));
            }
        });
        Ok(TemplateSimulator {
            addr,
            state,
            silent,
            server,
        })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Fault: keep the connection open but answer nothing (`true`) or answer again.
    pub fn set_silent(&self, silent: bool) {
        self.silent.store(silent, Ordering::SeqCst);
    }

    /// The joints now.
    pub fn positions(&self) -> Vec<f64> {
        self.state.lock().map(|s| s.q.clone()).unwrap_or_default()
    }
}

impl Drop for TemplateSimulator {
    fn drop(&mut self) {
        self.server.abort();
    }
}

/// One client: a reply per request line, until it hangs up. Nothing it sends can panic us.
async fn serve(stream: TcpStream, state: Arc<Mutex<SimState>>, silent: Arc<AtomicBool>) {
    let (read, mut write) = stream.into_split();
    let mut lines = BufReader::new(read).lines();
    while let Ok(Some(line)) = lines.next_line().await {
        if silent.load(Ordering::SeqCst) {
            continue;
        }
        let reply = match state.lock() {
            Ok(mut s) => answer(&mut s, Request::parse(&line)),
            Err(_) => Reply::Err(9, "simulator state poisoned".into()),
        };
        let out = format!("{}\n", reply.encode());
        if write.write_all(out.as_bytes()).await.is_err() {
            return;
        }
    }
}

fn answer(s: &mut SimState, request: Option<Request>) -> Reply {
    match request {
        None => Reply::Err(1, "unknown request".into()),
        Some(Request::Enable) => {
            s.enabled = true;
            Reply::Ok
        }
        Some(Request::Disable | Request::Stop) => {
            s.enabled = false;
            Reply::Ok
        }
        Some(Request::State) => Reply::State(s.q.clone()),
        Some(Request::Servo(_)) if !s.enabled => Reply::Err(2, "motors are off".into()),
        Some(Request::Servo(q)) if q.len() != s.q.len() => {
            Reply::Err(3, format!("{} joints, got {}", s.q.len(), q.len()))
        }
        Some(Request::Servo(q)) => {
            s.q = q;
            Reply::Ok
        }
    }
}
// doc:end sim
