//! Writes `models/demo_policy.onnx`, the policy `fastumi demo` runs on the simulated xArm 6:
//! `cargo run -p fastumi-policy --example make_demo_policy`. Deterministic (no training, no
//! downloaded weights); a test checks that the committed file is what this writes.

use fastumi_policy::onnx_build::{DEMO_GOAL_GRIPPER, DEMO_GOAL_XYZ_M, demo_policy};

fn main() -> std::io::Result<()> {
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/demo_policy.onnx");
    let bytes = demo_policy(DEMO_GOAL_XYZ_M, DEMO_GOAL_GRIPPER);
    std::fs::write(&out, &bytes)?;
    println!("wrote {} ({} bytes)", out.display(), bytes.len());
    Ok(())
}
