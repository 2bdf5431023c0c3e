//! The raw V4L2 border: the few `linux/videodev2.h` structs and ioctls the backend needs,
//! declared by hand (no bindgen, so no libclang at build time) and checked against the
//! kernel header's sizes at compile time.
//!
//! Everything `unsafe` in the crate is in this file. What it hands out is safe:
//! [`Device`] owns the file descriptor and the mmapped buffers, every ioctl's return code
//! becomes a [`V4l2Error`], and a dequeued buffer is copied out and re-queued before
//! [`Device::dequeue`] returns, so no reference into driver memory escapes.
//!
//! Layouts are those of x86_64 and aarch64 Linux (`linux-libc-dev` 6.1: `v4l2_buffer` 88
//! bytes, `v4l2_format` 208, ...). On 32-bit targets `struct timeval` is smaller and the
//! layouts differ, so [`Device`] is compiled only for 64-bit Linux; elsewhere the
//! backend's device source reports that it is unsupported.

use std::time::Duration;

use crate::error::V4l2Error;

/// `V4L2_BUF_TYPE_VIDEO_CAPTURE`.
pub const BUF_TYPE_VIDEO_CAPTURE: u32 = 1;
/// `V4L2_MEMORY_MMAP`.
pub const MEMORY_MMAP: u32 = 1;
/// `V4L2_CAP_VIDEO_CAPTURE`.
pub const CAP_VIDEO_CAPTURE: u32 = 0x0000_0001;
/// `V4L2_CAP_STREAMING`.
pub const CAP_STREAMING: u32 = 0x0400_0000;
/// `V4L2_CAP_DEVICE_CAPS`: `device_caps` is valid (describes this node, not the whole card).
pub const CAP_DEVICE_CAPS: u32 = 0x8000_0000;
/// `V4L2_BUF_FLAG_ERROR`: the driver says the frame's data is damaged.
pub const BUF_FLAG_ERROR: u32 = 0x0000_0040;
/// `V4L2_BUF_FLAG_TIMESTAMP_MASK`.
pub const BUF_FLAG_TIMESTAMP_MASK: u32 = 0x0000_e000;
/// `V4L2_BUF_FLAG_TIMESTAMP_UNKNOWN`.
pub const BUF_FLAG_TIMESTAMP_UNKNOWN: u32 = 0x0000_0000;
/// `V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC`: the timestamp is on `CLOCK_MONOTONIC`.
pub const BUF_FLAG_TIMESTAMP_MONOTONIC: u32 = 0x0000_2000;
/// `V4L2_BUF_FLAG_TIMESTAMP_COPY`: copied from an output buffer (not a capture time).
pub const BUF_FLAG_TIMESTAMP_COPY: u32 = 0x0000_4000;
/// `V4L2_FIELD_NONE`: progressive frames.
pub const FIELD_NONE: u32 = 1;
/// `V4L2_FRMSIZE_TYPE_DISCRETE`.
pub const FRMSIZE_TYPE_DISCRETE: u32 = 1;
/// `V4L2_FRMIVAL_TYPE_DISCRETE`.
pub const FRMIVAL_TYPE_DISCRETE: u32 = 1;
/// `V4L2_YCBCR_ENC_709`.
pub const YCBCR_ENC_709: u32 = 2;
/// `V4L2_QUANTIZATION_FULL_RANGE`.
pub const QUANTIZATION_FULL_RANGE: u32 = 1;

/// `v4l2_fourcc(a, b, c, d)`.
pub const fn fourcc(code: &[u8; 4]) -> u32 {
    code[0] as u32 | (code[1] as u32) << 8 | (code[2] as u32) << 16 | (code[3] as u32) << 24
}

/// The four characters of a FourCC, for messages (`?` for unprintable bytes).
pub fn fourcc_name(code: u32) -> String {
    code.to_le_bytes()
        .iter()
        .map(|&b| {
            if b.is_ascii_graphic() || b == b' ' {
                b as char
            } else {
                '?'
            }
        })
        .collect()
}

/// `V4L2_PIX_FMT_YUYV`.
pub const PIX_FMT_YUYV: u32 = fourcc(b"YUYV");
/// `V4L2_PIX_FMT_MJPEG`.
pub const PIX_FMT_MJPEG: u32 = fourcc(b"MJPG");

