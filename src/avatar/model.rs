//! [`Avatar`]: the double-layer avatar (PICA §3.2) — body and clothing [`MeshGaussians`], the
//! non-rigid [`Deformer`], LBS with trained per-frame [`FrameParams`] and clothing
//! [`ClothSkinning`], the frame latents `h_t`, and the [`ColorNet`] (or SH colours).
//!
//! Posing frame `t` (PICA eq. dfm):
//! * body: `p' = LBS_t(p + Δp_body + B_S(β) + B_P(θ_t))` with the body model's skinning weights,
//!   where `B_S + B_P` are the model's shape and pose-corrective offsets (`v_posed − T̄` of
//!   [`crate::body::lbs`]) and the joints come from the model's template and β, so with `p = T̄`
//!   and `Δp = 0` this is exactly `body::lbs`;
//! * clothing: `p' = LBS_t(p + Δp_clothing)` with the learned weights `softmax(z)` (no blend
//!   shapes: the garment has no shape space).
//!
//! Novel poses ([`Avatar::render_pose`]): the pose and translation come from the given
//! parameters, the shape is the trained β, `h_t` is replaced by the mean of the trained frame
//! latents, the pose code is the PCA projection clamped to the training range, and the
//! annealing weight is 1.

use super::color::{ColorNet, sh_colors, sh_feature_dims};
use super::config::{AvatarConfig, ColorMode, LaplacianKind};
use super::deformer::{Deformer, NonRigid, NonRigidShape};
use super::frame_params::FrameParams;
use super::mesh_gaussians::{GaussianInit, Layer, LayerGaussians, MeshGaussians};
use super::mlp::{part_rng, uniform};
use super::pose_code::PoseProjection;
use super::regularizers::{
    CollisionGradient, EdgeStrain, HingePairs, LaplacianOperator, Regularizers, StrainRest,
    VertexNormals, collision_loss,
};
use super::skinning::ClothSkinning;
use crate::body::{BodyModel, BodyParams, BodySequence, BodyTensors, PoseBatch, lbs};
use crate::capture::Camera;
use crate::geometry::{Mesh, points_tensor, tensor_points};
use crate::splat::sh::ShDegree;
use crate::splat::{self, Gaussians, RenderOptions};
use crate::{Error, Result};
use burn::module::{Module, ModuleVisitor, Param, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Gradients, Tensor, TensorData};
use glam::Vec3;
use std::time::Instant;

/// What an avatar is built from.
#[derive(Debug, Clone)]
pub struct AvatarInit {
    pub body: BodyModel,
    /// Fitted to `body`, one frame per training frame.
    pub poses: BodySequence,
    /// The clothing template in the body's canonical (rest) space; `None` = single layer.
    pub clothing: Option<Mesh>,
}

/// One rendered view.
#[derive(Debug, Clone)]
pub struct AvatarRender {
    /// `[H, W, 3]`, background included.
    pub rgb: Tensor<3>,
    /// `[H, W]`.
    pub alpha: Tensor<2>,
    /// `[H, W]` `Σ w_i l_i` (clothing probability; background 0).
    pub label: Tensor<2>,
    /// `[N]` activated opacities (for the opacity sparsity loss).
    pub opacities: Tensor<1>,
}

/// Wall-clock seconds of the stages of one forward render (the CPU backend runs eagerly, so
/// these are real costs; on a lazy backend they would only time graph building).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RenderTimings {
    /// Non-rigid MLPs + LBS of both layers.
    pub deform: f64,
    /// Means, GaMeS frames, quaternions, scales, opacities.
    pub gaussians: f64,
    /// View directions + colour MLP (or SH).
    pub color: f64,
    /// The rasterizer forward.
    pub splat: f64,
}

/// Posed meshes of one frame.
#[derive(Debug, Clone)]
pub struct PosedMeshes {
    pub body: Mesh,
    pub clothing: Option<Mesh>,
}

/// Parameter groups, each with its own learning rate in the trainer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum ParamGroup {
    /// Canonical vertices of both layers.
    Vertices,
    /// Normal offsets δ.
    Offsets,
    /// Log-scales s2, s3.
    Scales,
    /// Opacity logits.
    Opacity,
    /// Per-Gaussian features (SH coefficients in SH mode).
    Features,
    /// Non-rigid deformation MLPs.
    Deformer,
    /// Colour MLP.
    Color,
    /// Per-frame pose and translation, shared β.
    BodyParams,
    /// Clothing skinning logits.
    Skinning,
    /// Frame latents h_t.
    Embedding,
}

impl ParamGroup {
    pub const ALL: [ParamGroup; 10] = [
        ParamGroup::Vertices,
        ParamGroup::Offsets,
        ParamGroup::Scales,
        ParamGroup::Opacity,
        ParamGroup::Features,
        ParamGroup::Deformer,
        ParamGroup::Color,
        ParamGroup::BodyParams,
        ParamGroup::Skinning,
        ParamGroup::Embedding,
    ];
}

/// Collects the ids of every float parameter of a module.
#[derive(Default)]
struct IdCollector(Vec<ParamId>);

impl ModuleVisitor for IdCollector {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.0.push(param.id);
    }
}

/// Ids of every float parameter of `module`.
pub fn param_ids<M: Module>(module: &M) -> Vec<ParamId> {
    let mut c = IdCollector::default();
    module.visit(&mut c);
    c.0
}

