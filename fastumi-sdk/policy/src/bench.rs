//! `fastumi bench policy`: inference latency of local models, the round trip to a loopback
//! policy server against a bare websocket echo (same payload, same run), and the control
//! loop's cycle time while a heavy model infers beside it.
//!
//! Models are generated here ([`crate::onnx_build`]), never downloaded or committed: an
//! ACT-ResNet18-sized one (~30 M parameters, 224x224 image + state -> 100 x 8 actions)
//! and a small MLP (8 -> 256 -> 256 -> 16 x 8).

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use async_trait::async_trait;
use fastumi_sdk::device::GripperProfile;
use fastumi_sdk::execution::{ExecutionConfig, Observation, Percentiles, Policy, PolicyOutput};
use fastumi_sdk::kinematics::robots;
use fastumi_sdk::sim::{ScenarioConfig, SimCameraConfig};
use futures_util::{SinkExt, StreamExt};
use rmpv::Value;
use serde::Serialize;
use tokio_tungstenite::tungstenite::Message;

use crate::adapter::Adapter;
use crate::error::{PolicyError, Result};
use crate::msgpack_numpy::{NdArray, pack};
use crate::onnx::{OnnxModel, OnnxPolicy};
use crate::onnx_build::{DEMO_RATE_HZ, act_sized, mlp_policy};
use crate::openpi::{ClientOptions, OpenPiClient};
use crate::server::{ServerReply, serve_echo, serve_fixed_reply, serve_openpi};
use crate::session::{RunBounds, SimDevices, default_start_joints, run_on_sim};
use crate::spec::{ImageDType, ImageLayout, ImageSpec, PolicySpec};
use crate::worker::LazyWorker;

/// Settings of the benchmark.
#[derive(Debug, Clone)]
pub struct PolicyBenchConfig {
    /// Inferences of the ACT-sized model (after one warm-up).
    pub act_runs: usize,
    /// Inferences of the MLP.
    pub mlp_runs: usize,
    /// Round trips to each loopback server.
    pub round_trips: usize,
    /// Seconds of the control loop with the ACT-sized model inferring beside it (0: skip).
    pub loop_seconds: f64,
}

impl Default for PolicyBenchConfig {
    fn default() -> Self {
        PolicyBenchConfig {
            act_runs: 10,
            mlp_runs: 200,
            round_trips: 200,
            loop_seconds: 5.0,
        }
    }
}

/// Timing of one case (ms unless the name says otherwise).
#[derive(Debug, Clone, Serialize)]
pub struct Case {
    /// What.
    pub name: String,
    /// Samples.
    pub runs: usize,
    /// p50 / p99 / max.
    pub ms: Percentiles,
}

/// The control loop's figures in one configuration.
#[derive(Debug, Clone, Serialize)]
pub struct LoopCase {
    /// What ran beside the loop.
    pub name: String,
    /// Control cycles.
    pub cycles: u64,
    /// Per-cycle compute (µs).
    pub compute_us: Percentiles,
    /// Cycles that started more than half a period late.
    pub late_cycles: u64,
    /// Latest start of a cycle (ms).
    pub max_lateness_ms: f64,
    /// Inferences of the heavy model that ran during the loop.
    pub heavy_inferences: usize,
    /// Chunks the loop executed.
    pub chunks: u64,
    /// Late chunks blended in from the target being followed.
    pub chunk_entries: u64,
    /// Refused targets.
    pub rejections: u64,
    /// The fault, if one stopped the loop.
    pub fault: Option<String>,
}

/// Everything the benchmark measured.
#[derive(Debug, Clone, Serialize)]
pub struct PolicyBenchReport {
    /// Parameters of the ACT-sized model.
    pub act_parameters: usize,
    /// Load + optimize time of the ACT-sized model (ms).
    pub act_load_ms: f64,
    /// Per-inference cases.
    pub inference: Vec<Case>,
    /// Round trips: openpi server and the echo baseline.
    pub round_trip: Vec<Case>,
    /// openpi round trip median over the size-matched bare websocket's median.
    pub round_trip_ratio: f64,
    /// The control loop with and without the heavy model beside it.
    pub control_loop: Vec<LoopCase>,
}

