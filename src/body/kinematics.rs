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

/// Runs the kinematic chain (paper-independent; smplx `batch_rigid_transform`).
///
/// `rot` (B, J, 3, 3) are the per-joint rotations relative to the parent, `joints` (B, J, 3)
/// the rest-pose (shaped) joint positions, `parents[k] < k` (−1 for the root, joint 0).
pub fn rigid_transforms(rot: Tensor<4>, joints: Tensor<3>, parents: &[i32]) -> JointTransforms {
    let [b, j, _] = joints.dims();
    debug_assert_eq!(parents.len(), j);
    let device = joints.device();
    // Rest offsets to the parent: J_k − J_parent(k) (the root keeps J_0).
    let rel = if j > 1 {
        let idx: Vec<i64> = parents[1..].iter().map(|&p| p as i64).collect();
        let idx = Tensor::<1, burn::tensor::Int>::from_data(
            burn::tensor::TensorData::new(idx, [j - 1]),
            &device,
        );
        let parent_joints = joints.clone().select(1, idx);
        Tensor::cat(
            vec![
                joints.clone().narrow(1, 0, 1),
                joints.clone().narrow(1, 1, j - 1) - parent_joints,
            ],
            1,
        )
    } else {
        joints.clone()
    };
    let local = homogeneous(rot, rel); // (B, J, 4, 4)
    let mut chain: Vec<Tensor<4>> = Vec::with_capacity(j);
    chain.push(local.clone().narrow(1, 0, 1));
    for (k, &p) in parents.iter().enumerate().skip(1) {
        let p = p as usize;
        let g = chain[p].clone().matmul(local.clone().narrow(1, k, 1));
        chain.push(g);
    }
    let world = Tensor::cat(chain, 1); // (B, J, 4, 4)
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
