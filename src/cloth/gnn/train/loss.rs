//! HOOD's self-supervised loss (research note §4): the incremental potential of one
//! implicit-Euler step evaluated at the GNN's predicted positions,
//! `E(x̂(t+1)) = E_stretch + E_bend + E_inertia + E_gravity + E_collision + E_friction`
//! ([`crate::cloth::energy::incremental_potential`], the potential the implicit solver
//! minimises), with `x(t)`, `v(t) = x(t) − x(t−1)` the step's (pin-replaced) state, Δt the step's
//! timestep, and the cloth–body correspondence found at `x(t)` on the body at `t`.

use crate::Result;
use crate::cloth::energy::{
    BodyStep, BodySurface, Correspondence, EnergyTerms, MaterialTensors, PotentialParams,
    incremental_potential, positions_tensor,
};
use crate::cloth::garment::GarmentTensors;
use crate::cloth::gnn::GnnStepOutput;
use crate::geometry::{Mesh, TriangleBvh};
use burn::tensor::{DType, Device};
use glam::{DVec3, Vec3};

/// The body of one step: positions at `t` and `t+1` and its triangles.
#[derive(Debug, Clone, Copy)]
pub struct LossBody<'a> {
    pub y_t: &'a [Vec3],
    pub y_next: &'a [Vec3],
    pub faces: &'a [[u32; 3]],
}

fn f64s(p: &[Vec3]) -> Vec<DVec3> {
    p.iter().map(|q| q.as_dvec3()).collect()
}

/// The correspondence of `x_t` with the body surface at `y_t` (closest points, by a BVH).
pub fn body_correspondence(
    x_t: &[DVec3],
    y_t: &[Vec3],
    faces: &[[u32; 3]],
) -> Result<Correspondence> {
    let mesh = Mesh::new(y_t.to_vec(), faces.to_vec())?;
    let bvh = TriangleBvh::new(&mesh)?;
    let y = f64s(y_t);
    Correspondence::from_bvh(x_t, &bvh, BodySurface::new(&y, faces)?)
}

/// The incremental potential at `out.positions` (differentiable through the network).
pub fn prediction_potential(
    garment: &GarmentTensors,
    material: &MaterialTensors,
    out: &GnnStepOutput,
    body: Option<LossBody<'_>>,
    params: &PotentialParams,
    device: &Device,
) -> Result<EnergyTerms> {
    let x_t = f64s(&out.features.cloth_pos);
    let prev = f64s(&out.features.cloth_prev);
    let v_t: Vec<DVec3> = x_t.iter().zip(&prev).map(|(a, b)| *a - *b).collect();
    let dtype = DType::F32;
    let xt = positions_tensor(&x_t, device, dtype);
    let vt = positions_tensor(&v_t, device, dtype);
    match body {
        Some(b) if !b.faces.is_empty() => {
            let corr = body_correspondence(&x_t, b.y_t, b.faces)?;
            let contact = corr.tensors(b.faces, params.friction.radius, device, dtype)?;
            let step = BodyStep {
                y_t: positions_tensor(&f64s(b.y_t), device, dtype),
                y_next: positions_tensor(&f64s(b.y_next), device, dtype),
                contact: &contact,
            };
            Ok(incremental_potential(
                garment,
                material,
                &out.positions,
                &xt,
                &vt,
                Some(&step),
                params,
            ))
        }
        _ => Ok(incremental_potential(
            garment,
            material,
            &out.positions,
            &xt,
            &vt,
            None,
            params,
        )),
    }
}
