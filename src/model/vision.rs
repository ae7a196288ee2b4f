//! The per-frame parts: the conv encoders and the transposed-conv image decoder.

use crate::artifact::Artifact;
use crate::error::ArtifactError;
use crate::ops::activation::leaky_relu;
use crate::ops::conv::{Conv2d, ConvTranspose2d, Convolution};
use crate::scalar::Scalar;

/// Three 3x3 layers with LeakyReLU after each, as EIPL's encoders and decoder.
#[derive(Debug, Clone)]
pub struct ConvStack<C> {
    pub layers: [C; 3],
}

/// 3 -> 16 -> 32 -> k convs: image (3, h, w) -> features (k, h - 6, w - 6).
pub type Encoder<T> = ConvStack<Conv2d<T>>;
/// k -> 32 -> 16 -> 3 transposed convs: features (k, h, w) -> image (3, h + 6, w + 6).
pub type Decoder<T> = ConvStack<ConvTranspose2d<T>>;

/// Intermediate maps and scratch, sized once for every layer of the stacks they serve.
#[derive(Debug, Clone)]
pub struct StackBuffers<T> {
    maps: [Vec<T>; 2],
    scratch: Vec<T>,
}

impl<T: Scalar> StackBuffers<T> {
    pub fn new() -> Self {
        Self { maps: [Vec::new(), Vec::new()], scratch: Vec::new() }
    }

    /// Grows the buffers to fit `stack` on (h, w) inputs; called at set-up, never in a step.
    pub fn fit<C: Convolution<Elem = T>>(&mut self, stack: &ConvStack<C>, height: usize, width: usize) {
        let (mut h, mut w) = (height, width);
        for (i, layer) in stack.layers.iter().enumerate() {
            self.scratch.resize(self.scratch.len().max(layer.scratch_len(h, w)), T::ZERO);
            (h, w) = layer.output_size(h, w);
            if i < 2 {
                let n = layer.out_channels() * h * w;
                self.maps[i].resize(self.maps[i].len().max(n), T::ZERO);
            }
        }
    }
}

impl<C: Convolution> ConvStack<C> {
    pub fn from_artifact(artifact: &mut Artifact<C::Elem>, prefix: &str, channels: [usize; 4]) -> Result<Self, ArtifactError> {
        let mut layer = |i: usize| -> Result<C, ArtifactError> {
            let weight = artifact.take(&format!("{prefix}.{}.weight", 2 * i))?;
            let bias = artifact.take(&format!("{prefix}.{}.bias", 2 * i))?;
            Ok(C::new(weight, bias, channels[i], channels[i + 1], 3))
        };
        Ok(Self { layers: [layer(0)?, layer(1)?, layer(2)?] })
    }

    pub fn output_size(&self, height: usize, width: usize) -> (usize, usize) {
        self.layers.iter().fold((height, width), |(h, w), layer| layer.output_size(h, w))
    }

    pub fn forward(&self, input: &[C::Elem], height: usize, width: usize, slope: C::Elem, buf: &mut StackBuffers<C::Elem>,
                   out: &mut [C::Elem]) {
        let StackBuffers { maps: [first, second], scratch } = buf;
        let [l1, l2, l3] = &self.layers;
        let (h1, w1) = l1.output_size(height, width);
        let (h2, w2) = l2.output_size(h1, w1);
        let (h3, w3) = l3.output_size(h2, w2);
        let first = &mut first[..l1.out_channels() * h1 * w1];
        let second = &mut second[..l2.out_channels() * h2 * w2];
        let out = &mut out[..l3.out_channels() * h3 * w3];
        l1.forward(input, height, width, scratch, first);
        leaky_relu(first, slope);
        l2.forward(first, h1, w1, scratch, second);
        leaky_relu(second, slope);
        l3.forward(second, h2, w2, scratch, out);
        leaky_relu(out, slope);
    }
}
