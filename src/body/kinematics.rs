//! The kinematic chain: per-joint rotations and rest joints → world transforms of every joint
//! and the skinning transforms of linear blend skinning (`smplx.lbs.batch_rigid_transform`).

use burn::tensor::Tensor;

/// The transforms of every joint for a batch of B frames.
#[derive(Debug, Clone)]
pub struct JointTransforms {
    /// `G_k` (B, J, 4, 4): world transform of joint k, `G_0 = [R_0 | J_0]`,
    /// `G_k = G_parent(k) · [R_k | J_k − J_parent(k)]`.
    pub world: Tensor<4>,
    /// `A_k = G_k · [I | −J_k]` (B, J, 4, 4): maps a rest-pose point to its pose under joint k
    /// alone (`G_k − pad(G_k · [J_k; 0])` in smplx).
    pub skinning: Tensor<4>,
    /// Posed joint positions, the translation column of `G_k` (B, J, 3).
    pub posed_joints: Tensor<3>,
}

impl JointTransforms {
    /// Per-joint transforms from another pose of the same body to this one:
    /// `A_this,k · A_from,k⁻¹` (B, J, 4, 4), e.g. Animatable Gaussians' `cano2live` with `from`
    /// the canonical (Da-) pose. `A⁻¹ = [Rᵀ | −Rᵀ t]` since every `A_k` is rigid.
    pub fn relative_to(&self, from: &JointTransforms) -> Tensor<4> {
        let [b, j, _, _] = from.skinning.dims();
        let r = from.skinning.clone().narrow(2, 0, 3).narrow(3, 0, 3);
        let t = from.skinning.clone().narrow(2, 0, 3).narrow(3, 3, 1);
        let rt = r.swap_dims(2, 3);
        let inv = homogeneous(rt.clone(), (-rt.matmul(t)).reshape([b, j, 3]));
        self.skinning.clone().matmul(inv)
    }
}

/// Homogeneous 4×4 matrices `[R | t; 0 0 0 1]` from rotations (B, J, 3, 3) and translations
/// (B, J, 3).
fn homogeneous(rot: Tensor<4>, t: Tensor<3>) -> Tensor<4> {
    let [b, j, _, _] = rot.dims();
    let device = rot.device();
    let top = Tensor::cat(vec![rot, t.unsqueeze_dim::<4>(3)], 3); // (B, J, 3, 4)
    let bottom = Tensor::<1>::from_floats([0.0, 0.0, 0.0, 1.0], &device)
        .reshape([1, 1, 1, 4])
        .expand([b, j, 1, 4]);
    Tensor::cat(vec![top, bottom], 2)
}

fn index_tensor(idx: &[usize], device: &burn::tensor::Device) -> Tensor<1, burn::tensor::Int> {
    let v: Vec<i64> = idx.iter().map(|&i| i as i64).collect();
    Tensor::from_data(burn::tensor::TensorData::new(v, [idx.len()]), device)
}

/// Each joint's depth in the kinematic tree (the root 0, its children 1, …), for `parents` with
/// `parents[k] < k` (as [`crate::body::BodyModel`] validates them).
pub fn joint_depths(parents: &[i32]) -> Vec<usize> {
    let mut depth = vec![0usize; parents.len()];
    for k in 1..parents.len() {
        depth[k] = depth[parents[k] as usize] + 1;
    }
    depth
}

