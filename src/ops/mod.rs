//! The layers of the models, each generic over f32 and f64. Tensors are flat
//! row-major slices (channels, then rows, then columns) in PyTorch's layouts;
//! callers own every buffer, so a control step allocates nothing.

pub mod activation;
pub mod conv;
pub mod linear;
pub mod lstm;
pub mod softmax_transform;
pub mod spatial_softmax;

use crate::scalar::Scalar;
use faer::mat::{MatMut, MatRef};
use faer::{Accum, Par};

/// `dst = lhs * rhs` (or `dst += lhs * rhs`) on one thread, with faer.
pub(crate) fn matmul<T: Scalar>(dst: MatMut<'_, T>, lhs: MatRef<'_, T>, rhs: MatRef<'_, T>, accumulate: bool) {
    let accum = if accumulate { Accum::Add } else { Accum::Replace };
    faer::linalg::matmul::matmul(dst, accum, lhs, rhs, T::ONE, Par::Seq);
}

/// A row-major `rows x cols` view of a slice.
pub(crate) fn view<T: Scalar>(data: &[T], rows: usize, cols: usize) -> MatRef<'_, T> {
    MatRef::from_row_major_slice(&data[..rows * cols], rows, cols)
}

pub(crate) fn view_mut<T: Scalar>(data: &mut [T], rows: usize, cols: usize) -> MatMut<'_, T> {
    MatMut::from_row_major_slice_mut(&mut data[..rows * cols], rows, cols)
}
