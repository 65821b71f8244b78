//! The HOOD cloth GNN (Grigorev et al. 2023, postcvpr model; research note `anchor-hood.md`
//! §1–3, §5.4, §6): PICA §3.4's `a_t = GNN(G_{t−1}, ρ)`, `v_t = v_{t−1} + a_t`, `p_t = p_{t−1} + v_t`.
//!
//! * [`graph`]: [`ClothGraph`] (mesh edges in HOOD's order, BFS-parity coarse levels, node types,
//!   vertex levels) and [`BodyEdges`] (nearest body vertex within the collision radius, every step).
//! * [`features`]: node and edge features exactly as HOOD builds them.
//! * [`normalizer`]: HOOD's cumulative running normalisers, frozen at inference.
//! * [`schedule`]: the hierarchical processor schedule parsed from HOOD's architecture string.
//! * [`model`]: the Burn modules (trainable, any backend), their hot ops in [`crate::ops`].
//! * [`hood`]: HOOD state dicts → [`ClothGnn`] (and back); [`checkpoint`]: our `.bpk` files.
//! * [`presolve`]: HOOD's collision pre-solve before a rollout's first step.
//! * [`driver`]: [`GnnDriver`], the GNN behind [`crate::cloth::driver::ClothDriver`].
//!
//! [`ClothGnn::step`] is HOOD's `Model.forward`: replace pinned vertices by their targets, build
//! the body edges and features, run the network, de-normalise the output and integrate
//! (`get_position`): `v' = v + a`, `x' = x + v + a`; pinned vertices go to their target with
//! velocity `target − x` (which is 0, since `x` was already replaced by the target).
//!
//! Four optional extensions to HOOD, all off by default ([`GnnConfig::extensions`]): a global
//! node (`global_node`, [`model`]), pinned nodes' motion as their velocity feature
//! (`pin_velocity`), the output in m/s² (`physical_acceleration`, [`ClothGnn::output_unit`]) and
//! the cloth at rest after the warm-start step (`settle_warm_start`, training and
//! [`GnnDriver`]). With none of them the model is HOOD's and maps to a HOOD checkpoint.

pub mod checkpoint;
pub mod config;
pub mod driver;
pub mod eval;
pub mod features;
pub mod graph;
pub mod hood;
pub mod model;
pub mod normalizer;
pub mod presolve;
pub mod schedule;
pub mod train;

pub use config::{GnnConfig, GnnFileConfig};
pub use driver::GnnDriver;
pub use features::{MaterialInputs, StepFeatures, StepState, build_features};
pub use graph::{BodyEdges, ClothGraph, EdgeSet, NodeType, triangles_to_edges};
pub use model::GnnNetwork;
pub use normalizer::{Normalizer, Normalizers};
pub use schedule::{EdgeKey, LevelChange, Schedule};

use crate::{Error, Result};
use burn::tensor::{Device, Tensor, TensorData};
use glam::Vec3;

/// A cloth GNN: its config, parsed schedule, network and normaliser statistics.
#[derive(Debug, Clone)]
pub struct ClothGnn {
    config: GnnConfig,
    schedule: Schedule,
    pub network: GnnNetwork,
    pub normalizers: Normalizers,
    device: Device,
}

/// One step's result.
#[derive(Debug, Clone)]
pub struct GnnStepOutput {
    /// Predicted accelerations `[Nc, 3]`, m/frame² (the output normaliser's inverse applied).
    pub acceleration: Tensor<2>,
    /// Next positions `[Nc, 3]`.
    pub positions: Tensor<2>,
    /// Predicted velocities `[Nc, 3]` (the next step's velocity feature).
    pub velocity: Tensor<2>,
    /// The features the step was computed from (graph, body edges, replaced positions).
    pub features: StepFeatures,
}

/// Rows of a `[N, 3]` tensor as points.
pub fn tensor_rows(t: Tensor<2>) -> Result<Vec<Vec3>> {
    let v: Vec<f32> = t
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| Error::invalid("GNN output", format!("{e:?}")))?;
    Ok(v.chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect())
}

fn points_tensor(p: &[Vec3], device: &Device) -> Tensor<2> {
    let v: Vec<f32> = p.iter().flat_map(|q| q.to_array()).collect();
    Tensor::from_data(TensorData::new(v, [p.len(), 3]), device)
}

fn row_tensor(v: &[f32], device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), [1, v.len()]), device)
}

impl ClothGnn {
    /// A randomly initialised model (seed `config.seed`) with empty normaliser statistics.
    pub fn new(config: GnnConfig, device: &Device) -> Result<Self> {
        config.check()?;
        let schedule = config.schedule()?;
        let network = GnnNetwork::from_config(&config, &schedule, device);
        Ok(Self {
            config,
            schedule,
            network,
            normalizers: Normalizers::default(),
            device: device.clone(),
        })
    }

    /// From parts (used by the loaders; the network must have been built for `config`).
    pub(crate) fn from_parts(
        config: GnnConfig,
        network: GnnNetwork,
        normalizers: Normalizers,
        device: &Device,
    ) -> Result<Self> {
        let schedule = config.schedule()?;
        Ok(Self {
            config,
            schedule,
            network,
            normalizers,
            device: device.clone(),
        })
    }

