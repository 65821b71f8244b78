//! Photometric refinement of the posed template (issue #18). A visual hull bridges every
//! concavity no silhouette shows (the valleys of a pleated skirt), but the cameras see into them
//! and the cloth is textured, so multi-view photo-consistency can put the surface back down. Each
//! vertex searches an offset along its smoothed normal for the depth at which a small
//! tangent-plane patch looks alike in the views that see it; the offsets are regularised over
//! the mesh, the vertices move, and the search repeats coarse-to-fine with visibility rendered
//! again from the moved mesh ([`refine_template`]).
//!
//! **Visibility.** At each level, vertex `v` at `p` with smoothed normal `n` (area-weighted
//! vertex normals, then `normal_smoothing` passes of `n_v ← normalize(n_v + Σ_{u ∈ N(v)} n_u)`)
//! is seen by view `c` when `p` projects inside its image, `n · (o_c − p) / |o_c − p| ≥ min_cos`
//! (`o_c` the camera centre; grazing views stretch a patch over many depths) and
//! `z_c(p) ≤ Z_c(π_c(p)) + depth_tolerance`, `Z_c` the z-buffer of the current mesh
//! ([`DepthBuffer`]). The `max_views` most frontal such views are kept. Visibility is that of the
//! current surface: a point below it in a valley is reached through it.
//!
//! **Candidates.** Level `ℓ` (0-based) tries `K` = `candidates` offsets
//! `d_k = −a_ℓ + k (a_ℓ + b_ℓ) / (K − 1)` along `n`, with `a_ℓ = max_inward · shrink^ℓ` (inward:
//! a visual hull contains the true surface) and `b_ℓ = max_outward · shrink^ℓ` (a margin for a
//! hull that is a pixel tight). A candidate that would take the vertex's total inward offset past
//! `thickness_fraction · T_v` is excluded; `T_v` is the hull's thickness below the vertex, the
//! first exit of the hull's occupancy ([`occupancy`]) along `−n` from 1 cm in, so that an arm is
//! not pushed through itself.
//!
//! **Score.** The candidate point `q = p + d_k n` carries a `(2r+1)²` patch `q + s (i t₁ + j t₂)`,
//! `|i|, |j| ≤ r` (`r` = `patch_radius`, `t₁, t₂ ⟂ n`), of spacing `s` = `patch_step` × the pixel
//! footprint at `v` (the mean over its views of `z_c / f_c`). In view `c` it reads the bilinear
//! colours `P_c ∈ ℝ^{3(2r+1)²}` (a view whose patch leaves its silhouette is dropped for that
//! candidate: the background's edge, the occluding contour, moves with the viewpoint), centred per channel and normalised,
//! `P̂_c = (P_c − P̄_c) / √(|P_c − P̄_c|² + 3(2r+1)² ε)` (`ε` = `ncc_floor`: a textureless patch
//! correlates with nothing). The pairwise normalised cross-correlations `ρ_ce = P̂_c · P̂_e` of the
//! views are sorted and the best fraction `keep_pairs` of them averaged:
//! `C_v(d) = 1 − mean_best(ρ)`. Keeping the best pairs makes the score robust to a view or two
//! that disagree (an occluding fold, a specular view). A vertex with fewer than `min_views`
//! views, or whose best candidate scores above `max_cost` (no match: skin at a few millimetres
//! a pixel correlates with nothing, and the minimum of a flat, noisy curve is anywhere), has
//! `C_v ≡ 1`: no data, only the regulariser moves it.
//!
//! **Regularisation.** The offsets of a level minimise
//! `E(d) = Σ_v [C_v(d_v) + α |D_v + d_v| / ℓ₀] + β Σ_v ((d_v − d̄_v) / e_v)²`, with `D_v` the
//! vertex's displacement from the hull by the previous levels, `ℓ₀` = 1 cm and `α` =
//! `hull_prior` (a textured valley pays it back many times; the broad, noisy minimum of a weakly
//! textured patch — skin — does not, and stays on the hull), `d̄_v` the mean offset of `v`'s
//! one-ring, `e_v` its mean edge length and `β` = `smoothness` (a penalty on the slope of the
//! offset field). It is a labelling over the candidates, solved by `sweeps` Jacobi sweeps of
//! iterated conditional modes, `k_v ← argmin_k C_v(d_k) + α |D_v + d_k| / ℓ₀ + β ((d_k − d̄_v) /
//! e_v)²`, from the data terms' own minimum (ties broken towards the current surface). A parabola through the chosen
//! candidate's energy and its two neighbours' gives the sub-step offset.
//!
//! **Validity.** The move `p ← p + d n` may turn no face by more than `max_face_turn_deg` from
//! its hull orientation nor shrink it below a tenth of its hull area; the offsets of a failing
//! face's vertices are halved (up to eight times, then zeroed, which restores the previous
//! level's valid mesh). Flipped faces are therefore impossible for `max_face_turn_deg < 90`.

