//! Spatial softmax (feature maps -> expected coordinates) and its inverse
//! (coordinates -> Gaussian heatmaps), on a [0,1] grid with x along columns
//! and y along rows.

use crate::scalar::Scalar;

/// Grid coordinate i / (n - 1), computed as the reference does so that f64 agrees to the bit.
#[inline]
fn coordinate<T: Scalar>(i: usize, n: usize) -> T {
    T::from_f64(i as f64) / T::from_f64((n - 1) as f64)
}

/// features (c, h, w) -> points (c, 2) as [x, y]: softmax of features / temperature
/// over each map (max subtracted, as PyTorch does after the division), then the
/// expected grid coordinate. `scratch` holds one map (h * w).
pub fn spatial_softmax<T: Scalar>(features: &[T], channels: usize, height: usize, width: usize, temperature: T,
                                  scratch: &mut [T], points: &mut [T]) {
    let n = height * width;
    for c in 0..channels {
        let logits = &mut scratch[..n];
        for (l, f) in logits.iter_mut().zip(&features[c * n..(c + 1) * n]) {
            *l = *f / temperature;
        }
        let max = logits.iter().copied().fold(logits[0], T::max);
        let (mut sum, mut sx, mut sy) = (T::ZERO, T::ZERO, T::ZERO);
        for y in 0..height {
            let gy: T = coordinate(y, height);
            let mut row_sum = T::ZERO;
            for x in 0..width {
                let e = (logits[y * width + x] - max).exp_flushed();
                if e != T::ZERO {
                    row_sum += e;
                    sx += e * coordinate::<T>(x, width);
                }
            }
            sum += row_sum;
            sy += row_sum * gy;
        }
        points[2 * c] = sx / sum;
        points[2 * c + 1] = sy / sum;
    }
}

/// points (c, 2) -> heatmaps (c, h, w): exp(-((gx - x)^2 + (gy - y)^2) / size).
pub fn heatmap<T: Scalar>(points: &[T], channels: usize, height: usize, width: usize, size: T, out: &mut [T]) {
    for c in 0..channels {
        let (px, py) = (points[2 * c], points[2 * c + 1]);
        for y in 0..height {
            let dy = coordinate::<T>(y, height) - py;
            for x in 0..width {
                let dx = coordinate::<T>(x, width) - px;
                out[(c * height + y) * width + x] = (-(dx * dx + dy * dy) / size).exp_flushed();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_hot_pixel_gives_its_coordinate() {
        let (h, w) = (5, 9);
        let mut features = vec![0.0f64; h * w];
        features[3 * w + 7] = 0.01;
        let mut scratch = vec![0.0; h * w];
        let mut points = [0.0; 2];
        spatial_softmax(&features, 1, h, w, 1e-4, &mut scratch, &mut points);
        assert!((points[0] - 7.0 / 8.0).abs() < 1e-12 && (points[1] - 3.0 / 4.0).abs() < 1e-12, "{points:?}");
    }

    #[test]
    fn uniform_maps_give_the_centre() {
        let features = vec![0.3f32; 2 * 4 * 6];
        let mut scratch = vec![0.0; 24];
        let mut points = [0.0; 4];
        spatial_softmax(&features, 2, 4, 6, 1e-4, &mut scratch, &mut points);
        for p in points {
            assert!((p - 0.5).abs() < 1e-6);
        }
    }

    #[test]
    fn heatmap_peaks_at_the_point() {
        let mut out = vec![0.0f64; 25];
        heatmap(&[0.5, 0.25], 1, 5, 5, 0.1, &mut out);
        assert_eq!(out[5 + 2], 1.0);
        assert!((out[0] - (-(0.25f64 + 0.0625) / 0.1).exp()).abs() < 1e-16);
    }
}
