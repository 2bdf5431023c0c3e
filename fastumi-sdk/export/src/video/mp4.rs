//! A minimal MP4 writer for one AV1 video track: `ftyp`, one `mdat` written as samples
//! arrive, `moov` at the end (so memory holds only the sample table, never the frames).
//! The boxes are encoded by `mp4-atom`.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use mp4_atom::{
    Atom, Av01, Av1c, Co64, Codec, Colr, Dinf, Dref, Encode, FourCC, Ftyp, Hdlr, Mdhd, Mdia, Minf,
    Moov, Mvhd, Stbl, Stco, Stsc, StscEntry, Stsd, Stss, Stsz, StszSamples, Stts, SttsEntry, Tkhd,
    Trak, Url, Visual, Vmhd,
};

use super::EncodedVideo;
use super::av1::{COLOUR, PIXEL_RANGE};
use crate::error::ExportError;

/// Writes the samples of consecutive episodes into one `.mp4`.
pub struct Mp4Writer {
    path: PathBuf,
    out: BufWriter<File>,
    fps: u32,
    width: u32,
    height: u32,
    config: Option<Vec<u8>>,
    mdat_start: u64,
    offset: u64,
    sizes: Vec<u32>,
    offsets: Vec<u64>,
    keyframes: Vec<u32>,
}

impl Mp4Writer {
    /// Creates the file and writes its header.
    pub fn create(path: &Path, fps: u32) -> Result<Self, ExportError> {
        let io = |e| ExportError::Io(path.to_path_buf(), e);
        let mut out = BufWriter::new(File::create(path).map_err(io)?);
        let mut head = Vec::new();
        Ftyp {
            major_brand: FourCC::new(b"isom"),
            minor_version: 512,
            compatible_brands: vec![
                FourCC::new(b"isom"),
                FourCC::new(b"iso2"),
                FourCC::new(b"av01"),
                FourCC::new(b"mp41"),
            ],
        }
        .encode(&mut head)?;
        let mdat_start = head.len() as u64;
        // `mdat` with a 64-bit size (size field 1), patched in `finish`.
        head.extend_from_slice(&1u32.to_be_bytes());
        head.extend_from_slice(b"mdat");
        head.extend_from_slice(&0u64.to_be_bytes());
        out.write_all(&head).map_err(io)?;
        Ok(Mp4Writer {
            path: path.to_path_buf(),
            out,
            fps,
            width: 0,
            height: 0,
            config: None,
            mdat_start,
            offset: head.len() as u64,
            sizes: Vec::new(),
            offsets: Vec::new(),
            keyframes: Vec::new(),
        })
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.sizes.len() as u64
    }

    /// Bytes written so far (about the final file size; the `moov` adds ~16 bytes a frame).
    pub fn bytes(&self) -> u64 {
        self.offset
    }

    /// Whether `video` can join this file: same size and codec configuration as what is
    /// already in it (the samples are not re-encoded).
    pub fn accepts(&self, video: &EncodedVideo) -> bool {
        match &self.config {
            None => true,
            Some(c) => {
                *c == video.config && (self.width, self.height) == (video.width, video.height)
            }
        }
    }

    /// Appends an episode's samples; its first frame is at `frames()` before the call. The
    /// first sample must be a keyframe.
    pub fn append(&mut self, video: &EncodedVideo) -> Result<(), ExportError> {
        if !self.accepts(video) {
            return Err(ExportError::Encoder(
                "an episode with another size or codec configuration cannot join this mp4".into(),
            ));
        }
        if video.samples.first().is_some_and(|s| !s.keyframe) {
            return Err(ExportError::Encoder(
                "an episode's first frame is not a keyframe".into(),
            ));
        }
        if self.config.is_none() {
            self.config = Some(video.config.clone());
            self.width = video.width;
            self.height = video.height;
        }
        for s in &video.samples {
            let len = u32::try_from(s.data.len())
                .map_err(|_| ExportError::Encoder("a frame of more than 4 GiB".into()))?;
            self.out
                .write_all(&s.data)
                .map_err(|e| ExportError::Io(self.path.clone(), e))?;
            self.offsets.push(self.offset);
            self.sizes.push(len);
            self.offset += len as u64;
            if s.keyframe {
                self.keyframes.push(self.sizes.len() as u32);
            }
        }
        Ok(())
    }

