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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::avatar::Dense;
    use burn::tensor::{Device, TensorData};
    use rand::SeedableRng;

    #[test]
    #[allow(deprecated)] // Device::ndarray
    fn norm_and_scaling_agree_with_the_gradients_themselves() {
        let device = Device::ndarray().autodiff();
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let dense = Dense::new(3, 2, true, false, &mut rng, &device);
        let x = Tensor::<2>::from_data(
            TensorData::new(vec![0.5f32, -1.0, 2.0, 1.5, 0.25, -0.75], [2, 3]),
            &device,
        );
        let mut grads = dense.forward(x).powi_scalar(2).sum().backward();
        let params = GradientsParams::from_module(&mut grads, &dense);
        let host = |t: Tensor<2>| t.into_data().try_into_vec::<f32>().unwrap();
        let w = host(params.get::<2>(dense.weight.id).unwrap());
        let b: Vec<f32> = params
            .get::<1>(dense.bias.as_ref().unwrap().id)
            .unwrap()
            .into_data()
            .try_into_vec()
            .unwrap();
        let expected: f64 = w.iter().chain(&b).map(|g| (*g as f64).powi(2)).sum();
        assert!(expected > 0.0);
        let got = grad_norm_squared(&dense, &params);
        assert!(
            (got - expected).abs() <= 1e-5 * expected,
            "{got} vs {expected}"
        );
        let scaled = scale_grads(&dense, params, 0.25);
        let w2 = host(scaled.get::<2>(dense.weight.id).unwrap());
        for (a, b) in w2.iter().zip(&w) {
            assert!((a - 0.25 * b).abs() <= 1e-6 * b.abs().max(1.0));
        }
        let got2 = grad_norm_squared(&dense, &scaled);
        assert!((got2 - expected / 16.0).abs() <= 1e-5 * expected);
    }

    #[test]
    fn warmup_averages_then_clips_spikes_to_the_factor() {
        let mut g = SpikeGuard::default();
        for _ in 0..SPIKE_WARMUP {
            assert_eq!(g.observe(2.0, 5.0), 1.0);
        }
        assert!((g.mean_norm.unwrap() - 2.0).abs() < 1e-12);
        // A 100× spike is scaled to 5 × 2 = 10.
        let s = g.observe(200.0, 5.0);
        assert!((s * 200.0 - 10.0).abs() < 1e-9, "scaled norm {}", s * 200.0);
        // The average moved towards the clipped norm, not the spike.
        let m = g.mean_norm.unwrap();
        assert!((m - (0.98 * 2.0 + 0.02 * 10.0)).abs() < 1e-12, "{m}");
        // Off: never clips, but still tracks.
        assert_eq!(g.observe(1e6, 0.0), 1.0);
        assert!(g.mean_norm.unwrap() > 1e3);
        // Non-finite: no change.
        let before = g.clone();
        assert_eq!(g.observe(f64::NAN, 5.0), 1.0);
        assert_eq!(g, before);
    }
}
