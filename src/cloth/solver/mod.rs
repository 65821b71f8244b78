//! The classical implicit-Euler cloth solver (native f64; no tensors).
//!
//! Each step minimises HOOD's incremental potential ([`potential`]) — StVK membrane
//! ([`stvk`]), dihedral bending with rest angles ([`bending`]), inertia, gravity, the cubic body
//! collision penalty and lagged smooth friction ([`contact`]) — by projected Newton ([`newton`]):
//! per-element analytic gradients and PSD Hessians assembled into a 3×3-block sparse matrix
//! ([`linalg::BlockSparse`]), block-Jacobi preconditioned CG, a backtracking line search, and a
//! stop on the mean per-vertex gradient norm. [`ClothSimulator`] steps frames at 30 fps with
//! substeps where needed, against a moving body mesh and pinned vertices.
//!
//! Decisions (where this differs from, or pins down, HOOD's losses — research note §4):
//! - The energy is HOOD's loss exactly (inertia `m|x−x̃|²/(2Δt²)`, no Δt² rescaling), so at one
//!   substep per frame its minimiser is the point HOOD's loss is minimised at.
//! - Bending: rest angles from the rest mesh by default (`flat_rest_bending` = HOOD's θ̄ = 0);
//!   the current edge length `l` as in HOOD; Hessian by Gauss–Newton (PSD, exact at θ = θ̄).
//! - StVK Hessian made PSD by clamping the 2×2 stress's negative eigenvalues in the geometric
//!   term (exact in tension); the nearest-PSD eigen projection is available (`projection`).
//! - Collision: closest point on the body surface (not the nearest face centroid), its face
//!   normal, matched from the start-of-step cloth positions against the end-of-step body
//!   (HOOD), or against the start-of-step body and carried with it to the step's end
//!   (`contact_pairing = "carried"`, [`ContactPairing`]).
//!   A second term (`body_vertex_contacts`, on by default) keeps each body vertex near the cloth
//!   on the side of its closest cloth face it started the step on (the same cubic penalty with
//!   barycentrics and a lagged face normal, [`contact::FaceContact`]): without it, sharp body
//!   features (hips, knees) cut through cloth faces between cloth vertices.
//! - Friction: IPC-style lagged smooth friction with the normal force of the previous step's
//!   penalty and the body point's actual slip (HOOD's quirks are not reproduced, see
//!   [`contact`]).
//! - Convergence: mean per-vertex ‖∂E/∂xᵢ‖ ≤ `tolerance` (HOOD's gradient-norm metric); CG uses
//!   an inexact-Newton forcing term; an unconverged frame is redone with twice the substeps.

pub mod bending;
pub mod closest;
mod config;
pub mod contact;
pub mod linalg;
mod model;
pub mod newton;
pub mod potential;
pub mod sensitivity;
mod simulator;
pub mod stvk;
pub mod topology;

pub use config::{ClothSimConfig, ContactPairing, SolverConfig, SolverTable};
pub use model::{ClothModel, SolverMaterial};
pub use potential::{EnergyTerms, StepProblem};
pub use sensitivity::{MATERIAL_PARAMETERS, MaterialTangents, TangentReport};
pub use simulator::{BodyStep, ClothSimulator, FrameReport, MechanicalEnergy};
