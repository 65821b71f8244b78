//! Stage 1 — EWA projection of 3-D Gaussians to screen-space records, and its vector–Jacobian
//! product (gsplat 1.5.3 `projection_ewa_3dgs_fused_{fwd,bwd}`, `_torch_impl._persp_proj`).
//!
//! Per Gaussian: `q̂ = q/|q|`, `Σ = R(q̂)·S·Sᵀ·R(q̂)ᵀ` with `S = diag(scales)` (or `Σ` as given,
//! [`Shape::Covariance`]), `μc = Wμ + t`,
//! `Σc = WΣWᵀ`, `J = [[fx/z, 0, −fx·tx/z²], [0, fy/z, −fy·ty/z²]]` where `tx = z·clamp(x/z, −lim⁻,
//! lim⁺)` (the image border plus `FOV_CLAMP_MARGIN·tan(fov/2)`), `Σ2D = JΣcJᵀ + EPS2D·I`, mean
//! `(fx·x/z + cx, fy·y/z + cy)`. Culling (all record lanes zero): any non-finite input, a
//! non-positive scale, a zero quaternion, `z` outside `[near, far]`, `det Σ2D ≤ 0`, opacity below
//! `ALPHA_THRESHOLD`, a given covariance that is not positive definite (a leading minor `≤ 0`),
//! and a screen box entirely outside the image. Guards are phrased positively
//! (`if !(ok)`) so that NaN fails them.

use super::real::{M3, Real, V3, mat_mul, mat_vec, quat_to_rotmat, quat_to_rotmat_vjp, transpose};
use super::{CameraParams, RasterMode, Scene, Shape};
use crate::splat::constants::{ALPHA_THRESHOLD, EPS2D, EXTENT_SIGMAS, FOV_CLAMP_MARGIN, proj};
use rayon::prelude::*;

/// Gaussians per rayon task in the per-Gaussian stages.
const CHUNK: usize = 1024;

/// Quantities of the perspective Jacobian shared by forward and backward.
struct Persp<F> {
    rz: F,
    tx: F,
    ty: F,
    x_clamped: bool,
    y_clamped: bool,
    j: [[F; 3]; 2],
}

fn persp<F: Real>(cam: &CameraParams<F>, mc: &V3<F>) -> Persp<F> {
    let (w, h) = (F::c(cam.width as f64), F::c(cam.height as f64));
    let half = F::c(0.5);
    let margin = F::c(FOV_CLAMP_MARGIN);
    let tan_fovx = half * w / cam.fx;
    let tan_fovy = half * h / cam.fy;
    let lim_x_pos = (w - cam.cx) / cam.fx + margin * tan_fovx;
    let lim_x_neg = cam.cx / cam.fx + margin * tan_fovx;
    let lim_y_pos = (h - cam.cy) / cam.fy + margin * tan_fovy;
    let lim_y_neg = cam.cy / cam.fy + margin * tan_fovy;
    let [x, y, z] = *mc;
    let rz = F::one() / z;
    let (ux, uy) = (x * rz, y * rz);
    let x_clamped = !(ux >= -lim_x_neg && ux <= lim_x_pos);
    let y_clamped = !(uy >= -lim_y_neg && uy <= lim_y_pos);
    let tx = z * ux.max(-lim_x_neg).min(lim_x_pos);
    let ty = z * uy.max(-lim_y_neg).min(lim_y_pos);
    let rz2 = rz * rz;
    let j = [
        [cam.fx * rz, F::zero(), -cam.fx * tx * rz2],
        [F::zero(), cam.fy * rz, -cam.fy * ty * rz2],
    ];
    Persp {
        rz,
        tx,
        ty,
        x_clamped,
        y_clamped,
        j,
    }
}

/// `J·A·Jᵀ` for a 2×3 `J` and symmetric 3×3 `A`, as `[c00, c01, c11]`.
fn jajt<F: Real>(j: &[[F; 3]; 2], a: &M3<F>) -> [F; 3] {
    let mut ja = [[F::zero(); 3]; 2];
    for r in 0..2 {
        for c in 0..3 {
            ja[r][c] = j[r][0] * a[0][c] + j[r][1] * a[1][c] + j[r][2] * a[2][c];
        }
    }
    let dot = |r: usize, s: usize| ja[r][0] * j[s][0] + ja[r][1] * j[s][1] + ja[r][2] * j[s][2];
    [dot(0, 0), dot(0, 1), dot(1, 1)]
}

