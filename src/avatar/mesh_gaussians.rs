//! One layer of mesh-aligned Gaussians (PICA §3.1): a canonical mesh whose vertices are trained,
//! and `k` flat Gaussians per face at fixed barycentrics.
//!
//! Given the layer's posed vertices `p` (`[V, 3]`), Gaussian `i` on face `f` is
//! * mean `x_i = Σ_j b_ij p_fj + δ_i n_f` (eq. 1, `n_f` the unit face normal),
//! * rotation `R_f = [r1 r2 r3]`, the GaMeS frame: `r1 = n_f`, `r2 = (p_f1 − c_f)/|p_f1 − c_f|`,
//!   `r3 = r1 × r2` (`c_f` the face centre),
//! * scales `S_i = [ε, |p_f1 − c_f| · s2_i, |p_f2 − c_f| · s3_i]` with `s = exp(σ)` of the learned
//!   log-scales σ (3DGS's log-scale parametrisation keeps them positive),
//! * opacity `sigmoid(o_i)` of a learned logit, and a learned feature vector `f_i`.

use super::mlp::uniform;
use crate::geometry::{BaryLayout, FaceIndex, Mesh, points_tensor, sample_faces};
use crate::{Error, Result};
use burn::module::{Module, Param};
use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::rngs::StdRng;

/// Which part of the avatar a layer is; its label is rendered for the segmentation loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Layer {
    Body,
    Clothing,
}

impl Layer {
    /// `l_i` of PICA's segmentation loss: 0 for the body, 1 for clothing.
    pub fn label(self) -> f32 {
        match self {
            Layer::Body => 0.0,
            Layer::Clothing => 1.0,
        }
    }
}

/// How a layer's Gaussians start.
#[derive(Debug, Clone, Copy)]
pub struct GaussianInit {
    pub points_per_face: usize,
    /// ε, metres.
    pub flat_scale: f32,
    /// `s2 = s3` at initialisation.
    pub scale: f32,
    pub opacity: f32,
    pub feature_dims: usize,
    /// Features start uniform in `[−feature_scale, feature_scale]` (0: all zero).
    pub feature_scale: f32,
}

/// The Gaussians of a layer on given posed vertices.
#[derive(Debug, Clone)]
pub struct LayerGaussians {
    /// `[N, 3]`.
    pub means: Tensor<2>,
    /// `[F, 3, 3]` the face frames, columns `r1 = n, r2, r3` (Gaussian `i` uses face `i / k`).
    pub face_rotation: Tensor<3>,
    /// Gaussians per face `k` (the Gaussians are face-major).
    pub per_face: usize,
    /// `[N, 4]` unit `(w, x, y, z)`.
    pub quats: Tensor<2>,
    /// `[N, 3]` activated, `> 0`.
    pub scales: Tensor<2>,
    /// `[N]` activated.
    pub opacities: Tensor<1>,
}

impl LayerGaussians {
    /// The canonicalised unit view directions `d'_i = R_iᵀ (x_i − eye)/|x_i − eye|`, `[N, 3]`
    /// ([`crate::ops::canonical_view_dirs`]); errors unless `eye` is `[1, 3]`.
    pub fn canonical_view_dirs(&self, eye: Tensor<2>) -> Result<Tensor<2>> {
        crate::ops::canonical_view_dirs(self.means.clone(), self.face_rotation.clone(), eye)
    }
}

/// One layer: see the module doc.
#[derive(Module, Debug)]
pub struct MeshGaussians {
    /// Canonical vertex positions `[V, 3]` (trained).
    pub vertices: Param<Tensor<2>>,
    /// Normal offsets δ `[N, 1]`.
    pub offsets: Param<Tensor<2>>,
    /// `ln s2, ln s3` `[N, 2]`.
    pub log_scales: Param<Tensor<2>>,
    /// Opacity logits `[N]`.
    pub opacity_logits: Param<Tensor<1>>,
    /// Per-Gaussian features `[N, F]` (colour-MLP input, or flattened SH coefficients).
    pub features: Param<Tensor<2>>,
    /// The canonical vertices at initialisation `[V, 3]` (Laplacian and distance losses).
    pub initial_vertices: Tensor<2>,
    #[module(skip)]
    layer: Layer,
    #[module(skip)]
    faces: Vec<[u32; 3]>,
    #[module(skip)]
    index: FaceIndex,
    /// The barycentrics shared by every face `[k, 3]` (Gaussians are face-major).
    #[module(skip)]
    layout: Tensor<2>,
    per_face: usize,
    flat_scale: f32,
}

