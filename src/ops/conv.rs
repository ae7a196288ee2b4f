//! 2-D convolution and transposed convolution, stride 1, no padding, as
//! PyTorch's `Conv2d` and `ConvTranspose2d` with those settings.

use super::{matmul, view, view_mut};
use faer::mat::{MatMut, MatRef};

/// Output columns per block of the shifted products: the block's accumulator
/// stays in cache across the k * k taps. Of 128..4096 (and unblocked), 256 was
/// fastest for the 64x64 models on one thread (control step 0.74 -> 0.66 ms).
const SHIFTED_BLOCK: usize = 256;
use crate::scalar::Scalar;

/// What a stack of convolutions needs of each layer, plain or transposed.
pub trait Convolution {
    type Elem: Scalar;
    fn new(weight: Vec<Self::Elem>, bias: Vec<Self::Elem>, in_channels: usize, out_channels: usize, kernel: usize) -> Self;
    fn out_channels(&self) -> usize;
    fn output_size(&self, height: usize, width: usize) -> (usize, usize);
    /// Length of the scratch buffer `forward` needs for an input of this size.
    fn scratch_len(&self, height: usize, width: usize) -> usize;
    /// input (in, h, w) -> output (out, output_size(h, w)).
    fn forward(&self, input: &[Self::Elem], height: usize, width: usize, scratch: &mut [Self::Elem], output: &mut [Self::Elem]);
}

/// Conv2d with PyTorch's weight layout (out, in, k, k).
///
/// With few input channels it is im2col followed by one matrix product; with
/// more (>= `SHIFTED_MIN_CHANNELS`) it is k * k products of the weights of one
/// kernel tap with the input shifted by that tap, accumulated, which skips
/// writing and reading the k * k larger im2col matrix. On the encoder's layers
/// (one thread) the shifted form took 0.37 ms against 0.54 ms for 16->32 and
/// 0.17 ms against 0.43 ms for 32->5 (before blocking, see `SHIFTED_BLOCK`);
/// for 3->16 im2col was faster (0.06 ms against 0.10 ms).
#[derive(Debug, Clone)]
pub struct Conv2d<T> {
    weight: Vec<T>, // (out, in * k * k), PyTorch's layout
    taps: Vec<T>,   // (k * k, out, in): the weights of each kernel tap as one matrix
    bias: Vec<T>,   // (out)
    in_channels: usize,
    out_channels: usize,
    kernel: usize,
}

const SHIFTED_MIN_CHANNELS: usize = 8;

impl<T: Scalar> Convolution for Conv2d<T> {
    type Elem = T;

    fn new(weight: Vec<T>, bias: Vec<T>, in_channels: usize, out_channels: usize, kernel: usize) -> Self {
        let taps_per_kernel = kernel * kernel;
        let mut taps = vec![T::ZERO; weight.len()];
        for o in 0..out_channels {
            for c in 0..in_channels {
                for t in 0..taps_per_kernel {
                    taps[(t * out_channels + o) * in_channels + c] = weight[(o * in_channels + c) * taps_per_kernel + t];
                }
            }
        }
        Self { weight, taps, bias, in_channels, out_channels, kernel }
    }

    fn out_channels(&self) -> usize {
        self.out_channels
    }

    fn output_size(&self, height: usize, width: usize) -> (usize, usize) {
        (height + 1 - self.kernel, width + 1 - self.kernel)
    }

    /// The im2col matrix, (in * k * k) x (output pixels); or the shifted products, out x (rows * input width).
    fn scratch_len(&self, height: usize, width: usize) -> usize {
        let (ho, wo) = self.output_size(height, width);
        if self.shifted() {
            self.out_channels * ho * width
        } else {
            self.in_channels * self.kernel * self.kernel * ho * wo
        }
    }

    fn forward(&self, input: &[T], height: usize, width: usize, scratch: &mut [T], output: &mut [T]) {
        if self.shifted() {
            self.forward_shifted(input, height, width, scratch, output);
        } else {
            self.forward_im2col(input, height, width, scratch, output);
        }
    }
}

