//! Which garment vertices are pinned to the body: the waistband.
//!
//! A skirt or a pair of trousers is held at the waist by its band, so the physics drivers pin
//! the garment's **top boundary loop** (HOOD pins the waist ring of its skirts and trousers the
//! same way) to its skinned pose. The rule, for a garment mesh `(x, F)` and a band width `b`:
//!
//! 1. the boundary loops of `F` (edges with one incident face, chained; see
//!    [`crate::geometry::boundary_loops`]), each with its perimeter `L` and the mean height
//!    `ȳ` of its vertices;
//! 2. the loops with `L ≥ 0.1 · max L` are the garment's openings (waist, hem, cuffs, neck;
//!    the threshold drops the small holes a cut from masks can leave);
//! 3. the waist is the opening with the greatest `ȳ`;
//! 4. pinned: the waist loop's vertices and every vertex within `b` (Euclidean) of one of them.
//!
//! A mesh without a boundary (closed) has no opening: there every vertex within `b` of the
//! highest vertex's height is pinned ([`highest_band`], the rule the synthetic captures
//! simulate their procedural garments with, whose tops are one row at one height).
//!
//! Which rule a driver uses is [`PinRule`]; the default is still the height band.
//! [`PinRule::Waist`] takes the top loop only where the garment's top opening is skinned to
//! the pelvis (a waist), so a top keeps the height band. The top loop
//! holds a skirt by its whole waist, which helps walks and the GNN and lets more of the
//! reconstruction fit's steps converge, but it holds a top by its whole neckline on the
//! shoulders' LBS, where the solver then fails to converge in half the frames of a try-on, and
//! it stops a skirt's waist from sliding in deep squats (README, "Robustness").
//!
//! Why not the height band alone: a garment cut from a template or from the body surface has a
//! jagged top edge, centimetres up and down, so the vertices within 1 cm of its single highest
//! vertex are one or two of its waist's dozens (1 of 1,080 vertices on the A-line's template
//! cut) and the garment hangs from a point.

use crate::geometry::{Mesh, boundary_loops};
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Fraction of the longest boundary loop's perimeter below which a loop is a hole, not an
/// opening.
pub const OPENING_FRACTION: f32 = 0.1;

/// Which vertices a physics driver pins (`--pin-rule`, `fit.pin_rule`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PinRule {
    /// The vertices within the band of the highest vertex's height ([`highest_band`]).
    #[default]
    HeightBand,
    /// The top boundary loop and the vertices within the band of it ([`waistband`]; a closed
    /// mesh falls back to the height band).
    TopLoop,
    /// The top loop when it is a waist, else the height band: the top opening's vertices are
    /// skinned, on average, to joints at most [`WAIST_DEPTH`] levels below the root of the
    /// body's kinematic tree (pelvis, hips, lower back: a skirt's or trousers' waist), not to
    /// the upper spine, neck and collars (a top's neckline, which the top loop would hold on
    /// the shoulders' LBS). Needs the garment's skinning depth; without it, the height band.
    Waist,
}

/// The largest mean skinning depth ([`crate::avatar::Avatar::clothing_skinning_depth`]) of a
/// top opening that [`PinRule::Waist`] takes for a waist. Joint depths: SMPL pelvis 0, hips and
/// spine1 1, spine2 2, spine3 3, neck and collars 4; the CMU-named CC0 rig Hips 0, hip joints
/// and LowerBack 1, UpLegs and Spine 2, Spine1 3, Neck and shoulders 4. Measured on trained
/// avatars (CC0 rig, smoothed garment weights): the demo skirt's and the A-line's waists 0.86
/// and 0.87, the top's neckline 2.15; the threshold sits between them.
pub const WAIST_DEPTH: f32 = 1.5;

impl std::str::FromStr for PinRule {
    type Err = crate::Error;
    fn from_str(s: &str) -> crate::Result<Self> {
        match s {
            "height-band" => Ok(Self::HeightBand),
            "top-loop" => Ok(Self::TopLoop),
            "waist" => Ok(Self::Waist),
            _ => Err(crate::Error::invalid(
                "pin rule",
                format!("\"height-band\", \"top-loop\" or \"waist\", got {s:?}"),
            )),
        }
    }
}

/// The pinned vertices under `rule`, and the rule that applied (a closed mesh has no top loop;
/// [`PinRule::Waist`] applies as the top loop or the height band). Without a skinning depth
/// [`PinRule::Waist`] is the height band; see [`pinned_vertices_skinned`].
pub fn pinned_vertices(
    positions: &[Vec3],
    faces: &[[u32; 3]],
    band: f64,
    rule: PinRule,
) -> (Vec<usize>, PinRule) {
    pinned_vertices_skinned(positions, faces, band, rule, None)
}

