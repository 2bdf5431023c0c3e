//! The control port's HTTP/1.0: one request per TCP connection, no `Host` header,
//! `Content-Type: application/json` and `Content-Length` only with a body; the reply is
//! read to the end of the connection. PUT replies carry `errCode` (200 = success).

/// Longest reply head or request head accepted (the device's are a few hundred bytes).
pub const MAX_HEAD: usize = 16 * 1024;
/// Longest body accepted (`/System/param` is the largest, about 2 KB).
pub const MAX_BODY: usize = 1024 * 1024;

/// HTTP method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Reads.
    Get,
    /// Writes.
    Put,
}

impl Method {
    /// As on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Get => "GET",
            Method::Put => "PUT",
        }
    }
}

/// The bytes of a request: what the vendor's `CHttpRequest` sends.
pub fn request(method: Method, uri: &str, body: Option<&str>) -> Vec<u8> {
    let mut r = format!("{} {uri} HTTP/1.0\r\n", method.as_str());
    if let Some(b) = body {
        r.push_str("Content-Type: application/json\r\n");
        r.push_str(&format!("Content-Length: {}\r\n", b.len()));
    }
    r.push_str("\r\n");
    if let Some(b) = body {
        r.push_str(b);
    }
    r.into_bytes()
}

/// A parsed reply.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Response {
    /// Status code.
    pub status: u16,
    /// Body (after the head, up to `Content-Length` when given, else to the end).
    pub body: Vec<u8>,
}

/// Why bytes are not an HTTP reply.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HttpParseError {
    /// No blank line ends the head.
    #[error("reply has no complete head ({0} bytes received)")]
    Incomplete(usize),
    /// The status line is not `HTTP/1.x NNN ...`.
    #[error("status line {0:?} is not HTTP/1.x NNN")]
    StatusLine(String),
    /// The body is shorter than `Content-Length`.
    #[error("body is {got} bytes, Content-Length says {expected}")]
    ShortBody {
        /// Bytes present.
        got: usize,
        /// Content-Length.
        expected: usize,
    },
    /// A request line that is not `METHOD URI HTTP/1.x`.
    #[error("request line {0:?} is not METHOD URI HTTP/1.x")]
    RequestLine(String),
}

fn head_end(bytes: &[u8]) -> Option<usize> {
    bytes
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .map(|i| i + 4)
}

fn content_length(head: &str) -> Option<usize> {
    head.lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        k.trim()
            .eq_ignore_ascii_case("content-length")
            .then(|| v.trim().parse().ok())?
    })
}

/// Parses a whole reply (the connection has closed).
pub fn parse_response(bytes: &[u8]) -> Result<Response, HttpParseError> {
    let end = head_end(bytes).ok_or(HttpParseError::Incomplete(bytes.len()))?;
    let head = String::from_utf8_lossy(&bytes[..end]);
    let line = head.lines().next().unwrap_or("");
    let mut parts = line.split_whitespace();
    let status = match (parts.next(), parts.next()) {
        (Some(v), Some(code)) if v.starts_with("HTTP/1.") => code.parse::<u16>().ok(),
        _ => None,
    }
    .ok_or_else(|| HttpParseError::StatusLine(line.chars().take(80).collect()))?;
    let rest = &bytes[end..];
    let body = match content_length(&head) {
        Some(n) if rest.len() < n => {
            return Err(HttpParseError::ShortBody {
                got: rest.len(),
                expected: n,
            });
        }
        Some(n) => rest[..n].to_vec(),
        None => rest.to_vec(),
    };
    Ok(Response { status, body })
}

/// A request as the simulator reads it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    /// Method as sent (`GET`, `PUT`, ...).
    pub method: String,
    /// Path and query.
    pub uri: String,
    /// Body.
    pub body: Vec<u8>,
}

