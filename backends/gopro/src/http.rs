//! The little HTTP/1.1 this crate needs: a GET with `Connection: close`, its reply read to
//! the end (body by `Content-Length`, chunked, or to the close), and the server side of the
//! same for the simulator. Pure functions over bytes plus one async exchange.

/// Longest reply accepted (the camera's largest, `/gopro/camera/state`, is a few KB).
pub const MAX_REPLY: usize = 1024 * 1024;

/// The bytes of `GET path` to `host`.
pub fn get_request(host: &str, path: &str) -> Vec<u8> {
    format!("GET {path} HTTP/1.1\r\nHost: {host}\r\nAccept: application/json\r\nConnection: close\r\n\r\n")
        .into_bytes()
}

/// A reply.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Response {
    /// Status code.
    pub status: u16,
    /// Body, de-chunked.
    pub body: Vec<u8>,
}

/// Why bytes are not an HTTP reply.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ParseError {
    /// No blank line ends the head.
    #[error("reply has no complete head ({0} bytes)")]
    Incomplete(usize),
    /// The status line is not `HTTP/1.x NNN`.
    #[error("status line {0:?} is not HTTP/1.x NNN")]
    StatusLine(String),
    /// The body is shorter than announced, or a chunk is malformed.
    #[error("body: {0}")]
    Body(String),
}

fn head_end(b: &[u8]) -> Option<usize> {
    b.windows(4).position(|w| w == b"\r\n\r\n").map(|i| i + 4)
}

fn header<'a>(head: &'a str, name: &str) -> Option<&'a str> {
    head.lines().skip(1).find_map(|l| {
        let (k, v) = l.split_once(':')?;
        k.trim().eq_ignore_ascii_case(name).then(|| v.trim())
    })
}

fn dechunk(mut b: &[u8]) -> Result<Vec<u8>, ParseError> {
    let mut out = Vec::new();
    loop {
        let line_end = b
            .windows(2)
            .position(|w| w == b"\r\n")
            .ok_or_else(|| ParseError::Body("chunk size line not terminated".into()))?;
        let size_text = String::from_utf8_lossy(&b[..line_end]);
        let size_text = size_text.split(';').next().unwrap_or("").trim();
        let size = usize::from_str_radix(size_text, 16)
            .map_err(|_| ParseError::Body(format!("chunk size {size_text:?} is not hex")))?;
        b = &b[line_end + 2..];
        if size == 0 {
            return Ok(out);
        }
        let chunk = b
            .get(..size)
            .ok_or_else(|| ParseError::Body(format!("chunk of {size} bytes cut short")))?;
        out.extend_from_slice(chunk);
        b = b.get(size + 2..).unwrap_or(&[]);
    }
}

/// Parses a whole reply.
pub fn parse_response(bytes: &[u8]) -> Result<Response, ParseError> {
    let end = head_end(bytes).ok_or(ParseError::Incomplete(bytes.len()))?;
    let head = String::from_utf8_lossy(&bytes[..end]);
    let line = head.lines().next().unwrap_or("");
    let mut parts = line.split_whitespace();
    let status = match (parts.next(), parts.next()) {
        (Some(v), Some(c)) if v.starts_with("HTTP/1.") => c.parse::<u16>().ok(),
        _ => None,
    }
    .ok_or_else(|| ParseError::StatusLine(line.chars().take(80).collect()))?;
    let rest = &bytes[end..];
    let body = if header(&head, "transfer-encoding")
        .is_some_and(|v| v.eq_ignore_ascii_case("chunked"))
    {
        dechunk(rest)?
    } else if let Some(n) = header(&head, "content-length").and_then(|v| v.parse::<usize>().ok()) {
        rest.get(..n)
            .ok_or_else(|| ParseError::Body(format!("{} of {n} bytes", rest.len())))?
            .to_vec()
    } else {
        rest.to_vec()
    };
    Ok(Response { status, body })
}

