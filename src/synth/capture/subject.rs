//! The synthetic subject: the body model (optionally decimated), its skin-and-underwear
//! appearance, and the garment with its textured rest mesh.
//!
//! Body decimation: quadric edge collapse ([`crate::geometry::decimate`]) to about the requested
//! face count (a closed genus-0 surface has `F = 2V − 4`), then skin weights and shape
//! directions are transferred from the full body by closest point and barycentric
//! interpolation, and the joint regressor is rebuilt so that it reproduces the full body's rest
//! joints exactly ([`convex_vertex_combination`]), so the skeleton and the `smpl_params.npz`
//! layout are unchanged.
//!
//! Body shape (`subject.betas`): the decimated model keeps its shape space and is written and
//! posed as it is, with the subject's betas in every frame; the rest geometry the generator
//! builds on (texture layout, procedural garments, the motions' skeleton) comes from the model
//! re-centred on the betas ([`BodyModel::shaped`]: template `v_template + Σ_s β_s S_s`, rest
//! joints regressed from it). An OBJ garment, given around the unshaped template, is moved
//! with the body's shape offsets at its closest template points ([`garment_on_shape`]).
//!
//! Body appearance: the body has no UVs. Every face corner gets a cylindrical UV from its
//! **rest-pose** position on the shaped body, `u = atan2(x − x̄, z − z̄)/2π + ½` about the
//! vertical axis through the rest centre (seam-corrected per face), `v = 1 − (y − y_min)/(y_max − y_min)`; the UVs are
//! carried by the vertices, so the texture follows the skin as it moves. The texture is skin
//! (blotches and pores, [`skin_texture`]) with an underwear band over the rest heights from
//! 12 cm below the hip joints to 6 cm above the pelvis joint, striped so it is not flat.

use super::config::{GarmentConfig, GarmentKind, SubjectConfig};
use super::flared::flared_skirt;
use super::top::sleeveless_top;
use crate::body::BodyModel;
use crate::body::makehuman::surface::{convex_vertex_combination, interpolate_row};
use crate::geometry::decimate::decimate;
use crate::geometry::{Mesh, ObjMesh, TriangleBvh, read_obj};
use crate::synth::motion::rig::{Role, Skeleton};
use crate::synth::texture::{Texture, fractal_noise, garment_texture, skin_texture};
use crate::{Error, Result};
use glam::{DVec3, Vec2, Vec3};
use ndarray::{Array2, Array3};
use std::f32::consts::TAU;
use std::path::Path;

/// Seeds of the procedural textures (fixed: appearance is part of the dataset, not the noise).
const SKIN_SEED: u32 = 11;
const GARMENT_SEED: u32 = 23;

/// The body, decimated as configured, with per-face corner UVs and its texture.
#[derive(Debug, Clone)]
pub struct BodyAppearance {
    pub uvs: Vec<[Vec2; 3]>,
    pub texture: Texture,
}

/// The garment: rest mesh (vertex order = the simulated cloth's), per-face corner UVs, texture.
#[derive(Debug, Clone)]
pub struct GarmentAsset {
    pub obj: ObjMesh,
    pub uvs: Vec<[Vec2; 3]>,
    pub texture: Texture,
}

/// Everything the generator needs about the subject.
#[derive(Debug, Clone)]
pub struct Subject {
    /// The body model (decimated as configured) with its shape space: what is written as
    /// `body_model.npz` and posed, with [`Subject::betas`], in every frame.
    pub body: BodyModel,
    /// The subject's shape coefficients, one per shape direction of [`Subject::body`]
    /// (`subject.betas` padded with zeros).
    pub betas: Vec<f32>,
    /// [`Subject::body`] re-centred on [`Subject::betas`] ([`BodyModel::shaped`]): its
    /// template is the subject's shaped rest body, its rest joints the shaped skeleton. The
    /// garment, the texture layout and the motions are built on it.
    pub shaped: BodyModel,
    /// Faces of the body model as loaded, before decimation.
    pub source_faces: usize,
    pub body_look: BodyAppearance,
    pub garment: GarmentAsset,
}

impl Subject {
    /// Loads and prepares the subject of `config`.
    pub fn build(config: &SubjectConfig, garment: &GarmentConfig) -> Result<Self> {
        let model = BodyModel::load_npz(crate::io::resolve_asset(&config.body))?;
        let source_faces = model.faces.len();
        let betas = subject_betas(&config.betas, &model)?;
        let body = if config.body_faces > 0 && config.body_faces < source_faces {
            decimate_body(&model, config.body_faces)?
        } else {
            model
        };
        let shaped = body.shaped(&betas)?;
        let body_look = body_appearance(&shaped, config)?;
        let obj = match garment.kind {
            GarmentKind::Obj => {
                let obj = read_obj(&crate::io::resolve_asset(&garment.path))?;
                garment_on_shape(obj, &body, &betas)?
            }
            GarmentKind::Flared => flared_skirt(&shaped, garment)?,
            GarmentKind::Top => sleeveless_top(&shaped, garment)?,
        };
        let garment = textured_garment(obj, &garment.path, garment, config.texture_size)?;
        Ok(Self {
            body,
            betas,
            shaped,
            source_faces,
            body_look,
            garment,
        })
    }
}

