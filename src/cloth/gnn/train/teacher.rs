//! The implicit solver's minimiser of a training step's own incremental potential, as a target
//! for the network's prediction (`[loss] solver_target_weight`).
//!
//! HOOD's loss is the incremental potential `E(x̂)` of the prediction (research note §4). Its
//! minimiser `x* = argmin E` is what the implicit solver computes for the same state, so
//! `E(x̂) − E(x*) ≈ ½ (x̂ − x*)ᵀ H (x̂ − x*)` near it. `H` mixes the stiff stretching modes with
//! the soft inertial ones (`M/Δt²`), a condition number in the thousands on pica's garments: the
//! gradient of `E` through the network is dominated by edge-length residuals, and the soft modes
//! (a garment sliding or sagging as a whole) are learnt orders of magnitude more slowly. The
//! shipped model trained on `E` alone stayed ~6 mm from the solver on clean states of its own
//! training cases, where coasting is 0.2–0.5 mm away (`assets/cloth/README.md`).
//!
//! The target term measures the same error in the network's output space, where it is well
//! conditioned: with `a* = x* − x(t) − v(t)` the acceleration that reaches the minimiser and
//! `σ` the output normaliser's scale,
//! `L_target = mean_{free i, k} ((â_ik − a*_ik) / σ_k)²`
//! (MeshGraphNets' supervised loss, with the solver run from the very state the network saw, so
//! the target is exact for noisy and self-generated states alike: DAgger rather than
//! teacher-forcing on a fixed trajectory). No data outside the training set enters: `x*` is
//! the argmin of the loss the training already uses, computed by pica's own solver with its
//! default settings (one implicit step of `Δt`, the collision weight at its final 5e5).

use super::data::TrainingGarment;
use super::solver_states::dvec;
use crate::Result;
use crate::cloth::Material;
use crate::cloth::solver::{BodyStep, ClothModel, ClothSimulator, SolverConfig};
use glam::{DVec3, Vec3};

/// The body around one training step: positions at `t − 1`, `t`, `t + 1` and its triangles.
#[derive(Debug, Clone, Copy)]
pub struct TeacherBody<'a> {
    pub y_prev: &'a [Vec3],
    pub y_t: &'a [Vec3],
    pub y_next: &'a [Vec3],
    pub faces: &'a [[usize; 3]],
}

/// One step's target.
#[derive(Debug, Clone)]
pub struct SolverTarget {
    /// `x*`, the minimiser (pinned vertices on their targets).
    pub positions: Vec<Vec3>,
    /// Whether Newton met the solver's tolerance within its iteration limit.
    pub converged: bool,
    pub newton_iterations: usize,
}

/// The solver's model of `garment` in `material` (its rest state and element data), built once
/// per sample and shared by the sample's steps. `flat_bending`: HOOD's flat rest angles
/// (`[loss] bending_rest`).
pub fn teacher_model(
    garment: &TrainingGarment,
    material: &Material,
    flat_bending: bool,
) -> Result<ClothModel> {
    ClothModel::new(
        garment.garment.rest.clone(),
        garment.faces.clone(),
        material,
        flat_bending,
    )
}

/// `x*` of one step of length `timestep` from `x_t` with per-step displacement `v_t` (the
/// previous step started at `x_prev`, which places friction's lagged normal force as the
/// simulator carries it from frame to frame), the pinned vertices moving to their positions in
/// `target`. One implicit step: no substep refinement, so `x*` minimises exactly the potential
/// of the step the network took. `model` is [`teacher_model`] of the garment.
#[allow(clippy::too_many_arguments)]
pub fn solver_target(
    model: &ClothModel,
    pinned: &[usize],
    x_prev: &[Vec3],
    x_t: &[Vec3],
    v_t: &[Vec3],
    target: &[Vec3],
    body: Option<TeacherBody<'_>>,
    timestep: f64,
) -> Result<SolverTarget> {
    let config = SolverConfig {
        fps: 1.0 / timestep,
        substeps: 1,
        max_substeps: 1,
        ..SolverConfig::default()
    };
    let mut sim = ClothSimulator::new(model.clone(), config, pinned.to_vec())?;
    let (x_prev, x_t) = (dvec(x_prev), dvec(x_t));
    let body_d = body.map(|b| (dvec(b.y_prev), dvec(b.y_t), dvec(b.y_next), b.faces));
    let lagged = body_d.as_ref().map(|(p, t, _, faces)| BodyStep {
        faces,
        start: p,
        end: t,
    });
    sim.set_teacher_state(&x_t, dvec(v_t), &x_prev, lagged)?;
    let pins: Vec<DVec3> = pinned.iter().map(|&v| target[v].as_dvec3()).collect();
    let step = body_d.as_ref().map(|(_, t, n, faces)| BodyStep {
        faces,
        start: t,
        end: n,
    });
    let report = sim.step(step, Some(&pins))?;
    Ok(SolverTarget {
        positions: sim.positions().iter().map(|p| p.as_vec3()).collect(),
        converged: report.converged,
        newton_iterations: report.newton_iterations.iter().sum(),
    })
}
