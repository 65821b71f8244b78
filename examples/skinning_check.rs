//! Skinning diagnosis without training (issue #18): poses a synthetic capture's ground-truth
//! rest garment (`garment_template.obj`) by LBS with the clean body parameters
//! (`ground_truth/smpl_params.npz`), once per skinning transfer, and compares it frame by frame
//! with the ground truth of `ground_truth/cloth.npz`:
//!
//! * `inside`: the share of garment vertices inside the posed body — the figure `pica eval`
//!   reports (signed distance to the closest body point along its face normal < 0);
//! * `inside(nv)`: the same by the collision loss's test, `(v_i − v_j)·n_j < 0` with `v_j` the
//!   nearest body vertex and `n_j` its area-weighted normal;
//! * `depth`: median and 95th percentile of how deep the inside vertices are (m), and the
//!   collision term's gradient per inside vertex at the median depth,
//!   `λ·3·(ε + depth)²/V` with `configs/demo.toml`'s λ = 1000, ε = 2 mm;
//! * `err`: mean / 95th-percentile distance to the simulated garment's vertices.
//!
//! Run: `cargo run --release --example skinning_check -- CAPTURE [nearest] [smoothed:RADIUS:SCALE:SAMPLES] …`

#![allow(deprecated)] // Device::ndarray

use anyhow::{Context, Result, bail};
use glam::{DVec3, Vec3};
use pica::avatar::{SkinningConfig, SkinningTransfer, transfer_weights};
use pica::body::{BodyModel, BodyTensors, PoseBatch, lbs, load_smpl_params};
use pica::cloth::energy::BodySurface;
use pica::cloth::eval::{EvalSequence, penetration_fraction};
use pica::geometry::{Mesh, PointTree, read_obj, vertex_normals};
use std::path::PathBuf;

fn parse_transfer(arg: &str) -> Result<(String, SkinningConfig)> {
    let parts: Vec<&str> = arg.split(':').collect();
    let mut c = SkinningConfig::default();
    match parts[0] {
        "nearest" => c.transfer = SkinningTransfer::Nearest,
        "smoothed" => {
            c.transfer = SkinningTransfer::Smoothed;
            if let Some(r) = parts.get(1) {
                c.radius = r.parse()?;
            }
            if let Some(s) = parts.get(2) {
                c.distance_scale = s.parse()?;
            }
            if let Some(n) = parts.get(3) {
                c.samples = n.parse()?;
            }
        }
        other => bail!("unknown transfer {other:?}: nearest or smoothed[:radius:scale:samples]"),
    }
    Ok((arg.to_string(), c))
}

