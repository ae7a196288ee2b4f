//! Typed errors of the engine.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum ArtifactError {
    #[error("{path}: cannot read file: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: not a readable safetensors file: {reason}")]
    Corrupt { path: String, reason: String },
    #[error("{path}: metadata field {field} is missing")]
    MissingField { path: String, field: &'static str },
    #[error("{path}: metadata field {field} is invalid: {reason}")]
    InvalidField { path: String, field: &'static str, reason: String },
    #[error("{path}: format_version {found} is newer than this reader's {supported}")]
    NewerVersion { path: String, found: u32, supported: u32 },
    #[error("{path}: tensor {tensor} is missing")]
    MissingTensor { path: String, tensor: String },
    #[error("{path}: tensor {tensor} has dtype {found}, expected F32")]
    Dtype { path: String, tensor: String, found: String },
    #[error("{path}: tensor {tensor} has shape {found:?}, config implies {expected:?}")]
    Shape { path: String, tensor: String, found: Vec<usize>, expected: Vec<usize> },
    #[error("{path}: tensor {tensor} is not part of a {model} model")]
    UnexpectedTensor { path: String, tensor: String, model: String },
}

#[derive(Debug, Error, PartialEq)]
pub enum StepError {
    #[error("{what}: expected {expected} values, got {found}")]
    Length { what: &'static str, expected: usize, found: usize },
}
