//! Mesh connectivity the solver needs: hinges (interior edges with their two opposite vertices)
//! and the vertex pairs coupled by any element. Private stand-in until `pica::geometry` provides
//! hinges.

use std::collections::HashMap;

/// An interior edge shared by two faces, as four vertex indices `[e0, e1, o0, o1]`: the edge runs
/// `e0 → e1` in the winding of face 0, whose third vertex is `o0`; `o1` is face 1's third vertex.
/// With consistent winding, face 0's normal is `(e1−e0)×(o0−e0)` and face 1's is `(o1−e0)×(e1−e0)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hinge {
    pub vertices: [usize; 4],
    /// The two faces (indices into the face list).
    pub faces: [usize; 2],
}

/// Every interior edge of `faces` as a [`Hinge`]. Edges with more than two faces (non-manifold)
/// keep the first two, as HOOD does; boundary edges have no hinge.
pub fn hinges(faces: &[[usize; 3]]) -> Vec<Hinge> {
    // Per undirected edge: (face, e0, e1, opposite) with e0 → e1 in the face's winding.
    type Incidence = (usize, usize, usize, usize);
    let mut by_edge: HashMap<(usize, usize), Vec<Incidence>> = HashMap::new();
    let mut order = Vec::new();
    for (fi, f) in faces.iter().enumerate() {
        for k in 0..3 {
            let a = f[k];
            let b = f[(k + 1) % 3];
            let c = f[(k + 2) % 3];
            let key = (a.min(b), a.max(b));
            let entry = by_edge.entry(key).or_default();
            if entry.is_empty() {
                order.push(key);
            }
            entry.push((fi, a, b, c));
        }
    }
    order
        .into_iter()
        .filter_map(|key| {
            let list = &by_edge[&key];
            if list.len() < 2 {
                return None;
            }
            let (f0, a, b, c0) = list[0];
            let (f1, _, _, c1) = list[1];
            Some(Hinge {
                vertices: [a, b, c0, c1],
                faces: [f0, f1],
            })
        })
        .collect()
}
