//! A client of the openpi policy-server protocol (websocket + msgpack), and the
//! [`Policy`] that runs a remote policy through it.
//!
//! The protocol (openpi's `websocket_policy_server.py` and openpi-client's
//! `websocket_client_policy.py`): on connect the server sends its metadata first, as one
//! binary msgpack frame; then the client sends one binary frame (a msgpack map of the
//! observation) and receives one (a msgpack map with `actions`, shape (horizon, dim)),
//! strictly alternating. numpy arrays travel as maps with bin keys
//! ([`crate::msgpack_numpy`]). On an exception the server sends the Python traceback as a
//! **text** frame and closes with 1011; here that is [`PolicyError::Server`], which the
//! execution loop turns into a fault that stops the arm. A dropped link is
//! [`PolicyError::Connection`]. The client never reconnects on its own: a policy that
//! vanished mid-task is a reason to stop, and [`OpenPiClient::reconnect`] is there for
//! the user who decides otherwise.
//!
//! Plain `ws://` only (no TLS in the default build); an optional `Authorization: Api-Key`
//! header for servers behind an authenticating proxy (the stock server does not check it).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use async_trait::async_trait;
use fastumi_sdk::execution::{Observation, Policy, PolicyOutput};
use futures_util::{SinkExt, StreamExt};
use rmpv::Value;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

use crate::adapter::Adapter;
use crate::error::{PolicyError, Result};
use crate::msgpack_numpy::{NdArray, map_get, pack, unpack};
use crate::stats::{PolicyStats, Readiness};
use crate::worker::LazyWorker;

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// How to reach a server.
#[derive(Debug, Clone)]
pub struct ClientOptions {
    /// Sent as `Authorization: Api-Key <key>` when set.
    pub api_key: Option<String>,
    /// Connecting and reading the metadata frame must finish within this.
    pub connect_timeout: Duration,
}

impl Default for ClientOptions {
    fn default() -> Self {
        ClientOptions {
            api_key: None,
            connect_timeout: Duration::from_secs(5),
        }
    }
}

/// A connection to an openpi-protocol policy server.
pub struct OpenPiClient {
    url: String,
    options: ClientOptions,
    ws: Option<Ws>,
    metadata: Value,
    /// A request was sent and its reply not read (the caller dropped the call).
    in_flight: bool,
}

impl std::fmt::Debug for OpenPiClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenPiClient")
            .field("url", &self.url)
            .field("connected", &self.ws.is_some())
            .field("metadata", &self.metadata)
            .finish()
    }
}

impl OpenPiClient {
    /// Connects to `url` (`ws://host:port[/path]`) and reads the server's metadata frame.
    pub async fn connect(url: &str, options: ClientOptions) -> Result<Self> {
        let mut c = OpenPiClient {
            url: url.to_string(),
            options,
            ws: None,
            metadata: Value::Nil,
            in_flight: false,
        };
        c.reconnect().await?;
        Ok(c)
    }

    /// The server.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The metadata the server sent on connect (often an empty map).
    pub fn metadata(&self) -> &Value {
        &self.metadata
    }

    /// Whether the link is up (false after any error, until [`OpenPiClient::reconnect`]).
    pub fn is_connected(&self) -> bool {
        self.ws.is_some()
    }

    fn lost(&self, reason: impl Into<String>) -> fastumi_sdk::Error {
        PolicyError::Connection {
            url: self.url.clone(),
            reason: reason.into(),
        }
        .into()
    }

