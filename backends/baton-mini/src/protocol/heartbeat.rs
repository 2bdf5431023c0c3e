//! The keep-alive port's framing: ASCII `ZCKJ`, a 4-digit ASCII decimal length, then that
//! many bytes of JSON (at most 1024). The host sends [`HEARTBEAT_JSON`] every 5 s; the device
//! answers in the same framing, and a reply whose `Command` is `Heartbeat` proves the link.

use super::ByteQueue;

/// The frame's magic.
pub const MAGIC: &[u8; 4] = b"ZCKJ";
/// Longest JSON body.
pub const MAX_BODY: usize = 1024;
/// The heartbeat's body.
pub const HEARTBEAT_JSON: &str = r#"{"Command":"Heartbeat"}"#;

/// Why a heartbeat body cannot be framed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("heartbeat body of {0} bytes exceeds 1024")]
pub struct BodyTooLong(pub usize);

/// Frames `json`.
pub fn encode(json: &str) -> Result<Vec<u8>, BodyTooLong> {
    if json.len() > MAX_BODY {
        return Err(BodyTooLong(json.len()));
    }
    let mut f = Vec::with_capacity(8 + json.len());
    f.extend_from_slice(MAGIC);
    f.extend(format!("{:04}", json.len()).bytes());
    f.extend(json.bytes());
    Ok(f)
}

/// Whether a body is a heartbeat (`"Command":"Heartbeat"`).
pub fn is_heartbeat(body: &[u8]) -> bool {
    serde_json::from_slice::<serde_json::Value>(body)
        .ok()
        .and_then(|v| v.get("Command")?.as_str().map(|c| c == "Heartbeat"))
        .unwrap_or(false)
}

/// Bodies out of the byte stream; resynchronizes on `ZCKJ` after a length that is not four
/// digits or exceeds 1024.
#[derive(Debug, Default, Clone)]
pub struct HeartbeatDecoder {
    queue: ByteQueue,
    /// Bytes skipped while resynchronizing.
    pub skipped_bytes: u64,
}

impl HeartbeatDecoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends bytes read from the socket.
    pub fn push(&mut self, bytes: &[u8]) {
        self.queue.push(bytes);
    }

    /// The next body, or `None` until more bytes arrive.
    pub fn next_body(&mut self) -> Option<Vec<u8>> {
        loop {
            let bytes = self.queue.bytes();
            let Some(at) = bytes.windows(4).position(|w| w == MAGIC) else {
                let skip = bytes.len().saturating_sub(3);
                self.skipped_bytes += skip as u64;
                self.queue.consume(skip);
                return None;
            };
            if at > 0 {
                self.skipped_bytes += at as u64;
                self.queue.consume(at);
            }
            let bytes = self.queue.bytes();
            let digits = bytes.get(4..8)?;
            let len = std::str::from_utf8(digits)
                .ok()
                .filter(|s| s.bytes().all(|b| b.is_ascii_digit()))
                .and_then(|s| s.parse::<usize>().ok())
                .filter(|&n| n <= MAX_BODY);
            let Some(len) = len else {
                self.skipped_bytes += 1;
                self.queue.consume(1);
                continue;
            };
            let body = bytes.get(8..8 + len)?.to_vec();
            self.queue.consume(8 + len);
            return Some(body);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fastumi_sdk::sim::SimRng;

    #[test]
    fn the_heartbeat_is_the_vendors_bytes() {
        let f = encode(HEARTBEAT_JSON).unwrap();
        assert_eq!(f, br#"ZCKJ0023{"Command":"Heartbeat"}"#.to_vec());
        assert!(encode(&"x".repeat(1025)).is_err());
        let mut d = HeartbeatDecoder::new();
        d.push(b"noiseZCKJ12x4");
        d.push(&f);
        d.push(&encode(r#"{"Command":"Event","x":1}"#).unwrap());
        let a = d.next_body().unwrap();
        assert!(is_heartbeat(&a));
        let b = d.next_body().unwrap();
        assert!(!is_heartbeat(&b));
        assert_eq!(d.next_body(), None);
        assert!(!is_heartbeat(b"not json"));
    }

    #[test]
    fn fuzz_random_bytes_never_panic() {
        let mut rng = SimRng::new(13, 1);
        let good = encode(HEARTBEAT_JSON).unwrap();
        for case in 0..5000u64 {
            let mut wire: Vec<u8> = if case % 2 == 0 {
                (0..rng.next_u64() % 100)
                    .map(|_| rng.next_u64() as u8)
                    .collect()
            } else {
                good.clone()
            };
            if let Some(b) = wire.get_mut((rng.next_u64() % 31) as usize) {
                *b = rng.next_u64() as u8;
            }
            let mut d = HeartbeatDecoder::new();
            d.push(&wire);
            while let Some(b) = d.next_body() {
                let _ = is_heartbeat(&b);
            }
        }
    }
}
