//! The Gaussian rasterizer's kernels (gsplat 1.5.3 "classic"; see the crate doc for the stage
//! table). All buffers are flat row-major `f32`/`u32` slices. Each kernel's doc gives the
//! equation it implements; the CPU twin of each stage is named in brackets.

use burn::cubecl;
use burn::cubecl::prelude::*;

/// Layout of the per-launch parameter buffer (`[params::LEN]` f32): the camera, then the
/// rasterizer's constants as the host read them from `pica::splat::constants`.
pub mod params {
    /// World-to-camera rotation, 9 values row-major.
    pub const ROTATION: usize = 0;
    /// World-to-camera translation, 3 values.
    pub const TRANSLATION: usize = 9;
    pub const FX: usize = 12;
    pub const FY: usize = 13;
    pub const CX: usize = 14;
    pub const CY: usize = 15;
    pub const WIDTH: usize = 16;
    pub const HEIGHT: usize = 17;
    pub const NEAR: usize = 18;
    pub const FAR: usize = 19;
    pub const EPS2D: usize = 20;
    pub const EXTENT_SIGMAS: usize = 21;
    pub const FOV_CLAMP_MARGIN: usize = 22;
    pub const ALPHA_THRESHOLD: usize = 23;
    pub const MAX_ALPHA: usize = 24;
    pub const TRANSMITTANCE_THRESHOLD: usize = 25;
    /// 1 for the antialiased mode (opacity × compensation), 0 for classic.
    pub const ANTIALIASED: usize = 26;
    /// Number of values.
    pub const LEN: usize = 27;
}

/// Lanes of the per-Gaussian gradient buffer the backward rasterizer accumulates into with f32
/// atomics (`[N, vgrad::LANES]`): ∂L/∂ of the projected record's centre, conic, opacity and
/// depth. (The feature gradients go to their own `[N, C]` buffer.)
pub mod vgrad {
    pub const MEAN_X: usize = 0;
    pub const MEAN_Y: usize = 1;
    pub const CONIC_A: usize = 2;
    pub const CONIC_B: usize = 3;
    pub const CONIC_C: usize = 4;
    pub const OPACITY: usize = 5;
    pub const DEPTH: usize = 6;
    pub const LANES: usize = 7;
}

/// Lanes of one shared-memory geometry record in the rasterizer (a batch of the tile's
/// Gaussians): centre, conic, opacity, depth.
const SM_LANES: usize = 7;

/// Sentinel tile id of the sort's padding keys (sorts after every real tile).
pub const PAD_TILE: u32 = u32::MAX;

/// Lane indices of the projected record (`[N, lanes]`), passed at compile time from
/// `pica::splat::constants::proj` so the kernels and the CPU path share one layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ProjLayout {
    pub mean_x: usize,
    pub mean_y: usize,
    pub conic_a: usize,
    pub conic_b: usize,
    pub conic_c: usize,
    pub depth: usize,
    pub opacity: usize,
    pub radius_x: usize,
    pub radius_y: usize,
    pub compensation: usize,
    pub lanes: usize,
}

#[cube]
fn finite(x: f32) -> bool {
    !(x.is_nan() || x.is_inf())
}

/// `v` clamped to `[lo, hi]`.
#[cube]
fn clampf(v: f32, lo: f32, hi: f32) -> f32 {
    v.max(lo).min(hi)
}

/// `aᵀ G b` for 2-vectors `a = (a0, a1)`, `b = (b0, b1)` and a 2×2 `G`.
#[cube]
#[allow(clippy::too_many_arguments)]
fn quad2(a0: f32, a1: f32, g00: f32, g01: f32, g10: f32, g11: f32, b0: f32, b1: f32) -> f32 {
    a0 * (g00 * b0 + g01 * b1) + a1 * (g10 * b0 + g11 * b1)
}

/// Stage 1 [`cpu::project::project_forward`]: per Gaussian `i`, `q̂ = q/|q|`,
/// `Σ = R(q̂)·diag(s)²·R(q̂)ᵀ`, `μc = Wμ + t`, `Σc = WΣWᵀ`, the clamped perspective Jacobian
/// `J`, `Σ2D = JΣcJᵀ + ε·I`, and the record `(mean2d, conic = Σ2D⁻¹, z, opacity, radii,
/// compensation)`; zeros if culled (non-finite input, scale ≤ 0, zero quaternion, z outside
/// `[near, far]`, `det Σ2D ≤ 0`, opacity < α threshold, off-screen box). Also writes the
/// covered tile rectangle `[x0, x1) × [y0, y1)` (`rects[i] = (x0, x1, y0, y1)`) and its tile
/// count.
/// Shared by the projection forward and its backward (which recomputes instead of storing):
/// `R(w,x,y,z)` of a unit quaternion (row-major), `M = R·diag(s)` and `Σ = M·Mᵀ`.
#[cube]
#[allow(clippy::too_many_arguments)]
fn gaussian_covariance(
    w: f32,
    x: f32,
    y: f32,
    z: f32,
    scale: &Array<f32>,
    r: &mut Array<f32>,
    m: &mut Array<f32>,
    sigma: &mut Array<f32>,
) {
    r[0] = 1.0f32 - 2.0f32 * (y * y + z * z);
    r[1] = 2.0f32 * (x * y - w * z);
    r[2] = 2.0f32 * (x * z + w * y);
    r[3] = 2.0f32 * (x * y + w * z);
    r[4] = 1.0f32 - 2.0f32 * (x * x + z * z);
    r[5] = 2.0f32 * (y * z - w * x);
    r[6] = 2.0f32 * (x * z - w * y);
    r[7] = 2.0f32 * (y * z + w * x);
    r[8] = 1.0f32 - 2.0f32 * (x * x + y * y);
    #[unroll]
    for a in 0..3usize {
        #[unroll]
        for b in 0..3usize {
            m[a * 3 + b] = r[a * 3 + b] * scale[b];
        }
    }
    #[unroll]
    for a in 0..3usize {
        #[unroll]
        for b in 0..3usize {
            sigma[a * 3 + b] =
                m[a * 3] * m[b * 3] + m[a * 3 + 1] * m[b * 3 + 1] + m[a * 3 + 2] * m[b * 3 + 2];
        }
    }
}