impl MeshGaussians {
    /// A layer on `mesh` (its positions become the canonical vertices). Errors on a mesh
    /// without faces, a bad `points_per_face` or non-positive scales.
    pub fn new(
        mesh: &Mesh,
        layer: Layer,
        init: GaussianInit,
        rng: &mut StdRng,
        device: &Device,
    ) -> Result<Self> {
        let what = format!("{layer:?} mesh");
        if mesh.face_count() == 0 || mesh.vertex_count() == 0 {
            return Err(Error::invalid(
                what,
                format!(
                    "needs at least one face (got {} vertices, {} faces)",
                    mesh.vertex_count(),
                    mesh.face_count()
                ),
            ));
        }
        if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid(what, format!("vertex {i} is not finite")));
        }
        if !(init.flat_scale > 0.0 && init.scale > 0.0 && init.opacity > 0.0 && init.opacity < 1.0)
        {
            return Err(Error::invalid(
                "Gaussian init",
                "flat_scale and scale must be > 0 and opacity in (0, 1)",
            ));
        }
        let samples = sample_faces(mesh.face_count(), BaryLayout::Spread(init.points_per_face))?;
        let n = samples.len();
        let vertices = points_tensor(&mesh.positions, device);
        let k = init.points_per_face;
        let layout: Vec<f32> = samples.bary[..k].iter().flatten().copied().collect();
        let logit = (init.opacity / (1.0 - init.opacity)).ln();
        Ok(Self {
            vertices: Param::from_tensor(vertices.clone()),
            offsets: Param::from_tensor(Tensor::zeros([n, 1], device)),
            log_scales: Param::from_tensor(Tensor::full([n, 2], init.scale.ln(), device)),
            opacity_logits: Param::from_tensor(Tensor::full([n], logit, device)),
            features: Param::from_tensor(Tensor::from_data(
                TensorData::new(
                    uniform(rng, n * init.feature_dims, init.feature_scale),
                    [n, init.feature_dims],
                ),
                device,
            )),
            initial_vertices: vertices,
            layer,
            faces: mesh.faces.clone(),
            index: FaceIndex::new(&mesh.faces, device),
            layout: Tensor::from_data(TensorData::new(layout, [k, 3]), device),
            per_face: k,
            flat_scale: init.flat_scale,
        })
    }

    /// The same layer on new canonical vertices (`positions`, one per vertex, same faces): the
    /// Gaussians keep their barycentrics, offsets, scales, opacities and features, so they ride on
    /// the new mesh (what try-on does with a garment fitted to another body). The new positions
    /// are also the layer's initial vertices.
    pub fn with_vertices(&self, positions: &[glam::Vec3]) -> Result<Self> {
        let what = format!("{:?} vertices", self.layer);
        if positions.len() != self.vertex_count() {
            return Err(Error::invalid(
                what,
                format!(
                    "{} positions given, the layer has {} vertices",
                    positions.len(),
                    self.vertex_count()
                ),
            ));
        }
        if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid(what, format!("vertex {i} is not finite")));
        }
        let vertices = points_tensor(positions, &self.initial_vertices.device());
        let mut out = self.clone();
        out.vertices = Param::from_tensor(vertices.clone());
        out.initial_vertices = vertices;
        Ok(out)
    }

    /// The same layer with each face's Gaussians given the look of another face's (`source[f]`,
    /// one per face; `f` itself keeps its own): Gaussian `g` of face `f` takes the features,
    /// opacity logit, normal offset δ and log-scales of Gaussian `g` of the source face (every
    /// face has the same barycentric layout). Try-on's inpainting of the body the wearer's own
    /// garment hid ([`crate::tryon`]): under a loose garment, training is free to push hidden body
    /// Gaussians off the skin along the normal and grow them into the garment, so the offsets and
    /// scales go with the colour.
    pub fn with_face_appearance_from(&self, source: &[usize]) -> Result<Self> {
        let f = self.faces.len();
        if source.len() != f || source.iter().any(|&s| s >= f) {
            return Err(Error::invalid(
                format!("{:?} face appearance", self.layer),
                format!(
                    "one source face in 0..{f} per face, got {} entries",
                    source.len()
                ),
            ));
        }
        let k = self.per_face;
        let device = self.initial_vertices.device();
        let n = self.gaussian_count();
        // Copies whole rows of a `[N, C]` parameter from the source faces' Gaussians.
        let remap = |t: Tensor<2>| -> Result<Tensor<2>> {
            let cols = t.dims()[1];
            let old = t
                .into_data()
                .try_into_vec_as::<f32>()
                .map_err(|e| Error::invalid("layer parameters", format!("{e:?}")))?;
            let mut new = old.clone();
            for (face, &from) in source.iter().enumerate() {
                for g in 0..k {
                    let (to_i, from_i) = (face * k + g, from * k + g);
                    new[to_i * cols..(to_i + 1) * cols]
                        .copy_from_slice(&old[from_i * cols..(from_i + 1) * cols]);
                }
            }
            Ok(Tensor::from_data(TensorData::new(new, [n, cols]), &device))
        };
        let mut out = self.clone();
        out.features = Param::from_tensor(remap(self.features.val())?);
        out.opacity_logits =
            Param::from_tensor(remap(self.opacity_logits.val().unsqueeze_dim(1))?.squeeze_dim(1));
        out.offsets = Param::from_tensor(remap(self.offsets.val())?);
        out.log_scales = Param::from_tensor(remap(self.log_scales.val())?);
        Ok(out)
    }

    pub fn layer(&self) -> Layer {
        self.layer
    }
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }
    pub fn face_index(&self) -> &FaceIndex {
        &self.index
    }
    pub fn vertex_count(&self) -> usize {
        self.initial_vertices.dims()[0]
    }
    pub fn gaussian_count(&self) -> usize {
        self.faces.len() * self.per_face
    }
    pub fn feature_dims(&self) -> usize {
        self.features.val().dims()[1]
    }
    /// ε, metres.
    pub fn flat_scale(&self) -> f32 {
        self.flat_scale
    }
    /// Gaussians per face `k`.
    pub fn per_face(&self) -> usize {
        self.per_face
    }
    /// Face of each Gaussian, `i / k`.
    pub fn gaussian_faces(&self) -> Tensor<1, Int> {
        Tensor::arange(0..self.gaussian_count() as i64, &self.layout.device())
            .div_scalar(self.per_face as i64)
    }
    /// Barycentrics of each Gaussian `[N, 3]`.
    pub fn barycentrics(&self) -> Tensor<2> {
        let n = self.gaussian_count();
        self.layout
            .clone()
            .repeat_dim(0, self.faces.len())
            .reshape([n, 3])
    }

    /// The canonical mesh at initialisation.
    pub fn initial_mesh(&self) -> Result<Mesh> {
        Mesh::new(
            crate::geometry::tensor_points(self.initial_vertices.clone())?,
            self.faces.clone(),
        )
    }

    /// The Gaussians on posed vertices `posed [V, 3]` (see the module doc).
    pub fn gaussians(&self, posed: &Tensor<2>) -> Result<LayerGaussians> {
        let v = self.vertex_count();
        if posed.dims() != [v, 3] {
            return Err(Error::invalid(
                format!("posed {:?} vertices", self.layer),
                format!("expected [{v}, 3], got {:?}", posed.dims()),
            ));
        }
        let g = crate::ops::mesh_gaussians(
            posed,
            &self.index,
            &self.layout,
            self.offsets.val(),
            self.log_scales.val(),
            self.flat_scale,
        )?;
        Ok(LayerGaussians {
            means: g.means,
            face_rotation: g.rotation,
            per_face: self.per_face,
            quats: g.quats,
            scales: g.scales,
            opacities: sigmoid(self.opacity_logits.val()),
        })
    }
}
