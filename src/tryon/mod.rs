//! Virtual try-on (PICA §4, "Applications"): one avatar's garment on another avatar's body.
//!
//! Body and clothing are separate layers, so the garment avatar's clothing mesh, with its
//! mesh-aligned Gaussians and colour MLP, can be moved onto the wearer's body and driven by the
//! wearer's motion. [`dress`] fits the garment to the wearer and returns an ordinary [`Avatar`]
//! ([`Avatar::wearing`]) that renders, animates (LBS, the implicit solver, the cloth GNN) and
//! exports like a trained one.
//!
//! **The fit**, in the rest pose (zero rotations and translation, each avatar's trained β, the
//! non-rigid offsets at the mean latent: [`Avatar::rest_meshes`]):
//! 1. *Transfer through the shared body topology.* Each garment vertex `x` is matched to the
//!    closest point `q = Σ b_k g_{f,k}` of the garment avatar's body `G` (face `f`, barycentrics
//!    `b`), and its offset `o = x − q` is written in that face's GaMeS frame `R_G(f)` (normal, edge
//!    direction, their cross product: [`face_frame`]). On the wearer's body `W` the same face gives
//!    `x' = Σ b_k w_{f,k} + R_W(f) R_G(f)ᵀ o`: the garment keeps its distance from the skin and
//!    turns with the surface, so a wider body widens a tight top and a taller one lengthens the
//!    skirt's waist-to-hip span. Both avatars must be on the same body model (same joints,
//!    vertices and faces); otherwise there is no correspondence and [`dress`] refuses.
//! 2. *Optional smoothing* (`smoothing` steps, default none). The closest point jumps between
//!    faces across creases (between the legs, at the armpits), where the transfer displacement
//!    `x' − x` can jump too; `d_v ← ½ d_v + ½ mean_{u∼v} d_u` over the garment's edges smooths
//!    it (the displacement, not the positions, so the garment's own folds survive). It is off by
//!    default because on a curved garment it also shrinks the displacement: neighbouring radial
//!    pushes average to a shorter vector (10 steps on a 100-vertex tube lost 16 % of a 4.5 cm
//!    widening).
//! 3. *Collision resolve.* The wearer's body may still cut through the garment (a larger body
//!    under a tight top). Each iteration finds every garment vertex with signed distance
//!    `s < margin` to `W` (closest point, outward interpolated vertex normal `n`), moves it by
//!    `(margin − s) n`, and moves each untouched neighbour of a moved vertex by half the mean of
//!    its moved neighbours' pushes, so the garment is pushed out as a sheet rather than spiked.
//!    It stops when no vertex is closer than `margin / 2`, or after `max_iterations`.
//! 4. *Skinning* is re-derived from the wearer's body ([`ClothSkinning::with_transfer`] with the
//!    wearer's skinning settings, as training initialises it), looked up on the wearer's rest
//!    body `W` rather than the body model's unshaped template, since that is where the garment
//!    now sits.
//!
//! 5. *The body the wearer's own garment hid* was never seen in training, so its Gaussians
//!    carry untrained colours that the new garment may not cover (a top's wearer in a skirt shows
//!    its belly). With `inpaint` (the default), every body face hidden under the wearer's own
//!    clothing layer — the ray from the face centre along its outward normal meets that garment
//!    within `reach` in the rest pose — takes the features and opacities of the nearest visible
//!    body face, breadth-first over shared edges ([`covered_faces`], [`nearest_visible_faces`]).
//!
//! [`FitReport`] counts the garment vertices inside `W` (signed distance to the closest face
//! below 0, the measure of `pica eval`'s "clothing inside the body") after the transfer and after
//! the resolve.

use crate::avatar::{Avatar, ClothSkinning, SkinningConfig};
use crate::body::BodyModel;
pub use crate::cloth::eval::inside_fraction;
use crate::geometry::{Mesh, TriangleBvh, face_frame, vertex_vertex_adjacency};
use crate::{Error, Result};
use glam::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

