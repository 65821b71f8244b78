//! Real spherical harmonics of degree 0–3 for view-dependent colour, in the 3DGS / gsplat
//! convention.
//!
//! The basis is the real SH *with* the Condon–Shortley phase, in the order
//! `(l, m) = (0,0), (1,−1), (1,0), (1,1), (2,−2), …, (3,3)`:
//!
//! ```text
//! Y_lm = √2 K_l^|m| P_l^|m|(cos θ) sin(|m| φ)   m < 0
//! Y_l0 =    K_l^0   P_l^0(cos θ)
//! Y_lm = √2 K_l^m   P_l^m(cos θ)  cos(m φ)       m > 0
//! K_l^m = √((2l+1)/(4π) · (l−m)!/(l+m)!)
//! ```
//!
//! where `P_l^m` includes the `(−1)^m` phase, so e.g. `Y_1,−1 = −C1·y`. In Cartesian form these are
//! exactly the polynomials of graphdeco-inria `utils/sh_utils.py::eval_sh` and gsplat 1.5.3
//! `_eval_sh_bases_fast` (Sloan, "Efficient Spherical Harmonic Evaluation", JCGT 2013), with the
//! same constants. The colour of a Gaussian seen along the unit direction `d` (from the camera
//! centre towards the mean) is `rgb = max(0, 0.5 + Σ_lm c_lm Y_lm(d))`.

use crate::{Error, Result};
use glam::Vec3;

/// `Y_00 = 1 / (2√π)`; also the factor between an RGB colour and its DC coefficient.
pub const SH_C0: f32 = 0.282_094_8; // 0.28209479177387814
/// `√(3/(4π))`, the degree-1 constant.
pub const SH_C1: f32 = 0.488_602_5; // 0.4886025119029199
/// Degree-2 constants, in basis order m = −2..2.
pub const SH_C2: [f32; 5] = [
    1.092_548_4,  // 1.0925484305920792
    -1.092_548_4, // -1.0925484305920792
    0.315_391_57, // 0.31539156525252005
    -1.092_548_4, // -1.0925484305920792
    0.546_274_2,  // 0.5462742152960396
];
/// Degree-3 constants, in basis order m = −3..3.
pub const SH_C3: [f32; 7] = [
    -0.590_043_6, // -0.5900435899266435
    2.890_611_4,  // 2.890611442640554
    -0.457_045_8, // -0.4570457994644658
    0.373_176_34, // 0.3731763325901154
    -0.457_045_8, // -0.4570457994644658
    1.445_305_7,  // 1.445305721320277
    -0.590_043_6, // -0.5900435899266435
];

/// The offset added to the SH sum before clamping (3DGS, gsplat `clamp_min(c + 0.5, 0)`).
pub const SH_COLOR_OFFSET: f32 = 0.5;

/// Largest number of basis functions ((3+1)²).
pub const MAX_SH_COEFFS: usize = 16;

/// A spherical-harmonics degree that 3DGS files use (0 to 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ShDegree {
    D0 = 0,
    D1 = 1,
    D2 = 2,
    D3 = 3,
}

impl ShDegree {
    /// All degrees, lowest first.
    pub const ALL: [ShDegree; 4] = [ShDegree::D0, ShDegree::D1, ShDegree::D2, ShDegree::D3];

    /// The degree `l` (0..=3), or an error naming the accepted range.
    pub fn new(degree: u32) -> Result<Self> {
        Self::ALL
            .get(degree as usize)
            .copied()
            .ok_or_else(|| Error::invalid("SH degree", format!("0, 1, 2 or 3, got {degree}")))
    }

    /// The degree as a number.
    pub fn value(self) -> u32 {
        self as u32
    }

    /// Number of basis functions, `(l+1)²`: 1, 4, 9 or 16.
    pub fn num_coeffs(self) -> usize {
        let l = self as usize;
        (l + 1) * (l + 1)
    }

    /// Number of `f_rest_*` values in a 3DGS PLY for this degree: `3·((l+1)² − 1)`.
    pub fn num_rest_values(self) -> usize {
        3 * (self.num_coeffs() - 1)
    }