/// Per-layer regulariser data.
#[derive(Debug, Clone)]
struct LayerGeometry {
    laplacian: LaplacianOperator,
    hinges: HingePairs,
    /// The edge-strain term (the clothing layer only).
    edges: Option<EdgeStrain>,
}

impl LayerGeometry {
    fn new(mesh: &Mesh, kind: LaplacianKind, strain: bool, device: &Device) -> Result<Self> {
        Ok(Self {
            laplacian: match kind {
                LaplacianKind::Uniform => LaplacianOperator::uniform(mesh, device)?,
                LaplacianKind::Cotangent => LaplacianOperator::cotangent(mesh, device)?,
            },
            hinges: HingePairs::new(mesh, device),
            edges: strain.then(|| EdgeStrain::new(mesh, device)),
        })
    }
}

/// The colour MLP's conditioning for one render: pose code `[1, K]`, latent `[1, E]` and the
/// annealing weight.
struct Conditioning {
    pose_code: Option<Tensor<2>>,
    latent: Option<Tensor<2>>,
    anneal: f32,
    /// The pose code for a borrowed garment's colour MLP ([`GarmentAppearance`]).
    garment_pose_code: Option<Tensor<2>>,
}

/// The appearance of a garment taken from another avatar (virtual try-on,
/// [`Avatar::wearing`]): that avatar's colour MLP (or its SH degree), pose projection and mean
/// trained latent, so the garment's Gaussians are coloured as they were trained, with the
/// wearer's pose projected onto the garment avatar's pose code.
#[derive(Debug, Clone)]
pub struct GarmentAppearance {
    color: Option<ColorNet>,
    sh_degree: u32,
    projection: PoseProjection,
    latent: Option<Tensor<2>>,
}

impl GarmentAppearance {
    /// RGB `[N, 3]` of the garment's Gaussians.
    fn rgb(
        &self,
        features: Tensor<2>,
        dirs: Tensor<2>,
        pose_code: Option<Tensor<2>>,
    ) -> Result<Tensor<2>> {
        match &self.color {
            Some(net) => net.forward(features, dirs, pose_code, self.latent.clone(), 1.0),
            None => sh_colors(ShDegree::new(self.sh_degree)?, features, dirs),
        }
    }

    /// The clamped pose code of the flattened joint rotations `pose` (`None` when K = 0).
    fn pose_code(&self, pose: &[f32], device: &Device) -> Result<Option<Tensor<2>>> {
        let k = self.projection.code_dims();
        if k == 0 {
            return Ok(None);
        }
        if pose.len() != self.projection.pose_dims() {
            return Err(Error::invalid(
                "garment pose code",
                format!(
                    "{} pose values given, the garment's pose projection takes {}",
                    pose.len(),
                    self.projection.pose_dims()
                ),
            ));
        }
        let code = self.projection.clamp_novel(&self.projection.project(pose));
        Ok(Some(Tensor::from_data(
            TensorData::new(code, [1, k]),
            device,
        )))
    }
}

/// Canonical (deformed) and posed vertices of both layers for one frame.
struct PosedLayers {
    body_canonical: Tensor<2>,
    body: Tensor<2>,
    clothing_canonical: Option<Tensor<2>>,
    clothing: Option<Tensor<2>>,
}

/// The double-layer avatar (see the module doc).
#[derive(Module, Debug)]
pub struct Avatar {
    pub body: MeshGaussians,
    pub clothing: Option<MeshGaussians>,
    pub skinning: Option<ClothSkinning>,
    pub deformer: Deformer,
    pub frames: FrameParams,
    /// `[T, E]` frame latents, `None` when E = 0.
    pub embedding: Option<Param<Tensor<2>>>,
    /// The colour MLP (`None` in SH mode).
    pub color: Option<ColorNet>,
    #[module(skip)]
    body_model: BodyTensors,
    #[module(skip)]
    pose_projection: PoseProjection,
    #[module(skip)]
    config: AvatarConfig,
    #[module(skip)]
    body_geometry: LayerGeometry,
    #[module(skip)]
    clothing_geometry: Option<LayerGeometry>,
    #[module(skip)]
    body_normals: VertexNormals,
    /// A borrowed garment's colour source (try-on); `None` for a trained avatar, whose one colour
    /// MLP colours both layers.
    #[module(skip)]
    garment_appearance: Option<GarmentAppearance>,
}

/// Seeds of the initialisation parts.
const RNG_BODY: u64 = 1;
const RNG_CLOTHING: u64 = 2;
const RNG_DEFORM_BODY: u64 = 3;
const RNG_DEFORM_CLOTHING: u64 = 4;
const RNG_COLOR: u64 = 5;
const RNG_LATENT: u64 = 6;

/// Initial spread of the colour-MLP features and the frame latents.
const FEATURE_INIT_SCALE: f32 = 0.1;
const LATENT_INIT_SCALE: f32 = 0.1;

