//! Body parameters: one frame ([`BodyParams`], [`Pose`]) and a motion ([`BodySequence`]).
//!
//! Poses are per-joint axis-angle vectors in the model's joint order. The joint orders the
//! loaders know ([`JointLayout`]) are SMPL-X (55: root | body 21 | jaw | left eye | right eye |
//! left hand 15 | right hand 15) and SMPL-H (52: root | body 21 | left hand 15 | right hand 15);
//! [`BodySequence::for_model`] converts between them and checks everything else.

use super::model::BodyModel;
use crate::{Error, Result};
use ndarray::{Array2, Array3, Axis, s};
use std::path::{Path, PathBuf};

/// Joint order of a pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointLayout {
    /// SMPL-H: root, 21 body joints, 15 left-hand, 15 right-hand joints (52).
    SmplH,
    /// SMPL-X: root, 21 body, jaw, left eye, right eye, 15 + 15 hand joints (55).
    SmplX,
    /// Any other tree with this many joints (matched to a model by count only).
    Custom(usize),
}

/// SMPL-X joint indices that SMPL-H lacks (jaw, left eye, right eye).
const SMPLX_FACE_JOINTS: std::ops::Range<usize> = 22..25;

impl JointLayout {
    /// The layout a joint count implies (52 → SMPL-H, 55 → SMPL-X).
    pub fn from_joint_count(j: usize) -> Self {
        match j {
            52 => JointLayout::SmplH,
            55 => JointLayout::SmplX,
            n => JointLayout::Custom(n),
        }
    }

    pub fn joint_count(self) -> usize {
        match self {
            JointLayout::SmplH => 52,
            JointLayout::SmplX => 55,
            JointLayout::Custom(n) => n,
        }
    }
}

/// Per-joint axis-angle rotations of one frame: the root (global orientation) and the J − 1
/// other joints, each relative to its parent.
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    /// Root (global) orientation, axis-angle, radians.
    pub global_orient: [f32; 3],
    /// Joints 1..J, axis-angle relative to the parent joint.
    pub joints: Vec<[f32; 3]>,
}

impl Pose {
    /// The rest pose (all rotations zero) of a J-joint body.
    pub fn rest(joint_count: usize) -> Self {
        Pose {
            global_orient: [0.0; 3],
            joints: vec![[0.0; 3]; joint_count.saturating_sub(1)],
        }
    }

    /// Animatable Gaussians' canonical "Da" (star) pose for SMPL-X-ordered bodies: the rest
    /// pose with the left hip (joint 1) at +25° and the right hip (joint 2) at −25° about z
    /// (research note §1c). Needs J ≥ 3.
    pub fn da_pose(joint_count: usize) -> Self {
        let mut p = Pose::rest(joint_count);
        let a = 25f32.to_radians();
        if let Some(j) = p.joints.get_mut(0) {
            j[2] = a;
        }
        if let Some(j) = p.joints.get_mut(1) {
            j[2] = -a;
        }
        p
    }

    /// J, counting the root.
    pub fn joint_count(&self) -> usize {
        self.joints.len() + 1
    }

    /// All J rotations, root first, flattened row-major (J·3 values).
    pub fn full_pose(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(3 * self.joint_count());
        out.extend_from_slice(&self.global_orient);
        for j in &self.joints {
            out.extend_from_slice(j);
        }
        out
    }
}

/// The parameters of one frame: pose, identity shape, expression and root translation.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyParams {
    pub pose: Pose,
    /// Shape coefficients β (any length; fitted to the model's shape space by [`fit_len`]).
    pub betas: Vec<f32>,
    /// Expression coefficients ψ (any length).
    pub expression: Vec<f32>,
    /// Translation added after skinning, metres.
    pub transl: [f32; 3],
}

impl BodyParams {
    /// The rest pose with zero shape, expression and translation.
    pub fn rest(joint_count: usize) -> Self {
        BodyParams {
            pose: Pose::rest(joint_count),
            betas: Vec::new(),
            expression: Vec::new(),
            transl: [0.0; 3],
        }
    }
}

/// `v` cut or zero-padded to length `n`. Dropping non-zero coefficients is reported with a
/// warning (smplx would use only the first `n` as well).
pub fn fit_len(v: &[f32], n: usize, what: &str) -> Vec<f32> {
    if v.len() > n && v[n..].iter().any(|&x| x != 0.0) {
        tracing::warn!(
            "{what}: {} coefficients given, the model has {n}; using the first {n}",
            v.len()
        );
    }
    let mut out: Vec<f32> = v.iter().copied().take(n).collect();
    out.resize(n, 0.0);
    out
}