/// The path of a GET request off the front of `bytes` (`Ok(None)` while incomplete); for
/// the simulator.
pub fn parse_get(bytes: &[u8]) -> Result<Option<String>, ParseError> {
    let Some(end) = head_end(bytes) else {
        return Ok(None);
    };
    let head = String::from_utf8_lossy(&bytes[..end]);
    let line = head.lines().next().unwrap_or("");
    let mut p = line.split_whitespace();
    match (p.next(), p.next(), p.next()) {
        (Some("GET"), Some(path), Some(v)) if v.starts_with("HTTP/1.") => {
            Ok(Some(path.to_string()))
        }
        _ => Err(ParseError::StatusLine(line.chars().take(80).collect())),
    }
}

/// A JSON reply, as the simulator sends it.
pub fn json_reply(status: u16, json: &str) -> Vec<u8> {
    format!(
        "HTTP/1.1 {status} {}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{json}",
        if status == 200 { "OK" } else { "Error" },
        json.len()
    )
    .into_bytes()
}

/// Splits `/a/b?x=1&y=2` into the path and its query pairs.
pub fn split_query(uri: &str) -> (&str, Vec<(&str, &str)>) {
    match uri.split_once('?') {
        None => (uri, Vec::new()),
        Some((p, q)) => (
            p,
            q.split('&')
                .filter(|kv| !kv.is_empty())
                .map(|kv| kv.split_once('=').unwrap_or((kv, "")))
                .collect(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fastumi_sdk::sim::SimRng;

    #[test]
    fn replies_parse_by_length_chunked_and_to_the_close() {
        let r = parse_response(&json_reply(200, "{}")).unwrap();
        assert_eq!((r.status, r.body.as_slice()), (200, &b"{}"[..]));
        let chunked = b"HTTP/1.1 403 Forbidden\r\nTransfer-Encoding: chunked\r\n\r\n4\r\n{\"a\"\r\n3\r\n:1}\r\n0\r\n\r\n";
        let r = parse_response(chunked).unwrap();
        assert_eq!((r.status, r.body.as_slice()), (403, &b"{\"a\":1}"[..]));
        let r = parse_response(b"HTTP/1.0 200 OK\r\n\r\n{}").unwrap();
        assert_eq!(r.body, b"{}");
        assert!(parse_response(b"HTTP/1.1 200 OK\r\nContent-Length: 5\r\n\r\n{}").is_err());
        assert!(parse_response(b"garbage\r\n\r\n").is_err());
        assert_eq!(
            parse_get(b"GET /gopro/version HTTP/1.1\r\nHost: x\r\n\r\n").unwrap(),
            Some("/gopro/version".to_string())
        );
        let (p, q) = split_query("/gopro/camera/setting?setting=2&option=9");
        assert_eq!(p, "/gopro/camera/setting");
        assert_eq!(q, vec![("setting", "2"), ("option", "9")]);
        let req = String::from_utf8(get_request("172.27.189.51:8080", "/gopro/version")).unwrap();
        assert!(req.starts_with("GET /gopro/version HTTP/1.1\r\nHost: 172.27.189.51:8080\r\n"));
    }

    #[test]
    fn fuzz_random_and_mutated_replies_never_panic() {
        let mut rng = SimRng::new(21, 1);
        let good = b"HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\n4\r\n{\"a\"\r\n3\r\n:1}\r\n0\r\n\r\n".to_vec();
        for case in 0..5000u64 {
            let mut w: Vec<u8> = if case % 2 == 0 {
                (0..rng.next_u64() % 120)
                    .map(|_| rng.next_u64() as u8)
                    .collect()
            } else {
                good.clone()
            };
            if let Some(b) = w.get_mut((rng.next_u64() % 80) as usize) {
                *b = rng.next_u64() as u8;
            }
            w.truncate((rng.next_u64() % (w.len() as u64 + 1)) as usize);
            let _ = parse_response(&w);
            let _ = parse_get(&w);
        }
    }
}
