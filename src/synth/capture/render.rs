//! Multi-view rendering of the ground truth with the textured rasterizer ([`crate::synth::raster`])
//! and writing of the images in the ActorsHQ layout ([`CaptureWriter`]).
//!
//! Per view: RGB with the background removed (black where nothing is hit), the foreground mask
//! (covered fraction of the `s × s` supersamples) and the cloth mask (fraction of supersamples
//! whose nearest surface is the garment, so cloth mask ≤ mask everywhere). Views are rendered
//! and written in parallel (rayon); each file is written atomically.

use super::simulate::ClothRun;
use super::subject::Subject;
use crate::Result;
use crate::capture::{Camera, CaptureWriter};
use crate::geometry::Mesh;
use crate::synth::raster::{RenderedFrame, Shading, Surface, render};
use glam::DVec3;
use indicatif::ProgressBar;
use ndarray::{Array2, Array3};
use rayon::prelude::*;

/// The body and garment meshes of one frame.
pub struct FrameMeshes {
    pub body: Mesh,
    pub cloth: Mesh,
}

fn mesh_of(points: &[DVec3], faces: &[[usize; 3]]) -> Result<Mesh> {
    Mesh::new(
        points.iter().map(|p| p.as_vec3()).collect(),
        faces.iter().map(|f| f.map(|v| v as u32)).collect(),
    )
}

/// Meshes of every frame of `run`.
pub fn frame_meshes(run: &ClothRun) -> Result<Vec<FrameMeshes>> {
    run.body
        .iter()
        .zip(&run.cloth)
        .map(|(y, x)| {
            Ok(FrameMeshes {
                body: mesh_of(y, &run.body_faces)?,
                cloth: mesh_of(x, &run.cloth_faces)?,
            })
        })
        .collect()
}

/// Renders one view of one frame.
pub fn render_view(
    subject: &Subject,
    meshes: &FrameMeshes,
    camera: &Camera,
    supersample: u32,
) -> RenderedFrame {
    let surfaces = [
        Surface {
            mesh: &meshes.body,
            uvs: Some(&subject.body_look.uvs),
            texture: &subject.body_look.texture,
            label: 0.0,
        },
        Surface {
            mesh: &meshes.cloth,
            uvs: Some(&subject.garment.uvs),
            texture: &subject.garment.texture,
            label: 1.0,
        },
    ];
    render(&surfaces, camera, &Shading::default(), supersample)
}

/// The frame's buffers as the writer's arrays: RGB `[H, W, 3]`, mask and cloth mask `[H, W]`.
pub fn frame_arrays(f: &RenderedFrame) -> (Array3<f32>, Array2<f32>, Array2<f32>) {
    let (w, h) = (f.width as usize, f.height as usize);
    let rgb = Array3::from_shape_fn((h, w, 3), |(y, x, c)| f.rgb[y * w + x][c]);
    let mask = Array2::from_shape_fn((h, w), |(y, x)| f.mask[y * w + x]);
    let cloth = Array2::from_shape_fn((h, w), |(y, x)| f.label[y * w + x].min(f.mask[y * w + x]));
    (rgb, mask, cloth)
}

/// Renders every frame from every camera and writes rgbs/, masks/ and cloth_masks/ under the
/// writer's root; returns the number of images written.
pub fn render_and_write(
    writer: &CaptureWriter,
    cameras: &[(String, Camera)],
    subject: &Subject,
    frames: &[FrameMeshes],
    supersample: u32,
    progress: &ProgressBar,
) -> Result<usize> {
    let jobs: Vec<(usize, usize)> = (0..frames.len())
        .flat_map(|t| (0..cameras.len()).map(move |c| (t, c)))
        .collect();
    jobs.par_iter()
        .map(|&(t, c)| {
            let (name, camera) = &cameras[c];
            let img = render_view(subject, &frames[t], camera, supersample);
            let (rgb, mask, cloth) = frame_arrays(&img);
            writer.write_rgb(name, t as u32, &rgb)?;
            writer.write_mask(name, t as u32, &mask)?;
            writer.write_cloth_mask(name, t as u32, &cloth)?;
            progress.inc(1);
            Ok(())
        })
        .collect::<Result<Vec<()>>>()?;
    Ok(jobs.len())
}