/// Fraction of `cloth` with `(v − v_j)·n_j < 0`, `v_j` the nearest body vertex.
fn nearest_vertex_inside(cloth: &[Vec3], body: &[Vec3], faces: &[[u32; 3]]) -> Result<f64> {
    let normals = vertex_normals(&Mesh::new(body.to_vec(), faces.to_vec())?);
    let tree = PointTree::new(body)?;
    let n = tree.nearest_batch(cloth)?;
    let inside = cloth
        .iter()
        .zip(&n)
        .filter(|(p, nb)| {
            let j = nb.index as usize;
            (**p - body[j]).dot(normals[j]) < 0.0
        })
        .count();
    Ok(inside as f64 / cloth.len() as f64)
}

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let capture = PathBuf::from(
        args.next()
            .context("usage: skinning_check CAPTURE [transfer …]")?,
    );
    let mut transfers: Vec<(String, SkinningConfig)> =
        args.map(|a| parse_transfer(&a)).collect::<Result<_>>()?;
    if transfers.is_empty() {
        transfers = vec![parse_transfer("nearest")?, parse_transfer("smoothed")?];
    }
    let body = BodyModel::load_npz(capture.join("body_model.npz"))?;
    let garment = read_obj(&capture.join("garment_template.obj"))?.mesh;
    let gt = EvalSequence::load_npz(capture.join("ground_truth/cloth.npz"))?;
    let gt_body = gt
        .body
        .as_ref()
        .context("cloth.npz without body_positions")?;
    if gt.rest.len() != garment.vertex_count() {
        bail!(
            "garment_template.obj has {} vertices, cloth.npz {}",
            garment.vertex_count(),
            gt.rest.len()
        );
    }
    let rest_gap = garment
        .positions
        .iter()
        .zip(&gt.rest)
        .map(|(a, b)| (a.as_dvec3() - *b).length())
        .fold(0.0, f64::max);
    let seq = load_smpl_params(capture.join("ground_truth/smpl_params.npz"))?;
    let seq = pica::train::data::fit_sequence(&seq, &body)?;
    let t = seq.frame_count().min(gt.cloth.len());
    println!(
        "capture {}: garment {} vertices, body {} vertices, {t} frames; template vs cloth_rest max gap {:.2e} m",
        capture.display(),
        garment.vertex_count(),
        body.vertex_count(),
        rest_gap
    );
    let device = burn::tensor::Device::ndarray();
    let tensors = BodyTensors::new(&body, &device);
    let batch = PoseBatch::from_sequence(&seq, 0..t, &tensors)?;
    let out = lbs(&tensors, &batch)?;
    let body_lbs_gap = (0..t)
        .map(|f| {
            let v = pica::body::lbs::tensor_points(&out.vertices, f).unwrap();
            v.iter()
                .zip(&gt_body.frames[f])
                .map(|(a, b)| (a.as_dvec3() - *b).length())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    println!("LBS body vs cloth.npz body_positions: max gap {body_lbs_gap:.2e} m");
    // The ground truth's own figures.
    let mut gt_inside = 0.0;
    let mut gt_inside_nv = 0.0;
    for f in 0..t {
        let surface = BodySurface::new(&gt_body.frames[f], &gt_body.faces)?;
        gt_inside += penetration_fraction(&gt.cloth[f], surface, 0.0);
        let cloth: Vec<Vec3> = gt.cloth[f].iter().map(|p| p.as_vec3()).collect();
        let b: Vec<Vec3> = gt_body.frames[f].iter().map(|p| p.as_vec3()).collect();
        gt_inside_nv += nearest_vertex_inside(&cloth, &b, &gt_body.faces)?;
    }
    println!(
        "{:<28} inside {:>6.2}%  inside(nv) {:>6.2}%",
        "ground truth (simulated)",
        100.0 * gt_inside / t as f64,
        100.0 * gt_inside_nv / t as f64
    );
    let points = garment
        .positions
        .iter()
        .flat_map(|p| p.to_array())
        .collect::<Vec<f32>>();
    let points = burn::tensor::Tensor::<3>::from_data(
        burn::tensor::TensorData::new(points, [1, garment.vertex_count(), 3]),
        &device,
    )
    .repeat_dim(0, t);
    for (name, config) in &transfers {
        let start = std::time::Instant::now();
        let w = transfer_weights(&body, &garment.positions, config)?;
        let secs = start.elapsed().as_secs_f64();
        let wt = burn::tensor::Tensor::<2>::from_data(
            burn::tensor::TensorData::new(
                w.iter().copied().collect::<Vec<_>>(),
                [w.nrows(), w.ncols()],
            ),
            &device,
        );
        let posed = out.skin(wt, points.clone());
        let (mut inside, mut inside_nv, mut worst, mut err_mean) = (0.0, 0.0, 0.0f64, 0.0);
        let mut errs = Vec::new();
        let mut depths = Vec::new();
        for f in 0..t {
            let p: Vec<Vec3> = pica::body::lbs::tensor_points(&posed, f)?;
            let pd: Vec<DVec3> = p.iter().map(|x| x.as_dvec3()).collect();
            let surface = BodySurface::new(&gt_body.frames[f], &gt_body.faces)?;
            let fr = penetration_fraction(&pd, surface, 0.0);
            let corr = pica::cloth::energy::Correspondence::closest_points(&pd, surface);
            depths.extend(
                corr.signed_distances(&pd, surface)
                    .into_iter()
                    .filter(|&d| d < 0.0)
                    .map(|d| -d),
            );
            inside += fr;
            worst = worst.max(fr);
            let b: Vec<Vec3> = gt_body.frames[f].iter().map(|x| x.as_vec3()).collect();
            inside_nv += nearest_vertex_inside(&p, &b, &gt_body.faces)?;
            for (a, g) in pd.iter().zip(&gt.cloth[f]) {
                let e = (*a - *g).length();
                err_mean += e;
                errs.push(e);
            }
        }
        errs.sort_by(f64::total_cmp);
        let p95 = errs[(errs.len() as f64 * 0.95) as usize];
        depths.sort_by(f64::total_cmp);
        let q = |x: f64| {
            depths
                .get(((depths.len() as f64 * x) as usize).min(depths.len().saturating_sub(1)))
                .copied()
                .unwrap_or(0.0)
        };
        let (lambda, eps) = (1000.0, 0.002);
        let grad = lambda * 3.0 * (eps + q(0.5)).powi(2) / garment.vertex_count() as f64;
        println!(
            "{:<28} inside {:>6.2}% (worst frame {:>6.2}%)  inside(nv) {:>6.2}%  depth median {:.1} mm, p95 {:.1} mm (collision grad {:.1e})  err mean {:.1} mm, p95 {:.1} mm  [{:.2} s]",
            name,
            100.0 * inside / t as f64,
            100.0 * worst,
            100.0 * inside_nv / t as f64,
            1e3 * q(0.5),
            1e3 * q(0.95),
            grad,
            1e3 * err_mean / errs.len() as f64,
            1e3 * p95,
            secs
        );
    }
    Ok(())
}
