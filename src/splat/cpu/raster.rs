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
    ALPHA_THRESHOLD, MAX_ALPHA, REACH_MARGIN, TILE_SIZE, TRANSMITTANCE_THRESHOLD, isect, proj,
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
    let alpha_min = F::c(ALPHA_THRESHOLD);
    let margin = F::c(REACH_MARGIN);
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
                let (a, b, c) = (rec[proj::CONIC_A], rec[proj::CONIC_B], rec[proj::CONIC_C]);
                let det = a * c - b * b;
                let sigma_max = (rec[proj::OPACITY] / alpha_min).ln() + margin;
                let reach = F::c(2.0) * sigma_max / det;
                out[isect::REACH_X2] = reach * c;
                out[isect::REACH_Y2] = reach * a;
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

/// `σ = ½(a·dx² + c·dy²) + b·dx·dy` of one record at offset `(dx, dy)`.
#[inline(always)]
fn sigma_at<F: Real>(g: &[F], dx: F, dy: F) -> F {
    F::c(0.5) * (g[isect::CONIC_A] * dx * dx + g[isect::CONIC_C] * dy * dy)
        + g[isect::CONIC_B] * dx * dy
}

/// The tile-local pixel box `[x0, x1) × [y0, y1)` outside which a record has
/// `α < ALPHA_THRESHOLD` (from its `REACH_*` lanes: `|dx| ≤ √REACH_X2`, `|dy| ≤ √REACH_Y2`,
/// widened to whole pixels), clipped to the tile `tw × th`. Pixels outside it would be skipped
/// by the exact test anyway, so the rasterizer visits only the box.
#[inline]
fn reach_box<F: Real>(g: &[F], ox: F, oy: F, tw: u32, th: u32) -> (u32, u32, u32, u32) {
    let half = F::c(0.5);
    let rx = g[isect::REACH_X2].sqrt();
    let ry = g[isect::REACH_Y2].sqrt();
    // Tile-local pixel x has centre ox + x + ½; keep x with |m − centre| ≤ r.
    let cx = g[isect::MEAN_X] - ox - half;
    let cy = g[isect::MEAN_Y] - oy - half;
    let lo = |v: F, n: u32| {
        v.floor()
            .max(F::zero())
            .min(F::c(n as f64))
            .to_u32()
            .unwrap_or(0)
    };
    let hi = |v: F, n: u32| {
        (v.ceil() + F::one())
            .max(F::zero())
            .min(F::c(n as f64))
            .to_u32()
            .unwrap_or(0)
    };
    (
        lo(cx - rx, tw),
        hi(cx + rx, tw),
        lo(cy - ry, th),
        hi(cy + ry, th),
    )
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
            // Pixels that are inside the image but not yet finished.
            let (tw, th) = (x1 - x0, y1 - y0);
            let mut done = vec![true; tp];
            for y in 0..th {
                for x in 0..tw {
                    done[(y * TILE_SIZE + x) as usize] = false;
                }
            }
            let mut active = (tw * th) as usize;
            let (ox, oy) = (F::c(x0 as f64), F::c(y0 as f64));
            let half = F::c(0.5);
            // Record-major: each record (in depth order) updates the pixels of its box, so every
            // pixel still sees its Gaussians front to back.
            for k in 0..count {
                if active == 0 {
                    break;
                }
                let g = &geom[k * isect::GEOM_LANES..(k + 1) * isect::GEOM_LANES];
                let v_k = &vals[k * ch..(k + 1) * ch];
                let (bx0, bx1, by0, by1) = reach_box(g, ox, oy, tw, th);
                let opac = g[isect::OPACITY];
                for y in by0..by1 {
                    let dy = g[isect::MEAN_Y] - (oy + F::c(y as f64) + half);
                    for x in bx0..bx1 {
                        let local = (y * TILE_SIZE + x) as usize;
                        if done[local] {
                            continue;
                        }
                        let dx = g[isect::MEAN_X] - (ox + F::c(x as f64) + half);
                        let sigma = sigma_at(g, dx, dy);
                        let alpha = (opac * (-sigma).exp()).min(max_alpha);
                        if sigma < F::zero() || alpha < alpha_min {
                            continue;
                        }
                        let t_cur = final_t[local];
                        let next_t = t_cur * (F::one() - alpha);
                        if next_t <= t_min {
                            done[local] = true;
                            active -= 1;
                            continue;
                        }
                        let vis = alpha * t_cur;
                        for (a, v) in colour[local * ch..(local + 1) * ch].iter_mut().zip(v_k) {
                            *a += *v * vis;
                        }
                        final_t[local] = next_t;
                        ends[local] = k as u32 + 1;
                    }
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
    isect::GRAD_LANES + channels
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
    let tp = (TILE_SIZE * TILE_SIZE) as usize;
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
            let (tw, th) = (x1 - x0, y1 - y0);
            let (ox, oy) = (F::c(x0 as f64), F::c(y0 as f64));
            // Per-pixel state of the back-to-front walk: transmittance before the current
            // Gaussian, and Σ_{j behind} v_j·α_j·T_j per channel.
            let mut t_cur = vec![F::zero(); tp];
            let mut buffer = vec![F::zero(); tp * ch];
            let mut last = 0usize;
            for y in 0..th {
                for x in 0..tw {
                    let local = (y * TILE_SIZE + x) as usize;
                    let pix = (y0 + y) as usize * w + (x0 + x) as usize;
                    let t_final = final_t[pix];
                    t_cur[local] = t_final;
                    let v_pix = &v_rendered[pix * stride..(pix + 1) * stride];
                    for c in 0..n_bg {
                        v_bg[c] += t_final * v_pix[c];
                    }
                    last = last.max(pixel_ends[pix] as usize);
                }
            }
            for k in (0..last).rev() {
                let g = &geom[k * isect::GEOM_LANES..(k + 1) * isect::GEOM_LANES];
                let v_k = &vals[k * ch..(k + 1) * ch];
                let (bx0, bx1, by0, by1) = reach_box(g, ox, oy, tw, th);
                let opac = g[isect::OPACITY];
                let (a, b, c) = (g[isect::CONIC_A], g[isect::CONIC_B], g[isect::CONIC_C]);
                let out = &mut tile_grads[k * lanes..(k + 1) * lanes];
                for y in by0..by1 {
                    let dy = g[isect::MEAN_Y] - (oy + F::c(y as f64) + half);
                    for x in bx0..bx1 {
                        let pix = (y0 + y) as usize * w + (x0 + x) as usize;
                        if k as u32 >= pixel_ends[pix] {
                            continue;
                        }
                        let dx = g[isect::MEAN_X] - (ox + F::c(x as f64) + half);
                        let sigma = sigma_at(g, dx, dy);
                        let vis = (-sigma).exp();
                        let alpha = (opac * vis).min(max_alpha);
                        if sigma < F::zero() || alpha < alpha_min {
                            continue;
                        }
                        let local = (y * TILE_SIZE + x) as usize;
                        let v_pix = &v_rendered[pix * stride..(pix + 1) * stride];
                        let t_final = final_t[pix];
                        let ra = F::one() / (F::one() - alpha);
                        let t_k = t_cur[local] * ra;
                        t_cur[local] = t_k;
                        let fac = alpha * t_k;
                        let buf = &mut buffer[local * ch..(local + 1) * ch];
                        let mut v_alpha = F::zero();
                        for j in 0..ch {
                            out[isect::GRAD_LANES + j] += fac * v_pix[j];
                            v_alpha += (v_k[j] * t_k - buf[j] * ra) * v_pix[j];
                            buf[j] += v_k[j] * fac;
                        }
                        let mut bg_dot = F::zero();
                        for j in 0..n_bg {
                            bg_dot += background[j] * v_pix[j];
                        }
                        v_alpha += t_final * ra * v_pix[ch];
                        v_alpha -= t_final * ra * bg_dot;
                        if opac * vis <= max_alpha {
                            let v_sigma = -opac * vis * v_alpha;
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
