//! One-step quality of a cloth GNN, teacher-forced on a sequence made by the implicit solver:
//! `pica cloth gnn eval`.
//!
//! For each frame `t ≥ 2` the GNN predicts `x_gnn` with one step from the sequence's own
//! `x(t−2)`, `x(t−1)` and body `y(t−2), y(t−1), y(t)`; the incremental potential `E` of that
//! step (cloth–body correspondence at `x(t−1)` on `y(t−1)`, Δt = 1/30 s, the solver's collision
//! and friction settings) scores it against the sequence's frame `x* = x(t)`, the solver's
//! minimiser, and the inertial guess `x̃ = 2x(t−1) − x(t−2)` (pinned vertices at their `x(t)`):
//!
//! `gap_ratio = (E(x_gnn) − E(x*)) / (E(x̃) − E(x*))`
//!
//! 0 is as good as the solver, 1 no better than coasting. Frames where the solver gains almost
//! nothing over coasting (`E(x̃) − E(x*)` below `min_gain` J) carry no signal and are left out
//! of the ratio statistics (they are still listed).

use super::{ClothGnn, ClothGraph, NodeType, StepState, tensor_rows};
use crate::cloth::Material;
use crate::cloth::energy::{
    BodySurface, Correspondence, EnergyValues, HostBodyStep, PotentialParams,
    potential_and_gradient,
};
use crate::cloth::eval::EvalSequence;
use crate::cloth::garment::Garment;
use crate::geometry::{Mesh, TriangleBvh};
use crate::{Error, Result};
use glam::{DVec3, Vec3};
use serde::Serialize;

/// Frames whose solver gain over coasting is below this (J) are left out of the ratios.
pub const MIN_GAIN: f64 = 1e-9;

/// One frame's figures.
#[derive(Debug, Clone, Serialize)]
pub struct OneStepFrame {
    pub frame: usize,
    /// E at the GNN's prediction, the solver's frame and the inertial guess, J.
    pub energy_gnn: f64,
    pub energy_solver: f64,
    pub energy_inertial: f64,
    /// The terms of `energy_gnn`, J (which part of the potential the prediction misses).
    pub energy_gnn_terms: EnergyValues,
    /// `None` when the frame is left out (module docs).
    pub gap_ratio: Option<f64>,
    /// Mean distance of `x_gnn` to `x*` over the free vertices, m.
    pub distance_mean: f64,
}

/// The report (`--json`).
#[derive(Debug, Clone, Serialize)]
pub struct OneStepReport {
    pub frames: Vec<OneStepFrame>,
    pub gap_ratio_mean: f64,
    pub gap_ratio_median: f64,
    pub gap_ratio_p95: f64,
    /// Frames used in the ratio statistics.
    pub scored_frames: usize,
    pub distance_mean: f64,
    pub material: Material,
    pub seconds_per_step: f64,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[k.min(sorted.len() - 1)]
}

fn f32s(p: &[DVec3]) -> Vec<Vec3> {
    p.iter().map(|q| q.as_vec3()).collect()
}