impl Avatar {
    /// Builds the avatar on `device` (use an autodiff device to train). Deterministic for a
    /// given `config.init_seed`, so `new` + `load_record` restores a checkpoint.
    pub fn new(init: &AvatarInit, config: &AvatarConfig, device: &Device) -> Result<Self> {
        let body_model = BodyTensors::new(&init.body, device);
        let frames = FrameParams::new(&init.poses, &body_model)?;
        let t = frames.frame_count();
        let j = body_model.joint_count();
        if j < 2 {
            return Err(Error::invalid(
                "body model",
                format!("needs a root and at least one joint, has {j}"),
            ));
        }
        let template = init.body.template_mesh();
        let sh_degree = ShDegree::new(config.sh_degree)?;
        let feature_dims = match config.color {
            ColorMode::Mlp => config.feature_dims,
            ColorMode::Sh => sh_feature_dims(sh_degree),
        };
        let gaussian_init = GaussianInit {
            points_per_face: config.points_per_face,
            flat_scale: config.flat_scale,
            scale: config.scale_init / (config.points_per_face as f32).sqrt(),
            opacity: config.opacity_init,
            feature_dims,
            feature_scale: match config.color {
                ColorMode::Mlp => FEATURE_INIT_SCALE,
                ColorMode::Sh => 0.0,
            },
        };
        let seed = config.init_seed;
        let body = MeshGaussians::new(
            &template,
            Layer::Body,
            gaussian_init,
            &mut part_rng(seed, RNG_BODY),
            device,
        )?;
        let clothing_mesh = init.clothing.as_ref().filter(|_| config.double_layer);
        let clothing = clothing_mesh
            .map(|m| {
                MeshGaussians::new(
                    m,
                    Layer::Clothing,
                    gaussian_init,
                    &mut part_rng(seed, RNG_CLOTHING),
                    device,
                )
            })
            .transpose()?;
        // The clothing sits on the shaped rest body (the canonical space,
        // `clothing_cut::shaped_rest`), so its weights are carried from that body, not from the
        // unshaped template (the same for β = 0: `shaped` is then an exact copy).
        let skinning = match clothing_mesh {
            Some(m) => {
                let shaped = init.body.shaped(init.poses.betas())?;
                Some(ClothSkinning::with_transfer(
                    m,
                    &shaped,
                    &config.skinning,
                    device,
                )?)
            }
            None => None,
        };
        let shape = NonRigidShape {
            frequencies: config.deform_frequencies,
            latent_dims: config.latent_dims,
            hidden: config.deform_hidden,
            layers: config.deform_layers,
        };
        let deformer = Deformer {
            body: NonRigid::new(
                &template.positions,
                shape,
                &mut part_rng(seed, RNG_DEFORM_BODY),
                device,
            ),
            clothing: clothing_mesh.map(|m| {
                NonRigid::new(
                    &m.positions,
                    shape,
                    &mut part_rng(seed, RNG_DEFORM_CLOTHING),
                    device,
                )
            }),
        };
        let training_poses: Vec<Vec<f32>> = init
            .poses
            .frames()
            .iter()
            .map(|p| p.pose.joints.iter().flatten().copied().collect())
            .collect();
        let pose_projection = PoseProjection::fit(&training_poses, config.pose_code_dims, device)?;
        let color = (config.color == ColorMode::Mlp).then(|| {
            ColorNet::new(
                feature_dims,
                pose_projection.code_dims(),
                config.latent_dims,
                config.color_hidden,
                config.color_layers,
                &mut part_rng(seed, RNG_COLOR),
                device,
            )
        });
        let e = config.latent_dims;
        let embedding = (e > 0).then(|| {
            Param::from_tensor(Tensor::from_data(
                TensorData::new(
                    uniform(&mut part_rng(seed, RNG_LATENT), t * e, LATENT_INIT_SCALE),
                    [t, e],
                ),
                device,
            ))
        });
        let body_geometry = LayerGeometry::new(&template, config.laplacian, false, device)?;
        let clothing_geometry = clothing_mesh
            .map(|m| LayerGeometry::new(m, config.laplacian, true, device))
            .transpose()?;
        Ok(Self {
            body_normals: VertexNormals::new(&template.faces, device),
            body,
            clothing,
            skinning,
            deformer,
            frames,
            embedding,
            color,
            body_model,
            pose_projection,
            config: config.clone(),
            body_geometry,
            clothing_geometry,
            garment_appearance: None,
        })
        .and_then(Self::with_strain_rest)
    }

    /// Rebuilds the clothing's edge-strain term on the rest shape `config.strain_rest` names:
    /// for [`StrainRest::FirstFrame`] the initial clothing posed at training frame 0 (the
    /// deformers output exactly zero at initialisation, so this is the canonical clothing under
    /// the frame's LBS).
    fn with_strain_rest(mut self) -> Result<Self> {
        if self.config.strain_rest != StrainRest::FirstFrame || self.clothing.is_none() {
            return Ok(self);
        }
        let posed = self.pose_layers(&self.frames.batch(0)?, self.latent(0))?;
        let (Some(cloth), Some(layer), Some(geo)) = (
            posed.clothing,
            self.clothing.as_ref(),
            self.clothing_geometry.as_mut(),
        ) else {
            return Ok(self);
        };
        let device = cloth.device();
        let rest = Mesh::new(tensor_points(cloth.detach())?, layer.faces().to_vec())?;
        geo.edges = Some(EdgeStrain::new(&rest, &device));
        Ok(self)
    }

