//! hsarnn: inference engine for the deep-predictive-learning motion models of
//! "Achieving Faster and More Accurate Operation of Deep Predictive Learning".
//!
//! This first version holds the interchange constants shared with the PyTorch
//! reference; the engine itself (ops, models, artifact loading) follows.

/// Version of the `.safetensors` model artifact layout this crate reads.
/// Must equal `reference.artifact.FORMAT_VERSION`; an artifact with a newer
/// version is refused.
pub const ARTIFACT_FORMAT_VERSION: u32 = 1;

#[cfg(feature = "python")]
mod python;
