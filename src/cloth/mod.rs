//! Cloth physics: materials, energies, the implicit solver, and evaluation.

mod material;

pub use material::{Material, THICKNESS};
pub mod solver;
