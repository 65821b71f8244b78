//! Non-rigid deformation (PICA eq. dfm): `Δp = f_part(γ(p), h_t)`, one MLP per part (body,
//! clothing), followed by LBS in [`super::Avatar`].
//!
//! `γ(p) = [p, sin(2^l π p), cos(2^l π p)]_{l < L}` (NeRF's positional encoding) of the vertex's
//! *initial* canonical position — a fixed per-vertex code, so the network input does not drift
//! while the vertices train, and computed once. `h_t` is the frame latent shared with the colour
//! MLP. The output layer starts at exactly zero, so `Δp = 0` at initialisation.

use super::mlp::{ConditionedMlp, MlpShape};
use crate::{Error, Result};
use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use glam::Vec3;
use rand::rngs::StdRng;
use std::f32::consts::PI;

/// `γ(p)` per point, `3 + 6L` values each.
pub fn positional_encoding(points: &[Vec3], frequencies: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(points.len() * (3 + 6 * frequencies));
    for p in points {
        out.extend(p.to_array());
        for l in 0..frequencies {
            let s = (1u32 << l) as f32 * PI;
            out.extend(p.to_array().map(|x| (s * x).sin()));
            out.extend(p.to_array().map(|x| (s * x).cos()));
        }
    }
    out
}

/// One part's non-rigid MLP with its vertices' fixed encodings.
#[derive(Module, Debug)]
pub struct NonRigid {
    pub mlp: ConditionedMlp,
    /// `[V, 3 + 6L]`.
    pub encoding: Tensor<2>,
    latent_dims: usize,
}

/// Sizes of a [`NonRigid`].
#[derive(Debug, Clone, Copy)]
pub struct NonRigidShape {
    pub frequencies: usize,
    pub latent_dims: usize,
    pub hidden: usize,
    pub layers: usize,
}

impl NonRigid {
    pub fn new(points: &[Vec3], shape: NonRigidShape, rng: &mut StdRng, device: &Device) -> Self {
        let width = 3 + 6 * shape.frequencies;
        let encoding = Tensor::from_data(
            TensorData::new(
                positional_encoding(points, shape.frequencies),
                [points.len(), width],
            ),
            device,
        );
        let mlp = ConditionedMlp::new(
            MlpShape {
                d_points: vec![width],
                d_cond: shape.latent_dims,
                hidden: shape.hidden,
                layers: shape.layers,
                d_out: 3,
                zero_output: true,
            },
            rng,
            device,
        );
        Self {
            mlp,
            encoding,
            latent_dims: shape.latent_dims,
        }
    }

    /// `Δp [V, 3]` for the frame latent `h [1, E]` (`None` when E = 0).
    pub fn forward(&self, latent: Option<Tensor<2>>) -> Result<Tensor<2>> {
        match &latent {
            Some(h) if h.dims() != [1, self.latent_dims] => {
                return Err(Error::invalid(
                    "frame latent",
                    format!("expected [1, {}], got {:?}", self.latent_dims, h.dims()),
                ));
            }
            None if self.latent_dims > 0 => {
                return Err(Error::invalid("frame latent", "missing"));
            }
            _ => {}
        }
        self.mlp.forward(vec![self.encoding.clone()], latent)
    }
}

/// The two parts' MLPs.
#[derive(Module, Debug)]
pub struct Deformer {
    pub body: NonRigid,
    pub clothing: Option<NonRigid>,
}
