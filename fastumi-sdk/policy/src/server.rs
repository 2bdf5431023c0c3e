//! A minimal openpi-protocol policy server on loopback, for tests, benchmarks and trying
//! `fastumi run` without a GPU: metadata first, then one reply per observation, the error
//! path as openpi's (a text frame, then close 1011). It also has bare modes (echo, and a
//! fixed reply of the openpi reply's size), the baselines of the round-trip benchmark. Binds 127.0.0.1 unless told otherwise.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

use futures_util::{SinkExt, StreamExt};
use rmpv::Value;
use tokio::net::TcpListener;
use tokio::task::JoinHandle;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;

use crate::msgpack_numpy::{pack, unpack};

/// What the server does with one observation.
#[derive(Debug, Clone)]
pub enum ServerReply {
    /// Answer with this map.
    Value(Value),
    /// openpi's error path: the text (a traceback) as a text frame, then close 1011.
    Error(String),
    /// Close the TCP connection without a word.
    Drop,
    /// Never answer (the connection stays open).
    Stall,
}

/// A running loopback server.
#[derive(Debug)]
pub struct LoopbackServer {
    addr: SocketAddr,
    task: JoinHandle<()>,
    headers: Arc<Mutex<Vec<(String, String)>>>,
}

impl LoopbackServer {
    /// `ws://127.0.0.1:PORT`.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// The HTTP headers of the last handshake (lowercase names).
    pub fn last_headers(&self) -> Vec<(String, String)> {
        self.headers.lock().map(|h| h.clone()).unwrap_or_default()
    }
}

impl Drop for LoopbackServer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

type Handler = Box<dyn FnMut(&Value) -> ServerReply + Send>;

/// What the server answers a binary frame with.
enum Mode {
    /// The frame itself.
    Echo,
    /// These bytes, whatever came in (no decoding).
    Fixed(Vec<u8>),
    /// The openpi protocol.
    OpenPi(Handler),
}

/// Serves the openpi protocol on 127.0.0.1 (an ephemeral port): `metadata` on connect,
/// then `handler`'s reply to each observation. Connections are served one at a time.
pub async fn serve_openpi(
    metadata: Value,
    handler: impl FnMut(&Value) -> ServerReply + Send + 'static,
) -> std::io::Result<LoopbackServer> {
    serve(Some(metadata), Mode::OpenPi(Box::new(handler))).await
}

/// A bare websocket echo server on 127.0.0.1: each binary frame comes back as it was.
pub async fn serve_echo() -> std::io::Result<LoopbackServer> {
    serve(None, Mode::Echo).await
}

/// A bare websocket server on 127.0.0.1 that answers each binary frame with `reply`, as
/// is, without decoding either: with the openpi request's bytes in and its reply's bytes
/// out, the size-matched baseline of a round trip.
pub async fn serve_fixed_reply(reply: Vec<u8>) -> std::io::Result<LoopbackServer> {
    serve(None, Mode::Fixed(reply)).await
}

async fn serve(metadata: Option<Value>, mode: Mode) -> std::io::Result<LoopbackServer> {
    let listener = TcpListener::bind(("127.0.0.1", 0)).await?;
    let addr = listener.local_addr()?;
    let headers = Arc::new(Mutex::new(Vec::new()));
    let seen = headers.clone();
    let task = tokio::spawn(async move {
        let mut mode = mode;
        while let Ok((tcp, _)) = listener.accept().await {
            let _ = tcp.set_nodelay(true);
            let seen = seen.clone();
            let record = move |req: &Request, resp: Response| {
                if let Ok(mut h) = seen.lock() {
                    *h = req
                        .headers()
                        .iter()
                        .map(|(k, v)| {
                            (k.as_str().to_string(), v.to_str().unwrap_or("").to_string())
                        })
                        .collect();
                }
                Ok::<_, ErrorResponse>(resp)
            };
            let Ok(mut ws) = tokio_tungstenite::accept_hdr_async(tcp, record).await else {
                continue;
            };
            if let Some(m) = &metadata
                && ws.send(Message::Binary(pack(m).into())).await.is_err()
            {
                continue;
            }
            while let Some(Ok(msg)) = ws.next().await {
                let Message::Binary(bytes) = msg else {
                    continue;
                };
                let h = match &mut mode {
                    Mode::Echo => {
                        if ws.send(Message::Binary(bytes)).await.is_err() {
                            break;
                        }
                        continue;
                    }
                    Mode::Fixed(reply) => {
                        if ws
                            .send(Message::Binary(reply.clone().into()))
                            .await
                            .is_err()
                        {
                            break;
                        }
                        continue;
                    }
                    Mode::OpenPi(h) => h,
                };
                let reply = match unpack(&bytes) {
                    Ok(obs) => h(&obs),
                    Err(e) => ServerReply::Error(format!("Traceback: cannot unpack: {e}")),
                };
                match reply {
                    ServerReply::Value(v) => {
                        if ws.send(Message::Binary(pack(&v).into())).await.is_err() {
                            break;
                        }
                    }
                    ServerReply::Error(text) => {
                        let _ = ws.send(Message::Text(text.into())).await;
                        let _ = ws
                            .close(Some(CloseFrame {
                                code: CloseCode::Error,
                                reason: "Internal server error".into(),
                            }))
                            .await;
                        break;
                    }
                    ServerReply::Drop => break,
                    ServerReply::Stall => {
                        // Hold the connection open and read nothing more.
                        std::future::pending::<()>().await;
                    }
                }
            }
        }
    });
    Ok(LoopbackServer {
        addr,
        task,
        headers,
    })
}
