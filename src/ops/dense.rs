//! The MLP layer `y = relu?(x) W + b` and PyTorch's `LayerNorm` as one autodiff node each.
//!
//! * [`linear`]: `x [R, i]`, `W [i, o]`, `b [o]`; with `relu_input` the layer reads `max(x, 0)`
//!   (the ReLU between two layers of an MLP, fused into the second). Backward:
//!   `∂a = ∂y Wᵀ` (then `⊙ [x > 0]` with the ReLU, Burn's convention at 0), `∂W = aᵀ ∂y`,
//!   `∂b = Σ_r ∂y`, with `a` the layer's input after the ReLU. The three products are `sgemm`
//!   calls on strided views, so no operand is transposed in memory.
//! * [`layer_norm`]: `y = (x − μ) / √(σ² + ε) · γ + β` per row (biased variance). Backward, with
//!   `x̂ = (x − μ)/√(σ² + ε)` and `g = ∂y ⊙ γ`: `∂x = (g − mean g − x̂ · mean(g ⊙ x̂)) / √(σ² + ε)`,
//!   `∂γ = Σ_r ∂y ⊙ x̂`, `∂β = Σ_r ∂y`.
#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

use super::{host, use_host_ops};
use crate::backend::{autodiff_inner, autodiff_lift};
use burn::backend::autodiff::checkpoint::{base::Checkpointer, strategy::CheckpointStrategy};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::{
    Autodiff, Backend, Dispatch, ExtensionType, NdArray, backend_extension, tensor::FloatTensor,
};
use burn::tensor::Tensor;
use burn::tensor::activation::relu;
use ndarray::{ArcArray, IxDyn};
use rayon::prelude::*;
use std::borrow::Cow;

/// Elements per rayon task of the row-wise loops.
const ROW_TASK_ELEMENTS: usize = 1 << 14;

/// Gradients of [`linear`] with respect to its three inputs.
#[derive(ExtensionType, Clone, Debug)]
pub struct LinearGradsPrimitive<B: Backend> {
    pub input: FloatTensor<B>,
    pub weight: FloatTensor<B>,
    pub bias: FloatTensor<B>,
}

/// Gradients of [`layer_norm`] with respect to its three inputs.
#[derive(ExtensionType, Clone, Debug)]
pub struct LayerNormGradsPrimitive<B: Backend> {
    pub input: FloatTensor<B>,
    pub gamma: FloatTensor<B>,
    pub beta: FloatTensor<B>,
}

/// The dense layers of an MLP (see the module doc for the equations).
#[backend_extension(Autodiff, NdArray)]
pub trait DenseBackend: Backend {
    fn linear_forward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        relu_input: bool,
    ) -> FloatTensor<Self>;

    /// `grad` is `∂L/∂y`; without `need_input` the input's gradient is returned as zeros.
    fn linear_backward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        relu_input: bool,
        need_input: bool,
    ) -> LinearGradsPrimitive<Self>;

    fn layer_norm_forward(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        eps: f64,
    ) -> FloatTensor<Self>;

    fn layer_norm_backward(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        eps: f64,
    ) -> LayerNormGradsPrimitive<Self>;
}

/// `relu?(x) W + b` (see the module doc).
pub fn linear(x: Tensor<2>, weight: Tensor<2>, bias: Tensor<1>, relu_input: bool) -> Tensor<2> {
    if !use_host_ops(&x.device(), x.dtype()) {
        let a = if relu_input { relu(x) } else { x };
        return a.matmul(weight) + bias.unsqueeze_dim(0);
    }
    Tensor::from_dispatch(<Dispatch as DenseBackend>::linear_forward(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
        relu_input,
    ))
}

/// PyTorch's `LayerNorm` over the last axis of `x [R, d]` (see the module doc).
pub fn layer_norm(x: Tensor<2>, gamma: Tensor<1>, beta: Tensor<1>, eps: f64) -> Tensor<2> {
    if !use_host_ops(&x.device(), x.dtype()) {
        let mean = x.clone().mean_dim(1);
        let centred = x - mean;
        let var = centred.clone().square().mean_dim(1);
        return centred / (var + eps).sqrt() * gamma.unsqueeze_dim(0) + beta.unsqueeze_dim(0);
    }
    Tensor::from_dispatch(<Dispatch as DenseBackend>::layer_norm_forward(
        x.into_dispatch(),
        gamma.into_dispatch(),
        beta.into_dispatch(),
        eps,
    ))
}

