//! Message passing's two memory-bound ops as a Burn backend extension: the row gather of node
//! latents at edge endpoints and the row scatter-add of edge messages into their receivers.
//!
//! * [`gather_rows`]: `out[e] = src[rows[e]]` (`[E, w]` from `[N, w]`).
//! * [`scatter_add_rows`]: `out[i] = Σ_{e : rows[e] = i} values[e]` (`[N, w]` from `[E, w]`),
//!   summed in edge order from zero, as Burn's `select_assign(zeros, 0, rows, values, Add)`.
//!
//! Each is the other's adjoint, so the `Autodiff` backward of one is the other. The host ops
//! are plain row copies and adds over contiguous slices (rayon over output rows when the op is
//! large), bit-identical to Burn's `select` / `select_assign` (see [`super`] for when each
//! path runs).
#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

use super::{host, use_host_ops};
use burn::backend::autodiff::checkpoint::{base::Checkpointer, strategy::CheckpointStrategy};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::ndarray::NdArrayTensor;
use burn::backend::{
    Autodiff, Backend, Dispatch, NdArray, TensorMetadata, backend_extension,
    tensor::{FloatTensor, IntTensor},
};
use burn::tensor::{IndexingUpdateOp, Int, Tensor};
use ndarray::{ArcArray, IxDyn};
use rayon::prelude::*;

/// Output elements (`rows × width`) from which the host ops split their work over rayon.
const PARALLEL_MIN_ELEMENTS: usize = 1 << 15;

/// The ops a message-passing network gathers and scatters with.
#[backend_extension(Autodiff, NdArray)]
pub trait RowOpsBackend: Backend {
    /// `out[e] = src[rows[e]]`; `src [N, w]`, `rows [E]` (every entry `< N`), `out [E, w]`.
    fn gather_rows(src: FloatTensor<Self>, rows: IntTensor<Self>) -> FloatTensor<Self>;

    /// `out[i] = Σ_{e : rows[e] = i} values[e]`; `values [E, w]`, `rows [E]` (every entry
    /// `< n`), `out [n, w]`.
    fn scatter_add_rows(
        values: FloatTensor<Self>,
        rows: IntTensor<Self>,
        n: usize,
    ) -> FloatTensor<Self>;
}

/// `src[rows]` along axis 0 (see the module doc).
pub fn gather_rows(src: Tensor<2>, rows: Tensor<1, Int>) -> Tensor<2> {
    if !use_host_ops(&src.device(), src.dtype()) {
        return src.select(0, rows);
    }
    Tensor::from_dispatch(<Dispatch as RowOpsBackend>::gather_rows(
        src.into_dispatch(),
        rows.into_dispatch(),
    ))
}

/// The rows of `values` summed into `n` rows by `rows` (see the module doc).
pub fn scatter_add_rows(values: Tensor<2>, rows: Tensor<1, Int>, n: usize) -> Tensor<2> {
    let device = values.device();
    if !use_host_ops(&device, values.dtype()) {
        let width = values.dims()[1];
        return Tensor::zeros([n, width], &device).select_assign(
            0,
            rows,
            values,
            IndexingUpdateOp::Add,
        );
    }
    Tensor::from_dispatch(<Dispatch as RowOpsBackend>::scatter_add_rows(
        values.into_dispatch(),
        rows.into_dispatch(),
        n,
    ))
}

/// The indices of an ndarray int tensor, each checked against `bound`.
pub(super) fn host_indices(rows: &NdArrayTensor, bound: usize, op: &str) -> Vec<usize> {
    macro_rules! read {
        ($($variant:ident),*) => {
            match rows {
                $(NdArrayTensor::$variant(s) => {
                    s.view().iter().map(|&i| i as i64).collect::<Vec<i64>>()
                })*
                other => panic!("{op}: indices must be an integer tensor, got {:?}", other.dtype()),
            }
        };
    }
    let raw = read!(I64, I32, I16, I8, U64, U32, U16, U8);
    raw.into_iter()
        .map(|i| {
            assert!(
                i >= 0 && (i as usize) < bound,
                "{op}: row index {i} outside 0..{bound}"
            );
            i as usize
        })
        .collect()
}

fn gather_host<E: Copy + Send + Sync>(src: &[E], width: usize, rows: &[usize]) -> Vec<E> {
    let mut out = Vec::with_capacity(rows.len() * width);
    if width == 0 {
        return out;
    }
    if rows.len() * width < PARALLEL_MIN_ELEMENTS {
        for &r in rows {
            out.extend_from_slice(&src[r * width..(r + 1) * width]);
        }
        return out;
    }
    // Every element is written below before it is read.
    let rows_per_task = (PARALLEL_MIN_ELEMENTS / 4 / width).max(1);
    out.resize(rows.len() * width, src[0]);
    out.par_chunks_mut(rows_per_task * width)
        .zip(rows.par_chunks(rows_per_task))
        .for_each(|(chunk, idx)| {
            for (dst, &r) in chunk.chunks_exact_mut(width).zip(idx) {
                dst.copy_from_slice(&src[r * width..(r + 1) * width]);
            }
        });
    out
}

