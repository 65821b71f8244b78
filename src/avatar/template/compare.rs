//! The template against a synthetic capture's ground truth (`pica synth` writes
//! `ground_truth/cloth.npz` and `ground_truth/garment_rest.obj`; real captures have neither).
//!
//! Distances are area-weighted means over one surface's vertices of the exact distance to the
//! other surface (closest point on its triangles, [`TriangleBvh`]):
//! * posed template → the true clothed surface at the frame (body ∪ garment);
//! * true clothed surface → posed template, over the true vertices some training camera sees
//!   (z-buffered, [`DepthBuffer`]): the legs under a skirt are inside the hull and no camera
//!   sees them, so they are no measure of the reconstruction;
//! * `clothing.obj` (canonical) ↔ `garment_rest.obj`, both ways; and the posed cut ↔ the draped
//!   garment at the frame, both ways (the garment at rest is not the garment as it hangs in the
//!   frame, see `draped_vs_rest`, so this is the cut's error without that difference);
//! * seen true garment vertices → posed cut: the part of the last figure that some camera
//!   could check. A loose garment's pleats fold cloth into valleys that no silhouette shows, so
//!   a visual hull bridges them (on the A-line capture the drape's middle rows lie up to 9 cm
//!   inside the hull at a few segments), yet the cameras do see into them (all of that garment
//!   is seen): closing this gap takes the images' colours, not the masks — the photometric
//!   refinement ([`super::photo_refine`], `[data.template.refine]`) digs the valleys out.

use super::ClothedTemplate;
use crate::avatar::clothing_cut::DepthBuffer;
use crate::capture::Capture;
use crate::cloth::eval::EvalSequence;
use crate::geometry::{Mesh, TriangleBvh, read_obj, vertex_areas};
use crate::{Error, Result};
use glam::Vec3;
use serde::Serialize;

/// Where a synthetic capture keeps its ground truth.
pub const GROUND_TRUTH_CLOTH: &str = "ground_truth/cloth.npz";
pub const GROUND_TRUTH_GARMENT: &str = "ground_truth/garment_rest.obj";

/// A camera sees a point when its depth is within this of the z-buffer's (metres).
const VISIBILITY_TOLERANCE: f32 = 0.01;

/// Mean (and 90th-percentile) distances between surfaces `a` and `b`, both ways (metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SurfaceDistance {
    pub a_to_b_mean: f64,
    pub b_to_a_mean: f64,
    pub a_to_b_p90: f64,
    pub b_to_a_p90: f64,
}

/// Area-weighted mean and 90th percentile of the distances from the vertices of `from`
/// selected by `keep` to the surface `to`.
fn one_way(from: &Mesh, keep: &[bool], to: &TriangleBvh) -> Result<(f64, f64)> {
    let areas = vertex_areas(from);
    let points: Vec<Vec3> = (0..from.vertex_count())
        .filter(|&v| keep[v])
        .map(|v| from.positions[v])
        .collect();
    let weights: Vec<f64> = (0..from.vertex_count())
        .filter(|&v| keep[v])
        .map(|v| areas[v] as f64)
        .collect();
    if points.is_empty() {
        return Err(Error::invalid("surface distance", "no points to measure"));
    }
    let closest = to.closest_points(&points)?;
    let total: f64 = weights.iter().sum::<f64>().max(f64::MIN_POSITIVE);
    let mean = closest
        .iter()
        .zip(&weights)
        .map(|(c, w)| c.distance as f64 * w)
        .sum::<f64>()
        / total;
    let mut sorted: Vec<(f64, f64)> = closest
        .iter()
        .zip(&weights)
        .map(|(c, &w)| (c.distance as f64, w))
        .collect();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut acc = 0.0;
    let mut p90 = sorted.last().map_or(0.0, |s| s.0);
    for (d, w) in &sorted {
        acc += w;
        if acc >= 0.9 * total {
            p90 = *d;
            break;
        }
    }
    Ok((mean, p90))
}

/// [`SurfaceDistance`] between two meshes over all their vertices.
pub fn surface_distance(a: &Mesh, b: &Mesh) -> Result<SurfaceDistance> {
    let (ab, ab90) = one_way(a, &vec![true; a.vertex_count()], &TriangleBvh::new(b)?)?;
    let (ba, ba90) = one_way(b, &vec![true; b.vertex_count()], &TriangleBvh::new(a)?)?;
    Ok(SurfaceDistance {
        a_to_b_mean: ab,
        b_to_a_mean: ba,
        a_to_b_p90: ab90,
        b_to_a_p90: ba90,
    })
}