/// A motion of T frames for one body: per-frame pose, expression and translation, one shape.
///
/// Invariant (checked by [`BodySequence::new`]): all per-frame arrays have T rows, the pose
/// arrays cover `layout.joint_count()` joints, and every value is finite.
#[derive(Debug, Clone)]
pub struct BodySequence {
    source: PathBuf,
    layout: JointLayout,
    fps: Option<f64>,
    betas: Vec<f32>,
    global_orient: Array2<f32>,
    joint_pose: Array3<f32>,
    expression: Array2<f32>,
    transl: Array2<f32>,
}

impl BodySequence {
    /// Builds a sequence; `source` names the file the data came from (used in every error).
    ///
    /// Shapes: `global_orient (T, 3)`, `joint_pose (T, J − 1, 3)`, `expression (T, E)`,
    /// `transl (T, 3)`.
    pub fn new(
        source: impl AsRef<Path>,
        fps: Option<f64>,
        betas: Vec<f32>,
        global_orient: Array2<f32>,
        joint_pose: Array3<f32>,
        expression: Array2<f32>,
        transl: Array2<f32>,
    ) -> Result<Self> {
        let source = source.as_ref().to_path_buf();
        let t = global_orient.nrows();
        let bad = |field: &str, expected: String| Err(Error::format(&source, field, expected));
        if t == 0 {
            return bad("global_orient", "at least one frame".into());
        }
        if global_orient.ncols() != 3 {
            return bad(
                "global_orient",
                format!("shape ({t}, 3), found {:?}", global_orient.shape()),
            );
        }
        if joint_pose.shape()[0] != t || joint_pose.shape()[2] != 3 {
            return bad(
                "pose",
                format!(
                    "shape ({t}, J-1, 3) (one axis-angle per joint per frame), found {:?}",
                    joint_pose.shape()
                ),
            );
        }
        if expression.nrows() != t {
            return bad(
                "expression",
                format!("{t} rows (one per frame), found {:?}", expression.shape()),
            );
        }
        if transl.shape() != [t, 3] {
            return bad(
                "transl",
                format!("shape ({t}, 3), found {:?}", transl.shape()),
            );
        }
        if let Some(fps) = fps
            && !(fps.is_finite() && fps > 0.0)
        {
            return bad("frame rate", format!("a positive frame rate, found {fps}"));
        }
        for (name, ok) in [
            ("betas", betas.iter().all(|v| v.is_finite())),
            ("global_orient", global_orient.iter().all(|v| v.is_finite())),
            ("pose", joint_pose.iter().all(|v| v.is_finite())),
            ("expression", expression.iter().all(|v| v.is_finite())),
            ("transl", transl.iter().all(|v| v.is_finite())),
        ] {
            if !ok {
                return bad(name, "finite values".into());
            }
        }
        let layout = JointLayout::from_joint_count(joint_pose.shape()[1] + 1);
        Ok(BodySequence {
            source,
            layout,
            fps,
            betas,
            global_orient,
            joint_pose,
            expression,
            transl,
        })
    }

    /// A one-frame sequence holding `params`.
    pub fn from_params(source: impl AsRef<Path>, params: &BodyParams) -> Result<Self> {
        let j1 = params.pose.joints.len();
        let joint_pose = Array3::from_shape_fn((1, j1, 3), |(_, j, c)| params.pose.joints[j][c]);
        BodySequence::new(
            source,
            None,
            params.betas.clone(),
            Array2::from_shape_fn((1, 3), |(_, c)| params.pose.global_orient[c]),
            joint_pose,
            Array2::from_shape_fn((1, params.expression.len()), |(_, c)| params.expression[c]),
            Array2::from_shape_fn((1, 3), |(_, c)| params.transl[c]),
        )
    }

    pub fn source(&self) -> &Path {
        &self.source
    }
    pub fn layout(&self) -> JointLayout {
        self.layout
    }
    /// Frames per second, when the file says.
    pub fn fps(&self) -> Option<f64> {
        self.fps
    }
    pub fn frame_count(&self) -> usize {
        self.global_orient.nrows()
    }
    pub fn joint_count(&self) -> usize {
        self.joint_pose.shape()[1] + 1
    }
    pub fn betas(&self) -> &[f32] {
        &self.betas
    }
    /// (T, 3) root orientations.
    pub fn global_orient(&self) -> &Array2<f32> {
        &self.global_orient
    }
    /// (T, J − 1, 3) non-root joint rotations.
    pub fn joint_pose(&self) -> &Array3<f32> {
        &self.joint_pose
    }
    /// (T, E) expression coefficients.
    pub fn expression(&self) -> &Array2<f32> {
        &self.expression
    }
    /// (T, 3) translations.
    pub fn transl(&self) -> &Array2<f32> {
        &self.transl
    }

