//! Virtual try-on (PICA §4, "Applications"): one avatar's garment on another avatar's body.
//!
//! Body and clothing are separate layers, so the garment avatar's clothing mesh, with its
//! mesh-aligned Gaussians and colour MLP, can be moved onto the wearer's body and driven by the
//! wearer's motion. [`dress`] fits the garment to the wearer and returns an ordinary [`Avatar`]
//! ([`Avatar::wearing`]) that renders, animates (LBS, the implicit solver, the cloth GNN) and
//! exports like a trained one.
//!
//! **The fit**, in the rest pose (zero rotations and translation, each avatar's trained β, the
//! non-rigid offsets at the mean latent: [`Avatar::rest_meshes`]):
//! 1. *Transfer through the shared body topology.* Each garment vertex `x` is matched to the
//!    closest point `q = Σ b_k g_{f,k}` of the garment avatar's body `G` (face `f`, barycentrics
//!    `b`), and its offset `o = x − q` is written in that face's GaMeS frame `R_G(f)` (normal, edge
//!    direction, their cross product: [`face_frame`]). On the wearer's body `W` the same face gives
//!    `x' = Σ b_k w_{f,k} + R_W(f) R_G(f)ᵀ o`: the garment keeps its distance from the skin and
//!    turns with the surface, so a wider body widens a tight top and a taller one lengthens the
//!    skirt's waist-to-hip span. Both avatars must be on the same body model (same joints,
//!    vertices and faces); otherwise there is no correspondence and [`dress`] refuses.
//! 2. *Optional smoothing* (`smoothing` steps, default none). The closest point jumps between
//!    faces across creases (between the legs, at the armpits), where the transfer displacement
//!    `x' − x` can jump too; `d_v ← ½ d_v + ½ mean_{u∼v} d_u` over the garment's edges smooths
//!    it (the displacement, not the positions, so the garment's own folds survive). It is off by
//!    default because on a curved garment it also shrinks the displacement: neighbouring radial
//!    pushes average to a shorter vector (10 steps on a 100-vertex tube lost 16 % of a 4.5 cm
//!    widening).
//! 3. *Collision resolve.* The wearer's body may still cut through the garment (a larger body
//!    under a tight top). Each iteration finds every garment vertex with signed distance
//!    `s < margin` to `W` (closest point, outward interpolated vertex normal `n`), moves it by
//!    `(margin − s) n`, and moves each untouched neighbour of a moved vertex by half the mean of
//!    its moved neighbours' pushes, so the garment is pushed out as a sheet rather than spiked.
//!    It stops when no vertex is closer than `margin / 2`, or after `max_iterations`.
//! 4. *Skinning* is re-derived from the wearer's body ([`ClothSkinning::with_transfer`] with the
//!    wearer's skinning settings, as training initialises it), looked up on the wearer's rest
//!    body `W` rather than the body model's unshaped template, since that is where the garment
//!    now sits.
//!
//! 5. *The body the wearer's own garment hid* was never seen in training, so its Gaussians
//!    carry untrained looks that the new garment may not cover (a top's wearer in a skirt shows
//!    its belly; a skirt's wearer in a top its thighs, where training may even have grown the
//!    hidden body Gaussians out into the skirt). With `inpaint` (the default), every body face
//!    the wearer's own garment hid from a capture rig in the rest pose — of the view directions
//!    it faces (azimuths all around, elevations [`VIEW_ELEVATIONS_DEG`]), fewer than `min_seen`
//!    get out past the garment and the body within `reach`, while at least that many do without
//!    the garment ([`seen_fractions`], [`covered_faces`]) — grown by `inpaint_rings` rings of
//!    faces ([`dilate_faces`]: the body just past the garment's edge was seen through the edge's
//!    soft Gaussians and took on its colour), takes the look (features, opacities, normal offsets,
//!    scales) of the nearest well-seen body face outside that set, breadth-first over shared
//!    edges ([`nearest_source_faces`]).
//!
//! [`FitReport`] counts the garment vertices inside `W` (signed distance to the closest face
//! below 0, the measure of `pica eval`'s "clothing inside the body") after the transfer and after
//! the resolve.

use crate::avatar::{Avatar, ClothSkinning, SkinningConfig};
use crate::body::BodyModel;
pub use crate::cloth::eval::inside_fraction;
use crate::geometry::{Mesh, TriangleBvh, face_frame, vertex_vertex_adjacency};
use crate::{Error, Result};
use glam::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

