//! Stages 3 and 4 — tile rasterization (front to back) and its backward pass (back to front),
//! gsplat 1.5.3 `rasterize_to_pixels_3dgs_{fwd,bwd}`.
//!
//! Pixel `(x, y)` samples at `(x + ½, y + ½)`. For the tile's Gaussians in depth order, with
//! `d = m − p`: `σ = ½(a·dx² + c·dy²) + b·dx·dy`, `α = min(MAX_ALPHA, o·e^{−σ})`; skip if
//! `σ < 0` or `α < ALPHA_THRESHOLD`; if `T·(1 − α) ≤ TRANSMITTANCE_THRESHOLD` the pixel is done
//! and that Gaussian is excluded; else `C += v·α·T`, `T ← T(1 − α)`. Finally the feature channels
//! get `+ T·background`, alpha is `1 − T`. The depth channel (if any) has no background.
//!
//! Layout: the rasterizer reads *packed per-intersection records in tile order* (geometry lanes
//! `isect::*` and the channel values), so one tile streams through one contiguous range. Tiles
//! run in parallel; each pixel stops early. The backward pass writes per-intersection gradient
//! records (each intersection belongs to exactly one tile, so tiles write disjoint ranges) that
//! are then reduced per Gaussian in intersection order — deterministic for any thread count.

use super::bins::{TileBins, TileGrid};
use super::real::Real;
use crate::splat::constants::{
    ALPHA_THRESHOLD, MAX_ALPHA, TILE_SIZE, TRANSMITTANCE_THRESHOLD, isect, proj,
};
use rayon::prelude::*;

/// Per-intersection records in tile order, gathered from the projected records and channels.
pub struct Packed<F> {
    /// `[M, isect::GEOM_LANES]`.
    pub geom: Vec<F>,
    /// `[M, channels]` composited values (features, then depth if enabled).
    pub values: Vec<F>,
    pub channels: usize,
}

/// Gathers [`Packed`] records; `values_of(g, out)` writes Gaussian `g`'s channel values.
pub fn pack<F: Real>(
    projected: &[F],
    bins: &TileBins,
    channels: usize,
    values_of: impl Fn(usize, &mut [F]) + Sync,
) -> Packed<F> {
    let m = bins.num_intersections();
    let mut geom = vec![F::zero(); m * isect::GEOM_LANES];
    let mut values = vec![F::zero(); m * channels];
    const CHUNK: usize = 4096;
    geom.par_chunks_mut(CHUNK * isect::GEOM_LANES)
        .zip(values.par_chunks_mut((CHUNK * channels).max(1)))
        .enumerate()
        .for_each(|(chunk, (gs, vs))| {
            let count = gs.len() / isect::GEOM_LANES;
            for k in 0..count {
                let g = bins.gid_from_isect[chunk * CHUNK + k] as usize;
                let rec = &projected[g * proj::LANES..(g + 1) * proj::LANES];
                let out = &mut gs[k * isect::GEOM_LANES..(k + 1) * isect::GEOM_LANES];
                out[isect::MEAN_X] = rec[proj::MEAN_X];
                out[isect::MEAN_Y] = rec[proj::MEAN_Y];
                out[isect::CONIC_A] = rec[proj::CONIC_A];
                out[isect::CONIC_B] = rec[proj::CONIC_B];
                out[isect::CONIC_C] = rec[proj::CONIC_C];
                out[isect::OPACITY] = rec[proj::OPACITY];
                values_of(g, &mut vs[k * channels..(k + 1) * channels]);
            }
        });
    Packed {
        geom,
        values,
        channels,
    }
}

/// Pixel rectangle of tile `t`: `(x0, y0, x1, y1)`.
#[inline]
fn tile_pixels(t: usize, grid: TileGrid, width: u32, height: u32) -> (u32, u32, u32, u32) {
    let tx = t as u32 % grid.tiles_x;
    let ty = t as u32 / grid.tiles_x;
    let x0 = tx * TILE_SIZE;
    let y0 = ty * TILE_SIZE;
    (
        x0,
        y0,
        (x0 + TILE_SIZE).min(width),
        (y0 + TILE_SIZE).min(height),
    )
}

/// `σ` and the unclamped `o·e^{−σ}` of one record at offset `(dx, dy)`.
#[inline(always)]
fn sigma_of<F: Real>(g: &[F], px: F, py: F) -> (F, F, F) {
    let dx = g[isect::MEAN_X] - px;
    let dy = g[isect::MEAN_Y] - py;
    let half = F::c(0.5);
    let sigma = half * (g[isect::CONIC_A] * dx * dx + g[isect::CONIC_C] * dy * dy)
        + g[isect::CONIC_B] * dx * dy;
    (sigma, dx, dy)
}