    /// Virtual try-on (PICA §4 "Applications"): this avatar's body layer wearing `garment`'s
    /// clothing layer. The garment's mesh-aligned Gaussians (offsets, scales, opacities,
    /// features) ride on `fitted`, its canonical vertices moved onto this body's rest shape
    /// ([`crate::tryon`]); `skinning` carries this body's weights to them; the garment's
    /// non-rigid offsets are part of `fitted` (taken at its mean latent), so the clothing has no
    /// deformer; and the garment's own colour MLP colours it ([`GarmentAppearance`]). This
    /// avatar's clothing layer is dropped. Errors: a garment avatar without a clothing layer,
    /// avatars on different body models (joints, vertices or faces), or `fitted`/`skinning` not
    /// one per garment vertex.
    pub fn wearing(
        &self,
        garment: &Avatar,
        fitted: &[Vec3],
        skinning: ClothSkinning,
    ) -> Result<Avatar> {
        let layer = garment.clothing.as_ref().ok_or_else(|| {
            Error::invalid(
                "try-on garment",
                "the garment avatar has no clothing layer (it was trained with data.clothing = \"none\")",
            )
        })?;
        self.check_same_body(garment)?;
        let clothing = layer.with_vertices(fitted)?;
        let rows = skinning.weights().dims()[0];
        if rows != clothing.vertex_count() {
            return Err(Error::invalid(
                "try-on skinning",
                format!(
                    "{rows} weight rows for a garment of {} vertices",
                    clothing.vertex_count()
                ),
            ));
        }
        Ok(Avatar {
            body: self.body.clone(),
            clothing: Some(clothing),
            skinning: Some(skinning),
            deformer: Deformer {
                body: self.deformer.body.clone(),
                clothing: None,
            },
            frames: self.frames.clone(),
            embedding: self.embedding.clone(),
            color: self.color.clone(),
            body_model: self.body_model.clone(),
            pose_projection: self.pose_projection.clone(),
            config: self.config.clone(),
            body_geometry: self.body_geometry.clone(),
            clothing_geometry: None,
            body_normals: self.body_normals.clone(),
            garment_appearance: Some(GarmentAppearance {
                color: garment.color.clone(),
                sh_degree: garment.config.sh_degree,
                projection: garment.pose_projection.clone(),
                latent: garment.mean_latent(),
            }),
        })
    }

    /// An error unless `other` is on the same body model (joint count, vertex count, faces):
    /// try-on maps a garment between two bodies through their shared topology.
    pub fn check_same_body(&self, other: &Avatar) -> Result<()> {
        let (ja, jb) = (
            self.body_model.joint_count(),
            other.body_model.joint_count(),
        );
        let (va, vb) = (self.body.vertex_count(), other.body.vertex_count());
        if ja != jb || va != vb || self.body.faces() != other.body.faces() {
            return Err(Error::invalid(
                "try-on bodies",
                format!(
                    "the two avatars are on different body models ({ja} joints / {va} vertices vs \
                     {jb} joints / {vb} vertices{}); try-on maps the garment through the body \
                     model's shared topology, so both runs must use the same body model",
                    if ja == jb && va == vb {
                        ", other faces"
                    } else {
                        ""
                    }
                ),
            ));
        }
        Ok(())
    }

    /// Whether this avatar wears a garment borrowed from another ([`Self::wearing`]).
    pub fn is_try_on(&self) -> bool {
        self.garment_appearance.is_some()
    }

    /// Both layers in the rest pose (zero rotations and translation, the trained β, the mean
    /// latent): the shaped canonical body and its clothing as they sit on it.
    pub fn rest_meshes(&self) -> Result<PosedMeshes> {
        self.posed_meshes_for(&BodyParams::rest(self.body_model.joint_count()))
    }

    pub fn config(&self) -> &AvatarConfig {
        &self.config
    }
    pub fn frame_count(&self) -> usize {
        self.frames.frame_count()
    }
    pub fn gaussian_count(&self) -> usize {
        self.body.gaussian_count() + self.clothing.as_ref().map_or(0, |c| c.gaussian_count())
    }
    pub fn pose_projection(&self) -> &PoseProjection {
        &self.pose_projection
    }
    pub fn body_tensors(&self) -> &BodyTensors {
        &self.body_model
    }
    pub fn is_double_layer(&self) -> bool {
        self.clothing.is_some()
    }

    fn latent(&self, t: usize) -> Option<Tensor<2>> {
        self.embedding.as_ref().map(|e| e.val().narrow(0, t, 1))
    }

    /// The mean trained latent, standing in for `h_t` at novel poses.
    fn mean_latent(&self) -> Option<Tensor<2>> {
        self.embedding.as_ref().map(|e| e.val().mean_dim(0))
    }

    /// Deforms and poses both layers (module doc).
    fn pose_layers(&self, batch: &PoseBatch, latent: Option<Tensor<2>>) -> Result<PosedLayers> {
        let out = lbs(&self.body_model, batch)?;
        let v = self.body.vertex_count();
        let blend = out.v_posed.clone().reshape([v, 3]) - self.body_model.v_template.clone();
        let body_canonical =
            self.body.vertices.val() + self.deformer.body.forward(latent.clone())?;
        let body = out
            .skin(
                self.body_model.weights.clone(),
                (body_canonical.clone() + blend).unsqueeze_dim(0),
            )
            .reshape([v, 3]);
        let (clothing_canonical, clothing) =
            match (&self.clothing, &self.skinning, &self.deformer.clothing) {
                (Some(layer), Some(skin), deform) => {
                    let vc = layer.vertex_count();
                    let canonical = match deform {
                        Some(d) => layer.vertices.val() + d.forward(latent)?,
                        // A borrowed garment: its offsets are baked into its vertices.
                        None => layer.vertices.val(),
                    };
                    let posed = out
                        .skin(skin.weights(), canonical.clone().unsqueeze_dim(0))
                        .reshape([vc, 3]);
                    (Some(canonical), Some(posed))
                }
                _ => (None, None),
            };
        Ok(PosedLayers {
            body_canonical,
            body,
            clothing_canonical,
            clothing,
        })
    }

