//! The fitted ring tube shared by the procedural garments ([`super::flared`], [`super::top`]):
//! `rows + 1` rings × `segments` vertices, open at both ends, around the vertical axis through
//! the centre `(x̄, z̄)` of the body samples near the top edge.
//!
//! Ring `k` sits at `y_k = y_top − (k/rows)(y_top − y_hem)`. Its radius at angle `θ` is
//! `r_k(θ) = max_{y ∈ [y_k, y_top]} ρ(θ, y) + clearance + flare · k/rows`, where `ρ(θ, y)` is
//! the largest horizontal distance from the axis of the body samples within the angular sector
//! of `θ` and 2 cm of `y` (a sector no sample reaches takes its nearest reached neighbours'
//! value): the tube clears the body at rest and hangs straight (or flares) below its widest
//! part. Quads are split along alternating diagonals; faces are wound with outward normals;
//! UVs are `(a/segments, k/rows)` with a seam column at `u = 1`.

use super::config::GarmentConfig;
use crate::body::BodyModel;
use crate::geometry::{Mesh, ObjMesh, ObjUvs};
use crate::{Error, Result};
use glam::{Vec2, Vec3};
use std::f32::consts::TAU;

/// Height half-window of a body slice, metres.
pub const SLICE_HALF_HEIGHT: f32 = 0.02;

/// The rest body's surface over the faces whose three vertices satisfy `keep`, sampled densely:
/// vertices, edge midpoints and centroids.
pub fn surface_samples(body: &BodyModel, keep: &[bool]) -> Vec<Vec3> {
    let vert = |v: u32| {
        let r = body.v_template.row(v as usize);
        Vec3::new(r[0], r[1], r[2])
    };
    let mut pts: Vec<Vec3> = Vec::new();
    for f in body
        .faces
        .iter()
        .filter(|f| f.iter().all(|&v| keep[v as usize]))
    {
        let [a, b, c] = f.map(vert);
        pts.extend([
            a,
            0.5 * (a + b),
            0.5 * (b + c),
            0.5 * (c + a),
            (a + b + c) / 3.0,
        ]);
    }
    pts
}

/// Shape of a fitted tube (module docs): edge heights in metres (`top > hem`), the gap to the
/// body, the extra radius at the hem, and the grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TubeShape {
    pub top: f32,
    pub hem: f32,
    pub clearance: f32,
    pub flare: f32,
    pub segments: usize,
    pub rows: usize,
}

impl TubeShape {
    /// The tube between heights `top` and `hem` with `flare`, taking the clearance and the
    /// grid from the `[garment]` config.
    pub fn for_garment(config: &GarmentConfig, top: f32, hem: f32, flare: f64) -> Self {
        Self {
            top,
            hem,
            clearance: config.clearance as f32,
            flare: flare as f32,
            segments: config.segments,
            rows: config.rows,
        }
    }
}