/// Settings of [`dress`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TryOnConfig {
    /// Clearance the resolve leaves between garment and body, m.
    pub margin: f32,
    /// Jacobi smoothing steps of the transfer displacement (module doc; 0 = none).
    pub smoothing: usize,
    /// Collision-resolve iterations at most.
    pub max_iterations: usize,
    /// How the wearer's skinning weights are carried to the garment (`None`: the wearer's own
    /// `avatar.skinning` settings).
    pub skinning: Option<SkinningConfig>,
    /// Give the body faces under the wearer's own garment the look of the nearest visible ones
    /// (module doc, step 5).
    pub inpaint: bool,
    /// How far from a body face its own garment or body counts as hiding it, m.
    pub reach: f32,
    /// View directions per elevation of [`VIEW_ELEVATIONS_DEG`] in the visibility test
    /// ([`covered_faces`]).
    pub view_azimuths: usize,
    /// A face counts as seen when at least this fraction of the view directions it faces get
    /// out ([`seen_fractions`]).
    pub min_seen: f32,
    /// Rings of faces around the unseen body that are repainted too ([`dilate_faces`]): the
    /// body just past a garment's edge was seen, but through the edge's soft Gaussians, and
    /// trained towards the garment's colour.
    pub inpaint_rings: usize,
}

impl Default for TryOnConfig {
    fn default() -> Self {
        Self {
            margin: 0.004,
            smoothing: 0,
            max_iterations: 100,
            skinning: None,
            inpaint: true,
            reach: 0.3,
            view_azimuths: 24,
            inpaint_rings: 2,
            min_seen: 0.25,
        }
    }
}

impl TryOnConfig {
    fn check(&self) -> Result<()> {
        if !(self.margin.is_finite() && self.margin >= 0.0 && self.margin < 0.1) {
            return Err(Error::invalid(
                "try-on margin",
                format!("a clearance in [0, 0.1) m, got {}", self.margin),
            ));
        }
        if self.view_azimuths == 0 {
            return Err(Error::invalid(
                "try-on view azimuths",
                "at least one view direction per elevation, got 0",
            ));
        }
        Ok(())
    }
}

/// What [`dress`] did, for `tryon.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    pub garment_vertices: usize,
    /// Fraction of garment vertices inside the wearer's rest body right after the transfer.
    pub inside_after_transfer: f64,
    /// … after the collision resolve (the fitted garment).
    pub inside_after_resolve: f64,
    /// Fraction of garment vertices inside the garment avatar's own rest body (for reference).
    pub inside_on_source: f64,
    pub resolve_iterations: usize,
    /// Mean and largest distance each vertex moved in the transfer, m.
    pub transfer_mean: f64,
    pub transfer_max: f64,
    /// Mean (over all vertices) and largest distance moved by the resolve, m.
    pub resolve_mean: f64,
    pub resolve_max: f64,
    /// Body faces hidden under the wearer's own garment that took a visible face's look.
    pub inpainted_body_faces: usize,
}

/// A fitted garment on its wearer.
#[derive(Debug, Clone)]
pub struct TryOn {
    /// The wearer wearing the garment ([`Avatar::wearing`]).
    pub avatar: Avatar,
    /// The fitted garment in the wearer's rest space.
    pub garment: Mesh,
    pub report: FitReport,
}

