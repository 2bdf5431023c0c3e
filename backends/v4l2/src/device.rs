//! A V4L2 capture node as a [`FrameSource`], and the listing of nodes and their formats
//! that `fastumi devices --probe` prints.

use std::time::Duration;

use serde::Serialize;

use crate::config::{CaptureFormat, V4l2Config, YuvMatrix};
use crate::error::V4l2Error;
use crate::source::{Dequeued, FrameSource, SourceInfo};
use crate::sys;

/// One frame size a format offers, with its frame rates (Hz).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameSize {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Discrete frame rates (Hz); empty when the driver gives a range.
    pub fps: Vec<f64>,
}

/// One pixel format a node offers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FormatInfo {
    /// FourCC, e.g. `YUYV`, `MJPG`.
    pub fourcc: String,
    /// The driver's description.
    pub description: String,
    /// Whether this backend can convert it.
    pub supported: bool,
    /// Discrete sizes (empty when the driver gives a stepwise range).
    pub sizes: Vec<FrameSize>,
}

/// One `/dev/video*` node.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProbedDevice {
    /// The node.
    pub path: String,
    /// Card name.
    pub card: String,
    /// Driver.
    pub driver: String,
    /// Bus info (USB port).
    pub bus: String,
    /// Whether it is a video capture node with streaming I/O (UVC metadata nodes are not).
    pub capture: bool,
    /// Its formats (capture nodes only).
    pub formats: Vec<FormatInfo>,
    /// Why it could not be queried, if it could not.
    pub error: Option<String>,
}

/// The `/dev/video*` nodes, sorted by number.
pub fn video_nodes() -> Vec<String> {
    let mut nodes: Vec<(u32, String)> = std::fs::read_dir("/dev")
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter_map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    let n = name.strip_prefix("video")?.parse::<u32>().ok()?;
                    Some((n, format!("/dev/{name}")))
                })
                .collect()
        })
        .unwrap_or_default();
    nodes.sort();
    nodes.into_iter().map(|(_, p)| p).collect()
}

/// Queries every `/dev/video*` node: name, capabilities, formats, sizes and rates.
pub fn probe() -> Vec<ProbedDevice> {
    video_nodes().iter().map(|p| probe_node(p)).collect()
}

#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
fn probe_node(path: &str) -> ProbedDevice {
    let mut out = ProbedDevice {
        path: path.into(),
        card: String::new(),
        driver: String::new(),
        bus: String::new(),
        capture: false,
        formats: Vec::new(),
        error: None,
    };
    let r = (|| -> Result<(), V4l2Error> {
        let dev = sys::Device::open(path)?;
        let cap = dev.query_cap()?;
        out.card = sys::c_text(&cap.card);
        out.driver = sys::c_text(&cap.driver);
        out.bus = sys::c_text(&cap.bus_info);
        out.capture = is_capture(&cap);
        if !out.capture {
            return Ok(());
        }
        for i in 0..64 {
            let Some(d) = dev.enum_format(i)? else { break };
            let mut sizes = Vec::new();
            for j in 0..64 {
                let Some(s) = dev.enum_frame_size(d.pixelformat, j)? else {
                    break;
                };
                if s.type_ != sys::FRMSIZE_TYPE_DISCRETE {
                    break;
                }
                let (w, h) = (s.size[0], s.size[1]);
                let mut fps = Vec::new();
                for k in 0..32 {
                    let Some(iv) = dev.enum_frame_interval(d.pixelformat, w, h, k)? else {
                        break;
                    };
                    if iv.type_ != sys::FRMIVAL_TYPE_DISCRETE {
                        break;
                    }
                    if iv.interval[0] > 0 {
                        fps.push(iv.interval[1] as f64 / iv.interval[0] as f64);
                    }
                }
                sizes.push(FrameSize {
                    width: w,
                    height: h,
                    fps,
                });
            }
            out.formats.push(FormatInfo {
                fourcc: sys::fourcc_name(d.pixelformat),
                description: sys::c_text(&d.description),
                supported: CaptureFormat::from_fourcc(d.pixelformat).is_some(),
                sizes,
            });
        }
        Ok(())
    })();
    if let Err(e) = r {
        out.error = Some(e.to_string());
    }
    out
}

#[cfg(not(all(target_os = "linux", target_pointer_width = "64")))]
fn probe_node(path: &str) -> ProbedDevice {
    ProbedDevice {
        path: path.into(),
        card: String::new(),
        driver: String::new(),
        bus: String::new(),
        capture: false,
        formats: Vec::new(),
        error: Some("V4L2 capture needs 64-bit Linux".into()),
    }
}

#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
fn is_capture(cap: &sys::Capability) -> bool {
    let caps = if cap.capabilities & sys::CAP_DEVICE_CAPS != 0 {
        cap.device_caps
    } else {
        cap.capabilities
    };
    caps & sys::CAP_VIDEO_CAPTURE != 0 && caps & sys::CAP_STREAMING != 0
}

/// A V4L2 capture node, configured and ready to stream.
#[derive(Debug)]
pub struct DeviceSource {
    #[cfg(all(target_os = "linux", target_pointer_width = "64"))]
    dev: sys::Device,
    info: SourceInfo,
    buffers: u32,
}