/// `struct v4l2_capability`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct Capability {
    pub driver: [u8; 16],
    pub card: [u8; 32],
    pub bus_info: [u8; 32],
    pub version: u32,
    pub capabilities: u32,
    pub device_caps: u32,
    pub reserved: [u32; 3],
}

/// `struct v4l2_fmtdesc`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct FmtDesc {
    pub index: u32,
    pub type_: u32,
    pub flags: u32,
    pub description: [u8; 32],
    pub pixelformat: u32,
    pub mbus_code: u32,
    pub reserved: [u32; 3],
}

/// `struct v4l2_frmsizeenum` (the union as six words: discrete uses the first two).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct FrmSizeEnum {
    pub index: u32,
    pub pixel_format: u32,
    pub type_: u32,
    pub size: [u32; 6],
    pub reserved: [u32; 2],
}

/// `struct v4l2_frmivalenum` (the union as six words: discrete uses the first two).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct FrmIvalEnum {
    pub index: u32,
    pub pixel_format: u32,
    pub width: u32,
    pub height: u32,
    pub type_: u32,
    pub interval: [u32; 6],
    pub reserved: [u32; 2],
}

/// `struct v4l2_pix_format`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct PixFormat {
    pub width: u32,
    pub height: u32,
    pub pixelformat: u32,
    pub field: u32,
    pub bytesperline: u32,
    pub sizeimage: u32,
    pub colorspace: u32,
    pub priv_: u32,
    pub flags: u32,
    pub ycbcr_enc: u32,
    pub quantization: u32,
    pub xfer_func: u32,
}

/// `struct v4l2_format`: the 200-byte union starts at offset 8 because one of its members
/// (`v4l2_window`) holds pointers.
#[repr(C, align(8))]
#[derive(Debug, Clone, Copy)]
pub struct Format {
    pub type_: u32,
    pub pad: u32,
    pub pix: PixFormat,
    pub rest: [u8; 152],
}

/// `struct v4l2_requestbuffers`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct RequestBuffers {
    pub count: u32,
    pub type_: u32,
    pub memory: u32,
    pub capabilities: u32,
    pub flags: u8,
    pub reserved: [u8; 3],
}

/// `struct v4l2_timecode`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct Timecode {
    pub type_: u32,
    pub flags: u32,
    pub frames: u8,
    pub seconds: u8,
    pub minutes: u8,
    pub hours: u8,
    pub userbits: [u8; 4],
}

/// `struct v4l2_buffer` (single-planar; `m` as the 8-byte union, of which MMAP uses the
/// low 32 bits, `offset`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct Buffer {
    pub index: u32,
    pub type_: u32,
    pub bytesused: u32,
    pub flags: u32,
    pub field: u32,
    pub pad0: u32,
    pub timestamp_sec: i64,
    pub timestamp_usec: i64,
    pub timecode: Timecode,
    pub sequence: u32,
    pub memory: u32,
    pub m: u64,
    pub length: u32,
    pub reserved2: u32,
    pub request_fd: i32,
    pub pad1: u32,
}

/// `struct v4l2_fract`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct Fract {
    pub numerator: u32,
    pub denominator: u32,
}

/// `struct v4l2_captureparm` inside `struct v4l2_streamparm` (padded to its 200-byte
/// union).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct StreamParm {
    pub type_: u32,
    pub capability: u32,
    pub capturemode: u32,
    pub timeperframe: Fract,
    pub extendedmode: u32,
    pub readbuffers: u32,
    pub reserved: [u32; 4],
    pub rest: [u8; 160],
}

// The kernel header's sizes (x86_64, linux-libc-dev 6.1): a wrong field shifts everything
// after it, which these catch at compile time.
#[cfg(target_pointer_width = "64")]
const _: () = {
    assert!(std::mem::size_of::<Capability>() == 104);
    assert!(std::mem::size_of::<FmtDesc>() == 64);
    assert!(std::mem::size_of::<FrmSizeEnum>() == 44);
    assert!(std::mem::size_of::<FrmIvalEnum>() == 52);
    assert!(std::mem::size_of::<Format>() == 208);
    assert!(std::mem::size_of::<RequestBuffers>() == 20);
    assert!(std::mem::size_of::<Buffer>() == 88);
    assert!(std::mem::offset_of!(Buffer, timestamp_sec) == 24);
    assert!(std::mem::offset_of!(Buffer, sequence) == 56);
    assert!(std::mem::offset_of!(Buffer, m) == 64);
    assert!(std::mem::offset_of!(Buffer, length) == 72);
    assert!(std::mem::size_of::<StreamParm>() == 204);
};

