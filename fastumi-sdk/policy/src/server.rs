//! A minimal openpi-protocol policy server on loopback, for tests, benchmarks and trying
//! `fastumi run` without a GPU: metadata first, then one reply per observation, the error
//! path as openpi's (a text frame, then close 1011). It also has a bare echo mode, the
//! baseline of the round-trip benchmark. Binds 127.0.0.1 unless told otherwise.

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

/// Serves the openpi protocol on 127.0.0.1 (an ephemeral port): `metadata` on connect,
/// then `handler`'s reply to each observation. Connections are served one at a time.
pub async fn serve_openpi(
    metadata: Value,
    handler: impl FnMut(&Value) -> ServerReply + Send + 'static,
) -> std::io::Result<LoopbackServer> {
    serve(Some(metadata), Some(Box::new(handler))).await
}

/// A bare websocket echo server on 127.0.0.1: each binary frame comes back as it was.
pub async fn serve_echo() -> std::io::Result<LoopbackServer> {
    serve(None, None).await
}

async fn serve(
    metadata: Option<Value>,
    handler: Option<Handler>,
) -> std::io::Result<LoopbackServer> {
    let listener = TcpListener::bind(("127.0.0.1", 0)).await?;
    let addr = listener.local_addr()?;
    let headers = Arc::new(Mutex::new(Vec::new()));
    let seen = headers.clone();
    let task = tokio::spawn(async move {
        let mut handler = handler;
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
                let Some(h) = handler.as_mut() else {
                    if ws.send(Message::Binary(bytes)).await.is_err() {
                        break;
                    }
                    continue;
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