impl<T: Scalar> Conv2d<T> {
    fn shifted(&self) -> bool {
        self.in_channels >= SHIFTED_MIN_CHANNELS
    }

    fn forward_im2col(&self, input: &[T], height: usize, width: usize, scratch: &mut [T], output: &mut [T]) {
        let k = self.kernel;
        let (ho, wo) = self.output_size(height, width);
        let n = ho * wo;
        let rows = self.in_channels * k * k;
        // im2col: row (c, ky, kx), column (y, x) holds input[c, y + ky, x + kx]
        for c in 0..self.in_channels {
            let plane = &input[c * height * width..(c + 1) * height * width];
            for ky in 0..k {
                for kx in 0..k {
                    let row = &mut scratch[((c * k + ky) * k + kx) * n..][..n];
                    for y in 0..ho {
                        row[y * wo..(y + 1) * wo].copy_from_slice(&plane[(y + ky) * width + kx..][..wo]);
                    }
                }
            }
        }
        for (o, b) in self.bias.iter().enumerate() {
            output[o * n..(o + 1) * n].fill(*b);
        }
        matmul(
            view_mut(output, self.out_channels, n),
            view(&self.weight, self.out_channels, rows),
            view(scratch, rows, n),
            true,
        );
    }

    /// Output pixel (y, x) is column y * width + x of `out x l` products, l = (ho - 1) * width + wo:
    /// for tap (ky, kx) the input, read from offset ky * width + kx, is an (in x l) matrix with row
    /// stride height * width. Columns with x >= wo straddle two rows and are dropped.
    fn forward_shifted(&self, input: &[T], height: usize, width: usize, scratch: &mut [T], output: &mut [T]) {
        let k = self.kernel;
        let (ho, wo) = self.output_size(height, width);
        let (cin, cout) = (self.in_channels, self.out_channels);
        let l = (ho - 1) * width + wo;
        let mut start = 0;
        while start < l {
            // a block of output columns stays in cache across the k * k accumulations
            let cols = SHIFTED_BLOCK.min(l - start);
            for t in 0..k * k {
                let (ky, kx) = (t / k, t % k);
                let rhs = MatRef::from_row_major_slice_with_stride(&input[start + ky * width + kx..], cin, cols, height * width);
                // faer 0.24.4's from_row_major_slice_with_stride_mut builds a column-major view; transpose instead
                let dst = MatMut::from_column_major_slice_with_stride_mut(&mut scratch[start..], cols, cout, l).transpose_mut();
                matmul(dst, view(&self.taps[t * cout * cin..], cout, cin), rhs, t > 0);
            }
            start += cols;
        }
        for o in 0..cout {
            for y in 0..ho {
                let src = &scratch[o * l + y * width..][..wo];
                let dst = &mut output[(o * ho + y) * wo..][..wo];
                for (d, s) in dst.iter_mut().zip(src) {
                    *d = *s + self.bias[o];
                }
            }
        }
    }
}

/// ConvTranspose2d with PyTorch's weight layout (in, out, k, k): the Conv2d of
/// the input padded by k - 1 zeros with the kernel flipped and its channel
/// axes swapped, which lets it use the shifted products too. (The direct form,
/// weight^T x input then a col2im scatter, wrote a k * k larger matrix.)
#[derive(Debug, Clone)]
pub struct ConvTranspose2d<T> {
    conv: Conv2d<T>,
}

impl<T: Scalar> ConvTranspose2d<T> {
    fn padded_len(&self, height: usize, width: usize) -> usize {
        let p = 2 * (self.conv.kernel - 1);
        self.conv.in_channels * (height + p) * (width + p)
    }
}

impl<T: Scalar> Convolution for ConvTranspose2d<T> {
    type Elem = T;

    fn new(weight: Vec<T>, bias: Vec<T>, in_channels: usize, out_channels: usize, kernel: usize) -> Self {
        let kk = kernel * kernel;
        let mut flipped = vec![T::ZERO; weight.len()];
        for c in 0..in_channels {
            for o in 0..out_channels {
                for t in 0..kk {
                    flipped[(o * in_channels + c) * kk + (kk - 1 - t)] = weight[(c * out_channels + o) * kk + t];
                }
            }
        }
        Self { conv: Conv2d::new(flipped, bias, in_channels, out_channels, kernel) }
    }

