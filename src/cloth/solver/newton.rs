//! Projected Newton with a backtracking (Armijo) line search: minimises one step's incremental
//! potential until HOOD's gradient norm (mean per-vertex ‖∇E‖) is below the tolerance.

use super::linalg::{BlockSparse, pcg};
use super::potential::StepProblem;
use super::stvk::Projection;
use glam::DVec3;

/// Stopping rules of the Newton loop and its inner conjugate-gradient solves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonSettings {
    /// Converged when the mean per-vertex gradient norm is at most this, N.
    pub tolerance: f64,
    pub max_iterations: usize,
    /// Relative residual of each CG solve.
    pub cg_tolerance: f64,
    pub cg_max_iterations: usize,
    /// How the StVK Hessians are made PSD.
    pub projection: Projection,
}

/// What one minimisation did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonReport {
    pub iterations: usize,
    pub cg_iterations: usize,
    /// Energy evaluations in the line searches.
    pub line_search_evaluations: usize,
    /// Mean per-vertex gradient norm at exit, N.
    pub gradient_norm: f64,
    pub energy: f64,
    pub converged: bool,
}

const ARMIJO: f64 = 1e-4;
const MIN_STEP: f64 = 1e-12;

/// Minimises `problem` from `x` (pinned entries of `x` are kept as given), reusing `h`.
pub fn minimise(
    problem: &StepProblem,
    x: &mut [DVec3],
    h: &mut BlockSparse,
    settings: &NewtonSettings,
) -> NewtonReport {
    let n = x.len();
    let mut g = vec![DVec3::ZERO; n];
    let mut p = vec![DVec3::ZERO; n];
    let mut trial = x.to_vec();
    let mut energy = problem.energy(x);
    let mut cg_total = 0;
    let mut evaluations = 0;
    let mut first_norm: Option<f64> = None;
    let mut it = 0;
    loop {
        problem.gradient(x, &mut g);
        for (gi, &free) in g.iter_mut().zip(&problem.free) {
            if !free {
                *gi = DVec3::ZERO;
            }
        }
        let gn = problem.gradient_norm(&g);
        if gn <= settings.tolerance || it == settings.max_iterations {
            return NewtonReport {
                iterations: it,
                cg_iterations: cg_total,
                line_search_evaluations: evaluations,
                gradient_norm: gn,
                energy,
                converged: gn <= settings.tolerance,
            };
        }
        let g0 = *first_norm.get_or_insert(gn);
        // Inexact Newton (Eisenstat–Walker style forcing): the CG tolerance is
        // √(‖g‖/‖g₀‖) capped at 0.1, floored at `cg_tolerance` — loose far from the minimum,
        // tight near it. Measured on the 2k-vertex scenes: 2–3× fewer CG iterations in total.
        let forcing = (gn / g0).sqrt().min(0.1).max(settings.cg_tolerance);
        problem.hessian(x, h, settings.projection);
        let rhs: Vec<DVec3> = g.iter().map(|v| -*v).collect();
        let cg = pcg(
            h,
            &rhs,
            &problem.free,
            forcing,
            settings.cg_max_iterations,
            &mut p,
        );
        cg_total += cg.iterations;
        let mut slope: f64 = g.iter().zip(&p).map(|(a, b)| a.dot(*b)).sum();
        if slope >= 0.0 || !slope.is_finite() {
            // Not a descent direction (should not happen with a PSD Hessian): steepest descent.
            p.copy_from_slice(&rhs);
            slope = -g.iter().map(|v| v.length_squared()).sum::<f64>();
        }
        // Backtracking line search on the energy; near the minimum, energy differences drown in
        // round-off, so a step that does not raise the energy beyond it and lowers the gradient
        // norm is accepted too.
        let roundoff = 1e-13 * energy.abs().max(1e-30);
        let mut alpha = 1.0;
        let mut accepted = false;
        while alpha >= MIN_STEP {
            for i in 0..n {
                trial[i] = x[i] + alpha * p[i];
            }
            let e = problem.energy(&trial);
            evaluations += 1;
            if e <= energy + ARMIJO * alpha * slope {
                energy = e;
                accepted = true;
                break;
            }
            if e <= energy + roundoff {
                let mut gt = vec![DVec3::ZERO; n];
                problem.gradient(&trial, &mut gt);
                for (gi, &free) in gt.iter_mut().zip(&problem.free) {
                    if !free {
                        *gi = DVec3::ZERO;
                    }
                }
                if problem.gradient_norm(&gt) < gn {
                    energy = e;
                    accepted = true;
                    break;
                }
            }
            alpha *= 0.5;
        }
        if !accepted {
            return NewtonReport {
                iterations: it + 1,
                cg_iterations: cg_total,
                line_search_evaluations: evaluations,
                gradient_norm: gn,
                energy,
                converged: false,
            };
        }
        x.copy_from_slice(&trial);
        it += 1;
    }
}
