//! Triangle meshes and the geometric queries every other layer needs.
//!
//! * [`Mesh`]: f32 positions, u32 triangles; [`read_obj`] / [`write_obj`] keep vertex order,
//!   groups ([`ObjMesh::face_groups`]) and UVs.
//! * Per face / vertex: [`face_normals`], [`face_areas`], [`vertex_normals`] (area-weighted),
//!   GaMeS [`face_frames`]; differentiable tensor versions in [`face_frames_tensor`],
//!   [`face_normals_tensor`], [`anchored_points_tensor`].
//! * Connectivity: [`unique_edges`], [`vertex_vertex_adjacency`], [`vertex_face_adjacency`],
//!   [`face_adjacency`] (all [`Csr`]), [`hinges`] for bending, [`boundary_edges`],
//!   [`boundary_loops`], [`connected_components`].
//! * Operators: [`uniform_laplacian`], [`cotangent_laplacian`], [`graph_laplacian`] as
//!   [`CsrMatrix`], with [`vertex_areas`] / [`vertex_areas_mixed`].
//! * Reconstruction: [`extract_isosurface`] (marching tetrahedra on a [`ScalarGrid`]),
//!   [`taubin_smooth`], [`largest_component`].
//! * Sampling: [`spread_layout`] (k = 1..=16 fixed points per face), [`sample_faces`].
//! * Queries: [`PointTree`] (kd-tree nearest vertex), [`TriangleBvh`] (exact closest point on a
//!   mesh, batch + refit).
//! * HOOD long-range edges: [`coarsen`] with [`graph_centers`] / [`default_centres`] /
//!   [`sweep_centres`].

mod closest;
mod coarsen;
mod csr;
pub mod decimate;
mod frames;
mod isosurface;
mod laplacian;
mod mesh;
mod nearest;
mod normals;
mod obj;
mod primitives;
mod sampling;
mod smoothing;
mod tensor;
mod topology;

pub use closest::{
    ClosestPoint, TriangleBvh, closest_point_brute_force, closest_point_on_triangle, ray_triangle,
};
pub use coarsen::{
    CoarseHierarchy, CoarseLevel, bfs_distances, coarsen, default_centres, graph_centers,
    sweep_centres,
};
pub use csr::{Csr, CsrMatrix};
pub use frames::{FaceFrame, face_frame, face_frames};
pub use isosurface::{ScalarGrid, extract_isosurface};
pub use laplacian::{
    cotangent_laplacian, graph_laplacian, uniform_laplacian, vertex_areas, vertex_areas_mixed,
};
pub use mesh::Mesh;
pub use nearest::{Neighbour, PointTree};
pub use normals::{
    face_areas, face_cross, face_normals, surface_area, vertex_normals,
    vertex_normals_angle_weighted,
};
pub use obj::{ObjMesh, ObjUvs, obj_string, parse_obj, read_obj, write_mesh_obj, write_obj};
pub use primitives::{icosphere, uv_sphere};
pub use sampling::{
    BaryLayout, DEFAULT_POINTS_PER_FACE, FaceSamples, MAX_LAYOUT_POINTS, sample_faces,
    spread_layout, uniform_barycentric,
};
pub use smoothing::{largest_component, taubin_smooth};
pub(crate) use tensor::normalize_rows;
pub use tensor::{
    FaceIndex, FrameTensors, anchored_points_tensor, face_frames_tensor, face_normals_tensor,
    points_tensor, tensor_points,
};
pub use topology::{
    Edge, EdgeFaces, Hinge, boundary_edges, boundary_loops, connected_components,
    edges_to_adjacency, face_adjacency, hinges, unique_edges, vertex_face_adjacency,
    vertex_vertex_adjacency,
};
