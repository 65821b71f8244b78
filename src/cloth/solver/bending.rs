//! Dihedral bending energy of one hinge (HOOD `bending_energy.py`, research note §4.2), with the
//! rest angle taken from the rest mesh (ContourCraft's `bending_energy_restangles.py`) or zero:
//!
//! `θ = atan2(ê·(n̂0×n̂1), n̂0·n̂1)`, `E = k l² / (4(A0+A1)) · (θ−θ̄)²/2`, with the current edge
//! length `l`, the rest face areas `A0, A1` and the bending stiffness `k`. Writing
//! `E = c r²` with `c = k / (8(A0+A1))` and the residual `r = l (θ − θ̄)`, the gradient is
//! `2 c r ∇r` and the Hessian used by the solver is the Gauss–Newton term `2 c ∇r ∇rᵀ` (PSD; it
//! drops `2 c r ∇²r`, exact at `θ = θ̄`). `∇θ` is the closed form of Bridson et al. 2003:
//! `∂θ/∂o_i = −|e| N_i/|N_i|²`, `∂θ/∂e0 = −Σ (1−α_i) ∂θ/∂o_i`, `∂θ/∂e1 = −Σ α_i ∂θ/∂o_i`, with
//! `α_i` the projection parameter of `o_i` on the edge.

// Index loops mirror the element equations (vertex v, axis a, column k).
#![allow(clippy::needless_range_loop)]

use super::topology::Hinge;
use glam::DVec3;

/// Rest data of one hinge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HingeRest {
    pub vertices: [usize; 4],
    /// `θ̄`, radians.
    pub rest_angle: f64,
    /// `1 / (8 (A0 + A1))` from the rest face areas.
    pub area_factor: f64,
}

impl HingeRest {
    /// The rest data of `hinge` on the rest mesh; `flat` sets `θ̄ = 0` (HOOD's choice).
    pub fn new(hinge: &Hinge, rest: &[DVec3], face_areas: &[f64], flat: bool) -> Self {
        let x = hinge.vertices.map(|v| rest[v]);
        let a = face_areas[hinge.faces[0]] + face_areas[hinge.faces[1]];
        Self {
            vertices: hinge.vertices,
            rest_angle: if flat { 0.0 } else { angle(&x) },
            area_factor: 1.0 / (8.0 * a.max(1e-14)),
        }
    }
}

/// The unnormalised face normals `N0 = e×(o0−e0)`, `N1 = (o1−e0)×e` with `e = e1 − e0`.
#[inline]
fn normals(x: &[DVec3; 4]) -> (DVec3, DVec3, DVec3) {
    let e = x[1] - x[0];
    (e, e.cross(x[2] - x[0]), (x[3] - x[0]).cross(e))
}

/// The signed dihedral angle `θ` (0 when flat).
pub fn angle(x: &[DVec3; 4]) -> f64 {
    let (e, n0, n1) = normals(x);
    let (n0, n1) = (n0.normalize_or_zero(), n1.normalize_or_zero());
    let el = e.length();
    if el == 0.0 {
        return 0.0;
    }
    (n0.cross(n1).dot(e / el)).atan2(n0.dot(n1))
}

/// `∇θ` for the four hinge vertices.
pub fn angle_gradient(x: &[DVec3; 4]) -> [DVec3; 4] {
    let (e, n0, n1) = normals(x);
    let el2 = e.length_squared();
    let el = el2.sqrt();
    let (q0, q1) = (n0.length_squared(), n1.length_squared());
    if el2 <= 1e-24 || q0 <= 1e-30 || q1 <= 1e-30 {
        return [DVec3::ZERO; 4];
    }
    let g2 = -el * n0 / q0;
    let g3 = -el * n1 / q1;
    let a2 = (x[2] - x[0]).dot(e) / el2;
    let a3 = (x[3] - x[0]).dot(e) / el2;
    let g0 = -((1.0 - a2) * g2 + (1.0 - a3) * g3);
    let g1 = -(a2 * g2 + a3 * g3);
    [g0, g1, g2, g3]
}

/// The residual `r = l(θ−θ̄)` and its gradient `∇r = (θ−θ̄)∇l + l∇θ`.
fn residual(x: &[DVec3; 4], rest: &HingeRest) -> (f64, [DVec3; 4]) {
    let e = x[1] - x[0];
    let l = e.length();
    let dtheta = angle(x) - rest.rest_angle;
    let gt = angle_gradient(x);
    let ehat = if l > 0.0 { e / l } else { DVec3::ZERO };
    let gl = [-ehat, ehat, DVec3::ZERO, DVec3::ZERO];
    (l * dtheta, [0, 1, 2, 3].map(|i| dtheta * gl[i] + l * gt[i]))
}

/// `E = k c r²`.
pub fn energy(x: &[DVec3; 4], rest: &HingeRest, stiffness: f64) -> f64 {
    let l = (x[1] - x[0]).length();
    let r = l * (angle(x) - rest.rest_angle);
    stiffness * rest.area_factor * r * r
}

/// `∂E/∂x = 2 k c r ∇r`.
pub fn gradient(x: &[DVec3; 4], rest: &HingeRest, stiffness: f64) -> [DVec3; 4] {
    let (r, gr) = residual(x, rest);
    let s = 2.0 * stiffness * rest.area_factor * r;
    gr.map(|g| s * g)
}

/// Gauss–Newton Hessian `2 k c ∇r ∇rᵀ` (12×12, index `3v + a`).
pub fn hessian_gauss_newton(x: &[DVec3; 4], rest: &HingeRest, stiffness: f64) -> [[f64; 12]; 12] {
    let (_, gr) = residual(x, rest);
    let s = 2.0 * stiffness * rest.area_factor;
    let flat: [f64; 12] = std::array::from_fn(|i| gr[i / 3][i % 3]);
    let mut h = [[0.0; 12]; 12];
    for i in 0..12 {
        for j in 0..12 {
            h[i][j] = s * flat[i] * flat[j];
        }
    }
    h
}

/// The exact Hessian `∂²E/∂x²` (12×12, index `3v + a`), Gauss–Newton term plus `2 k c r ∇²r`,
/// by central differences of the analytic [`gradient`] with a step of `10⁻⁵` of the hinge
/// edge length, symmetrised. Truncation error `O(h²)` ≈ 10⁻¹⁰ relative, rounding ≈ 10⁻¹¹: far
/// below what the material sensitivities ([`super::sensitivity`]) need, and it keeps one
/// source of truth for the hinge's derivatives.
pub fn hessian_exact(x: &[DVec3; 4], rest: &HingeRest, stiffness: f64) -> [[f64; 12]; 12] {
    let l = (x[1] - x[0]).length().max(1e-9);
    let step = 1e-5 * l;
    let mut h = [[0.0; 12]; 12];
    for j in 0..12 {
        let (v, a) = (j / 3, j % 3);
        let mut xp = *x;
        let mut xm = *x;
        xp[v][a] += step;
        xm[v][a] -= step;
        let gp = gradient(&xp, rest, stiffness);
        let gm = gradient(&xm, rest, stiffness);
        for i in 0..12 {
            h[i][j] = (gp[i / 3][i % 3] - gm[i / 3][i % 3]) / (2.0 * step);
        }
    }
    for i in 0..12 {
        for j in 0..i {
            let s = 0.5 * (h[i][j] + h[j][i]);
            h[i][j] = s;
            h[j][i] = s;
        }
    }
    h
}
