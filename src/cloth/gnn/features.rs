//! The input features of one GNN step, exactly as HOOD postcvpr's `Model.prepare_inputs` builds
//! them (`models/postcvpr.py`; research note §2.1–2.3), on the host in f32.
//!
//! Nodes are indexed cloth first (`0..Nc`), then the *active* body nodes (those with a body edge),
//! in ascending body-vertex order (HOOD's boolean-mask order), at `Nc..Nc+Na`. Inactive body nodes
//! never send a message to the cloth, so leaving them out changes no cloth output.
//!
//! * Node (24): `[velocity(3), type_emb(9), level_emb(4), normal(3), Δt, log m]` (21, normalised
//!   with the node normaliser *in the network*, because the embeddings are learned) +
//!   `[bend_in, mu_in, lambda_in]` (raw). Body nodes: `log m = −1`, materials `−1`.
//! * Mesh and coarse edges (12): `[x_s−x_r (3), |·|, X_s−X_r (3), |·|, Δt]` (9, normalised here with
//!   the shared mesh-edge normaliser, one call per edge set in the order mesh, c0, c1, …) + the
//!   three material inputs.
//! * Body edges (9, normalised together): cloth→body ("direct") `[x_c−y_b(t), |·|, x_c−y_b(t+1),
//!   |·|, Δt]` and body→cloth ("inverse") with the vectors negated — both sender minus receiver.

use super::graph::{BodyEdges, ClothGraph, EdgeSet, NodeType, hood_vertex_normals};
use super::normalizer::{MESH_EDGE_NORMALIZED, Normalizers, WORLD_EDGE_FEATURES};
use crate::cloth::Material;
use crate::{Error, Result};
use glam::Vec3;

/// HOOD's material sampling ranges in f64 (`configs/postcvpr.yaml`, `runner.material`).
pub const HOOD_LAME_MU_RANGE: (f64, f64) = (15909.0, 63636.0);
pub const HOOD_LAME_LAMBDA_RANGE: (f64, f64) = (3535.414406069427, 93333.73508005822);
pub const HOOD_BENDING_RANGE: (f64, f64) = (6.370782056371576e-08, 0.0013139737991266374);

/// The three material inputs of nodes and edges, normalised to [0, 1] over HOOD's ranges:
/// `bend_in`, `mu_in` log-scaled (`relative_between_log`), `lambda_in` linear (`relative_between`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MaterialInputs {
    pub bending: f32,
    pub lame_mu: f32,
    pub lame_lambda: f32,
}

impl MaterialInputs {
    pub fn new(m: &Material) -> Self {
        let log_rel =
            |(lo, hi): (f64, f64), v: f32| ((v as f64).ln() - lo.ln()) / (hi.ln() - lo.ln());
        let rel = |(lo, hi): (f64, f64), v: f32| (v as f64 - lo) / (hi - lo);
        Self {
            bending: log_rel(HOOD_BENDING_RANGE, m.bending) as f32,
            lame_mu: log_rel(HOOD_LAME_MU_RANGE, m.lame_mu) as f32,
            lame_lambda: rel(HOOD_LAME_LAMBDA_RANGE, m.lame_lambda) as f32,
        }
    }

    /// In HOOD's column order `[bending, mu, lambda]`.
    pub fn columns(&self) -> [f32; 3] {
        [self.bending, self.lame_mu, self.lame_lambda]
    }
}

/// The state one step starts from (HOOD's `sample` fields). Positions in metres; velocities are
/// per-frame displacements.
#[derive(Debug, Clone, Copy)]
pub struct StepState<'a> {
    pub cloth_prev: &'a [Vec3],
    pub cloth_pos: &'a [Vec3],
    /// Next-frame positions; only the pinned vertices' entries are used.
    pub cloth_target: &'a [Vec3],
    /// The cloth velocity feature: the previous step's predicted velocity (first step `pos − prev`).
    pub cloth_velocity: &'a [Vec3],
    pub body_prev: &'a [Vec3],
    pub body_pos: &'a [Vec3],
    pub body_next: &'a [Vec3],
    pub body_faces: &'a [[u32; 3]],
    /// `Obstacle` or `ObstacleOmit` per body vertex.
    pub body_type: &'a [NodeType],
    /// Δt, s.
    pub timestep: f32,
    pub material: Material,
}