    /// Drops the link (if any), connects again and reads the metadata again.
    pub async fn reconnect(&mut self) -> Result<()> {
        if let Some(mut ws) = self.ws.take() {
            let _ = ws.close(None).await;
        }
        self.in_flight = false;
        let mut request = self
            .url
            .as_str()
            .into_client_request()
            .map_err(|e| self.lost(format!("not a websocket URL: {e}")))?;
        if let Some(key) = &self.options.api_key {
            let v = HeaderValue::from_str(&format!("Api-Key {key}"))
                .map_err(|_| PolicyError::config("--api-key", "not a valid header value"))?;
            request.headers_mut().insert("Authorization", v);
        }
        let timeout = self.options.connect_timeout;
        let handshake = async {
            let (mut ws, _) = tokio_tungstenite::connect_async(request)
                .await
                .map_err(|e| self.lost(format!("connect: {e}")))?;
            let first = next_message(&mut ws, &self.url).await?;
            Ok::<_, fastumi_sdk::Error>((ws, first))
        };
        let (ws, first) = tokio::time::timeout(timeout, handshake)
            .await
            .map_err(|_| PolicyError::Timeout {
                op: format!("connecting to {} and reading its metadata", self.url),
                after: timeout,
            })??;
        self.metadata = match first {
            Reply::Binary(b) => unpack(&b).map_err(|d| PolicyError::Malformed {
                url: self.url.clone(),
                detail: format!("metadata frame: {d}"),
            })?,
            Reply::Text(t) => {
                return Err(PolicyError::Server {
                    url: self.url.clone(),
                    message: t,
                }
                .into());
            }
        };
        self.ws = Some(ws);
        Ok(())
    }

    /// Sends one observation (a msgpack map) and returns the reply map.
    pub async fn infer(&mut self, observation: &Value) -> Result<Value> {
        self.infer_bytes(pack(observation)).await
    }

    /// Sends one already-encoded observation and returns the reply map.
    pub async fn infer_bytes(&mut self, observation: Vec<u8>) -> Result<Value> {
        if self.in_flight {
            self.ws = None;
            return Err(PolicyError::OutOfStep {
                url: self.url.clone(),
            }
            .into());
        }
        let url = self.url.clone();
        if self.ws.is_none() {
            return Err(
                self.lost("not connected (an earlier error closed the link; reconnect to go on)")
            );
        }
        let Some(ws) = self.ws.as_mut() else {
            return Err(self.lost("not connected"));
        };
        self.in_flight = true;
        let result = async {
            ws.send(Message::Binary(observation.into()))
                .await
                .map_err(|e| {
                    fastumi_sdk::Error::from(PolicyError::Connection {
                        url: url.clone(),
                        reason: format!("send: {e}"),
                    })
                })?;
            next_message(ws, &url).await
        }
        .await;
        self.in_flight = false;
        let reply = match result {
            Ok(Reply::Binary(b)) => b,
            Ok(Reply::Text(message)) => {
                self.ws = None;
                return Err(PolicyError::Server { url, message }.into());
            }
            Err(e) => {
                self.ws = None;
                return Err(e);
            }
        };
        let v = unpack(&reply).map_err(|d| PolicyError::Malformed {
            url: url.clone(),
            detail: d,
        })?;
        if !matches!(v, Value::Map(_)) {
            return Err(PolicyError::Malformed {
                url,
                detail: "the reply is not a map".into(),
            }
            .into());
        }
        Ok(v)
    }
}

enum Reply {
    Binary(Vec<u8>),
    Text(String),
}

/// The next data frame; control frames are handled by tungstenite (pings answered).
async fn next_message(ws: &mut Ws, url: &str) -> Result<Reply> {
    let lost = |reason: String| -> fastumi_sdk::Error {
        PolicyError::Connection {
            url: url.to_string(),
            reason,
        }
        .into()
    };
    loop {
        match ws.next().await {
            Some(Ok(Message::Binary(b))) => return Ok(Reply::Binary(b.to_vec())),
            Some(Ok(Message::Text(t))) => return Ok(Reply::Text(t.to_string())),
            Some(Ok(Message::Close(frame))) => {
                return Err(lost(match frame {
                    Some(f) => format!(
                        "closed by the server (code {}, {:?})",
                        u16::from(f.code),
                        f.reason.as_str()
                    ),
                    None => "closed by the server".into(),
                }));
            }
            Some(Ok(_)) => continue,
            Some(Err(e)) => return Err(lost(format!("the link dropped: {e}"))),
            None => return Err(lost("the link dropped".into())),
        }
    }
}

