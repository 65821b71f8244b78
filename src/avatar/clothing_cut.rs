//! The clothing template cut from the full-body mesh by voting 2-D cloth masks over views
//! (PICA §3.1: "the 2D segmentation masks are projected onto the full body mesh to obtain
//! M^clothing").
//!
//! [`cut_clothing`]:
//! 1. For each selected frame, pose the body with LBS; for each camera, render a depth buffer
//!    of the posed body ([`DepthBuffer`]) and [`observe`] every vertex: it is *visible* when it
//!    projects inside the image in front of the near plane, its vertex normal faces the camera
//!    (`n · (c − p) > 0`) and its camera depth is at most the z-buffer depth at its pixel plus
//!    `depth_tolerance`; a visible vertex then reads the cloth mask (bilinear) at its projection.
//! 2. Vote ([`VertexVotes`]): a vertex is clothing when it was seen at least `min_views` times
//!    and the fraction of its observations with mask > ½ exceeds `threshold`. A face is clothing
//!    under [`FaceVote`] (default: a majority, two of its three vertices).
//! 3. Clean up ([`clean_faces`]): fill one-face holes (a face whose three edge neighbours are
//!    clothing, repeated until stable), dilate by `dilate` vertex rings, then drop components
//!    (edge-connected) with fewer than `min_component_faces` faces.
//! 4. Extract: the clothing faces' vertices re-indexed in ascending body order (with the map back
//!    to body vertices), at the shaped rest body (`v_template + shape blend` with the sequence's
//!    β, the avatar's canonical space), pushed out along the full body's area-weighted vertex
//!    normals by `margin` metres so the layer starts outside the body.
//!
//! Steps 1–2 run over any mesh and its posed positions ([`vote_views`]); the clothed template of
//! loose garments ([`crate::avatar::template`]) votes on the template itself, whose z-buffer
//! holds the cloth. Only the capture's training cameras vote, so held-out views stay unseen.
//! Here ([`cut_clothing`]) the z-buffer holds the body alone: a body part hidden in the image by loose cloth (the shins under a flared hem,
//! seen from above) is "visible" and reads cloth there. On the tiny synthetic capture this
//! extends the cut up to 14 cm below the skirt's hem (`tests/suite/clothing_cut.rs`); a cut from the
//! body is as tight as the body, so loose garments take the template's cut
//! (`clothing = "template"`).

use crate::body::lbs::{BodyTensors, PoseBatch, lbs, tensor_points};
use crate::body::{BodyModel, BodyParams, BodySequence};
use crate::capture::{Camera, Capture};
use crate::config::{Checker, ConfigError, Validate};
use crate::geometry::{Mesh, face_adjacency, vertex_face_adjacency, vertex_normals};
use crate::{Error, Result};
use glam::{Vec2, Vec3};
use indicatif::ProgressBar;
use ndarray::Array2;
use serde::{Deserialize, Serialize};

/// How a face's vertex labels make it clothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FaceVote {
    /// At least two of the three vertices are clothing.
    #[default]
    Majority,
    /// All three vertices are clothing.
    All,
}

/// `[data.cut]`: the options of [`cut_clothing`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CutOptions {
    /// A vertex is clothing when the fraction of its visible observations with mask > ½ exceeds
    /// this.
    pub threshold: f64,
    /// Minimum number of visible observations for a vertex to be labelled clothing.
    pub min_views: usize,
    /// Frame numbers (the capture's numbering) whose views vote; empty = the first and the middle
    /// selected frame.
    pub frames: Vec<u32>,
    /// Outward offset along the body vertex normals (metres).
    pub margin: f64,
    pub face_vote: FaceVote,
    /// Edge-connected clothing components with fewer faces are dropped.
    pub min_component_faces: usize,
    /// Fill faces whose three edge neighbours are clothing.
    pub fill_holes: bool,
    /// Rings of faces added around the clothing (by shared vertex) after hole filling.
    pub dilate: usize,
    /// A vertex is visible when its camera depth is at most the z-buffer's plus this (metres).
    pub depth_tolerance: f64,
}