/// Puts `garment`'s clothing layer on `wearer` (module doc). `wearer_body` is the wearer's body
/// model (the skinning weights come from it). Errors: no clothing layer on `garment`, the two
/// avatars on different body models, a wearer body model that is not the avatar's, bad settings.
pub fn dress(
    wearer: &Avatar,
    wearer_body: &BodyModel,
    garment: &Avatar,
    config: &TryOnConfig,
) -> Result<TryOn> {
    config.check()?;
    if garment.clothing.is_none() {
        return Err(Error::invalid(
            "try-on garment",
            "the garment avatar has no clothing layer (it was trained with data.clothing = \"none\")",
        ));
    }
    wearer.check_same_body(garment)?;
    if wearer_body.vertex_count() != wearer.body.vertex_count()
        || wearer_body.joint_count() != wearer.body_tensors().joint_count()
    {
        return Err(Error::invalid(
            "try-on wearer body model",
            format!(
                "{} vertices / {} joints, the wearer avatar has {} / {}",
                wearer_body.vertex_count(),
                wearer_body.joint_count(),
                wearer.body.vertex_count(),
                wearer.body_tensors().joint_count()
            ),
        ));
    }
    let source = garment.rest_meshes()?;
    let source_body = source.body;
    let cloth = source
        .clothing
        .ok_or_else(|| Error::invalid("try-on garment", "its rest pose has no clothing"))?;
    let wearer_rest = wearer.rest_meshes()?;
    let target_body = wearer_rest.body;

    let transferred = transfer(&cloth, &source_body, &target_body)?;
    let adjacency = vertex_vertex_adjacency(&cloth);
    let mut displacement: Vec<Vec3> = transferred
        .iter()
        .zip(&cloth.positions)
        .map(|(a, b)| *a - *b)
        .collect();
    for _ in 0..config.smoothing {
        displacement = (0..displacement.len())
            .map(|v| {
                let row = adjacency.row(v);
                if row.is_empty() {
                    return displacement[v];
                }
                let mean = row
                    .iter()
                    .fold(Vec3::ZERO, |acc, &u| acc + displacement[u as usize])
                    / row.len() as f32;
                0.5 * displacement[v] + 0.5 * mean
            })
            .collect();
    }
    let moved: Vec<Vec3> = cloth
        .positions
        .iter()
        .zip(&displacement)
        .map(|(p, d)| *p + *d)
        .collect();
    let inside_on_source = inside_fraction(&cloth.positions, &source_body)?;
    let inside_after_transfer = inside_fraction(&moved, &target_body)?;
    let (fitted, resolve_iterations) = resolve_collisions(
        &moved,
        &adjacency,
        &target_body,
        config.margin,
        config.max_iterations,
    )?;
    let inside_after_resolve = inside_fraction(&fitted, &target_body)?;
    let dist = |a: &[Vec3], b: &[Vec3]| -> (f64, f64) {
        let d: Vec<f64> = a
            .iter()
            .zip(b)
            .map(|(p, q)| (*p - *q).length() as f64)
            .collect();
        let n = d.len().max(1) as f64;
        (
            d.iter().sum::<f64>() / n,
            d.iter().copied().fold(0.0, f64::max),
        )
    };
    let (transfer_mean, transfer_max) = dist(&moved, &cloth.positions);
    let (resolve_mean, resolve_max) = dist(&fitted, &moved);
    let garment_mesh = cloth.with_positions(fitted)?;
    let skinning_config = config.skinning.unwrap_or(wearer.config().skinning);
    // The weights are carried from the wearer's rest body as the garment was fitted to it (its
    // trained shape and non-rigid offsets), not from the unshaped template.
    let mut rest_body = wearer_body.clone();
    rest_body.v_template =
        ndarray::Array2::from_shape_fn((target_body.vertex_count(), 3), |(v, k)| {
            target_body.positions[v][k]
        });
    let skinning = ClothSkinning::with_transfer(
        &garment_mesh,
        &rest_body,
        &skinning_config,
        &wearer.body.initial_vertices.device(),
    )?;
    let mut avatar = wearer.wearing(garment, &garment_mesh.positions, skinning)?;
    let mut inpainted_body_faces = 0;
    if let (true, Some(own)) = (config.inpaint, &wearer_rest.clothing) {
        let directions = view_directions(config.view_azimuths, &VIEW_ELEVATIONS_DEG);
        let seen = seen_fractions(&target_body, own, &directions, config.reach)?;
        let targets = dilate_faces(
            &target_body,
            &seen.hidden(config.min_seen),
            config.inpaint_rings,
        );
        let sources: Vec<bool> = targets
            .iter()
            .zip(&seen.with_garment)
            .map(|(&t, &w)| !t && w >= config.min_seen)
            .collect();
        inpainted_body_faces = targets.iter().filter(|&&c| c).count();
        let source = nearest_source_faces(&target_body, &targets, &sources);
        avatar.body = avatar.body.with_face_appearance_from(&source)?;
    }
    Ok(TryOn {
        avatar,
        report: FitReport {
            garment_vertices: garment_mesh.vertex_count(),
            inside_after_transfer,
            inside_after_resolve,
            inside_on_source,
            resolve_iterations,
            transfer_mean,
            transfer_max,
            resolve_mean,
            resolve_max,
            inpainted_body_faces,
        },
        garment: garment_mesh,
    })
}