/// Settings of [`dress`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TryOnConfig {
    /// Clearance the resolve leaves between garment and body, m.
    pub margin: f32,
    /// Jacobi smoothing steps of the transfer displacement (module doc; 0 = none).
    pub smoothing: usize,
    /// Collision-resolve iterations at most.
    pub max_iterations: usize,
    /// How the wearer's skinning weights are carried to the garment (`None`: the wearer's own
    /// `avatar.skinning` settings).
    pub skinning: Option<SkinningConfig>,
    /// Give the body faces under the wearer's own garment the look of the nearest visible ones
    /// (module doc, step 5).
    pub inpaint: bool,
    /// How far above a body face its own garment counts as hiding it, m.
    pub reach: f32,
}

impl Default for TryOnConfig {
    fn default() -> Self {
        Self {
            margin: 0.004,
            smoothing: 0,
            max_iterations: 100,
            skinning: None,
            inpaint: true,
            reach: 0.3,
        }
    }
}

impl TryOnConfig {
    fn check(&self) -> Result<()> {
        if !(self.margin.is_finite() && self.margin >= 0.0 && self.margin < 0.1) {
            return Err(Error::invalid(
                "try-on margin",
                format!("a clearance in [0, 0.1) m, got {}", self.margin),
            ));
        }
        Ok(())
    }
}

/// What [`dress`] did, for `tryon.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    pub garment_vertices: usize,
    /// Fraction of garment vertices inside the wearer's rest body right after the transfer.
    pub inside_after_transfer: f64,
    /// … after the collision resolve (the fitted garment).
    pub inside_after_resolve: f64,
    /// Fraction of garment vertices inside the garment avatar's own rest body (for reference).
    pub inside_on_source: f64,
    pub resolve_iterations: usize,
    /// Mean and largest distance each vertex moved in the transfer, m.
    pub transfer_mean: f64,
    pub transfer_max: f64,
    /// Mean (over all vertices) and largest distance moved by the resolve, m.
    pub resolve_mean: f64,
    pub resolve_max: f64,
    /// Body faces hidden under the wearer's own garment that took a visible face's look.
    pub inpainted_body_faces: usize,
}

/// A fitted garment on its wearer.
#[derive(Debug, Clone)]
pub struct TryOn {
    /// The wearer wearing the garment ([`Avatar::wearing`]).
    pub avatar: Avatar,
    /// The fitted garment in the wearer's rest space.
    pub garment: Mesh,
    pub report: FitReport,
}