impl Default for CutOptions {
    fn default() -> Self {
        Self {
            threshold: 0.5,
            min_views: 2,
            frames: Vec::new(),
            margin: 0.005,
            face_vote: FaceVote::Majority,
            min_component_faces: 20,
            fill_holes: true,
            dilate: 0,
            depth_tolerance: 0.02,
        }
    }
}

impl Validate for CutOptions {
    fn validate(&self, check: &mut Checker) -> std::result::Result<(), ConfigError> {
        check.range("threshold", self.threshold, 0.0, 1.0)?;
        check.range("min_views", self.min_views, 1, 100_000)?;
        check.range("margin", self.margin, 0.0, 0.5)?;
        check.range("dilate", self.dilate, 0, 100)?;
        check.range("depth_tolerance", self.depth_tolerance, 0.0, 10.0)?;
        Ok(())
    }
}

/// One body vertex's votes over all views.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VertexVotes {
    /// Views in which the vertex was visible.
    pub seen: u32,
    /// Of those, views whose cloth mask at the projection exceeds ½.
    pub cloth: u32,
}

impl VertexVotes {
    /// `cloth / seen`; 0 for a vertex never seen.
    pub fn fraction(&self) -> f64 {
        if self.seen == 0 {
            0.0
        } else {
            self.cloth as f64 / self.seen as f64
        }
    }

    /// The vertex label of step 2 of the module doc.
    pub fn is_clothing(&self, options: &CutOptions) -> bool {
        self.seen as usize >= options.min_views && self.fraction() > options.threshold
    }
}

/// Counts describing a cut.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct CutStats {
    /// Frame numbers that voted.
    pub frames: Vec<u32>,
    /// Views (frame × training camera) that voted.
    pub views: usize,
    /// Body vertices seen at least `min_views` times.
    pub vertices_seen: usize,
    /// Body vertices labelled clothing by the vote.
    pub vertices_voted: usize,
    /// Faces labelled clothing by the face rule, before clean-up.
    pub faces_voted: usize,
    /// Faces added by hole filling.
    pub faces_filled: usize,
    /// Faces added by dilation.
    pub faces_dilated: usize,
    /// Faces removed with components below `min_component_faces`.
    pub faces_dropped: usize,
    /// Components kept.
    pub components: usize,
}

/// What [`cut_clothing`] returns.
#[derive(Debug, Clone)]
pub struct ClothingCut {
    /// The clothing mesh in canonical (shaped rest) space, offset by the margin.
    pub mesh: Mesh,
    /// `body_vertex[i]` = the body vertex that clothing vertex `i` was cut from (ascending).
    pub body_vertex: Vec<u32>,
    /// `body_face[f]` = the body face that clothing face `f` was cut from (ascending).
    pub body_face: Vec<u32>,
    /// Votes of every body vertex.
    pub votes: Vec<VertexVotes>,
    pub stats: CutStats,
}

/// A depth-only z-buffer: camera-space z of the nearest surface at each pixel centre.
#[derive(Debug, Clone)]
pub struct DepthBuffer {
    pub width: u32,
    pub height: u32,
    /// Row-major `height × width`; `f32::INFINITY` where nothing is drawn.
    pub depth: Vec<f32>,
}

