//! [`ClothGraph`]: the garment's static graph (mesh edges, coarse levels, node types, rest
//! geometry) and [`BodyEdges`], the cloth ↔ body edges rebuilt at every step (research note §1).

use crate::cloth::garment::Garment;
use crate::geometry::{CoarseHierarchy, PointTree, coarsen, default_centres, edges_to_adjacency};
use crate::{Error, Result};
use glam::Vec3;
use std::collections::BTreeMap;

/// HOOD's node types (`utils/common.py::NodeType`); the type embedding has [`NODE_TYPE_COUNT`] rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum NodeType {
    /// A free cloth vertex.
    Normal = 0,
    /// A body vertex.
    Obstacle = 1,
    /// A body vertex that gets no body edges (HOOD: the hands).
    ObstacleOmit = 2,
    /// A pinned cloth vertex (follows its target).
    Handle = 3,
}

/// Rows of HOOD's node-type embedding (`NodeType.SIZE`).
pub const NODE_TYPE_COUNT: usize = 9;

impl NodeType {
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Directed edges in HOOD's `edge_index` layout: edge `k` goes from `senders[k]` (PyG `j`,
/// source) to `receivers[k]` (PyG `i`, target); messages are summed into receivers.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EdgeSet {
    pub senders: Vec<u32>,
    pub receivers: Vec<u32>,
}

impl EdgeSet {
    pub fn len(&self) -> usize {
        self.senders.len()
    }

    pub fn is_empty(&self) -> bool {
        self.senders.is_empty()
    }

    /// Both directions of undirected `edges` in HOOD's coarse layout: every `[a, b]` first, then
    /// every `[b, a]` (`np.concatenate([e, e[:, [1, 0]]])`).
    pub fn doubled(edges: &[[u32; 2]]) -> Self {
        let mut senders: Vec<u32> = edges.iter().map(|e| e[0]).collect();
        let mut receivers: Vec<u32> = edges.iter().map(|e| e[1]).collect();
        senders.extend(edges.iter().map(|e| e[1]));
        receivers.extend(edges.iter().map(|e| e[0]));
        Self { senders, receivers }
    }

    /// The nodes any edge touches, as a mask over `n` nodes.
    pub fn node_mask(&self, n: usize) -> Vec<bool> {
        let mut m = vec![false; n];
        for (&s, &r) in self.senders.iter().zip(&self.receivers) {
            m[s as usize] = true;
            m[r as usize] = true;
        }
        m
    }
}

/// HOOD's `triangles_to_edges`: every triangle edge, deduplicated as `(max, min)` pairs sorted by
/// `(max, min)`, then both directions: senders `[max…, min…]`, receivers `[min…, max…]`.
pub fn triangles_to_edges(faces: &[[u32; 3]]) -> EdgeSet {
    let mut pairs: Vec<(u32, u32)> = faces
        .iter()
        .flat_map(|f| [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])])
        .map(|(a, b)| (a.max(b), a.min(b)))
        .collect();
    pairs.sort_unstable();
    pairs.dedup();
    let mut senders: Vec<u32> = pairs.iter().map(|p| p.0).collect();
    let mut receivers: Vec<u32> = pairs.iter().map(|p| p.1).collect();
    senders.extend(pairs.iter().map(|p| p.1));
    receivers.extend(pairs.iter().map(|p| p.0));
    EdgeSet { senders, receivers }
}

