//! Lane groups: the raster loops' pixels, a group of horizontally adjacent ones at a time.
//!
//! The tile kernels in [`super::raster`] are written once, generic over a [`Group`] — `WIDTH`
//! adjacent pixels of one tile row with the handful of operations the loops need (arithmetic,
//! compares into masks, masked updates, `exp`). Two kinds of group implement it:
//! - the scalars `f32` and `f64` themselves (`WIDTH = 1`): the reference path, libm `exp`,
//!   used for `f64` (finite-difference tests), without AVX2, and when [`CpuSimd::Off`];
//! - [`F32x8`] on x86-64 with AVX2 (`WIDTH = 8`, half a tile row), with the branch-free
//!   [`exp_f32`].
//!
//! Each lane is one pixel and the kernels do the same IEEE operations per pixel in the same order
//! whatever the width, so the two paths differ only by `exp` (≤ 3e-7 relative) and by the order
//! in which a record's per-pixel gradient terms are summed (per lane, then over the lanes).

use super::real::Real;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// Whether the CPU rasterizer may use SIMD lane groups (the output is the same image to
/// within float rounding; `Off` reproduces the scalar reference bit for bit on every machine).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CpuSimd {
    /// 8-wide AVX2 lane groups for `f32` where the CPU has AVX2, else scalar.
    #[default]
    Auto,
    /// Always the scalar path.
    Off,
}

/// `WIDTH` adjacent pixels' values of one float type, and what the raster loops do with them.
///
/// Loads and stores read or write the first `WIDTH` elements of a slice (which must be that
/// long). Masks come from compares and combine with `and`/`and_not`; the `*_where` updates
/// apply where a mask is set. Integer lanes ([`Group::U`]) carry per-pixel `u32` state.
pub trait Group:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    type F: Real;
    type Mask: Copy;
    type U: Copy;
    const WIDTH: usize;

    fn splat(v: Self::F) -> Self;
    fn load(s: &[Self::F]) -> Self;
    fn store(self, s: &mut [Self::F]);
    /// `min(self, other)` with `f32::min`'s rule for NaN in `self`: the result is `other`.
    fn min(self, other: Self) -> Self;
    fn lt(self, other: Self) -> Self::Mask;
    fn le(self, other: Self) -> Self::Mask;
    fn gt(self, other: Self) -> Self::Mask;
    /// `self + v` where `m`, else `self`.
    ///
    /// This and the other `*_where` updates exist so that no kernel writes
    /// `store(select(m, new, load(p)))`: LLVM turns that into a masked store (`vmaskmovps`),
    /// which is microcoded and very slow on AMD cores; these compute the value in registers
    /// and store it whole.
    fn add_where(self, m: Self::Mask, v: Self) -> Self;
    /// `self · f` where `m`, else `self`.
    fn mul_where(self, m: Self::Mask, f: Self) -> Self;
    /// `e^self` per lane.
    fn exp(self) -> Self;
    /// Sum of the lanes, lane 0 first.
    fn sum(self) -> Self::F;

    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `a & !b`.
    fn and_not(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn none(m: Self::Mask) -> bool;
    fn count(m: Self::Mask) -> u32;

    /// Lanes whose column `s + i` lies in `[c0, c1)`.
    fn span(s: usize, c0: u32, c1: u32) -> Self::Mask;
    fn load_u(s: &[u32]) -> Self::U;
    fn store_u(u: Self::U, s: &mut [u32]);
    fn splat_u(v: u32) -> Self::U;
    /// `a < b` per lane (values below 2³¹).
    fn lt_u(a: Self::U, b: Self::U) -> Self::Mask;
    fn nonzero_u(u: Self::U) -> Self::Mask;
    /// `v` where `m`, else `u`, for `v ≥ u` wherever `m` (a per-pixel index that only grows).
    fn raise_u_where(u: Self::U, m: Self::Mask, v: Self::U) -> Self::U;
    /// `0` where `m`, else `u`.
    fn clear_u_where(u: Self::U, m: Self::Mask) -> Self::U;
}

