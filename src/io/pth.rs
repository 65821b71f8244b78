//! PyTorch checkpoints (`torch.save` zip archives): the named float tensors of a state dict.
//!
//! [`StateDict`] is the form every importer of PyTorch weights consumes (HOOD's cloth GNN, LPIPS):
//! parameter name → [`PthTensor`], dense row-major `f32` in PyTorch's own layout (a Linear weight
//! is `[out, in]`; the consumer transposes).

use std::collections::BTreeMap;

/// One tensor of a state dict: its shape and its values, row-major (C order), as `f32`.
#[derive(Debug, Clone, PartialEq)]
pub struct PthTensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

impl PthTensor {
    /// Number of elements the shape describes.
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

/// Parameter name (PyTorch's dotted key, e.g. `model._learned_model.decoder.layers.0.weight`)
/// → tensor, in key order.
pub type StateDict = BTreeMap<String, PthTensor>;
