//! The policy description (`--policy-config`, TOML): what a policy is given, under which
//! names, and what its actions mean. One description serves both kinds of policy: the
//! names are ONNX input/output names for a local model and observation/reply keys for an
//! openpi server.
//!
//! ```toml
//! rate_hz = 10.0                  # the actions' rate: action k is k / rate_hz after the observation
//!
//! [state]
//! key = "state"                   # ONNX input / openpi key
//! parts = ["tcp", "gripper"]      # tcp (7), rel-tcp (7), joints (dof), gripper (1, 0..1), gripper-width-m (1)
//!
//! [image]                         # optional: the latest camera frame
//! key = "image"
//! size = 224                      # centre crop + resize exactly as `fastumi export zarr`
//! layout = "hwc"                  # or "chw"
//! dtype = "u8"                    # or "f32" (scaled to 0..1)
//!
//! [action]
//! key = "actions"
//! layout = "tcp"                  # tcp, rel-tcp, rel-tcp-window, joint (the `fastumi convert` layouts)
//!
//! [prompt]                        # optional, openpi only
//! key = "prompt"
//! text = "pick up the cup"
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{PolicyError, Result};

/// One part of the state vector, in the column order `fastumi convert` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StatePart {
    /// The TCP pose in the base frame, `[x, y, z, qx, qy, qz, qw]` (the `tcp` layout).
    Tcp,
    /// The TCP pose relative to the TCP at the run's first observation, `T_0^-1 T_now`,
    /// `[x, y, z, qx, qy, qz, qw]` (the `rel-tcp` window layout with one window).
    RelTcp,
    /// Joint positions in chain order, rad (the `joint` layout).
    Joints,
    /// The gripper opening over the gripper's largest, clipped to [0, 1] (the column every
    /// `fastumi convert` layout ends with).
    Gripper,
    /// The gripper opening in metres (`robot0_gripper_width` of `fastumi export zarr`).
    GripperWidthM,
}

impl StatePart {
    /// Columns it takes for an arm of `dof` joints.
    pub fn columns(self, dof: usize) -> usize {
        match self {
            StatePart::Tcp | StatePart::RelTcp => 7,
            StatePart::Joints => dof,
            StatePart::Gripper | StatePart::GripperWidthM => 1,
        }
    }
}

/// What the state vector holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateSpec {
    /// ONNX input name / openpi observation key.
    pub key: String,
    /// Parts, in order.
    pub parts: Vec<StatePart>,
}

/// Image tensor layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageLayout {
    /// Height, width, channel (openpi's DROID and LIBERO examples).
    Hwc,
    /// Channel, height, width (torch exports).
    Chw,
}

/// Image element type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageDType {
    /// Bytes, 0..255.
    U8,
    /// Floats, byte / 255.
    F32,
}

/// What the image input holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageSpec {
    /// ONNX input name / openpi observation key.
    pub key: String,
    /// Side of the square image (px).
    #[serde(default = "default_size")]
    pub size: u32,
    /// Tensor layout.
    #[serde(default = "default_layout")]
    pub layout: ImageLayout,
    /// Element type.
    #[serde(default = "default_image_dtype")]
    pub dtype: ImageDType,
}

fn default_size() -> u32 {
    224
}
fn default_layout() -> ImageLayout {
    ImageLayout::Hwc
}
fn default_image_dtype() -> ImageDType {
    ImageDType::U8
}

/// What an action row means: the layouts `fastumi convert` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionLayout {
    /// `[x, y, z, qx, qy, qz, qw, gripper]`: absolute TCP poses; row k is the pose k steps
    /// after the observation (row 0 the observation's own step).
    Tcp,
    /// `[dx, dy, dz, qx, qy, qz, qw, gripper]`: the paper's consecutive steps; row k is the
    /// step from pose k to pose k + 1 (translation in base axes, `R_k^-1 R_{k+1}`), pose 0
    /// the observed TCP.
    RelTcp,
    /// `[x, y, z, qx, qy, qz, qw, gripper]`: UMI's poses relative to the observed TCP,
    /// `T_obs^-1 T_k` (the `rel-tcp --relative window` layout, a window per chunk).
    RelTcpWindow,
    /// `[q1..q_dof, gripper]`: joint positions (rad).
    Joint,
}

/// What the action output holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionSpec {
    /// ONNX output name / openpi reply key.
    #[serde(default = "default_action_key")]
    pub key: String,
    /// Row layout.
    pub layout: ActionLayout,
    /// Use at most this many rows of each chunk (`None`: all).
    #[serde(default)]
    pub max_steps: Option<usize>,
}

fn default_action_key() -> String {
    "actions".into()
}

/// A text prompt sent with every observation (openpi's language-conditioned policies).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PromptSpec {
    /// Observation key.
    #[serde(default = "default_prompt_key")]
    pub key: String,
    /// The prompt.
    pub text: String,
}

fn default_prompt_key() -> String {
    "prompt".into()
}

