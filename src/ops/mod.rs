//! Hot tensor ops of pica's networks (the cloth GNN, the avatar's MLPs) as Burn backend
//! extensions, each with a host implementation on the ndarray backend and an `Autodiff` backward
//! node:
//!
//! * [`rows`]: the gather of node rows at edge endpoints and the scatter-add of edge messages
//!   into their receivers (each the other's adjoint).
//! * [`dense`]: the MLP layer `y = relu?(x) W + b` and PyTorch's `LayerNorm`, forward and
//!   backward each one node of the autodiff graph with its matrix products by `sgemm` on strided
//!   operands.
//! * [`gaussians`]: a mesh layer's Gaussians (means, quaternions, scales, face frames) from its
//!   posed vertices, the GaMeS chain as one pass over the faces forward and backward, and the
//!   Gaussians' view directions in their faces' frames (the colour MLP's input).
//!
//! Why: on Burn's ndarray backend an MLP layer is ~6 graph nodes (matmul, broadcast bias add,
//! ReLU by mask-fill) whose backward copies transposed operands element by element through
//! dynamic-rank iterators, and a LayerNorm is ~10; `select` walks an iterator per element and
//! `select_assign` takes one row view per edge. `benches/cloth_gnn_train.rs` measures the ops
//! against Burn's own in one run.
//!
//! On other backends (wgpu) the public functions here call Burn's ops, already kernels there;
//! so does every backend under [`OpsPath::Burn`] (per thread: tests and benchmarks compare both
//! paths in one process). Inputs must be `f32` for the host path (the networks' dtype); other
//! dtypes take Burn's path too.

#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

pub mod dense;
pub mod gaussians;
pub mod rows;

pub use dense::{layer_norm, linear};
pub use gaussians::{MeshGaussianTensors, canonical_view_dirs, mesh_gaussians};
pub use rows::{gather_rows, scatter_add_rows};

use burn::backend::TensorMetadata;
use burn::backend::ndarray::NdArrayTensor;
use burn::tensor::{DType, Device};
use std::borrow::Cow;
use std::cell::Cell;

/// Which implementation this module's functions use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OpsPath {
    /// The host ops on ndarray devices (with or without autodiff), Burn's ops elsewhere.
    #[default]
    Auto,
    /// Burn's own tensor ops everywhere (the reference).
    Burn,
}

thread_local! {
    static PATH: Cell<OpsPath> = const { Cell::new(OpsPath::Auto) };
}

/// Sets the path for the calling thread (the default is [`OpsPath::Auto`]); returns the old one.
pub fn set_ops_path(path: OpsPath) -> OpsPath {
    PATH.with(|p| p.replace(path))
}

/// Whether the host ops serve tensors of `dtype` on `device` on this thread.
pub(crate) fn use_host_ops(device: &Device, dtype: DType) -> bool {
    use burn::backend::DispatchDevice;
    PATH.with(|p| p.get()) == OpsPath::Auto
        && dtype == DType::F32
        && matches!(
            device.clone().without_autodiff().as_dispatch(),
            DispatchDevice::NdArray(_)
        )
}

/// The shape and f32 values of an ndarray tensor, borrowed when contiguous.
pub(crate) fn host<'a>(t: &'a NdArrayTensor, what: &str) -> (Vec<usize>, Cow<'a, [f32]>) {
    match t {
        NdArrayTensor::F32(s) => {
            let v = s.view();
            let shape = v.shape().to_vec();
            let data = match v.to_slice() {
                Some(slice) => Cow::Borrowed(slice),
                None => Cow::Owned(v.iter().copied().collect()),
            };
            (shape, data)
        }
        other => panic!("{what}: an f32 tensor, got {:?}", other.dtype()),
    }
}
