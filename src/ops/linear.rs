//! Fully connected layer, as PyTorch's `Linear`: y = x W^T + b.

use super::{matmul, view, view_mut};
use crate::scalar::Scalar;

#[derive(Debug, Clone)]
pub struct Linear<T> {
    pub weight: Vec<T>, // (out, in)
    pub bias: Vec<T>,   // (out)
    pub in_features: usize,
    pub out_features: usize,
}

impl<T: Scalar> Linear<T> {
    /// input (n, in) -> output (n, out).
    pub fn forward(&self, input: &[T], output: &mut [T]) {
        let n = input.len() / self.in_features;
        for row in output[..n * self.out_features].chunks_exact_mut(self.out_features) {
            row.copy_from_slice(&self.bias);
        }
        matmul(
            view_mut(output, n, self.out_features),
            view(input, n, self.in_features),
            view(&self.weight, self.out_features, self.in_features).transpose(),
            true,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_hand_computed() {
        let layer = Linear { weight: vec![1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0], bias: vec![0.5, -0.5], in_features: 3, out_features: 2 };
        let mut out = [0.0; 4];
        layer.forward(&[1.0, 0.0, -1.0, 2.0, 2.0, 2.0], &mut out);
        assert_eq!(out, [-1.5, -2.5, 12.5, 29.5]);
    }
}
