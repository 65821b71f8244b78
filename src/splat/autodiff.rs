//! `Autodiff<B, C>` implementation of [`SplatBackend`]: the forward runs the inner backend's op
//! and records one `Backward` node with eight parents (means, quats, scales, covars,
//! opacities, features, background, grad2d probe). Its state keeps the inputs and the forward's
//! intermediates, so the backward runs rasterize-backward and project-backward directly.

use super::cpu::RenderOptions;
use super::op::{
    ShapeInput, SplatBackend, SplatForwardPrimitive, SplatGradsPrimitive, SplatInputsPrimitive,
};
use crate::backend::{autodiff_inner, autodiff_lift};
use crate::capture::Camera;
use burn::backend::autodiff::checkpoint::{base::Checkpointer, strategy::CheckpointStrategy};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::{Autodiff, tensor::FloatTensor};

/// What the backward node keeps from the forward pass.
#[derive(Debug, Clone)]
struct SplatState<B: SplatBackend> {
    inputs: SplatInputsPrimitive<B>,
    forward: SplatForwardPrimitive<B>,
    shape: ShapeInput,
    camera: Camera,
    options: RenderOptions,
}

#[derive(Debug)]
struct SplatBackward;

impl<B: SplatBackend> Backward<B, 8> for SplatBackward {
    type State = SplatState<B>;

    fn backward(self, ops: Ops<Self::State, 8>, grads: &mut Gradients, _: &mut Checkpointer) {
        let v_rendered = grads.consume::<B>(&ops.node);
        let SplatState {
            inputs,
            forward,
            shape,
            camera,
            options,
        } = ops.state;
        let g = B::splat_backward(inputs, forward, v_rendered, shape, camera, options);
        let per_parent = [
            g.means,
            g.quats,
            g.scales,
            g.covars,
            g.opacities,
            g.features,
            g.background,
            g.grad2d_probe,
        ];
        for (parent, grad) in ops.parents.into_iter().zip(per_parent) {
            if let Some(node) = parent {
                grads.register::<B>(node.id, grad);
            }
        }
    }
}

impl<B: SplatBackend, C: CheckpointStrategy> SplatBackend for Autodiff<B, C> {
    fn splat_forward(
        inputs: SplatInputsPrimitive<Self>,
        shape: ShapeInput,
        camera: Camera,
        options: RenderOptions,
    ) -> SplatForwardPrimitive<Self> {
        let (means, n0) = inputs.means.into_parts();
        let (quats, n1) = inputs.quats.into_parts();
        let (scales, n2) = inputs.scales.into_parts();
        let (covars, n3) = inputs.covars.into_parts();
        let (opacities, n4) = inputs.opacities.into_parts();
        let (features, n5) = inputs.features.into_parts();
        let (background, n6) = inputs.background.into_parts();
        let (grad2d_probe, n7) = inputs.grad2d_probe.into_parts();
        let inner_inputs = SplatInputsPrimitive::<B> {
            means,
            quats,
            scales,
            covars,
            opacities,
            features,
            background,
            grad2d_probe,
        };
        let fwd = B::splat_forward(inner_inputs.clone(), shape, camera, options);
        let rendered = match SplatBackward
            .prepare::<C>([n0, n1, n2, n3, n4, n5, n6, n7])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let out = fwd.rendered.clone();
                let state = SplatState {
                    inputs: inner_inputs,
                    forward: fwd.clone(),
                    shape,
                    camera,
                    options,
                };
                prep.finish(state, out)
            }
            OpsKind::UnTracked(prep) => prep.finish(fwd.rendered.clone()),
        };
        SplatForwardPrimitive {
            rendered,
            projected: autodiff_lift::<B, C>(fwd.projected),
            final_t: autodiff_lift::<B, C>(fwd.final_t),
            gid_from_isect: fwd.gid_from_isect,
            tile_offsets: fwd.tile_offsets,
            pixel_ends: fwd.pixel_ends,
        }
    }

    /// The backward op itself is not differentiated again (no second-order gradients): it runs
    /// on the inner backend and returns constants.
    fn splat_backward(
        inputs: SplatInputsPrimitive<Self>,
        forward: SplatForwardPrimitive<Self>,
        v_rendered: FloatTensor<Self>,
        shape: ShapeInput,
        camera: Camera,
        options: RenderOptions,
    ) -> SplatGradsPrimitive<Self> {
        let inputs = SplatInputsPrimitive::<B> {
            means: autodiff_inner::<B, C>(inputs.means),
            quats: autodiff_inner::<B, C>(inputs.quats),
            scales: autodiff_inner::<B, C>(inputs.scales),
            covars: autodiff_inner::<B, C>(inputs.covars),
            opacities: autodiff_inner::<B, C>(inputs.opacities),
            features: autodiff_inner::<B, C>(inputs.features),
            background: autodiff_inner::<B, C>(inputs.background),
            grad2d_probe: autodiff_inner::<B, C>(inputs.grad2d_probe),
        };
        let forward = SplatForwardPrimitive::<B> {
            rendered: autodiff_inner::<B, C>(forward.rendered),
            projected: autodiff_inner::<B, C>(forward.projected),
            final_t: autodiff_inner::<B, C>(forward.final_t),
            gid_from_isect: forward.gid_from_isect,
            tile_offsets: forward.tile_offsets,
            pixel_ends: forward.pixel_ends,
        };
        let g = B::splat_backward(
            inputs,
            forward,
            autodiff_inner::<B, C>(v_rendered),
            shape,
            camera,
            options,
        );
        SplatGradsPrimitive {
            means: autodiff_lift::<B, C>(g.means),
            quats: autodiff_lift::<B, C>(g.quats),
            scales: autodiff_lift::<B, C>(g.scales),
            covars: autodiff_lift::<B, C>(g.covars),
            opacities: autodiff_lift::<B, C>(g.opacities),
            features: autodiff_lift::<B, C>(g.features),
            background: autodiff_lift::<B, C>(g.background),
            grad2d_probe: autodiff_lift::<B, C>(g.grad2d_probe),
        }
    }
}