    /// The degree whose PLY has `count` `f_rest_*` values (0, 9, 24 or 45), if any.
    pub fn from_rest_count(count: usize) -> Option<Self> {
        Self::ALL.into_iter().find(|d| d.num_rest_values() == count)
    }
}

/// The basis values `Y_k(d)` for `k < degree.num_coeffs()` (entries beyond are zero), for a
/// direction `d` that need not be normalised. A zero or non-finite direction gives the DC term
/// only, as gsplat's normalisation of a zero vector is undefined.
pub fn sh_basis(degree: ShDegree, dir: Vec3) -> [f32; MAX_SH_COEFFS] {
    let mut b = [0.0f32; MAX_SH_COEFFS];
    b[0] = SH_C0;
    let len = dir.length();
    if degree == ShDegree::D0 || !(len.is_finite() && len > 0.0) {
        return b;
    }
    let Vec3 { x, y, z } = dir / len;
    b[1] = -SH_C1 * y;
    b[2] = SH_C1 * z;
    b[3] = -SH_C1 * x;
    if degree == ShDegree::D1 {
        return b;
    }
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, yz, xz) = (x * y, y * z, x * z);
    b[4] = SH_C2[0] * xy;
    b[5] = SH_C2[1] * yz;
    b[6] = SH_C2[2] * (2.0 * zz - xx - yy);
    b[7] = SH_C2[3] * xz;
    b[8] = SH_C2[4] * (xx - yy);
    if degree == ShDegree::D2 {
        return b;
    }
    b[9] = SH_C3[0] * y * (3.0 * xx - yy);
    b[10] = SH_C3[1] * xy * z;
    b[11] = SH_C3[2] * y * (4.0 * zz - xx - yy);
    b[12] = SH_C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy);
    b[13] = SH_C3[4] * x * (4.0 * zz - xx - yy);
    b[14] = SH_C3[5] * z * (xx - yy);
    b[15] = SH_C3[6] * x * (xx - 3.0 * yy);
    b
}

/// `Σ_k c_k Y_k(d)` per channel, without the offset and clamp: `coeffs[k]` is the RGB coefficient
/// of basis function `k`; `coeffs.len()` must be at least `degree.num_coeffs()` (extra entries are
/// ignored).
pub fn sh_sum(degree: ShDegree, coeffs: &[[f32; 3]], dir: Vec3) -> [f32; 3] {
    let basis = sh_basis(degree, dir);
    let n = degree.num_coeffs();
    assert!(
        coeffs.len() >= n,
        "sh_sum: degree {} needs {n} coefficients, got {}",
        degree.value(),
        coeffs.len()
    );
    let mut rgb = [0.0f32; 3];
    for (b, c) in basis[..n].iter().zip(&coeffs[..n]) {
        for ch in 0..3 {
            rgb[ch] += b * c[ch];
        }
    }
    rgb
}

/// The colour of a Gaussian seen along `dir`: `max(0, 0.5 + Σ_k c_k Y_k(dir))` per channel
/// (3DGS, gsplat `rasterization(sh_degree=…)`).
pub fn sh_to_rgb(degree: ShDegree, coeffs: &[[f32; 3]], dir: Vec3) -> [f32; 3] {
    sh_sum(degree, coeffs, dir).map(|v| (v + SH_COLOR_OFFSET).max(0.0))
}

/// The DC coefficient that makes a view-independent colour: `(rgb − 0.5) / C0`.
pub fn rgb_to_dc(rgb: [f32; 3]) -> [f32; 3] {
    rgb.map(|v| (v - SH_COLOR_OFFSET) / SH_C0)
}

/// The colour of a DC-only coefficient: `0.5 + C0·dc` (unclamped).
pub fn dc_to_rgb(dc: [f32; 3]) -> [f32; 3] {
    dc.map(|v| SH_COLOR_OFFSET + SH_C0 * v)
}

