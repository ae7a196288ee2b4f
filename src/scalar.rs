//! The float types the engine runs in: f32 for deployment, f64 for parity.

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub};

pub trait Scalar:
    faer::traits::RealField
    + Copy
    + Default
    + Debug
    + PartialOrd
    + Send
    + Sync
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + MulAssign
    + 'static
{
    const ZERO: Self;
    const ONE: Self;
    /// Below this argument `exp` returns 0. Subnormal arithmetic is orders of
    /// magnitude slower on x86, and subnormals arise not only from exp itself
    /// but from products such as weight * coordinate in the spatial softmax
    /// (coordinates go down to 1 / 1000). exp(-80) = 1.8e-35 in f32 and
    /// exp(-700) = 9.9e-305 in f64 stay normal after such a product, and a
    /// weight that small cannot change a sum that includes the maximum's 1.
    const EXP_UNDERFLOW: Self;

    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
    fn from_f32(v: f32) -> Self;
    fn exp(self) -> Self;
    fn tanh(self) -> Self;
    fn max(self, other: Self) -> Self;

    /// exp(x), or 0 below `EXP_UNDERFLOW`.
    #[inline]
    fn exp_flushed(self) -> Self {
        if self < Self::EXP_UNDERFLOW {
            Self::ZERO
        } else {
            self.exp()
        }
    }

    /// The logistic function, as PyTorch's `sigmoid`: 1 / (1 + exp(-x)).
    #[inline]
    fn sigmoid(self) -> Self {
        Self::ONE / (Self::ONE + (-self).exp())
    }
}

macro_rules! impl_scalar {
    ($t:ty, $underflow:expr) => {
        impl Scalar for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const EXP_UNDERFLOW: Self = $underflow;

            #[inline]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn from_f32(v: f32) -> Self {
                v as $t
            }
            #[inline]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline]
            fn tanh(self) -> Self {
                <$t>::tanh(self)
            }
            #[inline]
            fn max(self, other: Self) -> Self {
                <$t>::max(self, other)
            }
        }
    };
}

// ln(f32::MIN_POSITIVE) = -87.34 and ln(f64::MIN_POSITIVE) = -708.40, less ln(1000) = 6.9 of headroom
impl_scalar!(f32, -80.0);
impl_scalar!(f64, -700.0);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_flushed_stays_normal_after_a_product_with_a_coordinate() {
        for x in [-79.9f32, -80.1, -87.31, -88.0, -100.0, -1e9] {
            let y = x.exp_flushed() * (1.0 / 1000.0);
            assert!(y == 0.0 || y.is_normal(), "exp({x}) / 1000 = {y:e}");
        }
        for x in [-699.9f64, -700.1, -745.0] {
            let y = x.exp_flushed() * (1.0 / 1000.0);
            assert!(y == 0.0 || y.is_normal(), "exp({x}) / 1000 = {y:e}");
        }
        assert_eq!(0.5f64.exp_flushed(), 0.5f64.exp());
    }

    #[test]
    fn sigmoid_hand_values() {
        assert_eq!(0.0f64.sigmoid(), 0.5);
        assert!((2.0f64.sigmoid() - 0.880_797_077_977_882_3).abs() < 1e-15);
    }
}
