//! An independent textured-triangle rasterizer for ground-truth images (issue #5).
//!
//! It shares nothing with the Gaussian splatter, so images it renders are a fair target for
//! reconstruction: a z-buffer over `s × s` supersamples per pixel, perspective-correct
//! barycentric interpolation of UVs and vertex normals, bilinear texture lookup, and
//! two-sided Lambert + ambient shading from a fixed directional light:
//!
//! `c = albedo · (ambient + diffuse · max(0, n·l))`, with `n` flipped to face the camera.
//!
//! Each pixel's RGB is the mean over its samples with black where nothing was hit (background
//! removed, as in ActorsHQ), the mask is the covered fraction, and the label channel is the mean
//! of the surfaces' labels (0 body, 1 clothing) over the samples.
//!
//! Triangles with a vertex at or behind the near plane are skipped (synthetic subjects always
//! lie well in front of every camera).

use crate::capture::Camera;
use crate::geometry::Mesh;
use crate::synth::texture::Texture;
use glam::{Vec2, Vec3};

/// One textured surface to draw.
#[derive(Debug, Clone, Copy)]
pub struct Surface<'a> {
    pub mesh: &'a Mesh,
    /// Per-face corner UVs (one `[Vec2; 3]` per face); `None` samples the texture at (0.5, 0.5).
    pub uvs: Option<&'a [[Vec2; 3]]>,
    pub texture: &'a Texture,
    /// Value written to the label channel: 0 body, 1 clothing.
    pub label: f32,
}

/// Lighting for [`render`].
#[derive(Debug, Clone, Copy)]
pub struct Shading {
    /// Unit direction from the surface towards the light.
    pub light_dir: Vec3,
    pub ambient: f32,
    pub diffuse: f32,
}

impl Default for Shading {
    fn default() -> Self {
        Self {
            light_dir: Vec3::new(0.3, 0.8, 0.5).normalize(),
            ambient: 0.35,
            diffuse: 0.65,
        }
    }
}

/// A rendered frame: row-major `width × height` buffers.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedFrame {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<Vec3>,
    pub mask: Vec<f32>,
    pub label: Vec<f32>,
}

impl RenderedFrame {
    #[inline]
    pub fn index(&self, x: u32, y: u32) -> usize {
        (y * self.width + x) as usize
    }
}

/// Per-sample state of the supersampled z-buffer.
struct SampleBuffer {
    width: usize,
    height: usize,
    depth: Vec<f32>,
    color: Vec<Vec3>,
    label: Vec<f32>,
}

