//! Dihedral-angle bending (HOOD `bending_energy.py`; research note §4.2).

use super::{dot_rows, rows, unit_rows};
use crate::cloth::garment::GarmentTensors;
use burn::tensor::Tensor;

/// Which dihedral angle a hinge is at rest at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BendingRest {
    /// The rest mesh's own angles (default: reconstructed garments are curved at rest).
    #[default]
    RestMesh,
    /// HOOD's choice: every hinge is flat at rest (θ₀ = 0), so curved rest shapes are penalised.
    Flat,
}

/// Unit face normals `normalize((x1 − x0) × (x2 − x0))` of every face, `[F, 3]`.
pub fn face_normals(garment: &GarmentTensors, x: &Tensor<2>) -> Tensor<2> {
    let [i0, i1, i2] = &garment.face_corners;
    let x0 = rows(x, i0);
    let n = (rows(x, i1) - x0.clone()).cross(rows(x, i2) - x0, 1);
    unit_rows(n)
}

/// Current dihedral angles `θ = atan2(ê·(n0×n1), n0·n1)` of every hinge, `[H, 1]`, and the squared
/// current edge lengths `l²`, `[H, 1]`.
pub fn dihedral_angles(garment: &GarmentTensors, x: &Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    let (sin, cos, l2) = dihedral_sin_cos(garment, x);
    (sin.atan2(cos), l2)
}

/// `(ê·(n0×n1), n0·n1, l²)` per hinge: sine and cosine of the dihedral angle and the squared
/// current edge length, `[H, 1]` each.
fn dihedral_sin_cos(garment: &GarmentTensors, x: &Tensor<2>) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
    let normals = face_normals(garment, x);
    let n0 = rows(&normals, &garment.hinge_faces[0]);
    let n1 = rows(&normals, &garment.hinge_faces[1]);
    let e = rows(x, &garment.hinge_edge[1]) - rows(x, &garment.hinge_edge[0]);
    let l2 = dot_rows(&e, &e);
    let e_hat = e / l2.clone().sqrt();
    let sin = dot_rows(&e_hat, &n0.clone().cross(n1.clone(), 1));
    let cos = dot_rows(&n0, &n1);
    (sin, cos, l2)
}

/// Bending energy `E = Σ_hinges k · l² / (4 (A0 + A1)) · (θ − θ₀)² / 2` with `l` the **current**
/// edge length and `A0, A1` the rest areas of the two faces (exactly HOOD's scale), `θ₀` per
/// [`BendingRest`]. The difference is taken as the angle of the relative rotation,
/// `θ − θ₀ = atan2(sin θ cos θ₀ − cos θ sin θ₀, cos θ cos θ₀ + sin θ sin θ₀)`, so it wraps to
/// (−π, π] instead of jumping by 2π when a hinge folds through ±π; for |θ − θ₀| < π it equals
/// HOOD's plain difference. Returns `[1]`; `bending` is `[1]`.
pub fn bending_energy(
    garment: &GarmentTensors,
    x: &Tensor<2>,
    bending: &Tensor<1>,
    rest: BendingRest,
) -> Tensor<1> {
    if garment.hinge_count() == 0 {
        return bending.clone().zeros_like();
    }
    let (sin, cos, l2) = dihedral_sin_cos(garment, x);
    let dtheta = match rest {
        BendingRest::RestMesh => {
            let (c0, s0) = (
                garment.hinge_rest_cos.clone(),
                garment.hinge_rest_sin.clone(),
            );
            (sin.clone() * c0.clone() - cos.clone() * s0.clone()).atan2(cos * c0 + sin * s0)
        }
        BendingRest::Flat => sin.atan2(cos),
    };
    let per_hinge = l2 / (garment.hinge_area.clone() * 4.0) * dtheta.square() * 0.5;
    bending.clone() * per_hinge.sum()
}
