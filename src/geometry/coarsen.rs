//! HOOD's long-range (coarse) edges by BFS-parity subsampling (Grigorev et al. 2023,
//! `utils/coarse.py::make_coarse_edges`; research note `anchor-hood.md` §1.2).
//!
//! One level, on graph `G` with BFS hop distance `d` from a centre per connected component:
//! 1. keep the nodes with even `d`;
//! 2. for every odd node `i`, connect each neighbour at `d − 1` with each neighbour at `d + 1`
//!    (they are always exactly 2 hops apart in `G`);
//! 3. for every odd node with no neighbour at `d + 1` (a boundary of the BFS front), connect
//!    pairs of its `d − 1` neighbours whose distance in the graph of step 2 exceeds 2;
//! 4. for every even node, connect it to each even neighbour (same ring) whose distance in the
//!    graph built so far exceeds 2.
//!
//! The next level repeats this on the new graph, whose only edges join kept nodes. HOOD calls
//! `nx.shortest_path_length` per candidate pair; here each distance test is a depth-2
//! neighbourhood check (`a = b`, `b ∈ N(a)` or `N(a) ∩ N(b) ≠ ∅`), one BFS per component per
//! level. Nodes and neighbours are visited in ascending order (HOOD uses networkx insertion
//! order, so step 4's order-dependent choices can differ in detail, not in kind). Disconnected
//! meshes are handled by one centre per component (HOOD crashes there, its issue #1).

use super::{Csr, Edge, connected_components};
use crate::{Error, Result};
use rayon::prelude::*;
use std::collections::VecDeque;

/// One coarse level: its undirected edges (`a < b`, sorted) and the nodes it keeps (ascending).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CoarseLevel {
    pub edges: Vec<Edge>,
    pub nodes: Vec<u32>,
}

/// The coarse levels of a graph and each vertex's level feature.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CoarseHierarchy {
    pub levels: Vec<CoarseLevel>,
    /// `vertex_level[v] = i + 1` for the deepest level `i` whose edges touch `v`, 0 when only fine
    /// edges do (HOOD's `vertex_level` node feature).
    pub vertex_level: Vec<u8>,
}

impl CoarseHierarchy {
    /// Edges of level `i` in both directions (`[a, b]` and `[b, a]`), as HOOD stores them.
    pub fn directed_edges(&self, level: usize) -> Vec<Edge> {
        self.levels[level]
            .edges
            .iter()
            .flat_map(|&[a, b]| [[a, b], [b, a]])
            .collect()
    }
}

/// BFS hop distances from `sources` (u32::MAX where unreachable).
pub fn bfs_distances(adjacency: &Csr, sources: &[u32]) -> Vec<u32> {
    let mut d = vec![u32::MAX; adjacency.rows()];
    let mut queue = VecDeque::new();
    for &s in sources {
        if d[s as usize] != 0 {
            d[s as usize] = 0;
            queue.push_back(s);
        }
    }
    while let Some(v) = queue.pop_front() {
        let dv = d[v as usize];
        for &w in adjacency.row(v as usize) {
            if d[w as usize] == u32::MAX {
                d[w as usize] = dv + 1;
                queue.push_back(w);
            }
        }
    }
    d
}

/// The graph centre of each connected component (`nx.center`: the nodes of minimal
/// eccentricity), as one list per component in component order (see
/// [`connected_components`]). Exact: one BFS per vertex, in parallel.
pub fn graph_centers(adjacency: &Csr) -> Vec<Vec<u32>> {
    let (comp, n_comp) = connected_components(adjacency);
    let n = adjacency.rows();
    // One BFS per vertex with per-thread buffers: `mark[v] == stamp` means visited.
    let ecc: Vec<u32> = (0..n as u32)
        .into_par_iter()
        .with_min_len(32)
        .map_init(
            || (vec![0u32; n], Vec::with_capacity(n), 0u32),
            |(mark, queue, stamp), v| {
                *stamp += 1;
                queue.clear();
                queue.push((v, 0u32));
                mark[v as usize] = *stamp;
                let mut head = 0;
                let mut ecc = 0;
                while head < queue.len() {
                    let (u, d) = queue[head];
                    head += 1;
                    ecc = d;
                    for &w in adjacency.row(u as usize) {
                        if mark[w as usize] != *stamp {
                            mark[w as usize] = *stamp;
                            queue.push((w, d + 1));
                        }
                    }
                }
                ecc
            },
        )
        .collect();
    let mut best = vec![u32::MAX; n_comp];
    for (v, &e) in ecc.iter().enumerate() {
        let c = comp[v] as usize;
        best[c] = best[c].min(e);
    }
    let mut centers = vec![Vec::new(); n_comp];
    for (v, &e) in ecc.iter().enumerate() {
        if e == best[comp[v] as usize] {
            centers[comp[v] as usize].push(v as u32);
        }
    }
    centers
}

