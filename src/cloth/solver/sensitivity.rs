//! Material sensitivities of the implicit step by the implicit function theorem (PICA §3.4's
//! fit of ρ; issue #14's solver driver).
//!
//! A step's minimiser `x*(ρ)` satisfies `∇ₓE(x*; x̃, ρ) = 0`. Differentiating,
//! `H dx* = (M/Δt²) dx̃ − ∂(∇ₓE)/∂ρ dρ`, with `H = ∂²E/∂x²` the exact Hessian at `x*` and
//! `x̃ = x₀ + v₀` the inertial target, whose own tangent comes from the previous substep
//! (`dx̃ = dx₀ + dv₀`; zero at the first substep of a teacher-forced frame). With ρ in log
//! space, `∂(∇ₓE)/∂ log ρ_j` is the gradient of the one term that ρ_j scales
//! ([`StepProblem::material_gradients`]). One conjugate-gradient solve per parameter and
//! substep (forward mode: four parameters, so four solves, and the full Jacobian `∂x/∂ log ρ`
//! for a Gauss–Newton fit).
//!
//! Held fixed, as the solver holds them within a step: the contact pairs and normals, the
//! friction anchors and their lagged normal force. They depend on the previous substep's
//! positions, so at more than one substep per frame the tangent leaves out that (small, and
//! only in contact) dependence; at one substep per frame from a teacher-forced state it is
//! exact up to the CG tolerance.

// Index loops run over vertices i of several parallel arrays.
#![allow(clippy::needless_range_loop)]

use super::linalg::{BlockSparse, pcg};
use super::potential::StepProblem;
use super::stvk::Projection;
use glam::DVec3;
use serde::Serialize;

/// The names of the four parameters, in the order of [`crate::cloth::Material::to_array`].
pub const MATERIAL_PARAMETERS: [&str; 4] = ["density", "lame_mu", "lame_lambda", "bending"];

/// Relative residual of the tangent solves.
const TANGENT_CG_TOLERANCE: f64 = 1e-10;

/// `∂x/∂ log ρ_j` of the cloth state through a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct MaterialTangents {
    /// Tangents of the positions, one vector field per parameter (m per unit log ρ_j).
    pub positions: [Vec<DVec3>; 4],
    /// Tangents of the displacement per substep.
    step_velocity: [Vec<DVec3>; 4],
    /// What the solves did.
    pub report: TangentReport,
}

/// What the tangent solves of a frame did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TangentReport {
    pub cg_iterations: usize,
    /// Largest relative CG residual at exit.
    pub max_relative_residual: f64,
    /// Substeps whose exact Hessian had a direction of non-positive curvature (the Newton
    /// iterate was not at a strict minimum): their tangents used the solver's PSD Hessian.
    pub indefinite_substeps: usize,
}

impl MaterialTangents {
    /// Zero tangents for `n` vertices: a state that does not depend on ρ (teacher forcing).
    pub fn zero(n: usize) -> Self {
        let z = || vec![DVec3::ZERO; n];
        Self {
            positions: [z(), z(), z(), z()],
            step_velocity: [z(), z(), z(), z()],
            report: TangentReport::default(),
        }
    }

    /// Advances the tangents through one substep whose minimiser `problem` found at `x`;
    /// `h` is scratch storage with the model's pattern.
    pub(crate) fn advance(
        &mut self,
        problem: &StepProblem<'_>,
        x: &[DVec3],
        h: &mut BlockSparse,
        projection: Projection,
        cg_max_iterations: usize,
    ) {
        let n = x.len();
        let inv_dt2 = 1.0 / (problem.dt * problem.dt);
        let masses = &problem.model.masses;
        let material = problem.material_gradients(x);
        let rhs: Vec<Vec<DVec3>> = (0..4)
            .map(|j| {
                (0..n)
                    .map(|i| {
                        if !problem.free[i] {
                            return DVec3::ZERO;
                        }
                        let target = self.positions[j][i] + self.step_velocity[j][i];
                        masses[i] * inv_dt2 * target - material[j][i]
                    })
                    .collect()
            })
            .collect();
        problem.exact_hessian(x, h);
        let mut solved = self.solve_all(h, &rhs, &problem.free, cg_max_iterations);
        if solved.is_none() {
            self.report.indefinite_substeps += 1;
            problem.hessian(x, h, projection);
            solved = self.solve_all(h, &rhs, &problem.free, cg_max_iterations);
        }
        let solved = solved.unwrap_or_else(|| vec![vec![DVec3::ZERO; n]; 4]);
        for (j, new) in solved.into_iter().enumerate() {
            for i in 0..n {
                self.step_velocity[j][i] = new[i] - self.positions[j][i];
            }
            self.positions[j] = new;
        }
    }

    /// Solves `h t_j = rhs_j` for the four parameters; `None` on non-positive curvature.
    fn solve_all(
        &mut self,
        h: &BlockSparse,
        rhs: &[Vec<DVec3>],
        free: &[bool],
        max_iterations: usize,
    ) -> Option<Vec<Vec<DVec3>>> {
        let mut out = Vec::with_capacity(rhs.len());
        for b in rhs {
            let mut t = vec![DVec3::ZERO; b.len()];
            let cg = pcg(h, b, free, TANGENT_CG_TOLERANCE, max_iterations, &mut t);
            if cg.hit_negative_curvature {
                return None;
            }
            self.report.cg_iterations += cg.iterations;
            self.report.max_relative_residual =
                self.report.max_relative_residual.max(cg.relative_residual);
            out.push(t);
        }
        Some(out)
    }
}
