//! `[runtime]`: which compute backend runs the tensors, how many threads, which seed.

use super::{Checker, ConfigError, Validate};
use serde::{Deserialize, Serialize};

/// Compute backend for Burn tensors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// Burn's ndarray CPU backend (the default; tests run on it).
    #[default]
    Ndarray,
    /// Burn's wgpu backend (needs the `wgpu` cargo feature and a Vulkan/Metal/DX12 adapter).
    Wgpu,
}

/// The `[runtime]` table shared by every stage's config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeConfig {
    pub backend: BackendKind,
    /// Worker threads for CPU work; 0 = one per core.
    pub threads: usize,
    /// Seed of every random choice in a run.
    pub seed: u64,
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        Self {
            backend: BackendKind::Ndarray,
            threads: 0,
            seed: 0,
        }
    }
}

impl Validate for RuntimeConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.range("threads", self.threads, 0, 1024)
    }
}