/// `subject.betas` checked against `model` (finite, at most one per shape direction) and
/// padded with zeros to the model's shape directions.
pub fn subject_betas(betas: &[f32], model: &BodyModel) -> Result<Vec<f32>> {
    let ns = model.num_betas();
    if betas.len() > ns {
        return Err(Error::invalid(
            "subject.betas",
            format!(
                "a list of at most {ns} shape coefficients (the body model has {ns} shape \
                 directions), got {}",
                betas.len()
            ),
        ));
    }
    if let Some(i) = betas.iter().position(|b| !b.is_finite()) {
        return Err(Error::invalid(
            "subject.betas",
            format!(
                "a list of finite shape coefficients, got {} at index {i}",
                betas[i]
            ),
        ));
    }
    let mut out = betas.to_vec();
    out.resize(ns, 0.0);
    Ok(out)
}

/// A garment given in the rest space of `body`'s template (β = 0) moved onto the shaped rest
/// body of `betas`: every vertex is displaced by the shape offset `Σ_s β_s S_s` interpolated
/// (barycentrically) at its closest point on the template, so it keeps its place over the
/// skin (to first order, its gap to the body) as the body changes shape. Zero `betas` leave
/// the garment untouched.
pub fn garment_on_shape(mut obj: ObjMesh, body: &BodyModel, betas: &[f32]) -> Result<ObjMesh> {
    if betas.iter().all(|&b| b == 0.0) {
        return Ok(obj);
    }
    let offsets = body.shape_offsets(betas)?;
    let offsets: Vec<Vec3> = offsets
        .rows()
        .into_iter()
        .map(|r| Vec3::new(r[0], r[1], r[2]))
        .collect();
    let template = body.template_mesh();
    let tree = TriangleBvh::new(&template)?;
    for (v, p) in obj.mesh.positions.iter_mut().enumerate() {
        let at = tree
            .closest_point(*p)
            .ok_or_else(|| Error::invalid("garment", format!("vertex {v} is not finite ({p})")))?;
        *p += at.interpolate(&template.faces, &offsets);
    }
    Ok(obj)
}

/// A copy of `model` decimated to about `target_faces` faces (see the module docs).
pub fn decimate_body(model: &BodyModel, target_faces: usize) -> Result<BodyModel> {
    let full = model.template_mesh();
    let target_vertices = (target_faces / 2 + 2).max(4);
    let dec = decimate(&full, target_vertices, |_| {})?;
    let mesh = dec.mesh;
    let nj = model.joint_count();
    let ns = model.num_betas();
    let ne = model.num_expressions();
    let width = nj + 3 * (ns + ne);
    let nv = full.vertex_count();
    let mut src = vec![0.0f32; nv * width];
    for v in 0..nv {
        let row = &mut src[v * width..(v + 1) * width];
        for (r, w) in row[..nj].iter_mut().zip(model.weights.row(v)) {
            *r = *w;
        }
        for k in 0..3 {
            for s in 0..ns {
                row[nj + 3 * s + k] = model.shapedirs[[v, k, s]];
            }
            for e in 0..ne {
                row[nj + 3 * (ns + e) + k] = model.exprdirs[[v, k, e]];
            }
        }
    }
    let tree = TriangleBvh::new(&full)?;
    let nvd = mesh.vertex_count();
    let mut weights = Array2::<f32>::zeros((nvd, nj));
    let mut shapedirs = Array3::<f32>::zeros((nvd, 3, ns));
    let mut exprdirs = Array3::<f32>::zeros((nvd, 3, ne));
    let mut row = vec![0.0f32; width];
    for (v, p) in mesh.positions.iter().enumerate() {
        let at = tree.closest_point(*p).ok_or_else(|| {
            Error::invalid("body decimation", format!("vertex {v} is not finite"))
        })?;
        interpolate_row(&full, &src, width, &at, &mut row);
        let sum: f32 = row[..nj].iter().sum();
        for j in 0..nj {
            weights[[v, j]] = row[j] / sum;
        }
        for k in 0..3 {
            for s in 0..ns {
                shapedirs[[v, k, s]] = row[nj + 3 * s + k];
            }
            for e in 0..ne {
                exprdirs[[v, k, e]] = row[nj + 3 * (ns + e) + k];
            }
        }
    }
    // Joint regressor: the full body's rest joints as convex combinations of the new vertices.
    let rest = model.rest_joints();
    let dec_tree = TriangleBvh::new(&mesh)?;
    let mut j_regressor = Array2::<f32>::zeros((nj, nvd));
    for j in 0..nj {
        let p = DVec3::new(
            rest[[j, 0]] as f64,
            rest[[j, 1]] as f64,
            rest[[j, 2]] as f64,
        );
        for (v, w) in convex_vertex_combination(&mesh, &dec_tree, p).weights {
            j_regressor[[j, v as usize]] += w as f32;
        }
    }
    let v_template = Array2::from_shape_fn((nvd, 3), |(v, k)| mesh.positions[v][k]);
    let body = BodyModel {
        v_template,
        faces: mesh.faces.clone(),
        shapedirs,
        exprdirs,
        posedirs: None,
        j_regressor,
        weights,
        parents: model.parents.clone(),
        joint_names: model.joint_names.clone(),
    };
    if model.posedirs.is_some() {
        tracing::warn!("body decimation drops the model's pose correctives (posedirs)");
    }
    body.validate(Path::new("<decimated body>"))?;
    Ok(body)
}

