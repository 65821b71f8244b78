//! The incremental potential of one implicit-Euler step, with HOOD's scaling (paper eq. 5,
//! research note §4):
//! `E(x) = E_stretch + E_bend + Σ m|x − x̃|²/(2Δt²) + Σ m g y + E_collision + E_friction`,
//! `x̃ = x₀ + v₀` (v in displacement per step). This is exactly the sum HOOD
//! minimises as its loss, so the minimiser is the same point; multiplying by Δt² (the classical
//! form) would not move it. Pinned vertices are hard constraints: they are excluded from the
//! gradient norm and from the linear solves.

// Index loops mirror the element equations (vertex v, axis a, column k).
#![allow(clippy::needless_range_loop)]

use super::contact::{Contact, FaceContact, FrictionAnchor, Penalty};
use super::linalg::{BlockSparse, block_of};
use super::model::ClothModel;
use super::stvk::Projection;
use super::{bending, stvk};
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use serde::Serialize;

/// The six terms of the incremental potential, J.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct EnergyTerms {
    pub stretch: f64,
    pub bend: f64,
    pub inertia: f64,
    pub gravity: f64,
    pub collision: f64,
    pub friction: f64,
}

impl EnergyTerms {
    pub fn total(&self) -> f64 {
        self.stretch + self.bend + self.inertia + self.gravity + self.collision + self.friction
    }
}

/// One step's minimisation problem: the model plus everything fixed during the step.
#[derive(Debug, Clone)]
pub struct StepProblem<'a> {
    pub model: &'a ClothModel,
    /// `x̃ = x₀ + v₀`.
    pub inertia_target: Vec<DVec3>,
    /// Step length Δt, s.
    pub dt: f64,
    /// Gravitational acceleration g (along −y), m/s².
    pub gravity: f64,
    pub penalty: Penalty,
    pub contacts: Vec<Option<Contact>>,
    /// Body vertices held on their side of a cloth face ([`FaceContact`]); their penalty is
    /// added to `collision` (same `w`, `ε`).
    pub face_contacts: Vec<FaceContact>,
    pub friction: Vec<Option<FrictionAnchor>>,
    /// `false` for pinned vertices.
    pub free: Vec<bool>,
}