fn time_ms(runs: usize, mut f: impl FnMut() -> Result<()>) -> Result<Percentiles> {
    let mut v = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        f()?;
        v.push(t.elapsed().as_secs_f64() * 1e3);
    }
    Ok(Percentiles::of(&v))
}

fn act_spec() -> PolicySpec {
    let mut s = PolicySpec::onnx_default();
    s.image = Some(ImageSpec {
        key: "image".into(),
        size: 224,
        layout: ImageLayout::Chw,
        dtype: ImageDType::F32,
    });
    s
}

/// Counts the weights of a model built by [`crate::onnx_build`] (raw f32 initializers).
fn parameters(bytes: &[u8]) -> usize {
    use prost::Message;
    tract_onnx::pb::ModelProto::decode(bytes)
        .ok()
        .and_then(|m| m.graph)
        .map(|g| g.initializer.iter().map(|t| t.raw_data.len() / 4).sum())
        .unwrap_or(0)
}

fn observation(with_frame: bool) -> Observation {
    use fastumi_sdk::clock::Timestamp;
    use fastumi_sdk::device::{Frame, JointState, PixelFormat, Stamped};
    let t = Timestamp::from_secs_f64(1.0);
    let frame = with_frame.then(|| {
        let data: Vec<u8> = (0..1920 * 1080 * 3).map(|i| (i % 251) as u8).collect();
        Stamped::new(
            t,
            Frame {
                width: 1920,
                height: 1080,
                format: PixelFormat::Bgr8,
                sequence: 0,
                data: data.into(),
            },
        )
    });
    Observation {
        joints: Stamped::new(
            t,
            JointState {
                positions: vec![0.0; 6],
                velocities: None,
            },
        ),
        tcp: Stamped::new(
            t,
            fastumi_sdk::geometry::pose_from_xyz_rpy(
                [0.4, 0.0, 0.3],
                [std::f64::consts::PI, 0.0, 0.0],
            ),
        ),
        gripper_width_m: Some(Stamped::new(t, 0.04)),
        frame,
    }
}

/// Runs the benchmark (it builds its own runtimes).
pub fn run_policy_bench(cfg: &PolicyBenchConfig) -> Result<PolicyBenchReport> {
    let mut inference = Vec::new();
    // ACT-sized model: load, then per-inference time of the model alone and with the
    // adapter's work (crop and resize of a 1080p frame, state) in front.
    let act_bytes = act_sized(4, 7);
    let act_parameters = parameters(&act_bytes);
    let mut act_adapter = Adapter::new(act_spec(), 6, 0.085)?;
    let t = Instant::now();
    let act = Arc::new(OnnxModel::from_bytes(
        &act_bytes,
        Path::new("act_sized.onnx (generated)"),
        &act_adapter,
    )?);
    let act_load_ms = t.elapsed().as_secs_f64() * 1e3;
    drop(act_bytes);
    let obs = observation(true);
    let inputs = act_adapter.inputs(&obs)?;
    act.run(&inputs)?;
    inference.push(Case {
        name: "ACT-sized model (tract), model only".into(),
        runs: cfg.act_runs,
        ms: time_ms(cfg.act_runs, || act.run(&inputs).map(|_| ()))?,
    });
    inference.push(Case {
        name: "adapter: 1080p frame -> 224x224 crop/resize + state".into(),
        runs: cfg.act_runs,
        ms: time_ms(cfg.act_runs, || act_adapter.inputs(&obs).map(|_| ()))?,
    });
    let mlp_adapter = Adapter::new(PolicySpec::onnx_default(), 6, 0.085)?;
    let mlp = OnnxModel::from_bytes(
        &mlp_policy(8, 256, 16, 8, 3),
        Path::new("mlp.onnx (generated)"),
        &mlp_adapter,
    )?;
    let mut mlp_adapter = mlp_adapter;
    let small = observation(false);
    let mlp_inputs = mlp_adapter.inputs(&small)?;
    mlp.run(&mlp_inputs)?;
    inference.push(Case {
        name: "MLP 8-256-256-16x8 (tract)".into(),
        runs: cfg.mlp_runs,
        ms: time_ms(cfg.mlp_runs, || mlp.run(&mlp_inputs).map(|_| ()))?,
    });

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| PolicyError::Inference(format!("runtime: {e}")))?;
    let round_trip = rt.block_on(round_trips(cfg.round_trips, &mut act_adapter, &obs))?;
    let ratio = round_trip[0].ms.p50 / round_trip[1].ms.p50.max(1e-9);
    // The loop runs in `block_on`, on this thread, as in `fastumi run`; the policy's task
    // on the runtime's workers, its inference on its own thread.
    let control_loop = if cfg.loop_seconds > 0.0 {
        vec![
            rt.block_on(loop_case(cfg.loop_seconds, None, false))?,
            rt.block_on(loop_case(cfg.loop_seconds, Some(act.clone()), false))?,
            rt.block_on(loop_case(cfg.loop_seconds, Some(act.clone()), true))?,
        ]
    } else {
        Vec::new()
    };
    Ok(PolicyBenchReport {
        act_parameters,
        act_load_ms,
        inference,
        round_trip,
        round_trip_ratio: ratio,
        control_loop,
    })
}