/// A Gaussian's shape, validated.
enum ShapeIn<F> {
    /// Normalised quaternion, the norm it had, and the scales.
    QuatScale {
        qhat: [F; 4],
        qnorm: F,
        scale: V3<F>,
    },
    /// The given world-space covariance.
    Covariance(M3<F>),
}

/// Everything a single Gaussian's projection needs from the scene, validated.
struct Inputs<F> {
    mean: V3<F>,
    shape: ShapeIn<F>,
    opacity: F,
}

fn gather_shape<F: Real>(shape: &Shape<'_, F>, i: usize) -> Option<ShapeIn<F>> {
    match *shape {
        Shape::QuatScale { quats, scales } => {
            let q = [
                quats[4 * i],
                quats[4 * i + 1],
                quats[4 * i + 2],
                quats[4 * i + 3],
            ];
            let scale = [scales[3 * i], scales[3 * i + 1], scales[3 * i + 2]];
            let qnorm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
            let ok = scale.iter().all(|&s| s.is_finite() && s > F::zero())
                && qnorm.is_finite()
                && qnorm > F::zero();
            if !ok {
                return None;
            }
            let inv = F::one() / qnorm;
            Some(ShapeIn::QuatScale {
                qhat: [q[0] * inv, q[1] * inv, q[2] * inv, q[3] * inv],
                qnorm,
                scale,
            })
        }
        Shape::Covariance { covars } => {
            let [xx, xy, xz, yy, yz, zz]: [F; 6] = std::array::from_fn(|k| covars[6 * i + k]);
            let sigma = [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]];
            // Sylvester's criterion: positive definite iff every leading minor is positive.
            let minor2 = xx * yy - xy * xy;
            let det =
                xx * (yy * zz - yz * yz) - xy * (xy * zz - yz * xz) + xz * (xy * yz - yy * xz);
            let ok = sigma.iter().flatten().all(|v| v.is_finite())
                && xx > F::zero()
                && minor2 > F::zero()
                && det > F::zero();
            ok.then_some(ShapeIn::Covariance(sigma))
        }
    }
}

fn gather<F: Real>(scene: &Scene<'_, F>, i: usize) -> Option<Inputs<F>> {
    let mean = [
        scene.means[3 * i],
        scene.means[3 * i + 1],
        scene.means[3 * i + 2],
    ];
    let opacity = scene.opacities[i];
    let c = scene.channels;
    let features_ok = scene.features[c * i..c * (i + 1)]
        .iter()
        .all(|v| v.is_finite());
    let ok = mean.iter().all(|v| v.is_finite()) && opacity.is_finite() && features_ok;
    if !ok {
        return None;
    }
    Some(Inputs {
        mean,
        shape: gather_shape(&scene.shape, i)?,
        opacity,
    })
}

/// `M = R(q̂)·diag(s)` and `Σ = M·Mᵀ`.
fn quat_scale_covariance<F: Real>(qhat: [F; 4], scale: V3<F>) -> (M3<F>, M3<F>, M3<F>) {
    let r = quat_to_rotmat(qhat);
    let mut m = r;
    for row in m.iter_mut() {
        for (v, s) in row.iter_mut().zip(scale) {
            *v *= s;
        }
    }
    let sigma = mat_mul(&m, &transpose(&m));
    (r, m, sigma)
}

/// The world-space covariance `Σ` of a validated Gaussian.
fn covariance<F: Real>(g: &Inputs<F>) -> M3<F> {
    match g.shape {
        ShapeIn::QuatScale { qhat, scale, .. } => quat_scale_covariance(qhat, scale).2,
        ShapeIn::Covariance(sigma) => sigma,
    }
}