macro_rules! scalar_group {
    ($t:ty) => {
        impl Group for $t {
            type F = $t;
            type Mask = bool;
            type U = u32;
            const WIDTH: usize = 1;

            #[inline(always)]
            fn splat(v: $t) -> Self {
                v
            }
            #[inline(always)]
            fn load(s: &[$t]) -> Self {
                s[0]
            }
            #[inline(always)]
            fn store(self, s: &mut [$t]) {
                s[0] = self;
            }
            #[inline(always)]
            fn min(self, other: Self) -> Self {
                <$t>::min(self, other)
            }
            #[inline(always)]
            fn lt(self, other: Self) -> bool {
                self < other
            }
            #[inline(always)]
            fn le(self, other: Self) -> bool {
                self <= other
            }
            #[inline(always)]
            fn gt(self, other: Self) -> bool {
                self > other
            }
            #[inline(always)]
            fn add_where(self, m: bool, v: Self) -> Self {
                if m { self + v } else { self }
            }
            #[inline(always)]
            fn mul_where(self, m: bool, f: Self) -> Self {
                if m { self * f } else { self }
            }
            #[inline(always)]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline(always)]
            fn sum(self) -> $t {
                self
            }
            #[inline(always)]
            fn and(a: bool, b: bool) -> bool {
                a & b
            }
            #[inline(always)]
            fn and_not(a: bool, b: bool) -> bool {
                a & !b
            }
            #[inline(always)]
            fn none(m: bool) -> bool {
                !m
            }
            #[inline(always)]
            fn count(m: bool) -> u32 {
                u32::from(m)
            }
            #[inline(always)]
            fn span(s: usize, c0: u32, c1: u32) -> bool {
                let x = s as u32;
                x >= c0 && x < c1
            }
            #[inline(always)]
            fn load_u(s: &[u32]) -> u32 {
                s[0]
            }
            #[inline(always)]
            fn store_u(u: u32, s: &mut [u32]) {
                s[0] = u;
            }
            #[inline(always)]
            fn splat_u(v: u32) -> u32 {
                v
            }
            #[inline(always)]
            fn lt_u(a: u32, b: u32) -> bool {
                a < b
            }
            #[inline(always)]
            fn nonzero_u(u: u32) -> bool {
                u != 0
            }
            #[inline(always)]
            fn raise_u_where(u: u32, m: bool, v: u32) -> u32 {
                if m { v } else { u }
            }
            #[inline(always)]
            fn clear_u_where(u: u32, m: bool) -> u32 {
                if m { 0 } else { u }
            }
        }
    };
}
scalar_group!(f32);
scalar_group!(f64);

/// A tile kernel written once for any [`Group`] of its float type; [`Real::dispatch`] picks the
/// group.
pub trait TileKernel<F: Real> {
    type Output;
    fn run<G: Group<F = F>>(self) -> Self::Output;
}

/// Runs `kernel` with [`F32x8`] groups in a function compiled for AVX2, so that the kernel and
/// the intrinsics it calls (all `#[inline(always)]`) are inlined into AVX2 code.
///
/// # Safety
/// The CPU must support AVX2 ([`has_avx2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub unsafe fn run_avx2<K: TileKernel<f32>>(kernel: K) -> K::Output {
    kernel.run::<F32x8>()
}

/// Constants of [`exp_f32`] (Cephes `expf`).
mod cephes {
    pub const LOG2E: f32 = std::f32::consts::LOG2_E;
    pub const LN2_HI: f32 = 0.693_359_4;
    pub const LN2_LO: f32 = -2.121_944_4e-4;
    /// 1.5·2²³: adding it rounds to an integer held in the low mantissa bits.
    pub const ROUND: f32 = 12_582_912.0;
    pub const LO: f32 = -87.0;
    pub const HI: f32 = 88.0;
    pub const P: [f32; 6] = [
        1.987_569_1e-4,
        1.398_199_9e-3,
        8.333_452e-3,
        4.166_579_6e-2,
        1.666_666_5e-1,
        0.5, // Cephes 5.0000001201e-1, which rounds to 0.5 in f32
    ];
}

/// `e^x` for `f32`, branch-free (Cephes `expf`), the scalar statement of [`F32x8::exp`]:
/// `x` is clamped to `[−87, 88]` (results stay normal), `n = round(x·log₂e)` by the 1.5·2²³
/// rounding trick, `r = x − n·ln 2` in two parts (`|r| ≤ ½ln 2`), `e^r ≈ 1 + r + r²·P(r)` with
/// Cephes' degree-5 `P`, and `2ⁿ` is built in the exponent bits. Relative error ≤ 3e-7 against
/// `f64::exp` (tested).
#[inline(always)]
pub fn exp_f32(x: f32) -> f32 {
    use cephes::*;
    let v = if x < LO { LO } else { x };
    let v = if v > HI { HI } else { v };
    let shifted = v * LOG2E + ROUND;
    let n = shifted - ROUND;
    let r = (v - n * LN2_HI) - n * LN2_LO;
    let mut p = P[0];
    for &c in &P[1..] {
        p = p * r + c;
    }
    let e_r = p * r * r + r + 1.0;
    // The low mantissa bits of `shifted` hold n (two's complement, |n| ≤ 127).
    let k = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    e_r * f32::from_bits(k.wrapping_add(127) << 23)
}

