//! 2-D convolution and transposed convolution, stride 1, no padding, as
//! PyTorch's `Conv2d` and `ConvTranspose2d` with those settings.

use super::{matmul, view, view_mut};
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

/// Conv2d with PyTorch's weight layout (out, in, k, k), computed as
/// im2col followed by one matrix product.
#[derive(Debug, Clone)]
pub struct Conv2d<T> {
    pub weight: Vec<T>, // (out, in * k * k)
    pub bias: Vec<T>,   // (out)
    pub in_channels: usize,
    pub out_channels: usize,
    pub kernel: usize,
}

impl<T: Scalar> Convolution for Conv2d<T> {
    type Elem = T;

    fn new(weight: Vec<T>, bias: Vec<T>, in_channels: usize, out_channels: usize, kernel: usize) -> Self {
        Self { weight, bias, in_channels, out_channels, kernel }
    }

    fn out_channels(&self) -> usize {
        self.out_channels
    }

    fn output_size(&self, height: usize, width: usize) -> (usize, usize) {
        (height + 1 - self.kernel, width + 1 - self.kernel)
    }

    /// The im2col matrix: (in * k * k) rows by (output pixels) columns.
    fn scratch_len(&self, height: usize, width: usize) -> usize {
        let (ho, wo) = self.output_size(height, width);
        self.in_channels * self.kernel * self.kernel * ho * wo
    }

    fn forward(&self, input: &[T], height: usize, width: usize, scratch: &mut [T], output: &mut [T]) {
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
}

/// ConvTranspose2d with PyTorch's weight layout (in, out, k, k), computed as
/// one matrix product (weight^T x input) followed by col2im accumulation.
#[derive(Debug, Clone)]
pub struct ConvTranspose2d<T> {
    pub weight: Vec<T>, // (in, out * k * k)
    pub bias: Vec<T>,   // (out)
    pub in_channels: usize,
    pub out_channels: usize,
    pub kernel: usize,
}

impl<T: Scalar> Convolution for ConvTranspose2d<T> {
    type Elem = T;

    fn new(weight: Vec<T>, bias: Vec<T>, in_channels: usize, out_channels: usize, kernel: usize) -> Self {
        Self { weight, bias, in_channels, out_channels, kernel }
    }

    fn out_channels(&self) -> usize {
        self.out_channels
    }

    fn output_size(&self, height: usize, width: usize) -> (usize, usize) {
        (height + self.kernel - 1, width + self.kernel - 1)
    }

    /// The weight^T x input product: (out * k * k) rows by (input pixels) columns.
    fn scratch_len(&self, height: usize, width: usize) -> usize {
        self.out_channels * self.kernel * self.kernel * height * width
    }

    fn forward(&self, input: &[T], height: usize, width: usize, scratch: &mut [T], output: &mut [T]) {
        let k = self.kernel;
        let n = height * width;
        let rows = self.out_channels * k * k;
        // cols[(o, ky, kx), (y, x)] = sum_c weight[c, o, ky, kx] * input[c, y, x]
        matmul(
            view_mut(scratch, rows, n),
            view(&self.weight, self.in_channels, rows).transpose(),
            view(input, self.in_channels, n),
            false,
        );
        let (ho, wo) = self.output_size(height, width);
        for (o, b) in self.bias.iter().enumerate() {
            let plane = &mut output[o * ho * wo..(o + 1) * ho * wo];
            plane.fill(*b);
            for ky in 0..k {
                for kx in 0..k {
                    let col = &scratch[((o * k + ky) * k + kx) * n..][..n];
                    for y in 0..height {
                        let dst = &mut plane[(y + ky) * wo + kx..][..width];
                        for (d, s) in dst.iter_mut().zip(&col[y * width..(y + 1) * width]) {
                            *d += *s;
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conv2d_hand_computed() {
        // one 3x3 input, one 2x2 kernel [[1, 2], [3, 4]], bias 0.5
        let conv = Conv2d { weight: vec![1.0f64, 2.0, 3.0, 4.0], bias: vec![0.5], in_channels: 1, out_channels: 1, kernel: 2 };
        let input = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
        let mut scratch = vec![0.0; conv.scratch_len(3, 3)];
        let mut out = [0.0; 4];
        conv.forward(&input, 3, 3, &mut scratch, &mut out);
        // top-left: 1*1 + 2*2 + 4*3 + 5*4 = 37
        assert_eq!(out, [37.5, 47.5, 67.5, 77.5]);
    }

    #[test]
    fn conv_transpose2d_hand_computed() {
        // a 1x1 input of value 2 spreads the kernel: out = bias + 2 * kernel
        let convt = ConvTranspose2d { weight: vec![1.0f64, 2.0, 3.0, 4.0], bias: vec![-1.0], in_channels: 1, out_channels: 1, kernel: 2 };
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
