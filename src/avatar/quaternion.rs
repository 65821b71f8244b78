//! Rotation matrices to unit quaternions on tensors, for the rasterizer's `(w, x, y, z)` input.

use burn::tensor::Tensor;

/// Unit quaternions `(w, x, y, z)` `[N, 4]` of rotation matrices `r [N, 3, 3]` (`r[n, i, j]` =
/// row i, column j), by Shepperd's method: each of the four candidates
/// `4 q_k q` (pivot `k ∈ {w, x, y, z}`) is a polynomial in the entries; the one with the largest
/// pivot `4 q_k²` is picked per row and normalised, which is well conditioned for every rotation
/// (the selection is piecewise constant, so gradients flow through the chosen candidate).
pub fn rotation_to_quaternion(r: Tensor<3>) -> Tensor<2> {
    let [n, _, _] = r.dims();
    let flat = r.reshape([n, 9]);
    let m = |i: usize, j: usize| flat.clone().narrow(1, 3 * i + j, 1);
    let (m00, m11, m22) = (m(0, 0), m(1, 1), m(2, 2));
    let one = m00.ones_like();
    let cand_w = [
        one.clone() + m00.clone() + m11.clone() + m22.clone(),
        m(2, 1) - m(1, 2),
        m(0, 2) - m(2, 0),
        m(1, 0) - m(0, 1),
    ];
    let cand_x = [
        m(2, 1) - m(1, 2),
        one.clone() + m00.clone() - m11.clone() - m22.clone(),
        m(0, 1) + m(1, 0),
        m(0, 2) + m(2, 0),
    ];
    let cand_y = [
        m(0, 2) - m(2, 0),
        m(0, 1) + m(1, 0),
        one.clone() - m00.clone() + m11.clone() - m22.clone(),
        m(1, 2) + m(2, 1),
    ];
    let cand_z = [
        m(1, 0) - m(0, 1),
        m(0, 2) + m(2, 0),
        m(1, 2) + m(2, 1),
        one - m00 - m11 + m22,
    ];
    let pivots = Tensor::cat(
        vec![
            cand_w[0].clone(),
            cand_x[1].clone(),
            cand_y[2].clone(),
            cand_z[3].clone(),
        ],
        1,
    ); // [N, 4]
    let stack = |c: [Tensor<2>; 4]| Tensor::cat(c.to_vec(), 1).unsqueeze_dim::<3>(1); // [N,1,4]
    let cands = Tensor::cat(
        vec![stack(cand_w), stack(cand_x), stack(cand_y), stack(cand_z)],
        1,
    ); // [N, 4 candidates, 4 components]
    let pick = pivots.argmax(1).reshape([n, 1, 1]).repeat_dim(2, 4);
    let q = cands.gather(1, pick).reshape([n, 4]);
    let norm = (q.clone() * q.clone()).sum_dim(1).sqrt().clamp_min(1e-12);
    q / norm
}