/// Whether this CPU runs the [`F32x8`] kernels.
#[inline]
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(target_arch = "x86_64")]
pub use avx2::F32x8;

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! Eight `f32` lanes in an AVX2 register.
    //!
    //! SAFETY of every `unsafe` block here: the intrinsics need AVX and AVX2 at run time. Values
    //! of these types are only made inside the kernels that [`super::super::raster`] enters
    //! through functions compiled with `#[target_feature(enable = "avx2")]`, called after
    //! [`super::has_avx2`] returned true. Loads and stores go through slices of at least 8
    //! elements (indexing `[..8]` checks it).

    use super::{Group, cephes};
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    #[derive(Clone, Copy)]
    pub struct F32x8(__m256);

    #[derive(Clone, Copy)]
    pub struct M8(__m256);

    #[derive(Clone, Copy)]
    pub struct U32x8(__m256i);

    macro_rules! binary {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for F32x8 {
                type Output = F32x8;
                #[inline(always)]
                fn $f(self, o: F32x8) -> F32x8 {
                    F32x8(unsafe { $intr(self.0, o.0) })
                }
            }
        };
    }
    binary!(Add, add, _mm256_add_ps);
    binary!(Sub, sub, _mm256_sub_ps);
    binary!(Mul, mul, _mm256_mul_ps);
    binary!(Div, div, _mm256_div_ps);

    impl Neg for F32x8 {
        type Output = F32x8;
        #[inline(always)]
        fn neg(self) -> F32x8 {
            F32x8(unsafe { _mm256_xor_ps(self.0, _mm256_set1_ps(-0.0)) })
        }
    }

    impl Group for F32x8 {
        type F = f32;
        type Mask = M8;
        type U = U32x8;
        const WIDTH: usize = 8;

        #[inline(always)]
        fn splat(v: f32) -> Self {
            F32x8(unsafe { _mm256_set1_ps(v) })
        }
        #[inline(always)]
        fn load(s: &[f32]) -> Self {
            let s = &s[..8];
            F32x8(unsafe { _mm256_loadu_ps(s.as_ptr()) })
        }
        #[inline(always)]
        fn store(self, s: &mut [f32]) {
            let s = &mut s[..8];
            unsafe { _mm256_storeu_ps(s.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        fn min(self, other: Self) -> Self {
            // `minps` returns its second operand where either is NaN.
            F32x8(unsafe { _mm256_min_ps(self.0, other.0) })
        }
        #[inline(always)]
        fn lt(self, other: Self) -> M8 {
            M8(unsafe { _mm256_cmp_ps::<_CMP_LT_OQ>(self.0, other.0) })
        }
        #[inline(always)]
        fn le(self, other: Self) -> M8 {
            M8(unsafe { _mm256_cmp_ps::<_CMP_LE_OQ>(self.0, other.0) })
        }
        #[inline(always)]
        fn gt(self, other: Self) -> M8 {
            M8(unsafe { _mm256_cmp_ps::<_CMP_GT_OQ>(self.0, other.0) })
        }
        #[inline(always)]
        fn add_where(self, m: M8, v: Self) -> Self {
            // Masked-off lanes add +0 (all bits cleared), which leaves any non-NaN value as is
            // (−0 becomes +0).
            F32x8(unsafe { _mm256_add_ps(self.0, _mm256_and_ps(v.0, m.0)) })
        }
        #[inline(always)]
        fn mul_where(self, m: M8, f: Self) -> Self {
            F32x8(unsafe { _mm256_mul_ps(self.0, _mm256_blendv_ps(_mm256_set1_ps(1.0), f.0, m.0)) })
        }
        /// [`super::exp_f32`] on eight lanes, the same operations in the same order.
        #[inline(always)]
        fn exp(self) -> Self {
            use cephes::*;
            unsafe {
                let v = _mm256_max_ps(self.0, _mm256_set1_ps(LO));
                let v = _mm256_min_ps(v, _mm256_set1_ps(HI));
                let shifted = _mm256_add_ps(
                    _mm256_mul_ps(v, _mm256_set1_ps(LOG2E)),
                    _mm256_set1_ps(ROUND),
                );
                let n = _mm256_sub_ps(shifted, _mm256_set1_ps(ROUND));
                let r = _mm256_sub_ps(
                    _mm256_sub_ps(v, _mm256_mul_ps(n, _mm256_set1_ps(LN2_HI))),
                    _mm256_mul_ps(n, _mm256_set1_ps(LN2_LO)),
                );
                let mut p = _mm256_set1_ps(P[0]);
                for &c in &P[1..] {
                    p = _mm256_add_ps(_mm256_mul_ps(p, r), _mm256_set1_ps(c));
                }
                let e_r = _mm256_add_ps(
                    _mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(p, r), r), r),
                    _mm256_set1_ps(1.0),
                );
                let k = _mm256_sub_epi32(
                    _mm256_castps_si256(shifted),
                    _mm256_set1_epi32(ROUND.to_bits() as i32),
                );
                let scale = _mm256_slli_epi32::<23>(_mm256_add_epi32(k, _mm256_set1_epi32(127)));
                F32x8(_mm256_mul_ps(e_r, _mm256_castsi256_ps(scale)))
            }
        }
        #[inline(always)]
        fn sum(self) -> f32 {
            let mut lanes = [0f32; 8];
            self.store(&mut lanes);
            lanes.iter().fold(0.0, |s, &v| s + v)
        }
        #[inline(always)]
        fn and(a: M8, b: M8) -> M8 {
            M8(unsafe { _mm256_and_ps(a.0, b.0) })
        }
        #[inline(always)]
        fn and_not(a: M8, b: M8) -> M8 {
            // `andnot(x, y)` is `!x & y`.
            M8(unsafe { _mm256_andnot_ps(b.0, a.0) })
        }
        #[inline(always)]
        fn none(m: M8) -> bool {
            unsafe { _mm256_movemask_ps(m.0) == 0 }
        }
        #[inline(always)]
        fn count(m: M8) -> u32 {
            unsafe { _mm256_movemask_ps(m.0) }.count_ones()
        }
        #[inline(always)]
        fn span(s: usize, c0: u32, c1: u32) -> M8 {
            unsafe {
                let x = _mm256_add_epi32(
                    _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
                    _mm256_set1_epi32(s as i32),
                );
                let ge_c0 = _mm256_cmpgt_epi32(x, _mm256_set1_epi32(c0 as i32 - 1));
                let lt_c1 = _mm256_cmpgt_epi32(_mm256_set1_epi32(c1 as i32), x);
                M8(_mm256_castsi256_ps(_mm256_and_si256(ge_c0, lt_c1)))
            }
        }
        #[inline(always)]
        fn load_u(s: &[u32]) -> U32x8 {
            let s = &s[..8];
            U32x8(unsafe { _mm256_loadu_si256(s.as_ptr().cast()) })
        }
        #[inline(always)]
        fn store_u(u: U32x8, s: &mut [u32]) {
            let s = &mut s[..8];
            unsafe { _mm256_storeu_si256(s.as_mut_ptr().cast(), u.0) }
        }
        #[inline(always)]
        fn splat_u(v: u32) -> U32x8 {
            U32x8(unsafe { _mm256_set1_epi32(v as i32) })
        }
        #[inline(always)]
        fn lt_u(a: U32x8, b: U32x8) -> M8 {
            M8(unsafe { _mm256_castsi256_ps(_mm256_cmpgt_epi32(b.0, a.0)) })
        }
        #[inline(always)]
        fn nonzero_u(u: U32x8) -> M8 {
            unsafe {
                let zero = _mm256_cmpeq_epi32(u.0, _mm256_setzero_si256());
                M8(_mm256_castsi256_ps(_mm256_xor_si256(
                    zero,
                    _mm256_set1_epi32(-1),
                )))
            }
        }
        #[inline(always)]
        fn raise_u_where(u: U32x8, m: M8, v: U32x8) -> U32x8 {
            unsafe {
                U32x8(_mm256_max_epu32(
                    u.0,
                    _mm256_and_si256(v.0, _mm256_castps_si256(m.0)),
                ))
            }
        }
        #[inline(always)]
        fn clear_u_where(u: U32x8, m: M8) -> U32x8 {
            unsafe { U32x8(_mm256_andnot_si256(_mm256_castps_si256(m.0), u.0)) }
        }
    }
}