/// A policy description.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySpec {
    /// Rate of the actions in a chunk (Hz): action k is due `k / rate_hz` after the
    /// observation it answers.
    pub rate_hz: f64,
    /// The state input, if any.
    #[serde(default)]
    pub state: Option<StateSpec>,
    /// The image input, if any.
    #[serde(default)]
    pub image: Option<ImageSpec>,
    /// The action output.
    pub action: ActionSpec,
    /// The prompt, if any.
    #[serde(default)]
    pub prompt: Option<PromptSpec>,
    /// The gripper width a gripper column of 1 means (m); default: the gripper profile's
    /// largest opening (what `fastumi convert` normalizes with).
    #[serde(default)]
    pub gripper_max_width_m: Option<f64>,
}

impl PolicySpec {
    /// The description a policy server gets without `--policy-config`: the `tcp` layout
    /// for state and actions at 10 Hz, keys in openpi's LIBERO style.
    pub fn openpi_default() -> Self {
        PolicySpec {
            rate_hz: 10.0,
            state: Some(StateSpec {
                key: "observation/state".into(),
                parts: vec![StatePart::Tcp, StatePart::Gripper],
            }),
            image: Some(ImageSpec {
                key: "observation/image".into(),
                size: 224,
                layout: ImageLayout::Hwc,
                dtype: ImageDType::U8,
            }),
            action: ActionSpec {
                key: "actions".into(),
                layout: ActionLayout::Tcp,
                max_steps: None,
            },
            prompt: None,
            gripper_max_width_m: None,
        }
    }

    /// The description a local model gets without `--policy-config`: input `state` (tcp
    /// layout), output `actions` (tcp layout), 10 Hz.
    pub fn onnx_default() -> Self {
        PolicySpec {
            rate_hz: 10.0,
            state: Some(StateSpec {
                key: "state".into(),
                parts: vec![StatePart::Tcp, StatePart::Gripper],
            }),
            image: None,
            action: ActionSpec {
                key: "actions".into(),
                layout: ActionLayout::Tcp,
                max_steps: None,
            },
            prompt: None,
            gripper_max_width_m: None,
        }
    }

    /// Parses a description; `source_name` names it in errors.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self> {
        let spec: PolicySpec =
            toml::from_str(text).map_err(|e| PolicyError::config(source_name, e.to_string()))?;
        spec.validate(source_name)?;
        Ok(spec)
    }

    /// Reads a description file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| fastumi_sdk::Error::io("reading", path, e))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Checks the numbers.
    pub fn validate(&self, source_name: &str) -> Result<()> {
        let bad = |d: String| -> Result<()> { Err(PolicyError::config(source_name, d).into()) };
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return bad(format!("rate_hz = {} must be in (0, 1000]", self.rate_hz));
        }
        if let Some(s) = &self.state
            && s.parts.is_empty()
        {
            return bad("state.parts is empty (leave [state] out instead)".into());
        }
        if let Some(i) = &self.image
            && (i.size == 0 || i.size > 4096)
        {
            return bad(format!("image.size = {} must be in 1..=4096", i.size));
        }
        if self.action.max_steps == Some(0) {
            return bad("action.max_steps = 0 leaves no action".into());
        }
        if let Some(w) = self.gripper_max_width_m
            && !(w.is_finite() && w > 0.0)
        {
            return bad(format!("gripper_max_width_m = {w} must be > 0"));
        }
        Ok(())
    }

    /// Columns of the state vector for an arm of `dof` joints.
    pub fn state_columns(&self, dof: usize) -> usize {
        self.state
            .as_ref()
            .map(|s| s.parts.iter().map(|p| p.columns(dof)).sum())
            .unwrap_or(0)
    }

    /// Columns of an action row for an arm of `dof` joints.
    pub fn action_columns(&self, dof: usize) -> usize {
        match self.action.layout {
            ActionLayout::Joint => dof + 1,
            _ => 8,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_example_in_the_docs_parses_and_mistakes_are_named() {
        let doc = include_str!("spec.rs");
        let example: String = doc
            .lines()
            .skip_while(|l| !l.contains("```toml"))
            .skip(1)
            .take_while(|l| !l.contains("```"))
            .map(|l| l.trim_start_matches("//!").trim_start().to_string() + "\n")
            .collect();
        let s = PolicySpec::from_toml_str(&example, "doc").unwrap();
        assert_eq!(s.action.layout, ActionLayout::Tcp);
        assert_eq!(s.state_columns(6), 8);
        let e = PolicySpec::from_toml_str(
            "rate_hz = 10\n[action]\nlayout = \"tcp\"\nmax_stpes = 3\n",
            "p.toml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("max_stpes"), "{e}");
        let e = PolicySpec::from_toml_str("rate_hz = -1\n[action]\nlayout = \"joint\"\n", "p")
            .unwrap_err();
        assert!(e.to_string().contains("rate_hz"), "{e}");
        let e = PolicySpec::from_toml_str("rate_hz = 5\n[action]\nlayout = \"quat\"\n", "p")
            .unwrap_err();
        assert!(e.to_string().contains("quat"), "{e}");
    }
}

#[cfg(test)]
mod example_files {
    use super::*;

    #[test]
    fn every_example_policy_config_parses() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.extension().is_some_and(|e| e == "toml") {
                let s = PolicySpec::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                assert!(s.rate_hz > 0.0);
                n += 1;
            }
        }
        assert!(n >= 3, "{n} example configs");
    }
}