/// `_IOC(dir, 'V', nr, size)`.
const fn ioc(dir: u32, nr: u32, size: usize) -> u32 {
    (dir << 30) | ((size as u32) << 16) | ((b'V' as u32) << 8) | nr
}
const IOC_WRITE: u32 = 1;
const IOC_READ: u32 = 2;
const fn ior<T>(nr: u32) -> u32 {
    ioc(IOC_READ, nr, std::mem::size_of::<T>())
}
const fn iow<T>(nr: u32) -> u32 {
    ioc(IOC_WRITE, nr, std::mem::size_of::<T>())
}
const fn iowr<T>(nr: u32) -> u32 {
    ioc(IOC_READ | IOC_WRITE, nr, std::mem::size_of::<T>())
}

/// The ioctl requests, computed as the header's macros do.
pub mod req {
    use super::*;
    pub const QUERYCAP: u32 = ior::<Capability>(0);
    pub const ENUM_FMT: u32 = iowr::<FmtDesc>(2);
    pub const G_FMT: u32 = iowr::<Format>(4);
    pub const S_FMT: u32 = iowr::<Format>(5);
    pub const REQBUFS: u32 = iowr::<RequestBuffers>(8);
    pub const QUERYBUF: u32 = iowr::<Buffer>(9);
    pub const QBUF: u32 = iowr::<Buffer>(15);
    pub const DQBUF: u32 = iowr::<Buffer>(17);
    pub const STREAMON: u32 = iow::<i32>(18);
    pub const STREAMOFF: u32 = iow::<i32>(19);
    pub const S_PARM: u32 = iowr::<StreamParm>(22);
    pub const ENUM_FRAMESIZES: u32 = iowr::<FrmSizeEnum>(74);
    pub const ENUM_FRAMEINTERVALS: u32 = iowr::<FrmIvalEnum>(75);
}

#[cfg(target_pointer_width = "64")]
const _: () = {
    // The numbers the reference lists for x86_64.
    assert!(req::QUERYCAP == 0x8068_5600);
    assert!(req::S_FMT == 0xC0D0_5605);
    assert!(req::REQBUFS == 0xC014_5608);
    assert!(req::QUERYBUF == 0xC058_5609);
    assert!(req::QBUF == 0xC058_560F);
    assert!(req::DQBUF == 0xC058_5611);
    assert!(req::STREAMON == 0x4004_5612);
    assert!(req::STREAMOFF == 0x4004_5613);
    assert!(req::S_PARM == 0xC0CC_5616);
};

/// A C string field (NUL-padded) as text.
pub fn c_text(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).trim().to_string()
}

/// One dequeued frame, copied out of the driver's buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dequeued {
    /// The frame's bytes (`bytesused` of them).
    pub data: Vec<u8>,
    /// `v4l2_buffer.flags`.
    pub flags: u32,
    /// `v4l2_buffer.sequence`.
    pub sequence: u32,
    /// `v4l2_buffer.timestamp` as a duration since the clock's origin.
    pub timestamp: Duration,
    /// `CLOCK_MONOTONIC` read right after the buffer was dequeued.
    pub dequeued_at: Duration,
}

/// `CLOCK_MONOTONIC` now, the clock V4L2 stamps frames on when it sets
/// [`BUF_FLAG_TIMESTAMP_MONOTONIC`].
pub fn monotonic_now() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    #[allow(unsafe_code)]
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return Duration::ZERO;
    }
    Duration::new(
        ts.tv_sec.max(0) as u64,
        ts.tv_nsec.clamp(0, 999_999_999) as u32,
    )
}

#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
pub use device::Device;

#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
mod device {
    use std::ffi::CString;
    use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
    use std::time::Duration;

    use super::*;

    /// An open V4L2 capture node with its mmapped buffers.
    #[derive(Debug)]
    pub struct Device {
        path: String,
        fd: OwnedFd,
        buffers: Vec<Mapping>,
        streaming: bool,
    }

    /// One mmapped driver buffer.
    #[derive(Debug)]
    struct Mapping {
        ptr: *mut libc::c_void,
        len: usize,
    }

