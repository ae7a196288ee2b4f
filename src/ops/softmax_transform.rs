//! Decoding the Softmax Transformation: per joint, a distribution over bins
//! spanning [low, low + bins * width] back to one value.

use crate::scalar::Scalar;

/// The bins of one artifact: centre i = low + (i + 0.5) * width, as the reference computes it.
#[derive(Debug, Clone, Copy)]
pub struct Bins<T> {
    pub count: usize,
    pub low: T,
    pub width: T,
}

impl<T: Scalar> Bins<T> {
    #[inline]
    pub fn centre(&self, i: usize) -> T {
        self.low + (T::from_f64(i as f64) + T::from_f64(0.5)) * self.width
    }

    /// logits (d, bins) -> values (d): the centre of the first largest bin (the paper's rule).
    pub fn decode_argmax(&self, logits: &[T], values: &mut [T]) {
        for (row, v) in logits.chunks_exact(self.count).zip(values.iter_mut()) {
            let mut best = 0;
            for (i, l) in row.iter().enumerate() {
                if *l > row[best] {
                    best = i;
                }
            }
            *v = self.centre(best);
        }
    }

    /// logits (d, bins) -> values (d): the expectation of the centres under softmax(logits).
    pub fn decode_expectation(&self, logits: &[T], values: &mut [T]) {
        for (row, v) in logits.chunks_exact(self.count).zip(values.iter_mut()) {
            let max = row.iter().copied().fold(row[0], T::max);
            let (mut sum, mut weighted) = (T::ZERO, T::ZERO);
            for (i, l) in row.iter().enumerate() {
                let e = (*l - max).exp_flushed();
                sum += e;
                weighted += e * self.centre(i);
            }
            *v = weighted / sum;
        }
    }

    /// logits (d, bins) -> softmax over each row, in place.
    pub fn softmax(&self, logits: &mut [T]) {
        for row in logits.chunks_exact_mut(self.count) {
            let max = row.iter().copied().fold(row[0], T::max);
            let mut sum = T::ZERO;
            for l in row.iter_mut() {
                *l = (*l - max).exp_flushed();
                sum += *l;
            }
            for l in row.iter_mut() {
                *l = *l / sum;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_and_expectation_hand_computed() {
        let bins = Bins { count: 4, low: 0.0f64, width: 0.25 };
        let logits = [0.0, 5.0, 5.0, 1.0, /* second joint */ 0.0, 0.0, 0.0, 0.0];
        let mut values = [0.0; 2];
        bins.decode_argmax(&logits, &mut values);
        assert_eq!(values, [0.375, 0.125]); // first of the tied maxima; all equal -> bin 0
        bins.decode_expectation(&logits, &mut values);
        assert!((values[1] - 0.5).abs() < 1e-15); // uniform -> mean of the centres
    }
}