impl DepthBuffer {
    /// Rasterises `faces` over `positions` (world space) seen by `camera`: pixel centres at
    /// integer + ½; depth interpolated perspective-correctly (`1/z` is affine in screen space);
    /// both windings drawn; a triangle with a corner at or behind the near plane is skipped.
    pub fn render(positions: &[Vec3], faces: &[[u32; 3]], camera: &Camera) -> Self {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut depth = vec![f32::INFINITY; w * h];
        let projected: Vec<Option<(Vec2, f32)>> = positions
            .iter()
            .map(|&p| {
                let c = camera.to_camera(p);
                camera.project(p).map(|s| (s, c.z))
            })
            .collect();
        for face in faces {
            let corners = [
                projected[face[0] as usize],
                projected[face[1] as usize],
                projected[face[2] as usize],
            ];
            let [Some((s0, z0)), Some((s1, z1)), Some((s2, z2))] = corners else {
                continue;
            };
            let area = edge(s0, s1, s2);
            if area.abs() < 1e-12 {
                continue;
            }
            let lo = s0.min(s1).min(s2);
            let hi = s0.max(s1).max(s2);
            let x0 = (lo.x - 0.5).ceil().max(0.0) as usize;
            let y0 = (lo.y - 0.5).ceil().max(0.0) as usize;
            let x1 = ((hi.x - 0.5).floor() as i64).min(w as i64 - 1);
            let y1 = ((hi.y - 0.5).floor() as i64).min(h as i64 - 1);
            if x1 < 0 || y1 < 0 {
                continue;
            }
            let (inv0, inv1, inv2) = (1.0 / z0, 1.0 / z1, 1.0 / z2);
            for y in y0..=y1 as usize {
                for x in x0..=x1 as usize {
                    let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                    let b0 = edge(s1, s2, p) / area;
                    let b1 = edge(s2, s0, p) / area;
                    let b2 = 1.0 - b0 - b1;
                    if b0 < 0.0 || b1 < 0.0 || b2 < 0.0 {
                        continue;
                    }
                    let z = 1.0 / (b0 * inv0 + b1 * inv1 + b2 * inv2);
                    let d = &mut depth[y * w + x];
                    if z < *d {
                        *d = z;
                    }
                }
            }
        }
        Self {
            width: camera.width,
            height: camera.height,
            depth,
        }
    }

    /// Depth of the pixel containing screen point `s`; `None` outside the image.
    pub fn at(&self, s: Vec2) -> Option<f32> {
        if !(s.x >= 0.0 && s.y >= 0.0) {
            return None;
        }
        let (x, y) = (s.x as usize, s.y as usize);
        (x < self.width as usize && y < self.height as usize)
            .then(|| self.depth[y * self.width as usize + x])
    }
}

/// Twice the signed area of (a, b, p).
#[inline]
fn edge(a: Vec2, b: Vec2, p: Vec2) -> f32 {
    (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x)
}

/// Bilinear sample of `mask` (`[H, W]`, pixel centres at integer + ½) at screen point `s`,
/// clamped to the border.
pub fn sample_mask(mask: &Array2<f32>, s: Vec2) -> f32 {
    let (h, w) = mask.dim();
    let fx = (s.x - 0.5).clamp(0.0, (w - 1) as f32);
    let fy = (s.y - 0.5).clamp(0.0, (h - 1) as f32);
    let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (tx, ty) = (fx - x0 as f32, fy - y0 as f32);
    let top = mask[[y0, x0]] * (1.0 - tx) + mask[[y0, x1]] * tx;
    let bottom = mask[[y1, x0]] * (1.0 - tx) + mask[[y1, x1]] * tx;
    top * (1.0 - ty) + bottom * ty
}

/// Step 1 of the module doc for one view: per vertex of `mesh` (posed, world space), `None` when
/// it is not visible from `camera`, else whether the cloth mask at its projection exceeds ½.
/// `mask` must be `camera.height × camera.width`.
pub fn observe(
    mesh: &Mesh,
    normals: &[Vec3],
    camera: &Camera,
    mask: &Array2<f32>,
    depth_tolerance: f32,
) -> Result<Vec<Option<bool>>> {
    if mask.dim() != (camera.height as usize, camera.width as usize) {
        return Err(Error::invalid(
            "cloth mask",
            format!(
                "{}x{} pixels for a {}x{} camera",
                mask.dim().1,
                mask.dim().0,
                camera.width,
                camera.height
            ),
        ));
    }
    if normals.len() != mesh.vertex_count() {
        return Err(Error::invalid(
            "vertex normals",
            format!("{} for {} vertices", normals.len(), mesh.vertex_count()),
        ));
    }
    let buffer = DepthBuffer::render(&mesh.positions, &mesh.faces, camera);
    let eye = camera.center();
    Ok(mesh
        .positions
        .iter()
        .zip(normals)
        .map(|(&p, &n)| {
            let s = camera.project(p)?;
            let front = buffer.at(s)?;
            if n.dot(eye - p) <= 0.0 || camera.to_camera(p).z > front + depth_tolerance {
                return None;
            }
            Some(sample_mask(mask, s) > 0.5)
        })
        .collect())
}