    fn out_channels(&self) -> usize {
        self.conv.out_channels
    }

    fn output_size(&self, height: usize, width: usize) -> (usize, usize) {
        (height + self.conv.kernel - 1, width + self.conv.kernel - 1)
    }

    /// The padded input, then the inner convolution's scratch.
    fn scratch_len(&self, height: usize, width: usize) -> usize {
        let p = 2 * (self.conv.kernel - 1);
        self.padded_len(height, width) + self.conv.scratch_len(height + p, width + p)
    }

    fn forward(&self, input: &[T], height: usize, width: usize, scratch: &mut [T], output: &mut [T]) {
        let pad = self.conv.kernel - 1;
        let (hp, wp) = (height + 2 * pad, width + 2 * pad);
        let (padded, rest) = scratch.split_at_mut(self.padded_len(height, width));
        padded.fill(T::ZERO);
        for c in 0..self.conv.in_channels {
            for y in 0..height {
                let src = &input[(c * height + y) * width..][..width];
                padded[(c * hp + y + pad) * wp + pad..][..width].copy_from_slice(src);
            }
        }
        self.conv.forward(padded, hp, wp, rest, output);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conv2d_hand_computed() {
        // one 3x3 input, one 2x2 kernel [[1, 2], [3, 4]], bias 0.5
        let conv = Conv2d::new(vec![1.0f64, 2.0, 3.0, 4.0], vec![0.5], 1, 1, 2);
        let input = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
        let mut scratch = vec![0.0; conv.scratch_len(3, 3)];
        let mut out = [0.0; 4];
        conv.forward(&input, 3, 3, &mut scratch, &mut out);
        // top-left: 1*1 + 2*2 + 4*3 + 5*4 = 37
        assert_eq!(out, [37.5, 47.5, 67.5, 77.5]);
    }

    #[test]
    fn shifted_and_im2col_forms_agree() {
        // 9 input channels selects the shifted form; the same weights on im2col must agree
        let (cin, cout, h, w) = (9, 4, 7, 6);
        let weight: Vec<f64> = (0..cout * cin * 9).map(|i| ((i * 37) % 17) as f64 - 8.0).collect();
        let input: Vec<f64> = (0..cin * h * w).map(|i| ((i * 13) % 11) as f64 - 5.0).collect();
        let conv = Conv2d::new(weight, vec![0.5; cout], cin, cout, 3);
        assert!(conv.shifted());
        let mut scratch = vec![0.0; conv.scratch_len(h, w).max(cin * 9 * 5 * 4)];
        let (mut a, mut b) = (vec![0.0; cout * 5 * 4], vec![0.0; cout * 5 * 4]);
        conv.forward_shifted(&input, h, w, &mut scratch, &mut a);
        conv.forward_im2col(&input, h, w, &mut scratch, &mut b);
        assert_eq!(a, b); // small integers: both sums are exact
    }

    #[test]
    fn conv_transpose2d_hand_computed() {
        // a 1x1 input of value 2 spreads the kernel: out = bias + 2 * kernel
        let convt = ConvTranspose2d::new(vec![1.0f64, 2.0, 3.0, 4.0], vec![-1.0], 1, 1, 2);
        let mut scratch = vec![0.0; convt.scratch_len(1, 1)];
        let mut out = [0.0; 4];
        convt.forward(&[2.0], 1, 1, &mut scratch, &mut out);
        assert_eq!(out, [1.0, 3.0, 5.0, 7.0]);
        // 1x2 input [1, 10] with kernel [[1, 2], [3, 4]]: overlapping columns add up
        let mut scratch = vec![0.0; convt.scratch_len(1, 2)];
        let mut out = [0.0; 6];
        convt.forward(&[1.0, 10.0], 1, 2, &mut scratch, &mut out);
        assert_eq!(out, [0.0, 11.0, 19.0, 2.0, 33.0, 39.0]);
    }
}
