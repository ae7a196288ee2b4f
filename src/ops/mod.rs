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
    clear_upper_vector_state();
}

/// faer's kernels leave the upper halves of the AVX registers dirty; the
/// scalar SSE code that follows (and each call into libm's VEX-encoded expf)
/// then pays a state-transition penalty per instruction. Measured: the
/// spatial softmax of a flat frame took 2 ms instead of 0.06 ms.
#[inline]
fn clear_upper_vector_state() {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx")]
        unsafe fn zero_upper() {
            std::arch::x86_64::_mm256_zeroupper();
        }
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU supports AVX, checked just above.
            unsafe { zero_upper() }
        }
    }
}

/// A row-major `rows x cols` view of a slice.
pub(crate) fn view<T: Scalar>(data: &[T], rows: usize, cols: usize) -> MatRef<'_, T> {
    MatRef::from_row_major_slice(&data[..rows * cols], rows, cols)
}

pub(crate) fn view_mut<T: Scalar>(data: &mut [T], rows: usize, cols: usize) -> MatMut<'_, T> {
    MatMut::from_row_major_slice_mut(&mut data[..rows * cols], rows, cols)
}