/// Projects one Gaussian into its record (`proj::LANES` values); `false` if it is culled.
// Negated comparisons are deliberate: a NaN fails every positive guard and is culled.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn project_one<F: Real>(
    scene: &Scene<'_, F>,
    cam: &CameraParams<F>,
    mode: RasterMode,
    i: usize,
    out: &mut [F],
) -> bool {
    let Some(g) = gather(scene, i) else {
        return false;
    };
    let mc = add(mat_vec(&cam.rotation, &g.mean), cam.translation);
    let z = mc[2];
    if !(z >= cam.near && z <= cam.far) {
        return false;
    }
    let sigma = covariance(&g);
    let sigma_c = mat_mul(&mat_mul(&cam.rotation, &sigma), &transpose(&cam.rotation));
    let p = persp(cam, &mc);
    let [c00, c01, c11] = jajt(&p.j, &sigma_c);
    let eps = F::c(EPS2D);
    let det_orig = c00 * c11 - c01 * c01;
    let (b00, b11) = (c00 + eps, c11 + eps);
    let det = b00 * b11 - c01 * c01;
    if !(det > F::zero()) {
        return false;
    }
    let compensation = (det_orig / det).max(F::zero()).sqrt();
    let opacity = match mode {
        RasterMode::Classic => g.opacity,
        RasterMode::Antialiased => g.opacity * compensation,
    };
    let threshold = F::c(ALPHA_THRESHOLD);
    if !(opacity >= threshold) {
        return false;
    }
    let extent = F::c(EXTENT_SIGMAS).min((F::c(2.0) * (opacity / threshold).ln()).sqrt());
    let rx = (extent * b00.sqrt()).ceil();
    let ry = (extent * b11.sqrt()).ceil();
    if !(rx > F::zero() && ry > F::zero()) {
        return false;
    }
    let mx = cam.fx * mc[0] * p.rz + cam.cx;
    let my = cam.fy * mc[1] * p.rz + cam.cy;
    let (w, h) = (F::c(cam.width as f64), F::c(cam.height as f64));
    if !(mx + rx > F::zero() && mx - rx < w && my + ry > F::zero() && my - ry < h) {
        return false;
    }
    let inv_det = F::one() / det;
    out[proj::MEAN_X] = mx;
    out[proj::MEAN_Y] = my;
    out[proj::CONIC_A] = b11 * inv_det;
    out[proj::CONIC_B] = -c01 * inv_det;
    out[proj::CONIC_C] = b00 * inv_det;
    out[proj::DEPTH] = z;
    out[proj::OPACITY] = opacity;
    out[proj::RADIUS_X] = rx;
    out[proj::RADIUS_Y] = ry;
    out[proj::COMPENSATION] = compensation;
    true
}

#[inline]
fn add<F: Real>(a: V3<F>, b: V3<F>) -> V3<F> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Projects all Gaussians: `[N, proj::LANES]` records, all zero for culled ones.
pub fn project_forward<F: Real>(
    scene: &Scene<'_, F>,
    cam: &CameraParams<F>,
    mode: RasterMode,
) -> Vec<F> {
    let n = scene.len();
    let mut out = vec![F::zero(); n * proj::LANES];
    out.par_chunks_mut(CHUNK * proj::LANES)
        .enumerate()
        .for_each(|(chunk, records)| {
            for (k, rec) in records.chunks_mut(proj::LANES).enumerate() {
                if !project_one(scene, cam, mode, chunk * CHUNK + k, rec) {
                    rec.fill(F::zero());
                }
            }
        });
    out
}

/// Whether a projected record is visible (not culled).
#[inline]
pub fn is_visible<F: Real>(rec: &[F]) -> bool {
    rec[proj::RADIUS_X] > F::zero() && rec[proj::RADIUS_Y] > F::zero()
}

/// Gradient of the loss with respect to one Gaussian's projected record (what the rasterizer
/// backward produces, summed over the Gaussian's intersections).
#[derive(Debug, Clone, Copy, Default)]
pub struct RecordGrad<F> {
    pub mean2d: [F; 2],
    /// With respect to the conic lanes `(a, b, c)` as used in `σ = ½a·dx² + b·dx·dy + ½c·dy²`.
    pub conic: [F; 3],
    pub opacity: F,
    /// With respect to the composited depth value (camera z), from the depth channel.
    pub depth: F,
}

/// Per-Gaussian input gradients written by [`project_backward`].
pub struct ProjectGrads<'a, F> {
    pub means: &'a mut [F],
    /// `[N, scene.shape.grad_lanes()]`: `∂L/∂quat` then `∂L/∂scale`, or `∂L/∂covars`.
    pub shape: &'a mut [F],
    pub opacities: &'a mut [F],
}

