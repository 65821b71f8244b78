//! The clothed template for loose garments (PICA §3.1: "for loose clothing or dresses, we
//! reconstruct a template mesh from a single frame"), and the clothing cut on it.
//!
//! [`reconstruct_template`], for one frame of a capture (default: the first selected frame,
//! usually rest-like with the limbs apart):
//! 1. **Visual hull** ([`visual_hull`]) of the training cameras' foreground masks, carved in a box
//!    around the posed body (`margin` on every side), extracted by marching tetrahedra, largest
//!    component, Taubin-smoothed, decimated to `target_faces`. Why a visual hull: it needs only
//!    the calibrated masks every capture has (no photometric matching, no learned prior), it is
//!    watertight by construction, and a loose garment is the case where it is accurate (a skirt
//!    is the convex outside of the legs). Its limit is concavities no camera sees into — see
//!    [`visual_hull`]'s doc — and touching limbs, which fuse: [`limb_contacts`] warns about them
//!    from the body pose. Optionally ([`photo_refine`], `[data.template.refine]`, off by
//!    default) the hull's vertices then move along their normals to where the training images
//!    agree, which puts back the valleys (a pleated skirt's) that no silhouette shows.
//! 2. **Canonical space**: skinning weights for every template vertex from the body posed at the
//!    frame, Gaussian-averaged ([`crate::body::smoothed_skinning_weights`], σ = `weight_sigma`) so
//!    a skirt between the legs takes both legs' weights and does not split; then inverse LBS,
//!    `x_c = M(x)⁻¹ (x − t)` with `M(x) = Σ_k w_k A_k` the blended joint transform of the frame
//!    and `t` its translation. Pose-corrective offsets are not inverted (the template has none).
//! 3. **The cut**: the cloth masks of that frame voted on the posed template
//!    ([`crate::avatar::clothing_cut::vote_views`]: the z-buffer holds the template itself, so
//!    the shins under a flared hem are hidden by the skirt, not "seen"), then the cut's clean-up
//!    ([`crate::avatar::clothing_cut::cut_from_votes`]) on the canonical template: the clothing
//!    mesh is the template's voted faces, in canonical space, offset by `cut.margin` (0 by
//!    default: the hull *is* the cloth's outer surface).

pub mod compare;
mod contacts;
pub mod photo_refine;
pub mod visual_hull;

pub use compare::{GroundTruthComparison, SurfaceDistance, compare_with_ground_truth};
pub use contacts::{LimbContact, limb_contacts};
pub use photo_refine::{RefineLevel, RefineOptions, RefineReport, refine_template};
pub use visual_hull::{HullSettings, SilhouetteView, VisualHull, occupancy};

use crate::avatar::clothing_cut::{
    ClothingCut, CutOptions, PosedFrame, cut_from_votes, shaped_rest, vote_views,
};
use crate::body::lbs::{BodyTensors, PoseBatch, lbs, tensor_points};
use crate::body::{BodyModel, BodySequence, smoothed_skinning_weights};
use crate::capture::Capture;
use crate::config::{Checker, ConfigError, Validate};
use crate::geometry::{Mesh, vertex_normals};
use crate::{Error, Result};
use glam::{Mat3, Vec3};
use indicatif::ProgressBar;
use ndarray::Array2;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// `[data.template]`: the options of [`reconstruct_template`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TemplateOptions {
    /// The frame (capture numbering) to reconstruct; empty = the first selected frame.
    pub frame: Option<u32>,
    /// Voxel grid spacing of the hull (metres).
    pub voxel_size: f64,
    /// The hull's box: the posed body's bounds grown by this on every side (metres).
    pub margin: f64,
    /// Views that may disagree with a point kept in the hull (0 = the strict intersection).
    pub max_misses: usize,
    /// Fewest training views for the frame; a point seen by fewer is carved away.
    pub min_views: usize,
    /// Taubin smoothing iteration pairs.
    pub smooth_iterations: usize,
    /// Faces of the template after decimation.
    pub target_faces: usize,
    /// σ of the Gaussian skinning-weight average (metres).
    pub weight_sigma: f64,
    /// Limbs closer than this in the frame are reported as touching (metres).
    pub contact_distance: f64,
    /// ... when they are at least this far apart at rest (metres).
    pub contact_rest_distance: f64,
    /// `[data.template.refine]`: the photometric refinement of the posed hull (off by default).
    pub refine: RefineOptions,
    /// `[data.template.cut]`: the vote on the template (its `frames` must stay empty: the
    /// template votes at its own frame; `margin` defaults to 0 here).
    pub cut: CutOptions,
}