/// Adds one view's observations to `votes`.
fn tally(votes: &mut [VertexVotes], observed: &[Option<bool>]) {
    for (v, o) in votes.iter_mut().zip(observed) {
        if let Some(cloth) = *o {
            v.seen += 1;
            v.cloth += cloth as u32;
        }
    }
}

/// The frame positions (into `capture.frames()`) that vote: `options.frames` looked up, or the
/// first and the middle selected frame.
fn voting_frames(capture: &Capture, options: &CutOptions) -> Result<Vec<usize>> {
    let all = capture.frames();
    if all.is_empty() {
        return Err(Error::invalid(
            "clothing cut",
            format!(
                "the capture {} has no selected frames",
                capture.root().display()
            ),
        ));
    }
    if options.frames.is_empty() {
        let mut p = vec![0, all.len() / 2];
        p.dedup();
        return Ok(p);
    }
    options
        .frames
        .iter()
        .map(|f| {
            all.binary_search(f).map_err(|_| {
                Error::invalid(
                    "data.cut.frames",
                    format!(
                        "frame {f} is not among the capture's selected frames ({}..={})",
                        all[0],
                        all[all.len() - 1]
                    ),
                )
            })
        })
        .collect()
}

/// Cuts the clothing template from `body` by voting `capture`'s cloth masks (module doc) over
/// the capture's training cameras (`capture.split().train`, so held-out views stay unseen).
/// `poses` row `i` is the body parameters of frame `capture.frames()[i]`, fitted to `body`
/// (as [`crate::avatar::AvatarInit::poses`] holds them).
pub fn cut_clothing(
    body: &BodyModel,
    poses: &BodySequence,
    capture: &Capture,
    options: &CutOptions,
) -> Result<ClothingCut> {
    cut_clothing_with_progress(body, poses, capture, options, &ProgressBar::hidden())
}