/// Puts `garment`'s clothing layer on `wearer` (module doc). `wearer_body` is the wearer's body
/// model (the skinning weights come from it). Errors: no clothing layer on `garment`, the two
/// avatars on different body models, a wearer body model that is not the avatar's, bad settings.
pub fn dress(
    wearer: &Avatar,
    wearer_body: &BodyModel,
    garment: &Avatar,
    config: &TryOnConfig,
) -> Result<TryOn> {
    config.check()?;
    if garment.clothing.is_none() {
        return Err(Error::invalid(
            "try-on garment",
            "the garment avatar has no clothing layer (it was trained with data.clothing = \"none\")",
        ));
    }
    wearer.check_same_body(garment)?;
    if wearer_body.vertex_count() != wearer.body.vertex_count()
        || wearer_body.joint_count() != wearer.body_tensors().joint_count()
    {
        return Err(Error::invalid(
            "try-on wearer body model",
            format!(
                "{} vertices / {} joints, the wearer avatar has {} / {}",
                wearer_body.vertex_count(),
                wearer_body.joint_count(),
                wearer.body.vertex_count(),
                wearer.body_tensors().joint_count()
            ),
        ));
    }
    let source = garment.rest_meshes()?;
    let source_body = source.body;
    let cloth = source
        .clothing
        .ok_or_else(|| Error::invalid("try-on garment", "its rest pose has no clothing"))?;
    let wearer_rest = wearer.rest_meshes()?;
    let target_body = wearer_rest.body;

    let transferred = transfer(&cloth, &source_body, &target_body)?;
    let adjacency = vertex_vertex_adjacency(&cloth);
    let mut displacement: Vec<Vec3> = transferred
        .iter()
        .zip(&cloth.positions)
        .map(|(a, b)| *a - *b)
        .collect();
    for _ in 0..config.smoothing {
        displacement = (0..displacement.len())
            .map(|v| {
                let row = adjacency.row(v);
                if row.is_empty() {
                    return displacement[v];
                }
                let mean = row
                    .iter()
                    .fold(Vec3::ZERO, |acc, &u| acc + displacement[u as usize])
                    / row.len() as f32;
                0.5 * displacement[v] + 0.5 * mean
            })
            .collect();
    }
    let moved: Vec<Vec3> = cloth
        .positions
        .iter()
        .zip(&displacement)
        .map(|(p, d)| *p + *d)
        .collect();
    let inside_on_source = inside_fraction(&cloth.positions, &source_body)?;
    let inside_after_transfer = inside_fraction(&moved, &target_body)?;
    let (fitted, resolve_iterations) = resolve_collisions(
        &moved,
        &adjacency,
        &target_body,
        config.margin,
        config.max_iterations,
    )?;
    let inside_after_resolve = inside_fraction(&fitted, &target_body)?;
    let dist = |a: &[Vec3], b: &[Vec3]| -> (f64, f64) {
        let d: Vec<f64> = a
            .iter()
            .zip(b)
            .map(|(p, q)| (*p - *q).length() as f64)
            .collect();
        let n = d.len().max(1) as f64;
        (
            d.iter().sum::<f64>() / n,
            d.iter().copied().fold(0.0, f64::max),
        )
    };
    let (transfer_mean, transfer_max) = dist(&moved, &cloth.positions);
    let (resolve_mean, resolve_max) = dist(&fitted, &moved);
    let garment_mesh = cloth.with_positions(fitted)?;
    let skinning_config = config.skinning.unwrap_or(wearer.config().skinning);
    // The weights are carried from the wearer's rest body as the garment was fitted to it (its
    // trained shape and non-rigid offsets), not from the unshaped template.
    let mut rest_body = wearer_body.clone();
    rest_body.v_template =
        ndarray::Array2::from_shape_fn((target_body.vertex_count(), 3), |(v, k)| {
            target_body.positions[v][k]
        });
    let skinning = ClothSkinning::with_transfer(
        &garment_mesh,
        &rest_body,
        &skinning_config,
        &wearer.body.initial_vertices.device(),
    )?;
    let mut avatar = wearer.wearing(garment, &garment_mesh.positions, skinning)?;
    let mut inpainted_body_faces = 0;
    if let (true, Some(own)) = (config.inpaint, &wearer_rest.clothing) {
        let covered = covered_faces(&target_body, own, config.reach);
        inpainted_body_faces = covered.iter().filter(|&&c| c).count();
        let source = nearest_visible_faces(&target_body, &covered);
        avatar.body = avatar.body.with_face_appearance_from(&source)?;
    }
    Ok(TryOn {
        avatar,
        report: FitReport {
            garment_vertices: garment_mesh.vertex_count(),
            inside_after_transfer,
            inside_after_resolve,
            inside_on_source,
            resolve_iterations,
            transfer_mean,
            transfer_max,
            resolve_mean,
            resolve_max,
            inpainted_body_faces,
        },
        garment: garment_mesh,
    })
}

/// Step 1 of the module doc: each vertex of `garment` carried from `source` to `target`, two
/// meshes of one topology (same vertex count and faces).
pub fn transfer(garment: &Mesh, source: &Mesh, target: &Mesh) -> Result<Vec<Vec3>> {
    if source.faces != target.faces || source.vertex_count() != target.vertex_count() {
        return Err(Error::invalid(
            "try-on bodies",
            format!(
                "the source body ({} vertices, {} faces) and the target body ({} vertices, {} \
                 faces) do not share a topology",
                source.vertex_count(),
                source.face_count(),
                target.vertex_count(),
                target.face_count()
            ),
        ));
    }
    let bvh = TriangleBvh::new(source)?;
    let closest = bvh.closest_points(&garment.positions)?;
    let frame = |m: &Mesh, f: usize| -> Mat3 {
        let [a, b, c] = m.triangle(f);
        face_frame(a, b, c).rotation
    };
    Ok(garment
        .positions
        .iter()
        .zip(&closest)
        .map(|(&x, cp)| {
            let f = cp.face as usize;
            let on_target = cp.interpolate(&target.faces, &target.positions);
            let local = frame(source, f).transpose() * (x - cp.point);
            on_target + frame(target, f) * local
        })
        .collect())
}