fn tensor(values: Vec<f32>, shape: &[usize]) -> FloatTensor<NdArray> {
    ArcArray::from_shape_vec(IxDyn(shape), values)
        .expect("the shape matches the values")
        .into()
}

fn dims2(shape: &[usize], what: &str) -> (usize, usize) {
    assert_eq!(shape.len(), 2, "{what}: a matrix, got shape {shape:?}");
    (shape[0], shape[1])
}

/// `c ← a b + beta·c` for row-major-or-strided `a [m, k]`, `b [k, n]`, row-major `c [m, n]`;
/// strides are (row, column) in elements.
#[allow(clippy::too_many_arguments)]
fn gemm(
    (m, k, n): (usize, usize, usize),
    a: &[f32],
    (rsa, csa): (usize, usize),
    b: &[f32],
    (rsb, csb): (usize, usize),
    beta: f32,
    c: &mut [f32],
) {
    if m == 0 || n == 0 {
        return;
    }
    let reach = |rows: usize, cols: usize, rs: usize, cs: usize| {
        (rows.max(1) - 1) * rs + (cols.max(1) - 1) * cs + 1
    };
    if k == 0 {
        c.iter_mut().for_each(|v| *v *= beta);
        return;
    }
    assert!(a.len() >= reach(m, k, rsa, csa) && b.len() >= reach(k, n, rsb, csb));
    assert_eq!(c.len(), m * n);
    // SAFETY: the asserts above keep every strided access of a, b inside their slices, and c is
    // an exclusively borrowed m×n row-major buffer.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

/// Elements per rayon task for rows of width `d > 0`: whole rows, about [`ROW_TASK_ELEMENTS`].
fn row_task(d: usize) -> usize {
    (ROW_TASK_ELEMENTS / d.max(1)).max(1) * d
}

fn relu_values(x: &[f32]) -> Vec<f32> {
    x.iter().map(|&v| v.max(0.0)).collect()
}

/// Column sums of a row-major `[rows, cols]` buffer, in row order.
fn column_sums(v: &[f32], cols: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; cols];
    if cols == 0 {
        return out;
    }
    for row in v.chunks_exact(cols) {
        for (o, &x) in out.iter_mut().zip(row) {
            *o += x;
        }
    }
    out
}

/// Per row: `(mean, 1/√(var + eps))`, accumulated in f32 as Burn's `mean_dim`.
fn row_stats(row: &[f32], eps: f64) -> (f32, f32) {
    let d = row.len() as f32;
    let mean = row.iter().sum::<f32>() / d;
    let var = row.iter().map(|&v| (v - mean) * (v - mean)).sum::<f32>() / d;
    (mean, 1.0 / (var + eps as f32).sqrt())
}

