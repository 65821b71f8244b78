//! Stage 2 — tile intersections and their order (gsplat `isect_tiles` + `isect_offset_encode`).
//!
//! A visible Gaussian with centre `m` and pixel radii `r` covers the tiles
//! `[floor((m − r)/TILE), ceil((m + r)/TILE))` per axis, clamped to the tile grid. The
//! intersection list is ordered by tile, then by depth, then by Gaussian index (gsplat sorts the
//! 64-bit key `tile << 32 | bits(depth)` with a stable radix sort over index order, which is the
//! same order). Built by a counting sort: Gaussians are visited in depth order and appended to
//! each tile they touch, so every tile's range comes out depth-sorted.

use super::real::Real;
use crate::splat::constants::{TILE_SIZE, proj};

/// The tile grid of an image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileGrid {
    pub tiles_x: u32,
    pub tiles_y: u32,
}

impl TileGrid {
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            tiles_x: width.div_ceil(TILE_SIZE),
            tiles_y: height.div_ceil(TILE_SIZE),
        }
    }

    pub fn count(&self) -> usize {
        (self.tiles_x * self.tiles_y) as usize
    }
}

/// Intersections in tile order: tile `t` owns `gid_from_isect[tile_offsets[t]..tile_offsets[t+1]]`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TileBins {
    /// Gaussian index of each intersection.
    pub gid_from_isect: Vec<u32>,
    /// `count + 1` offsets into `gid_from_isect`.
    pub tile_offsets: Vec<u32>,
}

impl TileBins {
    pub fn range(&self, tile: usize) -> std::ops::Range<usize> {
        self.tile_offsets[tile] as usize..self.tile_offsets[tile + 1] as usize
    }

    pub fn num_intersections(&self) -> usize {
        self.gid_from_isect.len()
    }
}

/// The tile rectangle `[x0, x1) × [y0, y1)` a projected record covers.
#[inline]
pub fn tile_rect<F: Real>(rec: &[F], grid: TileGrid) -> (u32, u32, u32, u32) {
    let ts = F::c(TILE_SIZE as f64);
    let (mx, my) = (rec[proj::MEAN_X], rec[proj::MEAN_Y]);
    let (rx, ry) = (rec[proj::RADIUS_X], rec[proj::RADIUS_Y]);
    let clamp = |v: F, hi: u32| -> u32 {
        let v = v.to_f64().unwrap_or(0.0);
        v.clamp(0.0, hi as f64) as u32
    };
    (
        clamp(((mx - rx) / ts).floor(), grid.tiles_x),
        clamp(((mx + rx) / ts).ceil(), grid.tiles_x),
        clamp(((my - ry) / ts).floor(), grid.tiles_y),
        clamp(((my + ry) / ts).ceil(), grid.tiles_y),
    )
}

/// Builds the ordered intersection list from the projected records.
pub fn bin_tiles<F: Real>(projected: &[F], grid: TileGrid) -> TileBins {
    let n = projected.len() / proj::LANES;
    let rec = |i: usize| &projected[i * proj::LANES..(i + 1) * proj::LANES];
    let mut visible: Vec<u32> = (0..n as u32)
        .filter(|&i| super::project::is_visible(rec(i as usize)))
        .collect();
    // Depth order; ties by index. Depths of visible Gaussians are finite and > 0.
    visible.sort_unstable_by(|&a, &b| {
        let (da, db) = (rec(a as usize)[proj::DEPTH], rec(b as usize)[proj::DEPTH]);
        da.partial_cmp(&db)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.cmp(&b))
    });
    let rects: Vec<(u32, u32, u32, u32)> = visible
        .iter()
        .map(|&g| tile_rect(rec(g as usize), grid))
        .collect();
    let mut counts = vec![0u32; grid.count() + 1];
    for &(x0, x1, y0, y1) in &rects {
        for ty in y0..y1 {
            for tx in x0..x1 {
                counts[(ty * grid.tiles_x + tx) as usize + 1] += 1;
            }
        }
    }
    for t in 0..grid.count() {
        counts[t + 1] += counts[t];
    }
    let tile_offsets = counts;
    let total = tile_offsets[grid.count()] as usize;
    let mut cursor: Vec<u32> = tile_offsets[..grid.count()].to_vec();
    let mut gid_from_isect = vec![0u32; total];
    for (&g, &(x0, x1, y0, y1)) in visible.iter().zip(&rects) {
        for ty in y0..y1 {
            for tx in x0..x1 {
                let t = (ty * grid.tiles_x + tx) as usize;
                gid_from_isect[cursor[t] as usize] = g;
                cursor[t] += 1;
            }
        }
    }
    TileBins {
        gid_from_isect,
        tile_offsets,
    }
}