impl Default for TemplateOptions {
    fn default() -> Self {
        Self {
            frame: None,
            voxel_size: 0.01,
            margin: 0.25,
            max_misses: 0,
            min_views: 4,
            smooth_iterations: 10,
            target_faces: 6000,
            weight_sigma: 0.05,
            contact_distance: 0.02,
            contact_rest_distance: 0.1,
            refine: RefineOptions::default(),
            cut: CutOptions {
                margin: 0.0,
                ..CutOptions::default()
            },
        }
    }
}

impl Validate for TemplateOptions {
    fn validate(&self, check: &mut Checker) -> std::result::Result<(), ConfigError> {
        check.range("voxel_size", self.voxel_size, 1e-4, 1.0)?;
        check.range("margin", self.margin, 0.0, 5.0)?;
        check.range("max_misses", self.max_misses, 0, 15)?;
        check.range("min_views", self.min_views, self.max_misses + 1, 100_000)?;
        check.range("smooth_iterations", self.smooth_iterations, 0, 1000)?;
        check.range("target_faces", self.target_faces, 0, 10_000_000)?;
        check.range("weight_sigma", self.weight_sigma, 1e-4, 1.0)?;
        check.range("contact_distance", self.contact_distance, 0.0, 1.0)?;
        check.range(
            "contact_rest_distance",
            self.contact_rest_distance,
            0.0,
            10.0,
        )?;
        check.nested("refine", &self.refine)?;
        check.nested("cut", &self.cut)?;
        if !self.cut.frames.is_empty() {
            return Err(check.error(
                "cut.frames",
                "empty (the template votes at its own frame, `frame`)",
                format!("{:?}", self.cut.frames),
            ));
        }
        Ok(())
    }
}

/// Seconds per stage.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TemplateTimings {
    pub masks: f64,
    pub hull: f64,
    /// The photometric refinement (0 when off), images read included.
    pub refine: f64,
    pub weights: f64,
    pub cut: f64,
    pub total: f64,
}

/// The short report `pica avatar template` writes (`report.json`).
#[derive(Debug, Clone, Serialize)]
pub struct TemplateReport {
    /// Capture frame number reconstructed.
    pub frame: u32,
    pub voxel_size: f64,
    pub grid_dims: [usize; 3],
    /// Camera names whose masks carved the hull (and voted the cut).
    pub views: Vec<String>,
    pub marching_faces: usize,
    pub largest_component_faces: usize,
    pub template_vertices: usize,
    pub template_faces: usize,
    pub clothing_vertices: usize,
    pub clothing_faces: usize,
    /// Fraction of the posed body's surface (vertices moved two voxels inwards, weighted by
    /// their area) inside the hull; well below 1 means the masks, the calibration and the body
    /// fit disagree.
    pub body_inside_hull: f64,
    pub touches_bounds: bool,
    pub contacts: Vec<LimbContact>,
    pub warnings: Vec<String>,
    pub cut_views: usize,
    pub cut_vertices_voted: usize,
    /// The photometric refinement's figures; `null` when it is off.
    pub refine: Option<RefineReport>,
    pub timings: TemplateTimings,
}

