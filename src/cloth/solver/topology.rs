//! Hinges oriented for the dihedral angle: `pica::geometry::hinges` gives each interior edge
//! sorted, with its two faces and opposite vertices; the bending energy needs the edge in the
//! winding order of its first face.

use crate::Result;
use crate::geometry::{Mesh, hinges};
use glam::DVec3;

/// An interior edge shared by two faces, as four vertex indices `[e0, e1, o0, o1]`: the edge runs
/// `e0 → e1` in the winding of face 0, whose third vertex is `o0`; `o1` is face 1's third vertex.
/// With consistent winding, face 0's normal is `(e1−e0)×(o0−e0)` and face 1's is `(o1−e0)×(e1−e0)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hinge {
    pub vertices: [usize; 4],
    /// The two faces (indices into the face list).
    pub faces: [usize; 2],
}

/// Every interior edge of the mesh as an oriented [`Hinge`] (edges with more than two faces keep
/// the first two, as HOOD does; boundary edges have none).
pub fn oriented_hinges(positions: &[DVec3], faces: &[[usize; 3]]) -> Result<Vec<Hinge>> {
    let mesh = Mesh::new(
        positions.iter().map(|p| p.as_vec3()).collect(),
        faces.iter().map(|f| f.map(|v| v as u32)).collect(),
    )?;
    Ok(hinges(&mesh)
        .into_iter()
        .map(|h| {
            let (a, b) = (h.edge[0] as usize, h.edge[1] as usize);
            let f0 = faces[h.faces[0] as usize];
            // a → b in face 0's cyclic order?
            let forward = (0..3).any(|k| f0[k] == a && f0[(k + 1) % 3] == b);
            let (e0, e1) = if forward { (a, b) } else { (b, a) };
            Hinge {
                vertices: [e0, e1, h.opposite[0] as usize, h.opposite[1] as usize],
                faces: [h.faces[0] as usize, h.faces[1] as usize],
            }
        })
        .collect())
}