/// What the forward pass produces and the backward pass reads.
pub struct RasterOut<F> {
    /// `[H, W, channels + 1]`: composited channels (features with background), then alpha.
    pub rendered: Vec<F>,
    /// `[H, W]` transmittance after the last contributing Gaussian.
    pub final_t: Vec<F>,
    /// `[H, W]` one past the tile-local index of the last contributing Gaussian (0 = none).
    pub pixel_ends: Vec<u32>,
}

/// Forward rasterization of all tiles.
pub fn rasterize_forward<F: Real>(
    packed: &Packed<F>,
    bins: &TileBins,
    grid: TileGrid,
    width: u32,
    height: u32,
    background: &[F],
) -> RasterOut<F> {
    let ch = packed.channels;
    let stride = ch + 1;
    let (w, h) = (width as usize, height as usize);
    let max_alpha = F::c(MAX_ALPHA);
    let alpha_min = F::c(ALPHA_THRESHOLD);
    let t_min = F::c(TRANSMITTANCE_THRESHOLD);
    let tp = (TILE_SIZE * TILE_SIZE) as usize;

    // Each tile renders into its own small buffer; the buffers are then placed in the image.
    let tiles: Vec<(Vec<F>, Vec<F>, Vec<u32>)> = (0..grid.count())
        .into_par_iter()
        .map(|t| {
            let (x0, y0, x1, y1) = tile_pixels(t, grid, width, height);
            let range = bins.range(t);
            let geom = &packed.geom[range.start * isect::GEOM_LANES..range.end * isect::GEOM_LANES];
            let vals = &packed.values[range.start * ch..range.end * ch];
            let count = range.len();
            let mut colour = vec![F::zero(); tp * ch];
            let mut final_t = vec![F::one(); tp];
            let mut ends = vec![0u32; tp];
            let mut acc = vec![F::zero(); ch];
            for y in y0..y1 {
                let py = F::c(y as f64 + 0.5);
                for x in x0..x1 {
                    let px = F::c(x as f64 + 0.5);
                    let local = ((y - y0) * TILE_SIZE + (x - x0)) as usize;
                    acc.fill(F::zero());
                    let mut t_cur = F::one();
                    let mut end = 0u32;
                    for k in 0..count {
                        let g = &geom[k * isect::GEOM_LANES..(k + 1) * isect::GEOM_LANES];
                        let (sigma, _, _) = sigma_of(g, px, py);
                        let alpha = (g[isect::OPACITY] * (-sigma).exp()).min(max_alpha);
                        if sigma < F::zero() || alpha < alpha_min {
                            continue;
                        }
                        let next_t = t_cur * (F::one() - alpha);
                        if next_t <= t_min {
                            break;
                        }
                        let vis = alpha * t_cur;
                        for (a, v) in acc.iter_mut().zip(&vals[k * ch..(k + 1) * ch]) {
                            *a += *v * vis;
                        }
                        t_cur = next_t;
                        end = k as u32 + 1;
                    }
                    colour[local * ch..(local + 1) * ch].copy_from_slice(&acc);
                    final_t[local] = t_cur;
                    ends[local] = end;
                }
            }
            (colour, final_t, ends)
        })
        .collect();

    let mut rendered = vec![F::zero(); w * h * stride];
    let mut final_t = vec![F::one(); w * h];
    let mut pixel_ends = vec![0u32; w * h];
    for (t, (colour, tile_t, ends)) in tiles.iter().enumerate() {
        let (x0, y0, x1, y1) = tile_pixels(t, grid, width, height);
        for y in y0..y1 {
            for x in x0..x1 {
                let local = ((y - y0) * TILE_SIZE + (x - x0)) as usize;
                let pix = y as usize * w + x as usize;
                let tr = tile_t[local];
                let out = &mut rendered[pix * stride..(pix + 1) * stride];
                for c in 0..ch {
                    let bg = background.get(c).copied().unwrap_or(F::zero());
                    out[c] = colour[local * ch + c] + tr * bg;
                }
                out[ch] = F::one() - tr;
                final_t[pix] = tr;
                pixel_ends[pix] = ends[local];
            }
        }
    }
    RasterOut {
        rendered,
        final_t,
        pixel_ends,
    }
}

/// Number of lanes of a per-intersection gradient record: geometry lanes, then channels.
pub fn grad_lanes(channels: usize) -> usize {
    isect::GEOM_LANES + channels
}

