//! A procedural flared skirt fitted to the body's rest shape: a loose alternative to the tight
//! CC0 helper skirt (which cannot follow a walking stride without large stretch).
//!
//! The skirt is a fitted tube ([`super::tube`]) of `rows + 1` rings × `segments` vertices,
//! open at the waist and the hem, around the vertical axis through the centre `(x̄, z̄)` of the pelvis-and-leg body vertices
//! near the waist. Ring `k` sits at `y_k = y_top − (k/rows)(y_top − y_hem)` with
//! `y_top = y_hips + waist_above_hips` and `y_hem = y_hips − hem · (y_hips − y_knees)` (joint
//! heights of the rest skeleton). Its radius at angle `θ` is
//! `r_k(θ) = max_{y ∈ [y_k, y_top]} ρ(θ, y) + clearance + flare · k/rows`, where `ρ(θ, y)` is the
//! largest horizontal distance from the axis of the lower-body surface (faces whose vertices
//! are weighted ≥ ½ to the pelvis, spine and legs, so arms and hands are left out; sampled at
//! vertices, edge midpoints and centroids) within the angular sector of `θ` and 2 cm of `y`
//! (a sector no sample reaches takes its nearest reached neighbours' value): the skirt clears the hips at rest, hangs straight past them and flares to the hem.
//! Quads are split along alternating diagonals; faces are wound with outward normals; UVs are
//! `(a/segments, k/rows)` with a seam column at `u = 1`.

use super::config::GarmentConfig;
use super::tube::{TubeShape, fitted_tube, surface_samples};
use crate::body::BodyModel;
use crate::geometry::ObjMesh;
use crate::synth::motion::rig::{Role, Skeleton};
use crate::{Error, Result};

/// Builds the flared skirt of `config` for `body` (module docs), fitted to its template and rest
/// joints: pass the subject's shaped model ([`BodyModel::shaped`]) for a shaped body.
pub fn flared_skirt(body: &BodyModel, config: &GarmentConfig) -> Result<ObjMesh> {
    let skel = Skeleton::resolve(body)?;
    let hips = 0.5 * (skel.rest(Role::LeftHip).y + skel.rest(Role::RightHip).y) as f32;
    let knees = 0.5 * (skel.rest(Role::LeftKnee).y + skel.rest(Role::RightKnee).y) as f32;
    let top = hips + config.waist_above_hips as f32;
    let hem = hips - config.hem as f32 * (hips - knees);
    if top.partial_cmp(&hem) != Some(std::cmp::Ordering::Greater) {
        return Err(Error::invalid(
            "flared skirt",
            format!("the waist ({top:.3} m) must lie above the hem ({hem:.3} m)"),
        ));
    }
    let lower = [
        Role::Pelvis,
        Role::Spine1,
        Role::LeftHip,
        Role::RightHip,
        Role::LeftKnee,
        Role::RightKnee,
    ]
    .map(|r| skel.joint(r));
    let is_lower: Vec<bool> = (0..body.vertex_count())
        .map(|v| lower.iter().map(|&j| body.weights[[v, j]]).sum::<f32>() >= 0.5)
        .collect();
    let shape = TubeShape::for_garment(config, top, hem, config.flare);
    fitted_tube(
        surface_samples(body, &is_lower),
        &shape,
        "flared skirt",
        "pelvis or leg vertices",
        "waist",
        "flared-skirt",
    )
}
