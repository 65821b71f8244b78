//! Ground truth that real captures never have, and the (optionally noisy) body parameters.
//!
//! - `cloth.npz` in the layout `pica cloth eval` reads ([`crate::cloth::eval::EvalSequence`]):
//!   `cloth_positions [T, V, 3]`, `cloth_faces [F, 3]`, `cloth_rest [V, 3]`, `material [4]`,
//!   `body_positions [T, Vb, 3]`, `body_faces [Fb, 3]`, `pinned [P]`, `fps []`.
//! - `garment_rest.obj`: the garment's rest mesh (with its UVs), the cloth's vertex order.
//! - `material.json`: ρ by name and as the `[density, μ, λ, k]` array.
//! - Noisy parameters: `x̃ = x + σ·n`, `n ~ N(0, 1)` per component, on the root orientation and
//!   the joints that the `smpl_params` layout stores (the SMPL-X body roles), and on the
//!   translation; drawn from a SplitMix64 stream of the seed with Box–Muller, so the same seed
//!   gives the same bytes on every platform.

use super::config::NoiseConfig;
use super::simulate::ClothRun;
use crate::Result;
use crate::body::{BodyModel, BodySequence};
use crate::cloth::Material;
use crate::geometry::{ObjMesh, write_obj};
use crate::io::npz::NpzOut;
use crate::synth::motion::rig::{Role, Skeleton};
use glam::DVec3;
use ndarray::{Array0, Array1, Array2, Array3};
use serde::Serialize;
use std::path::{Path, PathBuf};

fn frames_array(frames: &[Vec<DVec3>]) -> Array3<f32> {
    let (t, v) = (frames.len(), frames.first().map_or(0, |f| f.len()));
    Array3::from_shape_fn((t, v, 3), |(i, j, k)| frames[i][j][k] as f32)
}

fn faces_array(faces: &[[usize; 3]]) -> Array2<i64> {
    Array2::from_shape_fn((faces.len(), 3), |(i, k)| faces[i][k] as i64)
}

/// Writes the ground-truth cloth sequence (module docs).
pub fn write_cloth_npz(
    path: &Path,
    run: &ClothRun,
    rest: &[DVec3],
    material: &Material,
    fps: f64,
) -> Result<PathBuf> {
    let mut out = NpzOut::create(path)?;
    out.add("cloth_positions", &frames_array(&run.cloth))?;
    out.add("cloth_faces", &faces_array(&run.cloth_faces))?;
    out.add(
        "cloth_rest",
        &Array2::from_shape_fn((rest.len(), 3), |(v, k)| rest[v][k] as f32),
    )?;
    out.add("material", &Array1::from(material.to_array().to_vec()))?;
    out.add("body_positions", &frames_array(&run.body))?;
    out.add("body_faces", &faces_array(&run.body_faces))?;
    let pinned: Vec<i64> = run.pinned.iter().map(|&v| v as i64).collect();
    out.add("pinned", &Array1::from(pinned))?;
    out.add("fps", &Array0::from_elem((), fps))?;
    out.finish()
}

/// `material.json`.
#[derive(Debug, Serialize)]
struct MaterialFile<'a> {
    material: &'a Material,
    /// `[density kg/m², μ Pa, λ Pa, k N·m]`.
    rho: [f32; 4],
}

pub fn write_material_json(path: &Path, material: &Material) -> Result<()> {
    let text = serde_json::to_string_pretty(&MaterialFile {
        material,
        rho: material.to_array(),
    })
    .map_err(|e| crate::Error::invalid("material.json", e.to_string()))?;
    crate::io::write_atomic(path, text.as_bytes())
}

/// Writes the garment rest mesh (with UVs) as OBJ.
pub fn write_garment_obj(path: &Path, obj: &ObjMesh) -> Result<()> {
    write_obj(path, obj)
}

/// SplitMix64: a tiny, portable, seedable generator.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1].
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller, cosine branch).
    fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// `seq` with Gaussian noise on pose and translation (module docs); `seq` itself when both
/// deviations are 0. `stream` separates the draws of different sequences under one seed.
pub fn noisy_sequence(
    model: &BodyModel,
    seq: &BodySequence,
    noise: &NoiseConfig,
    seed: u64,
    stream: u64,
) -> Result<BodySequence> {
    if noise.pose_std == 0.0 && noise.transl_std == 0.0 {
        return Ok(seq.clone());
    }
    let mut rng = SplitMix64(seed ^ stream.wrapping_mul(0xd134_2543_de82_ef95));
    let skel = Skeleton::resolve(model)?;
    let stored: Vec<usize> = Role::ALL.iter().skip(1).map(|&r| skel.joint(r)).collect();
    let mut go = seq.global_orient().clone();
    let mut jp = seq.joint_pose().clone();
    let mut tr = seq.transl().clone();
    let (ps, ts) = (noise.pose_std, noise.transl_std);
    for t in 0..seq.frame_count() {
        for c in 0..3 {
            go[[t, c]] += (ps * rng.normal()) as f32;
        }
        for &j in &stored {
            for c in 0..3 {
                jp[[t, j - 1, c]] += (ps * rng.normal()) as f32;
            }
        }
        for c in 0..3 {
            tr[[t, c]] += (ts * rng.normal()) as f32;
        }
    }
    BodySequence::new(
        seq.source(),
        seq.fps(),
        seq.betas().to_vec(),
        go,
        jp,
        seq.expression().clone(),
        tr,
    )
}
