//! The per-frame body parameters, trained with the avatar (PICA §3.3: "we also optimize the
//! SMPL-X parameters"): pose `θ_t [T, J, 3]` and translation `[T, 3]` per frame, one shape `β`
//! shared by all frames. Expression stays at its input value. The initial values are kept for
//! the distance regulariser.

use crate::body::{BodyParams, BodySequence, BodyTensors, PoseBatch};
use crate::{Error, Result};
use burn::module::{Module, Param};
use burn::tensor::Tensor;

#[derive(Module, Debug)]
pub struct FrameParams {
    pub pose: Param<Tensor<3>>,
    pub transl: Param<Tensor<2>>,
    /// `[1, S]`, `None` when the model has no shape space.
    pub betas: Option<Param<Tensor<2>>>,
    /// `[T, E]` constant.
    pub expression: Option<Tensor<2>>,
    pub initial_pose: Tensor<3>,
    pub initial_transl: Tensor<2>,
    pub initial_betas: Option<Tensor<2>>,
}

impl FrameParams {
    /// From a sequence already fitted to `body` (one frame per training frame).
    pub fn new(seq: &BodySequence, body: &BodyTensors) -> Result<Self> {
        if seq.joint_count() != body.joint_count() {
            return Err(Error::format(
                seq.source(),
                "pose",
                format!(
                    "{} joints per frame for this body model, found {}",
                    body.joint_count(),
                    seq.joint_count()
                ),
            ));
        }
        let all = PoseBatch::from_sequence(seq, 0..seq.frame_count(), body)?;
        let betas = all.betas.map(|b| b.narrow(0, 0, 1));
        Ok(Self {
            pose: Param::from_tensor(all.pose.clone()),
            transl: Param::from_tensor(all.transl.clone()),
            betas: betas.clone().map(Param::from_tensor),
            expression: all.expression,
            initial_pose: all.pose,
            initial_transl: all.transl,
            initial_betas: betas,
        })
    }

    pub fn frame_count(&self) -> usize {
        self.initial_pose.dims()[0]
    }

    pub fn joint_count(&self) -> usize {
        self.initial_pose.dims()[1]
    }

    fn check_frame(&self, t: usize) -> Result<()> {
        let n = self.frame_count();
        if t >= n {
            return Err(Error::invalid(
                "training frame",
                format!("index {t} out of range: the avatar has {n} frames"),
            ));
        }
        Ok(())
    }

    /// The LBS input of training frame `t` (current, trained values).
    pub fn batch(&self, t: usize) -> Result<PoseBatch> {
        self.check_frame(t)?;
        Ok(PoseBatch {
            pose: self.pose.val().narrow(0, t, 1),
            betas: self.betas.as_ref().map(|b| b.val()),
            expression: self.expression.as_ref().map(|e| e.clone().narrow(0, t, 1)),
            transl: self.transl.val().narrow(0, t, 1),
        })
    }

    /// `[1, 3(J − 1)]` the trained non-root pose of frame `t` (the colour MLP's pose input).
    pub fn joint_pose(&self, t: usize) -> Result<Tensor<2>> {
        self.check_frame(t)?;
        let j = self.joint_count();
        Ok(self
            .pose
            .val()
            .narrow(0, t, 1)
            .narrow(1, 1, j - 1)
            .reshape([1, 3 * (j - 1)]))
    }

    /// The LBS input of a novel pose: its pose, translation and expression with the avatar's
    /// trained shape `β`. Errors on a joint-count mismatch or non-finite values.
    pub fn novel_batch(&self, params: &BodyParams, body: &BodyTensors) -> Result<PoseBatch> {
        let mut batch = PoseBatch::from_params(std::slice::from_ref(params), body)?;
        batch.betas = self.betas.as_ref().map(|b| b.val());
        Ok(batch)
    }

    /// PICA's `L_distance` body-parameter part at frame `t`:
    /// `mean (θ_t − θ⁰_t)² + mean (T_t − T⁰_t)² + mean (β − β⁰)²`, `[1]`.
    pub fn distance(&self, t: usize) -> Result<Tensor<1>> {
        self.check_frame(t)?;
        let sq = |a: Tensor<2>, b: Tensor<2>| (a - b).powi_scalar(2).mean();
        let j = self.joint_count();
        let pose = self.pose.val().narrow(0, t, 1).reshape([1, 3 * j]);
        let pose0 = self
            .initial_pose
            .clone()
            .narrow(0, t, 1)
            .reshape([1, 3 * j]);
        let mut d = sq(pose, pose0)
            + sq(
                self.transl.val().narrow(0, t, 1),
                self.initial_transl.clone().narrow(0, t, 1),
            );
        if let (Some(b), Some(b0)) = (&self.betas, &self.initial_betas) {
            d = d + sq(b.val(), b0.clone());
        }
        Ok(d)
    }
}