/// What [`reconstruct_template`] returns.
#[derive(Debug, Clone)]
pub struct ClothedTemplate {
    /// The template in world space at the frame.
    pub posed: Mesh,
    /// The same vertices and faces in the body's canonical space (shaped rest pose, no
    /// translation).
    pub canonical: Mesh,
    /// (V, J) skinning weights of the template's vertices (rows sum to 1).
    pub weights: Array2<f32>,
    /// The clothing cut from the template (canonical); its `body_vertex` / `body_face` index the
    /// template.
    pub clothing: ClothingCut,
    pub report: TemplateReport,
}

/// The frame position (into `capture.frames()`) of `options.frame`.
fn template_frame(capture: &Capture, options: &TemplateOptions) -> Result<usize> {
    let all = capture.frames();
    if all.is_empty() {
        return Err(Error::invalid(
            "clothed template",
            format!(
                "the capture {} has no selected frames",
                capture.root().display()
            ),
        ));
    }
    match options.frame {
        None => Ok(0),
        Some(f) => all.binary_search(&f).map_err(|_| {
            Error::invalid(
                "data.template.frame",
                format!(
                    "frame {f} is not among the capture's selected frames ({}..={})",
                    all[0],
                    all[all.len() - 1]
                ),
            )
        }),
    }
}

/// Steps 1–3 of the module doc (hidden progress).
pub fn reconstruct_template(
    body: &BodyModel,
    poses: &BodySequence,
    capture: &Capture,
    options: &TemplateOptions,
) -> Result<ClothedTemplate> {
    reconstruct_template_with_progress(body, poses, capture, options, &ProgressBar::hidden())
}

