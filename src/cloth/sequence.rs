//! Cloth sequences on disk: one `.npz` holding a garment's positions per frame, its faces, the
//! material and the frame rate, optionally the body mesh per frame; OBJ per frame on request.
//!
//! Arrays: `positions` (T, V, 3) float32 m; `faces` (F, 3) int64; `material` (4,) float32
//! `[density kg/m², μ Pa, λ Pa, k N·m]`; `fps` () float64; optional `pinned` (P,) int64 (vertices
//! held by hard constraints); optional `body_positions` (T, Vb, 3) float32 and `body_faces`
//! (Fb, 3) int64. A body motion file (the input of
//! `pica cloth simulate --body-motion`) holds `positions`/`faces` or `body_positions`/`body_faces`
//! — or is a body model (`v_template`, `f`), read as a static body.

use crate::cloth::Material;
use crate::io::npz::{NpzArchive, NpzOut, check_shape};
use crate::{Error, Result};
use glam::DVec3;
use ndarray::{Array0, Array1, Array2, Array3, ArrayD};
use std::path::{Path, PathBuf};

/// A body mesh over time: shared faces (outward winding), positions per frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyMotion {
    pub faces: Vec<[usize; 3]>,
    pub frames: Vec<Vec<DVec3>>,
}

impl BodyMotion {
    /// Checks that every frame has the same vertex count and every face index is in range.
    pub fn new(faces: Vec<[usize; 3]>, frames: Vec<Vec<DVec3>>) -> Result<Self> {
        let nv = frames.first().map_or(0, |f| f.len());
        if frames.is_empty() || nv == 0 {
            return Err(Error::invalid(
                "body motion",
                "it has no frames or no vertices",
            ));
        }
        if let Some(t) = frames.iter().position(|f| f.len() != nv) {
            return Err(Error::invalid(
                "body motion",
                format!(
                    "frame {t} has {} vertices, frame 0 has {nv}",
                    frames[t].len()
                ),
            ));
        }
        if let Some(fi) = faces.iter().position(|f| f.iter().any(|&v| v >= nv)) {
            return Err(Error::invalid(
                "body motion",
                format!("face {fi} = {:?} indexes past the {nv} vertices", faces[fi]),
            ));
        }
        Ok(Self { faces, frames })
    }

    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// Writes `positions (T, V, 3)` and `faces (F, 3)` atomically (what [`Self::load_npz`]
    /// and `pica cloth simulate --body-motion` read).
    pub fn save_npz(&self, path: &Path) -> Result<PathBuf> {
        let mut out = NpzOut::create(path)?;
        out.add("positions", &frames_array(&self.frames))?;
        out.add("faces", &faces_array(&self.faces))?;
        out.finish()
    }

    /// Reads a body motion `.npz` (`positions`+`faces` or `body_positions`+`body_faces`), or a
    /// body model file (SMPL-X layout `v_template` (V, 3) + `f`) as a single static frame.
    pub fn load_npz(path: &Path) -> Result<Self> {
        let mut a = NpzArchive::open(path)?;
        if !a.has("positions") && !a.has("body_positions") && a.has("v_template") {
            let v = a.f32("v_template")?;
            a.check_shape("v_template", &v, &[None, Some(3)])?;
            let frame: Vec<DVec3> = (0..v.shape()[0])
                .map(|i| DVec3::new(v[[i, 0]] as f64, v[[i, 1]] as f64, v[[i, 2]] as f64))
                .collect();
            let faces = read_faces(&mut a, "f", frame.len())?;
            return Self::new(faces, vec![frame])
                .map_err(|e| Error::format(path, "v_template", e.to_string()));
        }
        let (pn, fname) = if a.has("body_positions") {
            ("body_positions", "body_faces")
        } else {
            ("positions", "faces")
        };
        let frames = read_frames(&mut a, pn)?;
        let nv = frames[0].len();
        let faces = read_faces(&mut a, fname, nv)?;
        Self::new(faces, frames).map_err(|e| Error::format(path, pn, e.to_string()))
    }
}

/// A simulated garment sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct ClothSequence {
    pub faces: Vec<[usize; 3]>,
    /// Positions per frame.
    pub frames: Vec<Vec<DVec3>>,
    pub material: Material,
    pub fps: f64,
    /// The body the garment was simulated on, one mesh per frame (same count as `frames`).
    pub body: Option<BodyMotion>,
    /// Vertices held by hard constraints during the simulation (their gradient is a constraint
    /// force, so metrics such as HOOD's gradient norm should leave them out).
    pub pinned: Vec<usize>,
}

fn read_frames(a: &mut NpzArchive, name: &str) -> Result<Vec<Vec<DVec3>>> {
    let arr = a.f32(name)?;
    a.check_shape(name, &arr, &[None, None, Some(3)])?;
    let s = arr.shape().to_vec();
    if s[0] == 0 || s[1] == 0 {
        return Err(Error::format(
            a.path(),
            name,
            "at least one frame and one vertex (shape (T, V, 3) with T, V ≥ 1)",
        ));
    }
    Ok((0..s[0])
        .map(|t| {
            (0..s[1])
                .map(|v| {
                    DVec3::new(
                        arr[[t, v, 0]] as f64,
                        arr[[t, v, 1]] as f64,
                        arr[[t, v, 2]] as f64,
                    )
                })
                .collect()
        })
        .collect())
}

