//! Recorded V4L2 byte streams: a file of raw frames exactly as a driver hands them over
//! (bytes, sequence, flags, kernel timestamp, how long after it the frame was dequeued),
//! plus stall and disconnect events. [`StreamWriter`] records one (from a device, or from
//! the simulated camera for tests); [`ReplaySource`] plays one back through the camera's
//! pipeline as if a card were plugged in. It is a test and playback source, selected in a
//! rig file with `replay = "stream.bin"`.
//!
//! Layout (little-endian): a 40-byte header (`FUMIV4L2`, version u16, fourcc u32, width
//! u32, height u32, fps f64, yuv u8, 9 reserved bytes), then records: a kind byte (1 frame,
//! 2 stall, 3 disconnect); a frame continues with sequence u32, flags u32, timestamp ns
//! u64, dequeue delay ns u64, length u32 and the bytes.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::config::{CaptureFormat, ReplayEnd, YuvMatrix};
use crate::error::V4l2Error;
use crate::source::{Dequeued, FrameSource, SourceInfo};

const MAGIC: &[u8; 8] = b"FUMIV4L2";
const VERSION: u16 = 1;
const HEADER_LEN: u64 = 40;
const KIND_FRAME: u8 = 1;
const KIND_STALL: u8 = 2;
const KIND_DISCONNECT: u8 = 3;
/// Frames larger than this are refused as corrupt files (a 4K YUYV frame is 16.6 MB).
const MAX_FRAME_BYTES: u32 = 64 << 20;

/// The header of a recorded stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamHeader {
    /// Pixel format of the frames.
    pub format: CaptureFormat,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Nominal rate (Hz).
    pub fps: f64,
    /// YUYV colour matrix (never `Auto`).
    pub yuv: YuvMatrix,
}

fn yuv_code(m: YuvMatrix) -> u8 {
    match m {
        YuvMatrix::Auto | YuvMatrix::Bt601 => 0,
        YuvMatrix::Bt601Full => 1,
        YuvMatrix::Bt709 => 2,
    }
}

/// One record of a stream.
#[derive(Debug, Clone, PartialEq)]
pub enum Record {
    /// A frame as dequeued.
    Frame(Dequeued),
    /// From here on the device delivers nothing.
    Stall,
    /// Here the device went away.
    Disconnect,
}

/// Writes a recorded stream.
#[derive(Debug)]
pub struct StreamWriter {
    out: BufWriter<File>,
    path: PathBuf,
}

impl StreamWriter {
    /// Creates `path` and writes the header.
    pub fn create(path: impl AsRef<Path>, header: StreamHeader) -> Result<Self, V4l2Error> {
        let path = path.as_ref().to_path_buf();
        let io = |op, e| V4l2Error::Io {
            op,
            path: path.display().to_string(),
            source: e,
        };
        let file = File::create(&path).map_err(|e| io("creating", e))?;
        let mut out = BufWriter::with_capacity(1 << 20, file);
        let mut h = Vec::with_capacity(HEADER_LEN as usize);
        h.extend_from_slice(MAGIC);
        h.extend_from_slice(&VERSION.to_le_bytes());
        h.extend_from_slice(&header.format.fourcc().to_le_bytes());
        h.extend_from_slice(&header.width.to_le_bytes());
        h.extend_from_slice(&header.height.to_le_bytes());
        h.extend_from_slice(&header.fps.to_le_bytes());
        h.push(yuv_code(header.yuv));
        h.resize(HEADER_LEN as usize, 0);
        out.write_all(&h).map_err(|e| io("writing", e))?;
        Ok(StreamWriter { out, path })
    }

    /// Appends a record.
    pub fn push(&mut self, record: &Record) -> Result<(), V4l2Error> {
        let r = match record {
            Record::Frame(f) => {
                let len = u32::try_from(f.data.len())
                    .ok()
                    .filter(|&n| n <= MAX_FRAME_BYTES)
                    .ok_or_else(|| V4l2Error::Config(format!("frame of {} bytes", f.data.len())))?;
                let delay = f.dequeued_at.saturating_sub(f.timestamp);
                let mut head = Vec::with_capacity(29);
                head.push(KIND_FRAME);
                head.extend_from_slice(&f.sequence.to_le_bytes());
                head.extend_from_slice(&f.flags.to_le_bytes());
                head.extend_from_slice(&(f.timestamp.as_nanos() as u64).to_le_bytes());
                head.extend_from_slice(&(delay.as_nanos() as u64).to_le_bytes());
                head.extend_from_slice(&len.to_le_bytes());
                self.out
                    .write_all(&head)
                    .and_then(|_| self.out.write_all(&f.data))
            }
            Record::Stall => self.out.write_all(&[KIND_STALL]),
            Record::Disconnect => self.out.write_all(&[KIND_DISCONNECT]),
        };
        r.map_err(|e| V4l2Error::Io {
            op: "writing",
            path: self.path.display().to_string(),
            source: e,
        })
    }