/// Evaluates `gnn` on `seq` (module docs); `on_frame` is called after each frame.
pub fn one_step_eval(
    gnn: &ClothGnn,
    seq: &EvalSequence,
    material: Material,
    params: &PotentialParams,
    mut on_frame: impl FnMut(usize),
) -> Result<OneStepReport> {
    material.validate()?;
    let nv = seq.rest.len();
    if seq.cloth.len() < 3 {
        return Err(Error::invalid("cloth sequence", "at least 3 frames"));
    }
    if let Some(t) = seq.cloth.iter().position(|f| f.len() != nv) {
        return Err(Error::invalid(
            "cloth sequence",
            format!(
                "frame {t} has {} vertices, rest has {nv}",
                seq.cloth[t].len()
            ),
        ));
    }
    let garment = Garment::from_f64(seq.rest.clone(), seq.cloth_faces.clone())?;
    let pinned: Vec<usize> = seq.pinned.iter().map(|&v| v as usize).collect();
    let graph = ClothGraph::new(&garment, &pinned, gnn.config().coarse_levels)?;
    let mut is_pinned = vec![false; nv];
    for &v in &pinned {
        is_pinned[v] = true;
    }
    let body_type: Vec<NodeType> = match &seq.body {
        Some(b) => {
            let nb = b.frames[0].len();
            let mut t = vec![NodeType::Obstacle; nb];
            for &v in &gnn.config().omitted_body_vertices {
                if v < nb {
                    t[v] = NodeType::ObstacleOmit;
                }
            }
            t
        }
        None => Vec::new(),
    };
    let params = PotentialParams {
        dt: gnn.config().regular_timestep,
        ..*params
    };
    let mut frames = Vec::new();
    let mut step_seconds = 0.0;
    for t in 2..seq.cloth.len() {
        let (x0, x1, x2) = (&seq.cloth[t - 2], &seq.cloth[t - 1], &seq.cloth[t]);
        let (prev, pos, target) = (f32s(x0), f32s(x1), f32s(x2));
        let velocity: Vec<Vec3> = pos.iter().zip(&prev).map(|(a, b)| *a - *b).collect();
        let empty: Vec<Vec3> = Vec::new();
        let (bp, bc, bn, faces) = match &seq.body {
            Some(b) => (
                f32s(&b.frames[t - 2]),
                f32s(&b.frames[t - 1]),
                f32s(&b.frames[t]),
                b.faces.clone(),
            ),
            None => (empty.clone(), empty.clone(), empty, Vec::new()),
        };
        let state = StepState {
            cloth_prev: &prev,
            cloth_pos: &pos,
            cloth_target: &target,
            cloth_velocity: &velocity,
            body_prev: &bp,
            body_pos: &bc,
            body_next: &bn,
            body_faces: &faces,
            body_type: &body_type,
            timestep: params.dt as f32,
            material,
        };
        let clock = std::time::Instant::now();
        let out = gnn.step(&graph, &state)?;
        let x_gnn: Vec<DVec3> = tensor_rows(out.positions)?
            .into_iter()
            .map(|p| p.as_dvec3())
            .collect();
        step_seconds += clock.elapsed().as_secs_f64();
        if let Some(i) = x_gnn.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid(
                "GNN prediction",
                format!("vertex {i} of frame {t} is not finite"),
            ));
        }
        let x_inertial: Vec<DVec3> = (0..nv)
            .map(|v| {
                if is_pinned[v] {
                    x2[v]
                } else {
                    2.0 * x1[v] - x0[v]
                }
            })
            .collect();
        let v_t: Vec<DVec3> = x1.iter().zip(x0).map(|(a, b)| *a - *b).collect();
        let energy = |x: &[DVec3]| -> Result<EnergyValues> {
            let (values, _) = match &seq.body {
                Some(b) => {
                    let y = &b.frames[t - 1];
                    let mesh = Mesh::new(f32s(y), b.faces.clone())?;
                    let bvh = TriangleBvh::new(&mesh)?;
                    let corr = Correspondence::from_bvh(x1, &bvh, BodySurface::new(y, &b.faces)?)?;
                    potential_and_gradient(
                        &garment,
                        &material,
                        x,
                        x1,
                        &v_t,
                        Some(HostBodyStep {
                            y_t: y,
                            y_next: &b.frames[t],
                            faces: &b.faces,
                            correspondence: &corr,
                        }),
                        &params,
                    )?
                }
                None => potential_and_gradient(&garment, &material, x, x1, &v_t, None, &params)?,
            };
            Ok(values)
        };
        let terms = energy(&x_gnn)?;
        let (eg, es, ei) = (
            terms.total(),
            energy(x2)?.total(),
            energy(&x_inertial)?.total(),
        );
        let gain = ei - es;
        let free: Vec<usize> = (0..nv).filter(|&v| !is_pinned[v]).collect();
        let distance_mean = free
            .iter()
            .map(|&v| (x_gnn[v] - x2[v]).length())
            .sum::<f64>()
            / free.len().max(1) as f64;
        frames.push(OneStepFrame {
            frame: t,
            energy_gnn: eg,
            energy_solver: es,
            energy_inertial: ei,
            energy_gnn_terms: terms,
            gap_ratio: (gain > MIN_GAIN).then(|| (eg - es) / gain),
            distance_mean,
        });
        on_frame(t);
    }
    let mut ratios: Vec<f64> = frames.iter().filter_map(|f| f.gap_ratio).collect();
    ratios.sort_by(f64::total_cmp);
    let n = frames.len().max(1) as f64;
    Ok(OneStepReport {
        gap_ratio_mean: if ratios.is_empty() {
            f64::NAN
        } else {
            ratios.iter().sum::<f64>() / ratios.len() as f64
        },
        gap_ratio_median: percentile(&ratios, 0.5),
        gap_ratio_p95: percentile(&ratios, 0.95),
        scored_frames: ratios.len(),
        distance_mean: frames.iter().map(|f| f.distance_mean).sum::<f64>() / n,
        seconds_per_step: step_seconds / n,
        material,
        frames,
    })
}
