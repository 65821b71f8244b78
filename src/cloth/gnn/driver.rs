//! [`GnnDriver`]: a rollout of the cloth GNN behind [`ClothDriver`], with HOOD's inference warm
//! start (`runners/postcvpr.py::collect_sample_wholeseq`; research note §5.4):
//!
//! * [`ClothDriver::start`] (HOOD's step 0): body static at frame 0 (`prev = pos = next`), cloth
//!   at the given garment with zero velocity, pins at their first positions, Δt =
//!   `initial_timestep` (1/3 s). Its prediction is frame 0 of the output.
//! * The first [`ClothDriver::step`] (HOOD's step 1): body velocity zero (`prev = pos`), cloth
//!   velocity = the warm start's predicted velocity (zero with `[model] settle_warm_start`),
//!   Δt = `regular_timestep`; later steps use the body's previous frame.
//!
//! Before step 0, HOOD's collision pre-solve ([`super::presolve`], `[model] push_eps`) moves the
//! cloth out of the frame-0 body. The garment as given is the rest state ("from any pose",
//! `datasets/from_any_pose.py`).

use super::graph::{ClothGraph, NodeType};
use super::presolve::collision_presolve;
use super::{ClothGnn, StepState, tensor_rows};
use crate::cloth::Material;
use crate::cloth::driver::{BodyFrame, ClothDriver, DriverReport};
use crate::cloth::garment::Garment;
use crate::cloth::solver::BodyStep;
use crate::{Error, Result};
use glam::{DVec3, Vec3};
use serde::Serialize;
use std::time::Instant;

/// What one GNN step did.
#[derive(Debug, Clone, Serialize)]
pub struct GnnFrameReport {
    /// Δt fed to the network, s.
    pub timestep: f64,
    /// Cloth → body edges (one per cloth vertex near the body).
    pub body_edges: usize,
    pub active_body_nodes: usize,
    /// Largest predicted acceleration, m/frame².
    pub max_acceleration: f64,
    pub seconds: f64,
}

/// The GNN stepping a garment.
#[derive(Debug, Clone)]
pub struct GnnDriver {
    gnn: ClothGnn,
    graph: ClothGraph,
    material: Material,
    pinned: Vec<usize>,
    positions: Vec<DVec3>,
    pos: Vec<Vec3>,
    prev: Vec<Vec3>,
    velocity: Vec<Vec3>,
    body_prev: Option<Vec<Vec3>>,
    body_type: Vec<NodeType>,
}

fn to_f32(p: &[DVec3]) -> Vec<Vec3> {
    p.iter().map(|q| q.as_vec3()).collect()
}

fn faces_u32(faces: &[[usize; 3]]) -> Vec<[u32; 3]> {
    faces.iter().map(|f| f.map(|v| v as u32)).collect()
}

impl GnnDriver {
    /// A rollout of `gnn` on the garment `rest`/`faces` (rest = initial state) with `pinned`
    /// vertices and material `material`. Errors on a non-manifold or degenerate garment, bad
    /// pins or a material outside what the network takes.
    pub fn new(
        gnn: ClothGnn,
        rest: Vec<DVec3>,
        faces: &[[usize; 3]],
        pinned: Vec<usize>,
        material: Material,
    ) -> Result<Self> {
        material.validate()?;
        let garment = Garment::from_f64(rest.clone(), faces_u32(faces))?;
        let graph = ClothGraph::new(&garment, &pinned, gnn.config().coarse_levels)?;
        let pos = to_f32(&rest);
        let n = pos.len();
        Ok(Self {
            gnn,
            graph,
            material,
            pinned,
            positions: rest,
            prev: pos.clone(),
            pos,
            velocity: vec![Vec3::ZERO; n],
            body_prev: None,
            body_type: Vec::new(),
        })
    }

    pub fn graph(&self) -> &ClothGraph {
        &self.graph
    }

    pub fn model(&self) -> &ClothGnn {
        &self.gnn
    }

    fn body_types(&mut self, nb: usize) -> Result<Vec<NodeType>> {
        if self.body_type.len() != nb {
            let mut t = vec![NodeType::Obstacle; nb];
            for &v in &self.gnn.config().omitted_body_vertices {
                if v >= nb {
                    return Err(Error::invalid(
                        "omitted body vertices",
                        format!("vertex {v} is past the {nb} body vertices"),
                    ));
                }
                t[v] = NodeType::ObstacleOmit;
            }
            self.body_type = t;
        }
        Ok(self.body_type.clone())
    }