/// The first (smallest-index) centre of each component: a deterministic choice of `centres` for
/// [`coarsen`].
pub fn default_centres(adjacency: &Csr) -> Vec<u32> {
    graph_centers(adjacency).into_iter().map(|c| c[0]).collect()
}

/// BFS distances on the current level's graph from `centres`; a kept node the coarse graph cut off
/// from every centre (possible on odd meshes) seeds a BFS of its own, so no kept node is lost.
/// Non-members get `u32::MAX`.
fn level_distances(g: &Csr, centres: &[u32], member: &[bool]) -> Vec<u32> {
    let mut d = bfs_distances(g, centres);
    loop {
        for (dv, &m) in d.iter_mut().zip(member) {
            if !m {
                *dv = u32::MAX;
            }
        }
        let Some(orphan) = (0..d.len()).find(|&v| member[v] && d[v] == u32::MAX) else {
            return d;
        };
        let extra = bfs_distances(g, &[orphan as u32]);
        for (dv, e) in d.iter_mut().zip(extra) {
            if e != u32::MAX && *dv == u32::MAX {
                *dv = e;
            }
        }
    }
}

/// An approximate centre per connected component (component order) from three BFS sweeps:
/// `a` = farthest from the component's smallest vertex, `b` = farthest from `a`, and the centre
/// minimises `max(d_a, d_b)` (ties: smallest index). Its eccentricity is within a hop or so of the
/// true minimum on mesh graphs, at O(E) cost instead of [`graph_centers`]' O(V·E).
pub fn sweep_centres(adjacency: &Csr) -> Vec<u32> {
    let (comp, n_comp) = connected_components(adjacency);
    let mut first = vec![u32::MAX; n_comp];
    for (v, &c) in comp.iter().enumerate().rev() {
        first[c as usize] = v as u32;
    }
    // Farthest vertex of each component from the given sources (ties: smallest index).
    let farthest = |d: &[u32]| {
        let mut best = vec![(0u32, u32::MAX); n_comp];
        for (v, &dv) in d.iter().enumerate() {
            let b = &mut best[comp[v] as usize];
            if dv != u32::MAX && (b.1 == u32::MAX || dv > b.0) {
                *b = (dv, v as u32);
            }
        }
        best.into_iter().map(|(_, v)| v).collect::<Vec<u32>>()
    };
    let a = farthest(&bfs_distances(adjacency, &first));
    let da = bfs_distances(adjacency, &a);
    let b = farthest(&da);
    let db = bfs_distances(adjacency, &b);
    let mut best = vec![(u32::MAX, u32::MAX); n_comp];
    for v in 0..adjacency.rows() {
        let score = da[v].max(db[v]);
        let slot = &mut best[comp[v] as usize];
        if score < slot.0 {
            *slot = (score, v as u32);
        }
    }
    best.into_iter().map(|(_, v)| v).collect()
}

/// A mutable undirected graph with sorted neighbour lists.
struct Graph {
    adj: Vec<Vec<u32>>,
}

impl Graph {
    fn empty(n: usize) -> Self {
        Self {
            adj: vec![Vec::new(); n],
        }
    }

    fn add_edge(&mut self, a: u32, b: u32) {
        if a == b {
            return;
        }
        if let Err(k) = self.adj[a as usize].binary_search(&b) {
            self.adj[a as usize].insert(k, b);
            let k = self.adj[b as usize].binary_search(&a).unwrap_err();
            self.adj[b as usize].insert(k, a);
        }
    }

    /// Whether the hop distance between `a` and `b` exceeds 2 (∞ when disconnected).
    fn farther_than_two(&self, a: u32, b: u32) -> bool {
        if a == b {
            return false;
        }
        let (na, nb) = (&self.adj[a as usize], &self.adj[b as usize]);
        if na.binary_search(&b).is_ok() {
            return false;
        }
        // Sorted-list intersection.
        let (mut i, mut j) = (0, 0);
        while i < na.len() && j < nb.len() {
            match na[i].cmp(&nb[j]) {
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
                std::cmp::Ordering::Equal => return false,
            }
        }
        true
    }

    fn to_csr(&self) -> Csr {
        Csr::build(
            self.adj.len(),
            self.adj
                .iter()
                .enumerate()
                .flat_map(|(v, ns)| ns.iter().map(move |&w| (v as u32, w))),
        )
    }

