//! The control port: one HTTP/1.0 request per TCP connection, JSON replies, `errCode` on
//! PUT. Free functions over a [`MiniConfig`], so the client and tools share them.

use std::collections::BTreeMap;
use std::future::Future;
use std::time::Duration;

use fastumi_core::Clock;
use serde::Serialize;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::config::MiniConfig;
use crate::error::MiniError;
use crate::protocol::http::{self, MAX_BODY, MAX_HEAD, Method, Response};

/// Runs `f`, giving up after `d` on `clock`.
pub(crate) async fn within<K: Clock + ?Sized, F: Future>(
    clock: &K,
    d: Duration,
    f: F,
) -> Option<F::Output> {
    tokio::select! {
        r = f => Some(r),
        () = clock.sleep(d) => None,
    }
}

/// Opens a TCP connection within the configured time.
pub(crate) async fn connect<K: Clock + ?Sized>(
    clock: &K,
    config: &MiniConfig,
    addr: &str,
    what: &'static str,
) -> Result<TcpStream, MiniError> {
    let after = MiniConfig::secs(config.connect_timeout_s);
    match within(clock, after, TcpStream::connect(addr)).await {
        Some(Ok(s)) => {
            // Frames are small and latency matters more than packet count.
            let _ = s.set_nodelay(true);
            Ok(s)
        }
        Some(Err(e)) => Err(MiniError::Lost {
            peer: addr.to_string(),
            what,
            reason: format!("cannot connect: {e}"),
        }),
        None => Err(MiniError::Timeout {
            peer: addr.to_string(),
            op: format!("connecting ({what})"),
            after,
        }),
    }
}

/// One request and its whole reply. A status other than 200 is an error naming the URI.
pub async fn request<K: Clock + ?Sized>(
    clock: &K,
    config: &MiniConfig,
    method: Method,
    uri: &str,
    body: Option<&str>,
) -> Result<Response, MiniError> {
    let peer = config.http_addr();
    let mut s = connect(clock, config, &peer, "control").await?;
    let after = MiniConfig::secs(config.http_timeout_s);
    let exchange = async {
        s.write_all(&http::request(method, uri, body)).await?;
        let mut reply = Vec::new();
        let mut chunk = [0u8; 4096];
        loop {
            let n = s.read(&mut chunk).await?;
            if n == 0 {
                break;
            }
            reply.extend_from_slice(&chunk[..n]);
            if reply.len() > MAX_HEAD + MAX_BODY {
                break;
            }
        }
        Ok::<_, std::io::Error>(reply)
    };
    let reply = match within(clock, after, exchange).await {
        Some(Ok(r)) => r,
        Some(Err(e)) => {
            return Err(MiniError::Lost {
                peer,
                what: "control",
                reason: format!("{} {uri}: {e}", method.as_str()),
            });
        }
        None => {
            return Err(MiniError::Timeout {
                peer,
                op: format!("{} {uri}", method.as_str()),
                after,
            });
        }
    };
    let r = http::parse_response(&reply).map_err(|e| MiniError::Malformed {
        what: format!("reply to {} {uri}", method.as_str()),
        peer: peer.clone(),
        detail: e.to_string(),
    })?;
    if r.status != 200 {
        return Err(MiniError::HttpStatus {
            peer,
            method: method.as_str(),
            uri: uri.to_string(),
            status: r.status,
            body: String::from_utf8_lossy(&r.body).chars().take(120).collect(),
        });
    }
    Ok(r)
}

fn json_of(config: &MiniConfig, uri: &str, body: &[u8]) -> Result<serde_json::Value, MiniError> {
    serde_json::from_slice(body).map_err(|e| MiniError::Malformed {
        what: format!("JSON reply to {uri}"),
        peer: config.http_addr(),
        detail: format!(
            "{e} in {:?}",
            String::from_utf8_lossy(body)
                .chars()
                .take(80)
                .collect::<String>()
        ),
    })
}

