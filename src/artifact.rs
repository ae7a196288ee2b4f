//! Loading the `.safetensors` model artifact written by `reference.artifact`.

use std::collections::HashMap;
use std::path::Path;

use safetensors::{Dtype, SafeTensors};

use crate::config::{CoreKind, JointHeadKind, ModelConfig};
use crate::error::ArtifactError;
use crate::scalar::Scalar;
use crate::ARTIFACT_FORMAT_VERSION;

/// Everything in an artifact, converted to the engine's float type.
#[derive(Debug, Clone)]
pub struct Artifact<T> {
    pub config: ModelConfig,
    pub format_version: u32,
    pub joint_bounds: [Vec<T>; 2], // minimum, maximum per joint
    pub tensors: HashMap<String, Vec<T>>,
}

/// Tensor names and shapes a model of this config has: the PyTorch `state_dict` of `DPLModel`.
pub fn expected_tensors(config: &ModelConfig) -> Vec<(String, Vec<usize>)> {
    let (k, d) = (config.k_points, config.joint_dim);
    let mut out = Vec::new();
    let mut push = |name: &str, shape: &[usize]| out.push((name.to_string(), shape.to_vec()));
    for encoder in ["pos_encoder", "im_encoder"] {
        for (i, (o, c)) in [(16, 3), (32, 16), (k, 32)].into_iter().enumerate() {
            push(&format!("{encoder}.{}.weight", 2 * i), &[o, c, 3, 3]);
            push(&format!("{encoder}.{}.bias", 2 * i), &[o]);
        }
    }
    let mut lstm = |name: &str, inputs: usize, hidden: usize| {
        push(&format!("core.{name}.weight_ih"), &[4 * hidden, inputs]);
        push(&format!("core.{name}.weight_hh"), &[4 * hidden, hidden]);
        push(&format!("core.{name}.bias_ih"), &[4 * hidden]);
        push(&format!("core.{name}.bias_hh"), &[4 * hidden]);
    };
    let features = match config.core {
        CoreKind::Lstm => {
            lstm("lstm", 2 * k + d, config.hidden_dim);
            config.hidden_dim
        }
        CoreKind::Hierarchical => {
            let (m, u) = (config.modality_dim, config.union_dim);
            lstm("points_lstm", 2 * k, m);
            lstm("joints_lstm", d, m);
            lstm("union_lstm", 2 * m, u);
            for name in ["to_points_state", "to_joints_state"] {
                push(&format!("core.{name}.weight"), &[m, u]);
                push(&format!("core.{name}.bias"), &[m]);
            }
            m
        }
    };
    let joint_out = match config.joint_head {
        JointHeadKind::Linear => d,
        JointHeadKind::Softmax => d * config.st_bins,
    };
    push("joint_head.0.weight", &[joint_out, features]);
    push("joint_head.0.bias", &[joint_out]);
    push("point_head.0.weight", &[2 * k, features]);
    push("point_head.0.bias", &[2 * k]);
    for (i, (c, o)) in [(k, 32), (32, 16), (16, 3)].into_iter().enumerate() {
        push(&format!("decoder_image.{}.weight", 2 * i), &[c, o, 3, 3]);
        push(&format!("decoder_image.{}.bias", 2 * i), &[o]);
    }
    out
}

impl<T: Scalar> Artifact<T> {
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ArtifactError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| ArtifactError::Io { path: path.display().to_string(), source })?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }

    /// Parses an artifact held in memory; `path` only names it in errors.
    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<Self, ArtifactError> {
        let p = || path.to_string();
        let corrupt = |e: safetensors::SafeTensorError| ArtifactError::Corrupt { path: p(), reason: e.to_string() };
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(corrupt)?;
        let tensors = SafeTensors::deserialize(bytes).map_err(corrupt)?;
        let meta = header.metadata().clone().unwrap_or_default();
        let field = |name: &'static str| meta.get(name).ok_or(ArtifactError::MissingField { path: p(), field: name });
        let invalid = |field: &'static str, reason: String| ArtifactError::InvalidField { path: p(), field, reason };

        let version_text = field("format_version")?;
        let format_version: u32 = version_text
            .parse()
            .map_err(|_| invalid("format_version", format!("{version_text:?} is not an integer")))?;
        if format_version > ARTIFACT_FORMAT_VERSION {
            return Err(ArtifactError::NewerVersion { path: p(), found: format_version, supported: ARTIFACT_FORMAT_VERSION });
        }
        let config: ModelConfig = serde_json::from_str(field("config")?).map_err(|e| invalid("config", e.to_string()))?;
        config.validate().map_err(|reason| invalid("config", reason))?;
        let bounds: Vec<Vec<f32>> =
            serde_json::from_str(field("joint_bounds")?).map_err(|e| invalid("joint_bounds", e.to_string()))?;
        let d = config.joint_dim;
        if bounds.len() != 2 || bounds.iter().any(|row| row.len() != d) {
            return Err(invalid("joint_bounds", format!("expected shape (2, {d})")));
        }
        if (0..d).any(|j| !(bounds[1][j] > bounds[0][j]) || !bounds[0][j].is_finite() || !bounds[1][j].is_finite()) {
            return Err(invalid("joint_bounds", "must be finite with max > min per joint".into()));
        }

        let expected = expected_tensors(&config);
        let mut loaded = HashMap::with_capacity(expected.len());
        for (name, shape) in &expected {
            let view = tensors.tensor(name).map_err(|_| ArtifactError::MissingTensor { path: p(), tensor: name.clone() })?;
            if view.dtype() != Dtype::F32 {
                return Err(ArtifactError::Dtype { path: p(), tensor: name.clone(), found: format!("{:?}", view.dtype()) });
            }
            if view.shape() != shape.as_slice() {
                return Err(ArtifactError::Shape {
                    path: p(),
                    tensor: name.clone(),
                    found: view.shape().to_vec(),
                    expected: shape.clone(),
                });
            }
            let values: Vec<f32> = view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
            if let Some((index, value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(ArtifactError::NonFinite { path: p(), tensor: name.clone(), index, value: *value });
            }
            loaded.insert(name.clone(), values.into_iter().map(T::from_f32).collect());
        }
        let mut names = tensors.names();
        names.sort();
        if let Some(extra) = names.into_iter().find(|n| !loaded.contains_key(*n)) {
            return Err(ArtifactError::UnexpectedTensor { path: p(), tensor: extra.to_string(), model: config.name.clone() });
        }
        let to_t = |row: &Vec<f32>| row.iter().map(|v| T::from_f32(*v)).collect();
        Ok(Self { joint_bounds: [to_t(&bounds[0]), to_t(&bounds[1])], config, format_version, tensors: loaded })
    }

    /// Takes a tensor out of the artifact (each is used by exactly one layer).
    pub(crate) fn take(&mut self, name: &str) -> Result<Vec<T>, ArtifactError> {
        self.tensors
            .remove(name)
            .ok_or_else(|| ArtifactError::MissingTensor { path: self.config.name.clone(), tensor: name.to_string() })
    }
}
