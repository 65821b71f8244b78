//! [`ClothSimulator`]: steps a garment frame by frame against a moving body and pinned targets.
//!
//! Each frame (Δt = 1/fps) is split into `n` implicit-Euler steps; the body and pinned targets
//! move linearly within the frame. Per step: the contacts are found from the start-of-step cloth
//! positions against the end-of-step body (closest point on the body surface; or against the
//! start-of-step body, carried to its end, with `contact_pairing = "carried"`), the body-vertex
//! face contacts from the end-of-step body vertices against the start-of-step cloth (closest
//! cloth face, side from the start of the step), the lagged
//! friction anchors from the body's motion over the step with the normal force `λ` that the
//! collision penalty exerted at the end of the previous step (IPC's lagging), then [`newton::minimise`] solves the
//! step from the inertial prediction. If a step fails to converge the whole frame is redone with
//! twice the steps (up to `max_substeps`). Velocities are displacements per frame, as in HOOD.

// Index loops mirror the element equations (vertex v, axis a, column k).
#![allow(clippy::needless_range_loop)]

use super::closest::{BodySurface, face_normal};
use super::config::{ContactPairing, SolverConfig};
use super::contact::{
    Contact, FaceContact, FrictionAnchor, Penalty, projects_into_face, vertex_normals,
};
use super::linalg::BlockSparse;
use super::model::ClothModel;
use super::newton::{self, NewtonSettings};
use super::potential::{EnergyTerms, StepProblem};
use super::sensitivity::MaterialTangents;
use crate::{Error, Result};
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// A body mesh at two consecutive frames (same faces; outward winding).
#[derive(Debug, Clone, Copy)]
pub struct BodyStep<'a> {
    pub faces: &'a [[usize; 3]],
    pub start: &'a [DVec3],
    pub end: &'a [DVec3],
}

/// What one frame did.
#[derive(Debug, Clone, Serialize)]
pub struct FrameReport {
    /// Implicit steps this frame used.
    pub substeps: usize,
    /// Newton iterations of each step.
    pub newton_iterations: Vec<usize>,
    pub cg_iterations: usize,
    /// Energy evaluations in the Newton line searches.
    pub line_search_evaluations: usize,
    /// Largest final gradient norm over the frame's steps (mean per-vertex ‖∇E‖), N.
    pub gradient_norm: f64,
    pub converged: bool,
    /// The incremental potential's terms at the end of the frame's last step, J.
    pub terms: EnergyTerms,
    /// Cloth vertices with a body contact plane (body within `contact_radius`) in the last step.
    pub contacts: usize,
    /// Of those, vertices inside the collision margin (penalty active) at the end of the frame.
    pub active_contacts: usize,
    /// Body vertices held on their side of a cloth face in the last step.
    pub body_vertex_contacts: usize,
    pub seconds: f64,
}

/// Mechanical energy of a state: kinetic `½ Σ m |v|²` (v in m/s) + stretch + bend + gravity, J.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MechanicalEnergy {
    pub kinetic: f64,
    pub potential: f64,
}

impl MechanicalEnergy {
    pub fn total(&self) -> f64 {
        self.kinetic + self.potential
    }
}

/// A garment being simulated.
#[derive(Debug, Clone)]
pub struct ClothSimulator {
    model: ClothModel,
    config: SolverConfig,
    positions: Vec<DVec3>,
    /// Displacement per frame.
    velocity: Vec<DVec3>,
    pinned: Vec<usize>,
    free: Vec<bool>,
    hessian: BlockSparse,
    /// Penalty force magnitude on each vertex at the end of the last step (friction's λ).
    contact_force: Vec<f64>,
}

