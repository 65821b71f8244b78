//! [`GnnNetwork`]: HOOD postcvpr's encode–process–decode network as Burn modules
//! (`models/core/postcvpr.py`, `models/core/base.py`, `models/networks.py`; research note §3).
//!
//! * [`Mlp`]: `Linear → ReLU → … → Linear` with `mlp_hidden_layers` hidden layers of the latent
//!   width, then `LayerNorm` (PyTorch's, ε = 1e-5) except in the decoder.
//! * Encoders: one node MLP (24 → w, cloth and active body nodes), one per edge set (mesh 12 → w,
//!   coarse K 12 → w each, world 9 → w shared by both directions).
//! * [`ProcessorBlock`] (HOOD `GraphNetBlock`): for every edge key of the block in sorted order,
//!   `m = f_key([h_receiver, h_sender, e])`, `e ← e + m`, `agg_key = Σ_{edges into i} m`; then
//!   `h ← h + f_node([h, agg_key…])` with every edge reading the block's input latents.
//! * The schedule ([`Schedule`]) with its body-edge down/up sampling, then the decoder (w → 3) on
//!   the cloth nodes.
//! * Optionally (`[model] global_node`, not HOOD's) a global node per block: its node MLP reads
//!   `[h, agg…, g]` with `g = f_global([mean_{free cloth} h, mean_{pinned cloth} h])` broadcast to
//!   every node (a zero mean for an empty group).

use super::features::StepFeatures;
use super::graph::{NODE_TYPE_COUNT, NodeType};
use super::normalizer::NODE_NORMALIZED;
use super::schedule::{BlockSpec, EdgeKey, LevelChange, Schedule};
use crate::ops::{gather_rows, layer_norm, linear, scatter_add_rows};
use crate::{Error, Result};
use burn::module::{Module, Param};
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// Node feature width (21 normalised + 3 material).
pub const NODE_FEATURES: usize = 24;
/// Mesh and coarse edge feature width (9 normalised + 3 material).
pub const MESH_EDGE_FEATURES: usize = 12;
/// Body edge feature width.
pub const WORLD_EDGE_FEATURES: usize = 9;
/// Width of the vertex-level embedding.
pub const LEVEL_EMBEDDING: usize = 4;
/// PyTorch `LayerNorm`'s ε.
pub const LAYER_NORM_EPS: f64 = 1e-5;

fn uniform(rng: &mut StdRng, n: usize, a: f32) -> Vec<f32> {
    (0..n)
        .map(|_| (rng.random::<f32>() * 2.0 - 1.0) * a)
        .collect()
}

/// Standard normal samples (Box–Muller), as `nn.Embedding`'s init.
fn normal(rng: &mut StdRng, n: usize) -> Vec<f32> {
    (0..n)
        .map(|_| {
            let u1 = rng.random::<f64>().max(1e-300);
            let u2 = rng.random::<f64>();
            ((-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()) as f32
        })
        .collect()
}

fn param2(values: Vec<f32>, shape: [usize; 2], device: &Device) -> Param<Tensor<2>> {
    Param::from_tensor(Tensor::from_data(TensorData::new(values, shape), device))
}

fn param1(values: Vec<f32>, device: &Device) -> Param<Tensor<1>> {
    let n = values.len();
    Param::from_tensor(Tensor::from_data(TensorData::new(values, [n]), device))
}

/// `y = x W + b`, `W [in, out]` (PyTorch's `[out, in]` transposed).
#[derive(Module, Debug)]
pub struct Linear {
    pub weight: Param<Tensor<2>>,
    pub bias: Param<Tensor<1>>,
}

impl Linear {
    /// PyTorch's `nn.Linear` init: weight and bias `U(−1/√in, 1/√in)`.
    pub fn new(d_in: usize, d_out: usize, rng: &mut StdRng, device: &Device) -> Self {
        let a = 1.0 / (d_in.max(1) as f32).sqrt();
        Self {
            weight: param2(uniform(rng, d_in * d_out, a), [d_in, d_out], device),
            bias: param1(uniform(rng, d_out, a), device),
        }
    }

    pub fn dims(&self) -> [usize; 2] {
        self.weight.val().dims()
    }

    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        linear(x, self.weight.val(), self.bias.val(), false)
    }

    /// `max(x, 0) W + b`: the layer after a ReLU, in one op.
    pub fn forward_relu_input(&self, x: Tensor<2>) -> Tensor<2> {
        linear(x, self.weight.val(), self.bias.val(), true)
    }
}

