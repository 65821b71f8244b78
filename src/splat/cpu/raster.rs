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
use super::lanes::{CpuSimd, Group, TileKernel, has_avx2};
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

/// `σ = ½(a·dx² + c·dy²) + b·dx·dy` of one record at offsets `(dx, dy)`, given the row-invariant
/// `c_dy2 = c·dy·dy` (hoisted out of the row; the rounding is that of the full expression).
#[inline(always)]
fn sigma_at<G: Group>(half: G, a: G, b: G, c_dy2: G, dx: G, dy: G) -> G {
    half * (a * dx * dx + c_dy2) + b * dx * dy
}

/// Per-tile pixel-centre coordinates and tile geometry, shared by forward and backward.
struct TileFrame<F> {
    /// Pixel centres `x + ½` (image coordinates) of the tile's columns (all `TILE_SIZE` of them,
    /// also past the image's right edge, so lane groups can read whole groups) and rows.
    px: [F; TILE_SIZE as usize],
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
            px: std::array::from_fn(|i| F::c(x0 as f64 + i as f64 + 0.5)),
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

/// Pixels of one tile buffer (row stride `TILE_SIZE`, also for edge tiles).
const TILE_PIXELS: usize = (TILE_SIZE * TILE_SIZE) as usize;

/// First column of the lane group holding column `c0`, and the columns it steps by.
#[inline(always)]
fn group_start<G: Group>(c0: u32) -> usize {
    c0 as usize / G::WIDTH * G::WIDTH
}

/// One tile's forward result in tile-local buffers.
struct TileForward<F> {
    /// Planar `[channels][TILE_PIXELS]`, without background.
    colour: Vec<F>,
    final_t: Vec<F>,
    ends: Vec<u32>,
}

/// Forward pass of one tile over its records (depth order).
///
/// Record-major: each record updates the pixels of its ellipse `σ ≤ σmax`, a row's span at a
/// time in aligned lane groups with per-lane masks, so every pixel still sees its Gaussians
/// front to back with the per-pixel arithmetic of the module docs.
struct ForwardTile<'a, F> {
    geom: &'a [F],
    vals: &'a [F],
    ch: usize,
    frame: &'a TileFrame<F>,
}