    /// Patches the `mdat` size, writes the `moov` and syncs the file.
    pub fn finish(mut self) -> Result<(), ExportError> {
        let io = |p: &Path, e| ExportError::Io(p.to_path_buf(), e);
        let config = self.config.clone().unwrap_or_default();
        let av1c = decode_av1c(&config)?;
        let n = self.sizes.len() as u32;
        let duration_ms = (n as u64 * 1000).div_ceil(self.fps.max(1) as u64);
        let (stco, co64) = if self.offset > u32::MAX as u64 {
            (
                None,
                Some(Co64 {
                    entries: self.offsets.clone(),
                }),
            )
        } else {
            let entries = self.offsets.iter().map(|&o| o as u32).collect();
            (Some(Stco { entries }), None)
        };
        let moov = Moov {
            mvhd: Mvhd {
                timescale: 1000,
                duration: duration_ms,
                rate: 1.into(),
                volume: 1.into(),
                next_track_id: 2,
                ..Default::default()
            },
            trak: vec![Trak {
                tkhd: Tkhd {
                    track_id: 1,
                    duration: duration_ms,
                    enabled: true,
                    width: (self.width as u16).into(),
                    height: (self.height as u16).into(),
                    ..Default::default()
                },
                edts: None,
                meta: None,
                mdia: Mdia {
                    // The media time base is exactly 1/fps: frame k is at k/fps.
                    mdhd: Mdhd {
                        timescale: self.fps,
                        duration: n as u64,
                        language: "und".into(),
                        ..Default::default()
                    },
                    hdlr: Hdlr {
                        handler: FourCC::new(b"vide"),
                        name: "fastumi".into(),
                    },
                    minf: Minf {
                        vmhd: Some(Vmhd::default()),
                        smhd: None,
                        dinf: Dinf {
                            dref: Dref {
                                urls: vec![Url {
                                    location: String::new(),
                                }],
                            },
                        },
                        stbl: Stbl {
                            stsd: Stsd {
                                codecs: vec![Codec::Av01(Av01 {
                                    visual: Visual {
                                        data_reference_index: 1,
                                        width: self.width as u16,
                                        height: self.height as u16,
                                        ..Default::default()
                                    },
                                    av1c,
                                    btrt: None,
                                    // The same colour as the sequence header's.
                                    colr: Some(Colr::Nclx {
                                        colour_primaries: COLOUR.color_primaries as u16,
                                        transfer_characteristics: COLOUR.transfer_characteristics
                                            as u16,
                                        matrix_coefficients: COLOUR.matrix_coefficients as u16,
                                        full_range_flag: PIXEL_RANGE
                                            == rav1e::prelude::PixelRange::Full,
                                    }),
                                    pasp: None,
                                    taic: None,
                                })],
                            },
                            stts: Stts {
                                entries: vec![SttsEntry {
                                    sample_count: n,
                                    sample_delta: 1,
                                }],
                            },
                            ctts: None,
                            stss: Some(Stss {
                                entries: self.keyframes.clone(),
                            }),
                            // One chunk per sample: episodes of any length need no bookkeeping.
                            stsc: Stsc {
                                entries: vec![StscEntry {
                                    first_chunk: 1,
                                    samples_per_chunk: 1,
                                    sample_description_index: 1,
                                }],
                            },
                            stsz: Stsz {
                                samples: StszSamples::Different {
                                    sizes: self.sizes.clone(),
                                },
                            },
                            stco,
                            co64,
                            saiz: None,
                            saio: None,
                        },
                    },
                },
            }],
            meta: None,
            mvex: None,
            udta: None,
        };
        let mut tail = Vec::new();
        moov.encode(&mut tail)?;
        let path = self.path.clone();
        self.out.write_all(&tail).map_err(|e| io(&path, e))?;
        let mdat_size = self.offset - self.mdat_start;
        self.out
            .seek(SeekFrom::Start(self.mdat_start + 8))
            .map_err(|e| io(&path, e))?;
        self.out
            .write_all(&mdat_size.to_be_bytes())
            .map_err(|e| io(&path, e))?;
        let file = self
            .out
            .into_inner()
            .map_err(|e| io(&path, e.into_error()))?;
        file.sync_all().map_err(|e| io(&path, e))
    }
}

/// Parses rav1e's `av1C` record (marker/version byte, three bytes of fields, config OBUs)
/// with mp4-atom, so the box is re-encoded exactly.
fn decode_av1c(record: &[u8]) -> Result<Av1c, ExportError> {
    let mut body = record;
    Av1c::decode_body(&mut body)
        .map_err(|e| ExportError::Encoder(format!("the encoder's av1C record does not parse: {e}")))
}
