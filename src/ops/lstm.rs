//! LSTM cell, as PyTorch's `LSTMCell` (gate order i, f, g, o).

use super::linear::Linear;
use crate::scalar::Scalar;

#[derive(Debug, Clone)]
pub struct LstmCell<T> {
    pub input: Linear<T>,  // weight_ih (4H, in), bias_ih
    pub hidden: Linear<T>, // weight_hh (4H, H), bias_hh
    pub hidden_size: usize,
}

impl<T: Scalar> LstmCell<T> {
    /// Gate buffers: 4 H for the input part and 4 H for the hidden part.
    pub fn scratch_len(&self) -> usize {
        8 * self.hidden_size
    }

    /// One step for a single sample: reads x and h_prev, updates c in place, writes h.
    pub fn forward(&self, x: &[T], h_prev: &[T], c: &mut [T], h: &mut [T], scratch: &mut [T]) {
        let n = self.hidden_size;
        let (gates, hidden_gates) = scratch[..8 * n].split_at_mut(4 * n);
        self.input.forward(x, gates);
        self.hidden.forward(h_prev, hidden_gates);
        for (g, hg) in gates.iter_mut().zip(hidden_gates.iter()) {
            *g += *hg;
        }
        for j in 0..n {
            let i = gates[j].sigmoid();
            let f = gates[n + j].sigmoid();
            let g = gates[2 * n + j].tanh();
            let o = gates[3 * n + j].sigmoid();
            c[j] = f * c[j] + i * g;
            h[j] = o * c[j].tanh();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lstm_cell_hand_computed() {
        // H = 1, one input; all weights 1 and biases 0: every gate sees x + h
        let one = |inputs| Linear { weight: vec![1.0f64; 4 * inputs], bias: vec![0.0; 4], in_features: inputs, out_features: 4 };
        let cell = LstmCell { input: one(1), hidden: one(1), hidden_size: 1 };
        let (mut c, mut h, mut scratch) = ([0.5], [0.0], [0.0; 8]);
        cell.forward(&[0.25], &[0.25], &mut c, &mut h, &mut scratch);
        let s = 1.0 / (1.0 + (-0.5f64).exp());
        let c_expected = s * 0.5 + s * 0.5f64.tanh();
        assert!((c[0] - c_expected).abs() < 1e-15);
        assert!((h[0] - s * c_expected.tanh()).abs() < 1e-15);
    }
}
