#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod error;
pub mod image;
pub mod lerobot;
mod mcap_export;
pub mod schemas;
pub mod stats;
pub mod video;

pub use error::ExportError;
pub use lerobot::{
    ActionMode, EpisodeOutcome, LerobotEvent, LerobotOptions, LerobotSummary, Tasks, export_lerobot,
};
pub use mcap_export::{McapOptions, McapSummary, export_mcap};