use super::visual_hull::{HULL_LEVEL, HullSettings, SilhouetteView, occupancy};
use crate::avatar::clothing_cut::{DepthBuffer, sample_mask};
use crate::config::{Checker, ConfigError, Validate};
use crate::geometry::{Csr, Mesh, face_cross, vertex_normals, vertex_vertex_adjacency};
use crate::{Error, Result};
use glam::{Vec2, Vec3};
use indicatif::ProgressBar;
use ndarray::Array3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// `[data.template.refine]`: the options of [`refine_template`] (module doc for the symbols).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RefineOptions {
    /// Run the refinement between the hull and the canonical template.
    pub enabled: bool,
    /// Coarse-to-fine levels.
    pub levels: usize,
    /// `a_0`: the deepest inward offset of the first level (metres).
    pub max_inward: f64,
    /// `b_0`: the farthest outward offset of the first level (metres).
    pub max_outward: f64,
    /// `K`: candidate offsets per level.
    pub candidates: usize,
    /// Each level's range is the previous one's times this.
    pub shrink: f64,
    /// `r`: the patch is `(2r+1)²` samples.
    pub patch_radius: usize,
    /// Patch spacing in pixels of the vertex's views.
    pub patch_step: f64,
    /// Most frontal views kept per vertex.
    pub max_views: usize,
    /// Fewest views for a vertex to have a data term.
    pub min_views: usize,
    /// Cosine between the normal and the direction to the camera below which a view is dropped.
    pub min_cos: f64,
    /// A vertex is visible when its depth is at most the z-buffer's plus this (metres).
    pub depth_tolerance: f64,
    /// `ε`: per-value variance floor of the patch normalisation (colours in [0, 1]).
    pub ncc_floor: f64,
    /// Fraction of the pairwise correlations (the best) averaged in the score.
    pub keep_pairs: f64,
    /// A vertex whose best candidate scores above this has no match: no data term.
    pub max_cost: f64,
    /// `β`: weight of the offset field's slope.
    pub smoothness: f64,
    /// `α`: cost of each centimetre of displacement from the hull.
    pub hull_prior: f64,
    /// Jacobi sweeps of iterated conditional modes per level.
    pub sweeps: usize,
    /// One-ring averaging passes over the vertex normals.
    pub normal_smoothing: usize,
    /// The total inward offset stays below this fraction of the hull's thickness.
    pub thickness_fraction: f64,
    /// Largest turn of a face from its hull orientation (degrees).
    pub max_face_turn_deg: f64,
}

impl Default for RefineOptions {
    fn default() -> Self {
        Self {
            enabled: false,
            levels: 3,
            max_inward: 0.06,
            max_outward: 0.01,
            candidates: 25,
            shrink: 0.4,
            patch_radius: 2,
            patch_step: 1.0,
            max_views: 8,
            min_views: 3,
            min_cos: 0.5,
            depth_tolerance: 0.01,
            ncc_floor: 1e-4,
            keep_pairs: 0.5,
            max_cost: 0.5,
            smoothness: 0.3,
            hull_prior: 0.02,
            sweeps: 10,
            normal_smoothing: 3,
            thickness_fraction: 0.45,
            max_face_turn_deg: 75.0,
        }
    }
}

