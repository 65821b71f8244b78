//! Axis-angle rotations: Rodrigues' formula on Burn tensors (differentiable, the exact form of
//! `smplx.lbs.batch_rodrigues`) and small f64 host helpers for the motion loaders.

use burn::tensor::Tensor;
use glam::{DMat3, DQuat, DVec3};

/// Rodrigues' formula for a batch of axis-angle vectors `θ` (N, 3) → rotation matrices (N, 3, 3):
///
/// `φ = ‖θ + 1e-8‖`, `k = θ / φ`, `R = I + sin φ · K + (1 − cos φ) · K²`, `K = [k]×`.
///
/// The `+ 1e-8` inside the norm is what smplx does (`lbs.py::batch_rodrigues`); it keeps the
/// gradient finite at θ = 0 (where R = I exactly, because K's entries are then ≈ 0).
pub fn rodrigues(rot_vecs: Tensor<2>) -> Tensor<3> {
    let [n, three] = rot_vecs.dims();
    debug_assert_eq!(three, 3, "rodrigues expects (N, 3) axis-angle vectors");
    let device = rot_vecs.device();
    let angle = (rot_vecs.clone() + 1e-8).powi_scalar(2).sum_dim(1).sqrt(); // (N, 1)
    let dir = rot_vecs / angle.clone();
    let cos = angle.clone().cos().unsqueeze_dim::<3>(2); // (N, 1, 1)
    let sin = angle.sin().unsqueeze_dim::<3>(2);
    let rx = dir.clone().narrow(1, 0, 1);
    let ry = dir.clone().narrow(1, 1, 1);
    let rz = dir.narrow(1, 2, 1);
    let zeros = Tensor::<2>::zeros([n, 1], &device);
    let k = Tensor::cat(
        vec![
            zeros.clone(),
            -rz.clone(),
            ry.clone(),
            rz,
            zeros.clone(),
            -rx.clone(),
            -ry,
            rx,
            zeros,
        ],
        1,
    )
    .reshape([n, 3, 3]);
    let ident = Tensor::<2>::eye(3, &device).unsqueeze_dim::<3>(0);
    let k2 = k.clone().matmul(k.clone());
    ident + sin * k + (-cos + 1.0) * k2
}

/// Rotation matrix of an axis-angle vector (host, f64): `R = exp([θ]×)`.
pub fn axis_angle_to_matrix(aa: [f64; 3]) -> DMat3 {
    DMat3::from_quat(axis_angle_to_quat(aa))
}

/// Unit quaternion of an axis-angle vector (host, f64); θ = 0 gives the identity.
pub fn axis_angle_to_quat(aa: [f64; 3]) -> DQuat {
    DQuat::from_scaled_axis(DVec3::from_array(aa))
}

/// Axis-angle vector (angle in [0, π]) of a unit quaternion (host, f64).
pub fn quat_to_axis_angle(q: DQuat) -> [f64; 3] {
    // Canonical hemisphere (w ≥ 0) so the angle is at most π.
    let q = if q.w < 0.0 { -q } else { q };
    let q = q.normalize();
    q.to_scaled_axis().to_array()
}

/// Axis-angle vector of a rotation matrix (host, f64).
pub fn matrix_to_axis_angle(m: DMat3) -> [f64; 3] {
    quat_to_axis_angle(DQuat::from_mat3(&m))
}

/// The Z-up → Y-up change of world frame used for AMASS: `R = Rx(−90°)`, i.e.
/// `(x, y, z) ↦ (x, z, −y)` (HOOD `utils/data_making.py`, PhysAvatar `run_sim_amass.py`).
pub fn z_up_to_y_up() -> DMat3 {
    DMat3::from_cols(
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.0, 0.0, -1.0),
        DVec3::new(0.0, 1.0, 0.0),
    )
}