impl DenseBackend for NdArray {
    fn linear_forward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        relu_input: bool,
    ) -> FloatTensor<Self> {
        let (xs, xv) = host(&x, "linear input");
        let (ws, wv) = host(&weight, "linear weight");
        let (_, bv) = host(&bias, "linear bias");
        let (rows, d_in) = dims2(&xs, "linear input");
        let (w_in, d_out) = dims2(&ws, "linear weight");
        assert_eq!(d_in, w_in, "linear: input width {d_in}, weight {ws:?}");
        assert_eq!(
            bv.len(),
            d_out,
            "linear: bias of {} for {d_out} outputs",
            bv.len()
        );
        let a: Cow<[f32]> = if relu_input {
            Cow::Owned(relu_values(&xv))
        } else {
            Cow::Borrowed(&xv)
        };
        let mut y: Vec<f32> = Vec::with_capacity(rows * d_out);
        for _ in 0..rows {
            y.extend_from_slice(&bv);
        }
        gemm(
            (rows, d_in, d_out),
            &a,
            (d_in, 1),
            &wv,
            (d_out, 1),
            1.0,
            &mut y,
        );
        tensor(y, &[rows, d_out])
    }

    fn linear_backward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        relu_input: bool,
        need_input: bool,
    ) -> LinearGradsPrimitive<Self> {
        let (xs, xv) = host(&x, "linear input");
        let (ws, wv) = host(&weight, "linear weight");
        let (_, gv) = host(&grad, "linear output gradient");
        let (rows, d_in) = dims2(&xs, "linear input");
        let (_, d_out) = dims2(&ws, "linear weight");
        assert_eq!(gv.len(), rows * d_out, "linear: output gradient shape");
        let mut dx = vec![0.0f32; rows * d_in];
        if need_input {
            // ∂a = ∂y Wᵀ: Wᵀ[o, i] = W[i·d_out + o], strides (1, d_out).
            gemm(
                (rows, d_out, d_in),
                &gv,
                (d_out, 1),
                &wv,
                (1, d_out),
                0.0,
                &mut dx,
            );
            if relu_input {
                for (g, &v) in dx.iter_mut().zip(xv.iter()) {
                    if v <= 0.0 {
                        *g = 0.0;
                    }
                }
            }
        }
        let a: Cow<[f32]> = if relu_input {
            Cow::Owned(relu_values(&xv))
        } else {
            Cow::Borrowed(&xv)
        };
        // ∂W = aᵀ ∂y: aᵀ[i, r] = a[r·d_in + i], strides (1, d_in).
        let mut dw = vec![0.0f32; d_in * d_out];
        gemm(
            (d_in, rows, d_out),
            &a,
            (1, d_in),
            &gv,
            (d_out, 1),
            0.0,
            &mut dw,
        );
        LinearGradsPrimitive {
            input: tensor(dx, &[rows, d_in]),
            weight: tensor(dw, &[d_in, d_out]),
            bias: tensor(column_sums(&gv, d_out), &[d_out]),
        }
    }

    fn layer_norm_forward(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        eps: f64,
    ) -> FloatTensor<Self> {
        let (xs, xv) = host(&x, "layer norm input");
        let mut xv = xv.into_owned();
        let (_, gv) = host(&gamma, "layer norm gamma");
        let (_, bv) = host(&beta, "layer norm beta");
        let (rows, d) = dims2(&xs, "layer norm input");
        assert!(
            gv.len() == d && bv.len() == d,
            "layer norm: γ, β of width {d}"
        );
        if d > 0 {
            let task = row_task(d);
            xv.par_chunks_mut(task).for_each(|chunk| {
                for row in chunk.chunks_exact_mut(d) {
                    let (mean, inv) = row_stats(row, eps);
                    for ((v, &g), &b) in row.iter_mut().zip(gv.iter()).zip(bv.iter()) {
                        *v = (*v - mean) * inv * g + b;
                    }
                }
            });
        }
        tensor(xv, &[rows, d])
    }

    fn layer_norm_backward(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        eps: f64,
    ) -> LayerNormGradsPrimitive<Self> {
        let (xs, xv) = host(&x, "layer norm input");
        let (_, gamma_v) = host(&gamma, "layer norm gamma");
        let (_, dy) = host(&grad, "layer norm output gradient");
        let (rows, d) = dims2(&xs, "layer norm input");
        assert_eq!(dy.len(), rows * d, "layer norm: output gradient shape");
        let mut dx = vec![0.0f32; rows * d];
        let (mut d_gamma, mut d_beta) = (vec![0.0f32; d], vec![0.0f32; d]);
        if d > 0 {
            let task = row_task(d);
            // Per task: its rows' ∂x and its partial ∂γ, ∂β; the partials are summed in task
            // order below, so the result does not depend on the thread count.
            let partials: Vec<(Vec<f32>, Vec<f32>)> = dx
                .par_chunks_mut(task)
                .zip(xv.par_chunks(task).zip(dy.par_chunks(task)))
                .map(|(dx_c, (x_c, dy_c))| {
                    let (mut pg, mut pb) = (vec![0.0f32; d], vec![0.0f32; d]);
                    let mut xhat = vec![0.0f32; d];
                    for ((dx_r, x_r), dy_r) in dx_c
                        .chunks_exact_mut(d)
                        .zip(x_c.chunks_exact(d))
                        .zip(dy_c.chunks_exact(d))
                    {
                        let (mean, inv) = row_stats(x_r, eps);
                        let (mut mean_g, mut mean_gx) = (0.0f32, 0.0f32);
                        for j in 0..d {
                            xhat[j] = (x_r[j] - mean) * inv;
                            let g = dy_r[j] * gamma_v[j];
                            mean_g += g;
                            mean_gx += g * xhat[j];
                            pg[j] += dy_r[j] * xhat[j];
                            pb[j] += dy_r[j];
                        }
                        mean_g /= d as f32;
                        mean_gx /= d as f32;
                        for j in 0..d {
                            let g = dy_r[j] * gamma_v[j];
                            dx_r[j] = inv * (g - mean_g - xhat[j] * mean_gx);
                        }
                    }
                    (pg, pb)
                })
                .collect();
            for (pg, pb) in partials {
                for j in 0..d {
                    d_gamma[j] += pg[j];
                    d_beta[j] += pb[j];
                }
            }
        }
        LayerNormGradsPrimitive {
            input: tensor(dx, &[rows, d]),
            gamma: tensor(d_gamma, &[d]),
            beta: tensor(d_beta, &[d]),
        }
    }
}

