//! Writing small ONNX graphs from Rust (through tract's own protobuf types), for the demo
//! model, tests and benchmarks, so none of them needs Python or downloaded weights.
//!
//! [`GraphBuilder`] appends nodes with deterministic weights; [`demo_policy`] is the model
//! `fastumi demo` runs (committed as `models/demo_policy.onnx`, made by
//! `cargo run -p fastumi-policy --example make_demo_policy`), [`mlp_policy`] a small MLP
//! and [`act_sized`] a model of ACT-ResNet18's size class for the latency benchmark.

use prost::Message;
use tract_onnx::pb;

const FLOAT: i32 = 1;
const INT64: i32 = 7;

/// A deterministic pseudo-random stream (splitmix64) for weights.
#[derive(Debug, Clone)]
pub struct Weights(u64);

impl Weights {
    /// A stream from `seed`.
    pub fn new(seed: u64) -> Self {
        Weights(seed)
    }

    /// Uniform in [-scale, scale].
    pub fn next(&mut self, scale: f32) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        let u = (z >> 40) as f32 / (1u64 << 24) as f32;
        (2.0 * u - 1.0) * scale
    }

    /// `n` values in [-scale, scale].
    pub fn many(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.next(scale)).collect()
    }
}

/// Builds one ONNX graph.
#[derive(Debug, Default)]
pub struct GraphBuilder {
    graph: pb::GraphProto,
    count: usize,
}

fn value_info(name: &str, elem_type: i32, shape: &[usize]) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{Dimension, dimension::Value};
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            denotation: String::new(),
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type,
                shape: Some(pb::TensorShapeProto {
                    dim: shape
                        .iter()
                        .map(|&d| Dimension {
                            denotation: String::new(),
                            value: Some(Value::DimValue(d as i64)),
                        })
                        .collect(),
                }),
            })),
        }),
        ..Default::default()
    }
}

fn attr_int(name: &str, i: i64) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Int as i32,
        i,
        ..Default::default()
    }
}

fn attr_ints(name: &str, ints: &[i64]) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Ints as i32,
        ints: ints.to_vec(),
        ..Default::default()
    }
}

fn attr_float(name: &str, f: f32) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Float as i32,
        f,
        ..Default::default()
    }
}

impl GraphBuilder {
    /// An empty graph named `name`.
    pub fn new(name: &str) -> Self {
        GraphBuilder {
            graph: pb::GraphProto {
                name: name.into(),
                ..Default::default()
            },
            count: 0,
        }
    }

    fn fresh(&mut self, what: &str) -> String {
        self.count += 1;
        format!("{what}_{}", self.count)
    }

    /// Declares a float input.
    pub fn input_f32(&mut self, name: &str, shape: &[usize]) -> String {
        self.graph.input.push(value_info(name, FLOAT, shape));
        name.into()
    }

    /// Declares the float output `value` under `name` (an Identity node names it).
    pub fn output_f32(&mut self, value: &str, name: &str, shape: &[usize]) {
        self.node("Identity", &[value], name, vec![]);
        self.graph.output.push(value_info(name, FLOAT, shape));
    }

    /// A float constant.
    pub fn constant(&mut self, shape: &[usize], values: &[f32]) -> String {
        let name = self.fresh("w");
        self.graph.initializer.push(pb::TensorProto {
            dims: shape.iter().map(|&d| d as i64).collect(),
            data_type: FLOAT,
            raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
            name: name.clone(),
            ..Default::default()
        });
        name
    }

    /// An int64 constant (shapes, axes).
    pub fn constant_i64(&mut self, values: &[i64]) -> String {
        let name = self.fresh("i");
        self.graph.initializer.push(pb::TensorProto {
            dims: vec![values.len() as i64],
            data_type: INT64,
            raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
            name: name.clone(),
            ..Default::default()
        });
        name
    }