    /// Cloth targets: pinned vertices at `pins` (in [`Self::pinned`] order), others where they are.
    fn targets(&self, pins: Option<&[DVec3]>) -> Result<Vec<Vec3>> {
        let mut t = self.pos.clone();
        if let Some(p) = pins {
            if p.len() != self.pinned.len() {
                return Err(Error::invalid(
                    "pin targets",
                    format!("expected {} positions, got {}", self.pinned.len(), p.len()),
                ));
            }
            for (&v, q) in self.pinned.iter().zip(p) {
                t[v] = q.as_vec3();
            }
        }
        Ok(t)
    }

    #[allow(clippy::too_many_arguments)]
    fn advance(
        &mut self,
        body_prev: &[Vec3],
        body_pos: &[Vec3],
        body_next: &[Vec3],
        body_faces: &[[u32; 3]],
        targets: Vec<Vec3>,
        timestep: f64,
    ) -> Result<DriverReport> {
        let clock = Instant::now();
        let body_type = self.body_types(body_pos.len())?;
        let state = StepState {
            cloth_prev: &self.prev,
            cloth_pos: &self.pos,
            cloth_target: &targets,
            cloth_velocity: &self.velocity,
            body_prev,
            body_pos,
            body_next,
            body_faces,
            body_type: &body_type,
            timestep: timestep as f32,
            material: self.material,
        };
        let out = self.gnn.step(&self.graph, &state)?;
        let positions = tensor_rows(out.positions)?;
        if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid(
                "GNN prediction",
                format!("vertex {i} is not finite (a model without normaliser statistics?)"),
            ));
        }
        let acc = tensor_rows(out.acceleration)?;
        self.velocity = tensor_rows(out.velocity)?;
        self.prev = out.features.cloth_pos.clone();
        self.pos = positions;
        self.positions = self.pos.iter().map(|p| p.as_dvec3()).collect();
        Ok(DriverReport::Gnn(GnnFrameReport {
            timestep,
            body_edges: out.features.body_edges.len(),
            active_body_nodes: out.features.active_body.len(),
            max_acceleration: acc.iter().map(|a| a.length()).fold(0.0f32, f32::max) as f64,
            seconds: clock.elapsed().as_secs_f64(),
        }))
    }
}

impl ClothDriver for GnnDriver {
    fn name(&self) -> &'static str {
        "gnn"
    }

    fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    fn pinned(&self) -> &[usize] {
        &self.pinned
    }

    fn start(
        &mut self,
        body: Option<BodyFrame<'_>>,
        pins: Option<&[DVec3]>,
    ) -> Result<Option<DriverReport>> {
        let (b, faces) = match body {
            Some(b) => (to_f32(b.positions), faces_u32(b.faces)),
            None => (Vec::new(), Vec::new()),
        };
        let push_eps = self.gnn.config().push_eps as f32;
        collision_presolve(&mut self.pos, &b, &faces, push_eps)?;
        self.prev = self.pos.clone();
        self.velocity = vec![Vec3::ZERO; self.pos.len()];
        let targets = self.targets(pins)?;
        let dt = self.gnn.config().initial_timestep;
        let r = self.advance(&b, &b, &b, &faces, targets, dt)?;
        if self.gnn.config().settle_warm_start {
            // `[model] settle_warm_start`: the warm step leaves the cloth at rest.
            self.prev = self.pos.clone();
            self.velocity = vec![Vec3::ZERO; self.pos.len()];
        }
        self.body_prev = Some(b);
        Ok(Some(r))
    }

    fn step(
        &mut self,
        body: Option<BodyStep<'_>>,
        pin_targets: Option<&[DVec3]>,
    ) -> Result<DriverReport> {
        let (pos, next, faces) = match body {
            Some(b) => {
                if b.start.len() != b.end.len() {
                    return Err(Error::invalid(
                        "body step",
                        format!(
                            "{} start positions but {} end positions (a body motion's vertex count must not change)",
                            b.start.len(),
                            b.end.len()
                        ),
                    ));
                }
                (to_f32(b.start), to_f32(b.end), faces_u32(b.faces))
            }
            None => (Vec::new(), Vec::new(), Vec::new()),
        };
        let prev = match self.body_prev.take() {
            Some(p) if p.len() == pos.len() => p,
            Some(p) => {
                return Err(Error::invalid(
                    "body step",
                    format!(
                        "{} body vertices, the previous frame had {} (a body motion's vertex count must not change)",
                        pos.len(),
                        p.len()
                    ),
                ));
            }
            None => pos.clone(),
        };
        let targets = self.targets(pin_targets)?;
        let dt = self.gnn.config().regular_timestep;
        let r = self.advance(&prev, &pos, &next, &faces, targets, dt)?;
        self.body_prev = Some(pos);
        Ok(r)
    }
}