/// [`reconstruct_template`], showing each stage on `progress` (message and length set here).
pub fn reconstruct_template_with_progress(
    body: &BodyModel,
    poses: &BodySequence,
    capture: &Capture,
    options: &TemplateOptions,
    progress: &ProgressBar,
) -> Result<ClothedTemplate> {
    let start = Instant::now();
    let mut timings = TemplateTimings::default();
    let t = template_frame(capture, options)?;
    let frame = capture.frames()[t];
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
    let cameras = capture.split().train.clone();
    if cameras.len() < options.min_views {
        return Err(Error::invalid(
            "clothed template",
            format!(
                "frame {frame} of {} has {} training views; the visual hull needs at least {} \
                 (data.template.min_views)",
                capture.root().display(),
                cameras.len(),
                options.min_views
            ),
        ));
    }
    // The body at the frame, and its transforms for the inverse LBS.
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    let tensors = BodyTensors::new(body, &device);
    let out = lbs(
        &tensors,
        &PoseBatch::from_params(&[poses.frame(t)?], &tensors)?,
    )?;
    let posed_body = Mesh::new(tensor_points(&out.vertices, 0)?, body.faces.clone())?;
    let rest_body = shaped_rest(body, poses, &tensors)?;

    // 1. Masks and the hull.
    let clock = Instant::now();
    progress.set_message("reading masks");
    progress.set_length(cameras.len() as u64);
    progress.set_position(0);
    let mut views = Vec::with_capacity(cameras.len());
    for &c in &cameras {
        let cam = &capture.cameras()[c];
        let mask = crate::capture::image_io::read_mask(
            &capture.mask_path(c, frame),
            (cam.camera.width, cam.camera.height),
        )?;
        views.push(SilhouetteView {
            camera: cam.camera,
            mask,
        });
        progress.inc(1);
    }
    timings.masks = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    let (lo, hi) = posed_body
        .bounds()
        .ok_or_else(|| Error::invalid("body", "it has no vertices"))?;
    let margin = Vec3::splat(options.margin as f32);
    let settings = HullSettings {
        voxel_size: options.voxel_size as f32,
        max_misses: options.max_misses,
        min_views: options.min_views,
        smooth_iterations: options.smooth_iterations,
        target_faces: options.target_faces,
    };
    progress.set_message("carving the visual hull");
    progress.set_position(0);
    let hull = visual_hull::visual_hull(&views, lo - margin, hi + margin, &settings, progress)
        .map_err(|e| {
            Error::invalid(
                "clothed template",
                format!("frame {frame} of {}: {e}", capture.root().display()),
            )
        })?;
    // Area-weighted, two voxels inwards: a silhouette is about a pixel (≈ a voxel) off the
    // true outline in some of the views, which carves the outer voxel of every limb, and a
    // dense hand mesh must not outvote the torso.
    let body_normals = vertex_normals(&posed_body);
    let areas = crate::geometry::vertex_areas(&posed_body);
    let (inside, total) = posed_body
        .positions
        .iter()
        .zip(&body_normals)
        .zip(&areas)
        .fold((0.0f64, 0.0f64), |(inside, total), ((&p, &n), &a)| {
            let hit = occupancy(
                &views,
                p - 2.0 * settings.voxel_size * n,
                options.max_misses,
                options.min_views,
            ) > visual_hull::HULL_LEVEL;
            (inside + if hit { a as f64 } else { 0.0 }, total + a as f64)
        });
    let body_inside_hull = if total > 0.0 { inside / total } else { 0.0 };
    timings.hull = clock.elapsed().as_secs_f64();

    // 1b. The photometric refinement.
    let (posed, refine) = if options.refine.enabled {
        let clock = Instant::now();
        progress.set_message("reading images");
        let images = cameras
            .iter()
            .map(|&c| {
                let cam = &capture.cameras()[c].camera;
                crate::capture::image_io::read_rgb(
                    &capture.rgb_path(c, frame),
                    (cam.width, cam.height),
                )
            })
            .collect::<Result<Vec<_>>>()?;
        progress.set_message("photometric refinement");
        let (refined, report) = refine_template(
            &hull.mesh,
            &views,
            &images,
            &settings,
            &options.refine,
            progress,
        )?;
        timings.refine = clock.elapsed().as_secs_f64();
        (refined, Some(report))
    } else {
        (hull.mesh, None)
    };

    // 2. Weights and the canonical template.
    let clock = Instant::now();
    progress.set_message("skinning weights");
    let weights = smoothed_skinning_weights(
        &posed_body,
        &body.weights,
        &posed.positions,
        options.weight_sigma as f32,
    )?;
    let canonical_positions = unpose_points(&posed.positions, &weights, &out, 0)?;
    let canonical = posed.with_positions(canonical_positions)?;
    timings.weights = clock.elapsed().as_secs_f64();

    // 3. The cut on the template.
    let clock = Instant::now();
    progress.set_message("voting cloth masks on the template");
    let voters = crate::avatar::clothing_cut::voting_cameras(capture)?;
    let (votes, cut_views) = vote_views(
        &posed.faces,
        &[PosedFrame {
            frame: t,
            positions: posed.positions.clone(),
        }],
        capture,
        voters,
        options.cut.depth_tolerance,
        progress,
    )?;
    let mut clothing = cut_from_votes(&canonical, votes, &options.cut)?;
    clothing.stats.frames = vec![frame];
    clothing.stats.views = cut_views;
    timings.cut = clock.elapsed().as_secs_f64();

    let contacts = limb_contacts(
        &posed_body,
        &rest_body,
        &body.weights,
        &body.joint_names,
        options.contact_distance as f32,
        options.contact_rest_distance as f32,
    )?;
    let mut warnings = Vec::new();
    if !contacts.is_empty() {
        let list: Vec<String> = contacts
            .iter()
            .take(5)
            .map(|c| {
                format!(
                    "{} – {} ({:.1} cm)",
                    c.joints[0],
                    c.joints[1],
                    c.min_distance * 100.0
                )
            })
            .collect();
        warnings.push(format!(
            "limbs touch in frame {frame}: {}; the visual hull fuses them there (choose a frame \
             with the limbs apart: --frame / data.template.frame)",
            list.join(", ")
        ));
    }
    if hull.touches_bounds {
        warnings.push(format!(
            "the hull reaches its box (the posed body ± {} m): raise data.template.margin",
            options.margin
        ));
    }
    if body_inside_hull < 0.9 {
        warnings.push(format!(
            "only {:.0}% of the posed body's surface lies inside the hull: the masks, the calibration and \
             smpl_params.npz disagree",
            body_inside_hull * 100.0
        ));
    }
    progress.finish_and_clear();
    timings.total = start.elapsed().as_secs_f64();
    let report = TemplateReport {
        frame,
        voxel_size: options.voxel_size,
        grid_dims: hull.grid_dims,
        views: cameras
            .iter()
            .map(|&c| capture.cameras()[c].name.clone())
            .collect(),
        marching_faces: hull.raw_faces,
        largest_component_faces: hull.component_faces,
        template_vertices: posed.vertex_count(),
        template_faces: posed.face_count(),
        clothing_vertices: clothing.mesh.vertex_count(),
        clothing_faces: clothing.mesh.face_count(),
        body_inside_hull,
        touches_bounds: hull.touches_bounds,
        contacts,
        warnings,
        cut_views,
        cut_vertices_voted: clothing.stats.vertices_voted,
        refine,
        timings,
    };
    Ok(ClothedTemplate {
        posed,
        canonical,
        weights,
        clothing,
        report,
    })
}