/// [`pinned_vertices`] with each vertex's skinning depth (one per position; a wrong length
/// counts as none), which [`PinRule::Waist`] needs.
pub fn pinned_vertices_skinned(
    positions: &[Vec3],
    faces: &[[u32; 3]],
    band: f64,
    rule: PinRule,
    depth: Option<&[f32]>,
) -> (Vec<usize>, PinRule) {
    match rule {
        PinRule::HeightBand => (highest_band(positions, band), PinRule::HeightBand),
        PinRule::TopLoop => waistband(positions, faces, band),
        PinRule::Waist => {
            let waist = depth
                .filter(|d| d.len() == positions.len())
                .zip(top_opening(positions, faces))
                .filter(|(d, l)| {
                    let mean = l.iter().map(|&v| d[v as usize]).sum::<f32>() / l.len() as f32;
                    tracing::debug!(
                        "pin rule waist: the top opening's mean skinning depth is {mean} (a waist at most {WAIST_DEPTH})"
                    );
                    mean <= WAIST_DEPTH
                });
            match waist {
                Some((_, l)) => (pin_loop(positions, &l, band), PinRule::TopLoop),
                None => (highest_band(positions, band), PinRule::HeightBand),
            }
        }
    }
}

/// The pinned waistband of a garment (module doc): sorted vertex indices, and the rule used.
/// `band` is in the positions' unit (metres); a negative or non-finite band pins the loop only.
pub fn waistband(positions: &[Vec3], faces: &[[u32; 3]], band: f64) -> (Vec<usize>, PinRule) {
    match top_opening(positions, faces) {
        Some(waist) => (pin_loop(positions, &waist, band), PinRule::TopLoop),
        None => (highest_band(positions, clamped(band)), PinRule::HeightBand),
    }
}

/// A band of at least 0 (0 for a non-finite one).
fn clamped(band: f64) -> f64 {
    if band.is_finite() { band.max(0.0) } else { 0.0 }
}

/// The vertices of `ring` (a boundary loop) and every vertex within `band` of one of them;
/// a negative or non-finite band pins the loop only.
fn pin_loop(positions: &[Vec3], ring: &[u32], band: f64) -> Vec<usize> {
    let band = clamped(band) as f32;
    let points: Vec<Vec3> = ring.iter().map(|&v| positions[v as usize]).collect();
    let mut on_ring = vec![false; positions.len()];
    for &v in ring {
        on_ring[v as usize] = true;
    }
    (0..positions.len())
        .filter(|&v| {
            on_ring[v]
                || points
                    .iter()
                    .any(|r| (positions[v] - *r).length_squared() <= band * band)
        })
        .collect()
}

/// Vertices within `band` of the highest vertex's height (`y ≥ max y − band`).
pub fn highest_band(positions: &[Vec3], band: f64) -> Vec<usize> {
    let top = positions
        .iter()
        .map(|p| p.y as f64)
        .fold(f64::NEG_INFINITY, f64::max);
    (0..positions.len())
        .filter(|&v| positions[v].y as f64 >= top - band)
        .collect()
}

/// The boundary loop that is the garment's top opening (steps 1–3 of the module doc), or `None`
/// for a mesh without a boundary (or with indices out of range).
fn top_opening(positions: &[Vec3], faces: &[[u32; 3]]) -> Option<Vec<u32>> {
    let n = positions.len() as u32;
    if faces.iter().flatten().any(|&v| v >= n) {
        return None;
    }
    let mesh = Mesh {
        positions: positions.to_vec(),
        faces: faces.to_vec(),
    };
    let loops = boundary_loops(&mesh);
    let perimeter = |l: &[u32]| -> f32 {
        (0..l.len())
            .map(|i| (positions[l[(i + 1) % l.len()] as usize] - positions[l[i] as usize]).length())
            .sum()
    };
    let mean_height = |l: &[u32]| -> f32 {
        l.iter().map(|&v| positions[v as usize].y).sum::<f32>() / l.len() as f32
    };
    let perimeters: Vec<f32> = loops.iter().map(|l| perimeter(l)).collect();
    let longest = perimeters.iter().copied().fold(0.0f32, f32::max);
    loops
        .into_iter()
        .zip(perimeters)
        .filter(|(l, p)| l.len() >= 3 && *p >= OPENING_FRACTION * longest)
        .max_by(|(a, _), (b, _)| mean_height(a).total_cmp(&mean_height(b)))
        .map(|(l, _)| l)
}
