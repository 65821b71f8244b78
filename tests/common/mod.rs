//! Helpers shared by the splat test crates.

/// A Gaussian's rotation matrix `R(q̂)` (Hamilton `(w, x, y, z)`, `q̂ = q/|q|`) and the upper
/// triangle `(xx, xy, xz, yy, yz, zz)` of `Σ = R·diag(s)²·Rᵀ`, computed here independently of
/// the library.
pub fn quat_scale_covariance(q: [f64; 4], s: [f64; 3]) -> ([[f64; 3]; 3], [f64; 6]) {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let (w, x, y, z) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    let sigma = |a: usize, b: usize| (0..3).map(|k| r[a][k] * s[k] * s[k] * r[b][k]).sum::<f64>();
    let upper = [
        sigma(0, 0),
        sigma(0, 1),
        sigma(0, 2),
        sigma(1, 1),
        sigma(1, 2),
        sigma(2, 2),
    ];
    (r, upper)
}