/// openpi round trips (observation with a 224x224 image and state, reply of 16 x 8
/// actions) and bare echo round trips of the same observation bytes.
async fn round_trips(n: usize, adapter: &mut Adapter, obs: &Observation) -> Result<Vec<Case>> {
    let obs_value = crate::openpi::observation_value(adapter, obs)?;
    let bytes = pack(&obs_value);
    let reply_value = Value::Map(vec![(
        Value::from("actions"),
        NdArray::from_f32(vec![16, 8], &[0.5; 128]).to_value(),
    )]);
    let reply = reply_value.clone();
    let server = serve_openpi(Value::Map(vec![]), move |_| {
        ServerReply::Value(reply.clone())
    })
    .await
    .map_err(|e| PolicyError::Inference(format!("loopback server: {e}")))?;
    let mut client = OpenPiClient::connect(&server.url(), ClientOptions::default()).await?;
    client.infer_bytes(bytes.clone()).await?;
    let mut openpi = Vec::with_capacity(n);
    for _ in 0..n {
        let t = Instant::now();
        client.infer_bytes(bytes.clone()).await?;
        openpi.push(t.elapsed().as_secs_f64() * 1e3);
    }
    // Baselines: a bare websocket that answers each observation with the openpi reply's
    // bytes (size-matched: same bytes each way, no msgpack on either side), and one that
    // echoes the whole observation back (an upper bound).
    let reply_bytes = pack(&reply_value);
    let fixed = serve_fixed_reply(reply_bytes.clone())
        .await
        .map_err(|e| PolicyError::Inference(format!("baseline server: {e}")))?;
    let sized = bare_round_trips(&fixed.url(), &bytes, n).await?;
    let echo = serve_echo()
        .await
        .map_err(|e| PolicyError::Inference(format!("echo server: {e}")))?;
    let whole = bare_round_trips(&echo.url(), &bytes, n).await?;
    Ok(vec![
        Case {
            name: format!(
                "openpi round trip, loopback ({} KB observation, 16x8 actions, msgpack both ways)",
                bytes.len() / 1024
            ),
            runs: n,
            ms: Percentiles::of(&openpi),
        },
        Case {
            name: format!(
                "bare websocket, same bytes each way ({} KB in, {} B out; baseline)",
                bytes.len() / 1024,
                reply_bytes.len()
            ),
            runs: n,
            ms: Percentiles::of(&sized),
        },
        Case {
            name: "bare websocket echo of the whole observation (upper bound)".into(),
            runs: n,
            ms: Percentiles::of(&whole),
        },
    ])
}