impl<F: Real> TileKernel<F> for ForwardTile<'_, F> {
    type Output = TileForward<F>;

    #[inline(always)]
    fn run<G: Group<F = F>>(self) -> TileForward<F> {
        let Self {
            geom,
            vals,
            ch,
            frame,
        } = self;
        let (zero, one) = (F::zero(), F::one());
        let max_alpha = G::splat(F::c(MAX_ALPHA));
        let alpha_min = G::splat(F::c(ALPHA_THRESHOLD));
        let t_min = G::splat(F::c(TRANSMITTANCE_THRESHOLD));
        let (g_zero, g_one, g_half) = (G::splat(zero), G::splat(one), G::splat(F::c(0.5)));
        let mut colour = vec![zero; TILE_PIXELS * ch];
        let mut final_t = vec![one; TILE_PIXELS];
        let mut ends = vec![0u32; TILE_PIXELS];
        // Nonzero for pixels inside the image and not yet finished.
        let mut live = vec![0u32; TILE_PIXELS];
        for y in 0..frame.th {
            for x in 0..frame.tw {
                live[(y * TILE_SIZE + x) as usize] = 1;
            }
        }
        let mut active = frame.tw * frame.th;
        let count = geom.len() / isect::GEOM_LANES;
        for k in 0..count {
            if active == 0 {
                break;
            }
            let g = &geom[k * isect::GEOM_LANES..(k + 1) * isect::GEOM_LANES];
            let v_k = &vals[k * ch..(k + 1) * ch];
            let opac = G::splat(g[isect::OPACITY]);
            let (mx, my) = (G::splat(g[isect::MEAN_X]), g[isect::MEAN_Y]);
            let (ca, cb, cc) = (g[isect::CONIC_A], g[isect::CONIC_B], g[isect::CONIC_C]);
            let smax = G::splat(g[isect::SIGMA_MAX]);
            let (r0, r1) = frame.rows(g);
            let ellipse = Ellipse::new(g, frame);
            let k_end = G::splat_u(k as u32 + 1);
            for y in r0..r1 {
                let dy = my - frame.py[y as usize];
                let (c0, c1) = frame.columns(&ellipse, dy);
                if c0 >= c1 {
                    continue;
                }
                // Row-invariant parts of σ (see `sigma_at`).
                let (a, b, cdd) = (G::splat(ca), G::splat(cb), G::splat(cc * dy * dy));
                let dy_g = G::splat(dy);
                let row = (y * TILE_SIZE) as usize;
                let mut s = group_start::<G>(c0);
                while s < c1 as usize {
                    let base = row + s;
                    let lv = G::load_u(&live[base..]);
                    let span = G::and(G::span(s, c0, c1), G::nonzero_u(lv));
                    if G::none(span) {
                        s += G::WIDTH;
                        continue;
                    }
                    let dx = mx - G::load(&frame.px[s..]);
                    let sigma = sigma_at(g_half, a, b, cdd, dx, dy_g);
                    let alpha = (opac * (-sigma).exp()).min(max_alpha);
                    // σ > σmax: α < ALPHA_THRESHOLD for sure (`isect::SIGMA_MAX`).
                    let inside = G::and_not(
                        G::and_not(G::and_not(span, sigma.gt(smax)), sigma.lt(g_zero)),
                        alpha.lt(alpha_min),
                    );
                    let t_cur = G::load(&final_t[base..]);
                    let next_t = t_cur * (g_one - alpha);
                    let fin = G::and(inside, next_t.le(t_min));
                    let add = G::and_not(inside, fin);
                    let vis = alpha * t_cur;
                    // T ← T(1 − α) where the record adds (`next_t`, same rounding).
                    t_cur
                        .mul_where(add, g_one - alpha)
                        .store(&mut final_t[base..]);
                    let e = G::load_u(&ends[base..]);
                    G::store_u(G::raise_u_where(e, add, k_end), &mut ends[base..]);
                    G::store_u(G::clear_u_where(lv, fin), &mut live[base..]);
                    active -= G::count(fin);
                    for (j, &v) in v_k.iter().enumerate() {
                        let at = j * TILE_PIXELS + base;
                        let c = G::load(&colour[at..]);
                        c.add_where(add, G::splat(v) * vis).store(&mut colour[at..]);
                    }
                    s += G::WIDTH;
                }
            }
        }
        TileForward {
            colour,
            final_t,
            ends,
        }
    }
}

