//! StVK membrane energy of one triangle (HOOD `stretching_energy.py`, research note §4.1):
//!
//! `F = Ds Dm⁻¹` (3×2) with `Ds = [x0−x2, x1−x2]` and `Dm` the rest edges in a 2-D orthonormal
//! frame of the rest triangle, `G = ½(FᵀF − I)`, `ψ = μ G:G + ½λ tr(G)²`, `E = A h ψ` with the
//! rest area `A` and thickness `h`. Gradient: `∂E/∂Ds = A h P Dm⁻ᵀ` with the first Piola stress
//! `P = F(2μG + λ tr(G) I)`. Hessian: `d²ψ = dF:(dF S) + dG:(2μ dG + λ tr(dG) I)` with
//! `S = 2μG + λ tr(G) I`; the second (material) part is always PSD, the first (geometric) part is
//! PSD iff `S` is. It is mapped through the linear `∂F/∂x`, so a PSD F-space Hessian gives a PSD
//! 9×9 one. [`Projection`] chooses how negative curvature (compression) is removed.

// Index loops mirror the element equations (vertex v, axis a, column k).
#![allow(clippy::needless_range_loop)]

use super::linalg::project_psd;
use glam::{DVec2, DVec3};

/// How the StVK Hessian is made positive semi-definite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Projection {
    /// The exact Hessian (indefinite under compression); for tests.
    None,
    /// Clamp the eigenvalues of the 2×2 stress `S` at zero in the geometric term (closed form;
    /// exact wherever the face is in tension, the usual choice for cloth).
    #[default]
    StressClamp,
    /// Nearest PSD matrix: clamp the eigenvalues of the 6×6 F-space Hessian (Jacobi; slower).
    Eigen,
}

/// Rest data of one face: `Dm⁻¹` (rows of the 2×2 inverse) and `A h` (rest area × thickness).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceRest {
    /// `Dm⁻¹` as `[[d00, d01], [d10, d11]]`.
    pub dm_inv: [[f64; 2]; 2],
    /// Rest area, m².
    pub area: f64,
}

impl FaceRest {
    /// From the rest corners (HOOD's `edges_3d_to_2d`: `b0 = e0/|e0|`, `b1 ∝ (e0×e1)×e0`).
    /// `None` for a degenerate (zero-area) triangle.
    pub fn new(x: [DVec3; 3]) -> Option<Self> {
        let e0 = x[0] - x[2];
        let e1 = x[1] - x[2];
        let n = e0.cross(e1);
        let area = 0.5 * n.length();
        if area <= 1e-14 || e0.length() <= 1e-12 {
            return None;
        }
        let b0 = e0.normalize();
        let b1 = n.cross(e0).normalize();
        let c0 = DVec2::new(e0.dot(b0), e0.dot(b1));
        let c1 = DVec2::new(e1.dot(b0), e1.dot(b1));
        // Dm = [c0 c1] (columns); inverse of [[a, b], [c, d]] = [[d, −b], [−c, a]] / det.
        let (a, b, c, d) = (c0.x, c1.x, c0.y, c1.y);
        let det = a * d - b * c;
        Some(Self {
            dm_inv: [[d / det, -b / det], [-c / det, a / det]],
            area,
        })
    }

    /// `∂F[:,k]/∂x_v = c[v][k] I₃`.
    #[inline]
    fn weights(&self) -> [[f64; 2]; 3] {
        let d = self.dm_inv;
        [
            [d[0][0], d[0][1]],
            [d[1][0], d[1][1]],
            [-(d[0][0] + d[1][0]), -(d[0][1] + d[1][1])],
        ]
    }

    /// The deformation gradient's two columns.
    #[inline]
    pub fn deformation(&self, x: &[DVec3; 3]) -> [DVec3; 2] {
        let w = self.weights();
        let col = |k: usize| x[0] * w[0][k] + x[1] * w[1][k] + x[2] * w[2][k];
        [col(0), col(1)]
    }
}

/// Green strain `G = ½(FᵀF − I)` as `[g00, g01, g11]`.
#[inline]
fn green(f: &[DVec3; 2]) -> [f64; 3] {
    [
        0.5 * (f[0].dot(f[0]) - 1.0),
        0.5 * f[0].dot(f[1]),
        0.5 * (f[1].dot(f[1]) - 1.0),
    ]
}

/// `E = A h (μ G:G + ½λ tr(G)²)`.
pub fn energy(x: &[DVec3; 3], rest: &FaceRest, mu: f64, lambda: f64, thickness: f64) -> f64 {
    let g = green(&rest.deformation(x));
    let gg = g[0] * g[0] + 2.0 * g[1] * g[1] + g[2] * g[2];
    let tr = g[0] + g[2];
    rest.area * thickness * (mu * gg + 0.5 * lambda * tr * tr)
}

