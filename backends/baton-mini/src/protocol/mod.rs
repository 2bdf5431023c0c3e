//! The MINI's wire formats as pure functions over bytes, shared by the client and the
//! simulator so there is one definition of each:
//!
//! - [`odom`]: the 65-byte fast-odometry frame of TCP 9994;
//! - [`stream`]: the 32-byte-header frames of `GET /Stream?Channel=1` (status, pose + twist);
//! - [`heartbeat`]: the `ZCKJ` + 4-digit length + JSON framing of the keep-alive port;
//! - [`http`]: the HTTP/1.0 requests and replies of the control port 8000.
//!
//! Every decoder takes bytes from a peer and never panics on them: a frame that does not
//! check out is counted and skipped, and the stream decoders resynchronize on the next
//! header (`fuzz` tests in each module).

pub mod heartbeat;
pub mod http;
pub mod odom;
pub mod stream;

/// The sum of `bytes` modulo 256, the MINI's checksum.
pub fn checksum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0u8, |s, b| s.wrapping_add(*b))
}

/// Little-endian `f32` at `at` (the caller has checked the length).
pub(crate) fn f32_at(b: &[u8], at: usize) -> f32 {
    let mut a = [0u8; 4];
    if let Some(s) = b.get(at..at + 4) {
        a.copy_from_slice(s);
    }
    f32::from_le_bytes(a)
}

/// Little-endian `u32` at `at` (the caller has checked the length).
pub(crate) fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut a = [0u8; 4];
    if let Some(s) = b.get(at..at + 4) {
        a.copy_from_slice(s);
    }
    u32::from_le_bytes(a)
}

/// Little-endian `f64` at `at` (the caller has checked the length).
pub(crate) fn f64_at(b: &[u8], at: usize) -> f64 {
    let mut a = [0u8; 8];
    if let Some(s) = b.get(at..at + 8) {
        a.copy_from_slice(s);
    }
    f64::from_le_bytes(a)
}

/// Bytes received but not yet decoded, read from the front without shifting on every
/// frame: consumed bytes are dropped only when they are most of the buffer.
#[derive(Debug, Default, Clone)]
pub(crate) struct ByteQueue {
    buf: Vec<u8>,
    start: usize,
}

impl ByteQueue {
    pub(crate) fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 && self.start * 2 >= self.buf.len() {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    pub(crate) fn bytes(&self) -> &[u8] {
        self.buf.get(self.start..).unwrap_or(&[])
    }

    pub(crate) fn consume(&mut self, n: usize) {
        self.start = (self.start + n).min(self.buf.len());
    }

    pub(crate) fn len(&self) -> usize {
        self.buf.len() - self.start
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checksum_wraps_modulo_256() {
        assert_eq!(checksum(&[]), 0);
        assert_eq!(checksum(&[0xff, 0x02]), 0x01);
    }

    #[test]
    fn the_byte_queue_keeps_order_across_compaction() {
        let mut q = ByteQueue::default();
        q.push(&[1, 2, 3, 4]);
        q.consume(3);
        q.push(&[5, 6]);
        assert_eq!(q.bytes(), &[4, 5, 6]);
        q.consume(10);
        assert_eq!(q.len(), 0);
    }
}