/// The camera rotation `W` (row-major, from the parameter buffer) and the camera-space mean
/// `W·μ + t`.
#[cube]
fn camera_space_mean(params: &[f32], mean: &Array<f32>, wr: &mut Array<f32>, mc: &mut Array<f32>) {
    #[unroll]
    for k in 0..9usize {
        wr[k] = params[params::ROTATION + k];
    }
    #[unroll]
    for a in 0..3usize {
        mc[a] = wr[a * 3] * mean[0]
            + wr[a * 3 + 1] * mean[1]
            + wr[a * 3 + 2] * mean[2]
            + params[params::TRANSLATION + a];
    }
}

/// Reads Gaussian `i`'s covariance `[xx, xy, xz, yy, yz, zz]` into the symmetric 3×3 `sigma`;
/// `false` unless every entry is finite and `Σ` is positive definite (Sylvester's criterion).
#[cube]
fn read_covariance(covars: &[f32], i: usize, sigma: &mut Array<f32>) -> bool {
    let xx = covars[i * 6];
    let xy = covars[i * 6 + 1];
    let xz = covars[i * 6 + 2];
    let yy = covars[i * 6 + 3];
    let yz = covars[i * 6 + 4];
    let zz = covars[i * 6 + 5];
    sigma[0] = xx;
    sigma[1] = xy;
    sigma[2] = xz;
    sigma[3] = xy;
    sigma[4] = yy;
    sigma[5] = yz;
    sigma[6] = xz;
    sigma[7] = yz;
    sigma[8] = zz;
    let minor2 = xx * yy - xy * xy;
    let det = xx * (yy * zz - yz * yz) - xy * (xy * zz - yz * xz) + xz * (xy * yz - yy * xz);
    finite(xx)
        && finite(xy)
        && finite(xz)
        && finite(yy)
        && finite(yz)
        && finite(zz)
        && xx > 0.0f32
        && minor2 > 0.0f32
        && det > 0.0f32
}

#[cube(launch)]
#[allow(clippy::too_many_arguments)]
pub fn project_forward(
    means: &[f32],
    quats: &[f32],
    scales: &[f32],
    covars: &[f32],
    opacities: &[f32],
    features: &[f32],
    params: &[f32],
    projected: &mut [f32],
    rects: &mut [u32],
    tile_counts: &mut [u32],
    num_gaussians: u32,
    channels: u32,
    tiles_x: u32,
    tiles_y: u32,
    #[comptime] layout: ProjLayout,
    #[comptime] tile_size: u32,
    #[comptime] covariance_input: bool,
) {
    let i = ABSOLUTE_POS;
    if i >= num_gaussians as usize {
        terminate!();
    }
    let lanes = comptime!(layout.lanes);
    #[unroll]
    for l in 0..lanes {
        projected[i * lanes + l] = 0.0f32;
    }
    #[unroll]
    for l in 0..4usize {
        rects[i * 4 + l] = 0u32;
    }
    tile_counts[i] = 0u32;

    let mut mean = Array::<f32>::new(3usize);
    let mut ok = true;
    #[unroll]
    for k in 0..3usize {
        mean[k] = means[i * 3 + k];
        if !finite(mean[k]) {
            ok = false;
        }
    }
    let opacity_in = opacities[i];
    if !finite(opacity_in) {
        ok = false;
    }
    let c_count = channels as usize;
    for c in 0..c_count {
        if !finite(features[i * c_count + c]) {
            ok = false;
        }
    }
    let mut sigma = Array::<f32>::new(9usize);
    if covariance_input {
        // Σ as given; culled unless positive definite (every leading minor > 0).
        if !read_covariance(covars, i, &mut sigma) {
            ok = false;
        }
    } else {
        let mut scale = Array::<f32>::new(3usize);
        #[unroll]
        for k in 0..3usize {
            scale[k] = scales[i * 3 + k];
            if !finite(scale[k]) || !(scale[k] > 0.0f32) {
                ok = false;
            }
        }
        let qw = quats[i * 4];
        let qx = quats[i * 4 + 1];
        let qy = quats[i * 4 + 2];
        let qz = quats[i * 4 + 3];
        let qnorm = (qw * qw + qx * qx + qy * qy + qz * qz).sqrt();
        if !finite(qnorm) || !(qnorm > 0.0f32) {
            ok = false;
        }
        // R(q̂), M = R·diag(s), Σ = M·Mᵀ.
        let inv = 1.0f32 / qnorm;
        let mut r = Array::<f32>::new(9usize);
        let mut m = Array::<f32>::new(9usize);
        gaussian_covariance(
            qw * inv,
            qx * inv,
            qy * inv,
            qz * inv,
            &scale,
            &mut r,
            &mut m,
            &mut sigma,
        );
    }
    if !ok {
        terminate!();
    }

    // Camera space.
    let mut wr = Array::<f32>::new(9usize);
    let mut mc = Array::<f32>::new(3usize);
    camera_space_mean(params, &mean, &mut wr, &mut mc);
    let depth = mc[2];
    if !(depth >= params[params::NEAR] && depth <= params[params::FAR]) {
        terminate!();
    }
    let mut ws = Array::<f32>::new(9usize);
    #[unroll]
    for a in 0..3usize {
        #[unroll]
        for b in 0..3usize {
            ws[a * 3 + b] =
                wr[a * 3] * sigma[b] + wr[a * 3 + 1] * sigma[3 + b] + wr[a * 3 + 2] * sigma[6 + b];
        }
    }
    let mut sc = Array::<f32>::new(9usize);
    #[unroll]
    for a in 0..3usize {
        #[unroll]
        for b in 0..3usize {
            sc[a * 3 + b] = ws[a * 3] * wr[b * 3]
                + ws[a * 3 + 1] * wr[b * 3 + 1]
                + ws[a * 3 + 2] * wr[b * 3 + 2];
        }
    }

    // Clamped perspective Jacobian.
    let fx = params[params::FX];
    let fy = params[params::FY];
    let cx = params[params::CX];
    let cy = params[params::CY];
    let width = params[params::WIDTH];
    let height = params[params::HEIGHT];
    let margin = params[params::FOV_CLAMP_MARGIN];
    let tan_fovx = 0.5f32 * width / fx;
    let tan_fovy = 0.5f32 * height / fy;
    let lim_x_pos = (width - cx) / fx + margin * tan_fovx;
    let lim_x_neg = cx / fx + margin * tan_fovx;
    let lim_y_pos = (height - cy) / fy + margin * tan_fovy;
    let lim_y_neg = cy / fy + margin * tan_fovy;
    let rz = 1.0f32 / depth;
    let tx = depth * clampf(mc[0] * rz, -lim_x_neg, lim_x_pos);
    let ty = depth * clampf(mc[1] * rz, -lim_y_neg, lim_y_pos);
    let rz2 = rz * rz;
    let j00 = fx * rz;
    let j02 = -fx * tx * rz2;
    let j11 = fy * rz;
    let j12 = -fy * ty * rz2;
    let c00 = j00 * j00 * sc[0] + 2.0f32 * j00 * j02 * sc[2] + j02 * j02 * sc[8];
    let c01 = j00 * j11 * sc[1] + j00 * j12 * sc[2] + j02 * j11 * sc[7] + j02 * j12 * sc[8];
    let c11 = j11 * j11 * sc[4] + 2.0f32 * j11 * j12 * sc[5] + j12 * j12 * sc[8];

    // Dilation, conic, compensation, opacity cut.
    let eps = params[params::EPS2D];
    let det_orig = c00 * c11 - c01 * c01;
    let b00 = c00 + eps;
    let b11 = c11 + eps;
    let det = b00 * b11 - c01 * c01;
    if !(det > 0.0f32) {
        terminate!();
    }
    let compensation = (det_orig / det).max(0.0f32).sqrt();
    let mut opacity = opacity_in;
    if params[params::ANTIALIASED] > 0.5f32 {
        opacity = opacity_in * compensation;
    }
    let threshold = params[params::ALPHA_THRESHOLD];
    if !(opacity >= threshold) {
        terminate!();
    }
    let extent = params[params::EXTENT_SIGMAS].min((2.0f32 * (opacity / threshold).ln()).sqrt());
    let rx = (extent * b00.sqrt()).ceil();
    let ry = (extent * b11.sqrt()).ceil();
    if !(rx > 0.0f32 && ry > 0.0f32) {
        terminate!();
    }
    let mx = fx * mc[0] * rz + cx;
    let my = fy * mc[1] * rz + cy;
    if !(mx + rx > 0.0f32 && mx - rx < width && my + ry > 0.0f32 && my - ry < height) {
        terminate!();
    }
    let inv_det = 1.0f32 / det;
    let base = i * lanes;
    projected[base + comptime!(layout.mean_x)] = mx;
    projected[base + comptime!(layout.mean_y)] = my;
    projected[base + comptime!(layout.conic_a)] = b11 * inv_det;
    projected[base + comptime!(layout.conic_b)] = -c01 * inv_det;
    projected[base + comptime!(layout.conic_c)] = b00 * inv_det;
    projected[base + comptime!(layout.depth)] = depth;
    projected[base + comptime!(layout.opacity)] = opacity;
    projected[base + comptime!(layout.radius_x)] = rx;
    projected[base + comptime!(layout.radius_y)] = ry;
    projected[base + comptime!(layout.compensation)] = compensation;

    // Tile rectangle [floor((m − r)/T), ceil((m + r)/T)) clamped to the grid [cpu::bins::tile_rect].
    let ts = f32::cast_from(tile_size);
    let txf = f32::cast_from(tiles_x);
    let tyf = f32::cast_from(tiles_y);
    let x0 = u32::cast_from(clampf(((mx - rx) / ts).floor(), 0.0f32, txf));
    let x1 = u32::cast_from(clampf(((mx + rx) / ts).ceil(), 0.0f32, txf));
    let y0 = u32::cast_from(clampf(((my - ry) / ts).floor(), 0.0f32, tyf));
    let y1 = u32::cast_from(clampf(((my + ry) / ts).ceil(), 0.0f32, tyf));
    rects[i * 4] = x0;
    rects[i * 4 + 1] = x1;
    rects[i * 4 + 2] = y0;
    rects[i * 4 + 3] = y1;
    tile_counts[i] = (x1 - x0) * (y1 - y0);
}

