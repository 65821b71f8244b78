//! HOOD checkpoints: [`from_hood_state_dict`] maps HOOD postcvpr's `state_dict` (the
//! `training_module` entry of a `.pth`, keys under `model.`; research note §6, checked against
//! `models/postcvpr.py` and `models/core/{base,postcvpr}.py`) onto a [`ClothGnn`];
//! [`to_hood_state_dict`] is its inverse.
//!
//! Layout (`L`, `S`: level and step of a block in the schedule; `K`: its edge keys; MLP Linear
//! layers at `layers.0, 2, 4, …` with ReLUs between; the LayerNorm of `nn.Sequential(MLP, LN)` at
//! `.1`):
//! ```text
//! model.nodetype_embedding.weight                [9, 9]
//! model.vertexlevel_embedding.weight             [levels+1, 4]
//! model._{output,node,mesh_edge,world_edge}_normalizer._acc_count | ._num_accumulations  [1]
//! model._{…}_normalizer._acc_sum | ._acc_sum_squared                                     [1, C]
//! model._learned_model.node_encoder.0.layers.{2i}.{weight,bias}  + .1.{weight,bias}
//! model._learned_model.edgeset_encoders.{mesh,world,coarseK}.0.layers.… + .1.…
//! model._learned_model.levels.L.S.edge_processor_dict.K.0.layers.… + .1.…
//! model._learned_model.levels.L.S.node_processor_dict.node.0.layers.… + .1.…
//! model._learned_model.decoder.layers.{2i}.{weight,bias}
//! ```
//! Linear weights are `[out, in]` in PyTorch and `[in, out]` here (transposed on the way);
//! LayerNorm `weight`/`bias` are `gamma`/`beta`.

use super::config::GnnConfig;
use super::model::{
    GnnNetwork, LEVEL_EMBEDDING, LayerNorm, Linear, MESH_EDGE_FEATURES, Mlp, NODE_FEATURES,
    ProcessorBlock, WORLD_EDGE_FEATURES,
};
use super::normalizer::{Normalizer, Normalizers};
use super::{ClothGnn, graph::NODE_TYPE_COUNT};
use crate::io::pth::{PthTensor, StateDict};
use crate::{Error, Result};
use burn::module::Param;
use burn::tensor::{Device, Tensor, TensorData};
use std::collections::BTreeSet;
use std::path::Path;

/// The key prefix of HOOD's runner state dict.
pub const HOOD_PREFIX: &str = "model.";

/// Reads tensors from a state dict, remembering which keys were used.
struct Reader<'a> {
    sd: &'a StateDict,
    prefix: &'a str,
    source: &'a Path,
    used: BTreeSet<String>,
}

impl<'a> Reader<'a> {
    fn get(&mut self, key: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let full = format!("{}{key}", self.prefix);
        let t = self.sd.get(&full).ok_or_else(|| {
            Error::format(
                self.source,
                &full,
                format!("a tensor of shape {shape:?} (the key is missing)"),
            )
        })?;
        if t.shape != shape {
            return Err(Error::format(
                self.source,
                &full,
                format!("a tensor of shape {shape:?}, found {:?}", t.shape),
            ));
        }
        if t.data.len() != t.numel() {
            return Err(Error::format(
                self.source,
                &full,
                format!(
                    "{} values for shape {:?}, found {}",
                    t.numel(),
                    t.shape,
                    t.data.len()
                ),
            ));
        }
        self.used.insert(full);
        Ok(t.data.clone())
    }

    fn linear(&mut self, key: &str, d_in: usize, d_out: usize, device: &Device) -> Result<Linear> {
        let w = self.get(&format!("{key}.weight"), &[d_out, d_in])?;
        let b = self.get(&format!("{key}.bias"), &[d_out])?;
        // [out, in] → [in, out].
        let mut wt = vec![0.0f32; d_in * d_out];
        for o in 0..d_out {
            for i in 0..d_in {
                wt[i * d_out + o] = w[o * d_in + i];
            }
        }
        Ok(Linear {
            weight: Param::from_tensor(Tensor::from_data(
                TensorData::new(wt, [d_in, d_out]),
                device,
            )),
            bias: Param::from_tensor(Tensor::from_data(TensorData::new(b, [d_out]), device)),
        })
    }

