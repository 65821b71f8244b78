//! A guard against gradient spikes in the avatar trainer.
//!
//! Adam normalises each parameter's step by a running estimate of its gradient's second moment
//! (β₂ = 0.999, a memory of about 1,000 iterations). A gradient that is suddenly 100× the recent
//! ones — a loose garment whose collision term switches on, a view where the non-rigid MLP
//! folds the skirt into the legs — therefore moves every parameter it touches by several
//! learning rates in one step, and the next steps follow it before the second moment has caught
//! up. The guard clips the global gradient norm `‖g‖` to `factor × m`, where `m` is an
//! exponential moving average of the (clipped) norms of the previous iterations:
//!
//! `g ← g · min(1, factor · m / ‖g‖)`,  `m ← β m + (1 − β) min(‖g‖, factor · m)`.
//!
//! During the first `warmup` iterations `m` is the plain mean of the norms so far and nothing is
//! clipped. The average is part of the checkpoint, so a resumed run clips as the uninterrupted
//! one would.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::Tensor;
use serde::{Deserialize, Serialize};

/// Memory of the moving average `m` (β): about 50 iterations.
const EMA_BETA: f64 = 0.98;

/// Iterations before the guard clips (their norms seed the average).
pub const SPIKE_WARMUP: usize = 20;

/// The running state of the guard, saved with the checkpoint.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SpikeGuard {
    /// The moving average `m` of the global gradient norm (`None` before the first step).
    pub mean_norm: Option<f64>,
    /// Iterations seen.
    pub seen: usize,
}

impl SpikeGuard {
    /// Whether the guard has seen no iteration (nothing to save).
    pub fn is_unused(&self) -> bool {
        self.seen == 0
    }

    /// The factor `min(1, factor · m / ‖g‖)` to scale this iteration's gradient `g` of norm
    /// `norm` by, and the update of `m`. `factor ≤ 0` disables clipping (the average is still
    /// kept, so it can be switched on when a run is resumed). A non-finite `norm` leaves the
    /// state unchanged and returns 1 (the trainer's non-finite-loss check handles it).
    pub fn observe(&mut self, norm: f64, factor: f64) -> f64 {
        if !norm.is_finite() {
            return 1.0;
        }
        let (scale, kept) = match self.mean_norm {
            Some(m) if factor > 0.0 && self.seen >= SPIKE_WARMUP && norm > factor * m => {
                (factor * m / norm, factor * m)
            }
            _ => (1.0, norm),
        };
        self.mean_norm = Some(match self.mean_norm {
            None => kept,
            Some(m) if self.seen < SPIKE_WARMUP => m + (kept - m) / (self.seen + 1) as f64,
            Some(m) => EMA_BETA * m + (1.0 - EMA_BETA) * kept,
        });
        self.seen += 1;
        scale
    }
}

/// `Σ ‖g_p‖²` over the parameters `p` of `module` that have a gradient in `grads`.
pub fn grad_norm_squared<M: Module>(module: &M, grads: &GradientsParams) -> f64 {
    struct SumSquares<'a> {
        grads: &'a GradientsParams,
        total: Option<Tensor<1>>,
    }
    impl ModuleVisitor for SumSquares<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.get::<D>(param.id) {
                let s = g.powi_scalar(2).sum();
                self.total = Some(match self.total.take() {
                    Some(t) => t + s,
                    None => s,
                });
            }
        }
    }
    let mut visitor = SumSquares { grads, total: None };
    module.visit(&mut visitor);
    visitor
        .total
        .map(|t| t.into_scalar::<f32>() as f64)
        .unwrap_or(0.0)
}

/// `grads` with every gradient of `module`'s parameters multiplied by `scale`.
pub fn scale_grads<M: Module>(
    module: &M,
    mut grads: GradientsParams,
    scale: f64,
) -> GradientsParams {
    struct Scale<'a> {
        grads: &'a mut GradientsParams,
        scale: f64,
    }
    impl ModuleVisitor for Scale<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.remove::<D>(param.id) {
                self.grads.register(param.id, g.mul_scalar(self.scale));
            }
        }
    }
    module.visit(&mut Scale {
        grads: &mut grads,
        scale,
    });
    grads
}