    // SAFETY: the mapping is plain memory owned by this process; it is only read through
    // `&mut Device`, so moving the Device to another thread moves sole access with it.
    unsafe impl Send for Mapping {}

    impl Drop for Mapping {
        fn drop(&mut self) {
            // SAFETY: `ptr`/`len` come from a successful mmap and are unmapped once.
            unsafe {
                libc::munmap(self.ptr, self.len);
            }
        }
    }

    fn last_os_error(path: &str, op: &'static str) -> V4l2Error {
        V4l2Error::from_errno(path, op, std::io::Error::last_os_error())
    }

    impl Device {
        /// Opens a node non-blocking (dequeue waits with `poll`, so a stall is a timeout).
        pub fn open(path: &str) -> Result<Self, V4l2Error> {
            let c = CString::new(path).map_err(|_| V4l2Error::BadPath(path.into()))?;
            // SAFETY: `c` is a valid NUL-terminated path; the result is checked.
            let fd = unsafe {
                libc::open(
                    c.as_ptr(),
                    libc::O_RDWR | libc::O_NONBLOCK | libc::O_CLOEXEC,
                )
            };
            if fd < 0 {
                return Err(last_os_error(path, "open"));
            }
            Ok(Device {
                path: path.into(),
                // SAFETY: `fd` was just opened and is owned by nothing else.
                fd: unsafe { OwnedFd::from_raw_fd(fd) },
                buffers: Vec::new(),
                streaming: false,
            })
        }

        /// The node's path.
        pub fn path(&self) -> &str {
            &self.path
        }

        /// Runs one ioctl on `arg`, retrying on EINTR.
        fn ioctl<T>(&self, op: &'static str, request: u32, arg: &mut T) -> Result<(), V4l2Error> {
            loop {
                // SAFETY: every request number is paired with the struct type the kernel
                // header declares for it (sizes checked above), and `arg` is a valid,
                // exclusively borrowed instance of it for the duration of the call.
                let rc = unsafe {
                    libc::ioctl(
                        self.fd.as_raw_fd(),
                        request as _,
                        arg as *mut T as *mut libc::c_void,
                    )
                };
                if rc == 0 {
                    return Ok(());
                }
                let e = std::io::Error::last_os_error();
                if e.kind() != std::io::ErrorKind::Interrupted {
                    return Err(V4l2Error::from_errno(&self.path, op, e));
                }
            }
        }

        /// `VIDIOC_QUERYCAP`.
        pub fn query_cap(&self) -> Result<Capability, V4l2Error> {
            // SAFETY: an all-zero Capability is a valid value (plain integers and bytes).
            let mut cap: Capability = unsafe { std::mem::zeroed() };
            self.ioctl("VIDIOC_QUERYCAP", req::QUERYCAP, &mut cap)?;
            Ok(cap)
        }

        /// `VIDIOC_ENUM_FMT` for index `i`; `None` past the last.
        pub fn enum_format(&self, i: u32) -> Result<Option<FmtDesc>, V4l2Error> {
            // SAFETY: all-zero is a valid FmtDesc.
            let mut d: FmtDesc = unsafe { std::mem::zeroed() };
            d.index = i;
            d.type_ = BUF_TYPE_VIDEO_CAPTURE;
            match self.ioctl("VIDIOC_ENUM_FMT", req::ENUM_FMT, &mut d) {
                Ok(()) => Ok(Some(d)),
                Err(V4l2Error::Os { errno, .. }) if errno == libc::EINVAL => Ok(None),
                Err(e) => Err(e),
            }
        }

        /// `VIDIOC_ENUM_FRAMESIZES` for `fourcc`, index `i`; `None` past the last.
        pub fn enum_frame_size(
            &self,
            fourcc: u32,
            i: u32,
        ) -> Result<Option<FrmSizeEnum>, V4l2Error> {
            // SAFETY: all-zero is a valid FrmSizeEnum.
            let mut s: FrmSizeEnum = unsafe { std::mem::zeroed() };
            s.index = i;
            s.pixel_format = fourcc;
            match self.ioctl("VIDIOC_ENUM_FRAMESIZES", req::ENUM_FRAMESIZES, &mut s) {
                Ok(()) => Ok(Some(s)),
                Err(V4l2Error::Os { errno, .. }) if errno == libc::EINVAL => Ok(None),
                Err(e) => Err(e),
            }
        }