impl Validate for RefineOptions {
    fn validate(&self, check: &mut Checker) -> std::result::Result<(), ConfigError> {
        check.range("levels", self.levels, 1, 10)?;
        check.range("max_inward", self.max_inward, 0.0, 0.5)?;
        check.range("max_outward", self.max_outward, 0.0, 0.1)?;
        if self.max_inward + self.max_outward <= 0.0 {
            return Err(check.error(
                "max_inward",
                "max_inward + max_outward > 0 (a search range)",
                self.max_inward,
            ));
        }
        check.range("candidates", self.candidates, 3, 201)?;
        check.range("shrink", self.shrink, 0.05, 1.0)?;
        check.range("patch_radius", self.patch_radius, 1, 5)?;
        check.range("patch_step", self.patch_step, 0.25, 8.0)?;
        check.range("max_views", self.max_views, 2, 64)?;
        check.range("min_views", self.min_views, 2, self.max_views)?;
        check.range("min_cos", self.min_cos, 0.0, 0.99)?;
        check.range("depth_tolerance", self.depth_tolerance, 0.0, 1.0)?;
        check.range("ncc_floor", self.ncc_floor, 0.0, 1.0)?;
        check.range("keep_pairs", self.keep_pairs, 0.01, 1.0)?;
        check.range("max_cost", self.max_cost, 0.0, 2.0)?;
        check.range("smoothness", self.smoothness, 0.0, 1000.0)?;
        check.range("hull_prior", self.hull_prior, 0.0, 10.0)?;
        check.range("sweeps", self.sweeps, 0, 1000)?;
        check.range("normal_smoothing", self.normal_smoothing, 0, 100)?;
        check.range("thickness_fraction", self.thickness_fraction, 0.0, 1.0)?;
        check.range("max_face_turn_deg", self.max_face_turn_deg, 1.0, 89.0)?;
        Ok(())
    }
}

/// One level's figures (metres, seconds).
#[derive(Debug, Clone, Serialize)]
pub struct RefineLevel {
    /// `a_ℓ` and `b_ℓ`, and the candidates' spacing.
    pub inward_range: f64,
    pub outward_range: f64,
    pub step: f64,
    /// Vertices seen by at least `min_views` views.
    pub vertices_seen: usize,
    /// ... of which some candidate scored at most `max_cost` (with a data term).
    pub vertices_matched: usize,
    /// Mean number of views of those vertices.
    pub mean_views: f64,
    /// Mean |offset| over all vertices, and the extremes.
    pub mean_abs_offset: f64,
    pub max_inward_offset: f64,
    pub max_outward_offset: f64,
    /// Vertices moved by more than half a step.
    pub vertices_moved: usize,
    /// Vertices whose offset was reduced to keep the faces valid.
    pub vertices_backed_off: usize,
    pub seconds: f64,
}

/// What [`refine_template`] reports (`report.json`'s `refine`).
#[derive(Debug, Clone, Serialize)]
pub struct RefineReport {
    pub levels: Vec<RefineLevel>,
    /// Displacement from the hull (along the normals, summed over the levels): mean |·| over all
    /// vertices, the deepest inward and farthest outward.
    pub mean_abs_total_offset: f64,
    pub max_inward_total: f64,
    pub max_outward_total: f64,
    /// Vertices more than 2 mm from the hull.
    pub vertices_moved: usize,
    /// Smallest `n_f · n_f^hull` over the faces at the end (1 = none turned).
    pub min_face_cos: f64,
    pub seconds: f64,
}

/// A patch sample is on the subject where the view's mask is at least this.
const MASK_INSIDE: f32 = 0.5;

/// `ℓ₀` of the hull prior (metres): `hull_prior` is its cost per centimetre.
const PRIOR_LENGTH: f32 = 0.01;

/// An image's pixels, row-major RGB, for bilinear lookups.
#[derive(Clone, Copy)]
struct Image<'a> {
    width: usize,
    height: usize,
    data: &'a [f32],
}

