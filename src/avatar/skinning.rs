//! Learned skinning weights of the clothing layer (PICA §3.2 "Deformation": initialised from the
//! nearest body vertex, optimised jointly).
//!
//! Parametrisation: `w_v = softmax(z_v)` over all J joints (unrestricted, so a weight may move
//! to any joint), with logits `z_vk = ln max(w⁰_vk, 1e-8)` from the nearest template-body
//! vertex's weights `w⁰`. Rows are a partition of unity by construction, and at initialisation
//! they equal the nearest vertex's weights to ~1e-7. Joints with zero initial weight start at
//! `softmax` gradient ≈ 0, so in practice the support grows only where the loss insists.

use crate::body::BodyModel;
use crate::geometry::{Mesh, PointTree};
use crate::{Error, Result};
use burn::module::{Module, Param};
use burn::tensor::activation::softmax;
use burn::tensor::{Device, Tensor, TensorData};

/// Floor of the initial weights inside the log.
const WEIGHT_FLOOR: f32 = 1e-8;

#[derive(Module, Debug)]
pub struct ClothSkinning {
    /// `[Vc, J]` logits.
    pub logits: Param<Tensor<2>>,
    #[module(skip)]
    nearest: Vec<u32>,
}

impl ClothSkinning {
    /// Logits from the weights of each clothing vertex's nearest vertex of `body`'s template.
    pub fn new(clothing: &Mesh, body: &BodyModel, device: &Device) -> Result<Self> {
        let template = body.template_mesh();
        let tree = PointTree::new(&template.positions)?;
        let nearest: Vec<u32> = tree
            .nearest_batch(&clothing.positions)
            .map_err(|e| Error::invalid("clothing template", format!("{e}")))?
            .into_iter()
            .map(|n| n.index)
            .collect();
        let j = body.joint_count();
        let logits: Vec<f32> = nearest
            .iter()
            .flat_map(|&v| {
                body.weights
                    .row(v as usize)
                    .iter()
                    .map(|&w| w.max(WEIGHT_FLOOR).ln())
                    .collect::<Vec<_>>()
            })
            .collect();
        Ok(Self {
            logits: Param::from_tensor(Tensor::from_data(
                TensorData::new(logits, [nearest.len(), j]),
                device,
            )),
            nearest,
        })
    }

    /// `[Vc, J]` weights, rows summing to 1.
    pub fn weights(&self) -> Tensor<2> {
        softmax(self.logits.val(), 1)
    }

    /// The template-body vertex each clothing vertex took its initial weights from.
    pub fn initial_nearest(&self) -> &[u32] {
        &self.nearest
    }
}
