//! The simulator's control port: one request per connection, or stream channel 1.

use std::time::Duration;

use fastumi_core::Clock;
use serde_json::json;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use super::faults::HttpFault;
use super::{Ctx, lock, stream_conn};
use crate::protocol::http::{self, MAX_BODY, MAX_HEAD, Request};
use crate::status::STEREO3_ALGORITHM;

pub(super) async fn serve<K: Clock + Clone + 'static>(mut s: TcpStream, ctx: Ctx<K>) {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    let req = loop {
        match http::parse_request(&buf) {
            Ok(Some((r, _))) => break r,
            Ok(None) if buf.len() <= MAX_HEAD + MAX_BODY => {}
            Ok(None) | Err(_) => {
                let _ = s
                    .write_all(&http::json_response(400, r#"{"errCode":400}"#))
                    .await;
                return;
            }
        }
        match s.read(&mut chunk).await {
            Ok(0) | Err(_) => return,
            Ok(n) => buf.extend_from_slice(chunk.get(..n).unwrap_or(&[])),
        }
    };
    if req.method == "GET" && req.uri.starts_with("/Stream") {
        if req.uri == "/Stream?Channel=1" {
            stream_conn(s, ctx).await;
        } else {
            let _ = s
                .write_all(&http::json_response(404, r#"{"errCode":404}"#))
                .await;
        }
        return;
    }
    let fault = {
        let mut st = lock(&ctx.state);
        st.stats.requests.push(format!(
            "{} {} {}",
            req.method,
            req.uri,
            String::from_utf8_lossy(&req.body)
        ));
        match st.faults.http.front() {
            Some(HttpFault::ErrCode(_)) if req.method != "PUT" => None,
            Some(_) => st.faults.http.pop_front(),
            None => None,
        }
    };
    let reply = match fault {
        Some(HttpFault::Silent) => {
            // Hold the connection without a word until the client gives up.
            let mut gen_rx = ctx.generation.subscribe();
            tokio::select! {
                _ = gen_rx.changed() => {}
                _ = tokio::time::sleep(Duration::from_secs(30)) => {}
                _ = s.read(&mut chunk) => {}
            }
            return;
        }
        Some(HttpFault::Garbage) => b"\x00\x17not an HTTP reply\r\n\r\n".to_vec(),
        Some(HttpFault::Status(code)) => {
            format!("HTTP/1.0 {code} Simulated Failure\r\n\r\nsimulated HTTP {code}").into_bytes()
        }
        Some(HttpFault::ErrCode(code)) => {
            http::json_response(200, &json!({ "errCode": code }).to_string())
        }
        None => route(&req, &ctx),
    };
    let _ = s.write_all(&reply).await;
    let _ = s.shutdown().await;
    if req.method == "PUT" && (req.uri == "/System/reboot" || req.uri == "/System/shutdown") {
        let mut st = lock(&ctx.state);
        st.status = 0;
        st.init_until = None;
        st.odom_on = false;
        drop(st);
        ctx.drop_connections();
    }
}

fn ok() -> Vec<u8> {
    http::json_response(200, r#"{"errCode":200}"#)
}

fn refused(code: i64) -> Vec<u8> {
    http::json_response(200, &json!({ "errCode": code }).to_string())
}

fn route<K: Clock>(req: &Request, ctx: &Ctx<K>) -> Vec<u8> {
    let now = ctx.clock.now();
    let mut st = lock(&ctx.state);
    st.update(now);
    match (req.method.as_str(), req.uri.as_str()) {
        ("GET", "/System/version") => http::json_response(
            200,
            &json!({
                "viobot_version": "1.0.0-sim",
                "stereo3_version": "3.0.0-sim",
                "hardware_version": "MINI-sim",
                "ros_version": "none",
                "SN_code": st.config.serial,
                "MD_SN_code": "MD-SIM-0001",
            })
            .to_string(),
        ),
        ("GET", "/System/param") => {
            let mut m = serde_json::Map::new();
            for (cam, cx) in [("left_cam", 320.0), ("right_cam", 318.5)] {
                for (k, v) in [
                    ("fx", 164.0),
                    ("fy", 164.2),
                    ("cx", cx),
                    ("cy", 240.0),
                    ("xi", -0.2),
                    ("alpha", 0.6),
                ] {
                    m.insert(format!("{cam}.{k}"), json!(v));
                }
            }
            for (pre, px) in [("cam_extrinsic", -0.05), ("CL2I_extrinsic", 0.01)] {
                for (k, v) in [
                    ("px", px),
                    ("py", 0.0),
                    ("pz", 0.0),
                    ("qx", 0.0),
                    ("qy", 0.0),
                    ("qz", 0.0),
                    ("qw", 1.0),
                ] {
                    m.insert(format!("{pre}.{k}"), json!(v));
                }
            }
            http::json_response(200, &serde_json::Value::Object(m).to_string())
        }
        ("GET", "/System/network") => http::json_response(
            200,
            &json!({
                "ipaddr": st.config.host,
                "submask": "255.255.255.0",
                "gateway": "192.168.1.1",
                "macaddr": "02:00:00:00:00:01",
                "commandPort": st.http_port,
                "heartbeatPort": st.heartbeat_port,
                "udpPort": 10000,
            })
            .to_string(),
        ),
        ("GET", "/Config/smart") => http::json_response(
            200,
            &json!({ "gray_image_enable": 0, "imu_enable": 0, "odom": u8::from(st.odom_on) })
                .to_string(),
        ),
        ("PUT", "/Config/smart") => {
            let Ok(v) = serde_json::from_slice::<serde_json::Value>(&req.body) else {
                return refused(400);
            };
            match v.get("odom").map(|o| o.as_u64()) {
                Some(Some(0)) => st.odom_on = false,
                Some(Some(1)) => st.odom_on = true,
                Some(_) => return refused(400),
                None => {}
            }
            ok()
        }
        ("PUT", "/Config/client_IP") => ok(),
        ("PUT", "/System/reboot") | ("PUT", "/System/shutdown") => ok(),
        ("PUT", uri) if uri.starts_with("/Algorithm/") => {
            let mut parts = uri.trim_start_matches("/Algorithm/").split('/');
            let (Some(verb), Some(n)) = (parts.next(), parts.next()) else {
                return refused(404);
            };
            if n != STEREO3_ALGORITHM.to_string() {
                return refused(400);
            }
            match verb {
                "enable" if st.status == 0 => st.initialize(now, true),
                "enable" => {}
                "disable" => {
                    st.status = 0;
                    st.init_until = None;
                }
                "reboot" if st.status != 0 => st.initialize(now, true),
                "reset" if st.status != 0 => st.initialize(now, false),
                // The algorithm must run to be rebooted or reset.
                "reboot" | "reset" => return refused(409),
                _ => return refused(404),
            }
            ok()
        }
        _ => http::json_response(404, r#"{"errCode":404}"#),
    }
}