    fn node(&mut self, op: &str, inputs: &[&str], output: &str, attrs: Vec<pb::AttributeProto>) {
        self.graph.node.push(pb::NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![output.into()],
            name: format!("{op}_{output}"),
            op_type: op.into(),
            attribute: attrs,
            ..Default::default()
        });
    }

    /// `op(inputs)` with attributes, a fresh output name.
    pub fn op(&mut self, op: &str, inputs: &[&str], attrs: Vec<pb::AttributeProto>) -> String {
        let out = self.fresh(&op.to_lowercase());
        self.node(op, inputs, &out, attrs);
        out
    }

    /// `x @ W + b` with `W` (k, n) and `b` (n) given.
    pub fn linear(&mut self, x: &str, k: usize, n: usize, w: &[f32], b: &[f32]) -> String {
        let w = self.constant(&[k, n], w);
        let b = self.constant(&[n], b);
        let m = self.op("MatMul", &[x, &w], vec![]);
        self.op("Add", &[&m, &b], vec![])
    }

    /// `x @ W + b` with random weights of scale `1/sqrt(k)`.
    pub fn dense(&mut self, x: &str, k: usize, n: usize, rng: &mut Weights) -> String {
        let s = 1.0 / (k as f32).sqrt();
        let w = rng.many(k * n, s);
        let b = rng.many(n, 0.01);
        self.linear(x, k, n, &w, &b)
    }

    /// A 2-D convolution with random weights (NCHW).
    #[allow(clippy::too_many_arguments)]
    pub fn conv(
        &mut self,
        x: &str,
        cin: usize,
        cout: usize,
        k: usize,
        stride: usize,
        pad: usize,
        rng: &mut Weights,
    ) -> String {
        let s = (2.0 / (cin * k * k) as f32).sqrt();
        let w = self.constant(&[cout, cin, k, k], &rng.many(cout * cin * k * k, s));
        let b = self.constant(&[cout], &rng.many(cout, 0.01));
        let p = pad as i64;
        self.op(
            "Conv",
            &[x, &w, &b],
            vec![
                attr_ints("kernel_shape", &[k as i64, k as i64]),
                attr_ints("strides", &[stride as i64, stride as i64]),
                attr_ints("pads", &[p, p, p, p]),
            ],
        )
    }

    /// `Reshape(x, shape)`.
    pub fn reshape(&mut self, x: &str, shape: &[i64]) -> String {
        let s = self.constant_i64(shape);
        self.op("Reshape", &[x, &s], vec![])
    }

    /// `Transpose(x, perm)`.
    pub fn transpose(&mut self, x: &str, perm: &[i64]) -> String {
        self.op("Transpose", &[x], vec![attr_ints("perm", perm)])
    }

    /// `Softmax(x)` over the last axis.
    pub fn softmax(&mut self, x: &str) -> String {
        self.op("Softmax", &[x], vec![attr_int("axis", -1)])
    }

    /// `LayerNormalization(x)` over the last axis of width `d` (unit scale, zero bias).
    pub fn layer_norm(&mut self, x: &str, d: usize) -> String {
        let g = self.constant(&[d], &vec![1.0; d]);
        let b = self.constant(&[d], &vec![0.0; d]);
        self.op(
            "LayerNormalization",
            &[x, &g, &b],
            vec![attr_int("axis", -1), attr_float("epsilon", 1e-5)],
        )
    }

    /// The model, opset 17, serialized.
    pub fn finish(self) -> Vec<u8> {
        pb::ModelProto {
            ir_version: 8,
            opset_import: vec![pb::OperatorSetIdProto {
                domain: String::new(),
                version: 17,
            }],
            producer_name: "fastumi-policy onnx_build".into(),
            graph: Some(self.graph),
            ..Default::default()
        }
        .encode_to_vec()
    }
}

/// Horizon of the demo policy's chunks.
pub const DEMO_HORIZON: usize = 10;
/// Rate of the demo policy's actions (Hz).
pub const DEMO_RATE_HZ: f64 = 10.0;