/// Step 1 of the module doc: each vertex of `garment` carried from `source` to `target`, two
/// meshes of one topology (same vertex count and faces).
pub fn transfer(garment: &Mesh, source: &Mesh, target: &Mesh) -> Result<Vec<Vec3>> {
    if source.faces != target.faces || source.vertex_count() != target.vertex_count() {
        return Err(Error::invalid(
            "try-on bodies",
            format!(
                "the source body ({} vertices, {} faces) and the target body ({} vertices, {} \
                 faces) do not share a topology",
                source.vertex_count(),
                source.face_count(),
                target.vertex_count(),
                target.face_count()
            ),
        ));
    }
    let bvh = TriangleBvh::new(source)?;
    let closest = bvh.closest_points(&garment.positions)?;
    let frame = |m: &Mesh, f: usize| -> Mat3 {
        let [a, b, c] = m.triangle(f);
        face_frame(a, b, c).rotation
    };
    Ok(garment
        .positions
        .iter()
        .zip(&closest)
        .map(|(&x, cp)| {
            let f = cp.face as usize;
            let on_target = cp.interpolate(&target.faces, &target.positions);
            let local = frame(source, f).transpose() * (x - cp.point);
            on_target + frame(target, f) * local
        })
        .collect())
}

/// Step 3 of the module doc: returns the resolved positions and the iterations used.
pub fn resolve_collisions(
    start: &[Vec3],
    adjacency: &crate::geometry::Csr,
    body: &Mesh,
    margin: f32,
    max_iterations: usize,
) -> Result<(Vec<Vec3>, usize)> {
    let bvh = TriangleBvh::new(body)?;
    let normals = body.vertex_normals();
    let mut x = start.to_vec();
    for it in 0..max_iterations {
        let closest = bvh.closest_points(&x)?;
        let signed: Vec<f32> = x
            .iter()
            .zip(&closest)
            .map(|(&p, cp)| cp.signed_distance(p, &body.faces, &normals))
            .collect();
        if signed.iter().all(|&s| s >= 0.5 * margin) {
            return Ok((x, it));
        }
        let push: Vec<Vec3> = signed
            .iter()
            .zip(&closest)
            .map(|(&s, cp)| {
                if s < margin {
                    (margin - s) * cp.interpolate(&body.faces, &normals).normalize_or_zero()
                } else {
                    Vec3::ZERO
                }
            })
            .collect();
        for v in 0..x.len() {
            if push[v] != Vec3::ZERO {
                x[v] += push[v];
                continue;
            }
            let pushed: Vec<Vec3> = adjacency
                .row(v)
                .iter()
                .map(|&u| push[u as usize])
                .filter(|p| *p != Vec3::ZERO)
                .collect();
            if !pushed.is_empty() {
                x[v] += 0.5 * pushed.iter().copied().sum::<Vec3>() / pushed.len() as f32;
            }
        }
    }
    Ok((x, max_iterations))
}

/// Elevations of the default view directions of [`covered_faces`], degrees: a capture rig
/// around a standing person, from a little below the hips to well above the head (the synthetic
/// rig has −5°, 20°, 45°; ActorsHQ's cameras span a similar band). No view from below.
pub const VIEW_ELEVATIONS_DEG: [f32; 4] = [-15.0, 10.0, 35.0, 60.0];

/// `azimuths` unit directions evenly around the vertical (+Y) axis at each of `elevations_deg`
/// (from the horizontal plane, positive up): where cameras around a standing person look from.
pub fn view_directions(azimuths: usize, elevations_deg: &[f32]) -> Vec<Vec3> {
    let mut out = Vec::with_capacity(azimuths * elevations_deg.len());
    for &e in elevations_deg {
        let (se, ce) = e.to_radians().sin_cos();
        for k in 0..azimuths {
            let a = std::f32::consts::TAU * k as f32 / azimuths as f32;
            out.push(Vec3::new(ce * a.cos(), se, ce * a.sin()));
        }
    }
    out
}

/// How well a capture rig looking from some view directions sees each face of a body, with a
/// garment on and without it ([`seen_fractions`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SeenFractions {
    /// Per face: the fraction of the directions it faces whose ray meets neither the garment
    /// nor the body.
    pub with_garment: Vec<f32>,
    /// … whose ray meets not the body (the garment taken off).
    pub bare: Vec<f32>,
}

impl SeenFractions {
    /// The faces hidden by the garment ([`covered_faces`]): seen in at least `min_seen` of
    /// their views bare, in fewer with the garment on.
    pub fn hidden(&self, min_seen: f32) -> Vec<bool> {
        self.with_garment
            .iter()
            .zip(&self.bare)
            .map(|(&w, &b)| w < min_seen && b >= min_seen)
            .collect()
    }
}