/// Backward rasterization. Returns per-intersection gradient records
/// (`[M, grad_lanes(channels)]`: ∂L/∂(mean_x, mean_y, a, b, c, opacity, values…)) and
/// `∂L/∂background` (`background.len()` lanes).
#[allow(clippy::too_many_arguments)]
pub fn rasterize_backward<F: Real>(
    packed: &Packed<F>,
    bins: &TileBins,
    grid: TileGrid,
    width: u32,
    height: u32,
    background: &[F],
    final_t: &[F],
    pixel_ends: &[u32],
    v_rendered: &[F],
) -> (Vec<F>, Vec<F>) {
    let ch = packed.channels;
    let stride = ch + 1;
    let lanes = grad_lanes(ch);
    let n_bg = background.len();
    let w = width as usize;
    let max_alpha = F::c(MAX_ALPHA);
    let alpha_min = F::c(ALPHA_THRESHOLD);
    let half = F::c(0.5);
    let m = bins.num_intersections();
    let mut grads = vec![F::zero(); m * lanes];

    // Split the gradient buffer into the tiles' disjoint ranges.
    let mut slices: Vec<(usize, &mut [F])> = Vec::with_capacity(grid.count());
    let mut rest: &mut [F] = &mut grads;
    for t in 0..grid.count() {
        let len = bins.range(t).len() * lanes;
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(len);
        slices.push((t, head));
        rest = tail;
    }

    let bg_partials: Vec<Vec<F>> = slices
        .into_par_iter()
        .map(|(t, tile_grads)| {
            let mut v_bg = vec![F::zero(); n_bg];
            let range = bins.range(t);
            if range.is_empty() && n_bg == 0 {
                return v_bg;
            }
            let (x0, y0, x1, y1) = tile_pixels(t, grid, width, height);
            let geom = &packed.geom[range.start * isect::GEOM_LANES..range.end * isect::GEOM_LANES];
            let vals = &packed.values[range.start * ch..range.end * ch];
            let mut buffer = vec![F::zero(); ch];
            for y in y0..y1 {
                let py = F::c(y as f64 + 0.5);
                for x in x0..x1 {
                    let px = F::c(x as f64 + 0.5);
                    let pix = y as usize * w + x as usize;
                    let v_pix = &v_rendered[pix * stride..(pix + 1) * stride];
                    let t_final = final_t[pix];
                    let mut bg_dot = F::zero();
                    for c in 0..n_bg {
                        v_bg[c] += t_final * v_pix[c];
                        bg_dot += background[c] * v_pix[c];
                    }
                    let v_alpha_pix = v_pix[ch];
                    let mut t_cur = t_final;
                    buffer.fill(F::zero());
                    for k in (0..pixel_ends[pix] as usize).rev() {
                        let g = &geom[k * isect::GEOM_LANES..(k + 1) * isect::GEOM_LANES];
                        let (sigma, dx, dy) = sigma_of(g, px, py);
                        let opac = g[isect::OPACITY];
                        let vis = (-sigma).exp();
                        let alpha = (opac * vis).min(max_alpha);
                        if sigma < F::zero() || alpha < alpha_min {
                            continue;
                        }
                        let ra = F::one() / (F::one() - alpha);
                        t_cur *= ra;
                        let fac = alpha * t_cur;
                        let out = &mut tile_grads[k * lanes..(k + 1) * lanes];
                        let v_k = &vals[k * ch..(k + 1) * ch];
                        let mut v_alpha = F::zero();
                        for c in 0..ch {
                            out[isect::GEOM_LANES + c] += fac * v_pix[c];
                            v_alpha += (v_k[c] * t_cur - buffer[c] * ra) * v_pix[c];
                            buffer[c] += v_k[c] * fac;
                        }
                        v_alpha += t_final * ra * v_alpha_pix;
                        v_alpha -= t_final * ra * bg_dot;
                        if opac * vis <= max_alpha {
                            let v_sigma = -opac * vis * v_alpha;
                            let (a, b, c) =
                                (g[isect::CONIC_A], g[isect::CONIC_B], g[isect::CONIC_C]);
                            out[isect::CONIC_A] += half * v_sigma * dx * dx;
                            out[isect::CONIC_B] += v_sigma * dx * dy;
                            out[isect::CONIC_C] += half * v_sigma * dy * dy;
                            out[isect::MEAN_X] += v_sigma * (a * dx + b * dy);
                            out[isect::MEAN_Y] += v_sigma * (b * dx + c * dy);
                            out[isect::OPACITY] += vis * v_alpha;
                        }
                    }
                }
            }
            v_bg
        })
        .collect();

    let mut v_background = vec![F::zero(); n_bg];
    for partial in &bg_partials {
        for (a, b) in v_background.iter_mut().zip(partial) {
            *a += *b;
        }
    }
    (grads, v_background)
}
