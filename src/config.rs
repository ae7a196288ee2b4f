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

    /// Checks what serde cannot: sizes the layers need, the documented upper
    /// bounds ([`limits`]) and, with checked arithmetic, the size of every
    /// tensor and engine buffer, so that nothing is allocated for a config
    /// that asks for too much. The error names the field and the bound.
    pub fn validate(&self) -> Result<(), String> {
        let (h, w) = self.image_size;
        if h < 7 || w < 7 {
            return Err(format!("image_size ({h}, {w}) is below 7x7"));
        }
        if h > limits::IMAGE_SIDE || w > limits::IMAGE_SIDE {
            return Err(format!("image_size ({h}, {w}) is above the bound {0}x{0}", limits::IMAGE_SIDE));
        }
        for (name, v, bound) in [
            ("joint_dim", self.joint_dim, limits::JOINTS),
            ("k_points", self.k_points, limits::POINTS),
            ("hidden_dim", self.hidden_dim, limits::WIDTH),
            ("modality_dim", self.modality_dim, limits::WIDTH),
            ("union_dim", self.union_dim, limits::WIDTH),
            ("st_bins", self.st_bins, limits::BINS),
        ] {
            if v == 0 {
                return Err(format!("{name} must be positive"));
            }
            if v > bound {
                return Err(format!("{name} {v} is above the bound {bound}"));
            }
        }
        for (name, v) in [("temperature", self.temperature), ("heatmap_size", self.heatmap_size), ("st_sigma", self.st_sigma)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} {v} must be finite and positive"));
            }
        }
        for (name, v) in [("st_margin", self.st_margin), ("leaky_slope", self.leaky_slope)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} {v} must be finite and not negative"));
            }
        }
        for (what, n) in self.largest_buffers() {
            match n {
                Some(n) if n <= limits::VALUES => {}
                _ => return Err(format!("{what} would hold more than the bound of {} values", limits::VALUES)),
            }
        }
        Ok(())
    }

    /// The largest tensors and engine buffers this config implies, in values;
    /// None where the size does not fit a usize.
    fn largest_buffers(&self) -> [(&'static str, Option<usize>); 4] {
        let (h, w) = self.image_size;
        let (k, d) = (self.k_points, self.joint_dim);
        let features = match self.core {
            CoreKind::Lstm => self.hidden_dim,
            CoreKind::Hierarchical => self.modality_dim,
        };
        let joint_out = match self.joint_head {
            JointHeadKind::Linear => Some(d),
            JointHeadKind::Softmax => d.checked_mul(self.st_bins),
        };
        let widest = self.hidden_dim.max(self.modality_dim).max(self.union_dim);
        // im2col of a 3x3 conv over the widest input (32 channels or k) at full image size
        let channels = k.max(32);
        [
            ("joint_head.0.weight", joint_out.and_then(|n| n.checked_mul(features))),
            ("an LSTM weight", widest.checked_mul(4).and_then(|n| n.checked_mul(widest.max(2 * k + d)))),
            ("the conv scratch", channels.checked_mul(9).and_then(|n| n.checked_mul(h + 4)).and_then(|n| n.checked_mul(w + 4))),
            ("the image buffer", h.checked_mul(w).and_then(|n| n.checked_mul(3))),
        ]
    }
}

/// Upper bounds on an artifact's config, checked before anything is
/// allocated (the reference's `reference.config.LIMITS` are the same). They
/// leave room far above the paper's sizes (64x64 images, 8 joints, 5 points,
/// widths 50, 2000 bins) and keep a hostile file from asking for terabytes.
pub mod limits {
    pub const IMAGE_SIDE: usize = 512;
    pub const JOINTS: usize = 64;
    pub const POINTS: usize = 64;
    /// hidden_dim, modality_dim, union_dim
    pub const WIDTH: usize = 4096;
    pub const BINS: usize = 100_000;
    /// Any one tensor or buffer: 2^28 values, 1 GiB in f32.
    pub const VALUES: usize = 1 << 28;
}