/// The demo policy: input `state` (1, 8) in the `tcp` layout, output `actions` (1, 10, 8) in
/// the `tcp` layout. A linear feedback law in ONNX: each step of the chunk moves the TCP
/// position 15 % further toward `goal_xyz_m` and the gripper column toward `goal_gripper`,
/// and keeps the orientation, `a_k = (1 - c_k) s + c_k goal` with `c_k = 1 - 0.85^(k+1)`.
pub fn demo_policy(goal_xyz_m: [f64; 3], goal_gripper: f64) -> Vec<u8> {
    let h = DEMO_HORIZON;
    let mut w = vec![0.0f32; 8 * h * 8];
    let mut b = vec![0.0f32; h * 8];
    for k in 0..h {
        let c = 1.0 - 0.85f64.powi(k as i32 + 1);
        for col in 0..8 {
            let out = k * 8 + col;
            let (gain, goal) = match col {
                0..=2 => (1.0 - c, c * goal_xyz_m[col]),
                7 => (1.0 - c, c * goal_gripper),
                _ => (1.0, 0.0),
            };
            w[col * h * 8 + out] = gain as f32;
            b[out] = goal as f32;
        }
    }
    let mut g = GraphBuilder::new("fastumi_demo_policy");
    let s = g.input_f32("state", &[1, 8]);
    let y = g.linear(&s, 8, h * 8, &w, &b);
    let y = g.reshape(&y, &[1, h as i64, 8]);
    g.output_f32(&y, "actions", &[1, h, 8]);
    g.finish()
}

/// A small MLP policy with random weights: `state` (1, `state`) -> two hidden layers of
/// `hidden` with ReLU -> `actions` (1, `horizon`, `action`).
pub fn mlp_policy(
    state: usize,
    hidden: usize,
    horizon: usize,
    action: usize,
    seed: u64,
) -> Vec<u8> {
    let mut rng = Weights::new(seed);
    let mut g = GraphBuilder::new("mlp_policy");
    let x = g.input_f32("state", &[1, state]);
    let h1 = g.dense(&x, state, hidden, &mut rng);
    let h1 = g.op("Relu", &[&h1], vec![]);
    let h2 = g.dense(&h1, hidden, hidden, &mut rng);
    let h2 = g.op("Relu", &[&h2], vec![]);
    let y = g.dense(&h2, hidden, horizon * action, &mut rng);
    let y = g.reshape(&y, &[1, horizon as i64, action as i64]);
    g.output_f32(&y, "actions", &[1, horizon, action]);
    g.finish()
}

/// The shape of an [`act_like`] model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ActShape {
    /// Transformer encoder layers.
    pub encoders: usize,
    /// Channels of the first backbone stage (ResNet18: 64; the stages double it).
    pub base_channels: usize,
    /// Side of the square image input (a multiple of 32).
    pub image_size: usize,
    /// Transformer width.
    pub d_model: usize,
    /// Feed-forward width.
    pub ffn: usize,
    /// Action queries (the chunk's horizon).
    pub queries: usize,
}

impl ActShape {
    /// ACT-ResNet18's size class: 224x224 image, ResNet18 channels, 4 encoders of 512 with
    /// an FFN of 3200, 100 queries.
    pub fn act_resnet18() -> Self {
        ActShape {
            encoders: 4,
            base_channels: 64,
            image_size: 224,
            d_model: 512,
            ffn: 3200,
            queries: 100,
        }
    }
}

/// A model of ACT-ResNet18's size class (random weights); see [`act_like`].
pub fn act_sized(encoders: usize, seed: u64) -> Vec<u8> {
    act_like(
        ActShape {
            encoders,
            ..ActShape::act_resnet18()
        },
        seed,
    )
}