/// Forward rasterization of all tiles.
pub fn rasterize_forward<F: Real>(
    packed: &Packed<F>,
    bins: &TileBins,
    grid: TileGrid,
    width: u32,
    height: u32,
    background: &[F],
    simd: CpuSimd,
) -> RasterOut<F> {
    let ch = packed.channels;
    let (w, h) = (width as usize, height as usize);
    let wide = simd == CpuSimd::Auto && has_avx2();

    // Each tile renders into its own small buffers; they are then placed in the image.
    let tiles: Vec<TileForward<F>> = (0..grid.count())
        .into_par_iter()
        .map(|t| {
            let range = bins.range(t);
            let frame = TileFrame::<F>::new(t, grid, width, height);
            let kernel = ForwardTile {
                geom: &packed.geom[range.start * isect::GEOM_LANES..range.end * isect::GEOM_LANES],
                vals: &packed.values[range.start * ch..range.end * ch],
                ch,
                frame: &frame,
            };
            F::dispatch(kernel, wide)
        })
        .collect();

    let layout = OutputLayout::new(w * h, background.len(), ch);
    let mut rendered = vec![F::zero(); layout.len()];
    let mut final_t = vec![F::one(); w * h];
    let mut pixel_ends = vec![0u32; w * h];
    for (t, tile) in tiles.iter().enumerate() {
        let (x0, y0, x1, y1) = tile_pixels(t, grid, width, height);
        for y in y0..y1 {
            for x in x0..x1 {
                let local = ((y - y0) * TILE_SIZE + (x - x0)) as usize;
                let pix = y as usize * w + x as usize;
                let tr = tile.final_t[local];
                for c in 0..ch {
                    let bg = background.get(c).copied().unwrap_or(F::zero());
                    rendered[layout.channel(pix, c)] =
                        tile.colour[c * TILE_PIXELS + local] + tr * bg;
                }
                rendered[layout.alpha(pix)] = F::one() - tr;
                final_t[pix] = tr;
                pixel_ends[pix] = tile.ends[local];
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

/// Tile-local inputs of one tile's backward pass, copied from the image-sized buffers.
struct TileBackwardInput<F> {
    /// Transmittance after the last contributing Gaussian.
    t_final: Vec<F>,
    ends: Vec<u32>,
    /// Planar `[channels + 1][TILE_PIXELS]`: `∂L/∂` composited channels, then `∂L/∂alpha`.
    v_out: Vec<F>,
    /// `Σ_c background_c · ∂L/∂feature_c`.
    bg_dot: Vec<F>,
    /// Largest `ends` (records at or past it touch no pixel of the tile).
    last: usize,
}

/// Backward pass of one tile: walks the records back to front, recovering each pixel's `T`
/// before a Gaussian as `T/(1 − α)` (as gsplat), and writes each record's gradient into `out`
/// (`[records, grad_lanes]`). Pixels go in aligned lane groups as in [`ForwardTile`]; a record's
/// gradient is summed per lane over its rows, then over the lanes in order, so the result
/// depends on nothing but the inputs.
struct BackwardTile<'a, F> {
    geom: &'a [F],
    vals: &'a [F],
    ch: usize,
    frame: &'a TileFrame<F>,
    input: &'a TileBackwardInput<F>,
    out: &'a mut [F],
}

impl<F: Real> TileKernel<F> for BackwardTile<'_, F> {
    type Output = ();

    #[inline(always)]
    fn run<G: Group<F = F>>(self) {
        let Self {
            geom,
            vals,
            ch,
            frame,
            input,
            out,
        } = self;
        let zero = F::zero();
        let max_alpha = G::splat(F::c(MAX_ALPHA));
        let alpha_min = G::splat(F::c(ALPHA_THRESHOLD));
        let (g_zero, g_one, half) = (G::splat(zero), G::splat(F::one()), G::splat(F::c(0.5)));
        let lanes = grad_lanes(ch);
        // State of the back-to-front walk: transmittance before the current Gaussian, and
        // Σ_{j behind} v_j·α_j·T_j per channel (planar).
        let mut t_cur = input.t_final.clone();
        let mut buffer = vec![zero; TILE_PIXELS * ch];
        // Per-lane sums of the current record's gradients: geometry lanes, then channel values.
        let mut acc_values = vec![g_zero; ch];
        for k in (0..input.last).rev() {
            let g = &geom[k * isect::GEOM_LANES..(k + 1) * isect::GEOM_LANES];
            let v_k = &vals[k * ch..(k + 1) * ch];
            let opac = G::splat(g[isect::OPACITY]);
            let (ca, cb, cc) = (g[isect::CONIC_A], g[isect::CONIC_B], g[isect::CONIC_C]);
            let (a, b, c) = (G::splat(ca), G::splat(cb), G::splat(cc));
            let (mx, my) = (G::splat(g[isect::MEAN_X]), g[isect::MEAN_Y]);
            let (r0, r1) = frame.rows(g);
            let ellipse = Ellipse::new(g, frame);
            let k_u = G::splat_u(k as u32);
            let smax = G::splat(g[isect::SIGMA_MAX]);
            let mut acc = [g_zero; isect::GRAD_LANES];
            acc_values.fill(g_zero);
            for y in r0..r1 {
                let dy = my - frame.py[y as usize];
                let (c0, c1) = frame.columns(&ellipse, dy);
                if c0 >= c1 {
                    continue;
                }
                let cdd = G::splat(cc * dy * dy);
                let dy = G::splat(dy);
                let row = (y * TILE_SIZE) as usize;
                let mut s = group_start::<G>(c0);
                while s < c1 as usize {
                    let base = row + s;
                    // Lanes in the row's span whose pixel this record reached in the forward.
                    let reached = G::and(
                        G::span(s, c0, c1),
                        G::lt_u(k_u, G::load_u(&input.ends[base..])),
                    );
                    if G::none(reached) {
                        s += G::WIDTH;
                        continue;
                    }
                    let dx = mx - G::load(&frame.px[s..]);
                    let sigma = sigma_at(half, a, b, cdd, dx, dy);
                    let vis = (-sigma).exp();
                    let ov = opac * vis;
                    let alpha = ov.min(max_alpha);
                    // σ > σmax: α < ALPHA_THRESHOLD for sure (`isect::SIGMA_MAX`).
                    let valid = G::and_not(
                        G::and_not(G::and_not(reached, sigma.gt(smax)), sigma.lt(g_zero)),
                        alpha.lt(alpha_min),
                    );
                    let ra = g_one / (g_one - alpha);
                    let t_prev = G::load(&t_cur[base..]);
                    let t_k = t_prev * ra;
                    t_prev.mul_where(valid, ra).store(&mut t_cur[base..]);
                    let fac = alpha * t_k;
                    let mut v_alpha = g_zero;
                    for (j, (&vk, o)) in v_k.iter().zip(acc_values.iter_mut()).enumerate() {
                        let at = j * TILE_PIXELS + base;
                        let vp = G::load(&input.v_out[at..]);
                        let bj = G::load(&buffer[at..]);
                        let vk = G::splat(vk);
                        *o = o.add_where(valid, fac * vp);
                        v_alpha = v_alpha + (vk * t_k - bj * ra) * vp;
                        bj.add_where(valid, vk * fac).store(&mut buffer[at..]);
                    }
                    let tf = G::load(&input.t_final[base..]);
                    let v_a = G::load(&input.v_out[ch * TILE_PIXELS + base..]);
                    let v_alpha = v_alpha + tf * ra * v_a;
                    let v_alpha = v_alpha - tf * ra * G::load(&input.bg_dot[base..]);
                    let geo = G::and(valid, ov.le(max_alpha));
                    let v_sigma = -ov * v_alpha;
                    let terms = [
                        (isect::CONIC_A, half * v_sigma * dx * dx),
                        (isect::CONIC_B, v_sigma * dx * dy),
                        (isect::CONIC_C, half * v_sigma * dy * dy),
                        (isect::MEAN_X, v_sigma * (a * dx + b * dy)),
                        (isect::MEAN_Y, v_sigma * (b * dx + c * dy)),
                        (isect::OPACITY, vis * v_alpha),
                    ];
                    for (lane, term) in terms {
                        acc[lane] = acc[lane].add_where(geo, term);
                    }
                    s += G::WIDTH;
                }
            }
            let rec = &mut out[k * lanes..(k + 1) * lanes];
            for (o, lane) in rec.iter_mut().zip(acc.iter().chain(&acc_values)) {
                *o = lane.sum();
            }
        }
    }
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
    simd: CpuSimd,
) -> (Vec<F>, Vec<F>) {
    let ch = packed.channels;
    let lanes = grad_lanes(ch);
    let n_bg = background.len();
    let w = width as usize;
    let layout = OutputLayout::new(w * height as usize, n_bg, ch);
    let m = bins.num_intersections();
    let mut grads = vec![F::zero(); m * lanes];
    let wide = simd == CpuSimd::Auto && has_avx2();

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
            let frame = TileFrame::<F>::new(t, grid, width, height);
            let mut input = TileBackwardInput {
                t_final: vec![F::zero(); TILE_PIXELS],
                ends: vec![0u32; TILE_PIXELS],
                v_out: vec![F::zero(); TILE_PIXELS * (ch + 1)],
                bg_dot: vec![F::zero(); TILE_PIXELS],
                last: 0,
            };
            for y in 0..frame.th {
                for x in 0..frame.tw {
                    let local = (y * TILE_SIZE + x) as usize;
                    let pix = (frame.y0 + y) as usize * w + (frame.x0 + x) as usize;
                    let tf = final_t[pix];
                    input.t_final[local] = tf;
                    input.ends[local] = pixel_ends[pix];
                    input.last = input.last.max(pixel_ends[pix] as usize);
                    for j in 0..ch {
                        input.v_out[j * TILE_PIXELS + local] = v_rendered[layout.channel(pix, j)];
                    }
                    input.v_out[ch * TILE_PIXELS + local] = v_rendered[layout.alpha(pix)];
                    for c in 0..n_bg {
                        let v = input.v_out[c * TILE_PIXELS + local];
                        v_bg[c] += tf * v;
                        input.bg_dot[local] += background[c] * v;
                    }
                }
            }
            let kernel = BackwardTile {
                geom: &packed.geom[range.start * isect::GEOM_LANES..range.end * isect::GEOM_LANES],
                vals: &packed.values[range.start * ch..range.end * ch],
                ch,
                frame: &frame,
                input: &input,
                out: tile_grads,
            };
            F::dispatch(kernel, wide);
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
