//! The hierarchical core: Modality LSTMs for points and joints under a Union
//! LSTM whose projected output becomes the modalities' next hidden state
//! (wiring documented in `reference/cores.py`).

use super::CoreBuffers;
use crate::ops::activation::tanh;
use crate::ops::linear::Linear;
use crate::ops::lstm::LstmCell;
use crate::scalar::Scalar;

#[derive(Debug, Clone)]
pub struct HierarchicalCore<T> {
    pub points_lstm: LstmCell<T>,
    pub joints_lstm: LstmCell<T>,
    pub union_lstm: LstmCell<T>,
    pub to_points_state: Linear<T>,
    pub to_joints_state: Linear<T>,
}

impl<T: Scalar> HierarchicalCore<T> {
    /// State (f_k, c_k, f_a, c_a, h_u, c_u), as the reference's tuple.
    pub fn state_sizes(&self) -> Vec<usize> {
        let (m, u) = (self.points_lstm.hidden_size, self.union_lstm.hidden_size);
        vec![m, m, m, m, u, u]
    }

    pub fn step(&self, points: &[T], joints: &[T], state: &mut [Vec<T>], buf: &mut CoreBuffers<T>) {
        let [fk, ck, fa, ca, hu, cu] = state else { unreachable!("HierarchicalCore state has six tensors") };
        self.points_lstm.forward(points, fk, ck, &mut buf.points_hidden, &mut buf.gates);
        self.joints_lstm.forward(joints, fa, ca, &mut buf.joints_hidden, &mut buf.gates);
        let m = buf.points_hidden.len();
        let union_input = &mut buf.input[..2 * m];
        union_input[..m].copy_from_slice(&buf.points_hidden);
        union_input[m..].copy_from_slice(&buf.joints_hidden);
        self.union_lstm.forward(union_input, hu, cu, &mut buf.union_hidden, &mut buf.gates);
        hu.copy_from_slice(&buf.union_hidden);
        self.to_points_state.forward(hu, fk);
        tanh(fk);
        self.to_joints_state.forward(hu, fa);
        tanh(fa);
    }
}
