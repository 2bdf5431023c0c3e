//! The fast-odometry frame of TCP 9994: 65 bytes, little-endian.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 2 | header `66 10` |
//! | 2 | 28 | pose, 7 x f32: px py pz qx qy qz qw |
//! | 30 | 24 | twist, 6 x f32: vx vy vz wx wy wz |
//! | 54 | 8 | `t_s`, f64 seconds |
//! | 62 | 1 | checksum: sum of bytes 2..=61 mod 256 |
//! | 63 | 2 | trailer `55 99` |
//!
//! The vendor's receiver reads exactly 65 bytes and gives up on anything else; this one
//! reads a byte stream, resynchronizes on the header after garbage and checks checksum and
//! trailer, so one corrupt frame costs one pose, not the link.

use super::{ByteQueue, checksum, f32_at, f64_at};

/// Length of a frame.
pub const FRAME_LEN: usize = 65;
/// The header bytes.
pub const HEADER: [u8; 2] = [0x66, 0x10];
/// The trailer bytes.
pub const TRAILER: [u8; 2] = [0x55, 0x99];
const CHECKSUM_AT: usize = 62;

/// One fast-odometry frame, as the device sends it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FastOdom {
    /// Position x, y, z (metres, UNVERIFIED).
    pub position: [f32; 3],
    /// Orientation quaternion x, y, z, w.
    pub orientation_xyzw: [f32; 4],
    /// Linear velocity x, y, z (m/s; body or world frame UNVERIFIED).
    pub linear_velocity: [f32; 3],
    /// Angular velocity x, y, z (rad/s).
    pub angular_velocity: [f32; 3],
    /// The device's timestamp (s; its clock UNVERIFIED).
    pub t_s: f64,
}

/// Why a 65-byte candidate frame was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum OdomFrameError {
    /// Not 65 bytes.
    #[error("fast-odometry frame is {0} bytes, expected 65")]
    Length(usize),
    /// The first two bytes are not `66 10`.
    #[error("fast-odometry frame starts with {0:02x?}, expected 66 10")]
    Header([u8; 2]),
    /// The checksum byte does not match the payload.
    #[error("fast-odometry checksum 0x{got:02x}, payload sums to 0x{expected:02x}")]
    Checksum {
        /// What the payload sums to.
        expected: u8,
        /// What the frame carries.
        got: u8,
    },
    /// The last two bytes are not `55 99`.
    #[error("fast-odometry frame ends with {0:02x?}, expected 55 99")]
    Trailer([u8; 2]),
}

impl FastOdom {
    /// The 65 bytes of this frame.
    pub fn encode(&self) -> [u8; FRAME_LEN] {
        let mut f = [0u8; FRAME_LEN];
        f[..2].copy_from_slice(&HEADER);
        let floats = self
            .position
            .iter()
            .chain(&self.orientation_xyzw)
            .chain(&self.linear_velocity)
            .chain(&self.angular_velocity);
        for (i, v) in floats.enumerate() {
            f[2 + 4 * i..6 + 4 * i].copy_from_slice(&v.to_le_bytes());
        }
        f[54..62].copy_from_slice(&self.t_s.to_le_bytes());
        f[CHECKSUM_AT] = checksum(&f[2..CHECKSUM_AT]);
        f[63..].copy_from_slice(&TRAILER);
        f
    }

    /// Decodes exactly one frame, checking header, checksum and trailer.
    pub fn decode(frame: &[u8]) -> Result<FastOdom, OdomFrameError> {
        if frame.len() != FRAME_LEN {
            return Err(OdomFrameError::Length(frame.len()));
        }
        let pair = |at: usize| [frame[at], frame[at + 1]];
        if pair(0) != HEADER {
            return Err(OdomFrameError::Header(pair(0)));
        }
        let expected = checksum(&frame[2..CHECKSUM_AT]);
        if frame[CHECKSUM_AT] != expected {
            return Err(OdomFrameError::Checksum {
                expected,
                got: frame[CHECKSUM_AT],
            });
        }
        if pair(63) != TRAILER {
            return Err(OdomFrameError::Trailer(pair(63)));
        }
        let f = |i: usize| f32_at(frame, 2 + 4 * i);
        Ok(FastOdom {
            position: [f(0), f(1), f(2)],
            orientation_xyzw: [f(3), f(4), f(5), f(6)],
            linear_velocity: [f(7), f(8), f(9)],
            angular_velocity: [f(10), f(11), f(12)],
            t_s: f64_at(frame, 54),
        })
    }
}

