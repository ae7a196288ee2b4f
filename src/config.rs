//! The model configuration, as the reference's `ModelConfig` writes it into
//! the artifact's metadata (field for field).

use serde::Deserialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CoreKind {
    Lstm,
    Hierarchical,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointHeadKind {
    Linear,
    Softmax,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Decode {
    Argmax,
    Expectation,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    pub name: String,
    pub joint_dim: usize,
    pub k_points: usize,
    pub image_size: (usize, usize), // (height, width)
    pub core: CoreKind,
    pub hidden_dim: usize,
    pub modality_dim: usize,
    pub union_dim: usize,
    pub joint_head: JointHeadKind,
    pub st_bins: usize,
    pub st_margin: f64,
    pub st_sigma: f64,
    pub st_decode: Decode,
    pub temperature: f64,
    pub heatmap_size: f64,
    pub leaky_slope: f64,
}

impl ModelConfig {
    /// Size of the encoders' feature maps: three unpadded 3x3 convs.
    pub fn feature_size(&self) -> (usize, usize) {
        (self.image_size.0 - 6, self.image_size.1 - 6)
    }

    /// Checks what serde cannot: sizes the layers need.
    pub fn validate(&self) -> Result<(), String> {
        let (h, w) = self.image_size;
        if h < 7 || w < 7 {
            return Err(format!("image_size ({h}, {w}) is below 7x7"));
        }
        for (name, v) in [
            ("joint_dim", self.joint_dim),
            ("k_points", self.k_points),
            ("hidden_dim", self.hidden_dim),
            ("modality_dim", self.modality_dim),
            ("union_dim", self.union_dim),
            ("st_bins", self.st_bins),
        ] {
            if v == 0 {
                return Err(format!("{name} must be positive"));
            }
        }
        if !(self.temperature > 0.0 && self.heatmap_size > 0.0) {
            return Err("temperature and heatmap_size must be positive".into());
        }
        Ok(())
    }
}
