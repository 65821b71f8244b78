//! Connectivity: unique edges, vertex and face adjacency (CSR), interior edges (hinges) for
//! dihedral bending, boundary edges and boundary loops.

use super::{Csr, Mesh};
use std::collections::HashMap;

/// An undirected edge `[a, b]` with `a < b`.
pub type Edge = [u32; 2];

/// An interior edge shared by two faces, as used by dihedral-angle bending energies (HOOD):
/// `edge = [a, b]` (a < b), `faces` the first two incident faces in face order, and
/// `opposite[k]` the vertex of `faces[k]` that is not on the edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Hinge {
    pub edge: [u32; 2],
    pub faces: [u32; 2],
    pub opposite: [u32; 2],
}

#[inline]
fn sorted(a: u32, b: u32) -> Edge {
    if a < b { [a, b] } else { [b, a] }
}

/// The three directed edges of a face, `(v_i, v_{i+1})`, with the opposite corner `v_{i+2}`;
/// none for a face with a repeated vertex index (it has no area and no proper edges, so every
/// topology function here ignores it).
#[inline]
fn face_edges(face: &[u32; 3]) -> impl Iterator<Item = (u32, u32, u32)> {
    let [a, b, c] = *face;
    let proper = a != b && b != c && c != a;
    [(a, b, c), (b, c, a), (c, a, b)]
        .into_iter()
        .filter(move |_| proper)
}

/// Every edge of the mesh once, as `[a, b]` with `a < b`, sorted lexicographically.
pub fn unique_edges(mesh: &Mesh) -> Vec<Edge> {
    let mut edges: Vec<Edge> = mesh
        .faces
        .iter()
        .flat_map(|f| face_edges(f).map(|(a, b, _)| sorted(a, b)))
        .collect();
    edges.sort_unstable();
    edges.dedup();
    edges
}

/// Vertex → neighbouring vertices (one-ring), sorted ascending per vertex.
pub fn vertex_vertex_adjacency(mesh: &Mesh) -> Csr {
    let edges = unique_edges(mesh);
    edges_to_adjacency(mesh.vertex_count(), &edges)
}

/// Vertex adjacency of a graph with `n` vertices and undirected `edges` (rows sorted ascending).
pub fn edges_to_adjacency(n: usize, edges: &[Edge]) -> Csr {
    let mut pairs: Vec<(u32, u32)> = edges.iter().flat_map(|&[a, b]| [(a, b), (b, a)]).collect();
    pairs.sort_unstable();
    pairs.dedup();
    Csr::build(n, pairs.iter().copied())
}

/// Vertex → incident faces, ascending face order per vertex.
pub fn vertex_face_adjacency(mesh: &Mesh) -> Csr {
    let pairs = mesh.faces.iter().enumerate().flat_map(|(f, face)| {
        let [a, b, c] = *face;
        // Each distinct corner once, so a degenerate face is not listed twice.
        [(a, true), (b, b != a), (c, c != a && c != b)]
            .into_iter()
            .filter(|&(_, keep)| keep)
            .map(move |(v, _)| (v, f as u32))
    });
    Csr::build(mesh.vertex_count(), pairs)
}

/// Each edge with its incident faces (ascending face order) and, per face, the opposite corner.
#[derive(Debug, Clone)]
pub struct EdgeFaces {
    /// Sorted unique edges.
    pub edges: Vec<Edge>,
    /// Edge → incident faces.
    pub faces: Csr,
    /// Edge → opposite corners, parallel to `faces`.
    pub opposite: Csr,
}

impl EdgeFaces {
    /// Builds the edge–face incidence of `mesh`.
    pub fn new(mesh: &Mesh) -> Self {
        let mut inc: Vec<(Edge, u32, u32)> = mesh
            .faces
            .iter()
            .enumerate()
            .flat_map(|(f, face)| {
                face_edges(face).map(move |(a, b, o)| (sorted(a, b), f as u32, o))
            })
            .collect();
        inc.sort_unstable_by_key(|&(e, f, _)| (e, f));
        let mut edges: Vec<Edge> = Vec::new();
        let mut rows = Vec::with_capacity(inc.len());
        for &(e, _, _) in &inc {
            if edges.last() != Some(&e) {
                edges.push(e);
            }
            rows.push((edges.len() - 1) as u32);
        }
        let faces = Csr::build(edges.len(), rows.iter().zip(&inc).map(|(&r, i)| (r, i.1)));
        let opposite = Csr::build(edges.len(), rows.iter().zip(&inc).map(|(&r, i)| (r, i.2)));
        Self {
            edges,
            faces,
            opposite,
        }
    }

    /// Index of edge `[a, b]` (either order) in `edges`.
    pub fn find(&self, a: u32, b: u32) -> Option<usize> {
        self.edges.binary_search(&sorted(a, b)).ok()
    }
}