/// What the stream decoder has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OdomStats {
    /// Good frames.
    pub frames: u64,
    /// Frames rejected for their checksum.
    pub checksum_errors: u64,
    /// Frames rejected for their trailer.
    pub trailer_errors: u64,
    /// Bytes skipped while looking for a header.
    pub skipped_bytes: u64,
}

/// Frames out of a TCP byte stream, resynchronizing on `66 10`.
#[derive(Debug, Default, Clone)]
pub struct OdomDecoder {
    queue: ByteQueue,
    stats: OdomStats,
}

impl OdomDecoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends bytes read from the socket.
    pub fn push(&mut self, bytes: &[u8]) {
        self.queue.push(bytes);
    }

    /// The next good frame, or `None` until more bytes arrive. Rejected frames are counted
    /// in [`stats`](Self::stats) and skipped one byte at a time, so a header inside a
    /// corrupt frame's payload is tried too.
    pub fn next_frame(&mut self) -> Option<FastOdom> {
        loop {
            let bytes = self.queue.bytes();
            let Some(at) = find_header(bytes) else {
                // Keep a trailing 0x66: it may be the first half of a header.
                let keep = usize::from(bytes.last() == Some(&HEADER[0]));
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
            let frame = bytes.get(..FRAME_LEN)?;
            match FastOdom::decode(frame) {
                Ok(f) => {
                    self.queue.consume(FRAME_LEN);
                    self.stats.frames += 1;
                    return Some(f);
                }
                Err(e) => {
                    match e {
                        OdomFrameError::Checksum { .. } => self.stats.checksum_errors += 1,
                        OdomFrameError::Trailer(_) => self.stats.trailer_errors += 1,
                        OdomFrameError::Length(_) | OdomFrameError::Header(_) => {}
                    }
                    self.stats.skipped_bytes += 1;
                    self.queue.consume(1);
                }
            }
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> OdomStats {
        self.stats
    }

    /// Bytes waiting for the rest of a frame.
    pub fn pending(&self) -> usize {
        self.queue.len()
    }
}

fn find_header(b: &[u8]) -> Option<usize> {
    b.windows(2).position(|w| w == HEADER)
}

/// The baseline the decoder is measured against: the same fields read at fixed offsets,
/// with no header search, checksum or trailer check (what the vendor's `recv(65)` +
/// `memcpy` does). Returns the sum of the timestamps so the work cannot be optimized away.
pub fn plain_parse(bytes: &[u8]) -> f64 {
    bytes
        .chunks_exact(FRAME_LEN)
        .map(|f| f64_at(f, 54) + f64::from(f32_at(f, 2)))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use fastumi_sdk::sim::SimRng;

    /// The reference's test vector (built from the layout, not captured).
    const VECTOR: &str = "66100000803f00000040000040400000000000000000000000000000803fcdcccc3dcdcc4c3e9a99993e0ad7233c0ad7a33c8fc2f53c00002040fc54d941595599";

    fn hex(s: &str) -> Vec<u8> {
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
            .collect()
    }

    fn vector_frame() -> FastOdom {
        FastOdom {
            position: [1.0, 2.0, 3.0],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            linear_velocity: [0.1, 0.2, 0.3],
            angular_velocity: [0.01, 0.02, 0.03],
            t_s: 1_700_000_000.5,
        }
    }

    #[test]
    fn the_reference_test_vector_decodes_and_encodes_byte_for_byte() {
        let bytes = hex(VECTOR);
        assert_eq!(bytes.len(), FRAME_LEN);
        assert_eq!(bytes[CHECKSUM_AT], 0x59);
        let f = FastOdom::decode(&bytes).unwrap();
        assert_eq!(f, vector_frame());
        assert_eq!(f.encode().to_vec(), bytes);
    }

    #[test]
    fn each_check_rejects_its_corruption() {
        let good = vector_frame().encode();
        let mut b = good;
        b[10] ^= 0x01;
        assert!(matches!(
            FastOdom::decode(&b),
            Err(OdomFrameError::Checksum { got: 0x59, .. })
        ));
        let mut b = good;
        b[64] = 0x98;
        assert_eq!(
            FastOdom::decode(&b),
            Err(OdomFrameError::Trailer([0x55, 0x98]))
        );
        let mut b = good;
        b[0] = 0x67;
        assert_eq!(
            FastOdom::decode(&b),
            Err(OdomFrameError::Header([0x67, 0x10]))
        );
        assert_eq!(
            FastOdom::decode(&good[..64]),
            Err(OdomFrameError::Length(64))
        );
    }

    #[test]
    fn the_decoder_resyncs_after_garbage_and_corrupt_frames_in_any_chunking() {
        let a = vector_frame();
        let b = FastOdom { t_s: 2.0, ..a };
        let mut corrupt = a.encode();
        corrupt[20] ^= 0xff;
        let mut wire = vec![0x66, 0x00, 0x10, 0x99, 0x66];
        wire.extend(a.encode());
        wire.extend(corrupt);
        wire.extend([0x55, 0x99, 0x66]);
        wire.extend(b.encode());
        for chunk in [1, 2, 7, 64, 65, 1000] {
            let mut d = OdomDecoder::new();
            let mut got = Vec::new();
            for c in wire.chunks(chunk) {
                d.push(c);
                while let Some(f) = d.next_frame() {
                    got.push(f.t_s);
                }
            }
            assert_eq!(got, vec![a.t_s, b.t_s], "chunk {chunk}");
            let s = d.stats();
            assert_eq!(s.frames, 2);
            assert_eq!(s.checksum_errors, 1, "chunk {chunk}");
            assert_eq!(d.pending(), 0);
            // 5 bytes of garbage, the corrupt frame, 3 more.
            assert_eq!(s.skipped_bytes, 5 + 65 + 3, "chunk {chunk}");
        }
    }

    #[test]
    fn fuzz_random_and_mutated_bytes_never_panic_and_never_yield_a_bad_frame() {
        let mut rng = SimRng::new(11, 1);
        let good = vector_frame().encode();
        let started = std::time::Instant::now();
        for case in 0..5000u64 {
            let mut wire = Vec::new();
            match case % 3 {
                0 => wire.extend((0..rng.next_u64() % 300).map(|_| rng.next_u64() as u8)),
                1 => {
                    let mut f = good;
                    let i = (rng.next_u64() % FRAME_LEN as u64) as usize;
                    f[i] = rng.next_u64() as u8;
                    wire.extend(f);
                }
                _ => {
                    wire.extend(good);
                    let cut = (rng.next_u64() % FRAME_LEN as u64) as usize;
                    wire.truncate(cut);
                    wire.extend((0..rng.next_u64() % 40).map(|_| 0x66));
                }
            }
            let mut d = OdomDecoder::new();
            d.push(&wire);
            while let Some(f) = d.next_frame() {
                // Anything it accepts passes every check when re-encoded.
                assert!(FastOdom::decode(&f.encode()).is_ok());
            }
            let _ = FastOdom::decode(&wire);
        }
        assert!(started.elapsed() < std::time::Duration::from_secs(20));
    }

    #[test]
    fn plain_parse_reads_the_same_fields() {
        let f = vector_frame();
        let v = plain_parse(&f.encode());
        assert_eq!(v, f.t_s + 1.0);
    }
}
