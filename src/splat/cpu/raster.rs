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
//! run in parallel (rayon). Inside a tile the loop is record-major, like a GPU block walking its
//! batch: each record, in depth order, updates only the pixels inside its ellipse `σ ≤ σmax`
//! (where `α ≥ ALPHA_THRESHOLD` is possible; see `isect::SIGMA_MAX`), so every pixel still sees
//! its Gaussians front to back with exactly the per-pixel arithmetic above; finished pixels are
//! skipped and the tile stops when all are finished. The backward pass walks each tile's records
//! back to front the same way, recovering `T` before each Gaussian as `T/(1 − α)` (as gsplat),
//! and writes per-intersection gradient records (each intersection belongs to exactly one tile,
//! so tiles write disjoint ranges) that are then reduced per Gaussian in intersection order —
//! deterministic for any thread count.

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
                out[isect::SIGMA_MAX] = sigma_max;
                // Σyy = a / det(conic).
                out[isect::REACH_Y] = (F::c(2.0) * sigma_max * a / det).sqrt();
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

/// `σ = ½(a·dx² + c·dy²) + b·dx·dy` of one record at offset `(dx, dy)`, given the row-invariant
/// `c_dy2 = c·dy·dy` (hoisted out of the row; the rounding is that of the full expression).
#[inline(always)]
fn sigma_at<F: Real>(a: F, b: F, c_dy2: F, dx: F, dy: F) -> F {
    F::c(0.5) * (a * dx * dx + c_dy2) + b * dx * dy
}

/// Per-tile pixel-centre coordinates and tile geometry, shared by forward and backward.
struct TileFrame<F> {
    /// Pixel centres `x + ½` (image coordinates) of the tile's columns and rows.
    px: Vec<F>,
    py: Vec<F>,
    x0: u32,
    y0: u32,
    tw: u32,
    th: u32,
}

impl<F: Real> TileFrame<F> {
    fn new(t: usize, grid: TileGrid, width: u32, height: u32) -> Self {
        let (x0, y0, x1, y1) = tile_pixels(t, grid, width, height);
        Self {
            px: (x0..x1).map(|x| F::c(x as f64 + 0.5)).collect(),
            py: (y0..y1).map(|y| F::c(y as f64 + 0.5)).collect(),
            x0,
            y0,
            tw: x1 - x0,
            th: y1 - y0,
        }
    }

    /// Tile-local rows `[r0, r1)` a record can reach (`|dy| ≤ REACH_Y`, widened to whole pixels).
    #[inline]
    fn rows(&self, g: &[F]) -> (u32, u32) {
        let c = g[isect::MEAN_Y] - F::c(self.y0 as f64 + 0.5);
        let r = g[isect::REACH_Y];
        (clip_floor(c - r, self.th), clip_ceil(c + r, self.th))
    }

    /// Tile-local columns `[x0, x1)` of row `dy = mean_y − py` inside the ellipse `σ ≤ σmax`:
    /// `σ = ½a(dx + b·dy/a)² + ½(det/a)·dy²`, so `|dx + b·dy/a| ≤ √((2σmax − det·dy²/a)/a)`,
    /// widened to whole pixels. Every pixel outside has `σ > σmax`, i.e. `α < ALPHA_THRESHOLD`.
    #[inline(always)]
    fn columns(&self, e: &Ellipse<F>, dy: F) -> (u32, u32) {
        let rhs = (e.two_sigma_max - e.det_over_a * dy * dy) * e.inv_a;
        if rhs < F::zero() {
            return (0, 0);
        }
        let r = rhs.sqrt();
        let centre = e.centre_x + e.b_over_a * dy;
        (
            clip_floor(centre - r, self.tw),
            clip_ceil(centre + r, self.tw),
        )
    }
}

/// Per-record constants of [`TileFrame::columns`], computed once per record and tile.
struct Ellipse<F> {
    two_sigma_max: F,
    det_over_a: F,
    inv_a: F,
    b_over_a: F,
    /// Mean x in tile-local pixel-index units (pixel x has centre `x + ½`).
    centre_x: F,
}

impl<F: Real> Ellipse<F> {
    #[inline(always)]
    fn new(g: &[F], frame: &TileFrame<F>) -> Self {
        let (a, b, c) = (g[isect::CONIC_A], g[isect::CONIC_B], g[isect::CONIC_C]);
        let inv_a = F::one() / a;
        Self {
            two_sigma_max: F::c(2.0) * g[isect::SIGMA_MAX],
            det_over_a: (a * c - b * b) * inv_a,
            inv_a,
            b_over_a: b * inv_a,
            centre_x: g[isect::MEAN_X] - F::c(frame.x0 as f64 + 0.5),
        }
    }
}