/// Builds the tube of `shape` around the body samples `pts` (module docs). `what` names the
/// garment in errors, `samples` the body part sampled and `edge` the top edge; `group` is the
/// OBJ group name.
pub fn fitted_tube(
    mut pts: Vec<Vec3>,
    shape: &TubeShape,
    what: &str,
    samples: &str,
    edge: &str,
    group: &str,
) -> Result<ObjMesh> {
    let (top, hem) = (shape.top, shape.hem);
    pts.retain(|p| p.y <= top + SLICE_HALF_HEIGHT && p.y >= hem - SLICE_HALF_HEIGHT);
    let near_top: Vec<&Vec3> = pts
        .iter()
        .filter(|p| (p.y - top).abs() <= 4.0 * SLICE_HALF_HEIGHT)
        .collect();
    if near_top.is_empty() {
        return Err(Error::invalid(
            what,
            format!("no {samples} of the body near the {edge} height {top:.3} m"),
        ));
    }
    let axis = near_top
        .iter()
        .fold(Vec2::ZERO, |a, p| a + Vec2::new(p.x, p.z))
        / near_top.len() as f32;
    let (segs, rows) = (shape.segments, shape.rows);
    let sector = |p: &Vec3| {
        let a = (p.z - axis.y).atan2(p.x - axis.x).rem_euclid(TAU);
        ((a / TAU * segs as f32).round() as usize) % segs
    };
    let ring_y = |k: usize| top - (k as f32 / rows as f32) * (top - hem);
    // ρ(θ_a, y_k) per ring and sector, then the running maximum from the top down.
    let mut reach = vec![0.0f32; segs];
    let mut positions = Vec::with_capacity((rows + 1) * segs);
    for k in 0..=rows {
        let y = ring_y(k);
        for p in pts.iter().filter(|p| (p.y - y).abs() <= SLICE_HALF_HEIGHT) {
            // A vertex covers its own sector and both neighbours (no gaps between sectors).
            let s = sector(p);
            let d = Vec2::new(p.x - axis.x, p.z - axis.y).length();
            for o in [segs - 1, 0, 1] {
                let i = (s + o) % segs;
                reach[i] = reach[i].max(d);
            }
        }
        fill_empty_sectors(&mut reach);
        let flare = shape.flare * k as f32 / rows as f32;
        for (a, r) in reach.iter().enumerate() {
            let t = TAU * a as f32 / segs as f32;
            let radius = r + shape.clearance + flare;
            positions.push(Vec3::new(
                axis.x + radius * t.cos(),
                y,
                axis.y + radius * t.sin(),
            ));
        }
    }
    let id = |k: usize, a: usize| (k * segs + a % segs) as u32;
    let uv_id = |k: usize, a: usize| (k * (segs + 1) + a) as u32;
    let mut faces = Vec::with_capacity(2 * rows * segs);
    let mut uv_faces = Vec::with_capacity(2 * rows * segs);
    for k in 0..rows {
        for a in 0..segs {
            // Angle grows from +x towards +z and k grows downwards: (k,a) → (k+1,a+1) → (k+1,a)
            // is counter-clockwise seen from outside.
            let (p, q, r, s) = (id(k, a), id(k + 1, a), id(k + 1, a + 1), id(k, a + 1));
            let (tp, tq, tr, ts) = (
                uv_id(k, a),
                uv_id(k + 1, a),
                uv_id(k + 1, a + 1),
                uv_id(k, a + 1),
            );
            if (k + a) % 2 == 0 {
                faces.extend([[p, r, q], [p, s, r]]);
                uv_faces.extend([[tp, tr, tq], [tp, ts, tr]]);
            } else {
                faces.extend([[p, s, q], [q, s, r]]);
                uv_faces.extend([[tp, ts, tq], [tq, ts, tr]]);
            }
        }
    }
    let coords = (0..=rows)
        .flat_map(|k| {
            (0..=segs).map(move |a| Vec2::new(a as f32 / segs as f32, k as f32 / rows as f32))
        })
        .collect();
    let n = faces.len();
    Ok(ObjMesh {
        mesh: Mesh::new(positions, faces)?,
        uvs: Some(ObjUvs {
            coords,
            faces: uv_faces,
        }),
        groups: vec![group.into()],
        face_groups: vec![0; n],
    })
}

/// Sectors that no body point reached take the larger of their nearest reached neighbours on
/// either side (circularly); all stay 0 when none was reached.
fn fill_empty_sectors(reach: &mut [f32]) {
    let n = reach.len();
    if reach.iter().all(|&r| r == 0.0) {
        return;
    }
    let src = reach.to_vec();
    for i in 0..n {
        if src[i] > 0.0 {
            continue;
        }
        let next = (1..n)
            .map(|d| src[(i + d) % n])
            .find(|&r| r > 0.0)
            .unwrap_or(0.0);
        let prev = (1..n)
            .map(|d| src[(i + n - d) % n])
            .find(|&r| r > 0.0)
            .unwrap_or(0.0);
        reach[i] = next.max(prev);
    }
}