/// PyTorch's `nn.LayerNorm(d)` over the last axis: `(x − E x)/√(Var x + ε) · γ + β`, biased variance.
#[derive(Module, Debug)]
pub struct LayerNorm {
    pub gamma: Param<Tensor<1>>,
    pub beta: Param<Tensor<1>>,
}

impl LayerNorm {
    pub fn new(d: usize, device: &Device) -> Self {
        Self {
            gamma: param1(vec![1.0; d], device),
            beta: param1(vec![0.0; d], device),
        }
    }

    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        layer_norm(x, self.gamma.val(), self.beta.val(), LAYER_NORM_EPS)
    }
}

/// HOOD's `_make_mlp`: `[in] + [w] × hidden + [out]` Linear layers with ReLU between them,
/// followed by a LayerNorm unless it is the decoder.
#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    pub norm: Option<LayerNorm>,
}

impl Mlp {
    pub fn new(
        d_in: usize,
        width: usize,
        hidden: usize,
        d_out: usize,
        layer_norm: bool,
        rng: &mut StdRng,
        device: &Device,
    ) -> Self {
        let mut widths = vec![d_in];
        widths.extend(std::iter::repeat_n(width, hidden));
        widths.push(d_out);
        let layers = widths
            .windows(2)
            .map(|w| Linear::new(w[0], w[1], rng, device))
            .collect();
        Self {
            layers,
            norm: layer_norm.then(|| LayerNorm::new(d_out, device)),
        }
    }

    pub fn input_width(&self) -> usize {
        self.layers[0].dims()[0]
    }

    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.forward_from_first(self.layers[0].forward(x))
    }

    /// The MLP after its first layer: `x1` is the first layer's output `x W₀ + b₀`.
    pub fn forward_from_first(&self, x1: Tensor<2>) -> Tensor<2> {
        let mut h = x1;
        for layer in &self.layers[1..] {
            h = layer.forward_relu_input(h);
        }
        match &self.norm {
            Some(n) => n.forward(h),
            None => h,
        }
    }
}

/// One `GraphNetBlock`: an edge MLP per edge key (in [`BlockSpec::sorted_keys`] order) and the
/// node MLP; with a global node, the global MLP (`2w → w`) whose output the node MLP also reads.
#[derive(Module, Debug)]
pub struct ProcessorBlock {
    pub edge_mlps: Vec<Mlp>,
    pub node_mlp: Mlp,
    pub global_mlp: Option<Mlp>,
}

/// The learned part of HOOD's `Model`: embeddings, encoders, processor blocks and decoder.
#[derive(Module, Debug)]
pub struct GnnNetwork {
    /// `[9, 9]`: row `t` is the embedding of node type `t` (`one_hot(t) @ W`).
    pub node_type_embedding: Param<Tensor<2>>,
    /// `[coarse_levels + 1, 4]`.
    pub vertex_level_embedding: Param<Tensor<2>>,
    pub node_encoder: Mlp,
    pub mesh_encoder: Mlp,
    pub coarse_encoders: Vec<Mlp>,
    pub world_encoder: Mlp,
    pub blocks: Vec<ProcessorBlock>,
    pub decoder: Mlp,
}

/// One edge set on the device.
#[derive(Debug, Clone)]
struct EdgeTensors {
    senders: Tensor<1, Int>,
    receivers: Tensor<1, Int>,
}

fn index_tensor(v: &[u32], device: &Device) -> Tensor<1, Int> {
    let data: Vec<i64> = v.iter().map(|&i| i as i64).collect();
    let n = data.len();
    Tensor::from_data(TensorData::new(data, [n]), device)
}

fn float_tensor(v: &[f32], cols: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len() / cols, cols]), device)
}

/// An edge set's state during processing: its (possibly filtered) edges and their latents.
#[derive(Debug, Clone)]
struct EdgeState {
    /// Indices into the full edge list of the set (body edges are filtered by downsampling).
    ids: Vec<u32>,
    edges: Option<EdgeTensors>,
    latents: Option<Tensor<2>>,
}

impl EdgeState {
    fn new(
        senders: &[u32],
        receivers: &[u32],
        ids: Vec<u32>,
        latents: Option<Tensor<2>>,
        device: &Device,
    ) -> Self {
        let edges = (!ids.is_empty()).then(|| {
            let s: Vec<u32> = ids.iter().map(|&k| senders[k as usize]).collect();
            let r: Vec<u32> = ids.iter().map(|&k| receivers[k as usize]).collect();
            EdgeTensors {
                senders: index_tensor(&s, device),
                receivers: index_tensor(&r, device),
            }
        });
        Self {
            ids,
            edges,
            latents,
        }
    }
}

