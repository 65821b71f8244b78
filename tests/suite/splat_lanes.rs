//! The SIMD lanes of the CPU rasterizer: the vectorised `exp` against f64 (moved out of `src/` so
//! that `cargo test` does not compile the library twice).

use pica::splat::cpu::lanes::*;

#[test]
fn exp_f32_matches_f64_exp() {
    let mut worst = 0f64;
    let mut x = -87.0f32;
    while x <= 88.0 {
        let want = (x as f64).exp();
        worst = worst.max(((exp_f32(x) as f64) - want).abs() / want);
        x += 1.07e-3;
    }
    assert!(worst <= 3e-7, "max relative error {worst:e}");
    assert_eq!(exp_f32(0.0), 1.0);
    assert!(exp_f32(1e4).is_finite() && exp_f32(1e4) > 1e38);
    assert!(exp_f32(-1e4) >= 0.0 && exp_f32(-1e4) < 1e-37);
}

#[cfg(target_arch = "x86_64")]
#[test]
fn f32x8_exp_is_exp_f32_lane_by_lane() {
    if !has_avx2() {
        return;
    }
    #[target_feature(enable = "avx2")]
    fn lanes(x: &[f32]) -> [f32; 8] {
        let mut out = [0f32; 8];
        F32x8::load(x).exp().store(&mut out);
        out
    }
    let mut x = -100.0f32;
    while x <= 100.0 {
        let group: [f32; 8] = std::array::from_fn(|i| x + i as f32 * 0.37);
        // SAFETY: AVX2 is present (checked above).
        let got = unsafe { lanes(&group) };
        for (g, &v) in got.iter().zip(&group) {
            assert_eq!(g.to_bits(), exp_f32(v).to_bits(), "exp({v})");
        }
        x += 0.77;
    }
}
