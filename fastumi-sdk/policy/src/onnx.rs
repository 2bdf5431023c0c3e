//! A local ONNX policy, run with tract (pure Rust).
//!
//! The model is loaded, checked against the policy description and optimized once, before
//! anything moves: a missing file, a model tract cannot read, an input the description
//! does not feed (or feeds with the wrong shape or type), or an action output of the wrong
//! size is a [`PolicyError`] naming it. Inference then runs on a thread of its own at a
//! lower priority ([`crate::worker`]), never on the control loop's runtime; on the simulated
//! clock simulated time holds still while the model runs, so simulated runs are
//! deterministic.
//!
//! Inputs are matched by name: the description's `state.key` and `image.key` must be the
//! model's input names. A model input one rank higher than the tensor (a leading batch
//! dimension of 1) gets the batch dimension added; the output may have it too.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use async_trait::async_trait;
use fastumi_sdk::execution::{Observation, Policy, PolicyOutput};
use tract_onnx::prelude::tract_data::internal::DimLike;
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::Factoid;

use crate::adapter::{Adapter, Inputs};
use crate::error::{PolicyError, Result};
use crate::msgpack_numpy::{DType, NdArray};
use crate::stats::{PolicyStats, Readiness};
use crate::worker::LazyWorker;

/// One model input and where its tensor comes from.
#[derive(Debug, Clone, PartialEq)]
struct Slot {
    name: String,
    /// The shape fed, batch dimension included.
    shape: Vec<usize>,
    /// The adapter's tensor is the state (else the image).
    is_state: bool,
}

/// A loaded, checked, optimized ONNX model.
pub struct OnnxModel {
    path: PathBuf,
    plan: Arc<TypedRunnableModel>,
    slots: Vec<Slot>,
    output_shape: Vec<usize>,
}

impl std::fmt::Debug for OnnxModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxModel")
            .field("path", &self.path)
            .field("inputs", &self.slots)
            .field("output_shape", &self.output_shape)
            .finish()
    }
}

fn model_err(path: &Path, detail: impl std::fmt::Display) -> fastumi_sdk::Error {
    PolicyError::Model {
        path: path.display().to_string(),
        detail: detail.to_string(),
    }
    .into()
}

fn mismatch(path: &Path, detail: impl Into<String>) -> fastumi_sdk::Error {
    PolicyError::ModelMismatch {
        path: path.display().to_string(),
        detail: detail.into(),
    }
    .into()
}

impl OnnxModel {
    /// Loads the model file at `path` and checks it against what `adapter` feeds it.
    pub fn load(path: &Path, adapter: &Adapter) -> Result<Self> {
        if !path.is_file() {
            return Err(model_err(path, "no such file"));
        }
        let bytes = std::fs::read(path).map_err(|e| fastumi_sdk::Error::io("reading", path, e))?;
        Self::from_bytes(&bytes, path, adapter)
    }

