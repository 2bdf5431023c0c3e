//! Frames of the HTTP stream `GET /Stream?Channel=1` on port 8000: a 32-byte little-endian
//! header, then `length` payload bytes.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic u32 0x33CCCC33 (wire `33 cc cc 33`) |
//! | 4 | 4 | u32 frame type |
//! | 8 | 8 | f64 timestamp (units and clock UNVERIFIED) |
//! | 16 | 4 | u32 seq |
//! | 20 | 4 | u32 width |
//! | 24 | 4 | u32 height |
//! | 28 | 4 | u32 payload length |
//!
//! The client uses type [`TYPE_SYSTEM_STATE`] (the status is the payload's last byte) and
//! type [`TYPE_POSE_TWIST`] (one or more 52-byte records of 7 + 6 f32). The stream ends when
//! the host sends [`BYE`].

use super::{ByteQueue, f32_at, f64_at, u32_at};

/// The header's magic number.
pub const MAGIC: u32 = 0x33CC_CC33;
/// Header length.
pub const HEADER_LEN: usize = 32;
/// Payloads this long or longer are refused, as the vendor's SDK does (5 MiB).
pub const MAX_PAYLOAD: usize = 5 * 1024 * 1024;
/// Frame type of the system state.
pub const TYPE_SYSTEM_STATE: u32 = 8;
/// Frame type of pose + twist records.
pub const TYPE_POSE_TWIST: u32 = 26;
/// Bytes of one pose + twist record.
pub const POSE_TWIST_LEN: usize = 52;
/// What the host sends to end the stream.
pub const BYE: &[u8] = b"Bye";

/// A frame's header.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamHeader {
    /// Frame type.
    pub kind: u32,
    /// Timestamp as sent.
    pub timestamp: f64,
    /// Sequence number.
    pub seq: u32,
    /// Image width (0 for non-image frames).
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Payload length.
    pub length: u32,
}

/// A whole frame.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamFrame {
    /// The header.
    pub header: StreamHeader,
    /// The payload.
    pub payload: Vec<u8>,
}

/// One type-26 record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseTwist {
    /// Position x, y, z.
    pub position: [f32; 3],
    /// Orientation x, y, z, w.
    pub orientation_xyzw: [f32; 4],
    /// Linear velocity.
    pub linear_velocity: [f32; 3],
    /// Angular velocity.
    pub angular_velocity: [f32; 3],
}

/// Why a stream payload does not decode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StreamPayloadError {
    /// A type-26 payload that is not a whole number of 52-byte records.
    #[error("pose+twist payload of {0} bytes is not a multiple of 52")]
    PoseLength(usize),
    /// A type-8 payload with no byte.
    #[error("system-state payload is empty")]
    EmptyStatus,
}

/// Encodes a frame.
pub fn encode_frame(kind: u32, timestamp: f64, seq: u32, payload: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(HEADER_LEN + payload.len());
    f.extend(MAGIC.to_le_bytes());
    f.extend(kind.to_le_bytes());
    f.extend(timestamp.to_le_bytes());
    f.extend(seq.to_le_bytes());
    f.extend(0u32.to_le_bytes());
    f.extend(0u32.to_le_bytes());
    f.extend((payload.len() as u32).to_le_bytes());
    f.extend_from_slice(payload);
    f
}

impl PoseTwist {
    /// The record's 52 bytes.
    pub fn encode(&self) -> [u8; POSE_TWIST_LEN] {
        let mut b = [0u8; POSE_TWIST_LEN];
        let floats = self
            .position
            .iter()
            .chain(&self.orientation_xyzw)
            .chain(&self.linear_velocity)
            .chain(&self.angular_velocity);
        for (i, v) in floats.enumerate() {
            b[4 * i..4 * i + 4].copy_from_slice(&v.to_le_bytes());
        }
        b
    }

    /// Every record of a type-26 payload (a frame may carry several).
    pub fn decode_all(payload: &[u8]) -> Result<Vec<PoseTwist>, StreamPayloadError> {
        if payload.len() % POSE_TWIST_LEN != 0 {
            return Err(StreamPayloadError::PoseLength(payload.len()));
        }
        Ok(payload
            .chunks_exact(POSE_TWIST_LEN)
            .map(|r| {
                let f = |i: usize| f32_at(r, 4 * i);
                PoseTwist {
                    position: [f(0), f(1), f(2)],
                    orientation_xyzw: [f(3), f(4), f(5), f(6)],
                    linear_velocity: [f(7), f(8), f(9)],
                    angular_velocity: [f(10), f(11), f(12)],
                }
            })
            .collect())
    }
}

/// The status byte of a type-8 payload (its last byte).
pub fn status_byte(payload: &[u8]) -> Result<u8, StreamPayloadError> {
    payload
        .last()
        .copied()
        .ok_or(StreamPayloadError::EmptyStatus)
}

/// What the stream decoder has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamStats {
    /// Whole frames.
    pub frames: u64,
    /// Bytes skipped while looking for the magic.
    pub skipped_bytes: u64,
    /// Headers refused for a payload length of 5 MiB or more.
    pub oversized: u64,
}

/// Frames out of the stream's bytes, resynchronizing byte by byte on the magic (as the
/// vendor's SDK does), which also skips any HTTP reply head before the first frame.
#[derive(Debug, Default, Clone)]
pub struct StreamDecoder {
    queue: ByteQueue,
    stats: StreamStats,
}

const MAGIC_BYTES: [u8; 4] = MAGIC.to_le_bytes();