        /// `VIDIOC_ENUM_FRAMEINTERVALS`; `None` past the last.
        pub fn enum_frame_interval(
            &self,
            fourcc: u32,
            width: u32,
            height: u32,
            i: u32,
        ) -> Result<Option<FrmIvalEnum>, V4l2Error> {
            // SAFETY: all-zero is a valid FrmIvalEnum.
            let mut s: FrmIvalEnum = unsafe { std::mem::zeroed() };
            s.index = i;
            s.pixel_format = fourcc;
            s.width = width;
            s.height = height;
            match self.ioctl(
                "VIDIOC_ENUM_FRAMEINTERVALS",
                req::ENUM_FRAMEINTERVALS,
                &mut s,
            ) {
                Ok(()) => Ok(Some(s)),
                Err(V4l2Error::Os { errno, .. }) if errno == libc::EINVAL => Ok(None),
                Err(e) => Err(e),
            }
        }

        /// `VIDIOC_G_FMT` of the capture queue.
        pub fn get_format(&self) -> Result<PixFormat, V4l2Error> {
            // SAFETY: all-zero is a valid Format.
            let mut f: Format = unsafe { std::mem::zeroed() };
            f.type_ = BUF_TYPE_VIDEO_CAPTURE;
            self.ioctl("VIDIOC_G_FMT", req::G_FMT, &mut f)?;
            Ok(f.pix)
        }

        /// `VIDIOC_S_FMT`: asks for a size and FourCC; returns what the driver chose.
        pub fn set_format(
            &self,
            width: u32,
            height: u32,
            fourcc: u32,
        ) -> Result<PixFormat, V4l2Error> {
            // SAFETY: all-zero is a valid Format.
            let mut f: Format = unsafe { std::mem::zeroed() };
            f.type_ = BUF_TYPE_VIDEO_CAPTURE;
            f.pix.width = width;
            f.pix.height = height;
            f.pix.pixelformat = fourcc;
            f.pix.field = FIELD_NONE;
            self.ioctl("VIDIOC_S_FMT", req::S_FMT, &mut f)?;
            Ok(f.pix)
        }

        /// `VIDIOC_S_PARM`: asks for a frame rate; returns the one the driver chose (Hz).
        pub fn set_frame_rate(&self, fps: u32) -> Result<f64, V4l2Error> {
            // SAFETY: all-zero is a valid StreamParm.
            let mut p: StreamParm = unsafe { std::mem::zeroed() };
            p.type_ = BUF_TYPE_VIDEO_CAPTURE;
            p.timeperframe = Fract {
                numerator: 1,
                denominator: fps.max(1),
            };
            self.ioctl("VIDIOC_S_PARM", req::S_PARM, &mut p)?;
            let f = p.timeperframe;
            Ok(if f.numerator > 0 {
                f.denominator as f64 / f.numerator as f64
            } else {
                fps as f64
            })
        }

        /// `VIDIOC_REQBUFS` + `VIDIOC_QUERYBUF` + mmap + `VIDIOC_QBUF` for `count` buffers,
        /// then `VIDIOC_STREAMON`.
        pub fn start_streaming(&mut self, count: u32) -> Result<(), V4l2Error> {
            let mut rb = RequestBuffers {
                count,
                type_: BUF_TYPE_VIDEO_CAPTURE,
                memory: MEMORY_MMAP,
                ..Default::default()
            };
            self.ioctl("VIDIOC_REQBUFS", req::REQBUFS, &mut rb)?;
            if rb.count == 0 {
                return Err(V4l2Error::NoBuffers(self.path.clone()));
            }
            self.buffers.clear();
            for index in 0..rb.count {
                let mut b = Buffer {
                    index,
                    type_: BUF_TYPE_VIDEO_CAPTURE,
                    memory: MEMORY_MMAP,
                    ..Default::default()
                };
                self.ioctl("VIDIOC_QUERYBUF", req::QUERYBUF, &mut b)?;
                let len = b.length as usize;
                // For MMAP the union's `offset` is its low 32 bits on little-endian targets.
                let offset = (b.m & 0xffff_ffff) as libc::off_t;
                // SAFETY: length and offset are the driver's for this buffer; the fd is open;
                // the result is checked against MAP_FAILED.
                let ptr = unsafe {
                    libc::mmap(
                        std::ptr::null_mut(),
                        len,
                        libc::PROT_READ | libc::PROT_WRITE,
                        libc::MAP_SHARED,
                        self.fd.as_raw_fd(),
                        offset,
                    )
                };
                if ptr == libc::MAP_FAILED {
                    return Err(last_os_error(&self.path, "mmap"));
                }
                self.buffers.push(Mapping { ptr, len });
                self.ioctl("VIDIOC_QBUF", req::QBUF, &mut b)?;
            }
            let mut kind = BUF_TYPE_VIDEO_CAPTURE as i32;
            self.ioctl("VIDIOC_STREAMON", req::STREAMON, &mut kind)?;
            self.streaming = true;
            Ok(())
        }