impl StepProblem<'_> {
    fn corners3(x: &[DVec3], f: &[usize; 3]) -> [DVec3; 3] {
        f.map(|v| x[v])
    }
    fn corners4(x: &[DVec3], h: &[usize; 4]) -> [DVec3; 4] {
        h.map(|v| x[v])
    }

    /// Every term at `x`.
    pub fn terms(&self, x: &[DVec3]) -> EnergyTerms {
        let m = self.model;
        let mat = m.material;
        let stretch = m
            .faces
            .par_iter()
            .zip(&m.face_rest)
            .map(|(f, r)| stvk::energy(&Self::corners3(x, f), r, mat.mu, mat.lambda, mat.thickness))
            .sum();
        let bend = m
            .hinges
            .par_iter()
            .map(|h| bending::energy(&Self::corners4(x, &h.vertices), h, mat.bending))
            .sum();
        let inv_dt2 = 1.0 / (self.dt * self.dt);
        let mut t = EnergyTerms {
            stretch,
            bend,
            ..Default::default()
        };
        for i in 0..x.len() {
            let mi = m.masses[i];
            t.inertia += 0.5 * mi * (x[i] - self.inertia_target[i]).length_squared() * inv_dt2;
            t.gravity += mi * self.gravity * x[i].y;
            if let Some(c) = &self.contacts[i] {
                t.collision += self.penalty.energy(x[i], c);
            }
            if let Some(fr) = &self.friction[i] {
                t.friction += fr.energy(x[i]);
            }
        }
        t.collision += self.face_contact_energy(x);
        t
    }

    /// `Σ_j w max(ε − d_j, 0)³` over the body-vertex face contacts at `x`.
    pub fn face_contact_energy(&self, x: &[DVec3]) -> f64 {
        let faces = &self.model.faces;
        self.face_contacts
            .iter()
            .map(|c| {
                self.penalty
                    .face_energy(&Self::corners3(x, &faces[c.face]), c)
            })
            .sum()
    }

    /// The total energy at `x`.
    pub fn energy(&self, x: &[DVec3]) -> f64 {
        self.terms(x).total()
    }

    /// `∂E/∂x` into `g` (pinned rows included; callers mask them).
    pub fn gradient(&self, x: &[DVec3], g: &mut [DVec3]) {
        let m = self.model;
        let mat = m.material;
        let inv_dt2 = 1.0 / (self.dt * self.dt);
        for i in 0..x.len() {
            let mi = m.masses[i];
            let mut gi = mi * (x[i] - self.inertia_target[i]) * inv_dt2;
            gi.y += mi * self.gravity;
            if let Some(c) = &self.contacts[i] {
                gi += self.penalty.gradient(x[i], c);
            }
            if let Some(fr) = &self.friction[i] {
                gi += fr.gradient(x[i]);
            }
            g[i] = gi;
        }
        let face_grads: Vec<[DVec3; 3]> = m
            .faces
            .par_iter()
            .zip(&m.face_rest)
            .map(|(f, r)| {
                stvk::gradient(&Self::corners3(x, f), r, mat.mu, mat.lambda, mat.thickness)
            })
            .collect();
        for (f, fg) in m.faces.iter().zip(face_grads) {
            for k in 0..3 {
                g[f[k]] += fg[k];
            }
        }
        for c in &self.face_contacts {
            let f = &m.faces[c.face];
            let fg = self.penalty.face_gradient(&Self::corners3(x, f), c);
            for k in 0..3 {
                g[f[k]] += fg[k];
            }
        }
        let hinge_grads: Vec<[DVec3; 4]> = m
            .hinges
            .par_iter()
            .map(|h| bending::gradient(&Self::corners4(x, &h.vertices), h, mat.bending))
            .collect();
        for (h, hg) in m.hinges.iter().zip(hinge_grads) {
            for k in 0..4 {
                g[h.vertices[k]] += hg[k];
            }
        }
    }

    /// Assembles the Hessian at `x` into `h` (same pattern as [`ClothModel::hessian_storage`]):
    /// StVK made PSD per `projection`, bending Gauss–Newton, inertia, collision and
    /// friction exact (PSD by construction).
    pub fn hessian(&self, x: &[DVec3], h: &mut BlockSparse, projection: Projection) {
        self.assemble_hessian(x, h, projection, false);
    }

    /// The exact Hessian `∂²E/∂x²` at `x` (StVK unprojected, bending with its curvature term,
    /// [`bending::hessian_exact`]): what the implicit function theorem needs at a minimiser,
    /// where it is positive semi-definite, rather than the PSD model Newton steps with.
    pub fn exact_hessian(&self, x: &[DVec3], h: &mut BlockSparse) {
        self.assemble_hessian(x, h, Projection::None, true);
    }

    fn assemble_hessian(
        &self,
        x: &[DVec3],
        h: &mut BlockSparse,
        projection: Projection,
        exact_bending: bool,
    ) {
        let m = self.model;
        let mat = m.material;
        h.clear();
        let inv_dt2 = 1.0 / (self.dt * self.dt);
        for i in 0..x.len() {
            let mut d = DMat3::from_diagonal(DVec3::splat(m.masses[i] * inv_dt2));
            if let Some(c) = &self.contacts[i] {
                d += self.penalty.hessian(x[i], c);
            }
            if let Some(fr) = &self.friction[i] {
                d += fr.hessian(x[i]);
            }
            h.add_diagonal(i, d);
        }
        let face_h: Vec<[[f64; 9]; 9]> = m
            .faces
            .par_iter()
            .zip(&m.face_rest)
            .map(|(f, r)| {
                let c = Self::corners3(x, f);
                stvk::hessian(&c, r, mat.mu, mat.lambda, mat.thickness, projection)
            })
            .collect();
        for (slots, fh) in m.face_slots.iter().zip(&face_h) {
            for k in 0..9 {
                h.add_at(slots[k], block_of(fh, k / 3, k % 3));
            }
        }
        for c in &self.face_contacts {
            let core = self
                .penalty
                .face_hessian_core(&Self::corners3(x, &m.faces[c.face]), c);
            if core == DMat3::ZERO {
                continue;
            }
            let b = c.barycentric;
            let slots = &m.face_slots[c.face];
            for k in 0..9 {
                h.add_at(slots[k], core * (b[k / 3] * b[k % 3]));
            }
        }
        let hinge_h: Vec<[[f64; 12]; 12]> = m
            .hinges
            .par_iter()
            .map(|hr| {
                let c = Self::corners4(x, &hr.vertices);
                if exact_bending {
                    bending::hessian_exact(&c, hr, mat.bending)
                } else {
                    bending::hessian_gauss_newton(&c, hr, mat.bending)
                }
            })
            .collect();
        for (slots, hh) in m.hinge_slots.iter().zip(&hinge_h) {
            for k in 0..16 {
                h.add_at(slots[k], block_of(hh, k / 4, k % 4));
            }
        }
    }

    /// `∂(∂E/∂x)/∂ log ρ_j` at `x` for `ρ = (density, μ, λ, k)`, with `x̃` held fixed: every
    /// term is linear in its parameter, so each is that term's gradient — inertia + gravity
    /// for density (the masses scale with it), StVK at `(μ, 0)` and `(0, λ)`, bending.
    /// Contact and friction do not depend on ρ.
    pub fn material_gradients(&self, x: &[DVec3]) -> [Vec<DVec3>; 4] {
        let m = self.model;
        let mat = m.material;
        let inv_dt2 = 1.0 / (self.dt * self.dt);
        let n = x.len();
        let density: Vec<DVec3> = (0..n)
            .map(|i| {
                let mi = m.masses[i];
                let mut gi = mi * (x[i] - self.inertia_target[i]) * inv_dt2;
                gi.y += mi * self.gravity;
                gi
            })
            .collect();
        let mut mu = vec![DVec3::ZERO; n];
        let mut lambda = vec![DVec3::ZERO; n];
        let face_grads: Vec<([DVec3; 3], [DVec3; 3])> = m
            .faces
            .par_iter()
            .zip(&m.face_rest)
            .map(|(f, r)| {
                let c = Self::corners3(x, f);
                (
                    stvk::gradient(&c, r, mat.mu, 0.0, mat.thickness),
                    stvk::gradient(&c, r, 0.0, mat.lambda, mat.thickness),
                )
            })
            .collect();
        for (f, (gm, gl)) in m.faces.iter().zip(face_grads) {
            for k in 0..3 {
                mu[f[k]] += gm[k];
                lambda[f[k]] += gl[k];
            }
        }
        let mut bend = vec![DVec3::ZERO; n];
        let hinge_grads: Vec<[DVec3; 4]> = m
            .hinges
            .par_iter()
            .map(|h| bending::gradient(&Self::corners4(x, &h.vertices), h, mat.bending))
            .collect();
        for (h, hg) in m.hinges.iter().zip(hinge_grads) {
            for k in 0..4 {
                bend[h.vertices[k]] += hg[k];
            }
        }
        [density, mu, lambda, bend]
    }

    /// The collision penalty's normal force on each cloth vertex at `x` (0 without a contact):
    /// friction's lagged λ for the next step.
    pub fn contact_forces(&self, x: &[DVec3]) -> Vec<f64> {
        self.contacts
            .iter()
            .zip(x)
            .map(|(c, xi)| c.as_ref().map_or(0.0, |c| self.penalty.force(*xi, c)))
            .collect()
    }

    /// HOOD's gradient norm: the mean over free vertices of `‖∂E/∂x_i‖₂` (N).
    pub fn gradient_norm(&self, g: &[DVec3]) -> f64 {
        let (s, n) = g
            .iter()
            .zip(&self.free)
            .filter(|(_, f)| **f)
            .fold((0.0, 0usize), |(s, n), (v, _)| (s + v.length(), n + 1));
        if n == 0 { 0.0 } else { s / n as f64 }
    }
}