/// For each face of `body`, over the view directions it faces (`n·d > 0.1`, `n` its outward
/// unit normal), the fraction along which the ray from its centre (lifted 0.1 mm along `n`)
/// meets neither `garment` nor the body itself within `reach`, and the fraction along which it
/// meets not the body: how well a capture rig looking from `directions` sees the face with the
/// garment on and off. 0 for a face that faces none of them. One pass: each ray is tested
/// against the body once, and against the garment only where the body does not block it.
pub fn seen_fractions(
    body: &Mesh,
    garment: &Mesh,
    directions: &[Vec3],
    reach: f32,
) -> Result<SeenFractions> {
    use rayon::prelude::*;
    let normals = body.face_normals();
    let body_bvh = TriangleBvh::new(body)?;
    let garment_bvh = TriangleBvh::new(garment)?;
    let per_face: Vec<(f32, f32)> = (0..body.face_count())
        .into_par_iter()
        .map(|f| {
            let n = normals[f];
            if n == Vec3::ZERO {
                return (0.0, 0.0);
            }
            let [a, b, c] = body.triangle(f);
            let origin = (a + b + c) / 3.0 + 1e-4 * n;
            let (mut faced, mut bare, mut with) = (0usize, 0usize, 0usize);
            for &d in directions {
                if n.dot(d) <= 0.1 {
                    continue;
                }
                faced += 1;
                if body_bvh.ray_hits(origin, d, 0.0, reach) {
                    continue;
                }
                bare += 1;
                with += usize::from(!garment_bvh.ray_hits(origin, d, 0.0, reach));
            }
            let share = |k: usize| {
                if faced == 0 {
                    0.0
                } else {
                    k as f32 / faced as f32
                }
            };
            (share(with), share(bare))
        })
        .collect();
    let (with_garment, bare) = per_face.into_iter().unzip();
    Ok(SeenFractions { with_garment, bare })
}

/// Body faces hidden by `garment`: seen well without it and not with it on — the seen
/// fraction ([`seen_fractions`]) at least `min_seen` for the bare body and below it with the
/// garment. So a face under a skirt is hidden even when its own normal points out of the open
/// hem (the crotch, facing down: no camera looks up from the floor), the band just above a
/// flared hem that only the lowest cameras glimpse is hidden too, and a face the body itself
/// hides from every camera (under the chin) is not the garment's doing.
pub fn covered_faces(
    body: &Mesh,
    garment: &Mesh,
    directions: &[Vec3],
    reach: f32,
    min_seen: f32,
) -> Result<Vec<bool>> {
    Ok(seen_fractions(body, garment, directions, reach)?.hidden(min_seen))
}

/// `covered` grown by `rings` rings of faces sharing an edge (breadth-first).
pub fn dilate_faces(mesh: &Mesh, covered: &[bool], rings: usize) -> Vec<bool> {
    let adjacency = crate::geometry::face_adjacency(mesh);
    let mut out = covered.to_vec();
    let mut frontier: Vec<usize> = (0..out.len()).filter(|&f| out[f]).collect();
    for _ in 0..rings {
        let mut next = Vec::new();
        for &f in &frontier {
            for &g in adjacency.row(f) {
                let g = g as usize;
                if !out[g] {
                    out[g] = true;
                    next.push(g);
                }
            }
        }
        frontier = next;
    }
    out
}

/// For each face: itself when not a `target`, else the nearest `sources` face in breadth-first
/// order over faces sharing an edge (ties broken in a fixed order); a target with no source in
/// its component keeps itself.
pub fn nearest_source_faces(mesh: &Mesh, targets: &[bool], sources: &[bool]) -> Vec<usize> {
    let adjacency = crate::geometry::face_adjacency(mesh);
    let n = mesh.face_count();
    let mut found: Vec<Option<usize>> = (0..n).map(|f| sources[f].then_some(f)).collect();
    let mut frontier: Vec<usize> = (0..n).filter(|&f| found[f].is_some()).collect();
    while !frontier.is_empty() {
        let mut next = Vec::new();
        for &f in &frontier {
            for &g in adjacency.row(f) {
                let g = g as usize;
                if found[g].is_none() {
                    found[g] = found[f];
                    next.push(g);
                }
            }
        }
        frontier = next;
    }
    (0..n)
        .map(|f| if targets[f] { found[f].unwrap_or(f) } else { f })
        .collect()
}