/// An ACT-shaped model (random weights): `image` (1, 3, S, S) float and `state` (1, 8) ->
/// a ResNet18-shaped backbone (7x7/2 stem, max-pool, 4 stages of 2 basic blocks, channels
/// doubling from `base_channels`) -> (S/32)^2 tokens plus the state token -> encoder layers
/// (one attention head, ReLU FFN, post-norm) -> one decoder cross-attention of `queries`
/// learned queries -> `actions` (1, queries, 8). With [`ActShape::act_resnet18`]: about
/// 1.8 GFLOP in the backbone and 30 M parameters.
pub fn act_like(shape: ActShape, seed: u64) -> Vec<u8> {
    let ActShape {
        encoders,
        base_channels: c0,
        image_size: size,
        d_model: d,
        ffn: ffn_width,
        queries,
    } = shape;
    let mut rng = Weights::new(seed);
    let mut g = GraphBuilder::new("act_like");
    let img = g.input_f32("image", &[1, 3, size, size]);
    let state = g.input_f32("state", &[1, 8]);
    let x = g.conv(&img, 3, c0, 7, 2, 3, &mut rng);
    let x = g.op("Relu", &[&x], vec![]);
    let mut x = g.op(
        "MaxPool",
        &[&x],
        vec![
            attr_ints("kernel_shape", &[3, 3]),
            attr_ints("strides", &[2, 2]),
            attr_ints("pads", &[1, 1, 1, 1]),
        ],
    );
    let mut cin = c0;
    for (stage, cout) in [c0, 2 * c0, 4 * c0, 8 * c0].into_iter().enumerate() {
        for block in 0..2 {
            let stride = if stage > 0 && block == 0 { 2 } else { 1 };
            let y = g.conv(&x, cin, cout, 3, stride, 1, &mut rng);
            let y = g.op("Relu", &[&y], vec![]);
            let y = g.conv(&y, cout, cout, 3, 1, 1, &mut rng);
            let skip = if stride != 1 || cin != cout {
                g.conv(&x, cin, cout, 1, stride, 0, &mut rng)
            } else {
                x.clone()
            };
            let y = g.op("Add", &[&y, &skip], vec![]);
            x = g.op("Relu", &[&y], vec![]);
            cin = cout;
        }
    }
    // (1, C, S/32, S/32) -> (1, tokens, C) -> d_model, plus the projected state as one more
    // token.
    let side = size / 32;
    let tokens_n = (side * side) as i64;
    let t = g.reshape(&x, &[1, cin as i64, tokens_n]);
    let t = g.transpose(&t, &[0, 2, 1]);
    let t = g.dense(&t, cin, d, &mut rng);
    let s = g.dense(&state, 8, d, &mut rng);
    let s = g.reshape(&s, &[1, 1, d as i64]);
    let mut tokens = g.op("Concat", &[&t, &s], vec![attr_int("axis", 1)]);
    let attention = |g: &mut GraphBuilder, q_in: &str, kv: &str, rng: &mut Weights| {
        let q = g.dense(q_in, d, d, rng);
        let k = g.dense(kv, d, d, rng);
        let v = g.dense(kv, d, d, rng);
        let kt = g.transpose(&k, &[0, 2, 1]);
        let scores = g.op("MatMul", &[&q, &kt], vec![]);
        let scale = g.constant(&[1], &[1.0 / (d as f32).sqrt()]);
        let scores = g.op("Mul", &[&scores, &scale], vec![]);
        let p = g.softmax(&scores);
        let o = g.op("MatMul", &[&p, &v], vec![]);
        g.dense(&o, d, d, rng)
    };
    let ffn = |g: &mut GraphBuilder, x: &str, rng: &mut Weights| {
        let h = g.dense(x, d, ffn_width, rng);
        let h = g.op("Relu", &[&h], vec![]);
        g.dense(&h, ffn_width, d, rng)
    };
    for _ in 0..encoders {
        let a = attention(&mut g, &tokens, &tokens, &mut rng);
        let x1 = g.op("Add", &[&tokens, &a], vec![]);
        let x1 = g.layer_norm(&x1, d);
        let f = ffn(&mut g, &x1, &mut rng);
        let x2 = g.op("Add", &[&x1, &f], vec![]);
        tokens = g.layer_norm(&x2, d);
    }
    let q = g.constant(&[1, queries, d], &rng.many(queries * d, 0.1));
    let a = attention(&mut g, &q, &tokens, &mut rng);
    let y = g.op("Add", &[&q, &a], vec![]);
    let y = g.layer_norm(&y, d);
    let f = ffn(&mut g, &y, &mut rng);
    let y = g.op("Add", &[&y, &f], vec![]);
    let y = g.layer_norm(&y, d);
    let out = g.dense(&y, d, 8, &mut rng);
    g.output_f32(&out, "actions", &[1, queries, 8]);
    g.finish()
}

/// Where the demo policy steers the TCP (base frame, m): 5 cm forward, 5 cm left and 3 cm
/// below FastUMI's published xArm 6 start pose, where `fastumi demo` starts the arm.
pub const DEMO_GOAL_XYZ_M: [f64; 3] = [0.54643, 0.04412, 0.32984];
/// The gripper column the demo policy closes toward (0 closed, 1 open).
pub const DEMO_GOAL_GRIPPER: f64 = 0.2;
