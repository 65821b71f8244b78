//! Cloth physics: materials, energies, the implicit solver, and evaluation.

pub mod driver;
pub mod energy;
pub mod eval;
pub mod fit;
pub mod garment;
pub mod gnn;
mod material;
pub mod pins;

pub use material::{MATERIAL_RANGES, Material, THICKNESS};
pub mod scene;
pub mod sequence;
pub mod solver;
