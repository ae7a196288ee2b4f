//! SARNN's core: one LSTM cell over [points, joints].

use super::CoreBuffers;
use crate::ops::lstm::LstmCell;
use crate::scalar::Scalar;

#[derive(Debug, Clone)]
pub struct LstmCore<T> {
    pub cell: LstmCell<T>,
}

impl<T: Scalar> LstmCore<T> {
    /// State (h, c), as the reference's tuple.
    pub fn state_sizes(&self) -> Vec<usize> {
        vec![self.cell.hidden_size; 2]
    }

    pub fn step(&self, points: &[T], joints: &[T], state: &mut [Vec<T>], buf: &mut CoreBuffers<T>) {
        let input = &mut buf.input[..points.len() + joints.len()];
        input[..points.len()].copy_from_slice(points);
        input[points.len()..].copy_from_slice(joints);
        let [h, c] = state else { unreachable!("LstmCore state has two tensors") };
        self.cell.forward(input, h, c, &mut buf.joints_hidden, &mut buf.gates);
        h.copy_from_slice(&buf.joints_hidden);
        buf.points_hidden.copy_from_slice(h);
    }
}