/// The figures of the module doc (metres).
#[derive(Debug, Clone, Serialize)]
pub struct GroundTruthComparison {
    pub frame: u32,
    /// Posed template → true body ∪ garment at the frame.
    pub template_to_truth_mean: f64,
    pub template_to_truth_p90: f64,
    /// Seen true body ∪ garment vertices → posed template.
    pub visible_truth_to_template_mean: f64,
    pub visible_truth_to_template_p90: f64,
    /// Share of the true vertices (area-weighted by count) that some training camera sees.
    pub visible_truth_fraction: f64,
    /// `a` = `clothing.obj` (canonical), `b` = `garment_rest.obj`.
    pub clothing_vs_garment_rest: SurfaceDistance,
    /// `a` = the cut posed at the frame, `b` = the true garment at the frame.
    pub posed_clothing_vs_draped_garment: SurfaceDistance,
    /// Seen true garment vertices → the posed cut.
    pub seen_garment_to_posed_clothing_mean: f64,
    pub seen_garment_to_posed_clothing_p90: f64,
    /// Share of the true garment's vertices that some training camera sees.
    pub seen_garment_fraction: f64,
    /// `a` = the true garment at the frame, `b` = `garment_rest.obj`: how far the drape is from
    /// the rest mesh (a floor for `clothing_vs_garment_rest` at a rest-pose frame).
    pub draped_vs_rest: SurfaceDistance,
}

/// Compares `template` (reconstructed from `capture`, frame `template.report.frame`) with the
/// capture's ground truth (module doc). Errors naming the file when the capture has none.
pub fn compare_with_ground_truth(
    capture: &Capture,
    template: &ClothedTemplate,
) -> Result<GroundTruthComparison> {
    let root = capture.root();
    let cloth_path = root.join(GROUND_TRUTH_CLOTH);
    if !cloth_path.is_file() {
        return Err(Error::format(
            &cloth_path,
            "ground_truth/cloth.npz",
            "the synthetic capture's ground-truth cloth (only `pica synth` captures have it)",
        ));
    }
    let truth = EvalSequence::load_npz(&cloth_path)?;
    let frame = template.report.frame;
    let t = frame as usize;
    let body = truth.body.as_ref().ok_or_else(|| {
        Error::format(
            &cloth_path,
            "body_positions",
            "the body sequence next to the cloth",
        )
    })?;
    if t >= truth.cloth.len() || t >= body.frames.len() {
        return Err(Error::format(
            &cloth_path,
            "cloth_positions",
            format!("a frame {frame}; the file has {}", truth.cloth.len()),
        ));
    }
    let to_f32 = |p: &[glam::DVec3]| p.iter().map(|q| q.as_vec3()).collect::<Vec<Vec3>>();
    let garment = Mesh::new(to_f32(&truth.cloth[t]), truth.cloth_faces.clone())?;
    let body_mesh = Mesh::new(to_f32(&body.frames[t]), body.faces.clone())?;
    // The union as one mesh: body vertices, then the garment's.
    let offset = body_mesh.vertex_count() as u32;
    let mut positions = body_mesh.positions.clone();
    positions.extend(&garment.positions);
    let mut faces = body_mesh.faces.clone();
    faces.extend(garment.faces.iter().map(|f| f.map(|v| v + offset)));
    let union = Mesh::new(positions, faces)?;

    let posed = &template.posed;
    let (to_truth, to_truth90) = one_way(
        posed,
        &vec![true; posed.vertex_count()],
        &TriangleBvh::new(&union)?,
    )?;
    let mut seen = vec![false; union.vertex_count()];
    for &c in &capture.split().train {
        let camera = &capture.cameras()[c].camera;
        let buffer = DepthBuffer::render(&union.positions, &union.faces, camera);
        for (v, p) in union.positions.iter().enumerate() {
            if let Some(front) = camera.project(*p).and_then(|s| buffer.at(s))
                && camera.to_camera(*p).z <= front + VISIBILITY_TOLERANCE
            {
                seen[v] = true;
            }
        }
    }
    let visible_truth_fraction =
        seen.iter().filter(|&&s| s).count() as f64 / seen.len().max(1) as f64;
    let (from_truth, from_truth90) = one_way(&union, &seen, &TriangleBvh::new(posed)?)?;

    let rest_path = root.join(GROUND_TRUTH_GARMENT);
    let garment_rest = read_obj(&rest_path)?.mesh;
    let clothing = &template.clothing;
    let posed_clothing = clothing.mesh.with_positions(
        clothing
            .body_vertex
            .iter()
            .map(|&v| posed.positions[v as usize])
            .collect(),
    )?;
    let seen_garment = &seen[offset as usize..];
    let seen_garment_fraction =
        seen_garment.iter().filter(|&&s| s).count() as f64 / seen_garment.len().max(1) as f64;
    let (seen_to_cut, seen_to_cut90) =
        one_way(&garment, seen_garment, &TriangleBvh::new(&posed_clothing)?)?;
    Ok(GroundTruthComparison {
        frame,
        template_to_truth_mean: to_truth,
        template_to_truth_p90: to_truth90,
        visible_truth_to_template_mean: from_truth,
        visible_truth_to_template_p90: from_truth90,
        visible_truth_fraction,
        clothing_vs_garment_rest: surface_distance(&clothing.mesh, &garment_rest)?,
        posed_clothing_vs_draped_garment: surface_distance(&posed_clothing, &garment)?,
        seen_garment_to_posed_clothing_mean: seen_to_cut,
        seen_garment_to_posed_clothing_p90: seen_to_cut90,
        seen_garment_fraction,
        draped_vs_rest: surface_distance(&garment, &garment_rest)?,
    })
}
