//! The Robotiq URCap's ASCII socket (TCP 63352 on a UR controller).
//!
//! Requests are lines: `SET <VAR> <int> [<VAR> <int> ...]\n` and `GET <VAR>\n`. A SET is
//! answered with the three bytes `ack` and no line end; a GET with `<VAR> <int>`, which the
//! URScript `socket_get_var` convention ends with `\n`. The client accepts the GET reply with
//! or without the newline, and skips stray line ends between replies, so it works with either.

use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::error::RobotiqError;

/// Default port of the URCap socket.
pub const URCAP_PORT: u16 = 63352;

/// A connection to the URCap socket.
#[derive(Debug)]
pub struct UrcapClient {
    stream: TcpStream,
    peer: String,
    buf: Vec<u8>,
    timeout: Duration,
}

impl UrcapClient {
    /// Connects to `address` (`host:port`).
    pub async fn connect(address: &str, timeout: Duration) -> Result<Self, RobotiqError> {
        let stream = match tokio::time::timeout(timeout, TcpStream::connect(address)).await {
            Ok(Ok(s)) => s,
            Ok(Err(source)) => {
                return Err(RobotiqError::Transport {
                    op: "connect".into(),
                    peer: address.into(),
                    source,
                });
            }
            Err(_) => {
                return Err(RobotiqError::Timeout {
                    op: "connect".into(),
                    peer: address.into(),
                    after: timeout,
                });
            }
        };
        // Requests are tiny and each waits for its reply: do not let Nagle hold them.
        let _ = stream.set_nodelay(true);
        Ok(UrcapClient {
            stream,
            peer: address.into(),
            buf: Vec::new(),
            timeout,
        })
    }

    /// Sends `SET` with one or more variables and waits for `ack`.
    pub async fn set(&mut self, vars: &[(&str, i64)]) -> Result<(), RobotiqError> {
        let mut line = String::from("SET");
        for (name, value) in vars {
            line.push_str(&format!(" {name} {value}"));
        }
        let op = line.clone();
        line.push('\n');
        let reply = self
            .exchange(&op, &line, |buf| {
                let start = skip_blank(buf);
                (buf.len() >= start + 3).then_some(start + 3)
            })
            .await?;
        if reply.trim() == "ack" {
            Ok(())
        } else {
            Err(self.protocol(&op, format!("expected `ack`, got {reply:?}")))
        }
    }

    /// Sends `GET <name>` and returns the integer value.
    pub async fn get(&mut self, name: &str) -> Result<i64, RobotiqError> {
        let op = format!("GET {name}");
        let line = format!("{op}\n");
        let reply = self
            .exchange(&op, &line, |buf| get_reply_end(buf, name))
            .await?;
        parse_get_reply(&reply, name)
            .ok_or_else(|| self.protocol(&op, format!("expected `{name} <int>`, got {reply:?}")))
    }

    fn protocol(&self, op: &str, detail: String) -> RobotiqError {
        RobotiqError::Protocol {
            op: op.into(),
            peer: self.peer.clone(),
            detail,
        }
    }

    /// Writes `line`, then reads until `complete` says how many buffered bytes form the reply.
    async fn exchange(
        &mut self,
        op: &str,
        line: &str,
        complete: impl Fn(&[u8]) -> Option<usize>,
    ) -> Result<String, RobotiqError> {
        let timeout = self.timeout;
        let peer = self.peer.clone();
        let transport = |source| RobotiqError::Transport {
            op: op.into(),
            peer: peer.clone(),
            source,
        };
        let work = async {
            self.stream
                .write_all(line.as_bytes())
                .await
                .map_err(transport)?;
            loop {
                if let Some(end) = complete(&self.buf) {
                    let reply: Vec<u8> = self.buf.drain(..end).collect();
                    return Ok(String::from_utf8_lossy(&reply).into_owned());
                }
                if self.buf.len() > 1024 {
                    return Err(RobotiqError::Protocol {
                        op: op.into(),
                        peer: peer.clone(),
                        detail: "reply longer than 1024 bytes".into(),
                    });
                }
                let mut chunk = [0u8; 256];
                let n = self.stream.read(&mut chunk).await.map_err(transport)?;
                if n == 0 {
                    return Err(transport(std::io::Error::new(
                        std::io::ErrorKind::UnexpectedEof,
                        "the URCap socket closed",
                    )));
                }
                self.buf
                    .extend_from_slice(chunk.get(..n).unwrap_or_default());
            }
        };
        match tokio::time::timeout(timeout, work).await {
            Ok(r) => r,
            Err(_) => Err(RobotiqError::Timeout {
                op: op.into(),
                peer: self.peer.clone(),
                after: timeout,
            }),
        }
    }
}

/// The value of a complete GET reply `<name> <int>` (surrounding blanks allowed), or `None`
/// when the reply is anything else.
pub fn parse_get_reply(reply: &str, name: &str) -> Option<i64> {
    let mut parts = reply.split_whitespace();
    match (
        parts.next(),
        parts.next().map(str::parse::<i64>),
        parts.next(),
    ) {
        (Some(var), Some(Ok(v)), None) if var == name => Some(v),
        _ => None,
    }
}

fn skip_blank(buf: &[u8]) -> usize {
    buf.iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(buf.len())
}

/// A GET reply ends at a newline, or, for a server that sends none, once `NAME <digits>`
/// is buffered (the value is complete when the reply arrives in one segment, as it does).
/// A reply that does not start with `NAME ` is complete as soon as that is clear, so a
/// wrong answer is a protocol error rather than a wait for a newline that may not come.
pub fn get_reply_end(buf: &[u8], name: &str) -> Option<usize> {
    let start = skip_blank(buf);
    let rest = buf.get(start..)?;
    let prefix = format!("{name} ");
    let n = rest.len().min(prefix.len());
    if rest.get(..n) != prefix.as_bytes().get(..n) {
        return Some(buf.len());
    }
    if let Some(nl) = rest.iter().position(|b| *b == b'\n') {
        return Some(start + nl + 1);
    }
    let text = std::str::from_utf8(rest).ok()?;
    let mut parts = text.split(' ');
    let (name, value) = (parts.next()?, parts.next()?);
    let numeric = !value.is_empty()
        && value
            .trim_start_matches('-')
            .bytes()
            .all(|b| b.is_ascii_digit())
        && value != "-";
    (!name.is_empty() && numeric && parts.next().is_none()).then_some(buf.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn get_replies_end_with_or_without_a_newline() {
        assert_eq!(get_reply_end(b"POS 12", "POS"), Some(6));
        assert_eq!(get_reply_end(b"POS 12\nSTA", "POS"), Some(7));
        assert_eq!(get_reply_end(b"\nPOS 3", "POS"), Some(6));
        assert_eq!(get_reply_end(b"POS ", "POS"), None);
        assert_eq!(get_reply_end(b"PO", "POS"), None);
        // Not the variable asked for: complete at once, so the caller reports it.
        assert_eq!(get_reply_end(b"nack", "POS"), Some(4));
        assert_eq!(get_reply_end(b"STA 3", "POS"), Some(5));
    }
}
