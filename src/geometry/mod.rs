//! Triangle meshes and the geometric queries every other layer needs.

pub mod decimate;
mod mesh;

pub use mesh::Mesh;
