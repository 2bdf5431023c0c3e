#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod client;
pub mod config;
pub mod error;
pub mod http;
pub mod settings;
pub mod sim;

pub use client::{
    CameraState, GoPro, KeepAlive, WebcamStatus, prepare_blocking, supported_options,
};
pub use config::{GoProControlConfig, usb_address};
pub use error::{BACKEND, GoProError};
