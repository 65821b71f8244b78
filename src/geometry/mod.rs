//! Triangle meshes and the geometric queries every other layer needs.

mod mesh;

pub use mesh::Mesh;