impl DeviceSource {
    /// Opens the node `config.device`, or the first capture node whose card name contains
    /// `config.card`, or `/dev/video0`; sets format, size and rate and checks the driver
    /// took them.
    #[cfg(all(target_os = "linux", target_pointer_width = "64"))]
    pub fn open(config: &V4l2Config) -> Result<Self, V4l2Error> {
        let path = match (&config.device, &config.card) {
            (Some(p), _) => p.clone(),
            (None, Some(card)) => find_card(card)?,
            (None, None) => "/dev/video0".into(),
        };
        let dev = sys::Device::open(&path)?;
        let cap = dev.query_cap()?;
        if !is_capture(&cap) {
            return Err(V4l2Error::Unsupported {
                device: path,
                what: format!(
                    "{:?} is not a streaming video capture node (a UVC metadata node? use the ...-video-index0 one)",
                    sys::c_text(&cap.card)
                ),
            });
        }
        let want = config.format.fourcc();
        let pix = dev.set_format(config.width, config.height, want)?;
        if pix.pixelformat != want || pix.width != config.width || pix.height != config.height {
            let offered = probe_node(&path)
                .formats
                .iter()
                .map(|f| {
                    let sizes: Vec<String> = f
                        .sizes
                        .iter()
                        .map(|s| format!("{}x{}", s.width, s.height))
                        .collect();
                    format!("{} [{}]", f.fourcc, sizes.join(" "))
                })
                .collect::<Vec<_>>()
                .join("; ");
            return Err(V4l2Error::Unsupported {
                device: path,
                what: format!(
                    "asked for {} {}x{}, the driver chose {} {}x{}; it offers: {offered}",
                    sys::fourcc_name(want),
                    config.width,
                    config.height,
                    sys::fourcc_name(pix.pixelformat),
                    pix.width,
                    pix.height
                ),
            });
        }
        if config.format == CaptureFormat::Yuyv
            && pix.bytesperline != 0
            && pix.bytesperline != config.width * 2
        {
            return Err(V4l2Error::Unsupported {
                device: path,
                what: format!(
                    "rows of {} bytes (padded); this backend needs {} for {} px",
                    pix.bytesperline,
                    config.width * 2,
                    config.width
                ),
            });
        }
        let fps = match dev.set_frame_rate(config.fps) {
            Ok(f) => f,
            Err(e) => {
                tracing::warn!(
                    "{path}: could not set {} fps ({e}); using the driver's rate",
                    config.fps
                );
                config.fps as f64
            }
        };
        let yuv = match (pix.ycbcr_enc, pix.quantization) {
            (sys::YCBCR_ENC_709, sys::QUANTIZATION_FULL_RANGE) => YuvMatrix::Bt601Full,
            (sys::YCBCR_ENC_709, _) => YuvMatrix::Bt709,
            (_, sys::QUANTIZATION_FULL_RANGE) => YuvMatrix::Bt601Full,
            _ => YuvMatrix::Bt601,
        };
        let info = SourceInfo {
            card: sys::c_text(&cap.card),
            driver: sys::c_text(&cap.driver),
            bus: sys::c_text(&cap.bus_info),
            path: path.clone(),
            format: config.format,
            width: pix.width,
            height: pix.height,
            fps,
            yuv,
        };
        Ok(DeviceSource {
            dev,
            info,
            buffers: config.buffers,
        })
    }

    /// V4L2 needs 64-bit Linux.
    #[cfg(not(all(target_os = "linux", target_pointer_width = "64")))]
    pub fn open(config: &V4l2Config) -> Result<Self, V4l2Error> {
        Err(V4l2Error::Unsupported {
            device: config.device.clone().unwrap_or_default(),
            what: "V4L2 capture needs 64-bit Linux".into(),
        })
    }
}

/// The first capture node whose card name contains `card` (case-insensitive).
#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
fn find_card(card: &str) -> Result<String, V4l2Error> {
    let want = card.to_lowercase();
    let all = probe();
    all.iter()
        .find(|d| d.capture && d.card.to_lowercase().contains(&want))
        .map(|d| d.path.clone())
        .ok_or_else(|| V4l2Error::NoSuchCard {
            card: card.into(),
            found: if all.is_empty() {
                "no /dev/video* devices".into()
            } else {
                all.iter()
                    .map(|d| {
                        format!(
                            "{} {:?}{}",
                            d.path,
                            d.card,
                            if d.capture { "" } else { " (not capture)" }
                        )
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            },
        })
}

impl FrameSource for DeviceSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    #[cfg(all(target_os = "linux", target_pointer_width = "64"))]
    fn start(&mut self) -> Result<(), V4l2Error> {
        self.dev.start_streaming(self.buffers)
    }

    #[cfg(all(target_os = "linux", target_pointer_width = "64"))]
    fn next(&mut self, wait: Duration) -> Result<Option<Dequeued>, V4l2Error> {
        self.dev.dequeue(wait)
    }

    #[cfg(all(target_os = "linux", target_pointer_width = "64"))]
    fn stop(&mut self) -> Result<(), V4l2Error> {
        self.dev.stop_streaming()
    }

    #[cfg(not(all(target_os = "linux", target_pointer_width = "64")))]
    fn start(&mut self) -> Result<(), V4l2Error> {
        let _ = self.buffers;
        Err(V4l2Error::Unsupported {
            device: self.info.path.clone(),
            what: "V4L2".into(),
        })
    }

    #[cfg(not(all(target_os = "linux", target_pointer_width = "64")))]
    fn next(&mut self, _wait: Duration) -> Result<Option<Dequeued>, V4l2Error> {
        Err(V4l2Error::Unsupported {
            device: self.info.path.clone(),
            what: "V4L2".into(),
        })
    }

    #[cfg(not(all(target_os = "linux", target_pointer_width = "64")))]
    fn stop(&mut self) -> Result<(), V4l2Error> {
        Ok(())
    }
}