/// `floor(v)` clipped to `[0, n]` (v finite). Written without `floor` (a libm call on the
/// baseline x86-64 target): `floor(v) ≤ 0 ⇔ v < 1`, `floor(v) ≥ n ⇔ v ≥ n`, and in between
/// `v > 0`, so truncation is the floor.
#[inline(always)]
fn clip_floor<F: Real>(v: F, n: u32) -> u32 {
    if v < F::one() {
        0
    } else if v >= F::c(n as f64) {
        n
    } else {
        v.to_u32().unwrap_or(0)
    }
}

/// `ceil(v) + 1` clipped to `[0, n]` (an exclusive end), without `ceil`:
/// `ceil(v) + 1 ≤ 0 ⇔ v ≤ −1`, `ceil(v) + 1 ≥ n ⇔ v > n − 2`, and in between
/// `ceil(v) = trunc(v) + [trunc(v) < v]` (`trunc(v) = 0` on `(−1, 0]`).
#[inline(always)]
fn clip_ceil<F: Real>(v: F, n: u32) -> u32 {
    if v.is_nan() || v <= -F::one() {
        0 // NaN too, as `clip(NaN)` gave
    } else if v > F::c(n as f64 - 2.0) {
        n
    } else if v <= F::zero() {
        1
    } else {
        let t = v.to_u32().unwrap_or(0);
        t + u32::from(F::c(t as f64) < v) + 1
    }
}

/// Layout of the flat rendered buffer (and of its gradient): the feature channels interleaved
/// `[H·W, C]` first, then each extra composited channel (depth) as a plane `[H·W]`, then alpha
/// `[H·W]`. Every output is one contiguous block, so slicing it out is free.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutputLayout {
    pub pixels: usize,
    /// Feature channels C (they get the background).
    pub features: usize,
    /// All composited channels (features, then extras).
    pub channels: usize,
}

impl OutputLayout {
    pub fn new(pixels: usize, features: usize, channels: usize) -> Self {
        Self {
            pixels,
            features,
            channels,
        }
    }

    /// Total length: `pixels · (channels + 1)`.
    pub fn len(&self) -> usize {
        self.pixels * (self.channels + 1)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Index of composited channel `j` of pixel `pix`.
    #[inline(always)]
    pub fn channel(&self, pix: usize, j: usize) -> usize {
        if j < self.features {
            pix * self.features + j
        } else {
            self.pixels * j + pix
        }
    }

    /// Index of pixel `pix`'s alpha.
    #[inline(always)]
    pub fn alpha(&self, pix: usize) -> usize {
        self.pixels * self.channels + pix
    }
}

/// What the forward pass produces and the backward pass reads.
pub struct RasterOut<F> {
    /// Flat buffer in [`OutputLayout`]: features (with background), extra channels, alpha.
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
    let (w, h) = (width as usize, height as usize);
    let max_alpha = F::c(MAX_ALPHA);
    let alpha_min = F::c(ALPHA_THRESHOLD);
    let t_min = F::c(TRANSMITTANCE_THRESHOLD);
    let tp = (TILE_SIZE * TILE_SIZE) as usize;

