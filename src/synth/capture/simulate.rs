//! Ground-truth body and cloth over a motion: the LBS-posed body per frame ([`crate::body::lbs()`])
//! and the garment simulated on it by the implicit solver ([`ClothSimulator`]), starting at
//! rest, pinned at the waistband (every vertex within `pin_top` of the garment's highest vertex,
//! as `pica cloth simulate --pin-top`), with body contacts on.
//!
//! Pinned vertices follow the body: each is attached to its closest point on the rest body
//! (the body of frame 0: the subject's shaped rest body; face and barycentrics) and moved with it along the face normal at its initial signed offset.
//! Before the motion, `settle_frames` frames are simulated on the static rest body (the skirt
//! drapes under gravity); only the motion's frames are kept. Frame 0 of the motion is the rest
//! pose (the motions start there), so the settled drape is the state at frame 0.
//!
//! Per frame the penetration is measured: HOOD's vertex fraction (free cloth vertices whose
//! signed distance to the closest body point is below ε = 1 mm), the deepest free cloth vertex
//! inside the body, and the face-based body-vertex fraction
//! ([`body_vertex_penetration_fraction`]: body vertices on the wrong side of the cloth).

use super::config::ClothConfig;
use crate::body::{BodyModel, BodySequence, BodyTensors, PoseBatch, lbs, lbs::tensor_points};
use crate::cloth::eval::{BODY_CONTACT_RADIUS, PENETRATION_EPS};
use crate::cloth::solver::closest::{BodySurface, face_normal};
use crate::cloth::solver::contact::body_vertex_penetration_fraction;
use crate::cloth::solver::{BodyStep, ClothModel, ClothSimulator};
use crate::{Error, Result};
use burn::tensor::Device;
use glam::DVec3;
use indicatif::ProgressBar;
use serde::Serialize;

/// Frames posed per LBS batch.
const LBS_BATCH: usize = 16;

/// The body surface at every frame of `seq` (host f64), through the library's [`lbs()`].
pub fn posed_body_frames(
    model: &BodyModel,
    seq: &BodySequence,
    device: &Device,
) -> Result<Vec<Vec<DVec3>>> {
    let body = BodyTensors::new(model, device);
    let n = seq.frame_count();
    let mut out = Vec::with_capacity(n);
    let mut start = 0;
    while start < n {
        let end = (start + LBS_BATCH).min(n);
        let batch = PoseBatch::from_sequence(seq, start..end, &body)?;
        let posed = lbs(&body, &batch)?;
        for b in 0..end - start {
            out.push(
                tensor_points(&posed.vertices, b)?
                    .into_iter()
                    .map(|p| p.as_dvec3())
                    .collect(),
            );
        }
        start = end;
    }
    Ok(out)
}

/// Penetration figures of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FramePenetration {
    /// Free cloth vertices closer than 1 mm to (or inside) the body, fraction (HOOD's metric).
    pub cloth_vertex_fraction: f64,
    /// Deepest free cloth vertex inside the body, metres (0 when none is inside).
    pub max_cloth_depth: f64,
    /// Body vertices near the cloth on the wrong side of it, fraction (skin through cloth).
    pub body_vertex_fraction: f64,
}

/// A simulated garment sequence on a posed body sequence (same frame count).
#[derive(Debug, Clone)]
pub struct ClothRun {
    pub body_faces: Vec<[usize; 3]>,
    pub body: Vec<Vec<DVec3>>,
    pub cloth_faces: Vec<[usize; 3]>,
    pub cloth: Vec<Vec<DVec3>>,
    pub pinned: Vec<usize>,
    pub penetration: Vec<FramePenetration>,
    /// Frames (settle included) whose Newton solve did not reach the tolerance.
    pub unconverged_frames: usize,
    pub newton_iterations: usize,
    pub seconds: f64,
}

impl ClothRun {
    /// Drops the first `n` frames (a motion file's lead-in from the rest pose: simulated, not
    /// part of the capture); the solver counts keep every step.
    pub fn drop_lead_in(&mut self, n: usize) {
        let n = n.min(self.cloth.len());
        self.body.drain(..n);
        self.cloth.drain(..n);
        self.penetration.drain(..n.min(self.penetration.len()));
    }

    /// Means and maxima over frames of the penetration figures.
    pub fn summary(&self) -> PenetrationSummary {
        let n = self.penetration.len().max(1) as f64;
        let p = &self.penetration;
        PenetrationSummary {
            mean_cloth_vertex_fraction: p.iter().map(|f| f.cloth_vertex_fraction).sum::<f64>() / n,
            max_cloth_depth: p.iter().map(|f| f.max_cloth_depth).fold(0.0, f64::max),
            mean_body_vertex_fraction: p.iter().map(|f| f.body_vertex_fraction).sum::<f64>() / n,
            max_body_vertex_fraction: p.iter().map(|f| f.body_vertex_fraction).fold(0.0, f64::max),
        }
    }
}

/// [`ClothRun::summary`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PenetrationSummary {
    pub mean_cloth_vertex_fraction: f64,
    pub max_cloth_depth: f64,
    pub mean_body_vertex_fraction: f64,
    pub max_body_vertex_fraction: f64,
}