/// `GET uri`, parsed as JSON.
pub async fn get_json<K: Clock + ?Sized>(
    clock: &K,
    config: &MiniConfig,
    uri: &str,
) -> Result<serde_json::Value, MiniError> {
    let r = request(clock, config, Method::Get, uri, None).await?;
    json_of(config, uri, &r.body)
}

/// `PUT uri` with a JSON body; the reply's `errCode` must be 200.
pub async fn put<K: Clock + ?Sized>(
    clock: &K,
    config: &MiniConfig,
    uri: &str,
    body: &str,
) -> Result<(), MiniError> {
    let r = request(clock, config, Method::Put, uri, Some(body)).await?;
    let v = json_of(config, uri, &r.body)?;
    let code = v
        .get("errCode")
        .and_then(|c| c.as_i64().or_else(|| c.as_str()?.trim().parse().ok()))
        .ok_or_else(|| MiniError::Malformed {
            what: format!("reply to PUT {uri}"),
            peer: config.http_addr(),
            detail: format!("no errCode in {v}"),
        })?;
    if code != 200 {
        return Err(MiniError::Refused {
            peer: config.http_addr(),
            uri: uri.to_string(),
            code,
        });
    }
    Ok(())
}

/// What `GET /System/version` says.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct MiniVersion {
    /// `viobot_version`.
    pub viobot: Option<String>,
    /// `stereo3_version`.
    pub stereo3: Option<String>,
    /// `hardware_version`.
    pub hardware: Option<String>,
    /// `ros_version`.
    pub ros: Option<String>,
    /// `SN_code`.
    pub serial: Option<String>,
    /// `MD_SN_code`.
    pub module_serial: Option<String>,
}

impl MiniVersion {
    /// From the JSON reply; fields may be strings or numbers, missing ones stay `None`.
    pub fn from_json(v: &serde_json::Value) -> Self {
        let field = |k: &str| {
            v.get(k).and_then(|x| match x {
                serde_json::Value::String(s) => Some(s.clone()),
                serde_json::Value::Null => None,
                other => Some(other.to_string()),
            })
        };
        MiniVersion {
            viobot: field("viobot_version"),
            stereo3: field("stereo3_version"),
            hardware: field("hardware_version"),
            ros: field("ros_version"),
            serial: field("SN_code"),
            module_serial: field("MD_SN_code"),
        }
    }
}

/// `GET /System/version`.
pub async fn version<K: Clock + ?Sized>(
    clock: &K,
    config: &MiniConfig,
) -> Result<MiniVersion, MiniError> {
    Ok(MiniVersion::from_json(
        &get_json(clock, config, "/System/version").await?,
    ))
}

/// `GET /System/param`: camera intrinsics (Double-Sphere) and extrinsics as flat dotted
/// keys; values that are not numbers are an error naming the key.
pub async fn params<K: Clock + ?Sized>(
    clock: &K,
    config: &MiniConfig,
) -> Result<BTreeMap<String, f64>, MiniError> {
    let v = get_json(clock, config, "/System/param").await?;
    let obj = v.as_object().ok_or_else(|| MiniError::Malformed {
        what: "/System/param".into(),
        peer: config.http_addr(),
        detail: "not a JSON object".into(),
    })?;
    obj.iter()
        .map(|(k, x)| {
            x.as_f64()
                .filter(|f| f.is_finite())
                .map(|f| (k.clone(), f))
                .ok_or_else(|| MiniError::Malformed {
                    what: "/System/param".into(),
                    peer: config.http_addr(),
                    detail: format!("{k} = {x} is not a finite number"),
                })
        })
        .collect()
}

/// The heartbeat port from `GET /System/network`.
pub async fn heartbeat_port<K: Clock + ?Sized>(
    clock: &K,
    config: &MiniConfig,
) -> Result<u16, MiniError> {
    let v = get_json(clock, config, "/System/network").await?;
    v.get("heartbeatPort")
        .and_then(|p| p.as_u64())
        .and_then(|p| u16::try_from(p).ok())
        .filter(|&p| p != 0)
        .ok_or_else(|| MiniError::Malformed {
            what: "/System/network".into(),
            peer: config.http_addr(),
            detail: format!("no valid heartbeatPort in {v}"),
        })
}