    pub fn config(&self) -> &GnnConfig {
        &self.config
    }

    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// What one unit of the de-normalised network output is in a step of `timestep` seconds,
    /// as a per-step second difference: 1 (HOOD), or `Δt²` with `physical_acceleration`.
    pub fn output_unit(&self, timestep: f64) -> f64 {
        if self.config.physical_acceleration {
            timestep * timestep
        } else {
            1.0
        }
    }

    /// One step with frozen normalisers (inference).
    pub fn step(&self, graph: &ClothGraph, state: &StepState<'_>) -> Result<GnnStepOutput> {
        let mut norms = self.normalizers.clone();
        self.run(graph, state, &mut norms, false)
    }

    /// One step that first adds its statistics to every normaliser (HOOD `is_training=True`), in
    /// HOOD's order: mesh/coarse edges, body edges, nodes, then the output normaliser with the
    /// target acceleration `x_target − 2x + x_prev` after the prediction was de-normalised.
    pub fn step_accumulating(
        &mut self,
        graph: &ClothGraph,
        state: &StepState<'_>,
    ) -> Result<GnnStepOutput> {
        let mut norms = self.normalizers.clone();
        let out = self.run(graph, state, &mut norms, true)?;
        self.normalizers = norms;
        Ok(out)
    }

    fn run(
        &self,
        graph: &ClothGraph,
        state: &StepState<'_>,
        norms: &mut Normalizers,
        accumulate: bool,
    ) -> Result<GnnStepOutput> {
        if graph.coarse_levels() != self.config.coarse_levels {
            return Err(Error::invalid(
                "cloth graph",
                format!(
                    "{} coarse levels, the model has {}",
                    graph.coarse_levels(),
                    self.config.coarse_levels
                ),
            ));
        }
        let device = &self.device;
        let pin_velocity: Vec<Vec3>;
        let pinned_state;
        let nc = graph.vertex_count();
        let sized = [state.cloth_pos, state.cloth_target, state.cloth_velocity]
            .iter()
            .all(|v| v.len() == nc);
        // `[model] pin_velocity`: a pinned node's velocity is its motion over the step (a
        // wrongly sized state is left to `build_features` to refuse).
        let state = if self.config.pin_velocity && sized {
            pin_velocity = (0..nc)
                .map(|v| {
                    if graph.is_pinned(v) {
                        state.cloth_target[v] - state.cloth_pos[v]
                    } else {
                        state.cloth_velocity[v]
                    }
                })
                .collect();
            pinned_state = StepState {
                cloth_velocity: &pin_velocity,
                ..*state
            };
            &pinned_state
        } else {
            state
        };
        let f = build_features(
            graph,
            state,
            self.config.collision_radius as f32,
            norms,
            accumulate,
        )?;
        if accumulate {
            let table = |p: &burn::module::Param<Tensor<2>>| -> Result<Vec<f32>> {
                p.val()
                    .into_data()
                    .try_to_vec::<f32>()
                    .map_err(|e| Error::invalid("embedding table", format!("{e:?}")))
            };
            let raw = f.node_raw(
                &table(&self.network.node_type_embedding)?,
                &table(&self.network.vertex_level_embedding)?,
            );
            norms.node.accumulate(&raw);
        }
        let nodes = self
            .network
            .node_features(&f, &norms.node.mean(), &norms.node.std(), device);
        let out = self.network.forward(&self.schedule, &f, nodes, device)?;
        // `[model] physical_acceleration`: the de-normalised output is in m/s², times Δt².
        let unit = self.output_unit(state.timestep as f64) as f32;
        let acceleration = (out * row_tensor(&norms.output.std(), device)
            + row_tensor(&norms.output.mean(), device))
            * unit;

        let pinned: Vec<f32> = (0..nc)
            .map(|v| if graph.is_pinned(v) { 1.0 } else { 0.0 })
            .collect();
        let pinned = Tensor::<2>::from_data(TensorData::new(pinned, [nc, 1]), device);
        let free = pinned.clone().neg() + 1.0;
        let cur = points_tensor(&f.cloth_pos, device);
        let target = points_tensor(state.cloth_target, device);
        let velocity = points_tensor(state.cloth_velocity, device);
        let pred_velocity = (velocity.clone() + acceleration.clone()) * free.clone()
            + (target.clone() - cur.clone()) * pinned.clone();
        let positions = (cur + velocity + acceleration.clone()) * free + target * pinned;
        if accumulate {
            let target_acc: Vec<f32> = (0..nc)
                .flat_map(|v| {
                    ((state.cloth_target[v] - 2.0 * f.cloth_pos[v] + f.cloth_prev[v]) / unit)
                        .to_array()
                })
                .collect();
            norms.output.accumulate(&target_acc);
        }
        Ok(GnnStepOutput {
            acceleration,
            positions,
            velocity: pred_velocity,
            features: f,
        })
    }
}