    /// Flushes and closes the file.
    pub fn finish(mut self) -> Result<(), V4l2Error> {
        self.out
            .flush()
            .and_then(|_| self.out.get_ref().sync_all())
            .map_err(|e| V4l2Error::Io {
                op: "writing",
                path: self.path.display().to_string(),
                source: e,
            })
    }
}

/// Reads a recorded stream record by record.
#[derive(Debug)]
pub struct StreamReader {
    input: BufReader<File>,
    path: String,
    header: StreamHeader,
    offset: u64,
}

impl StreamReader {
    /// Opens `path` and checks its header.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, V4l2Error> {
        let path_s = path.as_ref().display().to_string();
        let file = File::open(path.as_ref()).map_err(|e| V4l2Error::Io {
            op: "reading",
            path: path_s.clone(),
            source: e,
        })?;
        let mut input = BufReader::with_capacity(1 << 20, file);
        let bad = |detail: String| V4l2Error::BadStream {
            path: path_s.clone(),
            detail,
        };
        let mut h = [0u8; HEADER_LEN as usize];
        input
            .read_exact(&mut h)
            .map_err(|e| bad(format!("header: {e}")))?;
        if &h[..8] != MAGIC {
            return Err(bad("not a recorded V4L2 stream (bad magic)".into()));
        }
        let u32_at = |i: usize| u32::from_le_bytes([h[i], h[i + 1], h[i + 2], h[i + 3]]);
        let version = u16::from_le_bytes([h[8], h[9]]);
        if version != VERSION {
            return Err(bad(format!(
                "version {version}, this build reads {VERSION}"
            )));
        }
        let fourcc = u32_at(10);
        let format = CaptureFormat::from_fourcc(fourcc).ok_or_else(|| {
            bad(format!(
                "pixel format {:?} is not YUYV or MJPG",
                crate::sys::fourcc_name(fourcc)
            ))
        })?;
        let (width, height) = (u32_at(14), u32_at(18));
        let mut fb = [0u8; 8];
        fb.copy_from_slice(&h[22..30]);
        let fps = f64::from_le_bytes(fb);
        if width == 0 || height == 0 || width % 2 == 1 || width > 16384 || height > 16384 {
            return Err(bad(format!("frame size {width}x{height}")));
        }
        if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
            return Err(bad(format!("frame rate {fps}")));
        }
        let yuv = match h[30] {
            0 => YuvMatrix::Bt601,
            1 => YuvMatrix::Bt601Full,
            2 => YuvMatrix::Bt709,
            other => return Err(bad(format!("colour matrix code {other}"))),
        };
        Ok(StreamReader {
            input,
            path: path_s,
            header: StreamHeader {
                format,
                width,
                height,
                fps,
                yuv,
            },
            offset: HEADER_LEN,
        })
    }

    /// The header.
    pub fn header(&self) -> StreamHeader {
        self.header
    }

    /// Back to the first record.
    pub fn rewind(&mut self) -> Result<(), V4l2Error> {
        self.input
            .seek(SeekFrom::Start(HEADER_LEN))
            .map_err(|e| V4l2Error::Io {
                op: "reading",
                path: self.path.clone(),
                source: e,
            })?;
        self.offset = HEADER_LEN;
        Ok(())
    }

    /// The next record; `None` at a clean end of file. A record cut short is an error
    /// naming its offset.
    pub fn next_record(&mut self) -> Result<Option<Record>, V4l2Error> {
        let at = self.offset;
        let bad = |detail: String| V4l2Error::BadStream {
            path: self.path.clone(),
            detail: format!("record at byte {at}: {detail}"),
        };
        let mut kind = [0u8; 1];
        match self.input.read(&mut kind) {
            Ok(0) => return Ok(None),
            Ok(_) => {}
            Err(e) => return Err(bad(e.to_string())),
        }
        self.offset += 1;
        match kind[0] {
            KIND_STALL => Ok(Some(Record::Stall)),
            KIND_DISCONNECT => Ok(Some(Record::Disconnect)),
            KIND_FRAME => {
                let mut h = [0u8; 28];
                self.input
                    .read_exact(&mut h)
                    .map_err(|e| bad(format!("frame header cut short: {e}")))?;
                let u32_at = |i: usize| u32::from_le_bytes([h[i], h[i + 1], h[i + 2], h[i + 3]]);
                let u64_at = |i: usize| {
                    let mut b = [0u8; 8];
                    b.copy_from_slice(&h[i..i + 8]);
                    u64::from_le_bytes(b)
                };
                let len = u32_at(24);
                if len > MAX_FRAME_BYTES {
                    return Err(bad(format!("frame length {len} bytes")));
                }
                let mut data = vec![0u8; len as usize];
                self.input
                    .read_exact(&mut data)
                    .map_err(|e| bad(format!("frame of {len} bytes cut short: {e}")))?;
                self.offset += 28 + len as u64;
                let timestamp = Duration::from_nanos(u64_at(8));
                Ok(Some(Record::Frame(Dequeued {
                    data,
                    sequence: u32_at(0),
                    flags: u32_at(4),
                    timestamp,
                    dequeued_at: timestamp + Duration::from_nanos(u64_at(16)),
                })))
            }
            other => Err(bad(format!("unknown record kind {other}"))),
        }
    }
}

