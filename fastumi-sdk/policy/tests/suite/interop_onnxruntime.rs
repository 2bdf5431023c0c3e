//! tract against onnxruntime (PyPI `onnxruntime`, `$FASTUMI_PYTHON`): the same models and
//! inputs give the same actions within 1e-5.

use std::path::Path;
use std::process::Command;

use fastumi_policy::adapter::Inputs;
use fastumi_policy::msgpack_numpy::NdArray;
use fastumi_policy::onnx_build::{ActShape, Weights, act_like, demo_policy, mlp_policy};
use fastumi_policy::spec::{ImageDType, ImageLayout, ImageSpec};
use fastumi_policy::{Adapter, OnnxModel, PolicySpec};

fn compare(python: &Path, name: &str, model: &[u8], spec: PolicySpec, image: Option<usize>) -> f64 {
    let dir = std::env::temp_dir().join(format!("fastumi-ort-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.onnx");
    std::fs::write(&path, model).unwrap();
    let adapter = Adapter::new(spec, 6, 0.085).unwrap();
    let m = OnnxModel::load(&path, &adapter).unwrap();
    let mut w = Weights::new(11);
    let state: Vec<f32> = w.many(8, 1.0);
    let mut json = serde_json::json!({
        "state": {"shape": [1, 8], "dtype": "float32", "data": state},
    });
    let image_values = image.map(|s| {
        w.many(3 * s * s, 1.0)
            .iter()
            .map(|v| v * 0.5 + 0.5)
            .collect::<Vec<f32>>()
    });
    if let (Some(s), Some(v)) = (image, &image_values) {
        json["image"] = serde_json::json!({"shape": [1, 3, s, s], "dtype": "float32", "data": v});
    }
    let inputs = Inputs {
        state: Some(("state".into(), NdArray::from_f32(vec![8], &state))),
        image: image
            .zip(image_values.as_ref())
            .map(|(s, v)| ("image".into(), NdArray::from_f32(vec![3, s, s], v))),
    };
    let (tract, shape) = m.run(&inputs).unwrap();
    let inputs_path = dir.join("inputs.json");
    std::fs::write(&inputs_path, json.to_string()).unwrap();
    let out = Command::new(python)
        .arg(fastumi_policy::interop::peer("onnxruntime_run.py"))
        .arg(&path)
        .arg(&inputs_path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let ort_shape: Vec<usize> = v["actions"]["shape"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(ort_shape, shape, "{name}");
    let ort: Vec<f64> = v["actions"]["data"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d.as_f64().unwrap())
        .collect();
    assert_eq!(ort.len(), tract.len());
    let diff = tract
        .iter()
        .zip(&ort)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let scale = ort.iter().map(|v| v.abs()).fold(0.0, f64::max);
    eprintln!(
        "{name}: max |tract - onnxruntime| = {diff:.2e} over {} values (largest |value| {scale:.3})",
        ort.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
    diff
}

#[test]
fn tract_and_onnxruntime_agree_within_1e_5_on_the_same_models_and_inputs() {
    let Some(python) =
        fastumi_policy::interop::python_from("FASTUMI_PYTHON", &["onnxruntime", "numpy"])
    else {
        return;
    };
    let tcp = PolicySpec::onnx_default();
    assert!(
        compare(
            &python,
            "demo",
            &demo_policy([0.5, 0.0, 0.3], 0.2),
            tcp.clone(),
            None
        ) <= 1e-5
    );
    assert!(
        compare(
            &python,
            "mlp",
            &mlp_policy(8, 64, 16, 8, 5),
            tcp.clone(),
            None
        ) <= 1e-5
    );
    // Conv, MaxPool, residual Adds, Transpose, Concat, Softmax attention, LayerNorm: a
    // small ACT-shaped model.
    let mut image = tcp;
    image.image = Some(ImageSpec {
        key: "image".into(),
        size: 64,
        layout: ImageLayout::Chw,
        dtype: ImageDType::F32,
    });
    let small = ActShape {
        encoders: 2,
        base_channels: 8,
        image_size: 64,
        d_model: 32,
        ffn: 64,
        queries: 10,
    };
    assert!(compare(&python, "act_like", &act_like(small, 3), image, Some(64)) <= 1e-5);
}