impl StreamDecoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends bytes read from the socket.
    pub fn push(&mut self, bytes: &[u8]) {
        self.queue.push(bytes);
    }

    /// The next whole frame, or `None` until more bytes arrive.
    pub fn next_frame(&mut self) -> Option<StreamFrame> {
        loop {
            let bytes = self.queue.bytes();
            let Some(at) = bytes.windows(4).position(|w| w == MAGIC_BYTES) else {
                let keep = bytes.len().min(3);
                let skip = bytes.len() - keep;
                self.stats.skipped_bytes += skip as u64;
                self.queue.consume(skip);
                return None;
            };
            if at > 0 {
                self.stats.skipped_bytes += at as u64;
                self.queue.consume(at);
            }
            let bytes = self.queue.bytes();
            let head = bytes.get(..HEADER_LEN)?;
            let header = StreamHeader {
                kind: u32_at(head, 4),
                timestamp: f64_at(head, 8),
                seq: u32_at(head, 16),
                width: u32_at(head, 20),
                height: u32_at(head, 24),
                length: u32_at(head, 28),
            };
            let len = header.length as usize;
            if len >= MAX_PAYLOAD {
                self.stats.oversized += 1;
                self.stats.skipped_bytes += 1;
                self.queue.consume(1);
                continue;
            }
            let payload = bytes.get(HEADER_LEN..HEADER_LEN + len)?.to_vec();
            self.queue.consume(HEADER_LEN + len);
            self.stats.frames += 1;
            return Some(StreamFrame { header, payload });
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> StreamStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fastumi_sdk::sim::SimRng;

    fn record() -> PoseTwist {
        PoseTwist {
            position: [1.0, 2.0, 3.0],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            linear_velocity: [0.1, 0.2, 0.3],
            angular_velocity: [0.01, 0.02, 0.03],
        }
    }

    #[test]
    fn header_layout_is_the_reference_one() {
        let f = encode_frame(TYPE_SYSTEM_STATE, 12.5, 7, &[0, 0, 8]);
        assert_eq!(&f[..4], &[0x33, 0xcc, 0xcc, 0x33]);
        assert_eq!(u32_at(&f, 4), 8);
        assert_eq!(f64_at(&f, 8), 12.5);
        assert_eq!(u32_at(&f, 16), 7);
        assert_eq!(u32_at(&f, 28), 3);
        assert_eq!(f.len(), HEADER_LEN + 3);
        let mut d = StreamDecoder::new();
        d.push(&f);
        let got = d.next_frame().unwrap();
        assert_eq!(status_byte(&got.payload), Ok(8));
        assert_eq!(got.header.seq, 7);
    }

    #[test]
    fn pose_twist_records_round_trip_several_per_frame() {
        let r = record();
        let b = r.encode();
        assert_eq!(&b[..4], &1.0f32.to_le_bytes());
        assert_eq!(&b[24..28], &1.0f32.to_le_bytes()); // qw at 24
        let mut payload = b.to_vec();
        payload.extend(
            PoseTwist {
                position: [4.0; 3],
                ..r
            }
            .encode(),
        );
        let all = PoseTwist::decode_all(&payload).unwrap();
        assert_eq!(all.len(), 2);
        assert_eq!(all[0], r);
        assert_eq!(all[1].position, [4.0; 3]);
        assert_eq!(
            PoseTwist::decode_all(&payload[..51]),
            Err(StreamPayloadError::PoseLength(51))
        );
        assert_eq!(status_byte(&[]), Err(StreamPayloadError::EmptyStatus));
    }

    #[test]
    fn the_decoder_skips_an_http_head_and_garbage_and_refuses_huge_lengths() {
        let mut wire = b"HTTP/1.0 200 OK\r\n\r\n".to_vec();
        wire.extend(encode_frame(TYPE_POSE_TWIST, 1.0, 1, &record().encode()));
        // A header that claims 5 MiB: skipped, not waited for.
        let mut huge = encode_frame(TYPE_POSE_TWIST, 2.0, 2, &[]);
        huge[28..32].copy_from_slice(&(MAX_PAYLOAD as u32).to_le_bytes());
        wire.extend(huge);
        wire.extend([0x33, 0xcc, 0x00]);
        wire.extend(encode_frame(TYPE_SYSTEM_STATE, 3.0, 3, &[7]));
        for chunk in [1, 5, 33, 4096] {
            let mut d = StreamDecoder::new();
            let mut seqs = Vec::new();
            for c in wire.chunks(chunk) {
                d.push(c);
                while let Some(f) = d.next_frame() {
                    seqs.push(f.header.seq);
                }
            }
            assert_eq!(seqs, vec![1, 3], "chunk {chunk}");
            assert_eq!(d.stats().oversized, 1);
        }
    }

    #[test]
    fn fuzz_random_and_mutated_bytes_never_panic() {
        let mut rng = SimRng::new(12, 1);
        let good = encode_frame(TYPE_POSE_TWIST, 1.0, 1, &record().encode());
        for case in 0..5000u64 {
            let mut wire = Vec::new();
            if case % 2 == 0 {
                wire.extend((0..rng.next_u64() % 200).map(|_| rng.next_u64() as u8));
            } else {
                wire.extend(&good);
                let i = (rng.next_u64() % good.len() as u64) as usize;
                wire[i] = rng.next_u64() as u8;
                wire.truncate((rng.next_u64() % (good.len() as u64 + 1)) as usize);
            }
            let mut d = StreamDecoder::new();
            d.push(&wire);
            while let Some(f) = d.next_frame() {
                let _ = PoseTwist::decode_all(&f.payload);
                let _ = status_byte(&f.payload);
            }
        }
    }
}
