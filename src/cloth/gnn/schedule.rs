//! HOOD's hierarchical message-passing schedule, parsed from its architecture string
//! (`models/core/postcvpr.py::EncodeProcessDecode.build_model`; research note §3).
//!
//! Blocks are separated by `|`; each block lists the cloth edge sets it processes (`f` = the fine
//! mesh edges, `cK` = coarse level K), and every block also processes the body ("world") edges.
//! A block written `d:…` first *downsamples*: body edges whose cloth endpoint is not touched by
//! the block's own edge sets are stashed; `u:…` *upsamples*: the most recently stashed body edges
//! come back (the kept ones with their updated latents). HOOD's postcvpr string is
//! [`HOOD_POSTCVPR_ARCHITECTURE`].

use crate::{Error, Result};

/// The architecture string of HOOD's postcvpr model (`configs/postcvpr.yaml`).
pub const HOOD_POSTCVPR_ARCHITECTURE: &str =
    "f,c0|f,c0|f,c0|d:c0,c1|c0,c1|c0,c1|d:c1|c1|c1|u:c0,c1|c0,c1|c0,c1|u:f,c0|f,c0|f,c0";

/// An edge set a processor block updates, with HOOD's edge key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EdgeKey {
    /// `coarse_edgeK`: the long-range edges of coarse level K.
    Coarse(usize),
    /// `mesh_edge`: the garment's triangle edges.
    Mesh,
    /// `world_edge`: cloth ↔ body edges (both directions share the key and the edge MLP).
    World,
}

impl EdgeKey {
    /// HOOD's name of the edge key (`edge_processor_dict` keys).
    pub fn hood_name(&self) -> String {
        match self {
            EdgeKey::Coarse(k) => format!("coarse_edge{k}"),
            EdgeKey::Mesh => "mesh_edge".into(),
            EdgeKey::World => "world_edge".into(),
        }
    }
}

/// Whether a block changes the level of the hierarchy before it runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LevelChange {
    None,
    /// `d:`: keep only body edges whose cloth node is touched by this block's edge sets.
    Down,
    /// `u:`: restore the body edges stashed by the matching `d:`.
    Up,
}

/// One processor block of the schedule.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BlockSpec {
    pub change: LevelChange,
    /// The cloth edge sets as written (`Mesh` for `f`, `Coarse(K)` for `cK`).
    pub cloth_sets: Vec<EdgeKey>,
    /// HOOD's `levels.{level}.{step}` position of the block.
    pub level: usize,
    pub step: usize,
}

impl BlockSpec {
    /// The edge keys the block updates, in HOOD's sorted key order (`sorted(edge_keys)`), which
    /// is also the order of the aggregated messages in the node MLP input.
    pub fn sorted_keys(&self) -> Vec<EdgeKey> {
        let mut keys: Vec<EdgeKey> = self.cloth_sets.clone();
        keys.push(EdgeKey::World);
        keys.sort_by_key(|k| k.hood_name());
        keys
    }

    /// Node-MLP input width in latents: the node latent plus one aggregate per key.
    pub fn node_inputs(&self) -> usize {
        1 + self.sorted_keys().len()
    }
}

/// A parsed architecture string.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schedule {
    pub blocks: Vec<BlockSpec>,
}

impl Schedule {
    /// Parses `text` for a graph with `coarse_levels` coarse levels. Errors name the block and
    /// what is wrong (unknown edge set, level out of range, duplicate set, empty block, a level
    /// change on the first block, an `u:` without a pending `d:`).
    pub fn parse(text: &str, coarse_levels: usize) -> Result<Self> {
        let err = |i: usize, part: &str, why: String| {
            Error::invalid(
                "GNN architecture string",
                format!("block {i} {part:?} of {text:?}: {why}"),
            )
        };
        if text.trim().is_empty() {
            return Err(Error::invalid(
                "GNN architecture string",
                "it is empty; expected blocks like \"f,c0|d:c0,c1|u:f,c0\"",
            ));
        }
        let mut blocks = Vec::new();
        let (mut level, mut step, mut open_downs) = (0usize, 0usize, 0usize);
        for (i, part) in text.split('|').enumerate() {
            let part_t = part.trim();
            let (change, body) = match part_t.split_once(':') {
                Some(("d", rest)) => (LevelChange::Down, rest),
                Some(("u", rest)) => (LevelChange::Up, rest),
                Some((p, _)) => {
                    return Err(err(
                        i,
                        part,
                        format!("level change {p:?}: expected \"d:\" (down) or \"u:\" (up)"),
                    ));
                }
                None => (LevelChange::None, part_t),
            };
            if change != LevelChange::None && i == 0 {
                return Err(err(
                    i,
                    part,
                    "the first block cannot change level (HOOD applies a level change between levels)"
                        .into(),
                ));
            }
            match change {
                LevelChange::Down => open_downs += 1,
                LevelChange::Up => {
                    if open_downs == 0 {
                        return Err(err(i, part, "\"u:\" without an earlier \"d:\"".into()));
                    }
                    open_downs -= 1;
                }
                LevelChange::None => {}
            }
            if change != LevelChange::None {
                level += 1;
                step = 0;
            }
            let mut sets = Vec::new();
            for name in body.split(',') {
                let name = name.trim();
                let key = if name == "f" {
                    EdgeKey::Mesh
                } else if let Some(k) = name.strip_prefix('c') {
                    let k: usize = k.parse().map_err(|_| {
                        err(
                            i,
                            part,
                            format!("edge set {name:?}: expected \"f\" or \"cK\" (K a number)"),
                        )
                    })?;
                    if k >= coarse_levels {
                        return Err(err(
                            i,
                            part,
                            format!(
                                "edge set {name:?}: the graph has {coarse_levels} coarse levels (c0..c{})",
                                coarse_levels.saturating_sub(1)
                            ),
                        ));
                    }
                    EdgeKey::Coarse(k)
                } else {
                    return Err(err(
                        i,
                        part,
                        format!("edge set {name:?}: expected \"f\" or \"cK\""),
                    ));
                };
                if sets.contains(&key) {
                    return Err(err(i, part, format!("edge set {name:?} is listed twice")));
                }
                sets.push(key);
            }
            blocks.push(BlockSpec {
                change,
                cloth_sets: sets,
                level,
                step,
            });
            step += 1;
        }
        Ok(Self { blocks })
    }

    /// The coarse levels any block reads.
    pub fn uses_coarse(&self, k: usize) -> bool {
        self.blocks
            .iter()
            .any(|b| b.cloth_sets.contains(&EdgeKey::Coarse(k)))
    }

    /// Message-passing radius in fine edges, counting a coarse level K as `2^(K+1)` hops (the
    /// research note's 48 for HOOD postcvpr): per block, the longest set it uses.
    pub fn radius_in_fine_edges(&self) -> usize {
        self.blocks
            .iter()
            .map(|b| {
                b.cloth_sets
                    .iter()
                    .map(|k| match k {
                        EdgeKey::Mesh => 1,
                        EdgeKey::Coarse(k) => 1usize << (k + 1),
                        EdgeKey::World => 0,
                    })
                    .max()
                    .unwrap_or(0)
            })
            .sum()
    }
}