fn read_faces(a: &mut NpzArchive, name: &str, nv: usize) -> Result<Vec<[usize; 3]>> {
    let arr: ArrayD<i64> = a.i64(name)?;
    a.check_shape(name, &arr, &[None, Some(3)])?;
    let n = arr.shape()[0];
    let mut faces = Vec::with_capacity(n);
    for f in 0..n {
        let tri = [arr[[f, 0]], arr[[f, 1]], arr[[f, 2]]];
        if tri.iter().any(|&v| v < 0 || v as usize >= nv) {
            return Err(Error::format(
                a.path(),
                name,
                format!("vertex indices in [0, {nv}); face {f} is {tri:?}"),
            ));
        }
        faces.push(tri.map(|v| v as usize));
    }
    Ok(faces)
}

fn frames_array(frames: &[Vec<DVec3>]) -> Array3<f32> {
    let (t, v) = (frames.len(), frames.first().map_or(0, |f| f.len()));
    Array3::from_shape_fn((t, v, 3), |(i, j, k)| frames[i][j][k] as f32)
}

fn faces_array(faces: &[[usize; 3]]) -> Array2<i64> {
    Array2::from_shape_fn((faces.len(), 3), |(i, k)| faces[i][k] as i64)
}

impl ClothSequence {
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// Writes the sequence atomically to `path`.
    pub fn save_npz(&self, path: &Path) -> Result<PathBuf> {
        let mut out = NpzOut::create(path)?;
        out.add("positions", &frames_array(&self.frames))?;
        out.add("faces", &faces_array(&self.faces))?;
        out.add("material", &Array1::from(self.material.to_array().to_vec()))?;
        out.add("fps", &Array0::from_elem((), self.fps))?;
        if !self.pinned.is_empty() {
            let p: Vec<i64> = self.pinned.iter().map(|&v| v as i64).collect();
            out.add("pinned", &Array1::from(p))?;
        }
        if let Some(b) = &self.body {
            out.add("body_positions", &frames_array(&b.frames))?;
            out.add("body_faces", &faces_array(&b.faces))?;
        }
        out.finish()
    }

    /// Reads and validates a sequence written by [`Self::save_npz`] (or numpy, same layout).
    pub fn load_npz(path: &Path) -> Result<Self> {
        let mut a = NpzArchive::open(path)?;
        let frames = read_frames(&mut a, "positions")?;
        let faces = read_faces(&mut a, "faces", frames[0].len())?;
        let m = a.f32("material")?;
        a.check_shape("material", &m, &[Some(4)])?;
        let material = Material::from_array([m[[0]], m[[1]], m[[2]], m[[3]]])
            .map_err(|e| Error::format(path, "material", e.to_string()))?;
        let fps = a.f32("fps")?;
        check_shape(path, "fps", fps.shape(), &[])?;
        let fps = fps.iter().next().copied().unwrap_or(0.0) as f64;
        if !(fps.is_finite() && fps > 0.0) {
            return Err(Error::format(path, "fps", format!("a rate > 0, got {fps}")));
        }
        let nv = frames[0].len();
        let pinned = match a.i64_opt("pinned")? {
            Some(p) => {
                a.check_shape("pinned", &p, &[None])?;
                let mut out = Vec::with_capacity(p.len());
                for &v in p.iter() {
                    if v < 0 || v as usize >= nv {
                        return Err(Error::format(
                            path,
                            "pinned",
                            format!("vertex indices in [0, {nv}), found {v}"),
                        ));
                    }
                    out.push(v as usize);
                }
                out
            }
            None => Vec::new(),
        };
        let body = if a.has("body_positions") {
            let bf = read_frames(&mut a, "body_positions")?;
            let faces = read_faces(&mut a, "body_faces", bf[0].len())?;
            if bf.len() != frames.len() {
                return Err(Error::format(
                    path,
                    "body_positions",
                    format!("{} frames like positions, found {}", frames.len(), bf.len()),
                ));
            }
            Some(BodyMotion::new(faces, bf)?)
        } else {
            None
        };
        Ok(Self {
            faces,
            frames,
            material,
            fps,
            body,
            pinned,
        })
    }

    /// Writes `cloth_NNNN.obj` (and `body_NNNN.obj` when a body is present) into `dir`.
    pub fn write_obj_frames(&self, dir: &Path) -> Result<Vec<PathBuf>> {
        crate::io::create_dir(dir)?;
        let mut written = Vec::new();
        for (t, x) in self.frames.iter().enumerate() {
            let p = dir.join(format!("cloth_{t:04}.obj"));
            write_obj(&p, x, &self.faces)?;
            written.push(p);
            if let Some(b) = &self.body {
                let p = dir.join(format!("body_{t:04}.obj"));
                write_obj(&p, &b.frames[t], &b.faces)?;
                written.push(p);
            }
        }
        Ok(written)
    }
}

/// Writes one triangle mesh as Wavefront OBJ (through `pica::geometry`, f32), atomically.
pub fn write_obj(path: &Path, positions: &[DVec3], faces: &[[usize; 3]]) -> Result<()> {
    let mesh = crate::geometry::Mesh::new(
        positions.iter().map(|p| p.as_vec3()).collect(),
        faces.iter().map(|f| f.map(|v| v as u32)).collect(),
    )?;
    crate::geometry::write_mesh_obj(path, &mesh)
}

/// Reads a garment OBJ (through `pica::geometry`: vertices in file order, polygons
/// triangulated) as f64 positions and faces.
pub fn read_obj(path: &Path) -> Result<(Vec<DVec3>, Vec<[usize; 3]>)> {
    let obj = crate::geometry::read_obj(path)?;
    if obj.mesh.faces.is_empty() {
        return Err(Error::format(path, "f", "at least one triangle face"));
    }
    Ok((
        obj.mesh.positions.iter().map(|p| p.as_dvec3()).collect(),
        obj.mesh
            .faces
            .iter()
            .map(|f| f.map(|v| v as usize))
            .collect(),
    ))
}