/// Step 3 of the module doc: returns the resolved positions and the iterations used.
pub fn resolve_collisions(
    start: &[Vec3],
    adjacency: &crate::geometry::Csr,
    body: &Mesh,
    margin: f32,
    max_iterations: usize,
) -> Result<(Vec<Vec3>, usize)> {
    let bvh = TriangleBvh::new(body)?;
    let normals = body.vertex_normals();
    let mut x = start.to_vec();
    for it in 0..max_iterations {
        let closest = bvh.closest_points(&x)?;
        let signed: Vec<f32> = x
            .iter()
            .zip(&closest)
            .map(|(&p, cp)| cp.signed_distance(p, &body.faces, &normals))
            .collect();
        if signed.iter().all(|&s| s >= 0.5 * margin) {
            return Ok((x, it));
        }
        let push: Vec<Vec3> = signed
            .iter()
            .zip(&closest)
            .map(|(&s, cp)| {
                if s < margin {
                    (margin - s) * cp.interpolate(&body.faces, &normals).normalize_or_zero()
                } else {
                    Vec3::ZERO
                }
            })
            .collect();
        for v in 0..x.len() {
            if push[v] != Vec3::ZERO {
                x[v] += push[v];
                continue;
            }
            let pushed: Vec<Vec3> = adjacency
                .row(v)
                .iter()
                .map(|&u| push[u as usize])
                .filter(|p| *p != Vec3::ZERO)
                .collect();
            if !pushed.is_empty() {
                x[v] += 0.5 * pushed.iter().copied().sum::<Vec3>() / pushed.len() as f32;
            }
        }
    }
    Ok((x, max_iterations))
}

/// Body faces hidden under `garment`: the ray from the face centre along its outward unit normal
/// meets a garment triangle within `reach` (Möller–Trumbore, both faces of the triangle).
pub fn covered_faces(body: &Mesh, garment: &Mesh, reach: f32) -> Vec<bool> {
    use rayon::prelude::*;
    let normals = body.face_normals();
    let triangles: Vec<[Vec3; 3]> = (0..garment.face_count())
        .map(|f| garment.triangle(f))
        .collect();
    (0..body.face_count())
        .into_par_iter()
        .map(|f| {
            let [a, b, c] = body.triangle(f);
            let origin = (a + b + c) / 3.0;
            let dir = normals[f];
            dir != Vec3::ZERO
                && triangles
                    .iter()
                    .any(|t| ray_hit(origin, dir, t).is_some_and(|d| d > 0.0 && d <= reach))
        })
        .collect()
}

/// Distance along the unit `dir` from `origin` to triangle `t`, if the ray meets it.
fn ray_hit(origin: Vec3, dir: Vec3, t: &[Vec3; 3]) -> Option<f32> {
    let e1 = t[1] - t[0];
    let e2 = t[2] - t[0];
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - t[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = dir.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some(e2.dot(q) * inv)
}

/// For each face: itself when not `covered`, else the nearest uncovered face in breadth-first
/// order over faces sharing an edge (ties broken in a fixed order); a covered face with no uncovered
/// face in its component keeps itself.
pub fn nearest_visible_faces(mesh: &Mesh, covered: &[bool]) -> Vec<usize> {
    let adjacency = crate::geometry::face_adjacency(mesh);
    let n = mesh.face_count();
    let mut source: Vec<Option<usize>> = (0..n).map(|f| (!covered[f]).then_some(f)).collect();
    let mut frontier: Vec<usize> = (0..n).filter(|&f| source[f].is_some()).collect();
    while !frontier.is_empty() {
        let mut next = Vec::new();
        for &f in &frontier {
            for &g in adjacency.row(f) {
                let g = g as usize;
                if source[g].is_none() {
                    source[g] = source[f];
                    next.push(g);
                }
            }
        }
        frontier = next;
    }
    source
        .iter()
        .enumerate()
        .map(|(f, s)| s.unwrap_or(f))
        .collect()
}
