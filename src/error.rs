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
    #[error("{path}: tensor {tensor} holds a non-finite value ({value}) at flat index {index}")]
    NonFinite { path: String, tensor: String, index: usize, value: f32 },
    #[error("{path}: tensor {tensor} is not part of a {model} model")]
    UnexpectedTensor { path: String, tensor: String, model: String },
}

/// A step the engine refused; its recurrent state is as before the step.
#[derive(Debug, Error, PartialEq)]
pub enum StepError {
    #[error("{what}: expected {expected} values, got {found}")]
    Length { what: &'static str, expected: usize, found: usize },
    #[error("{what}: value {index} is not finite")]
    NonFiniteInput { what: &'static str, index: usize },
    #[error("{what}: the model's output is not finite at {index} (weights or inputs too large for the float type)")]
    NonFiniteOutput { what: &'static str, index: usize },
}

/// A URDF that cannot be used, or a frame or joint it does not have; `source`
/// is the file (or the name given for URDF text).
#[derive(Debug, Error)]
pub enum KinematicsError {
    #[error("{path}: cannot read file: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{urdf}: malformed URDF: {reason}")]
    Malformed { urdf: String, reason: String },
    #[error("{urdf}: joint {joint} names link {link}, which the URDF does not define")]
    UnknownLink { urdf: String, joint: String, link: String },
    #[error("{urdf}: joint {joint} is {kind}; only revolute, continuous, prismatic and fixed joints are supported")]
    UnsupportedJoint { urdf: String, joint: String, kind: String },
    #[error("{urdf}: no frame (link) named {frame}")]
    UnknownFrame { urdf: String, frame: String },
    #[error("{urdf}: no independent movable joint named {joint}")]
    UnknownJoint { urdf: String, joint: String },
    #[error("{urdf}: joint values missing for {joint}")]
    MissingJoint { urdf: String, joint: String },
    #[error("{urdf}: {found} joint values, expected a multiple of {expected} (one value per independent joint)")]
    JointCount { urdf: String, expected: usize, found: usize },
}