/// Cylindrical rest-pose UVs and the skin + underwear texture (module docs).
pub fn body_appearance(body: &BodyModel, config: &SubjectConfig) -> Result<BodyAppearance> {
    let pts: Vec<Vec3> = body
        .v_template
        .rows()
        .into_iter()
        .map(|r| Vec3::new(r[0], r[1], r[2]))
        .collect();
    let (lo, hi) = pts
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| {
            (a.min(p.y), b.max(p.y))
        });
    let centre = pts.iter().copied().sum::<Vec3>() / pts.len().max(1) as f32;
    let span = (hi - lo).max(1e-6);
    let uv = |p: Vec3| {
        Vec2::new(
            (p.x - centre.x).atan2(p.z - centre.z) / TAU + 0.5,
            1.0 - (p.y - lo) / span,
        )
    };
    let uvs = body
        .faces
        .iter()
        .map(|f| {
            let mut c = f.map(|i| uv(pts[i as usize]));
            for k in 1..3 {
                if c[k].x - c[0].x > 0.5 {
                    c[k].x -= 1.0;
                } else if c[0].x - c[k].x > 0.5 {
                    c[k].x += 1.0;
                }
            }
            c
        })
        .collect();
    // Underwear band in texture v (rest heights from the skeleton).
    let skel = Skeleton::resolve(body)?;
    let hips = 0.5 * (skel.rest(Role::LeftHip).y + skel.rest(Role::RightHip).y) as f32;
    let pelvis = skel.rest(Role::Pelvis).y as f32;
    let band_lo = hips.min(pelvis) - 0.12;
    let band_hi = hips.max(pelvis) + 0.06;
    let v_of = |y: f32| 1.0 - (y - lo) / span;
    let (v_top, v_bottom) = (v_of(band_hi), v_of(band_lo));
    let skin = skin_texture(config.texture_size, Vec3::from(config.skin), SKIN_SEED);
    let under = Vec3::from(config.underwear);
    let texture = Texture::from_fn(config.texture_size, config.texture_size, |u, v| {
        if (v_top..=v_bottom).contains(&v) {
            let stripe = ((u * 48.0).fract() < 0.5) as i32 as f32;
            let n = fractal_noise(Vec2::new(u, v) * 32.0, SKIN_SEED ^ 0x77);
            // A light waistband along the band's top edge.
            if v - v_top < 0.012 {
                return Vec3::splat(0.85) * (0.9 + 0.1 * n);
            }
            under * (0.8 + 0.25 * stripe) * (0.85 + 0.3 * n)
        } else {
            skin.sample(Vec2::new(u, v))
        }
    });
    Ok(BodyAppearance { uvs, texture })
}

/// The garment mesh (with UVs; `path` names it in errors) and its texture.
pub fn textured_garment(
    obj: ObjMesh,
    path: &Path,
    config: &GarmentConfig,
    texture_size: usize,
) -> Result<GarmentAsset> {
    if obj.mesh.faces.is_empty() {
        return Err(Error::format(path, "f", "at least one triangle face"));
    }
    let uv = obj.uvs.as_ref().ok_or_else(|| {
        Error::format(
            path,
            "vt",
            "texture coordinates on every face (`f v/vt …`): the garment texture needs UVs",
        )
    })?;
    let uvs = uv
        .faces
        .iter()
        .map(|f| f.map(|i| uv.coords[i as usize]))
        .collect();
    let texture = garment_texture(
        texture_size,
        Vec3::from(config.base),
        Vec3::from(config.accent),
        GARMENT_SEED,
    );
    Ok(GarmentAsset { obj, uvs, texture })
}

/// The garment's rest mesh as a plain [`Mesh`].
impl GarmentAsset {
    pub fn rest(&self) -> &Mesh {
        &self.obj.mesh
    }
}
