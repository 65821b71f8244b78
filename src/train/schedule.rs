//! Learning-rate schedules: per-group base rates decayed exponentially to a final fraction (the
//! 3DGS position schedule, `lr(s) = lr₀ · f^{s}`, `s = it / iterations`), after a short linear
//! warm-up.

use serde::{Deserialize, Serialize};

/// The multiplier applied to every group's base learning rate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LrSchedule {
    /// Multiplier reached at the last iteration (exponential decay from 1).
    pub final_fraction: f64,
    /// Iterations of linear warm-up from 1% to 100%.
    pub warmup: usize,
}

impl Default for LrSchedule {
    fn default() -> Self {
        Self {
            final_fraction: 0.1,
            warmup: 0,
        }
    }
}

impl LrSchedule {
    /// The multiplier at iteration `it` of `iterations`.
    pub fn factor(&self, it: usize, iterations: usize) -> f64 {
        let s = (it as f64 / iterations.max(1) as f64).clamp(0.0, 1.0);
        let decay = self.final_fraction.powf(s);
        let warm = if self.warmup > 0 && it < self.warmup {
            0.01 + 0.99 * it as f64 / self.warmup as f64
        } else {
            1.0
        };
        decay * warm
    }
}
