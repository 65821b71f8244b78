//! Cloth energy benchmark: the incremental potential (all six HOOD terms) and its gradient on
//! Burn's CPU backend, and the closest-point correspondence (exact f64 brute force; f32 BVH
//! build + query), for garments of about 500, 2 000 and 8 000 vertices over a body patch.
//!
//! Run (dev profile, no release build of burn needed):
//! `cargo bench --profile dev --bench cloth_energy`
//! Figures are medians of several runs, and ratios against the 500-vertex f64 forward pass
//! measured in the same process.

#![allow(deprecated)]

use burn::tensor::{DType, Device};
use glam::DVec3;
use pica::cloth::Material;
use pica::cloth::energy::{
    BodyStep, BodySurface, Correspondence, MaterialTensors, PotentialParams, incremental_potential,
    positions_tensor,
};
use pica::cloth::garment::Garment;
use pica::geometry::{Mesh, TriangleBvh};
use std::time::Instant;

fn grid(n: usize, size: f64, f: impl Fn(f64, f64) -> DVec3) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let mut p = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            let u = i as f64 / (n - 1) as f64 * size - size / 2.0;
            let w = j as f64 / (n - 1) as f64 * size - size / 2.0;
            p.push(f(u, w));
        }
    }
    let mut faces = Vec::with_capacity(2 * (n - 1) * (n - 1));
    for i in 0..n - 1 {
        for j in 0..n - 1 {
            let (a, b, c, d) = (
                i * n + j,
                (i + 1) * n + j,
                i * n + j + 1,
                (i + 1) * n + j + 1,
            );
            faces.push([a as u32, c as u32, d as u32]);
            faces.push([a as u32, d as u32, b as u32]);
        }
    }
    (p, faces)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn time(reps: usize, mut f: impl FnMut()) -> f64 {
    f(); // warm-up
    median(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

fn main() {
    let device = Device::ndarray().autodiff();
    let params = PotentialParams::default();
    // Body: a 40×40 bumpy patch (3 042 faces), static between t and t+1 except a small slide.
    let (body_t, body_faces) = grid(40, 1.2, |u, w| {
        DVec3::new(u, 0.02 * (6.0 * u).sin() * (5.0 * w).cos(), w)
    });
    let body_next: Vec<DVec3> = body_t
        .iter()
        .map(|p| *p + DVec3::new(2e-3, 0.0, 0.0))
        .collect();
    let surface = BodySurface::new(&body_t, &body_faces).unwrap();
    println!(
        "{:>8} {:>9} {:>12} {:>12} {:>12} {:>14} {:>14} {:>7}",
        "vertices",
        "faces",
        "brute ms",
        "bvh ms",
        "fwd f64 ms",
        "fwd+bwd f64 ms",
        "fwd+bwd f32 ms",
        "ratio"
    );
    let mut baseline = None;
    for side in [22usize, 45, 90] {
        let (rest, faces) = grid(side, 1.0, |u, w| {
            DVec3::new(
                u,
                0.03 + 0.02 * (6.0 * u).sin() * (5.0 * w).cos() + 0.1 * u * u,
                w,
            )
        });
        let garment = Garment::from_f64(rest.clone(), faces.clone()).unwrap();
        let x_t: Vec<DVec3> = rest.iter().map(|p| *p - DVec3::Y * 0.028).collect();
        let v_t = vec![DVec3::new(0.0, -1e-3, 0.0); rest.len()];
        let x_next: Vec<DVec3> = x_t
            .iter()
            .enumerate()
            .map(|(i, p)| *p + DVec3::new(1e-4 * (i as f64).sin(), -1.2e-3, 0.0))
            .collect();
        let mut corr = None;
        let t_corr = time(3, || {
            corr = Some(Correspondence::closest_points(&x_t, surface))
        });
        let corr = corr.unwrap();
        let t_bvh = time(3, || {
            let mesh = Mesh::new(
                body_t.iter().map(|p| p.as_vec3()).collect(),
                body_faces.clone(),
            )
            .unwrap();
            let bvh = TriangleBvh::new(&mesh).unwrap();
            let _ = Correspondence::from_bvh(&x_t, &bvh, surface).unwrap();
        });
        let run = |dtype: DType, backward: bool| {
            let g = garment.tensors(&device, dtype);
            let m = MaterialTensors::new(&Material::default(), &device, dtype);
            let contact = corr
                .tensors(&body_faces, params.friction.radius, &device, dtype)
                .unwrap();
            let y_t = positions_tensor(&body_t, &device, dtype);
            let y_next = positions_tensor(&body_next, &device, dtype);
            let xt = positions_tensor(&x_t, &device, dtype);
            let vt = positions_tensor(&v_t, &device, dtype);
            let x0 = positions_tensor(&x_next, &device, dtype);
            move || {
                let x = x0.clone().require_grad();
                let body = BodyStep {
                    y_t: y_t.clone(),
                    y_next: y_next.clone(),
                    contact: &contact,
                };
                let total =
                    incremental_potential(&g, &m, &x, &xt, &vt, Some(&body), &params).total();
                if backward {
                    let grads = total.backward();
                    let _ = x.grad(&grads).unwrap().into_data();
                } else {
                    let _ = total.into_data();
                }
            }
        };
        let t_fwd = time(7, run(DType::F64, false));
        let t_bwd64 = time(7, run(DType::F64, true));
        let t_bwd32 = time(7, run(DType::F32, true));
        let base = *baseline.get_or_insert(t_fwd);
        println!(
            "{:>8} {:>9} {:>12.2} {:>12.2} {:>12.2} {:>14.2} {:>14.2} {:>7.1}",
            rest.len(),
            faces.len(),
            t_corr * 1e3,
            t_bvh * 1e3,
            t_fwd * 1e3,
            t_bwd64 * 1e3,
            t_bwd32 * 1e3,
            t_bwd64 / base
        );
    }
    println!("ratio: fwd+bwd f64 time / fwd f64 time at the smallest size (same process)");
}