    /// The parameters of frame `t`; an out-of-range frame is an error naming the file.
    pub fn frame(&self, t: usize) -> Result<BodyParams> {
        let n = self.frame_count();
        if t >= n {
            return Err(Error::format(
                &self.source,
                "frame",
                format!("a frame index in 0..{n}, found {t}"),
            ));
        }
        let go = self.global_orient.row(t);
        Ok(BodyParams {
            pose: Pose {
                global_orient: [go[0], go[1], go[2]],
                joints: self
                    .joint_pose
                    .index_axis(Axis(0), t)
                    .rows()
                    .into_iter()
                    .map(|r| [r[0], r[1], r[2]])
                    .collect(),
            },
            betas: self.betas.clone(),
            expression: self.expression.row(t).to_vec(),
            transl: {
                let r = self.transl.row(t);
                [r[0], r[1], r[2]]
            },
        })
    }

    /// All frames as [`BodyParams`].
    pub fn frames(&self) -> Vec<BodyParams> {
        (0..self.frame_count())
            .map(|t| self.frame(t).expect("in range"))
            .collect()
    }

    /// The same motion expressed for `model`: SMPL-H poses gain zero jaw/eye rotations on a
    /// 55-joint model (SMPL-X poses lose them on a 52-joint model), betas and expression are
    /// cut or zero-padded to the model's shape spaces. Any other joint-count mismatch is an
    /// error naming the file.
    pub fn for_model(&self, model: &BodyModel) -> Result<BodySequence> {
        let jm = model.joint_count();
        let js = self.joint_count();
        let t = self.frame_count();
        let joint_pose = if js == jm {
            self.joint_pose.clone()
        } else if self.layout == JointLayout::SmplH && jm == 55 {
            // Insert jaw, left eye, right eye (SMPL-X joints 22, 23, 24) as zero rotations.
            let mut out = Array3::zeros((t, 54, 3));
            out.slice_mut(s![.., ..21, ..])
                .assign(&self.joint_pose.slice(s![.., ..21, ..]));
            out.slice_mut(s![.., 24.., ..])
                .assign(&self.joint_pose.slice(s![.., 21.., ..]));
            out
        } else if self.layout == JointLayout::SmplX && jm == 52 {
            let face = self.joint_pose.slice(s![
                ..,
                SMPLX_FACE_JOINTS.start - 1..SMPLX_FACE_JOINTS.end - 1,
                ..
            ]);
            if face.iter().any(|&v| v != 0.0) {
                tracing::warn!(
                    "{}: dropping jaw and eye rotations for a 52-joint (SMPL-H) model",
                    self.source.display()
                );
            }
            let mut out = Array3::zeros((t, 51, 3));
            out.slice_mut(s![.., ..21, ..])
                .assign(&self.joint_pose.slice(s![.., ..21, ..]));
            out.slice_mut(s![.., 21.., ..])
                .assign(&self.joint_pose.slice(s![.., 24.., ..]));
            out
        } else {
            return Err(Error::format(
                &self.source,
                "pose",
                format!(
                    "rotations for the model's {jm} joints (root + {} others), found {js} joints \
                     ({:?} layout)",
                    jm - 1,
                    self.layout
                ),
            ));
        };
        let ne = model.num_expressions();
        let mut expression = Array2::zeros((t, ne));
        let ncopy = ne.min(self.expression.ncols());
        expression
            .slice_mut(s![.., ..ncopy])
            .assign(&self.expression.slice(s![.., ..ncopy]));
        if self.expression.ncols() > ne
            && self
                .expression
                .slice(s![.., ne..])
                .iter()
                .any(|&v| v != 0.0)
        {
            tracing::warn!(
                "{}: expression has {} coefficients, the model {ne}; using the first {ne}",
                self.source.display(),
                self.expression.ncols()
            );
        }
        BodySequence::new(
            &self.source,
            self.fps,
            fit_len(&self.betas, model.num_betas(), "betas"),
            self.global_orient.clone(),
            joint_pose,
            expression,
            self.transl.clone(),
        )
    }

    /// Rebuilds the sequence with new per-frame arrays (same source, shape and layout rules).
    pub(crate) fn with_frames(
        &self,
        fps: Option<f64>,
        global_orient: Array2<f32>,
        joint_pose: Array3<f32>,
        expression: Array2<f32>,
        transl: Array2<f32>,
    ) -> Result<BodySequence> {
        BodySequence::new(
            &self.source,
            fps,
            self.betas.clone(),
            global_orient,
            joint_pose,
            expression,
            transl,
        )
    }
}