/// Exclusive prefix sum `offsets[i] = Σ_{j<i} counts[j]`, `offsets[n] = total[0] = Σ counts`,
/// in one cube of 256 units: each unit sums a contiguous chunk, a Hillis–Steele scan over the
/// 256 chunk sums in shared memory, then each unit writes its chunk.
#[cube(launch)]
pub fn exclusive_scan(counts: &[u32], offsets: &mut [u32], total: &mut [u32], n: u32) {
    let mut sums = Shared::<[u32]>::new_slice(256usize);
    let tid = UNIT_POS as usize;
    let n = n as usize;
    let chunk = (n + 255) / 256;
    let mut start = tid * chunk;
    if start > n {
        start = n;
    }
    let mut end = start + chunk;
    if end > n {
        end = n;
    }
    let mut s = 0u32;
    for i in start..end {
        s += counts[i];
    }
    sums[tid] = s;
    sync_cube();
    let mut offset = 1usize;
    while offset < 256usize {
        let mut v = sums[tid];
        if tid >= offset {
            v += sums[tid - offset];
        }
        sync_cube();
        sums[tid] = v;
        sync_cube();
        offset *= 2usize;
    }
    let mut run = 0u32;
    if tid > 0 {
        run = sums[tid - 1];
    }
    for i in start..end {
        offsets[i] = run;
        run += counts[i];
    }
    if tid == 255 {
        offsets[n] = sums[255];
        total[0] = sums[255];
    }
}

/// Writes Gaussian `i`'s intersection keys `(tile, depth, i)` at `offsets[i]..offsets[i+1]`,
/// row-major over its tile rectangle [the key gsplat's `isect_tiles` builds].
#[cube(launch)]
#[allow(clippy::too_many_arguments)]
pub fn emit_intersections(
    rects: &[u32],
    offsets: &[u32],
    projected: &[f32],
    key_tile: &mut [u32],
    key_depth: &mut [f32],
    key_gid: &mut [u32],
    num_gaussians: u32,
    tiles_x: u32,
    #[comptime] layout: ProjLayout,
) {
    let i = ABSOLUTE_POS;
    if i >= num_gaussians as usize {
        terminate!();
    }
    let depth = projected[i * comptime!(layout.lanes) + comptime!(layout.depth)];
    let mut o = offsets[i] as usize;
    let x0 = rects[i * 4];
    let x1 = rects[i * 4 + 1];
    let y0 = rects[i * 4 + 2];
    let y1 = rects[i * 4 + 3];
    for ty in y0..y1 {
        for tx in x0..x1 {
            key_tile[o] = ty * tiles_x + tx;
            key_depth[o] = depth;
            key_gid[o] = i as u32;
            o += 1;
        }
    }
}