    /// An MLP whose Linear layers are at `{layers}.{2i}` and LayerNorm (if any) at `norm`.
    fn mlp(
        &mut self,
        layers: &str,
        norm: Option<&str>,
        widths: &[usize],
        device: &Device,
    ) -> Result<Mlp> {
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(i, w)| self.linear(&format!("{layers}.{}", 2 * i), w[0], w[1], device))
            .collect::<Result<Vec<_>>>()?;
        let d = *widths.last().expect("an MLP has widths");
        let norm = match norm {
            Some(key) => Some(LayerNorm {
                gamma: Param::from_tensor(Tensor::from_data(
                    TensorData::new(self.get(&format!("{key}.weight"), &[d])?, [d]),
                    device,
                )),
                beta: Param::from_tensor(Tensor::from_data(
                    TensorData::new(self.get(&format!("{key}.bias"), &[d])?, [d]),
                    device,
                )),
            }),
            None => None,
        };
        Ok(Mlp { layers, norm })
    }

    /// `nn.Sequential(MLP, LayerNorm)` at `key`.
    fn mlp_ln(&mut self, key: &str, widths: &[usize], device: &Device) -> Result<Mlp> {
        self.mlp(
            &format!("{key}.0.layers"),
            Some(&format!("{key}.1")),
            widths,
            device,
        )
    }

    fn normalizer(&mut self, name: &str, size: usize) -> Result<Normalizer> {
        let key = format!("_{name}_normalizer");
        Ok(Normalizer {
            acc_count: self.get(&format!("{key}._acc_count"), &[1])?[0],
            num_accumulations: self.get(&format!("{key}._num_accumulations"), &[1])?[0],
            acc_sum: self.get(&format!("{key}._acc_sum"), &[1, size])?,
            acc_sum_squared: self.get(&format!("{key}._acc_sum_squared"), &[1, size])?,
        })
    }
}

/// MLP widths `[in, w × hidden, out]`.
fn widths(d_in: usize, config: &GnnConfig, d_out: usize) -> Vec<usize> {
    let mut w = vec![d_in];
    w.extend(std::iter::repeat_n(
        config.latent_size,
        config.mlp_hidden_layers,
    ));
    w.push(d_out);
    w
}

/// The key prefix `{L}.{S}` of block `i` under `_learned_model.levels`.
fn block_key(level: usize, step: usize) -> String {
    format!("_learned_model.levels.{level}.{step}")
}

