//! Cloth physics: materials, energies, the implicit solver, and evaluation.

mod material;

pub use material::{Material, THICKNESS};
pub mod scene;
pub mod sequence;
pub mod solver;