/// VJP of [`project_one`] for one visible Gaussian: writes `∂L/∂mean`, the shape's gradient
/// (`∂L/∂(quat, scale)` or `∂L/∂covars`) and `∂L/∂opacity`.
#[allow(clippy::needless_range_loop)]
fn project_one_backward<F: Real>(
    scene: &Scene<'_, F>,
    cam: &CameraParams<F>,
    mode: RasterMode,
    i: usize,
    rec: &[F],
    v: &RecordGrad<F>,
    out: (&mut [F], &mut [F], &mut F),
) {
    let Some(g) = gather(scene, i) else {
        return;
    };
    let (v_mean, v_shape, v_opacity) = out;
    let mc = add(mat_vec(&cam.rotation, &g.mean), cam.translation);
    let sigma = covariance(&g);
    let w = &cam.rotation;
    let sigma_c = mat_mul(&mat_mul(w, &sigma), &transpose(w));
    let p = persp(cam, &mc);
    let half = F::c(0.5);
    let two = F::c(2.0);

    // Opacity (and compensation in antialiased mode).
    let compensation = rec[proj::COMPENSATION];
    let v_comp = match mode {
        RasterMode::Classic => {
            *v_opacity = v.opacity;
            F::zero()
        }
        RasterMode::Antialiased => {
            *v_opacity = v.opacity * compensation;
            v.opacity * g.opacity
        }
    };

    // Conic = inverse of the dilated covariance B: ∂L/∂B = −A·G_A·A (full symmetric matrices).
    let (a, b, c) = (rec[proj::CONIC_A], rec[proj::CONIC_B], rec[proj::CONIC_C]);
    let ga = [
        [v.conic[0], half * v.conic[1]],
        [half * v.conic[1], v.conic[2]],
    ];
    let am = [[a, b], [b, c]];
    let mut g_cov = [[F::zero(); 2]; 2];
    for i2 in 0..2 {
        for j2 in 0..2 {
            let mut s = F::zero();
            for k in 0..2 {
                for l in 0..2 {
                    s += am[i2][k] * ga[k][l] * am[l][j2];
                }
            }
            g_cov[i2][j2] = -s;
        }
    }
    // Compensation c = sqrt(det C / det B), C = JΣcJᵀ, B = C + εI:
    // ∂c/∂C = (1/2c)·((1 − c²)·B⁻¹ − ε·det(B⁻¹)·I) (gsplat `add_blur_vjp`).
    if v_comp != F::zero() && compensation > F::zero() {
        let det_conic = a * c - b * b;
        let v_sq = v_comp * half / compensation;
        let one_minus = F::one() - compensation * compensation;
        let eps = F::c(EPS2D);
        g_cov[0][0] += v_sq * (one_minus * a - eps * det_conic);
        g_cov[0][1] += v_sq * one_minus * b;
        g_cov[1][0] += v_sq * one_minus * b;
        g_cov[1][1] += v_sq * (one_minus * c - eps * det_conic);
    }

    // Σ2D = J Σc Jᵀ: G_Σc = Jᵀ G J, G_J = 2 G J Σc.
    let j = &p.j;
    let mut g_sigma_c = [[F::zero(); 3]; 3];
    for i3 in 0..3 {
        for j3 in 0..3 {
            let mut s = F::zero();
            for k in 0..2 {
                for l in 0..2 {
                    s += j[k][i3] * g_cov[k][l] * j[l][j3];
                }
            }
            g_sigma_c[i3][j3] = s;
        }
    }
    let mut g_j = [[F::zero(); 3]; 2];
    for r2 in 0..2 {
        for c3 in 0..3 {
            let mut s = F::zero();
            for k in 0..2 {
                for l in 0..3 {
                    s += g_cov[r2][k] * j[k][l] * sigma_c[l][c3];
                }
            }
            g_j[r2][c3] = two * s;
        }
    }

    // Camera-space mean: from the projected centre, the Jacobian and the depth channel.
    let [x, y, _] = mc;
    let rz = p.rz;
    let rz2 = rz * rz;
    let rz3 = rz2 * rz;
    let (fx, fy) = (cam.fx, cam.fy);
    let mut v_mc = [
        fx * rz * v.mean2d[0],
        fy * rz * v.mean2d[1],
        -(fx * x * v.mean2d[0] + fy * y * v.mean2d[1]) * rz2 + v.depth,
    ];
    if p.x_clamped {
        v_mc[2] += -fx * rz3 * g_j[0][2] * p.tx;
    } else {
        v_mc[0] += -fx * rz2 * g_j[0][2];
    }
    if p.y_clamped {
        v_mc[2] += -fy * rz3 * g_j[1][2] * p.ty;
    } else {
        v_mc[1] += -fy * rz2 * g_j[1][2];
    }
    v_mc[2] += -fx * rz2 * g_j[0][0] - fy * rz2 * g_j[1][1]
        + two * fx * p.tx * rz3 * g_j[0][2]
        + two * fy * p.ty * rz3 * g_j[1][2];
    let vm = mat_vec(&transpose(w), &v_mc);
    v_mean.copy_from_slice(&vm);

    // Σc = W Σ Wᵀ → G_Σ = Wᵀ G_Σc W.
    let g_sigma = mat_mul(&mat_mul(&transpose(w), &g_sigma_c), w);
    match g.shape {
        ShapeIn::Covariance(_) => {
            // Each off-diagonal input stands for both Σᵢⱼ and Σⱼᵢ.
            let gs = &g_sigma;
            let v = [
                gs[0][0],
                gs[0][1] + gs[1][0],
                gs[0][2] + gs[2][0],
                gs[1][1],
                gs[1][2] + gs[2][1],
                gs[2][2],
            ];
            v_shape.copy_from_slice(&v);
        }
        ShapeIn::QuatScale { qhat, qnorm, scale } => {
            // Σ = M Mᵀ → G_M = 2 G_Σ M; M = R diag(s).
            let (r, m, _) = quat_scale_covariance(qhat, scale);
            let g_m = mat_mul(&g_sigma, &m);
            let mut g_r = [[F::zero(); 3]; 3];
            let mut vs = [F::zero(); 3];
            for i3 in 0..3 {
                for j3 in 0..3 {
                    let gm = two * g_m[i3][j3];
                    g_r[i3][j3] = gm * scale[j3];
                    vs[j3] += gm * r[i3][j3];
                }
            }
            let (v_quat, v_scale) = v_shape.split_at_mut(4);
            v_scale.copy_from_slice(&vs);
            // R(q̂), q̂ = q/|q|: ∂L/∂q = (g − q̂(q̂·g))/|q|.
            let gq = quat_to_rotmat_vjp(qhat, &g_r);
            let dot = gq[0] * qhat[0] + gq[1] * qhat[1] + gq[2] * qhat[2] + gq[3] * qhat[3];
            for k in 0..4 {
                v_quat[k] = (gq[k] - qhat[k] * dot) / qnorm;
            }
        }
    }
}

