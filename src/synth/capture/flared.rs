//! A procedural flared skirt fitted to the body's rest shape: a loose alternative to the tight
//! CC0 helper skirt (which cannot follow a walking stride without large stretch).
//!
//! The skirt is a tube of `rows + 1` rings × `segments` vertices, open at the waist and the hem,
//! around the vertical axis through the centre `(x̄, z̄)` of the pelvis-and-leg body vertices
//! near the waist. Ring `k` sits at `y_k = y_top − (k/rows)(y_top − y_hem)` with
//! `y_top = y_hips + waist_above_hips` and `y_hem = y_hips − hem · (y_hips − y_knees)` (joint
//! heights of the rest skeleton). Its radius at angle `θ` is
//! `r_k(θ) = max_{y ∈ [y_k, y_top]} ρ(θ, y) + clearance + flare · k/rows`, where `ρ(θ, y)` is the
//! largest horizontal distance from the axis of the lower-body surface (faces whose vertices
//! are weighted ≥ ½ to the pelvis, spine and legs, so arms and hands are left out; sampled at
//! vertices, edge midpoints and centroids) within the angular sector of `θ` and 2 cm of `y`
//! (a sector no sample reaches takes its nearest reached neighbours' value): the skirt clears the hips at rest, hangs straight past them and flares to the hem.
//! Quads are split along alternating diagonals; faces are wound with outward normals; UVs are
//! `(a/segments, k/rows)` with a seam column at `u = 1`.

use super::config::GarmentConfig;
use crate::body::BodyModel;
use crate::geometry::{Mesh, ObjMesh, ObjUvs};
use crate::synth::motion::rig::{Role, Skeleton};
use crate::{Error, Result};
use glam::{Vec2, Vec3};
use std::f32::consts::TAU;

/// Height half-window of a body slice, metres.
const SLICE_HALF_HEIGHT: f32 = 0.02;

/// Builds the flared skirt of `config` for `body` (module docs).
pub fn flared_skirt(body: &BodyModel, config: &GarmentConfig) -> Result<ObjMesh> {
    let skel = Skeleton::resolve(body)?;
    let hips = 0.5 * (skel.rest(Role::LeftHip).y + skel.rest(Role::RightHip).y) as f32;
    let knees = 0.5 * (skel.rest(Role::LeftKnee).y + skel.rest(Role::RightKnee).y) as f32;
    let top = hips + config.waist_above_hips as f32;
    let hem = hips - config.hem as f32 * (hips - knees);
    if top.partial_cmp(&hem) != Some(std::cmp::Ordering::Greater) {
        return Err(Error::invalid(
            "flared skirt",
            format!("the waist ({top:.3} m) must lie above the hem ({hem:.3} m)"),
        ));
    }
    let lower = [
        Role::Pelvis,
        Role::Spine1,
        Role::LeftHip,
        Role::RightHip,
        Role::LeftKnee,
        Role::RightKnee,
    ]
    .map(|r| skel.joint(r));
    let is_lower: Vec<bool> = (0..body.vertex_count())
        .map(|v| lower.iter().map(|&j| body.weights[[v, j]]).sum::<f32>() >= 0.5)
        .collect();
    let vert = |v: u32| {
        let r = body.v_template.row(v as usize);
        Vec3::new(r[0], r[1], r[2])
    };
    // The lower body's surface, sampled densely: vertices, edge midpoints and centroids.
    let mut pts: Vec<Vec3> = Vec::new();
    for f in body
        .faces
        .iter()
        .filter(|f| f.iter().all(|&v| is_lower[v as usize]))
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
    pts.retain(|p| p.y <= top + SLICE_HALF_HEIGHT && p.y >= hem - SLICE_HALF_HEIGHT);
    let near_top: Vec<&Vec3> = pts
        .iter()
        .filter(|p| (p.y - top).abs() <= 4.0 * SLICE_HALF_HEIGHT)
        .collect();
    if near_top.is_empty() {
        return Err(Error::invalid(
            "flared skirt",
            format!("no pelvis or leg vertices of the body near the waist height {top:.3} m"),
        ));
    }
    let axis = near_top
        .iter()
        .fold(Vec2::ZERO, |a, p| a + Vec2::new(p.x, p.z))
        / near_top.len() as f32;
    let (segs, rows) = (config.segments, config.rows);
    let sector = |p: &Vec3| {
        let a = (p.z - axis.y).atan2(p.x - axis.x).rem_euclid(TAU);
        ((a / TAU * segs as f32).round() as usize) % segs
    };
    let ring_y = |k: usize| top - (k as f32 / rows as f32) * (top - hem);
    // ρ(θ_a, y_k) per ring and sector, then the running maximum from the waist down.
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
        let flare = config.flare as f32 * k as f32 / rows as f32;
        for (a, r) in reach.iter().enumerate() {
            let t = TAU * a as f32 / segs as f32;
            let radius = r + config.clearance as f32 + flare;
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
        groups: vec!["flared-skirt".into()],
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
