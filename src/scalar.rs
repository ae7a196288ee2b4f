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
    /// Below this argument `exp` is subnormal or zero. The engine returns 0
    /// there instead: subnormal arithmetic is orders of magnitude slower on
    /// x86, and a weight under 1.2e-38 (f32) cannot change a sum of weights
    /// that includes the maximum's 1.
    const EXP_UNDERFLOW: Self;

    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
    fn from_f32(v: f32) -> Self;
    fn exp(self) -> Self;
    fn tanh(self) -> Self;
    fn max(self, other: Self) -> Self;

    /// exp(x), flushed to 0 where the result would be subnormal.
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

// ln(f32::MIN_POSITIVE) = -87.34, ln(f64::MIN_POSITIVE) = -708.40
impl_scalar!(f32, -87.3);
impl_scalar!(f64, -708.3);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_flushed_never_returns_a_subnormal() {
        for x in [-87.2f32, -87.29, -87.31, -88.0, -100.0, -1e9] {
            let y = x.exp_flushed();
            assert!(y == 0.0 || y.is_normal(), "exp({x}) = {y:e}");
        }
        for x in [-708.2f64, -708.31, -745.0] {
            let y = x.exp_flushed();
            assert!(y == 0.0 || y.is_normal(), "exp({x}) = {y:e}");
        }
        assert_eq!(0.5f64.exp_flushed(), 0.5f64.exp());
    }

    #[test]
    fn sigmoid_hand_values() {
        assert_eq!(0.0f64.sigmoid(), 0.5);
        assert!((2.0f64.sigmoid() - 0.880_797_077_977_882_3).abs() < 1e-15);
    }
}
