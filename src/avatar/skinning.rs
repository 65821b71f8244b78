//! Skinning weights of the clothing layer (PICA §3.2 "Deformation": initialised from the body,
//! optimised jointly), and the transfer of body weights to arbitrary points.
//!
//! Transfer ([`transfer_weights`], chosen by `[avatar.skinning]`):
//! * [`SkinningTransfer::Nearest`] (the paper): `w(x) = w_{j*}`, the weights of the template-body
//!   vertex nearest to `x`.
//! * [`SkinningTransfer::Smoothed`] (SSCH / HOOD `n_samples_lbs`, research note `anchor-hood.md`
//!   §5.1): `w(x) = (1/S) Σ_s w_{j*(x + σ(x) g_s)}`, the mean of the nearest vertex's weights over
//!   `S` Gaussian samples `g_s ~ N(0, I)` around `x`, with a spread that grows with the point's
//!   distance to the body, `σ(x) = max(radius, distance_scale · d(x))`, `d(x)` the distance to the
//!   nearest body vertex. A loose skirt's vertex between the legs then blends both legs (it
//!   follows their mean instead of one leg); a vertex on a region of constant weights keeps them.
//!   The samples are one fixed seeded set shared by every point, so the transfer is
//!   deterministic.
//!
//! Parametrisation of the learned weights: `w_v = softmax(z_v)` over all J joints (unrestricted,
//! so a weight may move to any joint), with logits `z_vk = ln max(w⁰_vk, 1e-8)` from the
//! transferred weights `w⁰`. Rows are a partition of unity by construction, and at
//! initialisation they equal `w⁰` to ~1e-7. Joints with zero initial weight start at `softmax`
//! gradient ≈ 0, so in practice the support grows only where the loss insists.

use crate::body::BodyModel;
use crate::config::{Checker, ConfigError, Validate};
use crate::geometry::{Mesh, PointTree};
use crate::{Error, Result};
use burn::module::{Module, Param};
use burn::tensor::activation::softmax;
use burn::tensor::{Device, Tensor, TensorData};
use glam::Vec3;
use ndarray::Array2;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Floor of the initial weights inside the log.
const WEIGHT_FLOOR: f32 = 1e-8;

/// Seed of the fixed Gaussian sample set of [`SkinningTransfer::Smoothed`].
const SAMPLE_SEED: u64 = 0x5EED_5C1A;

/// How body skinning weights are carried to points off the body (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SkinningTransfer {
    /// The nearest template-body vertex's weights (PICA §3.2).
    #[default]
    Nearest,
    /// The mean of the nearest vertex's weights over Gaussian samples around the point.
    Smoothed,
}

/// `[avatar.skinning]`: the clothing layer's skinning initialisation. The default is PICA's
/// nearest vertex; `configs/demo.toml` selects `smoothed`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SkinningConfig {
    pub transfer: SkinningTransfer,
    /// Smallest spread σ of the samples, metres.
    pub radius: f32,
    /// σ = max(radius, distance_scale · distance to the body).
    pub distance_scale: f32,
    /// Gaussian samples per point.
    pub samples: usize,
}

impl Default for SkinningConfig {
    fn default() -> Self {
        Self {
            transfer: SkinningTransfer::Nearest,
            radius: 0.02,
            distance_scale: 1.0,
            samples: 256,
        }
    }
}

impl Validate for SkinningConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.positive("radius", self.radius as f64)?;
        if !(self.distance_scale.is_finite() && self.distance_scale >= 0.0) {
            return Err(check.error("distance_scale", "a finite value ≥ 0", self.distance_scale));
        }
        check.range("samples", self.samples, 1, 100_000)?;
        Ok(())
    }
}

/// The fixed sample offsets `g_s ~ N(0, I)` (Box–Muller on a seeded generator).
fn gaussian_offsets(count: usize) -> Vec<Vec3> {
    let mut rng = StdRng::seed_from_u64(SAMPLE_SEED);
    let mut normal = move || {
        let u1 = rng.random::<f64>().max(f64::MIN_POSITIVE);
        let u2 = rng.random::<f64>();
        ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
    };
    (0..count)
        .map(|_| Vec3::new(normal(), normal(), normal()))
        .collect()
}