/// A [`ClothGnn`] for `config` with every tensor from HOOD's `sd` (read from `source`, named in
/// errors). Keys may carry HOOD's `model.` prefix or none. A missing or mis-shaped key is an error
/// naming the key and the expected shape; so is a key under the prefix the config does not use.
pub fn from_hood_state_dict(
    sd: &StateDict,
    config: GnnConfig,
    source: &Path,
    device: &Device,
) -> Result<ClothGnn> {
    config.check()?;
    let schedule = config.schedule()?;
    let prefix = if sd.keys().any(|k| k.starts_with(HOOD_PREFIX)) {
        HOOD_PREFIX
    } else {
        ""
    };
    let mut r = Reader {
        sd,
        prefix,
        source,
        used: BTreeSet::new(),
    };
    let w = config.latent_size;
    let levels = config.coarse_levels;
    let emb = |r: &mut Reader, key: &str, rows: usize, cols: usize| -> Result<Param<Tensor<2>>> {
        Ok(Param::from_tensor(Tensor::from_data(
            TensorData::new(r.get(key, &[rows, cols])?, [rows, cols]),
            device,
        )))
    };
    let node_type_embedding = emb(
        &mut r,
        "nodetype_embedding.weight",
        NODE_TYPE_COUNT,
        NODE_TYPE_COUNT,
    )?;
    let vertex_level_embedding = emb(
        &mut r,
        "vertexlevel_embedding.weight",
        levels + 1,
        LEVEL_EMBEDDING,
    )?;
    let normalizers = Normalizers {
        output: r.normalizer("output", 3)?,
        node: r.normalizer("node", NODE_FEATURES - 3)?,
        mesh_edge: r.normalizer("mesh_edge", MESH_EDGE_FEATURES - 3)?,
        world_edge: r.normalizer("world_edge", WORLD_EDGE_FEATURES)?,
    };
    let node_encoder = r.mlp_ln(
        "_learned_model.node_encoder",
        &widths(NODE_FEATURES, &config, w),
        device,
    )?;
    let enc = "_learned_model.edgeset_encoders";
    let mesh_encoder = r.mlp_ln(
        &format!("{enc}.mesh"),
        &widths(MESH_EDGE_FEATURES, &config, w),
        device,
    )?;
    let world_encoder = r.mlp_ln(
        &format!("{enc}.world"),
        &widths(WORLD_EDGE_FEATURES, &config, w),
        device,
    )?;
    let coarse_encoders = (0..levels)
        .map(|k| {
            r.mlp_ln(
                &format!("{enc}.coarse{k}"),
                &widths(MESH_EDGE_FEATURES, &config, w),
                device,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let mut blocks = Vec::with_capacity(schedule.blocks.len());
    for spec in &schedule.blocks {
        let key = block_key(spec.level, spec.step);
        let edge_mlps = spec
            .sorted_keys()
            .iter()
            .map(|k| {
                r.mlp_ln(
                    &format!("{key}.edge_processor_dict.{}", k.hood_name()),
                    &widths(3 * w, &config, w),
                    device,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        let node_mlp = r.mlp_ln(
            &format!("{key}.node_processor_dict.node"),
            &widths(spec.node_inputs() * w, &config, w),
            device,
        )?;
        blocks.push(ProcessorBlock {
            edge_mlps,
            node_mlp,
            global_mlp: None,
        });
    }
    let decoder = r.mlp(
        "_learned_model.decoder.layers",
        None,
        &widths(w, &config, 3),
        device,
    )?;
    if let Some(extra) = sd
        .keys()
        .find(|k| k.starts_with(prefix) && !r.used.contains(*k))
    {
        return Err(Error::format(
            source,
            extra,
            format!(
                "no such parameter in a model of width {w} with {levels} coarse levels and the schedule {:?} (a checkpoint of another architecture?)",
                config.architecture
            ),
        ));
    }
    let network = GnnNetwork {
        node_type_embedding,
        vertex_level_embedding,
        node_encoder,
        mesh_encoder,
        coarse_encoders,
        world_encoder,
        blocks,
        decoder,
    };
    ClothGnn::from_parts(config, network, normalizers, device)
}

/// Infers width, MLP depth and coarse levels from a HOOD state dict (schedule: HOOD postcvpr's,
/// radius and time steps: HOOD's defaults).
pub fn infer_hood_config(sd: &StateDict, source: &Path) -> Result<GnnConfig> {
    let prefix = if sd.keys().any(|k| k.starts_with(HOOD_PREFIX)) {
        HOOD_PREFIX
    } else {
        ""
    };
    let key = format!("{prefix}_learned_model.node_encoder.0.layers.0.weight");
    let first = sd.get(&key).ok_or_else(|| {
        Error::format(
            source,
            &key,
            "a HOOD postcvpr state dict (this key is missing; is it a `training_module` of HOOD's postcvpr model?)",
        )
    })?;
    let latent_size = first.shape[0];
    let linears = (0..)
        .take_while(|i| {
            sd.contains_key(&format!(
                "{prefix}_learned_model.node_encoder.0.layers.{}.weight",
                2 * i
            ))
        })
        .count();
    let coarse_levels = (0..)
        .take_while(|k| {
            sd.contains_key(&format!(
                "{prefix}_learned_model.edgeset_encoders.coarse{k}.0.layers.0.weight"
            ))
        })
        .count();
    Ok(GnnConfig {
        latent_size,
        mlp_hidden_layers: linears.saturating_sub(1),
        coarse_levels,
        ..GnnConfig::hood_postcvpr()
    })
}

fn values<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>> {
    t.into_data()
        .try_to_vec::<f32>()
        .map_err(|e| Error::invalid("GNN parameter", format!("{e:?}")))
}

struct Writer {
    sd: StateDict,
}

impl Writer {
    fn put(&mut self, key: &str, shape: Vec<usize>, data: Vec<f32>) {
        self.sd
            .insert(format!("{HOOD_PREFIX}{key}"), PthTensor { shape, data });
    }

    fn mlp(&mut self, layers: &str, norm: Option<&str>, mlp: &Mlp) -> Result<()> {
        for (i, l) in mlp.layers.iter().enumerate() {
            let [d_in, d_out] = l.dims();
            let w = values(l.weight.val())?;
            let mut wt = vec![0.0f32; d_in * d_out];
            for o in 0..d_out {
                for k in 0..d_in {
                    wt[o * d_in + k] = w[k * d_out + o];
                }
            }
            self.put(&format!("{layers}.{}.weight", 2 * i), vec![d_out, d_in], wt);
            self.put(
                &format!("{layers}.{}.bias", 2 * i),
                vec![d_out],
                values(l.bias.val())?,
            );
        }
        if let (Some(key), Some(n)) = (norm, &mlp.norm) {
            let g = values(n.gamma.val())?;
            self.put(&format!("{key}.weight"), vec![g.len()], g);
            let b = values(n.beta.val())?;
            self.put(&format!("{key}.bias"), vec![b.len()], b);
        }
        Ok(())
    }

    fn mlp_ln(&mut self, key: &str, mlp: &Mlp) -> Result<()> {
        self.mlp(&format!("{key}.0.layers"), Some(&format!("{key}.1")), mlp)
    }
}

/// The model in HOOD's state-dict layout (keys with the `model.` prefix), e.g. to write a
/// checkpoint HOOD's code can load, or to test [`from_hood_state_dict`]. A model with
/// any of pica's extensions ([`GnnConfig::extensions`]) is refused.
pub fn to_hood_state_dict(gnn: &ClothGnn) -> Result<StateDict> {
    let extensions = gnn.config().extensions();
    if !extensions.is_empty() {
        return Err(Error::invalid(
            "GNN model",
            format!(
                "a model with pica's extensions ({}) has no HOOD state dict: HOOD's network has \
                 none of them",
                extensions.join(", ")
            ),
        ));
    }
    let net = &gnn.network;
    let mut w = Writer {
        sd: StateDict::new(),
    };
    let t = net.node_type_embedding.val();
    let dims = t.dims().to_vec();
    w.put("nodetype_embedding.weight", dims, values(t)?);
    let t = net.vertex_level_embedding.val();
    let dims = t.dims().to_vec();
    w.put("vertexlevel_embedding.weight", dims, values(t)?);
    for (name, n) in gnn.normalizers.named() {
        let key = format!("_{name}_normalizer");
        w.put(&format!("{key}._acc_count"), vec![1], vec![n.acc_count]);
        w.put(
            &format!("{key}._num_accumulations"),
            vec![1],
            vec![n.num_accumulations],
        );
        w.put(
            &format!("{key}._acc_sum"),
            vec![1, n.size()],
            n.acc_sum.clone(),
        );
        w.put(
            &format!("{key}._acc_sum_squared"),
            vec![1, n.size()],
            n.acc_sum_squared.clone(),
        );
    }
    w.mlp_ln("_learned_model.node_encoder", &net.node_encoder)?;
    let enc = "_learned_model.edgeset_encoders";
    w.mlp_ln(&format!("{enc}.mesh"), &net.mesh_encoder)?;
    w.mlp_ln(&format!("{enc}.world"), &net.world_encoder)?;
    for (k, m) in net.coarse_encoders.iter().enumerate() {
        w.mlp_ln(&format!("{enc}.coarse{k}"), m)?;
    }
    for (spec, block) in gnn.schedule().blocks.iter().zip(&net.blocks) {
        let key = block_key(spec.level, spec.step);
        for (k, m) in spec.sorted_keys().iter().zip(&block.edge_mlps) {
            w.mlp_ln(&format!("{key}.edge_processor_dict.{}", k.hood_name()), m)?;
        }
        w.mlp_ln(&format!("{key}.node_processor_dict.node"), &block.node_mlp)?;
    }
    w.mlp("_learned_model.decoder.layers", None, &net.decoder)?;
    Ok(w.sd)
}
