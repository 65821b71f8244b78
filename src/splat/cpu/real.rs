//! The scalar type of the CPU rasterizer (f32 in the op, f64 for finite-difference tests) and
//! the tiny fixed-size matrix helpers the projection needs.

use super::lanes::{self, TileKernel};
use num_traits::Float;
use std::fmt::Debug;
use std::ops::{AddAssign, MulAssign, SubAssign};

/// A float the CPU rasterizer can run in.
pub trait Real:
    Float + AddAssign + SubAssign + MulAssign + Send + Sync + Debug + Default + 'static
{
    /// Converts an `f64` constant.
    #[inline(always)]
    fn c(v: f64) -> Self {
        Self::from(v).unwrap_or_else(Self::nan)
    }

    /// Runs a tile kernel with the widest lane group this type has on this CPU: [`F32x8`] for
    /// `f32` where `wide` (the caller checked [`lanes::has_avx2`]), else the scalar itself.
    ///
    /// [`F32x8`]: lanes::F32x8
    fn dispatch<K: TileKernel<Self>>(kernel: K, wide: bool) -> K::Output;
}

impl Real for f32 {
    #[inline]
    fn dispatch<K: TileKernel<f32>>(kernel: K, wide: bool) -> K::Output {
        #[cfg(target_arch = "x86_64")]
        if wide && lanes::has_avx2() {
            // SAFETY: the CPU supports AVX2 (checked on this line).
            return unsafe { lanes::run_avx2(kernel) };
        }
        let _ = wide;
        kernel.run::<f32>()
    }
}

impl Real for f64 {
    #[inline]
    fn dispatch<K: TileKernel<f64>>(kernel: K, _wide: bool) -> K::Output {
        kernel.run::<f64>()
    }
}

pub type M3<F> = [[F; 3]; 3];
pub type V3<F> = [F; 3];

#[inline]
pub fn mat_mul<F: Real>(a: &M3<F>, b: &M3<F>) -> M3<F> {
    let mut r = [[F::zero(); 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    r
}

#[inline]
pub fn transpose<F: Real>(a: &M3<F>) -> M3<F> {
    let mut r = [[F::zero(); 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[j][i];
        }
    }
    r
}

#[inline]
pub fn mat_vec<F: Real>(a: &M3<F>, v: &V3<F>) -> V3<F> {
    [
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    ]
}

/// Rotation matrix of a *unit* quaternion `(w, x, y, z)` (Hamilton convention, as gsplat).
#[inline]
pub fn quat_to_rotmat<F: Real>(q: [F; 4]) -> M3<F> {
    let [w, x, y, z] = q;
    let one = F::one();
    let two = F::c(2.0);
    [
        [
            one - two * (y * y + z * z),
            two * (x * y - w * z),
            two * (x * z + w * y),
        ],
        [
            two * (x * y + w * z),
            one - two * (x * x + z * z),
            two * (y * z - w * x),
        ],
        [
            two * (x * z - w * y),
            two * (y * z + w * x),
            one - two * (x * x + y * y),
        ],
    ]
}

/// Vector–Jacobian product of [`quat_to_rotmat`]: `∂L/∂q` from `∂L/∂R` (q unit, not normalised here).
#[inline]
pub fn quat_to_rotmat_vjp<F: Real>(q: [F; 4], g: &M3<F>) -> [F; 4] {
    let [w, x, y, z] = q;
    let two = F::c(2.0);
    let four = F::c(4.0);
    let vw =
        two * (-z * g[0][1] + y * g[0][2] + z * g[1][0] - x * g[1][2] - y * g[2][0] + x * g[2][1]);
    let vx = two
        * (y * g[0][1] + z * g[0][2] + y * g[1][0] - w * g[1][2] + z * g[2][0] + w * g[2][1])
        - four * x * (g[1][1] + g[2][2]);
    let vy = two
        * (x * g[0][1] + w * g[0][2] + x * g[1][0] + z * g[1][2] - w * g[2][0] + z * g[2][1])
        - four * y * (g[0][0] + g[2][2]);
    let vz = two
        * (-w * g[0][1] + x * g[0][2] + w * g[1][0] + y * g[1][2] + x * g[2][0] + y * g[2][1])
        - four * z * (g[0][0] + g[1][1]);
    [vw, vx, vy, vz]
}