    fn check_frame(&self, t: usize) -> Result<()> {
        if t >= self.frame_count() {
            return Err(Error::invalid(
                "training frame",
                format!(
                    "index {t} out of range: the avatar has {} frames",
                    self.frame_count()
                ),
            ));
        }
        Ok(())
    }

    /// Renders training frame `t` from `camera`; `progress ∈ [0, 1]` drives the annealing of
    /// the colour MLP's pose and latent inputs.
    pub fn render(
        &self,
        t: usize,
        camera: &Camera,
        background: [f32; 3],
        progress: f32,
    ) -> Result<AvatarRender> {
        Ok(self.render_timed(t, camera, background, progress)?.0)
    }

    /// [`Self::render`] with the time each forward stage took.
    pub fn render_timed(
        &self,
        t: usize,
        camera: &Camera,
        background: [f32; 3],
        progress: f32,
    ) -> Result<(AvatarRender, RenderTimings)> {
        let (out, timings, _) = self.render_posed(t, camera, background, progress)?;
        Ok((out, timings))
    }

    /// [`Self::render_timed`] and [`Self::regularizers`] of the same frame from one posing
    /// pass (what a training step needs): the values are those of the two calls, and the
    /// deformers and LBS run once, so their backward does too.
    pub fn render_with_regularizers(
        &self,
        t: usize,
        camera: &Camera,
        background: [f32; 3],
        progress: f32,
    ) -> Result<(AvatarRender, Regularizers, RenderTimings)> {
        let (out, timings, posed) = self.render_posed(t, camera, background, progress)?;
        let reg = self.regularizers_of(t, &posed)?;
        Ok((out, reg, timings))
    }

    fn render_posed(
        &self,
        t: usize,
        camera: &Camera,
        background: [f32; 3],
        progress: f32,
    ) -> Result<(AvatarRender, RenderTimings, PosedLayers)> {
        self.check_frame(t)?;
        if !(0.0..=1.0).contains(&progress) {
            return Err(Error::invalid(
                "training progress",
                format!("expected a value in [0, 1], got {progress}"),
            ));
        }
        let mut timings = RenderTimings::default();
        let start = Instant::now();
        let latent = self.latent(t);
        let posed = self.pose_layers(&self.frames.batch(t)?, latent.clone())?;
        let pose_code = self.pose_projection.code_tensor(self.frames.joint_pose(t)?);
        timings.deform = start.elapsed().as_secs_f64();
        let cond = Conditioning {
            pose_code,
            latent,
            anneal: self.config.anneal_weight(progress),
            garment_pose_code: self.garment_frame_code(t)?,
        };
        let out = self.splat(&posed, cond, camera, background, &mut timings)?;
        Ok((out, timings, posed))
    }

    /// Renders a novel pose (module doc: what replaces `h_t` and the per-frame parameters).
    pub fn render_pose(
        &self,
        pose: &BodyParams,
        camera: &Camera,
        background: [f32; 3],
    ) -> Result<AvatarRender> {
        self.render_pose_with_clothing(pose, None, camera, background)
    }

    /// [`Self::render_pose`] with the clothing mesh's vertices at `clothing` (world space, one
    /// per clothing-layer vertex: a cloth driver's state, PICA §3.4) instead of their LBS pose;
    /// `None` is [`Self::render_pose`]. The clothing Gaussians follow the given mesh (GaMeS:
    /// barycentric positions, face frames), the colours keep the pose's code.
    pub fn render_pose_with_clothing(
        &self,
        pose: &BodyParams,
        clothing: Option<&[Vec3]>,
        camera: &Camera,
        background: [f32; 3],
    ) -> Result<AvatarRender> {
        Ok(self
            .render_pose_timed(pose, clothing, camera, background)?
            .0)
    }

    /// [`Self::render_pose_with_clothing`] with the seconds of each stage (`deform`: the body
    /// model, the non-rigid MLPs and LBS of both layers, and placing the given clothing).
    pub fn render_pose_timed(
        &self,
        pose: &BodyParams,
        clothing: Option<&[Vec3]>,
        camera: &Camera,
        background: [f32; 3],
    ) -> Result<(AvatarRender, RenderTimings)> {
        let mut timings = RenderTimings::default();
        let start = Instant::now();
        let (posed, cond) = self.novel_pose_layers(pose, clothing)?;
        timings.deform = start.elapsed().as_secs_f64();
        let out = self.splat(&posed, cond, camera, background, &mut timings)?;
        Ok((out, timings))
    }

    /// The Gaussians of [`Self::render_pose_with_clothing`] as the rasterizer sees them
    /// (export), with `camera`'s view for the view-dependent colour.
    pub fn pose_gaussians(
        &self,
        pose: &BodyParams,
        clothing: Option<&[Vec3]>,
        camera: &Camera,
    ) -> Result<Gaussians> {
        let (posed, cond) = self.novel_pose_layers(pose, clothing)?;
        self.gaussians(&posed, cond, camera, &mut RenderTimings::default())
    }

