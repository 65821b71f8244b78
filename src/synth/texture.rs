//! Procedural RGB textures with real detail (stripes, checker, value noise, a logo-like patch),
//! sampled bilinearly with wrap-around. Colours are linear floats in [0, 1].

use glam::{Vec2, Vec3};

/// An RGB texture, row-major, `v = 0` at the top row.
#[derive(Debug, Clone)]
pub struct Texture {
    pub width: usize,
    pub height: usize,
    pub texels: Vec<Vec3>,
}

impl Texture {
    /// A texture from a function of `(u, v) ∈ [0,1)²` evaluated at texel centres.
    pub fn from_fn(width: usize, height: usize, f: impl Fn(f32, f32) -> Vec3) -> Self {
        assert!(width > 0 && height > 0, "texture size must be positive");
        let mut texels = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                let u = (x as f32 + 0.5) / width as f32;
                let v = (y as f32 + 0.5) / height as f32;
                texels.push(f(u, v).clamp(Vec3::ZERO, Vec3::ONE));
            }
        }
        Self {
            width,
            height,
            texels,
        }
    }

    /// A single-colour texture.
    pub fn solid(c: Vec3) -> Self {
        Self::from_fn(1, 1, |_, _| c)
    }

    #[inline]
    fn texel(&self, x: i64, y: i64) -> Vec3 {
        let x = x.rem_euclid(self.width as i64) as usize;
        let y = y.rem_euclid(self.height as i64) as usize;
        self.texels[y * self.width + x]
    }

    /// Bilinear lookup with wrap-around; texel centres at `(i + 0.5) / width`.
    pub fn sample(&self, uv: Vec2) -> Vec3 {
        let x = uv.x * self.width as f32 - 0.5;
        let y = uv.y * self.height as f32 - 0.5;
        let x0 = x.floor();
        let y0 = y.floor();
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let a = self.texel(x0, y0).lerp(self.texel(x0 + 1, y0), fx);
        let b = self.texel(x0, y0 + 1).lerp(self.texel(x0 + 1, y0 + 1), fx);
        a.lerp(b, fy)
    }
}

/// Integer hash → [0, 1) (a fixed, platform-independent mix so textures are byte-reproducible).
fn hash2(x: i32, y: i32, seed: u32) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ seed.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5bd1_e995);
    h ^= h >> 15;
    (h & 0x00ff_ffff) as f32 / 16_777_216.0
}

/// Smooth value noise in [0, 1] at `p` (cells of size 1), with smoothstep interpolation.
pub fn value_noise(p: Vec2, seed: u32) -> f32 {
    let i = p.floor();
    let f = p - i;
    let s = f * f * (Vec2::splat(3.0) - 2.0 * f);
    let (ix, iy) = (i.x as i32, i.y as i32);
    let a = hash2(ix, iy, seed);
    let b = hash2(ix + 1, iy, seed);
    let c = hash2(ix, iy + 1, seed);
    let d = hash2(ix + 1, iy + 1, seed);
    let top = a + (b - a) * s.x;
    let bottom = c + (d - c) * s.x;
    top + (bottom - top) * s.y
}

/// Three octaves of value noise in [0, 1].
pub fn fractal_noise(p: Vec2, seed: u32) -> f32 {
    let mut sum = 0.0;
    let mut amp = 0.5;
    let mut freq = 1.0;
    for o in 0..3 {
        sum += amp * value_noise(p * freq, seed.wrapping_add(o));
        amp *= 0.5;
        freq *= 2.0;
    }
    sum / 0.875
}

/// A garment texture: two-colour stripes along `v`, a checker band, fabric noise, and a
/// logo-like ring-and-bar patch near the centre.
pub fn garment_texture(size: usize, base: Vec3, accent: Vec3, seed: u32) -> Texture {
    Texture::from_fn(size, size, |u, v| {
        let stripe = ((v * 12.0).fract() < 0.5) as i32 as f32;
        let mut c = base.lerp(accent, 0.35 * stripe);
        if (0.70..0.80).contains(&v) {
            let check = (((u * 16.0) as i32 + (v * 40.0) as i32) % 2) as f32;
            c = c.lerp(Vec3::splat(0.95), 0.6 * check);
        }
        let n = fractal_noise(Vec2::new(u, v) * 24.0, seed);
        c *= 0.85 + 0.3 * n;
        let d = Vec2::new(u - 0.5, v - 0.35).length();
        if (0.05..0.075).contains(&d) || (d < 0.05 && (u - 0.5).abs() < 0.012) {
            c = accent * 0.3 + Vec3::splat(0.05);
        }
        c
    })
}

/// A skin texture: a base tone with low-frequency blotches and fine pores.
pub fn skin_texture(size: usize, tone: Vec3, seed: u32) -> Texture {
    Texture::from_fn(size, size, |u, v| {
        let low = fractal_noise(Vec2::new(u, v) * 6.0, seed);
        let fine = value_noise(Vec2::new(u, v) * 90.0, seed ^ 0x5a5a);
        tone * (0.88 + 0.18 * low + 0.06 * fine)
    })
}
