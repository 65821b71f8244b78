//! Triangle meshes and the geometric queries every other layer needs.

mod closest;
mod csr;
mod mesh;
mod nearest;
mod normals;
mod obj;
mod topology;

pub use closest::{
    ClosestPoint, TriangleBvh, closest_point_brute_force, closest_point_on_triangle,
};
pub use csr::{Csr, CsrMatrix};
pub use mesh::Mesh;
pub use nearest::{Neighbour, PointTree};
pub use normals::{face_areas, face_cross, face_normals, surface_area, vertex_normals};
pub use obj::{ObjMesh, ObjUvs, obj_string, parse_obj, read_obj, write_mesh_obj, write_obj};
pub use topology::{
    Edge, EdgeFaces, Hinge, boundary_edges, boundary_loops, connected_components,
    edges_to_adjacency, face_adjacency, hinges, unique_edges, vertex_face_adjacency,
    vertex_vertex_adjacency,
};
