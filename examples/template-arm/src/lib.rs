#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod client;
mod config;
mod error;
pub mod protocol;
pub mod sim;

pub use client::{TemplateArm, template_model};
pub use config::TemplateConfig;
pub use error::TemplateError;