impl ClothSimulator {
    /// Starts at the rest state with zero velocity; `pinned` vertices follow their targets.
    pub fn new(model: ClothModel, config: SolverConfig, pinned: Vec<usize>) -> Result<Self> {
        config.check()?;
        let n = model.vertex_count();
        let mut free = vec![true; n];
        for &p in &pinned {
            if p >= n {
                return Err(Error::invalid(
                    "pinned vertices",
                    format!("index {p} is past the {n} cloth vertices"),
                ));
            }
            free[p] = false;
        }
        Ok(Self {
            positions: model.rest.clone(),
            velocity: vec![DVec3::ZERO; n],
            hessian: model.hessian_storage(),
            contact_force: vec![0.0; n],
            model,
            config,
            pinned,
            free,
        })
    }

    /// Replaces the state (positions, per-frame displacement).
    pub fn set_state(&mut self, positions: Vec<DVec3>, velocity: Vec<DVec3>) -> Result<()> {
        let n = self.model.vertex_count();
        if positions.len() != n || velocity.len() != n {
            return Err(Error::invalid(
                "cloth state",
                format!(
                    "expected {n} positions and velocities, got {} and {}",
                    positions.len(),
                    velocity.len()
                ),
            ));
        }
        self.positions = positions;
        self.velocity = velocity;
        self.contact_force = vec![0.0; n];
        Ok(())
    }

    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }
    /// Displacement per frame.
    pub fn velocity(&self) -> &[DVec3] {
        &self.velocity
    }
    pub fn model(&self) -> &ClothModel {
        &self.model
    }
    pub fn config(&self) -> &SolverConfig {
        &self.config
    }
    pub fn pinned(&self) -> &[usize] {
        &self.pinned
    }

    /// Kinetic + elastic + gravitational energy of the current state.
    pub fn mechanical_energy(&self) -> MechanicalEnergy {
        let fps = self.config.fps;
        let kinetic: f64 = self
            .model
            .masses
            .iter()
            .zip(&self.velocity)
            .map(|(m, v)| 0.5 * m * (*v * fps).length_squared())
            .sum();
        let problem = self.problem(self.positions.clone(), 1.0 / fps, vec![None; 0]);
        let t = problem.terms(&self.positions);
        MechanicalEnergy {
            kinetic,
            potential: t.stretch + t.bend + t.gravity,
        }
    }

    fn problem(
        &self,
        inertia_target: Vec<DVec3>,
        dt: f64,
        contacts: Vec<Option<Contact>>,
    ) -> StepProblem<'_> {
        let n = self.model.vertex_count();
        let contacts = if contacts.is_empty() {
            vec![None; n]
        } else {
            contacts
        };
        StepProblem {
            model: &self.model,
            inertia_target,
            dt,
            gravity: self.config.gravity,
            penalty: Penalty {
                weight: self.config.collision_weight,
                margin: self.config.collision_margin,
            },
            contacts,
            face_contacts: Vec::new(),
            friction: vec![None; n],
            free: self.free.clone(),
        }
    }

    /// Advances one frame. `body` is the body at this frame and the next; `pin_targets` are the
    /// pinned vertices' positions at the next frame, in the order of [`Self::pinned`] (`None`:
    /// they stay where they are).
    pub fn step(
        &mut self,
        body: Option<BodyStep<'_>>,
        pin_targets: Option<&[DVec3]>,
    ) -> Result<FrameReport> {
        Ok(self.step_inner(body, pin_targets, false)?.0)
    }

    /// [`Self::step`], also returning `∂x/∂ log ρ` of the frame's end positions with respect to
    /// the material, the current state held fixed ([`super::sensitivity`]).
    pub fn step_with_tangents(
        &mut self,
        body: Option<BodyStep<'_>>,
        pin_targets: Option<&[DVec3]>,
    ) -> Result<(FrameReport, MaterialTangents)> {
        let (report, tangents) = self.step_inner(body, pin_targets, true)?;
        Ok((report, tangents.expect("tangents were asked for")))
    }

    /// Sets a teacher-forced state: positions `current`, `velocity` (displacement per frame),
    /// and friction's lagged normal force — the penalty force at `current` of the contacts that
    /// `last_start` (where the previous frame's last substep started) had against the body at
    /// `current`'s frame (`body.end`): what the simulator carries from one frame to the next.
    pub fn set_teacher_state(
        &mut self,
        current: &[DVec3],
        velocity: Vec<DVec3>,
        last_start: &[DVec3],
        body: Option<BodyStep<'_>>,
    ) -> Result<()> {
        if last_start.len() != current.len() {
            return Err(Error::invalid(
                "cloth state",
                format!(
                    "the previous substep has {} vertices, the current frame {}",
                    last_start.len(),
                    current.len()
                ),
            ));
        }
        self.set_state(current.to_vec(), velocity)?;
        if let Some(b) = body {
            let mut problem = self.problem(current.to_vec(), 1.0 / self.config.fps, Vec::new());
            self.find_contacts(&mut problem, last_start, b.faces, b.start, b.end);
            let forces = problem.contact_forces(current);
            drop(problem);
            self.contact_force = forces;
        }
        Ok(())
    }

    fn step_inner(
        &mut self,
        body: Option<BodyStep<'_>>,
        pin_targets: Option<&[DVec3]>,
        want_tangents: bool,
    ) -> Result<(FrameReport, Option<MaterialTangents>)> {
        if let Some(t) = pin_targets
            && t.len() != self.pinned.len()
        {
            return Err(Error::invalid(
                "pin targets",
                format!("expected {} positions, got {}", self.pinned.len(), t.len()),
            ));
        }
        if let Some(b) = body {
            let nb = b.start.len();
            if b.end.len() != nb {
                return Err(Error::invalid(
                    "body step",
                    format!("{} start positions but {} end positions", nb, b.end.len()),
                ));
            }
            if b.faces.is_empty() {
                return Err(Error::invalid("body step", "the body mesh has no faces"));
            }
            for (name, frame) in [("start", b.start), ("end", b.end)] {
                if let Some(i) = frame.iter().position(|p| !p.is_finite()) {
                    return Err(Error::invalid(
                        "body step",
                        format!("{name} position of body vertex {i} is not finite"),
                    ));
                }
            }
            if let Some((fi, f)) = b
                .faces
                .iter()
                .enumerate()
                .find(|(_, f)| f.iter().any(|&v| v >= nb))
            {
                return Err(Error::invalid(
                    "body faces",
                    format!("face {fi} = {f:?} indexes past the {nb} body vertices"),
                ));
            }
        }
        let clock = Instant::now();
        let start_x = self.positions.clone();
        let start_v = self.velocity.clone();
        let start_force = self.contact_force.clone();
        let mut substeps = self.config.substeps;
        loop {
            self.positions = start_x.clone();
            self.velocity = start_v.clone();
            self.contact_force = start_force.clone();
            let mut tangents = want_tangents.then(|| MaterialTangents::zero(start_x.len()));
            let mut report = self.run_frame(substeps, body, pin_targets, tangents.as_mut());
            if report.converged || substeps * 2 > self.config.max_substeps {
                report.seconds = clock.elapsed().as_secs_f64();
                return Ok((report, tangents));
            }
            substeps *= 2;
        }
    }

    fn run_frame(
        &mut self,
        substeps: usize,
        body: Option<BodyStep<'_>>,
        pin_targets: Option<&[DVec3]>,
        mut tangents: Option<&mut MaterialTangents>,
    ) -> FrameReport {
        let n = self.model.vertex_count();
        let dt = 1.0 / (self.config.fps * substeps as f64);
        let settings = NewtonSettings {
            tolerance: self.config.tolerance,
            max_iterations: self.config.max_newton_iterations,
            cg_tolerance: self.config.cg_tolerance,
            cg_max_iterations: self.config.cg_max_iterations,
            projection: self.config.projection,
        };
        let pin_start: Vec<DVec3> = self.pinned.iter().map(|&p| self.positions[p]).collect();
        let mut step_v: Vec<DVec3> = self.velocity.iter().map(|v| *v / substeps as f64).collect();
        let mut report = FrameReport {
            substeps,
            newton_iterations: Vec::with_capacity(substeps),
            cg_iterations: 0,
            line_search_evaluations: 0,
            gradient_norm: 0.0,
            converged: true,
            terms: EnergyTerms::default(),
            contacts: 0,
            active_contacts: 0,
            body_vertex_contacts: 0,
            seconds: 0.0,
        };
        let mut hessian = std::mem::replace(&mut self.hessian, BlockSparse::with_pattern(0, []));
        for s in 0..substeps {
            let t0 = s as f64 / substeps as f64;
            let t1 = (s + 1) as f64 / substeps as f64;
            let x0 = self.positions.clone();
            let target: Vec<DVec3> = x0.iter().zip(&step_v).map(|(x, v)| *x + *v).collect();
            let mut problem = self.problem(target.clone(), dt, Vec::new());
            if let Some(b) = body {
                let lerp = |t: f64| -> Vec<DVec3> {
                    b.start
                        .iter()
                        .zip(b.end)
                        .map(|(a, c)| a.lerp(*c, t))
                        .collect()
                };
                let (ys, ye) = (lerp(t0), lerp(t1));
                self.find_contacts(&mut problem, &x0, b.faces, &ys, &ye);
                if self.config.body_vertex_contacts {
                    problem.face_contacts = self.find_face_contacts(&x0, b.faces, &ys, &ye);
                    report.body_vertex_contacts = problem.face_contacts.len();
                }
                report.contacts = problem.contacts.iter().filter(|c| c.is_some()).count();
            }
            let mut x = target;
            if let Some(t) = pin_targets {
                for (k, &p) in self.pinned.iter().enumerate() {
                    x[p] = pin_start[k].lerp(t[k], t1);
                }
            } else {
                for &p in &self.pinned {
                    x[p] = x0[p];
                }
            }
            let r = newton::minimise(&problem, &mut x, &mut hessian, &settings);
            report.newton_iterations.push(r.iterations);
            report.cg_iterations += r.cg_iterations;
            report.line_search_evaluations += r.line_search_evaluations;
            report.gradient_norm = report.gradient_norm.max(r.gradient_norm);
            report.converged &= r.converged;
            if let Some(t) = tangents.as_deref_mut() {
                t.advance(
                    &problem,
                    &x,
                    &mut hessian,
                    settings.projection,
                    settings.cg_max_iterations,
                );
            }
            if s + 1 == substeps {
                report.terms = problem.terms(&x);
            }
            let forces = problem.contact_forces(&x);
            drop(problem);
            report.active_contacts = forces.iter().filter(|&&f| f > 0.0).count();
            self.contact_force = forces;
            for i in 0..n {
                step_v[i] = x[i] - x0[i];
            }
            self.positions = x;
        }
        self.hessian = hessian;
        self.velocity = step_v.iter().map(|v| *v * substeps as f64).collect();
        report
    }

    /// Body-vertex → cloth-face contacts of one step: each body vertex `y_j` (at the step's end)
    /// within `contact_radius` of the cloth at the step's start `x0` is paired with its closest
    /// cloth face (barycentrics fixed). The side it must stay on is the side it is on at the
    /// step's start, `sign((y_j(t) − x_b(t))·n_f)`, unless that contradicts the body's outward
    /// vertex normal `n_b` (the face clearly faces along or against it, |n_f·n_b| > ½, and the
    /// body vertex is on the side the outward normal points to): then the start state is
    /// already penetrating and the side is `−sign(n_f·n_b)`, i.e. the cloth goes back outside.
    /// Body vertices beside the cloth rather than over or under it (offset from the closest
    /// point more than ε off the face normal: past a hem or an opening) get no contact, so
    /// the penalty does not push a boundary edge sideways.
    fn find_face_contacts(
        &self,
        x0: &[DVec3],
        body_faces: &[[usize; 3]],
        body_start: &[DVec3],
        body_end: &[DVec3],
    ) -> Vec<FaceContact> {
        let faces = &self.model.faces;
        let Ok(cloth) = BodySurface::new(x0, faces) else {
            return Vec::new();
        };
        let body_normals = vertex_normals(body_start, body_faces);
        let radius = self.config.contact_radius;
        let margin = self.config.collision_margin;
        // Only body vertices in the cloth's bounding box grown by the radius can be near it.
        let (lo, hi) = x0.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let (lo, hi) = (lo - DVec3::splat(radius), hi + DVec3::splat(radius));
        (0..body_end.len())
            .into_par_iter()
            .filter_map(|j| {
                let y = body_end[j];
                if y.cmplt(lo).any() || y.cmpgt(hi).any() {
                    return None;
                }
                let sp = cloth.closest(y, radius)?;
                let f = faces[sp.face];
                let n_f = face_normal(x0, f);
                if n_f == DVec3::ZERO {
                    return None;
                }
                let b = sp.barycentric;
                let x_b = x0[f[0]] * b[0] + x0[f[1]] * b[1] + x0[f[2]] * b[2];
                if !projects_into_face(y - x_b, n_f, margin) {
                    return None;
                }
                let start_side = if (body_start[j] - x_b).dot(n_f) >= 0.0 {
                    1.0
                } else {
                    -1.0
                };
                let along = n_f.dot(body_normals[j]);
                // The body should lie on the side its outward normal points away from.
                let side = if along.abs() > 0.5 && start_side * along > 0.0 {
                    -along.signum()
                } else {
                    start_side
                };
                Some(FaceContact {
                    face: sp.face,
                    body_point: y,
                    barycentric: b,
                    normal: n_f * side,
                })
            })
            .collect()
    }

    /// Contacts and lagged friction anchors: each free cloth vertex's body point for the step,
    /// by the configured [`ContactPairing`] (the closest point on the end body, or the closest
    /// point on the start body carried to the end).
    fn find_contacts(
        &self,
        problem: &mut StepProblem<'_>,
        x0: &[DVec3],
        faces: &[[usize; 3]],
        body_start: &[DVec3],
        body_end: &[DVec3],
    ) {
        // `step` has checked the body (faces in range, finite positions), so these succeed.
        let Ok(surface) = BodySurface::new(body_end, faces) else {
            return;
        };
        let start_surface = match self.config.contact_pairing {
            ContactPairing::End => None,
            ContactPairing::Carried => BodySurface::new(body_start, faces).ok(),
        };
        let at = |y: &[DVec3], f: [usize; 3], b: [f64; 3]| {
            y[f[0]] * b[0] + y[f[1]] * b[1] + y[f[2]] * b[2]
        };
        let radius = self.config.contact_radius;
        for i in 0..x0.len() {
            if !self.free[i] {
                continue;
            }
            // (face, barycentrics, end point, end normal)
            let carried = start_surface
                .as_ref()
                .and_then(|s| s.closest(x0[i], radius))
                .map(|sp| {
                    let f = faces[sp.face];
                    (
                        f,
                        sp.barycentric,
                        at(body_end, f, sp.barycentric),
                        face_normal(body_end, f),
                    )
                });
            let Some((f, b, point, normal)) = carried.or_else(|| {
                surface
                    .closest(x0[i], radius)
                    .map(|sp| (faces[sp.face], sp.barycentric, sp.point, sp.normal))
            }) else {
                continue;
            };
            if normal == DVec3::ZERO {
                continue;
            }
            problem.contacts[i] = Some(Contact { point, normal });
            if self.config.friction > 0.0 {
                let force = self.contact_force[i];
                if force > 0.0 {
                    problem.friction[i] = Some(FrictionAnchor {
                        anchor: x0[i] + (point - at(body_start, f, b)),
                        normal,
                        scale: self.config.friction * force,
                        slip: self.config.friction_slip,
                    });
                }
            }
        }
    }
}