/// Differentiable batch version of [`sh_to_rgb`] on Burn tensors: `coeffs [N, K, 3]` with
/// `K ≥ degree.num_coeffs()` (extra coefficients ignored), view directions `dirs [N, 3]` (any
/// non-zero length; normalised here as gsplat does), result `[N, 3]` =
/// `max(0, 0.5 + Σ_k c_k Y_k(d/|d|))`. Gradients reach the coefficients and the directions (so a
/// view direction `mean − eye` carries them on to the means).
pub fn sh_to_rgb_tensor(
    degree: ShDegree,
    coeffs: burn::tensor::Tensor<3>,
    dirs: burn::tensor::Tensor<2>,
) -> Result<burn::tensor::Tensor<2>> {
    use burn::tensor::Tensor;
    let [n, k, ch] = coeffs.dims();
    let kk = degree.num_coeffs();
    if ch != 3 || k < kk || dirs.dims() != [n, 3] {
        return Err(Error::invalid(
            "SH inputs",
            format!(
                "coeffs [N, ≥{kk}, 3] and dirs [N, 3] for degree {}, got {:?} and {:?}",
                degree.value(),
                coeffs.dims(),
                dirs.dims()
            ),
        ));
    }
    let norm = dirs
        .clone()
        .powi_scalar(2)
        .sum_dim(1)
        .sqrt()
        .clamp_min(1e-12);
    let d = dirs / norm;
    let axis = |i: usize| d.clone().slice([0..n, i..i + 1]);
    let (x, y, z) = (axis(0), axis(1), axis(2));
    let ones = x.ones_like();
    let mut basis: Vec<Tensor<2>> = vec![ones.mul_scalar(SH_C0)];
    if degree >= ShDegree::D1 {
        basis.push(y.clone().mul_scalar(-SH_C1));
        basis.push(z.clone().mul_scalar(SH_C1));
        basis.push(x.clone().mul_scalar(-SH_C1));
    }
    if degree >= ShDegree::D2 {
        let (xx, yy, zz) = (
            x.clone() * x.clone(),
            y.clone() * y.clone(),
            z.clone() * z.clone(),
        );
        let (xy, yz, xz) = (
            x.clone() * y.clone(),
            y.clone() * z.clone(),
            x.clone() * z.clone(),
        );
        basis.push(xy.clone().mul_scalar(SH_C2[0]));
        basis.push(yz.mul_scalar(SH_C2[1]));
        basis.push((zz.clone().mul_scalar(2.0) - xx.clone() - yy.clone()).mul_scalar(SH_C2[2]));
        basis.push(xz.mul_scalar(SH_C2[3]));
        basis.push((xx.clone() - yy.clone()).mul_scalar(SH_C2[4]));
        if degree >= ShDegree::D3 {
            let four_zz = zz.clone().mul_scalar(4.0) - xx.clone() - yy.clone();
            basis
                .push((y.clone() * (xx.clone().mul_scalar(3.0) - yy.clone())).mul_scalar(SH_C3[0]));
            basis.push((xy * z.clone()).mul_scalar(SH_C3[1]));
            basis.push((y.clone() * four_zz.clone()).mul_scalar(SH_C3[2]));
            basis.push(
                (z.clone()
                    * (zz.mul_scalar(2.0)
                        - xx.clone().mul_scalar(3.0)
                        - yy.clone().mul_scalar(3.0)))
                .mul_scalar(SH_C3[3]),
            );
            basis.push((x.clone() * four_zz).mul_scalar(SH_C3[4]));
            basis.push((z * (xx.clone() - yy.clone())).mul_scalar(SH_C3[5]));
            basis.push((x * (xx - yy.mul_scalar(3.0))).mul_scalar(SH_C3[6]));
        }
    }
    let basis = Tensor::cat(basis, 1).reshape([n, kk, 1]);
    let used = coeffs.slice([0..n, 0..kk, 0..3]);
    let sum = (used * basis).sum_dim(1).reshape([n, 3]);
    Ok(sum.add_scalar(SH_COLOR_OFFSET).clamp_min(0.0))
}