    fn novel_pose_layers(
        &self,
        pose: &BodyParams,
        clothing: Option<&[Vec3]>,
    ) -> Result<(PosedLayers, Conditioning)> {
        let batch = self.frames.novel_batch(pose, &self.body_model)?;
        let latent = self.mean_latent();
        let mut posed = self.pose_layers(&batch, latent.clone())?;
        if let Some(points) = clothing {
            let layer = self.clothing.as_ref().ok_or_else(|| {
                Error::invalid("clothing positions", "the avatar has no clothing layer")
            })?;
            if points.len() != layer.vertex_count() {
                return Err(Error::invalid(
                    "clothing positions",
                    format!(
                        "{} points given, the clothing layer has {} vertices",
                        points.len(),
                        layer.vertex_count()
                    ),
                ));
            }
            if let Some(i) = points.iter().position(|p| !p.is_finite()) {
                return Err(Error::invalid(
                    "clothing positions",
                    format!("vertex {i} is not finite"),
                ));
            }
            posed.clothing = Some(points_tensor(points, &posed.body.device()));
        }
        let garment_pose_code = match &self.garment_appearance {
            Some(g) => {
                let flat: Vec<f32> = pose.pose.joints.iter().flatten().copied().collect();
                g.pose_code(&flat, &posed.body.device())?
            }
            None => None,
        };
        let cond = Conditioning {
            pose_code: self.novel_pose_code(pose)?,
            latent,
            anneal: 1.0,
            garment_pose_code,
        };
        Ok((posed, cond))
    }

    /// The borrowed garment's pose code at training frame `t` (`None` without one).
    fn garment_frame_code(&self, t: usize) -> Result<Option<Tensor<2>>> {
        let Some(g) = &self.garment_appearance else {
            return Ok(None);
        };
        let pose = self.frames.joint_pose(t)?;
        let device = pose.device();
        let flat = pose
            .into_data()
            .try_into_vec_as::<f32>()
            .map_err(|e| Error::invalid("training pose", format!("{e:?}")))?;
        g.pose_code(&flat, &device)
    }

    /// The clamped PCA code of a novel pose `[1, K]` (`None` when K = 0).
    pub fn novel_pose_code(&self, pose: &BodyParams) -> Result<Option<Tensor<2>>> {
        let j = self.body_model.joint_count();
        if pose.pose.joint_count() != j {
            return Err(Error::invalid(
                "pose",
                format!(
                    "{} joints given, the body model has {j}",
                    pose.pose.joint_count()
                ),
            ));
        }
        let k = self.pose_projection.code_dims();
        if k == 0 {
            return Ok(None);
        }
        let flat: Vec<f32> = pose.pose.joints.iter().flatten().copied().collect();
        let code = self
            .pose_projection
            .clamp_novel(&self.pose_projection.project(&flat));
        Ok(Some(Tensor::from_data(
            TensorData::new(code, [1, k]),
            &self.body.initial_vertices.device(),
        )))
    }

    /// Gaussians of both layers, concatenated body first, with their rgb + label features.
    fn gaussians(
        &self,
        posed: &PosedLayers,
        cond: Conditioning,
        camera: &Camera,
        timings: &mut RenderTimings,
    ) -> Result<Gaussians> {
        let start = Instant::now();
        let mut layers: Vec<(&MeshGaussians, LayerGaussians)> =
            vec![(&self.body, self.body.gaussians(&posed.body)?)];
        if let (Some(layer), Some(p)) = (&self.clothing, &posed.clothing) {
            layers.push((layer, layer.gaussians(p)?));
        }
        let device = posed.body.device();
        let cat2 = |f: &dyn Fn(&LayerGaussians) -> Tensor<2>| {
            Tensor::cat(layers.iter().map(|(_, g)| f(g)).collect(), 0)
        };
        let means = cat2(&|g| g.means.clone());
        let quats = cat2(&|g| g.quats.clone());
        let scales = cat2(&|g| g.scales.clone());
        let opacities: Tensor<1> =
            Tensor::cat(layers.iter().map(|(_, g)| g.opacities.clone()).collect(), 0);
        let labels: Tensor<2> = Tensor::cat(
            layers
                .iter()
                .map(|(l, _)| Tensor::full([l.gaussian_count(), 1], l.layer().label(), &device))
                .collect(),
            0,
        );
        timings.gaussians = start.elapsed().as_secs_f64();
        let start = Instant::now();
        let eye = Tensor::<2>::from_data(
            TensorData::new(camera.center().to_array().to_vec(), [1, 3]),
            &device,
        );
        let dirs = Tensor::cat(
            layers
                .iter()
                .map(|(_, g)| g.canonical_view_dirs(eye.clone()))
                .collect::<Result<Vec<_>>>()?,
            0,
        );
        let own_rgb = |features: Tensor<2>, dirs: Tensor<2>| match &self.color {
            Some(net) => net.forward(
                features,
                dirs,
                cond.pose_code.clone(),
                cond.latent.clone(),
                cond.anneal,
            ),
            None => sh_colors(ShDegree::new(self.config.sh_degree)?, features, dirs),
        };
        let rgb = match (&self.garment_appearance, layers.as_slice()) {
            // A borrowed garment keeps its own colour MLP (features of its own width).
            (Some(garment), [(body, _), (cloth, _)]) => {
                let nb = body.gaussian_count();
                let nc = cloth.gaussian_count();
                Tensor::cat(
                    vec![
                        own_rgb(body.features.val(), dirs.clone().narrow(0, 0, nb))?,
                        garment.rgb(
                            cloth.features.val(),
                            dirs.narrow(0, nb, nc),
                            cond.garment_pose_code.clone(),
                        )?,
                    ],
                    0,
                )
            }
            _ => own_rgb(
                Tensor::cat(layers.iter().map(|(l, _)| l.features.val()).collect(), 0),
                dirs,
            )?,
        };
        timings.color = start.elapsed().as_secs_f64();
        Ok(Gaussians {
            means,
            quats,
            scales,
            opacities,
            features: Tensor::cat(vec![rgb, labels], 1),
        })
    }