/// VJP of [`project_forward`]: per-Gaussian record gradients to input gradients (culled
/// Gaussians get zeros). Parallel over Gaussians; each writes only its own rows.
pub fn project_backward<F: Real>(
    scene: &Scene<'_, F>,
    cam: &CameraParams<F>,
    mode: RasterMode,
    projected: &[F],
    record_grads: &[RecordGrad<F>],
    out: ProjectGrads<'_, F>,
) {
    let ProjectGrads {
        means,
        shape,
        opacities,
    } = out;
    let k_shape = scene.shape.grad_lanes();
    means
        .par_chunks_mut(3 * CHUNK)
        .zip(shape.par_chunks_mut(k_shape * CHUNK))
        .zip(opacities.par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(chunk, ((vm, vs), vo))| {
            for k in 0..vo.len() {
                let i = chunk * CHUNK + k;
                let rec = &projected[i * proj::LANES..(i + 1) * proj::LANES];
                if !is_visible(rec) {
                    continue;
                }
                project_one_backward(
                    scene,
                    cam,
                    mode,
                    i,
                    rec,
                    &record_grads[i],
                    (
                        &mut vm[3 * k..3 * k + 3],
                        &mut vs[k_shape * k..k_shape * (k + 1)],
                        &mut vo[k],
                    ),
                );
            }
        });
}
