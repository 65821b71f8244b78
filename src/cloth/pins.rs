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
//! Which rule a driver uses is [`PinRule`]; the default is still the height band. The top loop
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
}

impl std::str::FromStr for PinRule {
    type Err = crate::Error;
    fn from_str(s: &str) -> crate::Result<Self> {
        match s {
            "height-band" => Ok(Self::HeightBand),
            "top-loop" => Ok(Self::TopLoop),
            _ => Err(crate::Error::invalid(
                "pin rule",
                format!("\"height-band\" or \"top-loop\", got {s:?}"),
            )),
        }
    }
}

/// The pinned vertices under `rule`, and the rule that applied (a closed mesh has no top loop).
pub fn pinned_vertices(
    positions: &[Vec3],
    faces: &[[u32; 3]],
    band: f64,
    rule: PinRule,
) -> (Vec<usize>, PinRule) {
    match rule {
        PinRule::HeightBand => (highest_band(positions, band), PinRule::HeightBand),
        PinRule::TopLoop => waistband(positions, faces, band),
    }
}

/// The pinned waistband of a garment (module doc): sorted vertex indices, and the rule used.
/// `band` is in the positions' unit (metres); a negative or non-finite band pins the loop only.
pub fn waistband(positions: &[Vec3], faces: &[[u32; 3]], band: f64) -> (Vec<usize>, PinRule) {
    let band = if band.is_finite() { band.max(0.0) } else { 0.0 } as f32;
    let Some(waist) = top_opening(positions, faces) else {
        return (highest_band(positions, band as f64), PinRule::HeightBand);
    };
    let ring: Vec<Vec3> = waist.iter().map(|&v| positions[v as usize]).collect();
    let mut on_ring = vec![false; positions.len()];
    for &v in &waist {
        on_ring[v as usize] = true;
    }
    let pinned = (0..positions.len())
        .filter(|&v| {
            on_ring[v]
                || ring
                    .iter()
                    .any(|r| (positions[v] - *r).length_squared() <= band * band)
        })
        .collect();
    (pinned, PinRule::TopLoop)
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
