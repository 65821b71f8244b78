//! Convolution as one matrix product (im2col), the trunk's fast path on the CPU backend: Burn
//! ndarray's direct `conv2d` and its `conv_transpose2d` backward are two to three orders of
//! magnitude slower than its matmul at LPIPS sizes (measured: a 64→192 5×5 layer on 31×31, batch
//! 2, 2.1 s forward and 134 s forward+backward, against 0.1 s for the same-sized matmul).
//!
//! A stride-`s` convolution is first turned into a stride-1 one by space-to-depth: with
//! `k' = ⌈k/s⌉`, `y[i] = Σ_{ky<k} W[ky] x[s·i + ky] = Σ_{by<k'} Σ_{ry<s} W[by·s + ry] X_ry[i + by]`,
//! where `X_ry[j] = x[s·j + ry]` are the `s²` phase planes stacked as channels and `W` is
//! zero-extended to `k'·s` taps. The stride-1 correlation then is
//! `Y = W_mat · P`, `P[(by·k' + bx)·C' + c', (i, j)] = X[c', i + by, j + bx]`, so autodiff sees only
//! slices, reshapes and one matmul (its backward is a matmul too).

use burn::tensor::{Device, Tensor, TensorData};
use ndarray::ArrayD;

/// The matrix `W_mat [O, k'²·C·s²]` of a conv weight `[O, C, k, k]` for stride `s`, and `k'`.
pub fn conv_matrix(weight: &ArrayD<f32>, stride: usize) -> (Vec<f32>, [usize; 2], usize) {
    let (o, c, k) = (weight.shape()[0], weight.shape()[1], weight.shape()[2]);
    let s = stride;
    let kb = k.div_ceil(s);
    let cs = c * s * s;
    let cols = kb * kb * cs;
    let mut m = vec![0.0f32; o * cols];
    for oi in 0..o {
        for by in 0..kb {
            for bx in 0..kb {
                for ci in 0..c {
                    for ry in 0..s {
                        for rx in 0..s {
                            let (ky, kx) = (by * s + ry, bx * s + rx);
                            if ky < k && kx < k {
                                let col = (by * kb + bx) * cs + (ci * s + ry) * s + rx;
                                m[oi * cols + col] = weight[[oi, ci, ky, kx]];
                            }
                        }
                    }
                }
            }
        }
    }
    (m, [o, cols], kb)
}

/// A convolution prepared for [`conv2d`].
#[derive(Debug, Clone, Copy)]
pub struct ConvShape {
    pub kernel: usize,
    pub stride: usize,
    pub padding: usize,
}

impl ConvShape {
    /// Output side for input side `n` (floor mode), `None` when empty.
    pub fn output(&self, n: usize) -> Option<usize> {
        (n + 2 * self.padding)
            .checked_sub(self.kernel)
            .map(|v| v / self.stride + 1)
    }
}

/// Zero rows/columns appended along `dim` (`before`, `after`), or a crop when `after < 0`.
fn pad_dim(x: Tensor<4>, dim: usize, before: usize, after: isize, device: &Device) -> Tensor<4> {
    let mut dims = x.dims();
    let mut parts = Vec::with_capacity(3);
    if before > 0 {
        dims[dim] = before;
        parts.push(Tensor::zeros(dims, device));
    }
    let n = x.dims()[dim];
    let x = if after < 0 {
        let keep = (n as isize + after) as usize;
        x.narrow(dim, 0, keep)
    } else {
        x
    };
    parts.push(x);
    if after > 0 {
        dims[dim] = after as usize;
        parts.push(Tensor::zeros(dims, device));
    }
    if parts.len() == 1 {
        parts.pop().expect("one part")
    } else {
        Tensor::cat(parts, dim)
    }
}

/// `relu`-free convolution `x [N, C, H, W] → [N, O, Ho, Wo]` with the matrix of [`conv_matrix`].
/// The caller guarantees `Ho, Wo ≥ 1`.
pub fn conv2d(x: Tensor<4>, matrix: Tensor<2>, bias: Tensor<1>, shape: ConvShape) -> Tensor<4> {
    let device = x.device();
    let [n, c, h, w] = x.dims();
    let s = shape.stride;
    let kb = shape.kernel.div_ceil(s);
    let (ho, wo) = (shape.output(h).unwrap_or(1), shape.output(w).unwrap_or(1));
    // Padded extent whose phase planes hold exactly ho + kb − 1 rows.
    let (hb, wb) = ((ho + kb - 1) * s, (wo + kb - 1) * s);
    let p = shape.padding;
    let x = pad_dim(x, 2, p, hb as isize - (h + p) as isize, &device);
    let x = pad_dim(x, 3, p, wb as isize - (w + p) as isize, &device);
    let (x, cs) = if s == 1 {
        (x, c)
    } else {
        let x = x
            .reshape([n, c, hb / s, s, wb / s, s])
            .permute([0, 1, 3, 5, 2, 4])
            .reshape([n, c * s * s, hb / s, wb / s]);
        (x, c * s * s)
    };
    let mut patches = Vec::with_capacity(kb * kb);
    for by in 0..kb {
        for bx in 0..kb {
            patches.push(x.clone().slice([0..n, 0..cs, by..by + ho, bx..bx + wo]));
        }
    }
    let cols = kb * kb * cs;
    let patches = Tensor::cat(patches, 1).reshape([n, cols, ho * wo]);
    let [o, _] = matrix.dims();
    let y = matrix.unsqueeze::<3>().matmul(patches);
    y.reshape([n, o, ho, wo]) + bias.reshape([1, o, 1, 1])
}

/// Host-side matrix to a tensor.
pub fn matrix_tensor(data: Vec<f32>, shape: [usize; 2], device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(data, shape), device)
}