/// Inverse LBS of world-space `points` at batch entry `b` of `out`:
/// `x_c = M⁻¹ (x − t − m)` with `[M | m] = Σ_k w_k A_k` (top three rows) and `t` the frame's
/// translation. Errors on a blended transform that is not invertible.
pub fn unpose_points(
    points: &[Vec3],
    weights: &Array2<f32>,
    out: &crate::body::LbsOutput,
    b: usize,
) -> Result<Vec<Vec3>> {
    let [_, j, _, _] = out.transforms.skinning.dims();
    if weights.dim() != (points.len(), j) {
        return Err(Error::invalid(
            "inverse LBS",
            format!(
                "({}, {j}) weights expected, found {:?}",
                points.len(),
                weights.dim()
            ),
        ));
    }
    let a: Vec<f32> = out
        .transforms
        .skinning
        .clone()
        .narrow(0, b, 1)
        .into_data()
        .try_into_vec_as()
        .map_err(|e| Error::invalid("tensor readback", format!("{e:?}")))?;
    let transl: Vec<f32> = out
        .transl
        .clone()
        .narrow(0, b, 1)
        .into_data()
        .try_into_vec_as()
        .map_err(|e| Error::invalid("tensor readback", format!("{e:?}")))?;
    let t = Vec3::new(transl[0], transl[1], transl[2]);
    points
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            let mut m = [[0.0f32; 4]; 3];
            for (k, &w) in weights.row(i).iter().enumerate() {
                if w == 0.0 {
                    continue;
                }
                for (r, row) in m.iter_mut().enumerate() {
                    for (c, v) in row.iter_mut().enumerate() {
                        *v += w * a[k * 16 + r * 4 + c];
                    }
                }
            }
            let rot = Mat3::from_cols(
                Vec3::new(m[0][0], m[1][0], m[2][0]),
                Vec3::new(m[0][1], m[1][1], m[2][1]),
                Vec3::new(m[0][2], m[1][2], m[2][2]),
            );
            let det = rot.determinant();
            if det.is_nan() || det.abs() <= 1e-6 {
                return Err(Error::invalid(
                    "inverse LBS",
                    format!("the blended transform of point {i} is singular (det {det})"),
                ));
            }
            let offset = Vec3::new(m[0][3], m[1][3], m[2][3]);
            Ok(rot.inverse() * (x - t - offset))
        })
        .collect()
}