/// `n` timed round trips of `bytes` to a bare websocket server (after one untimed).
async fn bare_round_trips(url: &str, bytes: &[u8], n: usize) -> Result<Vec<f64>> {
    let (mut ws, _) = tokio_tungstenite::connect_async(url)
        .await
        .map_err(|e| PolicyError::Inference(format!("baseline connect: {e}")))?;
    let mut v = Vec::with_capacity(n);
    for i in 0..=n {
        let t = Instant::now();
        ws.send(Message::Binary(bytes.to_vec().into()))
            .await
            .map_err(|e| PolicyError::Inference(format!("baseline send: {e}")))?;
        match ws.next().await {
            Some(Ok(Message::Binary(_))) => {}
            other => {
                return Err(PolicyError::Inference(format!("baseline reply: {other:?}")).into());
            }
        }
        if i > 0 {
            v.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(v)
}

/// The demo policy, with (optionally) the heavy model inferring before each of its answers;
/// the heavy model's output is discarded (its random weights do not make executable
/// actions), so the loop executes the demo policy's chunks, each arriving as late as a real
/// ACT's would, while the heavy inference competes for the CPU. Everything heavy (the 1080p
/// frame, the crop, the model) runs on the policy's low-priority inference thread.
struct Loaded {
    inner: OnnxPolicy,
    heavy: Option<(Arc<OnnxModel>, Arc<std::sync::Mutex<Adapter>>, LazyWorker)>,
    count: Arc<std::sync::atomic::AtomicUsize>,
}

#[async_trait]
impl Policy for Loaded {
    async fn infer(&mut self, obs: &Observation) -> fastumi_sdk::Result<PolicyOutput> {
        if let Some((model, adapter, worker)) = &mut self.heavy {
            if obs.gripper_width_m.is_none() {
                return self.inner.infer(obs).await;
            }
            let mut frame_obs = obs.clone();
            let model = model.clone();
            let adapter = adapter.clone();
            worker
                .get()?
                .run(move || {
                    if frame_obs.frame.is_none() {
                        frame_obs.frame = observation(true).frame;
                    }
                    let inputs = adapter
                        .lock()
                        .map_err(|_| PolicyError::Inference("adapter lock poisoned".into()))?
                        .inputs(&frame_obs)?;
                    model.run(&inputs)
                })
                .await??;
            self.count.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        }
        self.inner.infer(obs).await
    }
}

/// `spin`: the loop busy-waits its whole period (`ExecutionConfig::spin_wait_s`) instead of
/// sleeping between cycles.
async fn loop_case(seconds: f64, heavy: Option<Arc<OnnxModel>>, spin: bool) -> Result<LoopCase> {
    let model = robots::xarm6();
    let profile = GripperProfile::by_name("xarm-gripper")?;
    let mut spec = PolicySpec::onnx_default();
    spec.rate_hz = DEMO_RATE_HZ;
    let adapter = Adapter::new(spec, 6, profile.max_width_m)?;
    let demo = OnnxModel::from_bytes(
        crate::DEMO_POLICY_ONNX,
        Path::new("demo_policy.onnx"),
        &adapter,
    )?;
    let inner = OnnxPolicy::new(demo, adapter);
    let stats = inner.stats();
    let count = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let name = match (heavy.is_some(), spin) {
        (false, _) => "demo policy alone (baseline)",
        (true, false) => "demo policy + ACT-sized inference beside the loop",
        (true, true) => "demo policy + ACT-sized inference, loop spinning between cycles",
    };
    let policy = Loaded {
        inner,
        heavy: match heavy {
            Some(m) => Some((
                m,
                Arc::new(std::sync::Mutex::new(Adapter::new(
                    act_spec(),
                    6,
                    profile.max_width_m,
                )?)),
                LazyWorker::default(),
            )),
            None => None,
        },
        count: count.clone(),
    };
    let devices = SimDevices {
        start_joints: default_start_joints(&model, &profile)?,
        model,
        profile,
        camera: None::<SimCameraConfig>,
        scenario: ScenarioConfig::default(),
    };
    let mut config = ExecutionConfig::default();
    // A heavy inference answers late by design; the loop must keep going meanwhile.
    config.safety.policy_stall_timeout_s = 10.0;
    // Lateness is measured and reported here, not a reason to stop the measurement.
    config.safety.deadline_tolerance_periods = 1000.0;
    if spin {
        config.spin_wait_s = robots::control_period_s(&devices.model.name);
    }
    let (report, _) = run_on_sim(
        &devices,
        policy,
        &stats,
        name,
        fastumi_sdk::MonotonicClock::new(),
        config,
        RunBounds::for_duration(Duration::from_secs_f64(seconds)),
    )
    .await?;
    let e = report.execution;
    Ok(LoopCase {
        name: name.into(),
        cycles: e.cycles,
        compute_us: e.compute_us,
        late_cycles: e.late_cycles,
        max_lateness_ms: e.max_lateness_s * 1e3,
        heavy_inferences: count.load(std::sync::atomic::Ordering::SeqCst),
        chunks: e.chunks,
        chunk_entries: e.chunk_entries,
        rejections: e.rejections.values().sum(),
        fault: e.fault,
    })
}
