//! The classical implicit-Euler cloth solver (native f64; no tensors).
//!
//! Each step minimises HOOD's incremental potential ([`potential`]) — StVK membrane
//! ([`stvk`]), dihedral bending with rest angles ([`bending`]), inertia, gravity, the cubic body
//! collision penalty and lagged smooth friction ([`contact`]) — by projected Newton ([`newton`]):
//! per-element analytic gradients and PSD Hessians assembled into a 3×3-block sparse matrix
//! ([`linalg::BlockSparse`]), block-Jacobi preconditioned CG, a backtracking line search, and a
//! stop on the mean per-vertex gradient norm. [`ClothSimulator`] steps frames at 30 fps with
//! substeps where needed, against a moving body mesh and pinned vertices.

pub mod bending;
pub mod closest;
mod config;
pub mod contact;
pub mod linalg;
mod model;
pub mod newton;
pub mod potential;
mod simulator;
pub mod stvk;
pub mod topology;

pub use config::{ClothSimConfig, SolverConfig};
pub use model::{ClothModel, SolverMaterial};
pub use potential::{EnergyTerms, StepProblem};
pub use simulator::{BodyStep, ClothSimulator, FrameReport, MechanicalEnergy};
