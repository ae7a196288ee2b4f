//! Element-wise activations.

use crate::scalar::Scalar;

/// PyTorch's LeakyReLU: x if x > 0, else slope * x.
///
/// Written as a select of two computed values so that it compiles to vector
/// blends: with a branch on the sign of noisy conv outputs (mispredicted about
/// half the time) the SARNN control step took 0.81 ms instead of 0.54 ms.
pub fn leaky_relu<T: Scalar>(x: &mut [T], slope: T) {
    for v in x {
        let scaled = *v * slope;
        *v = if *v > T::ZERO { *v } else { scaled };
    }
}

pub fn tanh<T: Scalar>(x: &mut [T]) {
    for v in x {
        *v = v.tanh();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leaky_relu_hand_values() {
        let mut x = [-2.0f64, 0.0, 3.0];
        leaky_relu(&mut x, 0.3);
        assert_eq!(x, [-2.0 * 0.3, 0.0, 3.0]);
    }
}