    fn splat(
        &self,
        posed: &PosedLayers,
        cond: Conditioning,
        camera: &Camera,
        background: [f32; 3],
        timings: &mut RenderTimings,
    ) -> Result<AvatarRender> {
        if background.iter().any(|b| !b.is_finite()) {
            return Err(Error::invalid("background", "colour must be finite"));
        }
        let g = self.gaussians(posed, cond, camera, timings)?;
        let device = g.means.device();
        let bg = Tensor::from_data(
            TensorData::new(vec![background[0], background[1], background[2], 0.0], [4]),
            &device,
        );
        let start = Instant::now();
        let options = RenderOptions {
            simd: self.config.cpu_simd,
            ..RenderOptions::default()
        };
        let out = splat::render(&g, camera, bg, options)?;
        timings.splat = start.elapsed().as_secs_f64();
        let [h, w, _] = out.features.dims();
        Ok(AvatarRender {
            rgb: out.features.clone().narrow(2, 0, 3),
            alpha: out.alpha,
            label: out.features.narrow(2, 3, 1).reshape([h, w]),
            opacities: g.opacities,
        })
    }

    /// The Gaussians of training frame `t` as the rasterizer sees them (for export), with the
    /// given view for the view-dependent colour.
    pub fn frame_gaussians(&self, t: usize, camera: &Camera, progress: f32) -> Result<Gaussians> {
        self.check_frame(t)?;
        let latent = self.latent(t);
        let posed = self.pose_layers(&self.frames.batch(t)?, latent.clone())?;
        let cond = Conditioning {
            pose_code: self.pose_projection.code_tensor(self.frames.joint_pose(t)?),
            latent,
            anneal: self.config.anneal_weight(progress),
            garment_pose_code: self.garment_frame_code(t)?,
        };
        self.gaussians(&posed, cond, camera, &mut RenderTimings::default())
    }

    /// Geometry regularisers at training frame `t` (module [`super::regularizers`]): Laplacian
    /// and normal consistency of both canonical layers with the frame's non-rigid offsets
    /// (`p + Δp_t`), collision of the posed layers, distance of the body vertices and the
    /// frame's body parameters from their initialisation. Each `[1]`.
    pub fn regularizers(&self, t: usize) -> Result<Regularizers> {
        self.check_frame(t)?;
        let posed = self.pose_layers(&self.frames.batch(t)?, self.latent(t))?;
        self.regularizers_of(t, &posed)
    }

    /// [`Self::regularizers`] of frame `t` posed as `posed`.
    fn regularizers_of(&self, t: usize, posed: &PosedLayers) -> Result<Regularizers> {
        let mut laplacian = self
            .body_geometry
            .laplacian
            .loss(posed.body_canonical.clone() - self.body.initial_vertices.clone())?;
        let mut normal = self
            .body_geometry
            .hinges
            .normal_consistency(&posed.body_canonical, self.body.face_index())?;
        let device = posed.body.device();
        let mut collision = Tensor::zeros([1], &device);
        let mut strain = Tensor::zeros([1], &device);
        if let (Some(layer), Some(geo), Some(canon), Some(cloth)) = (
            &self.clothing,
            &self.clothing_geometry,
            &posed.clothing_canonical,
            &posed.clothing,
        ) {
            laplacian = laplacian
                + geo
                    .laplacian
                    .loss(canon.clone() - layer.initial_vertices.clone())?;
            normal = normal + geo.hinges.normal_consistency(canon, layer.face_index())?;
            if let Some(edges) = &geo.edges {
                strain = edges.loss(cloth.clone())?;
            }
            let body = match self.config.collision_gradient {
                CollisionGradient::Both => posed.body.clone(),
                CollisionGradient::Clothing => posed.body.clone().detach(),
            };
            collision = collision_loss(
                cloth,
                &body,
                &self.body_normals,
                self.config.collision_margin,
                self.config.collision_pairing,
                self.config.collision_power,
            )?;
        }
        let distance = (self.body.vertices.val() - self.body.initial_vertices.clone())
            .powi_scalar(2)
            .sum_dim(1)
            .mean()
            + self.frames.distance(t)?;
        Ok(Regularizers {
            laplacian,
            normal,
            collision,
            distance,
            strain,
        })
    }

