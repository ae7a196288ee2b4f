//! hsarnn: inference engine for the deep-predictive-learning motion models of
//! "Achieving Faster and More Accurate Operation of Deep Predictive Learning"
//! (SARNN, HSARNN, SARNNST, HSARNNST), verified against the PyTorch reference
//! in `reference/`.
//!
//! Forward kinematics of URDF robots (for hand trajectories) is in
//! [`kinematics`].
//!
//! Load an artifact with [`Model::load`], wrap it in an [`Engine`] and call
//! [`Engine::step`] once per control period.

pub mod artifact;
pub mod config;
pub mod control;
pub mod dataset;
pub mod error;
pub mod kinematics;
pub mod model;
pub mod ops;
pub mod scalar;

pub use artifact::Artifact;
pub use config::ModelConfig;
pub use error::{ArtifactError, KinematicsError, StepError};
pub use model::{Engine, Image, Mode, Model, SafetyCounts, StepOutput};
pub use scalar::Scalar;

/// Version of the `.safetensors` model artifact layout this crate reads.
/// Must equal `reference.artifact.FORMAT_VERSION`; an artifact with a newer
/// version is refused.
pub const ARTIFACT_FORMAT_VERSION: u32 = 1;

#[cfg(feature = "python")]
mod python;