/// One edge set with its features, `[E, width]` row-major.
#[derive(Debug, Clone, Default)]
pub struct EdgeFeatures {
    pub edges: EdgeSet,
    pub features: Vec<f32>,
    pub width: usize,
}

/// Everything a network forward needs, plus the replaced positions the integration uses.
#[derive(Debug, Clone)]
pub struct StepFeatures {
    pub cloth_count: usize,
    /// Active body vertices (ascending): node `Nc + k` is body vertex `active_body[k]`.
    pub active_body: Vec<u32>,
    pub body_edges: BodyEdges,
    /// Cloth positions after HOOD's `replace_pinned_verts` (pinned: the target).
    pub cloth_pos: Vec<Vec3>,
    /// Cloth previous positions after the replacement (pinned: the old position).
    pub cloth_prev: Vec<Vec3>,
    /// `[N, 3]` velocities.
    pub node_velocity: Vec<f32>,
    /// `[N, 3]` unit normals.
    pub node_normals: Vec<f32>,
    /// `[N, 2]` `[Δt, log m]`.
    pub node_time_mass: Vec<f32>,
    /// `[N, 3]` material inputs (body: −1).
    pub node_material: Vec<f32>,
    /// Type and level embedding rows per node.
    pub node_type: Vec<u32>,
    pub node_level: Vec<u32>,
    /// Mesh edges, `[E, 12]` (normalised 9 + material 3).
    pub mesh: EdgeFeatures,
    /// Coarse levels, `[E_k, 12]` each.
    pub coarse: Vec<EdgeFeatures>,
    /// Body edges `[2E, 9]` in the combined node indexing: the `E` direct edges (cloth → body)
    /// first, then the `E` inverse edges (body → cloth).
    pub world: EdgeFeatures,
    /// The cloth endpoint of each body edge (for HOOD's downsampling filter).
    pub world_cloth_end: Vec<u32>,
}

impl StepFeatures {
    pub fn node_count(&self) -> usize {
        self.cloth_count + self.active_body.len()
    }

    /// The 21 to-be-normalised node columns on the host, given the embedding tables
    /// (row-major `[9, 9]` and `[L+1, 4]`): what the node normaliser accumulates.
    pub fn node_raw(&self, type_table: &[f32], level_table: &[f32]) -> Vec<f32> {
        let n = self.node_count();
        let mut out = Vec::with_capacity(n * 21);
        for i in 0..n {
            out.extend_from_slice(&self.node_velocity[3 * i..3 * i + 3]);
            let t = self.node_type[i] as usize;
            out.extend_from_slice(&type_table[9 * t..9 * t + 9]);
            let l = self.node_level[i] as usize;
            out.extend_from_slice(&level_table[4 * l..4 * l + 4]);
            out.extend_from_slice(&self.node_normals[3 * i..3 * i + 3]);
            out.extend_from_slice(&self.node_time_mass[2 * i..2 * i + 2]);
        }
        out
    }
}

fn check_len(what: &str, got: usize, want: usize) -> Result<()> {
    if got != want {
        return Err(Error::invalid(
            what,
            format!("expected {want} entries, got {got}"),
        ));
    }
    Ok(())
}

fn check_finite(what: &str, v: &[Vec3]) -> Result<()> {
    if let Some(i) = v.iter().position(|p| !p.is_finite()) {
        return Err(Error::invalid(
            what,
            format!("vertex {i} is not finite: {:?}", v[i]),
        ));
    }
    Ok(())
}