#[derive(Debug)]
struct LinearBackward;

impl<B: DenseBackend> Backward<B, 3> for LinearBackward {
    /// Input, weight, `relu_input`.
    type State = (FloatTensor<B>, FloatTensor<B>, bool);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<B>(&ops.node);
        let (x, weight, relu_input) = ops.state;
        let need_input = ops.parents[0].is_some();
        let g = B::linear_backward(x, weight, grad, relu_input, need_input);
        for (parent, grad) in ops.parents.into_iter().zip([g.input, g.weight, g.bias]) {
            if let Some(node) = parent {
                grads.register::<B>(node.id, grad);
            }
        }
    }
}

#[derive(Debug)]
struct LayerNormBackward;

impl<B: DenseBackend> Backward<B, 3> for LayerNormBackward {
    /// Input, γ, ε.
    type State = (FloatTensor<B>, FloatTensor<B>, f64);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<B>(&ops.node);
        let (x, gamma, eps) = ops.state;
        let g = B::layer_norm_backward(x, gamma, grad, eps);
        for (parent, grad) in ops.parents.into_iter().zip([g.input, g.gamma, g.beta]) {
            if let Some(node) = parent {
                grads.register::<B>(node.id, grad);
            }
        }
    }
}

/// Runs an op on the inner backend and records its backward node with three parents (the
/// inputs, in order); `state` is what the node keeps, built only when the op is tracked.
pub(super) fn record3<B, C, BO>(
    backward: BO,
    inputs: [FloatTensor<Autodiff<B, C>>; 3],
    forward: impl FnOnce(&[FloatTensor<B>; 3]) -> FloatTensor<B>,
    state: impl FnOnce([FloatTensor<B>; 3]) -> BO::State,
) -> FloatTensor<Autodiff<B, C>>
where
    B: Backend,
    C: CheckpointStrategy,
    BO: Backward<B, 3>,
{
    let [a, b, c] = inputs.map(|t| t.into_parts());
    let primitives = [a.0, b.0, c.0];
    let out = forward(&primitives);
    match backward
        .prepare::<C>([a.1, b.1, c.1])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(state(primitives), out),
        OpsKind::UnTracked(prep) => prep.finish(out),
    }
}

impl<B: DenseBackend, C: CheckpointStrategy> DenseBackend for Autodiff<B, C> {
    fn linear_forward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        relu_input: bool,
    ) -> FloatTensor<Self> {
        record3::<B, C, _>(
            LinearBackward,
            [x, weight, bias],
            |[x, w, b]| B::linear_forward(x.clone(), w.clone(), b.clone(), relu_input),
            |[x, w, _]| (x, w, relu_input),
        )
    }

    /// Not differentiated again (no second-order gradients): runs on the inner backend.
    fn linear_backward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        relu_input: bool,
        need_input: bool,
    ) -> LinearGradsPrimitive<Self> {
        let g = B::linear_backward(
            autodiff_inner::<B, C>(x),
            autodiff_inner::<B, C>(weight),
            autodiff_inner::<B, C>(grad),
            relu_input,
            need_input,
        );
        LinearGradsPrimitive {
            input: autodiff_lift::<B, C>(g.input),
            weight: autodiff_lift::<B, C>(g.weight),
            bias: autodiff_lift::<B, C>(g.bias),
        }
    }

    fn layer_norm_forward(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        eps: f64,
    ) -> FloatTensor<Self> {
        record3::<B, C, _>(
            LayerNormBackward,
            [x, gamma, beta],
            |[x, g, b]| B::layer_norm_forward(x.clone(), g.clone(), b.clone(), eps),
            |[x, g, _]| (x, g, eps),
        )
    }

    /// Not differentiated again (no second-order gradients): runs on the inner backend.
    fn layer_norm_backward(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        eps: f64,
    ) -> LayerNormGradsPrimitive<Self> {
        let g = B::layer_norm_backward(
            autodiff_inner::<B, C>(x),
            autodiff_inner::<B, C>(gamma),
            autodiff_inner::<B, C>(grad),
            eps,
        );
        LayerNormGradsPrimitive {
            input: autodiff_lift::<B, C>(g.input),
            gamma: autodiff_lift::<B, C>(g.gamma),
            beta: autodiff_lift::<B, C>(g.beta),
        }
    }
}