/// What a downsampling stashed: the body edges before it and their latents.
struct Stash {
    ids: Vec<u32>,
    latents: Option<Tensor<2>>,
    /// Positions (within `ids`) of the edges that were kept.
    kept: Vec<u32>,
}

impl GnnNetwork {
    /// [`GnnNetwork::new`] with the widths, depth, coarse levels and seed of `config`.
    pub fn from_config(config: &super::GnnConfig, schedule: &Schedule, device: &Device) -> Self {
        Self::new(
            config.latent_size,
            config.mlp_hidden_layers,
            config.coarse_levels,
            schedule,
            config.seed,
            config.global_node,
            device,
        )
    }

    /// A randomly initialised network (PyTorch's default inits, seeded) for `schedule` at
    /// `width` with `hidden` hidden layers per MLP, `coarse_levels` coarse encoders and, when
    /// `global_node`, a global MLP per block (drawn after all of HOOD's parameters, so the rest
    /// of the network is the same as without it).
    pub fn new(
        width: usize,
        hidden: usize,
        coarse_levels: usize,
        schedule: &Schedule,
        seed: u64,
        global_node: bool,
        device: &Device,
    ) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let mlp = |d_in: usize, d_out: usize, ln: bool, rng: &mut StdRng| {
            Mlp::new(d_in, width, hidden, d_out, ln, rng, device)
        };
        let node_type_embedding = param2(
            normal(&mut rng, NODE_TYPE_COUNT * NODE_TYPE_COUNT),
            [NODE_TYPE_COUNT, NODE_TYPE_COUNT],
            device,
        );
        let vertex_level_embedding = param2(
            normal(&mut rng, (coarse_levels + 1) * LEVEL_EMBEDDING),
            [coarse_levels + 1, LEVEL_EMBEDDING],
            device,
        );
        let node_encoder = mlp(NODE_FEATURES, width, true, &mut rng);
        let mesh_encoder = mlp(MESH_EDGE_FEATURES, width, true, &mut rng);
        let world_encoder = mlp(WORLD_EDGE_FEATURES, width, true, &mut rng);
        let coarse_encoders = (0..coarse_levels)
            .map(|_| mlp(MESH_EDGE_FEATURES, width, true, &mut rng))
            .collect();
        let extra = usize::from(global_node);
        let mut blocks: Vec<ProcessorBlock> = schedule
            .blocks
            .iter()
            .map(|b| ProcessorBlock {
                edge_mlps: b
                    .sorted_keys()
                    .iter()
                    .map(|_| mlp(3 * width, width, true, &mut rng))
                    .collect(),
                node_mlp: mlp((b.node_inputs() + extra) * width, width, true, &mut rng),
                global_mlp: None,
            })
            .collect();
        let decoder = mlp(width, 3, false, &mut rng);
        if global_node {
            for b in &mut blocks {
                b.global_mlp = Some(mlp(2 * width, width, true, &mut rng));
            }
        }
        Self {
            node_type_embedding,
            vertex_level_embedding,
            node_encoder,
            mesh_encoder,
            coarse_encoders,
            world_encoder,
            blocks,
            decoder,
        }
    }

    /// Latent width.
    pub fn width(&self) -> usize {
        self.decoder.input_width()
    }

    /// The node features `[N, 24]`: the 21 raw columns (with the learned embeddings) normalised
    /// by `(x − mean)/std`, then the 3 material columns.
    pub fn node_features(
        &self,
        f: &StepFeatures,
        mean: &[f32],
        std: &[f32],
        device: &Device,
    ) -> Tensor<2> {
        let types = index_tensor(&f.node_type, device);
        let levels = index_tensor(&f.node_level, device);
        let raw = Tensor::cat(
            vec![
                float_tensor(&f.node_velocity, 3, device),
                gather_rows(self.node_type_embedding.val(), types),
                gather_rows(self.vertex_level_embedding.val(), levels),
                float_tensor(&f.node_normals, 3, device),
                float_tensor(&f.node_time_mass, 2, device),
            ],
            1,
        );
        let mean = float_tensor(mean, NODE_NORMALIZED, device);
        let std = float_tensor(std, NODE_NORMALIZED, device);
        Tensor::cat(
            vec![
                (raw - mean) / std,
                float_tensor(&f.node_material, 3, device),
            ],
            1,
        )
    }

    /// The normalised accelerations `[Nc, 3]` of the cloth nodes (before the output
    /// normaliser's inverse), from `nodes` (`[N, 24]`, see [`Self::node_features`]) and the edge
    /// features of `f`.
    pub fn forward(
        &self,
        schedule: &Schedule,
        f: &StepFeatures,
        nodes: Tensor<2>,
        device: &Device,
    ) -> Result<Tensor<2>> {
        if schedule.blocks.len() != self.blocks.len() {
            return Err(Error::invalid(
                "GNN schedule",
                format!(
                    "{} blocks for a network of {}",
                    schedule.blocks.len(),
                    self.blocks.len()
                ),
            ));
        }
        if f.coarse.len() != self.coarse_encoders.len() {
            return Err(Error::invalid(
                "GNN graph",
                format!(
                    "{} coarse levels for a network with {} coarse encoders",
                    f.coarse.len(),
                    self.coarse_encoders.len()
                ),
            ));
        }
        let n = f.node_count();
        let width = self.width();
        let mut h = self.node_encoder.forward(nodes);

        let encode = |ef: &super::features::EdgeFeatures, mlp: &Mlp| -> EdgeState {
            let ids: Vec<u32> = (0..ef.edges.len() as u32).collect();
            let latents = (!ids.is_empty())
                .then(|| mlp.forward(float_tensor(&ef.features, ef.width, device)));
            EdgeState::new(&ef.edges.senders, &ef.edges.receivers, ids, latents, device)
        };
        let mut mesh = encode(&f.mesh, &self.mesh_encoder);
        let mut coarse: Vec<Option<EdgeState>> = f
            .coarse
            .iter()
            .zip(&self.coarse_encoders)
            .enumerate()
            .map(|(k, (ef, mlp))| schedule.uses_coarse(k).then(|| encode(ef, mlp)))
            .collect();
        let mut world = encode(&f.world, &self.world_encoder);

        let pooling = self
            .blocks
            .iter()
            .any(|b| b.global_mlp.is_some())
            .then(|| global_pooling(f, device));
        let mut stashes: Vec<Stash> = Vec::new();
        for (spec, block) in schedule.blocks.iter().zip(&self.blocks) {
            match spec.change {
                LevelChange::Down => {
                    let mask = cloth_mask(spec, f);
                    let kept: Vec<u32> = world
                        .ids
                        .iter()
                        .enumerate()
                        .filter(|(_, id)| mask[f.world_cloth_end[**id as usize] as usize])
                        .map(|(p, _)| p as u32)
                        .collect();
                    let new_ids: Vec<u32> = kept.iter().map(|&p| world.ids[p as usize]).collect();
                    let new_latents = match (&world.latents, kept.is_empty()) {
                        (Some(l), false) => {
                            Some(gather_rows(l.clone(), index_tensor(&kept, device)))
                        }
                        _ => None,
                    };
                    let next = EdgeState::new(
                        &f.world.edges.senders,
                        &f.world.edges.receivers,
                        new_ids,
                        new_latents,
                        device,
                    );
                    let old = std::mem::replace(&mut world, next);
                    stashes.push(Stash {
                        ids: old.ids,
                        latents: old.latents,
                        kept,
                    });
                }
                LevelChange::Up => {
                    let stash = stashes.pop().ok_or_else(|| {
                        Error::invalid("GNN schedule", "an upsampling block without a stash")
                    })?;
                    let latents = restore(&stash, world.latents.take(), device);
                    world = EdgeState::new(
                        &f.world.edges.senders,
                        &f.world.edges.receivers,
                        stash.ids,
                        latents,
                        device,
                    );
                }
                LevelChange::None => {}
            }
            let keys = spec.sorted_keys();
            let mut inputs = vec![h.clone()];
            for (key, mlp) in keys.iter().zip(&block.edge_mlps) {
                let state = match key {
                    EdgeKey::Mesh => &mut mesh,
                    EdgeKey::World => &mut world,
                    EdgeKey::Coarse(k) => coarse[*k].as_mut().ok_or_else(|| {
                        Error::invalid("GNN schedule", format!("coarse level {k} is not encoded"))
                    })?,
                };
                let agg = match (&state.edges, state.latents.take()) {
                    (Some(e), Some(lat)) => {
                        let m = edge_message(mlp, &h, e, lat.clone())?;
                        let agg = scatter_add_rows(m.clone(), e.receivers.clone(), n);
                        state.latents = Some(lat + m);
                        agg
                    }
                    _ => Tensor::zeros([n, width], device),
                };
                inputs.push(agg);
            }
            if let (Some(g), Some(p)) = (&block.global_mlp, &pooling) {
                let means = p.clone().matmul(h.clone()).reshape([1, 2 * width]);
                inputs.push(g.forward(means).repeat_dim(0, n));
            }
            h = h + block.node_mlp.forward(Tensor::cat(inputs, 1));
        }
        let cloth = h.slice([0..f.cloth_count, 0..width]);
        Ok(self.decoder.forward(cloth))
    }
}

