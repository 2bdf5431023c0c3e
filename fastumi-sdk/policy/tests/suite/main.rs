//! The crate's integration tests, one binary (each test binary links tract; one link instead
//! of five keeps the suite quick to build).

#![allow(clippy::unwrap_used)]

mod adapters_roundtrip;
mod interop_onnxruntime;
mod interop_openpi;
mod onnx_policy;
mod openpi_loopback;