/// Renders `surfaces` from `camera` with `supersample × supersample` samples per pixel.
pub fn render(
    surfaces: &[Surface],
    camera: &Camera,
    shading: &Shading,
    supersample: u32,
) -> RenderedFrame {
    let s = supersample.max(1);
    let (w, h) = ((camera.width * s) as usize, (camera.height * s) as usize);
    let mut buf = SampleBuffer {
        width: w,
        height: h,
        depth: vec![f32::INFINITY; w * h],
        color: vec![Vec3::ZERO; w * h],
        label: vec![0.0; w * h],
    };
    let light = shading.light_dir.normalize_or_zero();
    let eye = camera.center();
    for surface in surfaces {
        let normals = surface.mesh.vertex_normals();
        let cam_pts: Vec<Vec3> = surface
            .mesh
            .positions
            .iter()
            .map(|&p| camera.to_camera(p))
            .collect();
        for (f, face) in surface.mesh.faces.iter().enumerate() {
            let idx = face.map(|v| v as usize);
            let pc = idx.map(|i| cam_pts[i]);
            if pc.iter().any(|p| p.z <= camera.near) {
                continue;
            }
            // Supersampled screen positions.
            let scr = pc.map(|p| {
                Vec2::new(
                    (camera.fx * p.x / p.z + camera.cx) * s as f32,
                    (camera.fy * p.y / p.z + camera.cy) * s as f32,
                )
            });
            let area = edge(scr[0], scr[1], scr[2]);
            if area.abs() < 1e-12 {
                continue;
            }
            let uv = surface.uvs.map_or([Vec2::splat(0.5); 3], |u| u[f]);
            let world = idx.map(|i| surface.mesh.positions[i]);
            let nrm = idx.map(|i| normals[i]);
            let inv_z = pc.map(|p| 1.0 / p.z);
            let min = scr[0].min(scr[1]).min(scr[2]);
            let max = scr[0].max(scr[1]).max(scr[2]);
            let x0 = (min.x - 0.5).ceil().max(0.0) as usize;
            let y0 = (min.y - 0.5).ceil().max(0.0) as usize;
            let x1 = ((max.x - 0.5).floor() as i64).min(w as i64 - 1);
            let y1 = ((max.y - 0.5).floor() as i64).min(h as i64 - 1);
            if x1 < x0 as i64 || y1 < y0 as i64 {
                continue;
            }
            for y in y0..=y1 as usize {
                for x in x0..=x1 as usize {
                    let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                    // Screen-space barycentrics (top-left rule is unnecessary: shared edges
                    // resolve by depth, and coverage ties change a sample, not a pixel mean).
                    let b0 = edge(scr[1], scr[2], p) / area;
                    let b1 = edge(scr[2], scr[0], p) / area;
                    let b2 = 1.0 - b0 - b1;
                    if b0 < 0.0 || b1 < 0.0 || b2 < 0.0 {
                        continue;
                    }
                    // Perspective-correct weights.
                    let pw = [b0 * inv_z[0], b1 * inv_z[1], b2 * inv_z[2]];
                    let sum = pw[0] + pw[1] + pw[2];
                    let z = 1.0 / sum;
                    let i = y * buf.width + x;
                    if z >= buf.depth[i] {
                        continue;
                    }
                    let wgt = [pw[0] * z, pw[1] * z, pw[2] * z];
                    let tex_uv = uv[0] * wgt[0] + uv[1] * wgt[1] + uv[2] * wgt[2];
                    let point = world[0] * wgt[0] + world[1] * wgt[1] + world[2] * wgt[2];
                    let mut n =
                        (nrm[0] * wgt[0] + nrm[1] * wgt[1] + nrm[2] * wgt[2]).normalize_or_zero();
                    if n.dot(point - eye) > 0.0 {
                        n = -n;
                    }
                    let albedo = surface.texture.sample(tex_uv);
                    let lit = shading.ambient + shading.diffuse * n.dot(light).max(0.0);
                    buf.depth[i] = z;
                    buf.color[i] = albedo * lit;
                    buf.label[i] = surface.label;
                }
            }
        }
    }
    resolve(&buf, camera.width, camera.height, s)
}

/// Signed twice-area of (a, b, p): positive when p is left of a→b in y-down screen space.
#[inline]
fn edge(a: Vec2, b: Vec2, p: Vec2) -> f32 {
    (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x)
}

/// Box-filters the supersamples down to pixels.
fn resolve(buf: &SampleBuffer, width: u32, height: u32, s: u32) -> RenderedFrame {
    let n = (width * height) as usize;
    let mut rgb = vec![Vec3::ZERO; n];
    let mut mask = vec![0.0; n];
    let mut label = vec![0.0; n];
    let inv = 1.0 / (s * s) as f32;
    for py in 0..height as usize {
        for px in 0..width as usize {
            let (mut c, mut m, mut l) = (Vec3::ZERO, 0.0, 0.0);
            for sy in 0..s as usize {
                for sx in 0..s as usize {
                    let i = (py * s as usize + sy) * buf.width + px * s as usize + sx;
                    if buf.depth[i].is_finite() {
                        c += buf.color[i];
                        m += 1.0;
                        l += buf.label[i];
                    }
                }
            }
            let o = py * width as usize + px;
            rgb[o] = (c * inv).clamp(Vec3::ZERO, Vec3::ONE);
            mask[o] = m * inv;
            label[o] = l * inv;
        }
    }
    debug_assert_eq!(buf.height, (height * s) as usize);
    RenderedFrame {
        width,
        height,
        rgb,
        mask,
        label,
    }
}