        /// `VIDIOC_STREAMOFF` and release of the buffers.
        pub fn stop_streaming(&mut self) -> Result<(), V4l2Error> {
            if self.streaming {
                self.streaming = false;
                let mut kind = BUF_TYPE_VIDEO_CAPTURE as i32;
                self.ioctl("VIDIOC_STREAMOFF", req::STREAMOFF, &mut kind)?;
            }
            self.buffers.clear();
            let mut rb = RequestBuffers {
                count: 0,
                type_: BUF_TYPE_VIDEO_CAPTURE,
                memory: MEMORY_MMAP,
                ..Default::default()
            };
            // Freeing the buffers can fail on drivers that do not support count 0; the
            // mappings are gone either way.
            let _ = self.ioctl("VIDIOC_REQBUFS", req::REQBUFS, &mut rb);
            Ok(())
        }

        /// Waits up to `timeout` for a frame; copies it out and re-queues the buffer.
        /// `Ok(None)` on timeout.
        pub fn dequeue(&mut self, timeout: Duration) -> Result<Option<Dequeued>, V4l2Error> {
            let mut pfd = libc::pollfd {
                fd: self.fd.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            };
            let ms = timeout.as_millis().min(i32::MAX as u128) as i32;
            // SAFETY: one valid pollfd, count 1.
            let rc = unsafe { libc::poll(&mut pfd, 1, ms) };
            if rc < 0 {
                let e = std::io::Error::last_os_error();
                if e.kind() == std::io::ErrorKind::Interrupted {
                    return Ok(None);
                }
                return Err(V4l2Error::from_errno(&self.path, "poll", e));
            }
            if rc == 0 {
                return Ok(None);
            }
            if pfd.revents & (libc::POLLERR | libc::POLLHUP | libc::POLLNVAL) != 0
                && pfd.revents & libc::POLLIN == 0
            {
                return Err(V4l2Error::Disconnected {
                    device: self.path.clone(),
                    reason: format!(
                        "poll reported 0x{:x} (device gone or stream stopped)",
                        pfd.revents
                    ),
                });
            }
            let mut b = Buffer {
                type_: BUF_TYPE_VIDEO_CAPTURE,
                memory: MEMORY_MMAP,
                ..Default::default()
            };
            match self.ioctl("VIDIOC_DQBUF", req::DQBUF, &mut b) {
                Ok(()) => {}
                Err(V4l2Error::Os { errno, .. }) if errno == libc::EAGAIN => return Ok(None),
                Err(e) => return Err(e),
            }
            let dequeued_at = monotonic_now();
            let Some(map) = self.buffers.get(b.index as usize) else {
                return Err(V4l2Error::Protocol {
                    device: self.path.clone(),
                    detail: format!(
                        "driver returned buffer index {} of {}",
                        b.index,
                        self.buffers.len()
                    ),
                });
            };
            let used = (b.bytesused as usize).min(map.len);
            // SAFETY: the driver handed buffer `index` back to us (DQBUF) and will not write
            // it until we QBUF it again below; `used <= len` of the mapping.
            let data = unsafe { std::slice::from_raw_parts(map.ptr as *const u8, used) }.to_vec();
            let frame = Dequeued {
                data,
                flags: b.flags,
                sequence: b.sequence,
                timestamp: Duration::new(
                    b.timestamp_sec.max(0) as u64,
                    (b.timestamp_usec.clamp(0, 999_999) * 1000) as u32,
                ),
                dequeued_at,
            };
            self.ioctl("VIDIOC_QBUF", req::QBUF, &mut b)?;
            Ok(Some(frame))
        }
    }

    impl Drop for Device {
        fn drop(&mut self) {
            let _ = self.stop_streaming();
        }
    }
}