    // Each tile renders into its own small buffer; the buffers are then placed in the image.
    let tiles: Vec<(Vec<F>, Vec<F>, Vec<u32>)> = (0..grid.count())
        .into_par_iter()
        .map(|t| {
            let range = bins.range(t);
            let geom = &packed.geom[range.start * isect::GEOM_LANES..range.end * isect::GEOM_LANES];
            let vals = &packed.values[range.start * ch..range.end * ch];
            let count = range.len();
            let mut colour = vec![F::zero(); tp * ch];
            let mut final_t = vec![F::one(); tp];
            let mut ends = vec![0u32; tp];
            // Pixels that are inside the image but not yet finished.
            let frame = TileFrame::<F>::new(t, grid, width, height);
            let mut done = vec![true; tp];
            for y in 0..frame.th {
                for x in 0..frame.tw {
                    done[(y * TILE_SIZE + x) as usize] = false;
                }
            }
            let mut active = (frame.tw * frame.th) as usize;
            // Record-major: each record (in depth order) updates the pixels of its ellipse, so
            // every pixel still sees its Gaussians front to back.
            for k in 0..count {
                if active == 0 {
                    break;
                }
                let g = &geom[k * isect::GEOM_LANES..(k + 1) * isect::GEOM_LANES];
                let v_k = &vals[k * ch..(k + 1) * ch];
                let opac = g[isect::OPACITY];
                let (mx, my) = (g[isect::MEAN_X], g[isect::MEAN_Y]);
                let (ca, cb, cc) = (g[isect::CONIC_A], g[isect::CONIC_B], g[isect::CONIC_C]);
                let smax = g[isect::SIGMA_MAX];
                let (r0, r1) = frame.rows(g);
                let ellipse = Ellipse::new(g, &frame);
                let k_end = k as u32 + 1;
                for y in r0..r1 {
                    let dy = my - frame.py[y as usize];
                    let (c0, c1) = frame.columns(&ellipse, dy);
                    if c0 >= c1 {
                        continue;
                    }
                    // Row-invariant part of σ (see `sigma_at`).
                    let cdd = cc * dy * dy;
                    let row = (y * TILE_SIZE) as usize;
                    let (c0, c1) = (c0 as usize, c1 as usize);
                    let done_row = &mut done[row + c0..row + c1];
                    let t_row = &mut final_t[row + c0..row + c1];
                    let ends_row = &mut ends[row + c0..row + c1];
                    let px_row = &frame.px[c0..c1];
                    let colour_row = &mut colour[(row + c0) * ch..(row + c1) * ch];
                    for (i, (((d, tr), e), &px)) in done_row
                        .iter_mut()
                        .zip(t_row.iter_mut())
                        .zip(ends_row.iter_mut())
                        .zip(px_row)
                        .enumerate()
                    {
                        if *d {
                            continue;
                        }
                        let dx = mx - px;
                        let sigma = sigma_at(ca, cb, cdd, dx, dy);
                        if sigma > smax {
                            continue; // α < ALPHA_THRESHOLD for sure (`isect::SIGMA_MAX`)
                        }
                        let alpha = (opac * (-sigma).exp()).min(max_alpha);
                        if sigma < F::zero() || alpha < alpha_min {
                            continue;
                        }
                        let t_cur = *tr;
                        let next_t = t_cur * (F::one() - alpha);
                        if next_t <= t_min {
                            *d = true;
                            active -= 1;
                            continue;
                        }
                        let vis = alpha * t_cur;
                        for (a, v) in colour_row[i * ch..(i + 1) * ch].iter_mut().zip(v_k) {
                            *a += *v * vis;
                        }
                        *tr = next_t;
                        *e = k_end;
                    }
                }
            }
            (colour, final_t, ends)
        })
        .collect();

