//! `[model]` of `configs/gnn.toml`: the cloth GNN's sizes, schedule and graph settings.
//!
//! Defaults are HOOD postcvpr's (`models/postcvpr.py::Config`, `configs/postcvpr.yaml`):
//! width 128, 2 hidden layers, the 15-block hierarchical schedule, 3 coarse levels, body edges
//! within 3 cm. [`GnnConfig::hood_postcvpr`] is that preset; [`GnnConfig::cpu`] sizes it down.

use super::schedule::{HOOD_POSTCVPR_ARCHITECTURE, Schedule};
use crate::config::{Checker, ConfigError, Validate};
use serde::{Deserialize, Serialize};

/// The network and graph settings of a [`super::ClothGnn`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnnConfig {
    /// Latent width of every MLP (HOOD `latent_size`: 128).
    pub latent_size: usize,
    /// Hidden layers per MLP (HOOD `num_layers`: 2, i.e. three Linear layers).
    pub mlp_hidden_layers: usize,
    /// The processor schedule (see [`Schedule::parse`]).
    pub architecture: String,
    /// Coarse levels of the graph (HOOD `n_coarse_levels`: 3). Every level has an encoder, even
    /// one the schedule never reads (HOOD's c2).
    pub coarse_levels: usize,
    /// Largest cloth–body distance of a body edge, m (HOOD: 3e-2).
    pub collision_radius: f64,
    /// Body vertices of type OBSTACLE_OMIT (HOOD: the SMPL hands); they get no body edges.
    pub omitted_body_vertices: Vec<usize>,
    /// Δt of the first (warm-start) step of a rollout, s (HOOD `initial_ts`: 1/3).
    pub initial_timestep: f64,
    /// Δt of every other step, s (HOOD `regular_ts`: 1/30); the rollout's frame rate is its inverse.
    pub regular_timestep: f64,
    /// Seed of the initial weights.
    pub seed: u64,
    /// HOOD's collision pre-solve before a rollout's first step (`push_eps`, HOOD: 2e-3 m; 0 =
    /// off): cloth vertices behind or within this distance of their nearest body face centroid's
    /// plane move out to it ([`super::presolve`]), in [`super::GnnDriver`] and in training.
    pub push_eps: f64,
    /// A pica extension, not in HOOD: a global node. Every processor block's node MLP also
    /// reads `g = f_global([mean_free h, mean_pinned h])`, an MLP of the mean latents of the free
    /// and of the pinned cloth nodes, so one block can move the whole garment against its pins
    /// (the mode HOOD's local messages learn slowest). `false` is HOOD's network exactly, which
    /// HOOD checkpoints need.
    pub global_node: bool,
    /// A pica extension, not in HOOD: the velocity feature of a pinned cloth node is its motion
    /// over the step, `target − pos` (where the pin is about to go). HOOD feeds the previous
    /// step's predicted velocity, which is `target − target = 0` for a pinned vertex after the
    /// first step, so its network sees the pins' motion only through stretched edges. `false`
    /// is HOOD's features exactly.
    pub pin_velocity: bool,
    /// A pica extension, not in HOOD: the decoder predicts the physical acceleration `A`
    /// (m/s², through the output normaliser, which then accumulates `(x_target − 2x + x_prev)/Δt²`)
    /// and the step's second difference is `A Δt²`. HOOD predicts the second difference itself,
    /// so one output scale serves steps of Δt = 1/3 s (the warm start) and 1/30 s whose
    /// accelerations differ by 100× for the same physics: the warm-start residuals set the
    /// normaliser (σ ≈ 16–36 mm on the shipped recipe) and a regular step's few millimetres are
    /// a tenth of it. `false` is HOOD's output exactly.
    pub physical_acceleration: bool,
    /// A pica extension, not in HOOD: the warm-start step (Δt = `initial_timestep`, the static
    /// settle of the first state) leaves the cloth at rest, velocity 0, in training and in
    /// [`super::GnnDriver`]. HOOD carries the warm step's displacement, centimetres over 1/3 s,
    /// as the next 1/30-s step's velocity, a state no other step resembles. `false` is HOOD's.
    pub settle_warm_start: bool,
}

impl Default for GnnConfig {
    fn default() -> Self {
        Self::hood_postcvpr()
    }
}

impl GnnConfig {
    /// HOOD postcvpr exactly, so a HOOD checkpoint maps one to one.
    pub fn hood_postcvpr() -> Self {
        Self {
            latent_size: 128,
            mlp_hidden_layers: 2,
            architecture: HOOD_POSTCVPR_ARCHITECTURE.into(),
            coarse_levels: 3,
            collision_radius: 3e-2,
            omitted_body_vertices: Vec::new(),
            initial_timestep: 1.0 / 3.0,
            regular_timestep: 1.0 / 30.0,
            seed: 0,
            push_eps: 2e-3,
            global_node: false,
            pin_velocity: false,
            physical_acceleration: false,
            settle_warm_start: false,
        }
    }

    /// HOOD's graph and schedule at another width (32 or 64 for CPU training and rollouts).
    pub fn cpu(latent_size: usize) -> Self {
        Self {
            latent_size,
            ..Self::hood_postcvpr()
        }
    }

    /// The `[model]` keys of pica's extensions to HOOD that are switched on (empty: HOOD's
    /// network, features and output exactly).
    pub fn extensions(&self) -> Vec<&'static str> {
        [
            ("global_node", self.global_node),
            ("pin_velocity", self.pin_velocity),
            ("physical_acceleration", self.physical_acceleration),
            ("settle_warm_start", self.settle_warm_start),
        ]
        .into_iter()
        .filter_map(|(k, on)| on.then_some(k))
        .collect()
    }

    /// The parsed schedule.
    pub fn schedule(&self) -> crate::Result<Schedule> {
        Schedule::parse(&self.architecture, self.coarse_levels)
    }

    /// Validates an in-memory config (errors name the key as in a `[model]` table).
    pub fn check(&self) -> crate::Result<()> {
        let mut c = Checker::new("<gnn config>");
        c.nested("model", self)?;
        Ok(())
    }
}

impl Validate for GnnConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.range("latent_size", self.latent_size, 1, 4096)?;
        check.range("mlp_hidden_layers", self.mlp_hidden_layers, 0, 16)?;
        check.range("coarse_levels", self.coarse_levels, 0, 16)?;
        check.positive("collision_radius", self.collision_radius)?;
        check.positive("initial_timestep", self.initial_timestep)?;
        check.positive("regular_timestep", self.regular_timestep)?;
        check.range("push_eps", self.push_eps, 0.0, 0.05)?;
        if let Err(e) = Schedule::parse(&self.architecture, self.coarse_levels) {
            return Err(check.error(
                "architecture",
                format!("a valid schedule ({e})"),
                format!("{:?}", self.architecture),
            ));
        }
        Ok(())
    }
}

/// A `configs/gnn.toml` file: `[runtime]` and `[model]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct GnnFileConfig {
    pub runtime: crate::config::RuntimeConfig,
    pub model: GnnConfig,
}

impl Validate for GnnFileConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.nested("runtime", &self.runtime)?;
        check.nested("model", &self.model)
    }
}