/// [`cut_clothing`], advancing `progress` by one per view (its length is set here).
pub fn cut_clothing_with_progress(
    body: &BodyModel,
    poses: &BodySequence,
    capture: &Capture,
    options: &CutOptions,
    progress: &ProgressBar,
) -> Result<ClothingCut> {
    let cameras = voting_cameras(capture)?;
    let frames = voting_frames(capture, options)?;
    if poses.frame_count() != capture.frames().len() {
        return Err(Error::format(
            poses.source(),
            "frames",
            format!(
                "one row per selected capture frame ({}), got {}",
                capture.frames().len(),
                poses.frame_count()
            ),
        ));
    }
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    let tensors = BodyTensors::new(body, &device);
    let params = frames
        .iter()
        .map(|&t| poses.frame(t))
        .collect::<Result<Vec<_>>>()?;
    let posed = lbs(&tensors, &PoseBatch::from_params(&params, &tensors)?)?;
    let posed = frames
        .iter()
        .enumerate()
        .map(|(b, &frame)| {
            Ok(PosedFrame {
                frame,
                positions: tensor_points(&posed.vertices, b)?,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let (votes, views) = vote_views(
        &body.faces,
        &posed,
        capture,
        cameras,
        options.depth_tolerance,
        progress,
    )?;
    let rest = shaped_rest(body, poses, &tensors)?;
    let mut cut = cut_from_votes(&rest, votes, options)?;
    cut.stats.frames = frames.iter().map(|&t| capture.frames()[t]).collect();
    cut.stats.views = views;
    Ok(cut)
}

/// One surface to vote on: the world-space positions of a mesh's vertices at the capture frame
/// at position `frame` of `capture.frames()`.
#[derive(Debug, Clone)]
pub struct PosedFrame {
    pub frame: usize,
    pub positions: Vec<Vec3>,
}

/// The capture's training cameras, which vote; errors when the capture has no cloth masks or no
/// training camera.
pub fn voting_cameras(capture: &Capture) -> Result<&[usize]> {
    if !capture.has_cloth_masks() {
        return Err(Error::format(
            capture.root().join("cloth_masks"),
            "cloth_masks/",
            "per-camera clothing masks (the cut votes them over views)",
        ));
    }
    let cameras = &capture.split().train;
    if cameras.is_empty() {
        return Err(Error::invalid(
            "clothing cut",
            format!(
                "the capture {} has no training cameras to vote",
                capture.root().display()
            ),
        ));
    }
    Ok(cameras)
}

/// Steps 1 and the tally of step 2 of the module doc for any mesh: the triangles `faces` posed
/// at each of `posed` (the body by LBS, or a clothed template at its frame) are z-buffered and
/// observed from each camera of `cameras` (indices into `capture.cameras()`), reading that
/// frame's cloth masks. Returns the votes per vertex and the number of views that voted;
/// advances `progress` by one per view (its length is set here) and clears it at the end.
pub fn vote_views(
    faces: &[[u32; 3]],
    posed: &[PosedFrame],
    capture: &Capture,
    cameras: &[usize],
    depth_tolerance: f64,
    progress: &ProgressBar,
) -> Result<(Vec<VertexVotes>, usize)> {
    let vertex_count = posed.first().map_or(0, |p| p.positions.len());
    let mut votes = vec![VertexVotes::default(); vertex_count];
    progress.set_length((posed.len() * cameras.len()) as u64);
    let mut views = 0;
    for surface in posed {
        let mesh = Mesh::new(surface.positions.clone(), faces.to_vec())?;
        if mesh.vertex_count() != vertex_count {
            return Err(Error::invalid(
                "posed surfaces",
                format!(
                    "one vertex count for every frame: {} and {}",
                    vertex_count,
                    mesh.vertex_count()
                ),
            ));
        }
        let normals = vertex_normals(&mesh);
        let frame = *capture.frames().get(surface.frame).ok_or_else(|| {
            Error::invalid(
                "posed surfaces",
                format!(
                    "frame position {} of a capture with {} selected frames",
                    surface.frame,
                    capture.frames().len()
                ),
            )
        })?;
        for &c in cameras {
            let cam = &capture.cameras()[c];
            let path = capture.cloth_mask_path(c, frame);
            let mask =
                crate::capture::image_io::read_mask(&path, (cam.camera.width, cam.camera.height))?;
            let observed = observe(&mesh, &normals, &cam.camera, &mask, depth_tolerance as f32)?;
            tally(&mut votes, &observed);
            views += 1;
            progress.inc(1);
        }
    }
    progress.finish_and_clear();
    Ok((votes, views))
}

/// The body at the rest pose with the sequence's shape (no translation): the avatar's canonical
/// space.
pub fn shaped_rest(body: &BodyModel, poses: &BodySequence, tensors: &BodyTensors) -> Result<Mesh> {
    let params = BodyParams {
        betas: poses.betas().to_vec(),
        ..BodyParams::rest(body.joint_count())
    };
    let out = lbs(tensors, &PoseBatch::from_params(&[params], tensors)?)?;
    Mesh::new(tensor_points(&out.vertices, 0)?, body.faces.clone())
}

/// Steps 2–4 of the module doc from given votes on the canonical body `rest`.
pub fn cut_from_votes(
    rest: &Mesh,
    votes: Vec<VertexVotes>,
    options: &CutOptions,
) -> Result<ClothingCut> {
    if votes.len() != rest.vertex_count() {
        return Err(Error::invalid(
            "vertex votes",
            format!("{} for {} vertices", votes.len(), rest.vertex_count()),
        ));
    }
    let vertex_cloth: Vec<bool> = votes.iter().map(|v| v.is_clothing(options)).collect();
    let need = match options.face_vote {
        FaceVote::Majority => 2,
        FaceVote::All => 3,
    };
    let mut faces: Vec<bool> = rest
        .faces
        .iter()
        .map(|f| f.iter().filter(|&&v| vertex_cloth[v as usize]).count() >= need)
        .collect();
    let mut stats = CutStats {
        vertices_seen: votes
            .iter()
            .filter(|v| v.seen as usize >= options.min_views)
            .count(),
        vertices_voted: vertex_cloth.iter().filter(|&&c| c).count(),
        faces_voted: faces.iter().filter(|&&c| c).count(),
        ..CutStats::default()
    };
    clean_faces(rest, &mut faces, options, &mut stats);
    if stats.components == 0 {
        return Err(Error::invalid(
            "clothing cut",
            format!(
                "no clothing left: {} of {} vertices voted clothing, {} faces, none in a component \
                 of at least {} faces (lower data.cut.threshold / min_views / min_component_faces?)",
                stats.vertices_voted,
                rest.vertex_count(),
                stats.faces_voted,
                options.min_component_faces
            ),
        ));
    }
    let normals = vertex_normals(rest);
    let body_face: Vec<u32> = (0..faces.len() as u32)
        .filter(|&f| faces[f as usize])
        .collect();
    let mut used = vec![false; rest.vertex_count()];
    for &f in &body_face {
        for &v in &rest.faces[f as usize] {
            used[v as usize] = true;
        }
    }
    let body_vertex: Vec<u32> = (0..used.len() as u32)
        .filter(|&v| used[v as usize])
        .collect();
    let mut new_index = vec![u32::MAX; rest.vertex_count()];
    for (i, &v) in body_vertex.iter().enumerate() {
        new_index[v as usize] = i as u32;
    }
    let margin = options.margin as f32;
    let positions = body_vertex
        .iter()
        .map(|&v| rest.positions[v as usize] + margin * normals[v as usize])
        .collect();
    let tris = body_face
        .iter()
        .map(|&f| rest.faces[f as usize].map(|v| new_index[v as usize]))
        .collect();
    Ok(ClothingCut {
        mesh: Mesh::new(positions, tris)?,
        body_vertex,
        body_face,
        votes,
        stats,
    })
}

/// Step 3 of the module doc on the face labels `faces` of `mesh`, recording counts in `stats`.
pub fn clean_faces(mesh: &Mesh, faces: &mut [bool], options: &CutOptions, stats: &mut CutStats) {
    let adjacency = face_adjacency(mesh);
    if options.fill_holes {
        loop {
            let fill: Vec<usize> = (0..faces.len())
                .filter(|&f| {
                    let row = adjacency.row(f);
                    !faces[f] && row.len() == 3 && row.iter().all(|&g| faces[g as usize])
                })
                .collect();
            if fill.is_empty() {
                break;
            }
            stats.faces_filled += fill.len();
            for f in fill {
                faces[f] = true;
            }
        }
    }
    if options.dilate > 0 {
        let vf = vertex_face_adjacency(mesh);
        for _ in 0..options.dilate {
            let mut grow = vec![false; faces.len()];
            for (f, tri) in mesh.faces.iter().enumerate() {
                if faces[f] {
                    for &v in tri {
                        for &g in vf.row(v as usize) {
                            grow[g as usize] = true;
                        }
                    }
                }
            }
            for (f, g) in grow.into_iter().enumerate() {
                if g && !faces[f] {
                    faces[f] = true;
                    stats.faces_dilated += 1;
                }
            }
        }
    }
    // Edge-connected components of the clothing faces; drop the small ones.
    let mut component = vec![u32::MAX; faces.len()];
    let mut stack = Vec::new();
    for seed in 0..faces.len() {
        if !faces[seed] || component[seed] != u32::MAX {
            continue;
        }
        let id = seed as u32;
        let mut members = vec![seed];
        component[seed] = id;
        stack.push(seed);
        while let Some(f) = stack.pop() {
            for &g in adjacency.row(f) {
                let g = g as usize;
                if faces[g] && component[g] == u32::MAX {
                    component[g] = id;
                    members.push(g);
                    stack.push(g);
                }
            }
        }
        if members.len() < options.min_component_faces {
            stats.faces_dropped += members.len();
            for f in members {
                faces[f] = false;
            }
        } else {
            stats.components += 1;
        }
    }
}