/// An edge MLP's message `f([h_receiver, h_sender, e])` with its first layer split by input
/// block, `[h_r, h_s, e] W + b = (h W_r)[r] + (h W_s)[s] + e W_e + b`: the node-side products
/// are computed once per node and gathered (`rows::gather_rows`) instead of gathering `3w`-wide
/// edge inputs, which saves the concatenation and two thirds of the first layer's edge-side
/// multiply. The same function as the concatenated form up to rounding.
fn edge_message(mlp: &Mlp, h: &Tensor<2>, e: &EdgeTensors, lat: Tensor<2>) -> Result<Tensor<2>> {
    let width = h.dims()[1];
    let first = &mlp.layers[0];
    let [d_in, _] = first.dims();
    if d_in != 2 * width + lat.dims()[1] {
        return Err(Error::invalid(
            "GNN edge MLP",
            format!(
                "a first layer of {} inputs ([h_receiver, h_sender, e]), got {d_in}",
                2 * width + lat.dims()[1]
            ),
        ));
    }
    let weight = first.weight.val();
    let w_receiver = weight.clone().narrow(0, 0, width);
    let w_sender = weight.clone().narrow(0, width, width);
    let w_edge = weight.narrow(0, 2 * width, d_in - 2 * width);
    let zero = Tensor::zeros([first.dims()[1]], &h.device());
    let x = gather_rows(
        linear(h.clone(), w_receiver, first.bias.val(), false),
        e.receivers.clone(),
    ) + gather_rows(
        linear(h.clone(), w_sender, zero.clone(), false),
        e.senders.clone(),
    ) + linear(lat, w_edge, zero, false);
    Ok(mlp.forward_from_first(x))
}