    let layout = OutputLayout::new(w * h, background.len(), ch);
    let mut rendered = vec![F::zero(); layout.len()];
    let mut final_t = vec![F::one(); w * h];
    let mut pixel_ends = vec![0u32; w * h];
    for (t, (colour, tile_t, ends)) in tiles.iter().enumerate() {
        let (x0, y0, x1, y1) = tile_pixels(t, grid, width, height);
        for y in y0..y1 {
            for x in x0..x1 {
                let local = ((y - y0) * TILE_SIZE + (x - x0)) as usize;
                let pix = y as usize * w + x as usize;
                let tr = tile_t[local];
                for c in 0..ch {
                    let bg = background.get(c).copied().unwrap_or(F::zero());
                    rendered[layout.channel(pix, c)] = colour[local * ch + c] + tr * bg;
                }
                rendered[layout.alpha(pix)] = F::one() - tr;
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

/// Backward rasterization; `v_rendered` is `∂L/∂rendered` in [`OutputLayout`]. Returns per-intersection gradient records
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
    let layout = OutputLayout::new(w * height as usize, n_bg, ch);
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
            let geom = &packed.geom[range.start * isect::GEOM_LANES..range.end * isect::GEOM_LANES];
            let vals = &packed.values[range.start * ch..range.end * ch];
            let frame = TileFrame::<F>::new(t, grid, width, height);
            // Tile-local copies of the per-pixel inputs, and the state of the back-to-front
            // walk: transmittance before the current Gaussian, Σ_{j behind} v_j·α_j·T_j.
            let mut t_final = vec![F::zero(); tp];
            let mut ends = vec![0u32; tp];
            let mut v_loc = vec![F::zero(); tp * stride];
            let mut bg_dot = vec![F::zero(); tp];
            let mut last = 0usize;
            for y in 0..frame.th {
                for x in 0..frame.tw {
                    let local = (y * TILE_SIZE + x) as usize;
                    let pix = (frame.y0 + y) as usize * w + (frame.x0 + x) as usize;
                    let tf = final_t[pix];
                    t_final[local] = tf;
                    ends[local] = pixel_ends[pix];
                    last = last.max(pixel_ends[pix] as usize);
                    let v_pix = &mut v_loc[local * stride..(local + 1) * stride];
                    for (j, v) in v_pix[..ch].iter_mut().enumerate() {
                        *v = v_rendered[layout.channel(pix, j)];
                    }
                    v_pix[ch] = v_rendered[layout.alpha(pix)];
                    for c in 0..n_bg {
                        v_bg[c] += tf * v_pix[c];
                        bg_dot[local] += background[c] * v_pix[c];
                    }
                }
            }
            let mut t_cur = t_final.clone();
            let mut buffer = vec![F::zero(); tp * ch];
            for k in (0..last).rev() {
                let g = &geom[k * isect::GEOM_LANES..(k + 1) * isect::GEOM_LANES];
                let v_k = &vals[k * ch..(k + 1) * ch];
                let opac = g[isect::OPACITY];
                let (a, b, c) = (g[isect::CONIC_A], g[isect::CONIC_B], g[isect::CONIC_C]);
                let out = &mut tile_grads[k * lanes..(k + 1) * lanes];
                let (mx, my) = (g[isect::MEAN_X], g[isect::MEAN_Y]);
                let (r0, r1) = frame.rows(g);
                let ellipse = Ellipse::new(g, &frame);
                let k32 = k as u32;
                let smax = g[isect::SIGMA_MAX];
                // The record's geometry gradients, summed in registers in the same pixel order
                // as before, written once.
                let mut acc = [F::zero(); isect::GRAD_LANES];
                let (v_values, _) = out[isect::GRAD_LANES..].split_at_mut(ch);
                for y in r0..r1 {
                    let dy = my - frame.py[y as usize];
                    let (c0, c1) = frame.columns(&ellipse, dy);
                    if c0 >= c1 {
                        continue;
                    }
                    let cdd = c * dy * dy;
                    let row = (y * TILE_SIZE) as usize;
                    for x in c0 as usize..c1 as usize {
                        let local = row + x;
                        if k32 >= ends[local] {
                            continue;
                        }
                        let dx = mx - frame.px[x];
                        let sigma = sigma_at(a, b, cdd, dx, dy);
                        if sigma > smax {
                            continue; // α < ALPHA_THRESHOLD for sure (`isect::SIGMA_MAX`)
                        }
                        let vis = (-sigma).exp();
                        let alpha = (opac * vis).min(max_alpha);
                        if sigma < F::zero() || alpha < alpha_min {
                            continue;
                        }
                        let v_pix = &v_loc[local * stride..(local + 1) * stride];
                        let tf = t_final[local];
                        let ra = F::one() / (F::one() - alpha);
                        let t_k = t_cur[local] * ra;
                        t_cur[local] = t_k;
                        let fac = alpha * t_k;
                        let buf = &mut buffer[local * ch..(local + 1) * ch];
                        let mut v_alpha = F::zero();
                        for (((o, &vp), &vk), bj) in v_values
                            .iter_mut()
                            .zip(&v_pix[..ch])
                            .zip(v_k)
                            .zip(buf.iter_mut())
                        {
                            *o += fac * vp;
                            v_alpha += (vk * t_k - *bj * ra) * vp;
                            *bj += vk * fac;
                        }
                        v_alpha += tf * ra * v_pix[ch];
                        v_alpha -= tf * ra * bg_dot[local];
                        if opac * vis <= max_alpha {
                            let v_sigma = -opac * vis * v_alpha;
                            acc[isect::CONIC_A] += half * v_sigma * dx * dx;
                            acc[isect::CONIC_B] += v_sigma * dx * dy;
                            acc[isect::CONIC_C] += half * v_sigma * dy * dy;
                            acc[isect::MEAN_X] += v_sigma * (a * dx + b * dy);
                            acc[isect::MEAN_Y] += v_sigma * (b * dx + c * dy);
                            acc[isect::OPACITY] += vis * v_alpha;
                        }
                    }
                }
                out[..isect::GRAD_LANES].copy_from_slice(&acc);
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