/// Fills the sort's padding slots `[m, len)` with keys that sort last.
#[cube(launch)]
pub fn fill_key_padding(
    key_tile: &mut [u32],
    key_depth: &mut [f32],
    key_gid: &mut [u32],
    m: u32,
    len: u32,
) {
    let i = ABSOLUTE_POS + m as usize;
    if i >= len as usize {
        terminate!();
    }
    key_tile[i] = PAD_TILE;
    key_depth[i] = 0.0f32;
    key_gid[i] = PAD_TILE;
}

/// One compare-exchange pass `(k, j)` of a bitonic sort of `len` (a power of two) keys,
/// ascending in `(tile, depth, gid)` — the order of gsplat's stable radix sort of
/// `tile << 32 | depth` over index order. The host runs `k = 2, 4, …, len` and
/// `j = k/2, …, 1`: `log₂len·(log₂len+1)/2` passes of `len/2` exchanges.
#[cube(launch)]
pub fn bitonic_step(
    key_tile: &mut [u32],
    key_depth: &mut [f32],
    key_gid: &mut [u32],
    k: u32,
    j: u32,
    len: u32,
) {
    let i = ABSOLUTE_POS as u32;
    if i >= len {
        terminate!();
    }
    let l = i ^ j;
    if l > i {
        let iu = i as usize;
        let lu = l as usize;
        let ti = key_tile[iu];
        let tl = key_tile[lu];
        let di = key_depth[iu];
        let dl = key_depth[lu];
        let gi = key_gid[iu];
        let gl = key_gid[lu];
        let greater = ti > tl || (ti == tl && (di > dl || (di == dl && gi > gl)));
        let ascending = (i & k) == 0u32;
        if greater == ascending {
            key_tile[iu] = tl;
            key_tile[lu] = ti;
            key_depth[iu] = dl;
            key_depth[lu] = di;
            key_gid[iu] = gl;
            key_gid[lu] = gi;
        }
    }
}

/// `tile_offsets[t]` = first sorted intersection with tile ≥ `t` (binary search), for
/// `t ∈ [0, tiles]`; so tile `t` owns `[tile_offsets[t], tile_offsets[t+1])`. Also copies the
/// sorted Gaussian ids into the exact-length `gid_from_isect`.
#[cube(launch)]
pub fn tile_ranges(
    key_tile: &[u32],
    key_gid: &[u32],
    tile_offsets: &mut [u32],
    gid_from_isect: &mut [u32],
    m: u32,
    tiles: u32,
) {
    let t = ABSOLUTE_POS as u32;
    if t < m {
        gid_from_isect[t as usize] = key_gid[t as usize];
    }
    if t <= tiles {
        let mut lo = 0u32;
        let mut hi = m;
        while lo < hi {
            let mid = (lo + hi) / 2u32;
            if key_tile[mid as usize] < t {
                lo = mid + 1u32;
            } else {
                hi = mid;
            }
        }
        tile_offsets[t as usize] = lo;
    }
}

/// Stage 3 [`cpu::raster::rasterize_forward`]: one 16×16 cube per tile, one unit per pixel,
/// the tile's Gaussians streamed front to back through shared memory in batches of 256. Pixel
/// `(x, y)` samples `p = (x + ½, y + ½)`; `d = m − p`, `σ = ½(a·dx² + c·dy²) + b·dx·dy`,
/// `α = min(MAX_ALPHA, o·e^{−σ})`; skip if `σ < 0` or `α < α_min`; stop (excluding it) when
/// `T(1 − α) ≤ T_min`; else `C += f·α·T`, `T ← T(1 − α)`. Then `C += T·bg`, alpha `= 1 − T`.
/// The cube stops early when every pixel is done. Writes `rendered [H, W, C + depth + 1]`,
/// `final_t` and `pixel_ends` (one past the tile-local index of the last contribution).
#[cube(launch)]
#[allow(clippy::too_many_arguments)]
pub fn rasterize_forward(
    projected: &[f32],
    features: &[f32],
    background: &[f32],
    gids: &[u32],
    tile_offsets: &[u32],
    params: &[f32],
    rendered: &mut [f32],
    final_t: &mut [f32],
    pixel_ends: &mut [u32],
    channels: u32,
    width: u32,
    height: u32,
    tiles_x: u32,
    #[comptime] layout: ProjLayout,
    #[comptime] tile_size: u32,
    #[comptime] with_depth: bool,
) {
    let block = comptime!((tile_size * tile_size) as usize);
    let lanes = comptime!(layout.lanes);
    let tid = UNIT_POS as usize;
    let tile_id = (CUBE_POS_Y * tiles_x + CUBE_POS_X) as usize;
    let px = CUBE_POS_X * tile_size + UNIT_POS_X;
    let py = CUBE_POS_Y * tile_size + UNIT_POS_Y;
    let inside = px < width && py < height;

    let mut range = Shared::<[u32]>::new_slice(2usize);
    let done_count = Shared::<[Atomic<u32>]>::new_slice(1usize);
    let mut sm_gid = Shared::<[u32]>::new_slice(block);
    let mut sm_geom = Shared::<[f32]>::new_slice(comptime!(block * SM_LANES));
    if tid == 0 {
        range[0] = tile_offsets[tile_id];
        range[1] = tile_offsets[tile_id + 1];
        done_count[0].store(0u32);
    }
    let start = workgroup_uniform_load(&range[0]) as usize;
    let end = workgroup_uniform_load(&range[1]) as usize;

    let max_alpha = params[params::MAX_ALPHA];
    let alpha_min = params[params::ALPHA_THRESHOLD];
    let t_min = params[params::TRANSMITTANCE_THRESHOLD];
    let c_count = channels as usize;
    let depth_lanes = comptime!(if with_depth { 1usize } else { 0usize });
    // Output layout (pica::splat::cpu::OutputLayout): features interleaved [H·W, C], then the
    // depth plane [H·W] if enabled, then the alpha plane [H·W].
    let npix = (width * height) as usize;
    let alpha_plane = npix * (c_count + depth_lanes);
    let pix = (py * width + px) as usize;
    if inside {
        for c in 0..c_count {
            rendered[pix * c_count + c] = 0.0f32;
        }
        if with_depth {
            rendered[npix * c_count + pix] = 0.0f32;
        }
    }
    let pxf = f32::cast_from(px) + 0.5f32;
    let pyf = f32::cast_from(py) + 0.5f32;
    let mut t = 1.0f32;
    let mut last = 0u32;
    let mut done = !inside;
    if done {
        done_count[0].fetch_add(1u32);
    }

    let count = end - start;
    let num_batches = (count + block - 1) / block;
    for b in 0..num_batches {
        let base = start + b * block;
        sync_cube();
        let idx = base + tid;
        if idx < end {
            let g = gids[idx] as usize;
            sm_gid[tid] = g as u32;
            let rec = g * lanes;
            let o = tid * SM_LANES;
            sm_geom[o] = projected[rec + comptime!(layout.mean_x)];
            sm_geom[o + 1] = projected[rec + comptime!(layout.mean_y)];
            sm_geom[o + 2] = projected[rec + comptime!(layout.conic_a)];
            sm_geom[o + 3] = projected[rec + comptime!(layout.conic_b)];
            sm_geom[o + 4] = projected[rec + comptime!(layout.conic_c)];
            sm_geom[o + 5] = projected[rec + comptime!(layout.opacity)];
            sm_geom[o + 6] = projected[rec + comptime!(layout.depth)];
        }
        sync_cube();
        if !done {
            let mut in_batch = end - base;
            if in_batch > block {
                in_batch = block;
            }
            for k in 0..in_batch {
                let o = k * SM_LANES;
                let dx = sm_geom[o] - pxf;
                let dy = sm_geom[o + 1] - pyf;
                let sigma = 0.5f32 * (sm_geom[o + 2] * dx * dx + sm_geom[o + 4] * dy * dy)
                    + sm_geom[o + 3] * dx * dy;
                let alpha = (sm_geom[o + 5] * (-sigma).exp()).min(max_alpha);
                if sigma >= 0.0f32 && alpha >= alpha_min {
                    let next_t = t * (1.0f32 - alpha);
                    if next_t <= t_min {
                        done = true;
                        done_count[0].fetch_add(1u32);
                        break;
                    }
                    let vis = alpha * t;
                    let g = sm_gid[k] as usize;
                    for c in 0..c_count {
                        rendered[pix * c_count + c] += features[g * c_count + c] * vis;
                    }
                    if with_depth {
                        rendered[npix * c_count + pix] += sm_geom[o + 6] * vis;
                    }
                    t = next_t;
                    last = (base - start + k + 1) as u32;
                }
            }
        }
        let finished = workgroup_uniform_load_atomic(&done_count[0]);
        if finished as usize >= block {
            break;
        }
    }

    if inside {
        for c in 0..c_count {
            rendered[pix * c_count + c] += t * background[c];
        }
        rendered[alpha_plane + pix] = 1.0f32 - t;
        final_t[pix] = t;
        pixel_ends[pix] = last;
    }
}