/// The global node's pooling matrix `[2, N]`: row 0 averages the free cloth nodes, row 1 the
/// pinned ones (a zero row for an empty group); body nodes get weight 0.
fn global_pooling(f: &StepFeatures, device: &Device) -> Tensor<2> {
    let n = f.node_count();
    let pinned = NodeType::Handle.index() as u32;
    let is_pinned = |i: usize| f.node_type[i] == pinned;
    let n_pinned = (0..f.cloth_count).filter(|&i| is_pinned(i)).count();
    let n_free = f.cloth_count - n_pinned;
    let mut w = vec![0.0f32; 2 * n];
    for i in 0..f.cloth_count {
        if is_pinned(i) {
            w[n + i] = 1.0 / n_pinned as f32;
        } else {
            w[i] = 1.0 / n_free as f32;
        }
    }
    float_tensor(&w, n, device)
}

/// Cloth nodes touched by the block's edge sets (HOOD `DownSample.get_remaining_node_mask`).
fn cloth_mask(spec: &BlockSpec, f: &StepFeatures) -> Vec<bool> {
    let mut mask = vec![false; f.cloth_count];
    for key in &spec.cloth_sets {
        let set = match key {
            EdgeKey::Mesh => &f.mesh.edges,
            EdgeKey::Coarse(k) => &f.coarse[*k].edges,
            EdgeKey::World => continue,
        };
        for (&s, &r) in set.senders.iter().zip(&set.receivers) {
            mask[s as usize] = true;
            mask[r as usize] = true;
        }
    }
    mask
}

/// HOOD `UpSample.restore_edgeset`: the stashed latents with the kept edges' rows replaced by
/// their current latents.
fn restore(stash: &Stash, current: Option<Tensor<2>>, device: &Device) -> Option<Tensor<2>> {
    let old = stash.latents.clone()?;
    let Some(current) = current else {
        return Some(old);
    };
    let n = stash.ids.len();
    let mut is_kept = vec![false; n];
    for &p in &stash.kept {
        is_kept[p as usize] = true;
    }
    let dropped: Vec<u32> = (0..n as u32).filter(|&p| !is_kept[p as usize]).collect();
    if dropped.is_empty() {
        return Some(current);
    }
    // Rows of cat([current, old[dropped]]) in the original order.
    let mut order = vec![0u32; n];
    for (i, &p) in stash.kept.iter().enumerate() {
        order[p as usize] = i as u32;
    }
    for (j, &p) in dropped.iter().enumerate() {
        order[p as usize] = (stash.kept.len() + j) as u32;
    }
    let joined = Tensor::cat(
        vec![current, gather_rows(old, index_tensor(&dropped, device))],
        0,
    );
    Some(gather_rows(joined, index_tensor(&order, device)))
}
