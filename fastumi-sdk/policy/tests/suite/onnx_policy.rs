//! Local ONNX policies: the committed demo model, the checks made before anything moves,
//! and a run on the simulated xArm 6.

use std::path::Path;
use std::time::Duration;

use fastumi_policy::onnx_build::{
    DEMO_GOAL_GRIPPER, DEMO_GOAL_XYZ_M, DEMO_HORIZON, GraphBuilder, demo_policy, mlp_policy,
};
use fastumi_policy::session::{RunBounds, default_start_joints, tcp_kinematics};
use fastumi_policy::{
    Adapter, OnnxModel, OnnxPolicy, PolicyError, PolicySpec, SimDevices, policy_error_of,
    run_on_sim,
};
use fastumi_sdk::device::GripperProfile;
use fastumi_sdk::execution::ExecutionConfig;
use fastumi_sdk::kinematics::robots;
use fastumi_sdk::sim::ScenarioConfig;
use fastumi_sdk::{SimClock, sim_runtime};

fn adapter(spec: PolicySpec) -> Adapter {
    Adapter::new(spec, 6, 0.085).unwrap()
}

fn tmp(name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("fastumi-policy-onnx-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn the_committed_demo_model_is_what_its_generator_writes() {
    let generated = demo_policy(DEMO_GOAL_XYZ_M, DEMO_GOAL_GRIPPER);
    assert_eq!(
        fastumi_policy::DEMO_POLICY_ONNX,
        generated.as_slice(),
        "models/demo_policy.onnx is stale: cargo run -p fastumi-policy --example make_demo_policy"
    );
    assert!(generated.len() < 64 * 1024, "{} bytes", generated.len());
}

#[test]
fn a_missing_file_or_a_model_with_other_inputs_is_refused_by_name_before_anything_moves() {
    let spec = PolicySpec::onnx_default();
    let e =
        OnnxPolicy::load(Path::new("/nonexistent/policy.onnx"), adapter(spec.clone())).unwrap_err();
    assert!(e.to_string().contains("no such file"), "{e}");
    assert_eq!(e.kind(), fastumi_sdk::ErrorKind::Config);

    let junk = tmp("junk.onnx", b"this is not protobuf at all");
    let e = OnnxPolicy::load(&junk, adapter(spec.clone())).unwrap_err();
    assert!(e.to_string().contains("not an ONNX model"), "{e}");

    // Input named `obs`, not `state`.
    let mut g = GraphBuilder::new("renamed");
    let x = g.input_f32("obs", &[1, 8]);
    let y = g.linear(&x, 8, 8, &[0.0; 64], &[0.0; 8]);
    let y = g.reshape(&y, &[1, 1, 8]);
    g.output_f32(&y, "actions", &[1, 1, 8]);
    let renamed = tmp("renamed.onnx", &g.finish());
    let e = OnnxPolicy::load(&renamed, adapter(spec.clone())).unwrap_err();
    assert!(
        matches!(policy_error_of(&e), Some(PolicyError::ModelMismatch { detail, .. }) if detail.contains("\"state\"") && detail.contains("\"obs\"")),
        "{e}"
    );

    // A state of 9 where the config feeds 8.
    let wide = tmp("wide.onnx", &mlp_policy(9, 16, 4, 8, 1));
    let e = OnnxPolicy::load(&wide, adapter(spec.clone())).unwrap_err();
    assert!(e.to_string().contains("dimension 1 is 9"), "{e}");

    // Actions of 7 columns for the 8-column tcp layout.
    let narrow = tmp("narrow.onnx", &mlp_policy(8, 16, 4, 7, 1));
    let e = OnnxPolicy::load(&narrow, adapter(spec.clone())).unwrap_err();
    assert!(e.to_string().contains("[1, 4, 7]"), "{e}");

    // The right one loads.
    let ok = tmp("ok.onnx", &mlp_policy(8, 16, 4, 8, 1));
    let m = OnnxModel::load(&ok, &adapter(spec)).unwrap();
    assert_eq!(m.output_shape(), &[1, 4, 8]);
}

#[test]
fn the_demo_policy_steers_the_simulated_xarm6_to_its_goal_within_every_limit() {
    let model = robots::xarm6();
    let profile = GripperProfile::by_name("xarm-gripper").unwrap();
    let mut spec = PolicySpec::onnx_default();
    spec.rate_hz = fastumi_policy::onnx_build::DEMO_RATE_HZ;
    let a = adapter(spec);
    let m = OnnxModel::from_bytes(
        fastumi_policy::DEMO_POLICY_ONNX,
        Path::new("demo_policy.onnx"),
        &a,
    )
    .unwrap();
    assert_eq!(m.output_shape(), &[1, DEMO_HORIZON, 8]);
    let policy = OnnxPolicy::new(m, a);
    let stats = policy.stats();
    let devices = SimDevices {
        start_joints: default_start_joints(&model, &profile).unwrap(),
        model: model.clone(),
        profile: profile.clone(),
        camera: None,
        scenario: ScenarioConfig::default(),
    };
    let rt = sim_runtime().unwrap();
    let (report, series) = rt
        .block_on(run_on_sim(
            &devices,
            policy,
            &stats,
            "demo",
            SimClock::auto(),
            ExecutionConfig::default(),
            RunBounds::for_duration(Duration::from_secs(3)),
        ))
        .unwrap();
    let e = &report.execution;
    assert!(e.fault.is_none(), "{:?}", e.fault);
    assert!(e.rejections.is_empty(), "{:?}", e.rejections);
    assert!(e.chunks >= 20, "{} chunks", e.chunks);
    assert!(
        e.peak_ratio.iter().all(|r| *r <= 1.0 + 1e-6),
        "{:?}",
        e.peak_ratio
    );
    // Where the arm ended: FK of the last command, close to the goal (the policy's
    // targets are compensated along the TCP z by d(W), a few mm).
    let kin = tcp_kinematics(&model, &profile).unwrap();
    let (_, q) = series.arm_commands.last().unwrap();
    let end = kin.fk(q).unwrap().translation.vector;
    let goal = nalgebra::Vector3::from(DEMO_GOAL_XYZ_M);
    assert!(
        (end - goal).norm() < 0.02,
        "ended at {end:?}, goal {goal:?}"
    );
    let start = kin.fk(&devices.start_joints).unwrap().translation.vector;
    assert!((start - goal).norm() > 0.06);
    assert!(report.tracking_mm.p50 < 5.0, "{:?}", report.tracking_mm);
}