/// The observation map for `inputs`: str keys, arrays as numpy maps, the prompt as str.
pub fn observation_value(adapter: &mut Adapter, obs: &Observation) -> Result<Value> {
    let inputs = adapter.inputs(obs)?;
    let mut entries = Vec::new();
    for (key, a) in [inputs.state, inputs.image].into_iter().flatten() {
        entries.push((Value::from(key.as_str()), a.to_value()));
    }
    if let Some(p) = &adapter.spec().prompt {
        entries.push((Value::from(p.key.as_str()), Value::from(p.text.as_str())));
    }
    Ok(Value::Map(entries))
}

/// A remote policy: each inference sends the adapted observation to an openpi server and
/// turns its `actions` into a chunk.
pub struct OpenPiPolicy {
    client: OpenPiClient,
    adapter: Arc<Mutex<Adapter>>,
    stats: PolicyStats,
    readiness: Readiness,
    worker: LazyWorker,
}

impl std::fmt::Debug for OpenPiPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenPiPolicy")
            .field("client", &self.client)
            .finish()
    }
}

impl OpenPiPolicy {
    /// A policy over a connected client.
    pub fn new(client: OpenPiClient, adapter: Adapter) -> Self {
        let stats = PolicyStats::default();
        OpenPiPolicy {
            client,
            adapter: Arc::new(Mutex::new(adapter)),
            readiness: Readiness::counting(stats.clone()),
            stats,
            worker: LazyWorker::default(),
        }
    }

    /// Inference counts and latencies, shared with whoever holds a clone.
    pub fn stats(&self) -> PolicyStats {
        self.stats.clone()
    }

    /// The client (to reconnect, or read the metadata).
    pub fn client_mut(&mut self) -> &mut OpenPiClient {
        &mut self.client
    }
}

#[async_trait]
impl Policy for OpenPiPolicy {
    async fn infer(&mut self, observation: &Observation) -> fastumi_sdk::Result<PolicyOutput> {
        let t0 = Instant::now();
        // Cropping a full-size frame and packing it is CPU work: on the low-priority
        // inference thread, off the runtime the control loop runs on.
        let adapter = self.adapter.clone();
        let obs = observation.clone();
        let encoded = self
            .worker
            .get()?
            .run(move || {
                let mut a = adapter
                    .lock()
                    .map_err(|_| PolicyError::Inference("the adapter lock was poisoned".into()))?;
                observation_value(&mut a, &obs).map(|v| pack(&v))
            })
            .await?;
        let bytes = match self.readiness.check(observation, encoded)? {
            Some(b) => b,
            None => return Ok(PolicyOutput::Chunk(Readiness::empty_chunk(observation))),
        };
        let reply = self.client.infer_bytes(bytes).await?;
        let adapter = self
            .adapter
            .lock()
            .map_err(|_| PolicyError::Inference("the adapter lock was poisoned".into()))?;
        let key = &adapter.spec().action.key;
        let actions = map_get(&reply, key).ok_or_else(|| PolicyError::Malformed {
            url: self.client.url().to_string(),
            detail: format!("the reply has no {key:?}"),
        })?;
        let array = NdArray::from_value(actions)
            .map_err(|d| PolicyError::Malformed {
                url: self.client.url().to_string(),
                detail: format!("{key:?}: {d}"),
            })?
            .ok_or_else(|| PolicyError::Malformed {
                url: self.client.url().to_string(),
                detail: format!("{key:?} is not a numpy array"),
            })?;
        let chunk = adapter.chunk(observation, &array.to_f64(), &array.shape)?;
        self.stats.record(t0.elapsed());
        Ok(PolicyOutput::Chunk(chunk))
    }
}
