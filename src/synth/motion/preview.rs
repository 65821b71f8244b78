//! Preview renders of a motion: the posed body (striped, cylindrically mapped texture so twists
//! show) on a checker floor, from a front and a side camera that follow the root, drawn with
//! the ground-truth rasterizer ([`crate::synth::raster`]) and written as PNG.

use crate::body::{BodyModel, BodySequence, posed_mesh};
use crate::capture::Camera;
use crate::geometry::Mesh;
use crate::synth::raster::{RenderedFrame, Shading, Surface, render};
use crate::synth::texture::{Texture, garment_texture};
use crate::{Error, Result};
use burn::tensor::Device;
use glam::{Vec2, Vec3};
use std::f32::consts::TAU;
use std::path::{Path, PathBuf};

/// Camera distance from the subject (metres) and vertical field of view (rad).
const CAMERA_DISTANCE: f32 = 4.0;
const CAMERA_FOV: f32 = 0.62;

/// Per-face corner UVs: `u` the angle about the vertical axis through the body's rest centre
/// (seam-corrected per face), `v` the rest height.
fn cylinder_uvs(model: &BodyModel) -> Vec<[Vec2; 3]> {
    let pts: Vec<Vec3> = model
        .v_template
        .rows()
        .into_iter()
        .map(|r| Vec3::new(r[0], r[1], r[2]))
        .collect();
    let (lo, hi) = pts
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| {
            (a.min(p.y), b.max(p.y))
        });
    let uv = |p: Vec3| {
        Vec2::new(
            p.x.atan2(p.z) / TAU + 0.5,
            1.0 - (p.y - lo) / (hi - lo).max(1e-6),
        )
    };
    model
        .faces
        .iter()
        .map(|f| {
            let mut c = f.map(|i| uv(pts[i as usize]));
            for k in 1..3 {
                if c[k].x - c[0].x > 0.5 {
                    c[k].x -= 1.0;
                } else if c[0].x - c[k].x > 0.5 {
                    c[k].x += 1.0;
                }
            }
            c
        })
        .collect()
}

/// A square floor of half-size `r` at height `y` centred under `centre`, as two triangles.
fn floor(centre: Vec3, y: f32, r: f32) -> (Mesh, Vec<[Vec2; 3]>) {
    let p =
        [(-r, -r), (r, -r), (r, r), (-r, r)].map(|(x, z)| Vec3::new(centre.x + x, y, centre.z + z));
    let uv = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].map(|(u, v)| Vec2::new(u, v));
    let faces = vec![[0, 1, 2], [0, 2, 3]];
    let uvs = faces
        .iter()
        .map(|f: &[u32; 3]| f.map(|i| uv[i as usize]))
        .collect();
    (Mesh::new(p.to_vec(), faces).expect("finite quad"), uvs)
}

/// Renders frame `t` of `seq` from the front (+Z, the way the body faces) and the side (+X).
pub fn render_frame(
    model: &BodyModel,
    seq: &BodySequence,
    t: usize,
    size: u32,
    device: &Device,
) -> Result<[RenderedFrame; 2]> {
    let params = seq.frame(t)?;
    let mesh = posed_mesh(model, &params, device)?;
    let uvs = cylinder_uvs(model);
    let body_tex = garment_texture(128, Vec3::new(0.85, 0.62, 0.5), Vec3::new(0.2, 0.3, 0.8), 7);
    let floor_y = model
        .v_template
        .column(1)
        .iter()
        .fold(f32::INFINITY, |a, &b| a.min(b));
    let root = Vec3::new(params.transl[0], 0.0, params.transl[2]);
    let (floor_mesh, floor_uvs) = floor(root, floor_y, 1.5);
    let floor_tex = Texture::from_fn(64, 64, |u, v| {
        let c = (((u * 8.0) as i32 + (v * 8.0) as i32) % 2) as f32;
        Vec3::splat(0.35 + 0.3 * c)
    });
    let surfaces = [
        Surface {
            mesh: &mesh,
            uvs: Some(&uvs),
            texture: &body_tex,
            label: 0.0,
        },
        Surface {
            mesh: &floor_mesh,
            uvs: Some(&floor_uvs),
            texture: &floor_tex,
            label: 1.0,
        },
    ];
    let target = root;
    let cams = [Vec3::Z, Vec3::X].map(|dir| {
        Camera::look_at(
            target + dir * CAMERA_DISTANCE + Vec3::Y * 0.4,
            target,
            Vec3::Y,
            CAMERA_FOV,
            size,
            size,
        )
    });
    let shading = Shading::default();
    let [a, b] = cams;
    Ok([
        render(&surfaces, &a?, &shading, 2),
        render(&surfaces, &b?, &shading, 2),
    ])
}

/// Encodes a rendered frame as 8-bit RGB PNG bytes.
pub fn png_bytes(frame: &RenderedFrame) -> Result<Vec<u8>> {
    let mut img = image::RgbImage::new(frame.width, frame.height);
    for (i, px) in img.pixels_mut().enumerate() {
        let c = frame.rgb[i];
        *px = image::Rgb([c.x, c.y, c.z].map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8));
    }
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::invalid("png encoding", e.to_string()))?;
    Ok(bytes)
}

/// Renders `count` evenly spaced frames (first and last included) from both cameras into `dir`
/// as `frameFFFFFF_front.png` / `frameFFFFFF_side.png`; returns the files written.
pub fn write_previews(
    model: &BodyModel,
    seq: &BodySequence,
    dir: &Path,
    count: usize,
    size: u32,
    device: &Device,
    progress: &indicatif::ProgressBar,
) -> Result<Vec<PathBuf>> {
    let n = seq.frame_count();
    let count = count.clamp(1, n);
    let frames: Vec<usize> = if count == 1 {
        vec![0]
    } else {
        (0..count).map(|i| i * (n - 1) / (count - 1)).collect()
    };
    progress.set_length(frames.len() as u64);
    let mut written = Vec::new();
    for t in frames {
        let [front, side] = render_frame(model, seq, t, size, device)?;
        for (img, view) in [(front, "front"), (side, "side")] {
            let path = dir.join(format!("frame{t:06}_{view}.png"));
            crate::io::write_atomic(&path, &png_bytes(&img)?)?;
            written.push(path);
        }
        progress.inc(1);
    }
    progress.finish_and_clear();
    Ok(written)
}