/// Body skinning weights carried to `points` (in the body's rest space) by `config.transfer`
/// (module doc): `[points.len(), J]`, each row a partition of unity when the body's rows are.
pub fn transfer_weights(
    body: &BodyModel,
    points: &[Vec3],
    config: &SkinningConfig,
) -> Result<Array2<f32>> {
    Ok(transfer(body, points, config, "skinning transfer points")?.0)
}

/// [`transfer_weights`] and each point's nearest template vertex, from one kd-tree; `what`
/// names the points in errors.
fn transfer(
    body: &BodyModel,
    points: &[Vec3],
    config: &SkinningConfig,
    what: &str,
) -> Result<(Array2<f32>, Vec<u32>)> {
    let template = body.template_mesh();
    let tree = PointTree::new(&template.positions)?;
    let nearest = tree
        .nearest_batch(points)
        .map_err(|e| Error::invalid(what, format!("{e}")))?;
    let j = body.joint_count();
    let mut out = Array2::<f32>::zeros((points.len(), j));
    match config.transfer {
        SkinningTransfer::Nearest => {
            for (mut row, n) in out.outer_iter_mut().zip(&nearest) {
                row.assign(&body.weights.row(n.index as usize));
            }
        }
        SkinningTransfer::Smoothed => {
            if config.samples == 0 {
                return Err(Error::invalid(
                    "smoothed skinning transfer",
                    "needs at least one sample per point",
                ));
            }
            let offsets = gaussian_offsets(config.samples);
            let rows: Vec<Vec<f32>> = points
                .par_iter()
                .zip(&nearest)
                .map(|(&p, n)| {
                    let sigma = config.radius.max(config.distance_scale * n.distance);
                    let mut acc = vec![0f64; j];
                    for g in &offsets {
                        let s = tree
                            .nearest(p + sigma * *g)
                            .expect("finite sample of a finite point");
                        for (a, &w) in acc.iter_mut().zip(body.weights.row(s.index as usize)) {
                            *a += w as f64;
                        }
                    }
                    let inv = 1.0 / offsets.len() as f64;
                    acc.into_iter().map(|a| (a * inv) as f32).collect()
                })
                .collect();
            for (mut row, r) in out.outer_iter_mut().zip(rows) {
                row.assign(&ndarray::ArrayView1::from(&r));
            }
        }
    }
    Ok((out, nearest.iter().map(|n| n.index).collect()))
}

#[derive(Module, Debug)]
pub struct ClothSkinning {
    /// `[Vc, J]` logits.
    pub logits: Param<Tensor<2>>,
    #[module(skip)]
    nearest: Vec<u32>,
}

impl ClothSkinning {
    /// Logits from the weights of each clothing vertex's nearest vertex of `body`'s template
    /// (PICA's initialisation).
    pub fn new(clothing: &Mesh, body: &BodyModel, device: &Device) -> Result<Self> {
        let nearest = SkinningConfig {
            transfer: SkinningTransfer::Nearest,
            ..SkinningConfig::default()
        };
        Self::with_transfer(clothing, body, &nearest, device)
    }

    /// Logits from the body weights carried to the clothing vertices by `config`.
    pub fn with_transfer(
        clothing: &Mesh,
        body: &BodyModel,
        config: &SkinningConfig,
        device: &Device,
    ) -> Result<Self> {
        let (weights, nearest) = transfer(body, &clothing.positions, config, "clothing template")?;
        let [v, j] = [weights.nrows(), weights.ncols()];
        let logits: Vec<f32> = weights.iter().map(|&w| w.max(WEIGHT_FLOOR).ln()).collect();
        Ok(Self {
            logits: Param::from_tensor(Tensor::from_data(TensorData::new(logits, [v, j]), device)),
            nearest,
        })
    }

    /// `[Vc, J]` weights, rows summing to 1.
    pub fn weights(&self) -> Tensor<2> {
        softmax(self.logits.val(), 1)
    }

    /// The vertex of the body the weights were carried from (the template of the `body` given to
    /// [`Self::with_transfer`]) nearest to each clothing vertex's initial position.
    pub fn initial_nearest(&self) -> &[u32] {
        &self.nearest
    }
}