impl Image<'_> {
    /// Bilinear colour at screen point `s` (pixel centres at integer + ½); `None` outside.
    #[inline]
    fn sample(&self, s: Vec2) -> Option<[f32; 3]> {
        let fx = s.x - 0.5;
        let fy = s.y - 0.5;
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (x0, y0) = (fx as usize, fy as usize);
        if x0 + 1 >= self.width || y0 + 1 >= self.height {
            return None;
        }
        let (tx, ty) = (fx - x0 as f32, fy - y0 as f32);
        let at = |x: usize, y: usize, ch: usize| self.data[(y * self.width + x) * 3 + ch];
        let mut out = [0.0; 3];
        for (ch, o) in out.iter_mut().enumerate() {
            let top = at(x0, y0, ch) * (1.0 - tx) + at(x0 + 1, y0, ch) * tx;
            let bottom = at(x0, y0 + 1, ch) * (1.0 - tx) + at(x0 + 1, y0 + 1, ch) * tx;
            *o = top * (1.0 - ty) + bottom * ty;
        }
        Some(out)
    }
}

/// Checks the views and images against each other.
fn check_inputs(mesh: &Mesh, views: &[SilhouetteView], images: &[Array3<f32>]) -> Result<()> {
    if views.len() != images.len() {
        return Err(Error::invalid(
            "photometric refinement",
            format!(
                "one image per view, got {} views and {} images",
                views.len(),
                images.len()
            ),
        ));
    }
    for (i, (v, img)) in views.iter().zip(images).enumerate() {
        let want = (v.camera.height as usize, v.camera.width as usize, 3);
        if img.dim() != want {
            return Err(Error::invalid(
                "photometric refinement",
                format!(
                    "view {i}: an RGB image of {}x{}x3 for its {}x{} camera, got {:?}",
                    want.1,
                    want.0,
                    v.camera.width,
                    v.camera.height,
                    img.dim()
                ),
            ));
        }
    }
    if mesh.vertex_count() == 0 || mesh.face_count() == 0 {
        return Err(Error::invalid("photometric refinement", "an empty mesh"));
    }
    Ok(())
}

/// Vertex normals smoothed by `passes` one-ring averages (module doc).
fn smoothed_normals(mesh: &Mesh, adjacency: &Csr, passes: usize) -> Vec<Vec3> {
    let mut normals = vertex_normals(mesh);
    for _ in 0..passes {
        normals = (0..normals.len())
            .map(|v| {
                let sum = adjacency
                    .row(v)
                    .iter()
                    .fold(normals[v], |s, &u| s + normals[u as usize]);
                let n = sum.normalize_or_zero();
                if n == Vec3::ZERO { normals[v] } else { n }
            })
            .collect();
    }
    normals
}

/// Mean length of the edges at each vertex (1 where a vertex has none).
fn mean_edge_lengths(positions: &[Vec3], adjacency: &Csr) -> Vec<f32> {
    (0..positions.len())
        .map(|v| {
            let row = adjacency.row(v);
            if row.is_empty() {
                return 1.0;
            }
            let sum: f32 = row
                .iter()
                .map(|&u| positions[v].distance(positions[u as usize]))
                .sum();
            (sum / row.len() as f32).max(1e-6)
        })
        .collect()
}

/// `T_v` of the module doc: distance along `−n` from `p` to where the hull's occupancy first
/// drops to ½, searched from 1 cm in, up to `limit`.
fn hull_thickness(
    views: &[SilhouetteView],
    hull: &HullSettings,
    p: Vec3,
    n: Vec3,
    limit: f32,
) -> f32 {
    const START: f32 = 0.01;
    const STEP: f32 = 0.0025;
    let mut t = START;
    while t < limit {
        if occupancy(views, p - t * n, hull.max_misses, hull.min_views) <= HULL_LEVEL {
            return t;
        }
        t += STEP;
    }
    limit
}

/// Two unit tangents completing `n` to an orthonormal frame.
fn tangents(n: Vec3) -> (Vec3, Vec3) {
    let a = if n.x.abs() < 0.9 { Vec3::X } else { Vec3::Y };
    let t1 = n.cross(a).normalize_or_zero();
    (t1, n.cross(t1))
}

/// One camera with what the per-vertex search needs of it.
struct SearchView<'a> {
    view: &'a SilhouetteView,
    centre: Vec3,
    image: Image<'a>,
    depth: DepthBuffer,
}