    /// Loads a model from its bytes; `path` names it in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path, adapter: &Adapter) -> Result<Self> {
        let mut model = tract_onnx::onnx()
            .model_for_read(&mut &bytes[..])
            .map_err(|e| model_err(path, format!("not an ONNX model tract can read: {e:#}")))?;
        let spec = adapter.spec();
        let dof = adapter.dof();
        let mut wanted: Vec<(String, Vec<usize>, DatumType, bool)> = Vec::new();
        if let Some(s) = &spec.state {
            wanted.push((
                s.key.clone(),
                vec![spec.state_columns(dof)],
                f32::datum_type(),
                true,
            ));
        }
        if let Some(i) = &spec.image {
            let s = i.size as usize;
            let shape = match i.layout {
                crate::spec::ImageLayout::Hwc => vec![s, s, 3],
                crate::spec::ImageLayout::Chw => vec![3, s, s],
            };
            let dt = match i.dtype {
                crate::spec::ImageDType::U8 => u8::datum_type(),
                crate::spec::ImageDType::F32 => f32::datum_type(),
            };
            wanted.push((i.key.clone(), shape, dt, false));
        }
        let inputs = model
            .input_outlets()
            .map_err(|e| model_err(path, e))?
            .to_vec();
        let names: Vec<String> = inputs
            .iter()
            .map(|o| model.node(o.node).name.clone())
            .collect();
        for (key, ..) in &wanted {
            if !names.contains(key) {
                return Err(mismatch(
                    path,
                    format!("the config feeds input {key:?}, the model's inputs are {names:?}"),
                ));
            }
        }
        let mut slots = Vec::new();
        for (ix, name) in names.iter().enumerate() {
            let Some((_, shape, dt, is_state)) = wanted.iter().find(|w| &w.0 == name) else {
                return Err(mismatch(
                    path,
                    format!(
                        "model input {name:?} is fed by nothing in the config (it feeds {:?})",
                        wanted.iter().map(|w| &w.0).collect::<Vec<_>>()
                    ),
                ));
            };
            let fact = model.input_fact(ix).map_err(|e| model_err(path, e))?;
            if let Some(model_dt) = fact.datum_type.concretize()
                && model_dt != *dt
            {
                {
                    return Err(mismatch(
                        path,
                        format!("input {name:?} is {model_dt:?}, the config feeds {dt:?}"),
                    ));
                }
            }
            let dims: Vec<Option<usize>> = fact
                .shape
                .dims()
                .map(|d| d.concretize().and_then(|d| d.to_usize().ok()))
                .collect();
            let fed = if fact.shape.is_open() || dims.len() == shape.len() {
                shape.clone()
            } else if dims.len() == shape.len() + 1 {
                let mut s = vec![1];
                s.extend(shape);
                s
            } else {
                return Err(mismatch(
                    path,
                    format!(
                        "input {name:?} has rank {}, the config feeds shape {shape:?}",
                        dims.len()
                    ),
                ));
            };
            if !fact.shape.is_open() {
                for (i, (m, f)) in dims.iter().zip(&fed).enumerate() {
                    if let Some(m) = m
                        && m != f
                    {
                        {
                            return Err(mismatch(
                                path,
                                format!(
                                    "input {name:?} dimension {i} is {m}, the config feeds shape {fed:?}"
                                ),
                            ));
                        }
                    }
                }
            }
            model
                .set_input_fact(ix, InferenceFact::dt_shape(*dt, fed.clone()))
                .map_err(|e| model_err(path, e))?;
            slots.push(Slot {
                name: name.clone(),
                shape: fed,
                is_state: *is_state,
            });
        }
        let key = &spec.action.key;
        let outputs = model
            .output_outlets()
            .map_err(|e| model_err(path, e))?
            .to_vec();
        let labels: Vec<String> = outputs
            .iter()
            .map(|o| {
                model
                    .outlet_label(*o)
                    .map(str::to_string)
                    .unwrap_or_else(|| model.node(o.node).name.clone())
            })
            .collect();
        let Some(out_ix) = labels.iter().position(|l| l == key) else {
            return Err(mismatch(
                path,
                format!("no output {key:?}; the model's outputs are {labels:?}"),
            ));
        };
        model
            .select_output_outlets(&[outputs[out_ix]])
            .map_err(|e| model_err(path, e))?;
        let typed = model
            .into_optimized()
            .map_err(|e| model_err(path, format!("cannot be optimized for these inputs: {e:#}")))?;
        let out_fact = typed.output_fact(0).map_err(|e| model_err(path, e))?;
        let output_shape: Vec<usize> = out_fact
            .shape
            .as_concrete()
            .map(|s| s.to_vec())
            .ok_or_else(|| mismatch(path, format!("output {key:?} has no fixed shape")))?;
        let d = spec.action_columns(dof);
        let ok = matches!(output_shape.as_slice(), [h, c] | [1, h, c] if *c == d && *h > 0);
        if !ok {
            return Err(mismatch(
                path,
                format!(
                    "output {key:?} has shape {output_shape:?}; the {:?} layout for {dof} joints needs (horizon, {d})",
                    spec.action.layout
                ),
            ));
        }
        let plan = typed
            .into_runnable()
            .map_err(|e| model_err(path, format!("cannot be planned: {e:#}")))?;
        Ok(OnnxModel {
            path: path.to_path_buf(),
            plan,
            slots,
            output_shape,
        })
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The action output's shape.
    pub fn output_shape(&self) -> &[usize] {
        &self.output_shape
    }