    /// The parameter ids of `group`.
    pub fn group_ids(&self, group: ParamGroup) -> Vec<ParamId> {
        let layers = || std::iter::once(&self.body).chain(self.clothing.as_ref());
        match group {
            ParamGroup::Vertices => layers().map(|l| l.vertices.id).collect(),
            ParamGroup::Offsets => layers().map(|l| l.offsets.id).collect(),
            ParamGroup::Scales => layers().map(|l| l.log_scales.id).collect(),
            ParamGroup::Opacity => layers().map(|l| l.opacity_logits.id).collect(),
            ParamGroup::Features => layers().map(|l| l.features.id).collect(),
            ParamGroup::Deformer => param_ids(&self.deformer),
            ParamGroup::Color => self.color.as_ref().map(param_ids).unwrap_or_default(),
            ParamGroup::BodyParams => param_ids(&self.frames),
            ParamGroup::Skinning => self.skinning.iter().map(|s| s.logits.id).collect(),
            ParamGroup::Embedding => self.embedding.iter().map(|e| e.id).collect(),
        }
    }

    /// Gradients of `grads` (from `loss.backward()`) split by parameter group, for per-group
    /// learning rates: `optim.step(lr_group, avatar, grads_group)` for each entry.
    pub fn grouped_grads(&self, grads: &mut Gradients) -> Vec<(ParamGroup, GradientsParams)> {
        ParamGroup::ALL
            .iter()
            .map(|&g| {
                let ids = self.group_ids(g);
                (g, GradientsParams::from_params(grads, self, &ids))
            })
            .collect()
    }

    /// The trained parameters as a Burn record in burnpack bytes (constants such as the
    /// barycentric layout, the body model and the PCA basis are rebuilt by [`Self::new`]).
    pub fn record_bytes(&self) -> Result<Vec<u8>> {
        let bytes = self
            .clone()
            .into_record()
            .into_bytes()
            .map_err(|e| Error::invalid("avatar record", format!("cannot serialise: {e:?}")))?;
        Ok(bytes.to_vec())
    }

    /// [`Self::new`] followed by the record in `bytes` (read from `source`, named in errors): the
    /// avatar exactly as it was saved. A record of a differently shaped avatar (other mesh,
    /// Gaussians per face, network sizes) is an error, never a partial load.
    pub fn from_record_bytes(
        init: &AvatarInit,
        config: &AvatarConfig,
        device: &Device,
        bytes: Vec<u8>,
        source: &std::path::Path,
    ) -> Result<Self> {
        let record =
            burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
                .map_err(|e| {
                    Error::format(
                        source,
                        "record",
                        format!("a burnpack avatar record ({e:?})"),
                    )
                })?;
        Self::new(init, config, device)?
            .try_load_record(record)
            .map_err(|e| {
                Error::format(
                    source,
                    "record",
                    format!("parameters matching this avatar and config ({e:?})"),
                )
            })
    }

    /// Writes [`Self::record_bytes`] to `path` atomically.
    pub fn save_checkpoint(&self, path: &std::path::Path) -> Result<()> {
        crate::io::write_atomic(path, &self.record_bytes()?)
    }

    /// Reads a checkpoint written by [`Self::save_checkpoint`].
    pub fn load_checkpoint(
        init: &AvatarInit,
        config: &AvatarConfig,
        device: &Device,
        path: &std::path::Path,
    ) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_record_bytes(init, config, device, bytes, path)
    }

    /// Each clothing vertex's skinning depth `Σ_j w_vj depth(j)`: its skinning weights averaged
    /// over the joints' depths in the body's kinematic tree (the root 0, its children 1, …), the
    /// measure [`crate::cloth::pins::PinRule::Waist`] tells a waist from a neckline by. `None`
    /// without a clothing layer.
    pub fn clothing_skinning_depth(&self) -> Result<Option<Vec<f32>>> {
        let Some(skinning) = &self.skinning else {
            return Ok(None);
        };
        let depth = crate::body::joint_depths(self.body_model.parents());
        let w = skinning.weights();
        let [v, jn] = w.dims();
        let w = w
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| Error::invalid("clothing skinning weights", format!("{e:?}")))?;
        Ok(Some(
            (0..v)
                .map(|i| (0..jn).map(|j| w[i * jn + j] * depth[j] as f32).sum())
                .collect(),
        ))
    }

    /// Posed body and clothing meshes of training frame `t`.
    pub fn posed_meshes(&self, t: usize) -> Result<PosedMeshes> {
        self.check_frame(t)?;
        let posed = self.pose_layers(&self.frames.batch(t)?, self.latent(t))?;
        self.meshes(posed)
    }

    /// Posed meshes of a novel pose (as [`Self::render_pose`] poses them).
    pub fn posed_meshes_for(&self, pose: &BodyParams) -> Result<PosedMeshes> {
        let batch = self.frames.novel_batch(pose, &self.body_model)?;
        let posed = self.pose_layers(&batch, self.mean_latent())?;
        self.meshes(posed)
    }

    fn meshes(&self, posed: PosedLayers) -> Result<PosedMeshes> {
        let body = Mesh::new(tensor_points(posed.body)?, self.body.faces().to_vec())?;
        let clothing = match (&self.clothing, posed.clothing) {
            (Some(layer), Some(p)) => Some(Mesh::new(tensor_points(p)?, layer.faces().to_vec())?),
            _ => None,
        };
        Ok(PosedMeshes { body, clothing })
    }
}
