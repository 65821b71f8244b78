//! Operations on whole motions: frame-rate resampling and changes of world frame.

use super::model::BodyModel;
use super::params::BodySequence;
use super::rotation::{axis_angle_to_quat, quat_to_axis_angle};
use crate::{Error, Result};
use glam::{DMat3, DQuat, DVec3};
use ndarray::{Array2, Array3};

/// How a sequence is brought to a target frame rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Resampling {
    /// Every `n`-th frame (the source rate is `n` × the target rate).
    Stride(usize),
    /// Interpolation at times `k / target`: slerp of every joint rotation, lerp of translation
    /// and expression.
    Interpolate { source_fps: f64, target_fps: f64 },
}

impl Resampling {
    /// Integer stride when `source / target` is an integer (to 1e-6), interpolation otherwise.
    pub fn plan(source_fps: f64, target_fps: f64) -> Resampling {
        let ratio = source_fps / target_fps;
        let n = ratio.round();
        if n >= 1.0 && (ratio - n).abs() <= 1e-6 * ratio {
            Resampling::Stride(n as usize)
        } else {
            Resampling::Interpolate {
                source_fps,
                target_fps,
            }
        }
    }
}

/// Spherical interpolation of two axis-angle rotations (shortest arc), `t ∈ [0, 1]`.
fn slerp_axis_angle(a: [f32; 3], b: [f32; 3], t: f64) -> [f32; 3] {
    let qa = axis_angle_to_quat(a.map(f64::from));
    let qb = axis_angle_to_quat(b.map(f64::from));
    quat_to_axis_angle(qa.slerp(qb, t)).map(|x| x as f32)
}

impl BodySequence {
    /// The motion at `target_fps`. The source rate must be known ([`BodySequence::fps`]).
    /// With an integer ratio, frames `0, n, 2n, …` are kept; otherwise frames at times
    /// `k / target_fps` up to the last source frame are interpolated (slerp for rotations).
    pub fn resample(&self, target_fps: f64) -> Result<BodySequence> {
        let Some(source_fps) = self.fps() else {
            return Err(Error::format(
                self.source(),
                "frame rate",
                "a frame rate (mocap_framerate / mocap_frame_rate) to resample from",
            ));
        };
        if !(target_fps.is_finite() && target_fps > 0.0) {
            return Err(Error::invalid(
                "target frame rate",
                format!("must be positive, got {target_fps}"),
            ));
        }
        let t_in = self.frame_count();
        let go = self.global_orient();
        let jp = self.joint_pose();
        let ex = self.expression();
        let tr = self.transl();
        let j1 = jp.shape()[1];
        match Resampling::plan(source_fps, target_fps) {
            Resampling::Stride(1) => Ok(self.clone()),
            Resampling::Stride(n) => {
                let keep: Vec<usize> = (0..t_in).step_by(n).collect();
                self.with_frames(
                    Some(source_fps / n as f64),
                    go.select(ndarray::Axis(0), &keep),
                    jp.select(ndarray::Axis(0), &keep),
                    ex.select(ndarray::Axis(0), &keep),
                    tr.select(ndarray::Axis(0), &keep),
                )
            }
            Resampling::Interpolate { .. } => {
                let duration = (t_in - 1) as f64 / source_fps;
                let t_out = (duration * target_fps + 1e-9).floor() as usize + 1;
                let at = |k: usize| {
                    let u = k as f64 * source_fps / target_fps;
                    let i0 = (u.floor() as usize).min(t_in - 1);
                    let i1 = (i0 + 1).min(t_in - 1);
                    (i0, i1, u - i0 as f64)
                };
                let row3 = |a: &Array2<f32>, i: usize| [a[[i, 0]], a[[i, 1]], a[[i, 2]]];
                let mut g = Array2::zeros((t_out, 3));
                let mut p = Array3::zeros((t_out, j1, 3));
                let mut e = Array2::zeros((t_out, ex.ncols()));
                let mut t = Array2::zeros((t_out, 3));
                for k in 0..t_out {
                    let (i0, i1, a) = at(k);
                    let r = slerp_axis_angle(row3(go, i0), row3(go, i1), a);
                    for c in 0..3 {
                        g[[k, c]] = r[c];
                        t[[k, c]] =
                            ((1.0 - a) * tr[[i0, c]] as f64 + a * tr[[i1, c]] as f64) as f32;
                    }
                    for jj in 0..j1 {
                        let q0 = [jp[[i0, jj, 0]], jp[[i0, jj, 1]], jp[[i0, jj, 2]]];
                        let q1 = [jp[[i1, jj, 0]], jp[[i1, jj, 1]], jp[[i1, jj, 2]]];
                        let r = slerp_axis_angle(q0, q1, a);
                        for c in 0..3 {
                            p[[k, jj, c]] = r[c];
                        }
                    }
                    for c in 0..ex.ncols() {
                        e[[k, c]] =
                            ((1.0 - a) * ex[[i0, c]] as f64 + a * ex[[i1, c]] as f64) as f32;
                    }
                }
                self.with_frames(Some(target_fps), g, p, e, t)
            }
        }
    }

    /// The same motion seen in a rotated world frame `x ↦ R x`: the root orientation becomes
    /// `R · R_root` and the translation `trans' = R(trans + J_0) − J_0`, with `J_0` the root
    /// joint of `model` for this sequence's shape (and each frame's expression), so every posed
    /// vertex of frame t becomes exactly `R v` (the root rotates about `J_0 + trans`).
    pub fn rotate_world(&self, r: DMat3, model: &BodyModel) -> Result<BodySequence> {
        let ex = self.expression();
        let shared = model.shaped_joint(0, self.betas(), &[]);
        let same_j0 = ex.iter().all(|&v| v == 0.0);
        self.rotate_world_with(r, |k| {
            if same_j0 {
                shared
            } else {
                model.shaped_joint(0, self.betas(), &ex.row(k).to_vec())
            }
        })
    }

    /// [`BodySequence::rotate_world`] with a given root joint `j0` (for motions whose body
    /// model is not at hand, e.g. before retargeting).
    pub fn rotate_world_about(&self, r: DMat3, j0: [f64; 3]) -> Result<BodySequence> {
        self.rotate_world_with(r, |_| j0)
    }

    fn rotate_world_with(
        &self,
        r: DMat3,
        j0_of_frame: impl Fn(usize) -> [f64; 3],
    ) -> Result<BodySequence> {
        let t_n = self.frame_count();
        let rq = DQuat::from_mat3(&r);
        let go = self.global_orient();
        let tr = self.transl();
        let ex = self.expression();
        let mut g = Array2::zeros((t_n, 3));
        let mut t = Array2::zeros((t_n, 3));
        for k in 0..t_n {
            let j0 = DVec3::from_array(j0_of_frame(k));
            let q = axis_angle_to_quat([go[[k, 0]], go[[k, 1]], go[[k, 2]]].map(f64::from));
            let new = quat_to_axis_angle(rq * q);
            let tv = DVec3::new(tr[[k, 0]] as f64, tr[[k, 1]] as f64, tr[[k, 2]] as f64);
            let tn = r * (tv + j0) - j0;
            for c in 0..3 {
                g[[k, c]] = new[c] as f32;
                t[[k, c]] = tn[c] as f32;
            }
        }
        self.with_frames(self.fps(), g, self.joint_pose().clone(), ex.clone(), t)
    }
}
