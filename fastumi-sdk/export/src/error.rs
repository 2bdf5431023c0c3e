//! This crate's error, and how it maps into [`fastumi_sdk::Error`].

use std::path::PathBuf;

use fastumi_sdk::{Error, ErrorKind};

/// What can go wrong while writing an export (bad input episodes are reported as
/// [`fastumi_sdk::Error::InvalidData`] naming the episode instead).
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Writing or renaming a file failed.
    #[error("writing {0}: {1}")]
    Io(PathBuf, #[source] std::io::Error),
    /// The parquet writer refused the data.
    #[error("parquet: {0}")]
    Parquet(#[from] parquet::errors::ParquetError),
    /// Arrow refused to build a column.
    #[error("arrow: {0}")]
    Arrow(#[from] arrow_schema::ArrowError),
    /// The video encoder or muxer failed.
    #[error("video: {0}")]
    Encoder(String),
    /// An MP4 box did not encode.
    #[error("mp4: {0}")]
    Mp4(#[from] mp4_atom::Error),
    /// The MCAP writer failed.
    #[error("mcap: {0}")]
    Mcap(#[from] mcap::McapError),
    /// A JPEG did not encode.
    #[error("jpeg: {0}")]
    Jpeg(#[from] jpeg_encoder::EncodingError),
    /// JSON did not serialize.
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
}

impl From<ExportError> for Error {
    fn from(e: ExportError) -> Self {
        let kind = match &e {
            ExportError::Io(..) => ErrorKind::Io,
            ExportError::Encoder(_) | ExportError::Jpeg(_) => ErrorKind::Unsupported,
            _ => ErrorKind::InvalidData,
        };
        Error::backend(kind, "fastumi-export", e)
    }
}