/// Plays a recorded stream as a [`FrameSource`]. At its recorded pace a frame is handed
/// over when its recorded dequeue time comes round (relative to the first frame); as fast
/// as possible otherwise. Looping keeps sequence numbers and timestamps increasing.
#[derive(Debug)]
pub struct ReplaySource {
    reader: StreamReader,
    info: SourceInfo,
    realtime: bool,
    end: ReplayEnd,
    origin: Instant,
    first_ts: Option<Duration>,
    last: Option<(Duration, u32)>,
    loop_shift: (Duration, u32),
    pending: Option<Dequeued>,
    stalled: bool,
}

impl ReplaySource {
    /// Opens a recorded stream.
    pub fn open(path: impl AsRef<Path>, realtime: bool, end: ReplayEnd) -> Result<Self, V4l2Error> {
        let reader = StreamReader::open(path.as_ref())?;
        let h = reader.header();
        let p = path.as_ref().display().to_string();
        Ok(ReplaySource {
            info: SourceInfo {
                card: format!("replay of {p}"),
                driver: "replay".into(),
                bus: p.clone(),
                path: p,
                format: h.format,
                width: h.width,
                height: h.height,
                fps: h.fps,
                yuv: h.yuv,
            },
            reader,
            realtime,
            end,
            origin: Instant::now(),
            first_ts: None,
            last: None,
            loop_shift: (Duration::ZERO, 0),
            pending: None,
            stalled: false,
        })
    }

    fn read_frame(&mut self) -> Result<Option<Dequeued>, V4l2Error> {
        loop {
            match self.reader.next_record()? {
                Some(Record::Frame(mut f)) => {
                    let first = *self.first_ts.get_or_insert(f.timestamp);
                    let delay = f.dequeued_at.saturating_sub(f.timestamp);
                    f.timestamp = f.timestamp.saturating_sub(first) + self.loop_shift.0;
                    f.dequeued_at = f.timestamp + delay;
                    f.sequence = f.sequence.wrapping_add(self.loop_shift.1);
                    self.last = Some((f.timestamp, f.sequence));
                    return Ok(Some(f));
                }
                Some(Record::Stall) => {
                    self.stalled = true;
                    return Ok(None);
                }
                Some(Record::Disconnect) => {
                    return Err(self.disconnected("the recording says the device went away"));
                }
                None => match self.end {
                    ReplayEnd::Loop => {
                        let Some((ts, seq)) = self.last else {
                            return Err(V4l2Error::BadStream {
                                path: self.info.path.clone(),
                                detail: "no frames to loop over".into(),
                            });
                        };
                        self.loop_shift = (
                            ts + Duration::from_secs_f64(1.0 / self.info.fps),
                            seq.wrapping_add(1),
                        );
                        self.first_ts = None;
                        self.reader.rewind()?;
                    }
                    ReplayEnd::Stall => {
                        self.stalled = true;
                        return Ok(None);
                    }
                    ReplayEnd::Disconnect => return Err(self.disconnected("end of the recording")),
                },
            }
        }
    }

    fn disconnected(&self, reason: &str) -> V4l2Error {
        V4l2Error::Disconnected {
            device: self.info.path.clone(),
            reason: reason.into(),
        }
    }
}

impl FrameSource for ReplaySource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn start(&mut self) -> Result<(), V4l2Error> {
        self.reader.rewind()?;
        self.origin = Instant::now();
        self.first_ts = None;
        self.last = None;
        self.loop_shift = (Duration::ZERO, 0);
        self.pending = None;
        self.stalled = false;
        Ok(())
    }

    fn next(&mut self, wait: Duration) -> Result<Option<Dequeued>, V4l2Error> {
        if self.stalled {
            std::thread::sleep(wait);
            return Ok(None);
        }
        let frame = match self.pending.take() {
            Some(f) => f,
            None => match self.read_frame()? {
                Some(f) => f,
                None => {
                    std::thread::sleep(wait);
                    return Ok(None);
                }
            },
        };
        if self.realtime {
            let due = frame.dequeued_at;
            let now = self.origin.elapsed();
            if due > now {
                if due - now > wait {
                    std::thread::sleep(wait);
                    self.pending = Some(frame);
                    return Ok(None);
                }
                std::thread::sleep(due - now);
            }
            // Handed over now: its age is what it was when recorded, plus any lateness.
            let mut f = frame;
            f.dequeued_at = self.origin.elapsed().max(f.dequeued_at);
            return Ok(Some(f));
        }
        Ok(Some(frame))
    }

    fn stop(&mut self) -> Result<(), V4l2Error> {
        self.pending = None;
        Ok(())
    }
}