/// Interior edges with two faces, in sorted edge order. An edge with more than two faces
/// (non-manifold) keeps its first two faces, as HOOD's `get_face_connectivity` does.
pub fn hinges(mesh: &Mesh) -> Vec<Hinge> {
    let ef = EdgeFaces::new(mesh);
    ef.edges
        .iter()
        .enumerate()
        .filter(|&(i, _)| ef.faces.degree(i) >= 2)
        .map(|(i, &edge)| {
            let f = ef.faces.row(i);
            let o = ef.opposite.row(i);
            Hinge {
                edge,
                faces: [f[0], f[1]],
                opposite: [o[0], o[1]],
            }
        })
        .collect()
}

/// Face → faces sharing an edge with it (ascending, each once).
pub fn face_adjacency(mesh: &Mesh) -> Csr {
    let ef = EdgeFaces::new(mesh);
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    for row in ef.faces.iter() {
        for &f in row {
            for &g in row {
                if f != g {
                    pairs.push((f, g));
                }
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    Csr::build(mesh.face_count(), pairs.iter().copied())
}

/// Boundary edges (exactly one incident face) as directed `[a, b]` in the orientation of that
/// face, in sorted undirected-edge order.
pub fn boundary_edges(mesh: &Mesh) -> Vec<Edge> {
    let mut directed: HashMap<Edge, (u32, u32)> = HashMap::new();
    let mut count: HashMap<Edge, u32> = HashMap::new();
    for face in &mesh.faces {
        for (a, b, _) in face_edges(face) {
            let e = sorted(a, b);
            *count.entry(e).or_default() += 1;
            directed.insert(e, (a, b));
        }
    }
    let mut out: Vec<(Edge, Edge)> = count
        .into_iter()
        .filter(|&(_, c)| c == 1)
        .map(|(e, _)| {
            let (a, b) = directed[&e];
            (e, [a, b])
        })
        .collect();
    out.sort_unstable();
    out.into_iter().map(|(_, d)| d).collect()
}

/// Boundary loops: closed chains of boundary vertices, each following the faces' orientation
/// (`loop[i] → loop[i+1]` is a boundary edge). Each loop starts at its smallest vertex; loops are
/// ordered by that vertex. Where loops touch at a vertex (a bowtie), a walk closes as soon as it
/// returns to its start and otherwise continues along the first unused outgoing edge, so such a
/// vertex may appear twice in one loop; every boundary edge lies on exactly one loop. Chains that do not
/// close (inconsistent orientation) are returned as open paths.
pub fn boundary_loops(mesh: &Mesh) -> Vec<Vec<u32>> {
    let edges = boundary_edges(mesh);
    let out = Csr::build(
        mesh.vertex_count(),
        edges.iter().enumerate().map(|(i, e)| (e[0], i as u32)),
    );
    let mut used = vec![false; edges.len()];
    let mut loops = Vec::new();
    // Start from edges in order of their source vertex so the output is deterministic.
    let mut order: Vec<usize> = (0..edges.len()).collect();
    order.sort_unstable_by_key(|&i| edges[i]);
    for start in order {
        if used[start] {
            continue;
        }
        let mut chain = vec![edges[start][0]];
        let mut cur = start;
        loop {
            used[cur] = true;
            let next_v = edges[cur][1];
            if next_v == chain[0] {
                break;
            }
            chain.push(next_v);
            match out
                .row(next_v as usize)
                .iter()
                .find(|&&e| !used[e as usize])
            {
                Some(&e) => cur = e as usize,
                None => break,
            }
        }
        let m = chain
            .iter()
            .enumerate()
            .min_by_key(|&(_, &v)| v)
            .map(|(i, _)| i)
            .unwrap_or(0);
        if edges[cur][1] == chain[0] {
            chain.rotate_left(m);
        }
        loops.push(chain);
    }
    loops.sort_by_key(|l| l[0]);
    loops
}

/// Connected components over the vertex graph: a component id per vertex (0-based, numbered in
/// order of their smallest vertex) and the component count. Isolated vertices form their own
/// components.
pub fn connected_components(adjacency: &Csr) -> (Vec<u32>, usize) {
    let n = adjacency.rows();
    let mut comp = vec![u32::MAX; n];
    let mut count = 0u32;
    let mut stack = Vec::new();
    for s in 0..n {
        if comp[s] != u32::MAX {
            continue;
        }
        comp[s] = count;
        stack.push(s as u32);
        while let Some(v) = stack.pop() {
            for &w in adjacency.row(v as usize) {
                if comp[w as usize] == u32::MAX {
                    comp[w as usize] = count;
                    stack.push(w);
                }
            }
        }
        count += 1;
    }
    (comp, count as usize)
}