/// A whole request off the front of `bytes`: `Ok(None)` while incomplete, with the number
/// of bytes it used.
pub fn parse_request(bytes: &[u8]) -> Result<Option<(Request, usize)>, HttpParseError> {
    let Some(end) = head_end(bytes) else {
        return Ok(None);
    };
    let head = String::from_utf8_lossy(&bytes[..end]);
    let line = head.lines().next().unwrap_or("");
    let mut parts = line.split_whitespace();
    let (Some(method), Some(uri), Some(v)) = (parts.next(), parts.next(), parts.next()) else {
        return Err(HttpParseError::RequestLine(line.chars().take(80).collect()));
    };
    if !v.starts_with("HTTP/1.") {
        return Err(HttpParseError::RequestLine(line.chars().take(80).collect()));
    }
    let n = content_length(&head).unwrap_or(0).min(MAX_BODY);
    let Some(body) = bytes.get(end..end + n) else {
        return Ok(None);
    };
    Ok(Some((
        Request {
            method: method.to_string(),
            uri: uri.to_string(),
            body: body.to_vec(),
        },
        end + n,
    )))
}

/// A reply with a JSON body, as the simulator sends it.
pub fn json_response(status: u16, json: &str) -> Vec<u8> {
    let reason = match status {
        200 => "OK",
        404 => "Not Found",
        500 => "Internal Server Error",
        _ => "Error",
    };
    format!(
        "HTTP/1.0 {status} {reason}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{json}",
        json.len()
    )
    .into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;
    use fastumi_sdk::sim::SimRng;

    #[test]
    fn requests_are_http_1_0_without_host_and_with_a_length_only_with_a_body() {
        let get = String::from_utf8(request(Method::Get, "/System/version", None)).unwrap();
        assert_eq!(get, "GET /System/version HTTP/1.0\r\n\r\n");
        let put = String::from_utf8(request(Method::Put, "/Config/smart", Some(r#"{"odom":1}"#)))
            .unwrap();
        assert_eq!(
            put,
            "PUT /Config/smart HTTP/1.0\r\nContent-Type: application/json\r\nContent-Length: 10\r\n\r\n{\"odom\":1}"
        );
        assert!(!put.to_ascii_lowercase().contains("host:"));
        let (req, used) = parse_request(put.as_bytes()).unwrap().unwrap();
        assert_eq!(req.method, "PUT");
        assert_eq!(req.uri, "/Config/smart");
        assert_eq!(req.body, br#"{"odom":1}"#);
        assert_eq!(used, put.len());
        assert_eq!(
            parse_request(&put.as_bytes()[..put.len() - 1]).unwrap(),
            None
        );
    }

    #[test]
    fn replies_parse_with_and_without_a_length() {
        let r = parse_response(&json_response(200, r#"{"errCode":200}"#)).unwrap();
        assert_eq!(r.status, 200);
        assert_eq!(r.body, br#"{"errCode":200}"#);
        let r = parse_response(b"HTTP/1.0 404 Not Found\r\n\r\nnope").unwrap();
        assert_eq!((r.status, r.body.as_slice()), (404, &b"nope"[..]));
        assert!(matches!(
            parse_response(b"SSH-2.0\r\n\r\n"),
            Err(HttpParseError::StatusLine(_))
        ));
        assert!(matches!(
            parse_response(b"HTTP/1.0 200 OK\r\nContent-Length: 9\r\n\r\n{}"),
            Err(HttpParseError::ShortBody {
                got: 2,
                expected: 9
            })
        ));
        assert!(matches!(
            parse_response(b"HTTP/1.0 200"),
            Err(HttpParseError::Incomplete(12))
        ));
    }

    #[test]
    fn fuzz_random_bytes_never_panic() {
        let mut rng = SimRng::new(14, 1);
        let good = json_response(200, r#"{"errCode":200}"#);
        for case in 0..5000u64 {
            let mut wire: Vec<u8> = if case % 2 == 0 {
                (0..rng.next_u64() % 120)
                    .map(|_| rng.next_u64() as u8)
                    .collect()
            } else {
                good.clone()
            };
            if let Some(b) = wire.get_mut((rng.next_u64() % 90) as usize) {
                *b = rng.next_u64() as u8;
            }
            let _ = parse_response(&wire);
            let _ = parse_request(&wire);
        }
    }
}