/// Checks that `faces` form a manifold-edged triangle mesh over `n` vertices: indices in range,
/// no repeated corner, no edge shared by more than two faces.
pub fn check_manifold(faces: &[[u32; 3]], n: usize) -> Result<()> {
    let mut count: BTreeMap<(u32, u32), u32> = BTreeMap::new();
    for (fi, f) in faces.iter().enumerate() {
        if f.iter().any(|&v| v as usize >= n) {
            return Err(Error::invalid(
                "garment faces",
                format!("face {fi} = {f:?} indexes past the {n} vertices"),
            ));
        }
        if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
            return Err(Error::invalid(
                "garment faces",
                format!("face {fi} = {f:?} repeats a vertex"),
            ));
        }
        for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            let c = count.entry((a.min(b), a.max(b))).or_default();
            *c += 1;
            if *c > 2 {
                return Err(Error::invalid(
                    "garment mesh",
                    format!(
                        "not a manifold triangle mesh: edge ({}, {}) is shared by more than two faces (face {fi} is the third)",
                        a.min(b),
                        a.max(b)
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The garment's graph: everything about it that does not change during a rollout.
#[derive(Debug, Clone)]
pub struct ClothGraph {
    /// Rest (canonical) positions, the `rest_pos` of the edge features.
    pub rest: Vec<Vec3>,
    pub faces: Vec<[u32; 3]>,
    /// Per vertex, the lumped rest area `Σ A_adj / 3`, m² (mass = density × this).
    pub vertex_area: Vec<f64>,
    /// `Normal` or `Handle` per cloth vertex.
    pub node_type: Vec<NodeType>,
    /// Mesh edges in [`triangles_to_edges`] order.
    pub mesh_edges: EdgeSet,
    /// Coarse level `k` in both directions ([`EdgeSet::doubled`]).
    pub coarse_edges: Vec<EdgeSet>,
    /// `i + 1` for the deepest coarse level `i` touching the vertex, 0 if none.
    pub vertex_level: Vec<u8>,
}

impl ClothGraph {
    /// The graph of `garment` with `pinned` vertices and `coarse_levels` levels built by
    /// [`coarsen`] from HOOD's centre choice (the first `nx.center` node of each component).
    pub fn new(garment: &Garment, pinned: &[usize], coarse_levels: usize) -> Result<Self> {
        let n = garment.vertex_count();
        check_manifold(&garment.faces, n)?;
        let mesh_edges = triangles_to_edges(&garment.faces);
        let undirected: Vec<[u32; 2]> = mesh_edges.senders[..mesh_edges.len() / 2]
            .iter()
            .zip(&mesh_edges.receivers)
            .map(|(&a, &b)| [a.min(b), a.max(b)])
            .collect();
        let adjacency = edges_to_adjacency(n, &undirected);
        let centres = default_centres(&adjacency);
        let hierarchy = coarsen(&adjacency, &centres, coarse_levels)?;
        Self::from_hierarchy(garment, pinned, mesh_edges, hierarchy)
    }

    fn from_hierarchy(
        garment: &Garment,
        pinned: &[usize],
        mesh_edges: EdgeSet,
        h: CoarseHierarchy,
    ) -> Result<Self> {
        let coarse_edges = h
            .levels
            .iter()
            .map(|l| EdgeSet::doubled(&l.edges))
            .collect();
        Self::from_parts(garment, pinned, mesh_edges, coarse_edges, h.vertex_level)
    }

    /// A graph from given edge sets (e.g. HOOD's own coarse edges from a fixture). Checks every
    /// index.
    pub fn from_parts(
        garment: &Garment,
        pinned: &[usize],
        mesh_edges: EdgeSet,
        coarse_edges: Vec<EdgeSet>,
        vertex_level: Vec<u8>,
    ) -> Result<Self> {
        let n = garment.vertex_count();
        let mut node_type = vec![NodeType::Normal; n];
        for &p in pinned {
            if p >= n {
                return Err(Error::invalid(
                    "pinned vertices",
                    format!("index {p} is past the {n} cloth vertices"),
                ));
            }
            node_type[p] = NodeType::Handle;
        }
        for (name, set) in std::iter::once(("mesh edges".to_string(), &mesh_edges)).chain(
            coarse_edges
                .iter()
                .enumerate()
                .map(|(k, s)| (format!("coarse edges {k}"), s)),
        ) {
            if set.senders.len() != set.receivers.len() {
                return Err(Error::invalid(
                    name,
                    "senders and receivers differ in length",
                ));
            }
            if let Some(v) = set
                .senders
                .iter()
                .chain(&set.receivers)
                .find(|&&v| v as usize >= n)
            {
                return Err(Error::invalid(
                    name,
                    format!("vertex {v} is past the {n} cloth vertices"),
                ));
            }
        }
        if vertex_level.len() != n {
            return Err(Error::invalid(
                "vertex levels",
                format!("{} entries for {n} vertices", vertex_level.len()),
            ));
        }
        if let Some(&l) = vertex_level
            .iter()
            .find(|&&l| l as usize > coarse_edges.len())
        {
            return Err(Error::invalid(
                "vertex levels",
                format!("level {l} with {} coarse levels", coarse_edges.len()),
            ));
        }
        Ok(Self {
            rest: garment.rest.iter().map(|p| p.as_vec3()).collect(),
            faces: garment.faces.clone(),
            vertex_area: garment.vertex_area.clone(),
            node_type,
            mesh_edges,
            coarse_edges,
            vertex_level,
        })
    }

    pub fn vertex_count(&self) -> usize {
        self.rest.len()
    }

    pub fn coarse_levels(&self) -> usize {
        self.coarse_edges.len()
    }

    /// Whether vertex `v` is pinned.
    pub fn is_pinned(&self, v: usize) -> bool {
        self.node_type[v] == NodeType::Handle
    }
}

/// Cloth → body edges of one step (HOOD `add_positional_edges` with `k_world_edges = 1`): for each
/// cloth vertex in order, its nearest body vertex if within the radius and not omitted.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BodyEdges {
    /// Cloth endpoint of each edge (ascending).
    pub cloth: Vec<u32>,
    /// Body endpoint of each edge.
    pub body: Vec<u32>,
}

impl BodyEdges {
    /// Nearest body vertex of every cloth vertex (kd-tree over the current body positions), kept
    /// when `distance ≤ radius` and its type is not `ObstacleOmit`.
    pub fn nearest(
        cloth: &[Vec3],
        body: &[Vec3],
        body_type: &[NodeType],
        radius: f32,
    ) -> Result<Self> {
        if body_type.len() != body.len() {
            return Err(Error::invalid(
                "body vertex types",
                format!("{} types for {} body vertices", body_type.len(), body.len()),
            ));
        }
        if let Some(i) = cloth.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid(
                "cloth positions",
                format!("vertex {i} is not finite: {:?}", cloth[i]),
            ));
        }
        let mut out = Self::default();
        if body.is_empty() {
            return Ok(out);
        }
        let tree = PointTree::new(body)?;
        for (c, p) in cloth.iter().enumerate() {
            let Some(nb) = tree.nearest(*p) else { continue };
            if nb.distance <= radius && body_type[nb.index as usize] != NodeType::ObstacleOmit {
                out.cloth.push(c as u32);
                out.body.push(nb.index);
            }
        }
        Ok(out)
    }

    pub fn len(&self) -> usize {
        self.cloth.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cloth.is_empty()
    }

    /// The body nodes with at least one edge ("active"), ascending (`torch.unique`).
    pub fn active_body_nodes(&self) -> Vec<u32> {
        let mut a = self.body.clone();
        a.sort_unstable();
        a.dedup();
        a
    }
}

/// HOOD's vertex normals (`VertexNormalsPYG`): per face `e0×e1 + e1×e2 + e2×e0` with
/// `e0 = v1−v0, e1 = v2−v1, e2 = v0−v2`, summed into the corners, normalised (`F.normalize`,
/// ε = 1e-12).
pub fn hood_vertex_normals(positions: &[Vec3], faces: &[[u32; 3]]) -> Vec<Vec3> {
    let mut acc = vec![Vec3::ZERO; positions.len()];
    for f in faces {
        let [v0, v1, v2] = f.map(|v| positions[v as usize]);
        let (e0, e1, e2) = (v1 - v0, v2 - v1, v0 - v2);
        let n = e0.cross(e1) + e1.cross(e2) + e2.cross(e0);
        for &v in f {
            acc[v as usize] += n;
        }
    }
    acc.into_iter().map(|n| n / n.length().max(1e-12)).collect()
}
