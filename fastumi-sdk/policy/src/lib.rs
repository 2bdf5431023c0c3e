#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod adapter;
pub mod bench;
pub mod error;
pub mod interop;
pub mod msgpack_numpy;
pub mod onnx;
pub mod onnx_build;
pub mod openpi;
pub mod server;
pub mod session;
pub mod spec;
pub mod stats;
pub mod worker;

pub use adapter::Adapter;
pub use error::{PolicyError, policy_error_of};
pub use onnx::{OnnxModel, OnnxPolicy};
pub use openpi::{ClientOptions, OpenPiClient, OpenPiPolicy};
pub use session::{Bounded, RunBounds, RunReport, SimDevices, run_on_sim, run_policy};
pub use spec::{ActionLayout, PolicySpec, StatePart};
pub use stats::PolicyStats;

/// The demo policy `fastumi demo` runs (made by `examples/make_demo_policy.rs`).
pub const DEMO_POLICY_ONNX: &[u8] = include_bytes!("../models/demo_policy.onnx");