/// The data term of one vertex at one level.
struct VertexCost {
    /// `C_v(d_k)` per candidate; `INFINITY` for excluded candidates.
    cost: Vec<f32>,
    /// Views that saw the vertex (0 when fewer than `min_views`).
    views: usize,
    /// Whether some candidate scored at most `max_cost` (else `cost` is flat).
    matched: bool,
}

/// Scratch of [`vertex_cost`].
struct Patches {
    /// Normalised patch of each view, `3(2r+1)²` values each.
    values: Vec<f32>,
    valid: Vec<bool>,
    pairs: Vec<f32>,
}

/// `C_v(d_k)` for every candidate `k` (module doc), `min_offset` the most negative offset
/// the thickness cap allows.
fn vertex_cost(
    p: Vec3,
    n: Vec3,
    views: &[SearchView],
    offsets: &[f32],
    min_offset: f32,
    options: &RefineOptions,
) -> VertexCost {
    let no_data = |views: usize| VertexCost {
        cost: offsets
            .iter()
            .map(|&d| if d < min_offset { f32::INFINITY } else { 1.0 })
            .collect(),
        views,
        matched: false,
    };
    let mut seen: Vec<(f32, usize, f32)> = Vec::new();
    for (c, sv) in views.iter().enumerate() {
        let to = sv.centre - p;
        let cos = n.dot(to) / to.length().max(1e-9);
        if cos < options.min_cos as f32 {
            continue;
        }
        let camera = &sv.view.camera;
        let Some(s) = camera.project(p) else {
            continue;
        };
        let Some(front) = sv.depth.at(s) else {
            continue;
        };
        let z = camera.to_camera(p).z;
        if z > front + options.depth_tolerance as f32 {
            continue;
        }
        seen.push((cos, c, z / camera.fx));
    }
    if seen.len() < options.min_views {
        return no_data(0);
    }
    seen.sort_by(|a, b| b.0.total_cmp(&a.0));
    seen.truncate(options.max_views);
    let footprint = seen.iter().map(|s| s.2).sum::<f32>() / seen.len() as f32;
    let spacing = options.patch_step as f32 * footprint;
    let (t1, t2) = tangents(n);
    let r = options.patch_radius as i32;
    let samples = ((2 * r + 1) * (2 * r + 1)) as usize;
    let len = 3 * samples;
    let floor = options.ncc_floor as f32 * len as f32;
    let mut scratch = Patches {
        values: vec![0.0; seen.len() * len],
        valid: vec![false; seen.len()],
        pairs: Vec::with_capacity(seen.len() * seen.len() / 2),
    };
    let cost: Vec<f32> = offsets
        .iter()
        .map(|&d| {
            if d < min_offset {
                return f32::INFINITY;
            }
            let q = p + d * n;
            for (slot, &(_, c, _)) in seen.iter().enumerate() {
                let sv = &views[c];
                let patch = &mut scratch.values[slot * len..(slot + 1) * len];
                scratch.valid[slot] =
                    read_patch(sv, q, t1 * spacing, t2 * spacing, r, patch, floor);
            }
            let valid = scratch.valid.iter().filter(|&&v| v).count();
            if valid < options.min_views {
                return 1.0;
            }
            scratch.pairs.clear();
            for a in 0..seen.len() {
                if !scratch.valid[a] {
                    continue;
                }
                let pa = &scratch.values[a * len..(a + 1) * len];
                for b in a + 1..seen.len() {
                    if !scratch.valid[b] {
                        continue;
                    }
                    let pb = &scratch.values[b * len..(b + 1) * len];
                    scratch
                        .pairs
                        .push(pa.iter().zip(pb).map(|(x, y)| x * y).sum::<f32>());
                }
            }
            scratch.pairs.sort_by(|a, b| b.total_cmp(a));
            let keep = ((options.keep_pairs * scratch.pairs.len() as f64).ceil() as usize)
                .clamp(1, scratch.pairs.len());
            1.0 - scratch.pairs[..keep].iter().sum::<f32>() / keep as f32
        })
        .collect();
    let best = cost.iter().copied().fold(f32::INFINITY, f32::min);
    if best > options.max_cost as f32 {
        return VertexCost {
            matched: false,
            ..no_data(seen.len())
        };
    }
    VertexCost {
        cost,
        views: seen.len(),
        matched: true,
    }
}