    fn edges(&self) -> Vec<Edge> {
        let mut e: Vec<Edge> = self
            .adj
            .iter()
            .enumerate()
            .flat_map(|(v, ns)| {
                ns.iter()
                    .filter(move |&&w| w > v as u32)
                    .map(move |&w| [v as u32, w])
            })
            .collect();
        e.sort_unstable();
        e
    }
}

/// One BFS-parity level of `g` (steps 1–4 above). `d` holds the BFS distances; nodes with
/// `d = u32::MAX` are not part of the current graph and are ignored.
fn subsample(g: &Csr, d: &[u32]) -> Graph {
    let n = g.rows();
    let is_odd = |v: u32| d[v as usize] != u32::MAX && d[v as usize] % 2 == 1;
    // Step 2.
    let mut g2 = Graph::empty(n);
    for i in 0..n as u32 {
        if !is_odd(i) {
            continue;
        }
        let di = d[i as usize];
        for &ac in g
            .row(i as usize)
            .iter()
            .filter(|&&w| d[w as usize] == di - 1)
        {
            for &af in g
                .row(i as usize)
                .iter()
                .filter(|&&w| d[w as usize] == di + 1)
            {
                g2.add_edge(ac, af);
            }
        }
    }
    // Step 3: distances measured in the step-2 graph, edges added to a copy.
    let mut g3 = Graph {
        adj: g2.adj.clone(),
    };
    for i in 0..n as u32 {
        if !is_odd(i) {
            continue;
        }
        let di = d[i as usize];
        let row = g.row(i as usize);
        if row.iter().any(|&w| d[w as usize] == di + 1) {
            continue;
        }
        let closer: Vec<u32> = row
            .iter()
            .copied()
            .filter(|&w| d[w as usize] == di - 1)
            .collect();
        for &a in &closer {
            for &b in &closer {
                if a != b && g2.farther_than_two(a, b) {
                    g3.add_edge(a, b);
                }
            }
        }
    }
    // Step 4: distances in the graph as it grows.
    for i in 0..n as u32 {
        let di = d[i as usize];
        if di == u32::MAX || di % 2 == 1 {
            continue;
        }
        for &a in g.row(i as usize) {
            let da = d[a as usize];
            if da != u32::MAX && da.is_multiple_of(2) && g3.farther_than_two(a, i) {
                g3.add_edge(a, i);
            }
        }
    }
    g3
}

/// Builds `n_levels` coarse levels of the graph `adjacency` (e.g. a mesh's
/// [`vertex_vertex_adjacency`](super::vertex_vertex_adjacency)), with one BFS centre per connected
/// component in `centres` (in any order; [`default_centres`] gives nx.center's choice). Each level
/// keeps the even-distance nodes of the previous one.
pub fn coarsen(adjacency: &Csr, centres: &[u32], n_levels: usize) -> Result<CoarseHierarchy> {
    let n = adjacency.rows();
    let (comp, n_comp) = connected_components(adjacency);
    let mut seen = vec![false; n_comp];
    for &c in centres {
        if c as usize >= n {
            return Err(Error::invalid(
                "coarsening centres",
                format!("centre {c} is past the {n} vertices"),
            ));
        }
        let k = comp[c as usize] as usize;
        if std::mem::replace(&mut seen[k], true) {
            return Err(Error::invalid(
                "coarsening centres",
                format!("two centres lie in the component of vertex {c}"),
            ));
        }
    }
    if let Some(k) = seen.iter().position(|&s| !s) {
        let v = comp.iter().position(|&c| c as usize == k).unwrap_or(0);
        return Err(Error::invalid(
            "coarsening centres",
            format!(
                "{} centres for {n_comp} connected components; the component of vertex {v} has none",
                centres.len()
            ),
        ));
    }
    if n_levels > u8::MAX as usize - 1 {
        return Err(Error::invalid("coarse levels", "at most 254 levels"));
    }
    let mut levels = Vec::with_capacity(n_levels);
    let mut vertex_level = vec![0u8; n];
    let mut g = adjacency.clone();
    // Nodes of the current graph: at level 0 every vertex.
    let mut member = vec![true; n];
    for level in 0..n_levels {
        let d = level_distances(&g, centres, &member);
        let next = subsample(&g, &d);
        let nodes: Vec<u32> = (0..n as u32)
            .filter(|&v| d[v as usize] != u32::MAX && d[v as usize].is_multiple_of(2))
            .collect();
        member = vec![false; n];
        for &v in &nodes {
            member[v as usize] = true;
        }
        let edges = next.edges();
        for &[a, b] in &edges {
            vertex_level[a as usize] = level as u8 + 1;
            vertex_level[b as usize] = level as u8 + 1;
        }
        g = next.to_csr();
        levels.push(CoarseLevel { edges, nodes });
    }
    Ok(CoarseHierarchy {
        levels,
        vertex_level,
    })
}