fn scatter_host<E>(values: &[E], width: usize, rows: &[usize], n: usize) -> Vec<E>
where
    E: Copy + Send + Sync + Default + std::ops::AddAssign,
{
    let mut out = vec![E::default(); n * width];
    if width == 0 {
        return out;
    }
    let add_range = |chunk: &mut [E], first_row: usize| {
        let last_row = first_row + chunk.len() / width;
        for (e, &r) in rows.iter().enumerate() {
            if r >= first_row && r < last_row {
                let dst = &mut chunk[(r - first_row) * width..(r - first_row + 1) * width];
                for (d, &v) in dst.iter_mut().zip(&values[e * width..(e + 1) * width]) {
                    *d += v;
                }
            }
        }
    };
    let threads = rayon::current_num_threads();
    if rows.len() * width < PARALLEL_MIN_ELEMENTS || threads < 2 || n < 2 {
        add_range(&mut out, 0);
        return out;
    }
    // Each task owns a band of output rows and adds the edges that land in it, in edge order,
    // so the sums are those of the serial loop.
    let band = n.div_ceil(threads);
    out.par_chunks_mut(band * width)
        .enumerate()
        .for_each(|(k, chunk)| add_range(chunk, k * band));
    out
}

fn shared<E>(values: Vec<E>, shape: [usize; 2]) -> ArcArray<E, IxDyn> {
    ArcArray::from_shape_vec(IxDyn(&shape), values).expect("the shape matches the values")
}

impl RowOpsBackend for NdArray {
    fn gather_rows(src: FloatTensor<Self>, rows: IntTensor<Self>) -> FloatTensor<Self> {
        let shape = src.shape().to_vec();
        assert_eq!(
            shape.len(),
            2,
            "gather_rows: src must be [N, w], got {shape:?}"
        );
        let (n, width) = (shape[0], shape[1]);
        let idx = host_indices(&rows, n, "gather_rows");
        let (_, data) = host(&src, "gather_rows");
        shared(gather_host(&data, width, &idx), [idx.len(), width]).into()
    }

    fn scatter_add_rows(
        values: FloatTensor<Self>,
        rows: IntTensor<Self>,
        n: usize,
    ) -> FloatTensor<Self> {
        let shape = values.shape().to_vec();
        assert_eq!(
            shape.len(),
            2,
            "scatter_add_rows: values must be [E, w], got {shape:?}"
        );
        let (e, width) = (shape[0], shape[1]);
        let idx = host_indices(&rows, n, "scatter_add_rows");
        assert_eq!(
            idx.len(),
            e,
            "scatter_add_rows: {} indices for {e} rows",
            idx.len()
        );
        let (_, data) = host(&values, "scatter_add_rows");
        shared(scatter_host(&data, width, &idx, n), [n, width]).into()
    }
}

#[derive(Debug)]
struct GatherBackward;

impl<B: RowOpsBackend> Backward<B, 1> for GatherBackward {
    /// The gathered rows and the source's row count.
    type State = (IntTensor<B>, usize);

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<B>(&ops.node);
        let (rows, n) = ops.state;
        if let Some(parent) = ops.parents.into_iter().next().flatten() {
            grads.register::<B>(parent.id, B::scatter_add_rows(grad, rows, n));
        }
    }
}

#[derive(Debug)]
struct ScatterBackward;

impl<B: RowOpsBackend> Backward<B, 1> for ScatterBackward {
    type State = IntTensor<B>;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<B>(&ops.node);
        if let Some(parent) = ops.parents.into_iter().next().flatten() {
            grads.register::<B>(parent.id, B::gather_rows(grad, ops.state));
        }
    }
}

impl<B: RowOpsBackend, C: CheckpointStrategy> RowOpsBackend for Autodiff<B, C> {
    fn gather_rows(src: FloatTensor<Self>, rows: IntTensor<Self>) -> FloatTensor<Self> {
        let n = src.shape()[0];
        let (src, node) = src.into_parts();
        let out = B::gather_rows(src, rows.clone());
        match GatherBackward
            .prepare::<C>([node])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish((rows, n), out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }

    fn scatter_add_rows(
        values: FloatTensor<Self>,
        rows: IntTensor<Self>,
        n: usize,
    ) -> FloatTensor<Self> {
        let (values, node) = values.into_parts();
        let out = B::scatter_add_rows(values, rows.clone(), n);
        match ScatterBackward
            .prepare::<C>([node])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(rows, out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }
}