/// Stage 4 [`cpu::raster::rasterize_backward`]: one 16×16 cube per tile; each pixel walks its
/// Gaussians back to front from `pixel_ends`, recovering `T` by `T ← T/(1 − α)`, with
/// `∂L/∂α = Σ_c (f_c·T − S_c/(1 − α))·v_c + T_final/(1 − α)·(v_alpha − bg·v)` where `S_c` is the
/// colour already composited behind (kept per pixel in `scratch`), `∂L/∂f_c += α·T·v_c`, and
/// (when `o·e^{−σ}` is not clamped) `∂L/∂σ = −o·e^{−σ}·∂L/∂α` onto the conic and centre,
/// `∂L/∂o = e^{−σ}·∂L/∂α`. Per-Gaussian sums are f32 atomic adds into `v_geom [N, vgrad::LANES]`
/// and `v_features [N, C]` (summation order, hence the last bits, varies between runs).
#[cube(launch)]
#[allow(clippy::too_many_arguments)]
pub fn rasterize_backward(
    projected: &[f32],
    features: &[f32],
    background: &[f32],
    gids: &[u32],
    tile_offsets: &[u32],
    params: &[f32],
    final_t: &[f32],
    pixel_ends: &[u32],
    v_rendered: &[f32],
    scratch: &mut [f32],
    v_geom: &[Atomic<f32>],
    v_features: &[Atomic<f32>],
    channels: u32,
    width: u32,
    height: u32,
    tiles_x: u32,
    #[comptime] layout: ProjLayout,
    #[comptime] tile_size: u32,
    #[comptime] with_depth: bool,
) {
    let block = comptime!((tile_size * tile_size) as usize);
    let lanes = comptime!(layout.lanes);
    let tid = UNIT_POS as usize;
    let tile_id = (CUBE_POS_Y * tiles_x + CUBE_POS_X) as usize;
    let px = CUBE_POS_X * tile_size + UNIT_POS_X;
    let py = CUBE_POS_Y * tile_size + UNIT_POS_Y;
    let inside = px < width && py < height;

    let mut range = Shared::<[u32]>::new_slice(1usize);
    let max_end = Shared::<[Atomic<u32>]>::new_slice(1usize);
    let mut sm_gid = Shared::<[u32]>::new_slice(block);
    let mut sm_geom = Shared::<[f32]>::new_slice(comptime!(block * SM_LANES));
    if tid == 0 {
        range[0] = tile_offsets[tile_id];
        max_end[0].store(0u32);
    }
    let start = workgroup_uniform_load(&range[0]) as usize;

    let max_alpha = params[params::MAX_ALPHA];
    let alpha_min = params[params::ALPHA_THRESHOLD];
    let c_count = channels as usize;
    let depth_lanes = comptime!(if with_depth { 1usize } else { 0usize });
    let ch = c_count + depth_lanes;
    // Gradient of the output, in the forward's layout (features [H·W, C], depth plane, alpha plane).
    let npix = (width * height) as usize;
    let pix = (py * width + px) as usize;

    let mut end_k = 0u32;
    let mut t_final = 1.0f32;
    let mut v_alpha_pix = 0.0f32;
    let mut bg_dot = 0.0f32;
    if inside {
        end_k = pixel_ends[pix];
        t_final = final_t[pix];
        v_alpha_pix = v_rendered[npix * ch + pix];
        for c in 0..c_count {
            bg_dot += background[c] * v_rendered[pix * c_count + c];
        }
        for c in 0..ch {
            scratch[pix * ch + c] = 0.0f32;
        }
    }
    max_end[0].fetch_max(end_k);
    let count = workgroup_uniform_load_atomic(&max_end[0]) as usize;

    let pxf = f32::cast_from(px) + 0.5f32;
    let pyf = f32::cast_from(py) + 0.5f32;
    let mut t = t_final;
    let num_batches = (count + block - 1) / block;
    for b in 0..num_batches {
        let batch_end = count - b * block;
        let mut batch_start = 0usize;
        if batch_end > block {
            batch_start = batch_end - block;
        }
        sync_cube();
        if batch_start + tid < batch_end {
            let g = gids[start + batch_start + tid] as usize;
            sm_gid[tid] = g as u32;
            let rec = g * lanes;
            let o = tid * SM_LANES;
            sm_geom[o] = projected[rec + comptime!(layout.mean_x)];
            sm_geom[o + 1] = projected[rec + comptime!(layout.mean_y)];
            sm_geom[o + 2] = projected[rec + comptime!(layout.conic_a)];
            sm_geom[o + 3] = projected[rec + comptime!(layout.conic_b)];
            sm_geom[o + 4] = projected[rec + comptime!(layout.conic_c)];
            sm_geom[o + 5] = projected[rec + comptime!(layout.opacity)];
            sm_geom[o + 6] = projected[rec + comptime!(layout.depth)];
        }
        sync_cube();
        if inside {
            let n_in = batch_end - batch_start;
            for kk in 0..n_in {
                let k = batch_end - 1 - kk;
                if (k as u32) < end_k {
                    let local = k - batch_start;
                    let o = local * SM_LANES;
                    let dx = sm_geom[o] - pxf;
                    let dy = sm_geom[o + 1] - pyf;
                    let ca = sm_geom[o + 2];
                    let cb = sm_geom[o + 3];
                    let cc = sm_geom[o + 4];
                    let opac = sm_geom[o + 5];
                    let sigma = 0.5f32 * (ca * dx * dx + cc * dy * dy) + cb * dx * dy;
                    let vis = (-sigma).exp();
                    let alpha = (opac * vis).min(max_alpha);
                    if sigma >= 0.0f32 && alpha >= alpha_min {
                        let ra = 1.0f32 / (1.0f32 - alpha);
                        t *= ra;
                        let fac = alpha * t;
                        let g = sm_gid[local] as usize;
                        let mut v_alpha = 0.0f32;
                        for c in 0..c_count {
                            let v_c = v_rendered[pix * c_count + c];
                            let val = features[g * c_count + c];
                            v_features[g * c_count + c].fetch_add(fac * v_c);
                            let s = pix * ch + c;
                            v_alpha += (val * t - scratch[s] * ra) * v_c;
                            scratch[s] += val * fac;
                        }
                        if with_depth {
                            let v_c = v_rendered[npix * c_count + pix];
                            let val = sm_geom[o + 6];
                            v_geom[g * vgrad::LANES + vgrad::DEPTH].fetch_add(fac * v_c);
                            let s = pix * ch + c_count;
                            v_alpha += (val * t - scratch[s] * ra) * v_c;
                            scratch[s] += val * fac;
                        }
                        v_alpha += t_final * ra * v_alpha_pix;
                        v_alpha -= t_final * ra * bg_dot;
                        if opac * vis <= max_alpha {
                            let v_sigma = -opac * vis * v_alpha;
                            let gb = g * vgrad::LANES;
                            v_geom[gb + vgrad::CONIC_A].fetch_add(0.5f32 * v_sigma * dx * dx);
                            v_geom[gb + vgrad::CONIC_B].fetch_add(v_sigma * dx * dy);
                            v_geom[gb + vgrad::CONIC_C].fetch_add(0.5f32 * v_sigma * dy * dy);
                            v_geom[gb + vgrad::MEAN_X].fetch_add(v_sigma * (ca * dx + cb * dy));
                            v_geom[gb + vgrad::MEAN_Y].fetch_add(v_sigma * (cb * dx + cc * dy));
                            v_geom[gb + vgrad::OPACITY].fetch_add(vis * v_alpha);
                        }
                    }
                }
            }
        }
    }
}

