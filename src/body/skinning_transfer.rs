//! Skinning weights for points near a body (a garment, a clothed template), transferred from the
//! body's vertices.
//!
//! A tight garment can copy the nearest body vertex's weights. A loose one cannot: a skirt's hem
//! between the legs would take the left leg's weights on one side of a line and the right leg's
//! on the other, and split when the legs part. SSCH and HOOD (`utils/mesh_creation.py`,
//! `n_samples_lbs`; `research/anchor-hood.md` §5.1) average the body's weights over many samples
//! around each point instead. [`smoothed_skinning_weights`] is the deterministic version of that
//! average: a Gaussian kernel over the body vertices, measured from the nearest one,
//!
//! `w(x) = Σ_v a_v k_v W_v / Σ_v a_v k_v`,  `k_v = exp(−(|x − b_v|² − d₀²) / (2σ²))`,
//!
//! where `b_v` are the body's vertex positions, `a_v` their (barycentric) areas so a densely
//! meshed region does not dominate, `W_v` their weight rows and `d₀ = min_v |x − b_v|`; the sum
//! runs over the vertices with `|x − b_v|² ≤ d₀² + (3σ)²`. Subtracting `d₀²` only rescales the
//! kernel per point (it cancels in the ratio) but keeps it from underflowing far from the body.
//! A point midway between the legs gets half of each; `σ → 0` gives the nearest vertex's weights.

use crate::geometry::{Mesh, PointTree, vertex_areas};
use crate::{Error, Result};
use glam::Vec3;
use ndarray::Array2;
use rayon::prelude::*;

/// Nearest-vertex weights: row `i` is `weights[nearest body vertex of points[i]]`.
pub fn nearest_skinning_weights(
    body: &Mesh,
    weights: &Array2<f32>,
    points: &[Vec3],
) -> Result<Array2<f32>> {
    check(body, weights)?;
    let tree = PointTree::new(&body.positions)?;
    let nearest = tree.nearest_batch(points)?;
    let mut out = Array2::zeros((points.len(), weights.ncols()));
    for (i, n) in nearest.iter().enumerate() {
        out.row_mut(i).assign(&weights.row(n.index as usize));
    }
    Ok(out)
}

/// The Gaussian-averaged weights of the module doc, `sigma` in metres (e.g. 0.05 for a skirt).
/// `body` is the body surface in the same space as `points` (both posed at one frame, or both at
/// rest); `weights` is (V, J) with rows summing to 1. Rows of the result sum to 1.
pub fn smoothed_skinning_weights(
    body: &Mesh,
    weights: &Array2<f32>,
    points: &[Vec3],
    sigma: f32,
) -> Result<Array2<f32>> {
    check(body, weights)?;
    if !(sigma > 0.0 && sigma.is_finite()) {
        return Err(Error::invalid(
            "skinning transfer",
            format!("a positive kernel width σ, got {sigma}"),
        ));
    }
    let tree = PointTree::new(&body.positions)?;
    let nearest = tree.nearest_batch(points)?;
    let areas = vertex_areas(body);
    let mean_area = areas.iter().sum::<f32>() / areas.len() as f32;
    let joints = weights.ncols();
    let two_s2 = 2.0 * sigma * sigma;
    let rows: Vec<Vec<f32>> = points
        .par_iter()
        .zip(&nearest)
        .with_min_len(64)
        .map(|(&x, n)| {
            let d0 = n.distance;
            let radius = (d0 * d0 + 9.0 * sigma * sigma).sqrt();
            let mut acc = vec![0.0f64; joints];
            let mut total = 0.0f64;
            for m in tree.within(x, radius) {
                let v = m.index as usize;
                // Areas floored so a vertex with no area (isolated) still counts a little.
                let a = areas[v].max(1e-3 * mean_area) as f64;
                let k = a * (-((m.distance * m.distance - d0 * d0) / two_s2) as f64).exp();
                total += k;
                for (j, w) in weights.row(v).iter().enumerate() {
                    acc[j] += k * *w as f64;
                }
            }
            if total <= 0.0 {
                return weights.row(n.index as usize).to_vec();
            }
            acc.iter().map(|a| (a / total) as f32).collect()
        })
        .collect();
    let mut out = Array2::zeros((points.len(), joints));
    for (i, r) in rows.iter().enumerate() {
        for (j, w) in r.iter().enumerate() {
            out[[i, j]] = *w;
        }
    }
    Ok(out)
}

fn check(body: &Mesh, weights: &Array2<f32>) -> Result<()> {
    if weights.nrows() != body.vertex_count() {
        return Err(Error::invalid(
            "skinning transfer",
            format!(
                "one weight row per body vertex: {} rows for {} vertices",
                weights.nrows(),
                body.vertex_count()
            ),
        ));
    }
    Ok(())
}