/// Mesh-style edge features `[x_s−x_r, |·|, X_s−X_r, |·|, Δt]` (9 columns) of `edges`.
fn mesh_edge_raw(pos: &[Vec3], rest: &[Vec3], edges: &EdgeSet, dt: f32) -> Vec<f32> {
    let mut f = Vec::with_capacity(edges.len() * MESH_EDGE_NORMALIZED);
    for (&s, &r) in edges.senders.iter().zip(&edges.receivers) {
        let d = pos[s as usize] - pos[r as usize];
        let dr = rest[s as usize] - rest[r as usize];
        f.extend_from_slice(&[d.x, d.y, d.z, d.length(), dr.x, dr.y, dr.z, dr.length(), dt]);
    }
    f
}

/// Appends the three raw material columns to normalised 9-column rows.
fn with_material(normalised: &[f32], mat: [f32; 3]) -> Vec<f32> {
    let mut out = Vec::with_capacity(normalised.len() / 9 * 12);
    for row in normalised.chunks_exact(9) {
        out.extend_from_slice(row);
        out.extend_from_slice(&mat);
    }
    out
}

/// Builds the features of one step (HOOD `prepare_inputs` up to, not including, the node
/// normalisation). With `accumulate`, the edge normalisers first add this step's statistics, in
/// HOOD's call order (mesh, coarse 0, 1, …, body).
pub fn build_features(
    graph: &ClothGraph,
    state: &StepState<'_>,
    collision_radius: f32,
    normalizers: &mut Normalizers,
    accumulate: bool,
) -> Result<StepFeatures> {
    let nc = graph.vertex_count();
    let nb = state.body_pos.len();
    for (what, v) in [
        ("cloth previous positions", state.cloth_prev),
        ("cloth positions", state.cloth_pos),
        ("cloth targets", state.cloth_target),
        ("cloth velocities", state.cloth_velocity),
    ] {
        check_len(what, v.len(), nc)?;
        check_finite(what, v)?;
    }
    for (what, v) in [
        ("body previous positions", state.body_prev),
        ("body next positions", state.body_next),
    ] {
        check_len(what, v.len(), nb)?;
        check_finite(what, v)?;
    }
    check_finite("body positions", state.body_pos)?;
    check_len("body vertex types", state.body_type.len(), nb)?;
    if let Some((fi, f)) = state
        .body_faces
        .iter()
        .enumerate()
        .find(|(_, f)| f.iter().any(|&v| v as usize >= nb))
    {
        return Err(Error::invalid(
            "body faces",
            format!("face {fi} = {f:?} indexes past the {nb} body vertices"),
        ));
    }
    if !(state.timestep.is_finite() && state.timestep > 0.0) {
        return Err(Error::invalid(
            "GNN timestep",
            format!("a finite Δt > 0, got {}", state.timestep),
        ));
    }
    state.material.validate()?;

    // replace_pinned_verts: prev ← pos, pos ← target for pinned vertices.
    let mut cloth_pos = state.cloth_pos.to_vec();
    let mut cloth_prev = state.cloth_prev.to_vec();
    for v in 0..nc {
        if graph.is_pinned(v) {
            cloth_prev[v] = state.cloth_pos[v];
            cloth_pos[v] = state.cloth_target[v];
        }
    }

    let body_edges = BodyEdges::nearest(
        &cloth_pos,
        state.body_pos,
        state.body_type,
        collision_radius,
    )?;
    let active_body = body_edges.active_body_nodes();
    let mut local = vec![u32::MAX; nb];
    for (k, &b) in active_body.iter().enumerate() {
        local[b as usize] = (nc + k) as u32;
    }
    let n = nc + active_body.len();
    let dt = state.timestep;
    let mat = MaterialInputs::new(&state.material).columns();

    // Nodes.
    let cloth_normals = hood_vertex_normals(&cloth_pos, &graph.faces);
    let body_normals = hood_vertex_normals(state.body_pos, state.body_faces);
    let mut node_velocity = Vec::with_capacity(3 * n);
    let mut node_normals = Vec::with_capacity(3 * n);
    let mut node_time_mass = Vec::with_capacity(2 * n);
    let mut node_material = Vec::with_capacity(3 * n);
    let mut node_type = Vec::with_capacity(n);
    let mut node_level = Vec::with_capacity(n);
    let density = state.material.density as f64;
    // v indexes five per-vertex arrays in lockstep.
    #[allow(clippy::needless_range_loop)]
    for v in 0..nc {
        node_velocity.extend_from_slice(&state.cloth_velocity[v].to_array());
        node_normals.extend_from_slice(&cloth_normals[v].to_array());
        let mass = (density * graph.vertex_area[v]) as f32;
        node_time_mass.extend_from_slice(&[dt, mass.ln()]);
        node_material.extend_from_slice(&mat);
        node_type.push(graph.node_type[v].index() as u32);
        node_level.push(graph.vertex_level[v] as u32);
    }
    for &b in &active_body {
        let b = b as usize;
        node_velocity.extend_from_slice(&(state.body_pos[b] - state.body_prev[b]).to_array());
        node_normals.extend_from_slice(&body_normals[b].to_array());
        node_time_mass.extend_from_slice(&[dt, -1.0]);
        node_material.extend_from_slice(&[-1.0; 3]);
        node_type.push(state.body_type[b].index() as u32);
        node_level.push(0);
    }

    // Mesh and coarse edges share the mesh-edge normaliser, one call per set.
    let mut edge_set = |edges: &EdgeSet| -> EdgeFeatures {
        let mut raw = mesh_edge_raw(&cloth_pos, &graph.rest, edges, dt);
        normalizers.mesh_edge.apply(&mut raw, accumulate);
        EdgeFeatures {
            edges: edges.clone(),
            features: with_material(&raw, mat),
            width: 12,
        }
    };
    let mesh = edge_set(&graph.mesh_edges);
    let coarse: Vec<EdgeFeatures> = graph.coarse_edges.iter().map(&mut edge_set).collect();

    // Body edges: direct (cloth → body) then inverse (body → cloth), normalised together.
    let ne = body_edges.len();
    let mut world_raw = Vec::with_capacity(2 * ne * WORLD_EDGE_FEATURES);
    let mut inverse = Vec::with_capacity(ne * WORLD_EDGE_FEATURES);
    let mut senders = Vec::with_capacity(2 * ne);
    let mut receivers = Vec::with_capacity(2 * ne);
    for (&c, &b) in body_edges.cloth.iter().zip(&body_edges.body) {
        let x = cloth_pos[c as usize];
        let d = x - state.body_pos[b as usize];
        let dn = x - state.body_next[b as usize];
        let (l, ln) = (d.length(), dn.length());
        world_raw.extend_from_slice(&[d.x, d.y, d.z, l, dn.x, dn.y, dn.z, ln, dt]);
        inverse.extend_from_slice(&[-d.x, -d.y, -d.z, l, -dn.x, -dn.y, -dn.z, ln, dt]);
        senders.push(c);
        receivers.push(local[b as usize]);
    }
    world_raw.extend_from_slice(&inverse);
    senders.extend(body_edges.body.iter().map(|&b| local[b as usize]));
    receivers.extend_from_slice(&body_edges.cloth);
    normalizers.world_edge.apply(&mut world_raw, accumulate);
    let mut world_cloth_end = body_edges.cloth.clone();
    world_cloth_end.extend_from_slice(&body_edges.cloth);

    Ok(StepFeatures {
        cloth_count: nc,
        active_body,
        body_edges,
        cloth_pos,
        cloth_prev,
        node_velocity,
        node_normals,
        node_time_mass,
        node_material,
        node_type,
        node_level,
        mesh,
        coarse,
        world: EdgeFeatures {
            edges: EdgeSet { senders, receivers },
            features: world_raw,
            width: WORLD_EDGE_FEATURES,
        },
        world_cloth_end,
    })
}