/// `∂E/∂x` for the three corners.
pub fn gradient(
    x: &[DVec3; 3],
    rest: &FaceRest,
    mu: f64,
    lambda: f64,
    thickness: f64,
) -> [DVec3; 3] {
    let f = rest.deformation(x);
    let g = green(&f);
    let tr = g[0] + g[2];
    // S = 2μG + λ tr(G) I (symmetric 2×2), P = F S.
    let s00 = 2.0 * mu * g[0] + lambda * tr;
    let s01 = 2.0 * mu * g[1];
    let s11 = 2.0 * mu * g[2] + lambda * tr;
    let p = [f[0] * s00 + f[1] * s01, f[0] * s01 + f[1] * s11];
    let w = rest.weights();
    let s = rest.area * thickness;
    [0, 1, 2].map(|v| s * (p[0] * w[v][0] + p[1] * w[v][1]))
}

/// The symmetric 2×2 matrix `s` with its eigenvalues clamped at zero (closed form).
fn clamp_symmetric_2x2(s: [[f64; 2]; 2]) -> [[f64; 2]; 2] {
    let (a, b, d) = (s[0][0], s[0][1], s[1][1]);
    let mean = 0.5 * (a + d);
    let radius = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    let (l1, l2) = (mean + radius, mean - radius);
    if l2 >= 0.0 {
        return s;
    }
    // Eigenvectors: v1 for l1, v2 ⟂ v1 for l2.
    let v1 = if b.abs() > 1e-300 {
        DVec2::new(b, l1 - a).normalize()
    } else if a >= d {
        DVec2::X
    } else {
        DVec2::Y
    };
    let v2 = DVec2::new(-v1.y, v1.x);
    // Clamping at zero converged in fewer Newton iterations on the skirt scene than
    // mirroring (|l|, Longva et al. 2023): 8–15 vs 4–60 per frame.
    let (m1, m2) = (l1.max(0.0), l2.max(0.0));
    [
        [
            m1 * v1.x * v1.x + m2 * v2.x * v2.x,
            m1 * v1.x * v1.y + m2 * v2.x * v2.y,
        ],
        [
            m1 * v1.x * v1.y + m2 * v2.x * v2.y,
            m1 * v1.y * v1.y + m2 * v2.y * v2.y,
        ],
    ]
}

/// `∂²ψ/∂F²` as a 6×6 matrix over `vec(F)` with index `3k + a` (column k, row a); with
/// `clamp_stress` the geometric term uses `S` with its negative eigenvalues set to zero.
fn stress_derivative(f: &[DVec3; 2], mu: f64, lambda: f64, clamp_stress: bool) -> [[f64; 6]; 6] {
    let g = green(f);
    let tr = g[0] + g[2];
    let mut s = [
        [2.0 * mu * g[0] + lambda * tr, 2.0 * mu * g[1]],
        [2.0 * mu * g[1], 2.0 * mu * g[2] + lambda * tr],
    ];
    if clamp_stress {
        s = clamp_symmetric_2x2(s);
    }
    let mut h = [[0.0; 6]; 6];
    for col in 0..6 {
        let mut d = [DVec3::ZERO; 2];
        d[col / 3][col % 3] = 1.0;
        // dG = ½(dFᵀF + FᵀdF); dS = 2μ dG + λ tr(dG) I.
        let dg00 = d[0].dot(f[0]);
        let dg01 = 0.5 * (d[0].dot(f[1]) + f[0].dot(d[1]));
        let dg11 = d[1].dot(f[1]);
        let dtr = dg00 + dg11;
        let ds = [
            [2.0 * mu * dg00 + lambda * dtr, 2.0 * mu * dg01],
            [2.0 * mu * dg01, 2.0 * mu * dg11 + lambda * dtr],
        ];
        // dP = dF S + F dS.
        for k in 0..2 {
            let dp = d[0] * s[0][k] + d[1] * s[1][k] + f[0] * ds[0][k] + f[1] * ds[1][k];
            for a in 0..3 {
                h[3 * k + a][col] = dp[a];
            }
        }
    }
    h
}

/// `∂²E/∂x²` (9×9, index `3v + a`), made PSD as `projection` says.
pub fn hessian(
    x: &[DVec3; 3],
    rest: &FaceRest,
    mu: f64,
    lambda: f64,
    thickness: f64,
    projection: Projection,
) -> [[f64; 9]; 9] {
    let f = rest.deformation(x);
    let mut hf = stress_derivative(&f, mu, lambda, projection == Projection::StressClamp);
    if projection == Projection::Eigen {
        project_psd(&mut hf);
    }
    let w = rest.weights();
    let s = rest.area * thickness;
    let mut h = [[0.0; 9]; 9];
    for v in 0..3 {
        for u in 0..3 {
            for a in 0..3 {
                for b in 0..3 {
                    let mut sum = 0.0;
                    for k in 0..2 {
                        for l in 0..2 {
                            sum += w[v][k] * w[u][l] * hf[3 * k + a][3 * l + b];
                        }
                    }
                    h[3 * v + a][3 * u + b] = s * sum;
                }
            }
        }
    }
    h
}