/// `G_k = G_parent(k) · L_k` for all joints (`local` (B, J, 4, 4), `parents[k] < k`), evaluated one tree depth at a time: every joint
/// of depth d gets its parent's transform (depth d − 1) in one batched matmul, so the graph has
/// one step per level (about 10 for SMPL-X) instead of one per joint (55).
pub fn world_transforms_by_depth(local: Tensor<4>, parents: &[i32]) -> Tensor<4> {
    let device = &local.device();
    let j = parents.len();
    let depth = joint_depths(parents);
    let max_depth = depth.iter().copied().max().unwrap_or(0);
    let mut levels: Vec<Vec<usize>> = vec![Vec::new(); max_depth + 1];
    let mut slot = vec![0usize; j]; // position of joint k inside its level
    for k in 0..j {
        slot[k] = levels[depth[k]].len();
        levels[depth[k]].push(k);
    }
    let mut world_levels: Vec<Tensor<4>> = Vec::with_capacity(levels.len());
    world_levels.push(local.clone().select(1, index_tensor(&levels[0], device)));
    for d in 1..levels.len() {
        let parent_slots: Vec<usize> = levels[d]
            .iter()
            .map(|&k| slot[parents[k] as usize])
            .collect();
        let parent_g = world_levels[d - 1]
            .clone()
            .select(1, index_tensor(&parent_slots, device));
        let local_d = local.clone().select(1, index_tensor(&levels[d], device));
        world_levels.push(parent_g.matmul(local_d));
    }
    // Back from level-major to joint order.
    let level_major: Vec<usize> = levels.iter().flatten().copied().collect();
    let mut inverse = vec![0usize; j];
    for (pos, &k) in level_major.iter().enumerate() {
        inverse[k] = pos;
    }
    Tensor::cat(world_levels, 1).select(1, index_tensor(&inverse, device))
}

/// The same chain as [`rigid_transforms`]'s, one matmul per joint in joint order (the loop in
/// smplx). Kept as the reference for tests and the baseline of `benches/lbs.rs`.
pub fn world_transforms_per_joint(local: Tensor<4>, parents: &[i32]) -> Tensor<4> {
    let j = parents.len();
    let mut chain: Vec<Tensor<4>> = Vec::with_capacity(j);
    chain.push(local.clone().narrow(1, 0, 1));
    for (k, &p) in parents.iter().enumerate().skip(1) {
        let g = chain[p as usize]
            .clone()
            .matmul(local.clone().narrow(1, k, 1));
        chain.push(g);
    }
    Tensor::cat(chain, 1)
}

/// Homogeneous local transforms `[R_k | J_k − J_parent(k)]` (B, J, 4, 4) of the chain.
pub fn local_transforms(rot: Tensor<4>, joints: Tensor<3>, parents: &[i32]) -> Tensor<4> {
    let [_, j, _] = joints.dims();
    let device = joints.device();
    let rel = if j > 1 {
        let idx: Vec<usize> = parents[1..].iter().map(|&p| p as usize).collect();
        let parent_joints = joints.clone().select(1, index_tensor(&idx, &device));
        Tensor::cat(
            vec![
                joints.clone().narrow(1, 0, 1),
                joints.narrow(1, 1, j - 1) - parent_joints,
            ],
            1,
        )
    } else {
        joints
    };
    homogeneous(rot, rel)
}

/// Runs the kinematic chain (paper-independent; smplx `batch_rigid_transform`).
///
/// `rot` (B, J, 3, 3) are the per-joint rotations relative to the parent, `joints` (B, J, 3)
/// the rest-pose (shaped) joint positions, `parents[k] < k` (−1 for the root, joint 0).
pub fn rigid_transforms(rot: Tensor<4>, joints: Tensor<3>, parents: &[i32]) -> JointTransforms {
    let [b, j, _] = joints.dims();
    debug_assert_eq!(parents.len(), j);
    let local = local_transforms(rot, joints.clone(), parents); // (B, J, 4, 4)
    let world = world_transforms_by_depth(local, parents); // (B, J, 4, 4)
    let g_rot = world.clone().narrow(2, 0, 3).narrow(3, 0, 3); // (B, J, 3, 3)
    let g_t = world.clone().narrow(2, 0, 3).narrow(3, 3, 1); // (B, J, 3, 1)
    let posed_joints = g_t.clone().reshape([b, j, 3]);
    let rotated_rest = g_rot.clone().matmul(joints.unsqueeze_dim::<4>(3)); // (B, J, 3, 1)
    let skinning = homogeneous(g_rot, (g_t - rotated_rest).reshape([b, j, 3]));
    JointTransforms {
        world,
        skinning,
        posed_joints,
    }
}