/// Reads the patch around `q` (steps `u`, `v`, radius `r`) in one view into `out`, centred per
/// channel and normalised with the variance floor `floor`; false when a sample leaves the image
/// or the view's silhouette (mask below [`MASK_INSIDE`]).
fn read_patch(
    sv: &SearchView,
    q: Vec3,
    u: Vec3,
    v: Vec3,
    r: i32,
    out: &mut [f32],
    floor: f32,
) -> bool {
    let camera = &sv.view.camera;
    let mut k = 0;
    let mut mean = [0.0f32; 3];
    for j in -r..=r {
        for i in -r..=r {
            let x = q + i as f32 * u + j as f32 * v;
            let Some(s) = camera.project(x) else {
                return false;
            };
            // Off the silhouette the patch would read the background: the occluding contour
            // moves with the viewpoint, so it is no texture of the surface.
            if sample_mask(&sv.view.mask, s) < MASK_INSIDE {
                return false;
            }
            let Some(colour) = sv.image.sample(s) else {
                return false;
            };
            out[k..k + 3].copy_from_slice(&colour);
            for (m, c) in mean.iter_mut().zip(colour) {
                *m += c;
            }
            k += 3;
        }
    }
    let samples = (k / 3) as f32;
    let mut norm = 0.0f32;
    for (idx, value) in out.iter_mut().enumerate() {
        *value -= mean[idx % 3] / samples;
        norm += *value * *value;
    }
    let scale = 1.0 / (norm + floor).sqrt().max(1e-12);
    for value in out.iter_mut() {
        *value *= scale;
    }
    true
}