/// `∂L/∂bg_c = Σ_pixels T_final·v_c` (`v` interleaved `[H·W, stride]`, stride = the feature
/// count C): one cube of 256 units per channel `c` (`CUBE_POS_X`),
/// strided partial sums, then a shared-memory tree (fixed order: deterministic).
#[cube(launch)]
pub fn background_grad(
    final_t: &[f32],
    v_rendered: &[f32],
    v_background: &mut [f32],
    num_pixels: u32,
    stride: u32,
) {
    let mut sm = Shared::<[f32]>::new_slice(256usize);
    let c = CUBE_POS_X as usize;
    let tid = UNIT_POS as usize;
    let n = num_pixels as usize;
    let stride = stride as usize;
    let mut s = 0.0f32;
    let mut p = tid;
    while p < n {
        s += final_t[p] * v_rendered[p * stride + c];
        p += 256usize;
    }
    sm[tid] = s;
    sync_cube();
    let mut half = 128usize;
    while half > 0usize {
        if tid < half {
            sm[tid] += sm[tid + half];
        }
        sync_cube();
        half /= 2usize;
    }
    if tid == 0 {
        v_background[c] = sm[0];
    }
}

/// Stage 5 [`cpu::project::project_backward`]: the vector–Jacobian product of
/// [`project_forward`] for each visible Gaussian, from the accumulated record gradients
/// `v_geom` (∂L/∂(mean2d, conic, opacity, depth)) to ∂L/∂(mean, quat, scale, opacity), and the
/// densification statistic `‖∂L/∂mean2d‖`. Culled Gaussians get zeros. Conic `A = B⁻¹`:
/// `∂L/∂B = −A·G_A·A`; compensation `c = sqrt(det C/det B)`: `∂c/∂C = (1/2c)((1 − c²)B⁻¹ −
/// ε·det(B⁻¹)·I)`; `Σ2D = JΣcJᵀ`: `G_Σc = JᵀGJ`, `G_J = 2GJΣc`; `Σc = WΣWᵀ`: `G_Σ = WᵀG_ΣcW`;
/// `Σ = MMᵀ`, `M = R·diag(s)`; `q̂ = q/|q|`: `∂L/∂q = (g − q̂(q̂·g))/|q|`.
#[cube(launch)]
#[allow(clippy::too_many_arguments)]
pub fn project_backward(
    means: &[f32],
    quats: &[f32],
    scales: &[f32],
    covars: &[f32],
    opacities: &[f32],
    params: &[f32],
    projected: &[f32],
    v_geom: &[f32],
    v_means: &mut [f32],
    v_quats: &mut [f32],
    v_scales: &mut [f32],
    v_covars: &mut [f32],
    v_opacities: &mut [f32],
    mean2d_norm: &mut [f32],
    num_gaussians: u32,
    #[comptime] layout: ProjLayout,
    #[comptime] covariance_input: bool,
) {
    let i = ABSOLUTE_POS;
    if i >= num_gaussians as usize {
        terminate!();
    }
    #[unroll]
    for k in 0..3usize {
        v_means[i * 3 + k] = 0.0f32;
    }
    if covariance_input {
        #[unroll]
        for k in 0..6usize {
            v_covars[i * 6 + k] = 0.0f32;
        }
    } else {
        #[unroll]
        for k in 0..3usize {
            v_scales[i * 3 + k] = 0.0f32;
        }
        #[unroll]
        for k in 0..4usize {
            v_quats[i * 4 + k] = 0.0f32;
        }
    }
    v_opacities[i] = 0.0f32;
    let gb = i * vgrad::LANES;
    let vmx = v_geom[gb + vgrad::MEAN_X];
    let vmy = v_geom[gb + vgrad::MEAN_Y];
    mean2d_norm[i] = (vmx * vmx + vmy * vmy).sqrt();
    let rec = i * comptime!(layout.lanes);
    if !(projected[rec + comptime!(layout.radius_x)] > 0.0f32
        && projected[rec + comptime!(layout.radius_y)] > 0.0f32)
    {
        terminate!();
    }
    let v_conic_a = v_geom[gb + vgrad::CONIC_A];
    let v_conic_b = v_geom[gb + vgrad::CONIC_B];
    let v_conic_c = v_geom[gb + vgrad::CONIC_C];
    let v_opac_rec = v_geom[gb + vgrad::OPACITY];
    let v_depth = v_geom[gb + vgrad::DEPTH];

    // Recompute the forward quantities (a visible record means the inputs were valid).
    let mut mean = Array::<f32>::new(3usize);
    let mut scale = Array::<f32>::new(3usize);
    #[unroll]
    for k in 0..3usize {
        mean[k] = means[i * 3 + k];
        scale[k] = 1.0f32;
    }
    let mut inv = 1.0f32;
    let mut w = 1.0f32;
    let mut x = 0.0f32;
    let mut y = 0.0f32;
    let mut z = 0.0f32;
    let mut r = Array::<f32>::new(9usize);
    let mut m = Array::<f32>::new(9usize);
    let mut sigma = Array::<f32>::new(9usize);
    if covariance_input {
        let _valid = read_covariance(covars, i, &mut sigma);
    } else {
        #[unroll]
        for k in 0..3usize {
            scale[k] = scales[i * 3 + k];
        }
        let qw = quats[i * 4];
        let qx = quats[i * 4 + 1];
        let qy = quats[i * 4 + 2];
        let qz = quats[i * 4 + 3];
        let qnorm = (qw * qw + qx * qx + qy * qy + qz * qz).sqrt();
        inv = 1.0f32 / qnorm;
        w = qw * inv;
        x = qx * inv;
        y = qy * inv;
        z = qz * inv;
        gaussian_covariance(w, x, y, z, &scale, &mut r, &mut m, &mut sigma);
    }
    let mut wr = Array::<f32>::new(9usize);
    let mut mc = Array::<f32>::new(3usize);
    camera_space_mean(params, &mean, &mut wr, &mut mc);
    let mut ws = Array::<f32>::new(9usize);
    #[unroll]
    for a in 0..3usize {
        #[unroll]
        for b in 0..3usize {
            ws[a * 3 + b] =
                wr[a * 3] * sigma[b] + wr[a * 3 + 1] * sigma[3 + b] + wr[a * 3 + 2] * sigma[6 + b];
        }
    }
    let mut sc = Array::<f32>::new(9usize);
    #[unroll]
    for a in 0..3usize {
        #[unroll]
        for b in 0..3usize {
            sc[a * 3 + b] = ws[a * 3] * wr[b * 3]
                + ws[a * 3 + 1] * wr[b * 3 + 1]
                + ws[a * 3 + 2] * wr[b * 3 + 2];
        }
    }
    let fx = params[params::FX];
    let fy = params[params::FY];
    let cx = params[params::CX];
    let cy = params[params::CY];
    let width = params[params::WIDTH];
    let height = params[params::HEIGHT];
    let margin = params[params::FOV_CLAMP_MARGIN];
    let tan_fovx = 0.5f32 * width / fx;
    let tan_fovy = 0.5f32 * height / fy;
    let lim_x_pos = (width - cx) / fx + margin * tan_fovx;
    let lim_x_neg = cx / fx + margin * tan_fovx;
    let lim_y_pos = (height - cy) / fy + margin * tan_fovy;
    let lim_y_neg = cy / fy + margin * tan_fovy;
    let depth = mc[2];
    let rz = 1.0f32 / depth;
    let ux = mc[0] * rz;
    let uy = mc[1] * rz;
    let x_clamped = !(ux >= -lim_x_neg && ux <= lim_x_pos);
    let y_clamped = !(uy >= -lim_y_neg && uy <= lim_y_pos);
    let tx = depth * clampf(ux, -lim_x_neg, lim_x_pos);
    let ty = depth * clampf(uy, -lim_y_neg, lim_y_pos);
    let rz2 = rz * rz;
    let rz3 = rz2 * rz;
    let j00 = fx * rz;
    let j02 = -fx * tx * rz2;
    let j11 = fy * rz;
    let j12 = -fy * ty * rz2;

    // Opacity and compensation.
    let compensation = projected[rec + comptime!(layout.compensation)];
    let opacity_in = opacities[i];
    let mut v_comp = 0.0f32;
    if params[params::ANTIALIASED] > 0.5f32 {
        v_opacities[i] = v_opac_rec * compensation;
        v_comp = v_opac_rec * opacity_in;
    } else {
        v_opacities[i] = v_opac_rec;
    }

    // G = ∂L/∂B = −A·G_A·A.
    let a = projected[rec + comptime!(layout.conic_a)];
    let b = projected[rec + comptime!(layout.conic_b)];
    let c = projected[rec + comptime!(layout.conic_c)];
    let ga00 = v_conic_a;
    let ga01 = 0.5f32 * v_conic_b;
    let ga11 = v_conic_c;
    let p00 = a * ga00 + b * ga01;
    let p01 = a * ga01 + b * ga11;
    let p10 = b * ga00 + c * ga01;
    let p11 = b * ga01 + c * ga11;
    let mut g00 = -(p00 * a + p01 * b);
    let mut g01 = -(p00 * b + p01 * c);
    let mut g10 = -(p10 * a + p11 * b);
    let mut g11 = -(p10 * b + p11 * c);
    if v_comp != 0.0f32 && compensation > 0.0f32 {
        let det_conic = a * c - b * b;
        let v_sq = v_comp * 0.5f32 / compensation;
        let one_minus = 1.0f32 - compensation * compensation;
        let eps = params[params::EPS2D];
        g00 += v_sq * (one_minus * a - eps * det_conic);
        g01 += v_sq * one_minus * b;
        g10 += v_sq * one_minus * b;
        g11 += v_sq * (one_minus * c - eps * det_conic);
    }

    // G_Σc = JᵀGJ (J's columns: (j00, 0), (0, j11), (j02, j12)).
    let mut jc0 = Array::<f32>::new(3usize);
    let mut jc1 = Array::<f32>::new(3usize);
    jc0[0] = j00;
    jc1[0] = 0.0f32;
    jc0[1] = 0.0f32;
    jc1[1] = j11;
    jc0[2] = j02;
    jc1[2] = j12;
    let mut gsc = Array::<f32>::new(9usize);
    #[unroll]
    for p in 0..3usize {
        #[unroll]
        for q in 0..3usize {
            gsc[p * 3 + q] = quad2(jc0[p], jc1[p], g00, g01, g10, g11, jc0[q], jc1[q]);
        }
    }
    // G_J = 2·G·(JΣc); only the non-zero entries of J matter.
    let mut js0 = Array::<f32>::new(3usize);
    let mut js1 = Array::<f32>::new(3usize);
    #[unroll]
    for q in 0..3usize {
        js0[q] = j00 * sc[q] + j02 * sc[6 + q];
        js1[q] = j11 * sc[3 + q] + j12 * sc[6 + q];
    }
    let gj00 = 2.0f32 * (g00 * js0[0] + g01 * js1[0]);
    let gj02 = 2.0f32 * (g00 * js0[2] + g01 * js1[2]);
    let gj11 = 2.0f32 * (g10 * js0[1] + g11 * js1[1]);
    let gj12 = 2.0f32 * (g10 * js0[2] + g11 * js1[2]);

    // Camera-space mean.
    let mut vmc = Array::<f32>::new(3usize);
    vmc[0] = fx * rz * vmx;
    vmc[1] = fy * rz * vmy;
    vmc[2] = -(fx * mc[0] * vmx + fy * mc[1] * vmy) * rz2 + v_depth;
    if x_clamped {
        vmc[2] += -fx * rz3 * gj02 * tx;
    } else {
        vmc[0] += -fx * rz2 * gj02;
    }
    if y_clamped {
        vmc[2] += -fy * rz3 * gj12 * ty;
    } else {
        vmc[1] += -fy * rz2 * gj12;
    }
    vmc[2] += -fx * rz2 * gj00 - fy * rz2 * gj11
        + 2.0f32 * fx * tx * rz3 * gj02
        + 2.0f32 * fy * ty * rz3 * gj12;
    #[unroll]
    for q in 0..3usize {
        v_means[i * 3 + q] = wr[q] * vmc[0] + wr[3 + q] * vmc[1] + wr[6 + q] * vmc[2];
    }

    // G_Σ = Wᵀ·G_Σc·W, G_M = 2·G_Σ·M.
    let mut u = Array::<f32>::new(9usize);
    #[unroll]
    for p in 0..3usize {
        #[unroll]
        for q in 0..3usize {
            u[p * 3 + q] = wr[p] * gsc[q] + wr[3 + p] * gsc[3 + q] + wr[6 + p] * gsc[6 + q];
        }
    }
    let mut gs = Array::<f32>::new(9usize);
    #[unroll]
    for p in 0..3usize {
        #[unroll]
        for q in 0..3usize {
            gs[p * 3 + q] = u[p * 3] * wr[q] + u[p * 3 + 1] * wr[3 + q] + u[p * 3 + 2] * wr[6 + q];
        }
    }
    if covariance_input {
        // Each off-diagonal input stands for both Σᵢⱼ and Σⱼᵢ.
        v_covars[i * 6] = gs[0];
        v_covars[i * 6 + 1] = gs[1] + gs[3];
        v_covars[i * 6 + 2] = gs[2] + gs[6];
        v_covars[i * 6 + 3] = gs[4];
        v_covars[i * 6 + 4] = gs[5] + gs[7];
        v_covars[i * 6 + 5] = gs[8];
    } else {
        let mut gr = Array::<f32>::new(9usize);
        let mut vs = Array::<f32>::new(3usize);
        #[unroll]
        for q in 0..3usize {
            vs[q] = 0.0f32;
        }
        #[unroll]
        for p in 0..3usize {
            #[unroll]
            for q in 0..3usize {
                let gm = 2.0f32
                    * (gs[p * 3] * m[q] + gs[p * 3 + 1] * m[3 + q] + gs[p * 3 + 2] * m[6 + q]);
                gr[p * 3 + q] = gm * scale[q];
                vs[q] += gm * r[p * 3 + q];
            }
        }
        #[unroll]
        for q in 0..3usize {
            v_scales[i * 3 + q] = vs[q];
        }

        // R(q̂) VJP (Hamilton (w, x, y, z)), then through the normalisation.
        let vw = 2.0f32 * (-z * gr[1] + y * gr[2] + z * gr[3] - x * gr[5] - y * gr[6] + x * gr[7]);
        let vx = 2.0f32 * (y * gr[1] + z * gr[2] + y * gr[3] - w * gr[5] + z * gr[6] + w * gr[7])
            - 4.0f32 * x * (gr[4] + gr[8]);
        let vy = 2.0f32 * (x * gr[1] + w * gr[2] + x * gr[3] + z * gr[5] - w * gr[6] + z * gr[7])
            - 4.0f32 * y * (gr[0] + gr[8]);
        let vz = 2.0f32 * (-w * gr[1] + x * gr[2] + w * gr[3] + y * gr[5] + x * gr[6] + y * gr[7])
            - 4.0f32 * z * (gr[0] + gr[4]);
        let dot = vw * w + vx * x + vy * y + vz * z;
        v_quats[i * 4] = (vw - w * dot) * inv;
        v_quats[i * 4 + 1] = (vx - x * dot) * inv;
        v_quats[i * 4 + 2] = (vy - y * dot) * inv;
        v_quats[i * 4 + 3] = (vz - z * dot) * inv;
    }
}
