//! HOOD's running feature normalisers (`utils/normalization.py`, from MeshGraphNets; research
//! note §2.4): cumulative sums, not an EMA.
//!
//! `mean = Σx / max(n, 1)`, `std = max(√max(Σx²/max(n, 1) − mean², 0), 1e-8)`, `x̂ = (x − mean) / std`.
//! Each call with accumulation on (training) first adds the batch (`n += rows`, one more
//! accumulation) until 10⁶ accumulations, then normalises with the updated statistics. At
//! inference the statistics are frozen.

use serde::{Deserialize, Serialize};

/// HOOD's `max_accumulations`.
pub const MAX_ACCUMULATIONS: f32 = 1e6;
/// HOOD's `std_epsilon`.
pub const STD_EPSILON: f32 = 1e-8;

/// One normaliser's statistics, in HOOD's f32 layout (`_acc_count [1]`, `_num_accumulations [1]`,
/// `_acc_sum [1, C]`, `_acc_sum_squared [1, C]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    pub acc_count: f32,
    pub num_accumulations: f32,
    pub acc_sum: Vec<f32>,
    pub acc_sum_squared: Vec<f32>,
}

impl Normalizer {
    /// Empty statistics of `size` columns: mean 0 and std ε (HOOD's code, whose docstring says 1),
    /// so a model must accumulate statistics before it is used.
    pub fn new(size: usize) -> Self {
        Self {
            acc_count: 0.0,
            num_accumulations: 0.0,
            acc_sum: vec![0.0; size],
            acc_sum_squared: vec![0.0; size],
        }
    }

    pub fn size(&self) -> usize {
        self.acc_sum.len()
    }

    /// Adds the rows of `data` (row-major, [`Self::size`] columns) when fewer than
    /// [`MAX_ACCUMULATIONS`] calls have accumulated (HOOD `_accumulate`; sums in f64, stored f32).
    pub fn accumulate(&mut self, data: &[f32]) {
        let c = self.size();
        if self.num_accumulations >= MAX_ACCUMULATIONS || c == 0 {
            return;
        }
        debug_assert_eq!(data.len() % c, 0);
        let mut s = vec![0.0f64; c];
        let mut s2 = vec![0.0f64; c];
        for row in data.chunks_exact(c) {
            for (k, &x) in row.iter().enumerate() {
                s[k] += x as f64;
                s2[k] += (x as f64) * (x as f64);
            }
        }
        for k in 0..c {
            self.acc_sum[k] += s[k] as f32;
            self.acc_sum_squared[k] += s2[k] as f32;
        }
        self.acc_count += (data.len() / c) as f32;
        self.num_accumulations += 1.0;
    }

    /// `Σx / max(n, 1)` per column.
    pub fn mean(&self) -> Vec<f32> {
        let n = self.acc_count.max(1.0);
        self.acc_sum.iter().map(|s| s / n).collect()
    }

    /// `max(√max(Σx²/max(n,1) − mean², 0), ε)` per column.
    pub fn std(&self) -> Vec<f32> {
        let n = self.acc_count.max(1.0);
        self.acc_sum_squared
            .iter()
            .zip(self.mean())
            .map(|(s2, m)| (s2 / n - m * m).max(0.0).sqrt().max(STD_EPSILON))
            .collect()
    }

    /// Normalises `data` in place with the current statistics.
    pub fn normalize_in_place(&self, data: &mut [f32]) {
        let (m, s) = (self.mean(), self.std());
        let c = self.size();
        for row in data.chunks_exact_mut(c) {
            for k in 0..c {
                row[k] = (row[k] - m[k]) / s[k];
            }
        }
    }

    /// HOOD's `forward(x, accumulate)`: accumulate first when asked, then normalise.
    pub fn apply(&mut self, data: &mut [f32], accumulate: bool) {
        if accumulate {
            self.accumulate(data);
        }
        self.normalize_in_place(data);
    }
}

/// The five normalisers of HOOD's `Model`: output (3), node (21), mesh and coarse edges (9, one
/// shared normaliser), body edges (9).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalizers {
    pub output: Normalizer,
    pub node: Normalizer,
    pub mesh_edge: Normalizer,
    pub world_edge: Normalizer,
}

/// Normalised node feature columns (HOOD `n_nodefeatures − 3`).
pub const NODE_NORMALIZED: usize = 21;
/// Normalised mesh / coarse edge feature columns.
pub const MESH_EDGE_NORMALIZED: usize = 9;
/// Body edge feature columns (all normalised).
pub const WORLD_EDGE_FEATURES: usize = 9;

impl Default for Normalizers {
    fn default() -> Self {
        Self {
            output: Normalizer::new(3),
            node: Normalizer::new(NODE_NORMALIZED),
            mesh_edge: Normalizer::new(MESH_EDGE_NORMALIZED),
            world_edge: Normalizer::new(WORLD_EDGE_FEATURES),
        }
    }
}

impl Normalizers {
    /// `(name, normaliser)` in HOOD's attribute names (`_output_normalizer` → `output`).
    pub fn named(&self) -> [(&'static str, &Normalizer); 4] {
        [
            ("output", &self.output),
            ("node", &self.node),
            ("mesh_edge", &self.mesh_edge),
            ("world_edge", &self.world_edge),
        ]
    }

    pub fn named_mut(&mut self) -> [(&'static str, &mut Normalizer); 4] {
        [
            ("output", &mut self.output),
            ("node", &mut self.node),
            ("mesh_edge", &mut self.mesh_edge),
            ("world_edge", &mut self.world_edge),
        ]
    }
}