/// The labelling of the module doc's regularisation: per vertex, the offset (metres) of
/// `argmin_k C_v(d_k) + β ((d_k − d̄_v)/e_v)²` after `sweeps` Jacobi sweeps, refined by a parabola.
fn regularised_offsets(
    costs: &[VertexCost],
    offsets: &[f32],
    totals: &[f32],
    adjacency: &Csr,
    edge_lengths: &[f32],
    options: &RefineOptions,
) -> Vec<f32> {
    let beta = options.smoothness as f32;
    let span = (offsets[offsets.len() - 1] - offsets[0]).max(1e-9);
    // Ties go to the candidate nearest the current surface.
    let tie = |k: usize| 1e-4 * offsets[k].abs() / span;
    let alpha = options.hull_prior as f32 / PRIOR_LENGTH;
    let data = |v: usize, k: usize| costs[v].cost[k] + alpha * (totals[v] + offsets[k]).abs();
    let energy = |v: usize, k: usize, mean: f32| {
        let slope = (offsets[k] - mean) / edge_lengths[v];
        data(v, k) + beta * slope * slope
    };
    let argmin = |v: usize, mean: Option<f32>| {
        (0..offsets.len())
            .map(|k| {
                let e = match mean {
                    Some(m) => energy(v, k, m),
                    None => data(v, k),
                };
                (k, e + tie(k))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(0, |(k, _)| k)
    };
    let neighbour_mean = |v: usize, labels: &[usize]| {
        let row = adjacency.row(v);
        if row.is_empty() {
            offsets[labels[v]]
        } else {
            row.iter()
                .map(|&u| offsets[labels[u as usize]])
                .sum::<f32>()
                / row.len() as f32
        }
    };
    let mut labels: Vec<usize> = (0..costs.len())
        .into_par_iter()
        .map(|v| argmin(v, None))
        .collect();
    for _ in 0..options.sweeps {
        labels = (0..costs.len())
            .into_par_iter()
            .map(|v| argmin(v, Some(neighbour_mean(v, &labels))))
            .collect();
    }
    let step = span / (offsets.len() - 1) as f32;
    (0..costs.len())
        .into_par_iter()
        .map(|v| {
            let k = labels[v];
            let mean = neighbour_mean(v, &labels);
            let d = offsets[k];
            if k == 0 || k + 1 == offsets.len() {
                return d;
            }
            let (e0, e1, e2) = (
                energy(v, k - 1, mean),
                energy(v, k, mean),
                energy(v, k + 1, mean),
            );
            let curvature = e0 - 2.0 * e1 + e2;
            if !(e0.is_finite() && e2.is_finite()) || curvature <= 1e-9 {
                return d;
            }
            d + (0.5 * (e0 - e2) / curvature).clamp(-0.5, 0.5) * step
        })
        .collect()
}

/// The module doc's validity rule: halves (then zeroes) the offsets of the vertices of faces
/// that `positions + offset · normal` would turn by more than `min_cos` or shrink below a tenth
/// of their hull area. Returns the offsets kept and how many vertices were reduced.
fn keep_faces_valid(
    positions: &[Vec3],
    faces: &[[u32; 3]],
    normals: &[Vec3],
    mut offsets: Vec<f32>,
    hull_cross: &[Vec3],
    min_cos: f32,
) -> (Vec<f32>, usize) {
    let mut reduced = vec![false; positions.len()];
    for attempt in 0..=8 {
        let moved: Vec<Vec3> = positions
            .iter()
            .zip(normals)
            .zip(&offsets)
            .map(|((&p, &n), &d)| p + d * n)
            .collect();
        let bad: Vec<usize> = (0..faces.len())
            .filter(|&f| !face_valid(&moved, faces[f], hull_cross[f], min_cos))
            .collect();
        if bad.is_empty() {
            break;
        }
        for f in bad {
            for &v in &faces[f] {
                let v = v as usize;
                reduced[v] = true;
                offsets[v] = if attempt < 8 { 0.5 * offsets[v] } else { 0.0 };
            }
        }
    }
    (offsets, reduced.iter().filter(|&&r| r).count())
}

/// A face keeps its orientation (`n_f · n_f^hull ≥ min_cos`) and a tenth of its hull area.
fn face_valid(positions: &[Vec3], face: [u32; 3], hull_cross: Vec3, min_cos: f32) -> bool {
    let hull_len = hull_cross.length();
    if hull_len <= 1e-12 {
        return true;
    }
    let [a, b, c] = face.map(|v| positions[v as usize]);
    let cross = (b - a).cross(c - a);
    let len = cross.length();
    len >= 0.1 * hull_len && cross.dot(hull_cross) >= min_cos * len * hull_len
}

/// Refines `mesh` (the posed hull, world space) against the `images` (`[H, W, 3]` RGB in [0, 1],
/// one per view of `views`, whose masks define the hull under `hull`'s `max_misses` and
/// `min_views`) as the module doc describes, advancing `progress` by one per level. Returns the
/// refined mesh (same faces) and its report; errors on images that do not match their cameras.
pub fn refine_template(
    mesh: &Mesh,
    views: &[SilhouetteView],
    images: &[Array3<f32>],
    hull: &HullSettings,
    options: &RefineOptions,
    progress: &ProgressBar,
) -> Result<(Mesh, RefineReport)> {
    check_inputs(mesh, views, images)?;
    let start = Instant::now();
    let adjacency = vertex_vertex_adjacency(mesh);
    let faces = &mesh.faces;
    let hull_cross: Vec<Vec3> = (0..mesh.face_count())
        .map(|f| face_cross(mesh, f))
        .collect();
    let min_face_cos = (options.max_face_turn_deg as f32).to_radians().cos();
    let standard: Vec<_> = images.iter().map(|i| i.as_standard_layout()).collect();
    let images: Vec<Image> = standard
        .iter()
        .map(|i| {
            Ok(Image {
                width: i.dim().1,
                height: i.dim().0,
                data: i.as_slice().ok_or_else(|| {
                    Error::invalid("photometric refinement", "contiguous RGB images")
                })?,
            })
        })
        .collect::<Result<_>>()?;
    let normals = smoothed_normals(mesh, &adjacency, options.normal_smoothing);
    let fraction = options.thickness_fraction as f32;
    let inward_cap: Vec<f32> = if fraction > 0.0 {
        let limit = (options.max_inward as f32 / fraction).min(2.0);
        mesh.positions
            .par_iter()
            .zip(&normals)
            .map(|(&p, &n)| fraction * hull_thickness(views, hull, p, n, limit))
            .collect()
    } else {
        vec![0.0; mesh.vertex_count()]
    };
    let mut positions = mesh.positions.clone();
    let mut total = vec![0.0f32; positions.len()];
    let mut levels = Vec::with_capacity(options.levels);
    progress.set_length(options.levels as u64);
    progress.set_position(0);
    for level in 0..options.levels {
        let clock = Instant::now();
        let current = mesh.with_positions(positions.clone())?;
        let normals = smoothed_normals(&current, &adjacency, options.normal_smoothing);
        let edge_lengths = mean_edge_lengths(&positions, &adjacency);
        let search: Vec<SearchView> = views
            .par_iter()
            .zip(images.par_iter())
            .map(|(view, image)| SearchView {
                view,
                centre: view.camera.center(),
                image: *image,
                depth: DepthBuffer::render(&positions, faces, &view.camera),
            })
            .collect();
        let scale = options.shrink.powi(level as i32);
        let (a, b) = (options.max_inward * scale, options.max_outward * scale);
        let k = options.candidates;
        let offsets: Vec<f32> = (0..k)
            .map(|i| (-a + i as f64 * (a + b) / (k - 1) as f64) as f32)
            .collect();
        let costs: Vec<VertexCost> = (0..positions.len())
            .into_par_iter()
            .map(|v| {
                let min_offset = -(inward_cap[v] + total[v]).max(0.0);
                vertex_cost(
                    positions[v],
                    normals[v],
                    &search,
                    &offsets,
                    min_offset,
                    options,
                )
            })
            .collect();
        let proposed =
            regularised_offsets(&costs, &offsets, &total, &adjacency, &edge_lengths, options);
        // Stay within the thickness cap after the parabola's sub-step.
        let proposed: Vec<f32> = proposed
            .iter()
            .enumerate()
            .map(|(v, &d)| d.max(-(inward_cap[v] + total[v]).max(0.0)))
            .collect();
        let (offset, backed_off) = keep_faces_valid(
            &positions,
            faces,
            &normals,
            proposed,
            &hull_cross,
            min_face_cos,
        );
        for v in 0..positions.len() {
            positions[v] += offset[v] * normals[v];
            total[v] += offset[v];
        }
        let with_data: Vec<&VertexCost> = costs.iter().filter(|c| c.views > 0).collect();
        let step = (a + b) / (k - 1) as f64;
        levels.push(RefineLevel {
            inward_range: a,
            outward_range: b,
            step,
            vertices_seen: with_data.len(),
            vertices_matched: costs.iter().filter(|c| c.matched).count(),
            mean_views: with_data.iter().map(|c| c.views as f64).sum::<f64>()
                / with_data.len().max(1) as f64,
            mean_abs_offset: mean_abs(&offset),
            max_inward_offset: -(offset.iter().copied().fold(0.0f32, f32::min) as f64),
            max_outward_offset: offset.iter().copied().fold(0.0f32, f32::max) as f64,
            vertices_moved: offset
                .iter()
                .filter(|d| (d.abs() as f64) > 0.5 * step)
                .count(),
            vertices_backed_off: backed_off,
            seconds: clock.elapsed().as_secs_f64(),
        });
        progress.inc(1);
    }
    let refined = mesh.with_positions(positions)?;
    let min_face_cos_seen = (0..refined.face_count())
        .map(|f| {
            let (now, before) = (face_cross(&refined, f), hull_cross[f]);
            let denom = now.length() * before.length();
            if denom > 0.0 {
                now.dot(before) / denom
            } else {
                1.0
            }
        })
        .fold(1.0f32, f32::min);
    let report = RefineReport {
        levels,
        mean_abs_total_offset: mean_abs(&total),
        max_inward_total: -(total.iter().copied().fold(0.0f32, f32::min) as f64),
        max_outward_total: total.iter().copied().fold(0.0f32, f32::max) as f64,
        vertices_moved: total.iter().filter(|d| d.abs() > 0.002).count(),
        min_face_cos: min_face_cos_seen as f64,
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok((refined, report))
}

fn mean_abs(values: &[f32]) -> f64 {
    values.iter().map(|d| d.abs() as f64).sum::<f64>() / values.len().max(1) as f64
}
