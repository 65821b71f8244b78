//! Cloth physics: materials, energies, the implicit solver, and evaluation.

pub mod energy;
pub mod eval;
pub mod garment;
mod material;

pub use material::{Material, THICKNESS};
pub mod scene;
pub mod sequence;
pub mod solver;