/// Waistband vertices: within `band` of the highest rest vertex.
pub fn waistband(rest: &[DVec3], band: f64) -> Vec<usize> {
    let top = rest.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
    (0..rest.len())
        .filter(|&v| rest[v].y >= top - band)
        .collect()
}

/// Where each pinned vertex sits relative to the rest body: face, barycentrics, normal offset.
type Attachment = Option<(usize, [f64; 3], f64)>;

fn attach(
    rest: &[DVec3],
    pinned: &[usize],
    body: &[DVec3],
    faces: &[[usize; 3]],
) -> Result<Vec<Attachment>> {
    let surface = BodySurface::new(body, faces)?;
    Ok(pinned
        .iter()
        .map(|&v| {
            surface
                .closest(rest[v], f64::INFINITY)
                .map(|sp| (sp.face, sp.barycentric, (rest[v] - sp.point).dot(sp.normal)))
        })
        .collect())
}

fn pin_targets(
    rest: &[DVec3],
    pinned: &[usize],
    at: &[Attachment],
    body: &[DVec3],
    faces: &[[usize; 3]],
) -> Vec<DVec3> {
    pinned
        .iter()
        .zip(at)
        .map(|(&v, a)| match a {
            Some((f, b, d)) => {
                let t = faces[*f];
                body[t[0]] * b[0]
                    + body[t[1]] * b[1]
                    + body[t[2]] * b[2]
                    + face_normal(body, t) * *d
            }
            None => rest[v],
        })
        .collect()
}

/// Penetration figures of cloth `x` on body `y` (module docs); pinned vertices are left out of
/// the cloth-vertex figures (they follow the body by construction).
pub fn frame_penetration(
    x: &[DVec3],
    cloth_faces: &[[usize; 3]],
    free: &[bool],
    y: &[DVec3],
    body_faces: &[[usize; 3]],
) -> Result<FramePenetration> {
    let surface = BodySurface::new(y, body_faces)?;
    let (mut near, mut counted, mut depth) = (0usize, 0usize, 0.0f64);
    for (p, _) in x.iter().zip(free).filter(|(_, f)| **f) {
        counted += 1;
        if let Some(sp) = surface.closest(*p, BODY_CONTACT_RADIUS) {
            let d = (*p - sp.point).dot(sp.normal);
            if d < PENETRATION_EPS {
                near += 1;
            }
            depth = depth.max(-d);
        }
    }
    let (body_fraction, _) = body_vertex_penetration_fraction(
        x,
        cloth_faces,
        y,
        body_faces,
        BODY_CONTACT_RADIUS,
        PENETRATION_EPS,
    )?;
    Ok(FramePenetration {
        cloth_vertex_fraction: near as f64 / counted.max(1) as f64,
        max_cloth_depth: depth,
        body_vertex_fraction: body_fraction,
    })
}

/// Simulates the garment (`rest`, `faces`) on the body frames `body` (see the module docs).
pub fn simulate_cloth(
    rest: &[DVec3],
    faces: &[[usize; 3]],
    body: Vec<Vec<DVec3>>,
    body_faces: &[[usize; 3]],
    config: &ClothConfig,
    progress: &ProgressBar,
) -> Result<ClothRun> {
    let clock = std::time::Instant::now();
    if body.is_empty() {
        return Err(Error::invalid(
            "cloth simulation",
            "the body motion has no frames",
        ));
    }
    let pinned = waistband(rest, config.pin_top);
    let model = ClothModel::new(
        rest.to_vec(),
        faces.to_vec(),
        &config.material.material(),
        config.solver.flat_rest_bending,
    )?;
    let mut sim = ClothSimulator::new(model, config.solver.clone(), pinned.clone())?;
    let at = attach(rest, &pinned, &body[0], body_faces)?;
    let mut free = vec![true; rest.len()];
    for &p in &pinned {
        free[p] = false;
    }
    let (mut unconverged, mut iterations) = (0usize, 0usize);
    let mut step = |sim: &mut ClothSimulator, start: &[DVec3], end: &[DVec3]| -> Result<()> {
        let targets = pin_targets(rest, &pinned, &at, end, body_faces);
        let r = sim.step(
            Some(BodyStep {
                faces: body_faces,
                start,
                end,
            }),
            Some(&targets),
        )?;
        unconverged += usize::from(!r.converged);
        iterations += r.newton_iterations.iter().sum::<usize>();
        progress.inc(1);
        Ok(())
    };
    for _ in 0..config.settle_frames {
        step(&mut sim, &body[0], &body[0])?;
    }
    let mut cloth = Vec::with_capacity(body.len());
    cloth.push(sim.positions().to_vec());
    for t in 1..body.len() {
        step(&mut sim, &body[t - 1], &body[t])?;
        cloth.push(sim.positions().to_vec());
    }
    let penetration = cloth
        .iter()
        .zip(&body)
        .map(|(x, y)| frame_penetration(x, faces, &free, y, body_faces))
        .collect::<Result<Vec<_>>>()?;
    Ok(ClothRun {
        body_faces: body_faces.to_vec(),
        body,
        cloth_faces: faces.to_vec(),
        cloth,
        pinned,
        penetration,
        unconverged_frames: unconverged,
        newton_iterations: iterations,
        seconds: clock.elapsed().as_secs_f64(),
    })
}