    /// Runs the model on `inputs`; the action values and their shape.
    pub fn run(&self, inputs: &Inputs) -> Result<(Vec<f64>, Vec<usize>)> {
        let mut tensors: TVec<TValue> = tvec![];
        for slot in &self.slots {
            let fed = if slot.is_state {
                &inputs.state
            } else {
                &inputs.image
            };
            let (_, a) = fed.as_ref().ok_or_else(|| {
                PolicyError::Inference(format!("nothing to feed input {:?}", slot.name))
            })?;
            tensors.push(tensor_of(a, &slot.shape)?.into());
        }
        let out = self
            .plan
            .run(tensors)
            .map_err(|e| PolicyError::Inference(format!("{e:#}")))?;
        let t = out
            .first()
            .ok_or_else(|| PolicyError::Inference("the model returned no output".into()))?;
        let t = t
            .cast_to::<f32>()
            .map_err(|e| PolicyError::Inference(format!("output is not numeric: {e}")))?;
        let view = t
            .to_plain_array_view::<f32>()
            .map_err(|e| PolicyError::Inference(e.to_string()))?;
        Ok((
            view.iter().map(|&v| v as f64).collect(),
            view.shape().to_vec(),
        ))
    }
}

fn tensor_of(a: &NdArray, shape: &[usize]) -> Result<Tensor> {
    let r = match a.dtype {
        DType::U8 => Tensor::from_shape::<u8>(shape, &a.data),
        DType::F32 => {
            let v: Vec<f32> = a.to_f64().iter().map(|&x| x as f32).collect();
            Tensor::from_shape::<f32>(shape, &v)
        }
        other => {
            return Err(PolicyError::Inference(format!("cannot feed {other:?} tensors")).into());
        }
    };
    r.map_err(|e| PolicyError::Inference(format!("input of shape {shape:?}: {e}")).into())
}

/// A local ONNX model as a [`Policy`].
pub struct OnnxPolicy {
    model: Arc<OnnxModel>,
    adapter: Arc<Mutex<Adapter>>,
    stats: PolicyStats,
    readiness: Readiness,
    worker: LazyWorker,
}

impl std::fmt::Debug for OnnxPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxPolicy")
            .field("model", &self.model)
            .finish()
    }
}

impl OnnxPolicy {
    /// Loads and checks the model at `path` (see [`OnnxModel::load`]).
    pub fn load(path: &Path, adapter: Adapter) -> Result<Self> {
        let model = OnnxModel::load(path, &adapter)?;
        Ok(Self::new(model, adapter))
    }

    /// A policy over a loaded model; it infers on a thread of its own
    /// ([`crate::worker::InferenceWorker`], started at the first inference).
    pub fn new(model: OnnxModel, adapter: Adapter) -> Self {
        let stats = PolicyStats::default();
        OnnxPolicy {
            worker: LazyWorker::default(),
            model: Arc::new(model),
            adapter: Arc::new(Mutex::new(adapter)),
            readiness: Readiness::counting(stats.clone()),
            stats,
        }
    }

    /// Inference counts and latencies, shared with whoever holds a clone.
    pub fn stats(&self) -> PolicyStats {
        self.stats.clone()
    }

    /// The model.
    pub fn model(&self) -> &OnnxModel {
        &self.model
    }
}

#[async_trait]
impl Policy for OnnxPolicy {
    async fn infer(&mut self, observation: &Observation) -> fastumi_sdk::Result<PolicyOutput> {
        let t0 = Instant::now();
        let inputs = {
            let adapter = self.adapter.clone();
            let obs = observation.clone();
            self.worker
                .get()?
                .run(move || {
                    adapter
                        .lock()
                        .map_err(|_| {
                            PolicyError::Inference("the adapter lock was poisoned".into())
                        })?
                        .inputs(&obs)
                })
                .await?
        };
        let Some(inputs) = self.readiness.check(observation, inputs)? else {
            return Ok(PolicyOutput::Chunk(Readiness::empty_chunk(observation)));
        };
        let model = self.model.clone();
        let adapter = self.adapter.clone();
        let obs = observation.clone();
        let chunk = self
            .worker
            .get()?
            .run(move || {
                let (values, shape) = model.run(&inputs)?;
                adapter
                    .lock()
                    .map_err(|_| PolicyError::Inference("the adapter lock was poisoned".into()))?
                    .chunk(&obs, &values, &shape)
            })
            .await??;
        self.stats.record(t0.elapsed());
        Ok(PolicyOutput::Chunk(chunk))
    }
}
