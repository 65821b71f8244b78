//! The pinned waistband (`pica::cloth::pins`): the top boundary loop of a garment whose top edge
//! is jagged (as a cut from masks is), not the vertices near its single highest point; holes and
//! islands too small to be openings ignored; closed meshes by the height band.

use glam::Vec3;
use pica::cloth::pins::{PinRule, highest_band, waistband};

const ROWS: usize = 13;
const SEGMENTS: usize = 48;
const ROW_SPACING: f32 = 0.05;

/// A flared skirt tube: `ROWS` rows of `SEGMENTS` vertices, row 0 the waist at y ≤ 0 with its
/// heights stepped down by up to `jitter` in 11 levels (`jitter·√(k/10)`) (a cut's jagged edge: 2 in 11 of its
/// vertices within 1 cm of the top at a 3 cm jitter), row `ROWS − 1` the hem.
fn skirt(jitter: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    for r in 0..ROWS {
        let radius = 0.15 + 0.02 * r as f32;
        for s in 0..SEGMENTS {
            let a = std::f32::consts::TAU * s as f32 / SEGMENTS as f32;
            let dy = if r == 0 {
                -jitter * (((7 * s) % 11) as f32 / 10.0).sqrt()
            } else {
                0.0
            };
            p.push(Vec3::new(
                radius * a.cos(),
                -ROW_SPACING * r as f32 + dy,
                radius * a.sin(),
            ));
        }
    }
    let id = |r: usize, s: usize| (r * SEGMENTS + s % SEGMENTS) as u32;
    let mut f = Vec::new();
    for r in 0..ROWS - 1 {
        for s in 0..SEGMENTS {
            f.push([id(r, s), id(r, s + 1), id(r + 1, s)]);
            f.push([id(r, s + 1), id(r + 1, s + 1), id(r + 1, s)]);
        }
    }
    (p, f)
}

fn top_row() -> Vec<usize> {
    (0..SEGMENTS).collect()
}

#[test]
fn a_jagged_waist_is_pinned_whole_where_the_height_band_pins_a_point() {
    let (p, f) = skirt(0.03);
    let (pins, rule) = waistband(&p, &f, 0.01);
    assert_eq!(rule, PinRule::TopLoop);
    // Rows are 5 cm apart and the waist is jagged by 3 cm: the 1 cm band holds the waist only.
    assert_eq!(pins, top_row());
    // The height rule on the same garment: a few waist vertices, the garment hangs from them.
    let old = highest_band(&p, 0.01);
    assert!(
        !old.is_empty() && old.len() * 4 < SEGMENTS,
        "the height band pins {} of the {SEGMENTS} waist vertices",
        old.len()
    );
    // A level waist: both rules agree (the synthetic captures' procedural garments).
    let (p, f) = skirt(0.0);
    assert_eq!(waistband(&p, &f, 0.01).0, highest_band(&p, 0.01));
}

#[test]
fn the_band_takes_every_vertex_within_its_width_of_the_waist_loop() {
    let (p, f) = skirt(0.03);
    let band = 0.055;
    let (pins, _) = waistband(&p, &f, band);
    // Reference from the construction: the waist is row 0 (not read off the mesh's boundary).
    let waist: Vec<Vec3> = top_row().iter().map(|&v| p[v]).collect();
    let expected: Vec<usize> = (0..p.len())
        .filter(|&v| waist.iter().any(|w| ((p[v] - *w).length() as f64) <= band))
        .collect();
    assert_eq!(pins, expected);
    // Row 1 (2–5.4 cm from the waist vertex above it) is inside the band, row 2 (≥ 7 cm below
    // the waist) and the hem are not.
    assert!((SEGMENTS..2 * SEGMENTS).all(|v| pins.contains(&v)));
    assert!(pins.iter().all(|&v| v < 2 * SEGMENTS));
    // A negative or non-finite width pins the loop alone.
    assert_eq!(waistband(&p, &f, -1.0).0, top_row());
    assert_eq!(waistband(&p, &f, f64::NAN).0, top_row());
}

#[test]
fn a_small_island_above_the_waist_is_not_an_opening() {
    let (mut p, mut f) = skirt(0.03);
    // A 2 cm patch floating 5 cm above the waist (a fleck a mask cut can leave): its boundary
    // loop is the highest but 8 cm around, under a tenth of the waist's ≈ 0.94 m.
    let base = p.len() as u32;
    for (x, z) in [(0.0, 0.0), (0.02, 0.0), (0.02, 0.02), (0.0, 0.02)] {
        p.push(Vec3::new(x, 0.05, z));
    }
    f.push([base, base + 2, base + 1]);
    f.push([base, base + 3, base + 2]);
    let (pins, rule) = waistband(&p, &f, 0.01);
    assert_eq!(rule, PinRule::TopLoop);
    assert_eq!(pins, top_row());
}

#[test]
fn a_closed_garment_falls_back_to_the_height_band() {
    let sphere = pica::geometry::icosphere(2, 0.3);
    let (pins, rule) = waistband(&sphere.positions, &sphere.faces, 0.05);
    assert_eq!(rule, PinRule::HeightBand);
    assert_eq!(pins, highest_band(&sphere.positions, 0.05));
    assert!(!pins.is_empty() && pins.len() < sphere.positions.len() / 4);
    // Faces that index past the vertices: no loop is read, the height band still answers.
    let (pins, rule) = waistband(&sphere.positions, &[[0, 1, 100_000]], 0.05);
    assert_eq!(rule, PinRule::HeightBand);
    assert_eq!(pins, highest_band(&sphere.positions, 0.05));
}

/// `waist`: the top loop where the top opening is skinned near the root of the kinematic tree
/// (a skirt's waist at depth ≈ 1), the height band where it is skinned high in it (a neckline
/// at depth ≈ 4) and where no depth is given or its length is wrong. Only the top opening's
/// depth counts: a deep hem does not change the verdict.
#[test]
fn the_waist_rule_pins_a_waist_by_its_loop_and_a_neckline_by_the_height_band() {
    use pica::cloth::pins::{WAIST_DEPTH, pinned_vertices_skinned};
    let (p, f) = skirt(0.03);
    let band = highest_band(&p, 0.01);
    let rows = |top: f32, rest: f32| -> Vec<f32> {
        (0..p.len())
            .map(|v| if v < SEGMENTS { top } else { rest })
            .collect()
    };
    let pins = |depth: Option<&[f32]>| pinned_vertices_skinned(&p, &f, 0.01, PinRule::Waist, depth);
    let waist = rows(1.0, 3.0);
    assert_eq!(pins(Some(&waist)), (top_row(), PinRule::TopLoop));
    let at_limit = rows(WAIST_DEPTH, 6.0);
    assert_eq!(pins(Some(&at_limit)).1, PinRule::TopLoop);
    let neckline = rows(4.0, 0.0);
    assert_eq!(pins(Some(&neckline)), (band.clone(), PinRule::HeightBand));
    assert_eq!(pins(None), (band.clone(), PinRule::HeightBand));
    assert_eq!(pins(Some(&waist[1..])), (band, PinRule::HeightBand));
    assert_eq!("waist".parse::<PinRule>().unwrap(), PinRule::Waist);
}
